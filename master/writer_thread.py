"""A writer thread: jobs run one after another, in the order they were handed over, off the
caller's thread (docs/architecture.md, MCAP contract: recording off the stepping thread).

The queue is bounded (``depth`` jobs): a caller that hands over faster than the jobs run waits
for room, so memory stays bounded and a slow disk slows the run rather than growing it. The
first exception a job raises is kept, the jobs after it are skipped (they would follow a
write that did not happen), and it is raised in the caller's thread by the next ``put`` or
``drain`` - once. With ``trim_every_s``, the heap memory freed meanwhile is given back to the
system at most that often, after a job (:mod:`support.memory`: without it the resident size
of a long recorded run creeps up).
"""

from __future__ import annotations

import queue
import threading
import time

from support.memory import release_free_memory

_STOP = object()


class WriterThread:
    """Runs ``put(job, *args)`` calls' ``job(*args)`` in a daemon thread, in order."""

    WAIT_S = 0.05  # a blocked put looks at the thread's fate this often

    def __init__(self, depth: int, name: str = "cosim-writer", trim_every_s: float | None = None):
        self._jobs: queue.Queue = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._failed = False  # a job raised: the rest are skipped
        self._handed = self._done = 0  # jobs handed over, jobs run (one thread writes each)
        self._trim_every_s, self._next_trim = trim_every_s, time.monotonic()
        self.trims = 0  # times the freed memory was given back
        self._thread = threading.Thread(target=self._work, name=name, daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while True:
            item = self._jobs.get()
            try:
                if item is _STOP:
                    return
                if not self._failed:
                    job, args = item
                    job(*args)
                    self._trim()
            except BaseException as exc:  # noqa: BLE001 - raised in the caller's thread
                self._error, self._failed = exc, True
            finally:
                if item is not _STOP:
                    self._done += 1
                self._jobs.task_done()

    def _trim(self) -> None:
        if self._trim_every_s is not None and time.monotonic() >= self._next_trim:
            self._next_trim = time.monotonic() + self._trim_every_s
            if release_free_memory():
                self.trims += 1

    @property
    def full(self) -> bool:
        return self._jobs.full()

    @property
    def idle(self) -> bool:
        """Every job handed over has run, and none raised what was not raised yet."""
        return self._handed == self._done and self._error is None

    def _raise(self) -> None:
        error, self._error = self._error, None
        if error is not None:
            raise error

    def put(self, job, *args) -> None:
        """Hand ``job(*args)`` over (waiting while the queue is full); raises what an earlier
        job raised."""
        self._raise()
        while True:
            try:
                self._jobs.put((job, args), timeout=self.WAIT_S)
                self._handed += 1
                return
            except queue.Full:
                self._raise()
                if not self._thread.is_alive():
                    raise RuntimeError("the writer thread has ended") from None

    def drain(self) -> None:
        """Wait until every job handed over has run (or been skipped); raises what a job
        raised."""
        self._jobs.join()
        self._raise()

    def close(self, cancel: bool = False) -> None:
        """End the thread after the jobs handed over (``cancel``: skip those not begun)."""
        if cancel:
            self._failed = True
        if self._thread.is_alive():
            self._jobs.put(_STOP)
            self._thread.join()
