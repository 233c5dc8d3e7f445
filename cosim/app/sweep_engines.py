"""Where a sweep's variants run: in this process one after another, or on Dask distributed
(a LocalCluster or a scheduler), started at the first variant to run."""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
import uuid
from pathlib import Path

from cosim.app.sweep_plan import PlannedVariant
from cosim.app.sweep_records import _job, _load_record
from cosim.app.sweep_schema import LOCAL_CLUSTER_CONFIG, Sweep
from cosim.app.sweep_task import run_variant


class _Bar:
    """rich progress over the variants to run (only when asked or on a terminal, never under
    CI); its total grows as planning finds variants not done before."""

    def __init__(self, label: str, enabled: bool):
        self.bar = None
        self.label, self.enabled = label, enabled
        self.total = self.failed = 0

    def expect(self, n: int) -> None:
        self.total += n
        if self.bar is None and self.enabled:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeRemainingColumn,
            )

            self.bar = Progress(
                TextColumn(f"[bold]{self.label}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[failed]} failed"),
                TimeRemainingColumn(),
                transient=True,
            )
            self.bar.start()
            self.task = self.bar.add_task("sweep", total=self.total, failed=0)
        elif self.bar is not None:
            self.bar.update(self.task, total=self.total)

    def advance(self, record: dict) -> None:
        self.failed += record["status"] != "ok"
        if self.bar is not None:
            self.bar.update(self.task, advance=1, failed=self.failed)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None):
    """A distributed Client: of the cluster at ``scheduler``, else of a LocalCluster with one
    single-threaded worker process per core (``workers`` overrides the count)."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        client = Client(scheduler)
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    # no dashboard; its HTTP server (health checks) on a free port, not the usual 8787
    with dask.config.set(LOCAL_CLUSTER_CONFIG):
        with _sigint_ignored():
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                scheduler_kwargs={"dashboard_address": ":0"},
                silence_logs=logging.ERROR,
            )
        with cluster, Client(cluster) as client:
            yield client


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored while the LocalCluster starts its worker processes, which keep that: a
    Ctrl-C at the terminal (sent to every process of the group) reaches the client alone,
    which stops the sweep (see run_sweep), not the workers in the middle of a variant."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class _SerialEngine:
    """Runs each variant in this process as it is submitted (storing its results itself)."""

    def __init__(self, sweep: Sweep, text: str, on_done, out_dir: Path):
        self.sweep, self.text, self.on_done, self.out_dir = sweep, text, on_done, out_dir
        self.blobs: dict[str, bytes] = {}

    def submit(self, item: PlannedVariant) -> None:
        fmus = {}
        for unit, (sha, path) in item.fmus.items():
            if sha not in self.blobs:
                self.blobs[sha] = Path(path).read_bytes()
            fmus[unit] = (sha, Path(path).name, self.blobs[sha])
        self.on_done(
            item,
            run_variant(_job(item, self.sweep, self.out_dir, self.reuse), self.text, fmus),
            stored=True,
        )

    def finish(self) -> None:
        pass

    def cancel(self) -> None:
        pass


class _DaskEngine:
    """Submits each variant to the cluster as it is planned; ``finish`` collects the results
    as they complete (a failed task is recorded as an engine error, the sweep goes on)."""

    def __init__(self, client, sweep: Sweep, text: str, on_done, out_dir: Path):
        from distributed import LocalCluster, as_completed

        self.client, self.sweep, self.text, self.on_done = client, sweep, text, on_done
        self.shipped = {}  # sha -> Future of the FMU's bytes (each sent once, kept on workers)
        self.items = {}  # Future -> PlannedVariant
        self.done = as_completed()
        # Workers on this machine (a LocalCluster) store their results in the sweep folder
        # themselves, and the client reads the record from there: no MCAP bytes through the
        # sockets and no fetching of the result (two round trips: ~7 ms CPU per variant); the
        # FMUs go straight to them, not through the scheduler. Other clusters: the task returns
        # the MCAP bytes, fetched as Dask does by default.
        local = isinstance(getattr(client, "cluster", None), LocalCluster)
        self.out_dir = out_dir if local else None
        self.direct = True if local else None

    def _ship(self, item: PlannedVariant) -> None:
        """Scatter the FMUs not on the workers yet, all in one round trip."""
        new = {sha: path for sha, path in item.fmus.values() if sha not in self.shipped}
        if new:
            blobs = [Path(path).read_bytes() for path in new.values()]
            self.shipped.update(
                zip(new, self.client.scatter(blobs, broadcast=True, direct=self.direct))
            )

    def submit(self, item: PlannedVariant) -> None:
        self._ship(item)
        fmus = {
            unit: (sha, Path(path).name, self.shipped[sha])
            for unit, (sha, path) in item.fmus.items()
        }
        job = _job(item, self.sweep, self.out_dir, self.reuse)
        future = self.client.submit(
            run_variant,
            job,
            self.text,
            fmus,
            pure=False,
            key=f"cosim-variant-{item.short}-{uuid.uuid4().hex[:8]}",
        )
        self.items[future] = item
        self.done.add(future)

    def finish(self) -> None:
        try:
            for future in self.done:
                item = self.items.pop(future)
                record, stored = self._result(future, item)
                future.release()
                self.on_done(item, record, stored=stored)
        finally:
            self.cancel()

    def _result(self, future, item: PlannedVariant) -> tuple[dict, bool]:
        """(the variant's record, whether it is in the sweep folder already)."""
        if self.out_dir is not None and future.status == "finished":
            record = _load_record(self.out_dir, item)  # the worker stored it
            if record is not None:
                return record, True
        try:
            return self.client.gather(future, direct=self.direct), False
        except Exception as exc:  # a worker died, or the task raised: record it, go on
            return {
                "key": item.key,
                "status": "error",
                "reason": f"{type(exc).__name__}: {exc}",
            }, False

    def cancel(self) -> None:
        if self.items:
            self.client.cancel(list(self.items))
            self.items.clear()


class _LazyEngine:
    """The sweep's engine, started at the first variant to run (no cluster when none is);
    as a context: a LocalCluster it started is closed at the end, unfinished variants are
    cancelled on an exception."""

    def __init__(
        self,
        sweep: Sweep,
        text: str,
        on_done,
        out_dir: Path,
        serial: bool,
        client,
        scheduler: str | None,
        workers: int | None,
        reuse: bool = True,
    ):
        self.sweep, self.text, self.on_done, self.out_dir = sweep, text, on_done, out_dir
        self.reuse = reuse
        self.serial, self.client = serial, client
        self.scheduler, self.workers = scheduler, workers
        self.stack = contextlib.ExitStack()
        self.engine = None
        self.submitted = 0
        self.local_pids: list[int] = []

    def submit(self, item: PlannedVariant) -> None:
        if self.engine is None:
            if self.serial:
                self.engine = _SerialEngine(self.sweep, self.text, self.on_done, self.out_dir)
                self.engine.reuse = self.reuse
            else:
                client = self.client
                if client is None:
                    client = self.stack.enter_context(dask_client(self.scheduler, self.workers))
                    if self.scheduler is None:  # our LocalCluster: its worker processes
                        self.local_pids = list(client.run(os.getpid).values())
                self.engine = _DaskEngine(client, self.sweep, self.text, self.on_done, self.out_dir)
                self.engine.reuse = self.reuse
        self.submitted += 1
        self.engine.submit(item)

    def finish(self) -> None:
        if self.engine is not None:
            self.engine.finish()

    def __enter__(self) -> "_LazyEngine":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None and issubclass(exc_type, KeyboardInterrupt):
            self._stop_local_workers()  # at once: what they run now is not waited for
        try:
            if exc_type is not None and self.engine is not None:
                self.engine.cancel()
        finally:
            self.stack.close()

    def _stop_local_workers(self) -> None:
        """Kill the worker processes of the LocalCluster this sweep started (a variant they
        run now is not stored, and runs again next time)."""
        if self.local_pids:  # the scheduler's complaints of workers lost on purpose: silence
            logging.getLogger("distributed").setLevel(logging.CRITICAL)
        for pid in self.local_pids:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
