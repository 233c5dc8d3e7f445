"""Sweeps: many variants of one scenario, run on Dask distributed (``cosim sweep``).

A sweep file names a base scenario and parameter axes; every variant is the base scenario plus
``--set`` overrides, run by :func:`master.run.run_scenario` (the code path of ``cosim run``)::

    name: friction_payload
    scenario: ../scenarios/paper_ctc_twin.yaml   # relative to this file
    stop_time: 1.0                               # optional: overrides the scenario's
    overrides: [drives.fidelity=averaged]        # --set assignments for every variant
    combine: grid        # grid: every combination of the axes; sample: `samples` variants
    samples: 16          # (sample only) number of variants
    seed: 1              # random axes and the sample's picks of list/range axes
    axes:
      controller.kp: [50, 100, 200]                               # explicit values
      mechanics.payload_mass: {range: [0, 10], num: 3}            # linear, ends included
      controller.sample_time: {range: [1.0e-4, 1.0e-3], num: 4, scale: log}
      friction:                                                   # one axis, two parameters
        targets: [drivetrain.T_C, drivetrain.T_brk]
        random: uniform    # value = base * f, f = 1 + U(-0.2, 0.2), one f for all targets
        relative: 0.2      # base: the scenario's value, else the FMU's start value
        num: 3             # (grid only) number of draws
      drivetrain.f_v: {random: normal, mean: 1.0e-3, std: 2.0e-4, num: 2}

Random axes: ``uniform`` (``low``/``high`` or ``relative``), ``normal`` (``mean``/``std``, or
``relative`` = std / base), ``loguniform`` (``low``/``high`` > 0); ``per_element: true`` draws one
factor per array element. Each axis has its own generator seeded by (seed, axis name), so adding
an axis leaves the others' draws unchanged.

Results (``DIR`` = ``-o``, default ``runs/sweeps/<name>``): ``DIR/runs/<key>.mcap`` and
``<key>.json`` per variant, ``DIR/results.csv`` (and ``results.parquet`` when pyarrow is present)
with one row per variant, ``DIR/sweep.json`` (which columns are parameters and metrics). A
variant's key is the sha256 of its resolved scenario, the base file's text and its FMUs' sha256:
a rerun skips variants whose record exists (``ok``, and ``failed`` unless ``retry_failed``);
``error`` (the engine failed: a worker died, an FMU was missing) is always retried.

Engine (docs/sweeps.md, Engine): the client reads each FMU once and scatters its bytes to
the workers; a worker writes them to a cache ``$TMPDIR/cosim-sweep-cache/<sha256>/`` (and the
scenario text likewise), runs the variant into a private temporary MCAP, computes the metrics
and returns the MCAP as bytes; the client writes it into ``DIR``. So remote workers need the
project installed, but no files of the client's. The workers of a LocalCluster (this machine)
store the MCAP and the record into ``DIR`` themselves, and the FMUs reach them directly rather
than through the scheduler. Each variant is submitted as soon as it is planned (the workers
start on the first while the client keys the rest).
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from pathlib import Path

from cosim.app.sweep_engines import _Bar, _LazyEngine
from cosim.app.sweep_expand import _expand
from cosim.app.sweep_plan import PlannedVariant, iter_plan
from cosim.app.sweep_records import _load_record, _store
from cosim.app.sweep_schema import Sweep, SweepError, load_sweep
from cosim.app.sweep_table import SweepResult, _write_results
from master.scenario import Problem
from support.folder_lock import FolderBusyError, FolderLock

# the sweep's API, from the modules of its parts
from cosim.app.sweep_engines import dask_client
from cosim.app.sweep_expand import Variant, assignment, axis_points, expand
from cosim.app.sweep_plan import variant_key
from cosim.app.sweep_schema import AxisModel, SweepModel
from cosim.app.sweep_table import read_results
from cosim.app.sweep_task import run_variant, unit_pool, variant_metrics

__all__ = [
    "AxisModel",
    "Sweep",
    "SweepError",
    "SweepInterrupted",
    "SweepModel",
    "SweepResult",
    "Variant",
    "assignment",
    "axis_points",
    "dask_client",
    "expand",
    "load_sweep",
    "read_results",
    "run_sweep",
    "run_variant",
    "unit_pool",
    "variant_key",
    "variant_metrics",
]


def run_sweep(
    sweep: Sweep | str | Path,
    out_dir: str | Path | None = None,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    client=None,
    serial: bool = False,
    fmu_search: list[Path] = (),
    stop_time: float | None = None,
    retry_failed: bool = False,
    progress: bool | None = None,
    reuse_units: bool = True,
) -> SweepResult:
    """Run every variant not done yet and write the results table.

    Engine: ``client`` (a distributed.Client to reuse), else ``scheduler`` (address of a
    running cluster), else a LocalCluster of ``workers`` processes (default: one per core);
    ``serial=True`` runs in this process without Dask. Variants are submitted as they are
    planned; no cluster is started when every variant is already done. ``reuse_units``: each
    process keeps its loaded FMUs between variants (:func:`unit_pool`; False loads them
    afresh for every variant). Raises SweepError / ScenarioError for a bad sweep."""
    from master.run import show_progress

    start = time.perf_counter()
    sweep = sweep if isinstance(sweep, Sweep) else load_sweep(sweep)
    out_dir = Path(out_dir) if out_dir else Path("runs") / "sweeps" / sweep.model.name
    fmu_search = [Path(p) for p in fmu_search]
    base_file, variants = _expand(sweep, fmu_search, stop_time)
    try:
        lock = FolderLock(out_dir)
    except FolderBusyError:
        raise SweepError(
            [
                Problem(
                    "-o",
                    None,
                    str(out_dir),
                    "another sweep is writing into "
                    "this folder now (it is locked): wait for it, or choose "
                    "another -o",
                )
            ]
        ) from None
    with lock:  # held until the table is written
        text = base_file.text
        records: dict[str, dict] = {}
        planned, seen = [], set()
        bar = _Bar(sweep.model.name, progress if progress is not None else show_progress())

        ctrl_c = _CtrlC()

        def on_done(item: PlannedVariant, record: dict, stored: bool = False) -> None:
            records[item.key] = record if stored else _store(out_dir, item.short, record)
            bar.advance(record)
            ctrl_c.check()

        engine = _LazyEngine(
            sweep, text, on_done, out_dir, serial, client, scheduler, workers, reuse_units
        )
        interrupted = False
        try:
            with ctrl_c, engine:
                for item in iter_plan(sweep, variants, fmu_search, base_file):
                    planned.append(item)
                    if item.key in seen:
                        continue
                    seen.add(item.key)
                    record = _known_record(out_dir, item, retry_failed)
                    if record is None:
                        bar.expect(1)
                        engine.submit(item)
                    else:
                        records[item.key] = record
                    ctrl_c.check()
                engine.finish()
        except KeyboardInterrupt:
            interrupted = True
            # the table lists every variant: those not planned yet are planned now (an interrupt
            # inside the plan's generator ended it)
            with contextlib.suppress(KeyboardInterrupt):
                planned.extend(iter_plan(sweep, variants[len(planned) :], fmu_search, base_file))
        finally:
            bar.close()
            _stored_meanwhile(out_dir, planned, records)
            result = _write_results(
                sweep,
                out_dir,
                planned,
                records,
                engine.submitted,
                time.perf_counter() - start,
                "interrupted" if interrupted else "not run",
            )
        if interrupted:
            raise SweepInterrupted(result)
        return result


class _CtrlC:
    """Ctrl-C during a sweep, outside a variant's run (which takes it itself; SIGTERM: the
    same, by master.run.terminate_as_interrupt): the KeyboardInterrupt Python raises,
    remembered, so that one raised where Python drops it (in a finalizer: "Exception ignored
    in ...") still stops the sweep after the variant. A context that installs it (main thread
    only: elsewhere signals do not arrive)."""

    def __init__(self):
        self.pressed = False
        self.previous = None

    def __call__(self, signum, frame) -> None:
        self.pressed = True
        raise KeyboardInterrupt

    def check(self) -> None:
        if self.pressed:
            raise KeyboardInterrupt

    def __enter__(self) -> "_CtrlC":
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGINT, self)
        return self

    def __exit__(self, *exc) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a sweep: ``result`` is its table as far as it got (the variants not
    finished have status error, reason interrupted, and run when the sweep runs again)."""

    def __init__(self, result: "SweepResult"):
        super().__init__("sweep interrupted")
        self.result = result


def _stored_meanwhile(out_dir: Path, planned: list[PlannedVariant], records: dict) -> None:
    """Add the records of variants that workers stored in the sweep folder but the client has
    not collected (the sweep stopped before it did)."""
    for item in planned:
        if item.key not in records and (record := _load_record(out_dir, item)) is not None:
            records[item.key] = record


def _known_record(out_dir: Path, item: PlannedVariant, retry_failed: bool) -> dict | None:
    """The record of a variant that needs no run (done before, or failed in planning), else
    None."""
    old = _load_record(out_dir, item)
    if old is not None and (old["status"] == "ok" or not retry_failed):
        return {**old, "reused": True}
    if item.status == "failed":
        return _store(
            out_dir, item.short, {"key": item.key, "status": "failed", "reason": item.reason}
        )
    if item.status == "error":
        return {"key": item.key, "status": "error", "reason": item.reason}
    return None
