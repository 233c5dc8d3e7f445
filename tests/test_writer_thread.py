"""The recorder's writer thread: jobs in order off the caller's thread, a bounded queue, and a
job's error raised once in the caller's thread, the jobs after it skipped."""

from __future__ import annotations

import threading

import pytest

from master.writer_thread import WriterThread


def test_jobs_run_in_order_on_another_thread():
    ran = []
    writer = WriterThread(depth=3)
    for k in range(200):
        writer.put(lambda k: ran.append((k, threading.current_thread())), k)
    writer.drain()
    assert [k for k, _ in ran] == list(range(200))
    assert all(thread is not threading.current_thread() for _, thread in ran)
    assert writer.idle
    writer.close()


def _busy(depth: int, ran: list, label: str) -> tuple[WriterThread, threading.Event]:
    """A writer of queue ``depth`` running a first job that, once released, appends ``label``
    to ``ran``; (the writer, the release)."""
    release, started = threading.Event(), threading.Event()

    def blocking():
        started.set()
        release.wait(10)
        ran.append(label)

    writer = WriterThread(depth=depth)
    writer.put(blocking)
    assert started.wait(10)
    return writer, release


def test_a_full_queue_holds_the_caller_until_a_job_ends():
    ran = []
    writer, release = _busy(1, ran, "first")  # it runs; the next fills the queue's one place
    writer.put(ran.append, "second")
    assert writer.full and not writer.idle
    third = threading.Thread(target=writer.put, args=(ran.append, "third"))
    third.start()
    third.join(0.3)
    assert third.is_alive()  # no room: it waits
    release.set()
    third.join(10)
    assert not third.is_alive()
    writer.drain()
    assert ran == ["first", "second", "third"]
    writer.close()


def test_an_error_is_raised_once_in_the_caller_and_the_later_jobs_are_skipped():
    ran = []

    def fail():
        raise ZeroDivisionError("in the writer")

    writer = WriterThread(depth=4)
    writer.put(ran.append, 1)
    writer.put(fail)
    writer.put(ran.append, 3)
    with pytest.raises(ZeroDivisionError, match="in the writer"):
        writer.drain()
    writer.drain()  # raised once
    writer.put(ran.append, 4)
    writer.drain()
    assert ran == [1]  # after the failed job nothing more is written
    writer.close()


def test_close_with_cancel_skips_what_was_not_begun():
    ran = []
    writer, release = _busy(2, ran, "running")
    writer.put(ran.append, "queued")
    closer = threading.Thread(target=writer.close, kwargs={"cancel": True})
    closer.start()
    release.set()
    closer.join(10)
    assert not closer.is_alive() and ran == ["running"]


class _ThreadNames:
    """Extra channels that write nothing and note the thread each batch reaches them on."""

    def __init__(self):
        self.names = set()

    def on_start(self, sim, writer):
        pass

    def on_output(self, unit, t_ns, outputs):
        pass

    def on_batch(self, batch):
        self.names.add(threading.current_thread().name)
        return []


def test_a_native_run_encodes_its_batches_on_the_writer_thread(tmp_path, fmu_dir):
    from master.run import run_scenario
    from tests.test_master import write
    from tests.test_master_robot import CHAIN

    hook = _ThreadNames()
    run_scenario(
        write(tmp_path, CHAIN),
        tmp_path / "r.mcap",
        fmu_search=[fmu_dir],
        progress=False,
        extra_channels=hook,
        engine="native",
    )
    assert hook.names == {"cosim-recorder"}
