"""The task of one variant, run on a worker or in this process: FMUs from the worker's
cache, the run into a private MCAP, its metrics."""

from __future__ import annotations

import os
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np

from cosim.app.sweep_expand import assignment
from cosim.app.sweep_plan import _sha256_bytes
from cosim.app.sweep_records import _store
from cosim.app.sweep_schema import CACHE_DIR_NAME
from master.scenario import ScenarioError


def _cache_file(sha: str, name: str, data: bytes) -> Path:
    """``$TMPDIR/cosim-sweep-cache/<sha>/<name>``, written once (atomically) per machine."""
    folder = Path(tempfile.gettempdir()) / CACHE_DIR_NAME / sha
    target = folder / name
    if not target.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        partial = folder / f".{name}.{uuid.uuid4().hex}.part"
        partial.write_bytes(data)
        os.replace(partial, target)
    return target


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return "local"


_UNIT_POOL = None  # this process's master.pool.UnitPool: the loaded FMUs kept between variants


def unit_pool():
    """The pool of loaded FMU instances that the variants run in this process (a Dask worker,
    or the client for a serial sweep) share: each variant after the first of a scenario resets
    the units (fmi2Reset) instead of loading and instantiating them (master.pool)."""
    global _UNIT_POOL
    if _UNIT_POOL is None:
        from master.pool import UnitPool

        _UNIT_POOL = UnitPool()
    return _UNIT_POOL


def run_variant(job: dict, scenario_text: str, fmus: dict[str, tuple[str, str, bytes]]) -> dict:
    """Run one variant; returns its record (status, reason, run figures, metrics) with the MCAP
    as ``mcap_bytes``, or, when ``job["out_dir"]`` is set (the sweep folder, on a file system
    this process shares with the client), with both stored there (:func:`_store`). ``job``:
    key, overrides, scenario_file (base file name), scenario_label (its path on the client, for
    messages), out_dir; ``fmus``: unit -> (sha256, file name, bytes)."""
    from master.run import run_scenario
    from master.schedule import SimulationError

    start = time.perf_counter()
    scenario = _cache_file(
        _sha256_bytes(scenario_text.encode()), job["scenario_file"], scenario_text.encode()
    )
    fmu_overrides = [
        assignment(f"{unit}.fmu", str(_cache_file(sha, name, data)))
        for unit, (sha, name, data) in fmus.items()
    ]
    record = {"key": job["key"], "status": "ok", "reason": "", "worker": _worker_name()}
    with tempfile.TemporaryDirectory(prefix="cosim-variant-") as tmp:
        output = Path(tmp) / "run.mcap"
        summary = None
        try:
            summary = run_scenario(
                scenario,
                output,
                job["overrides"] + fmu_overrides,
                progress=False,
                pool=unit_pool() if job.get("reuse_units", True) else None,
            )
        except ScenarioError as exc:
            record["status"], record["reason"] = "failed", str(exc)
        except SimulationError as exc:
            if exc.interrupted:  # Ctrl-C (a serial sweep): the sweep stops, no result
                raise KeyboardInterrupt from None
            record["status"], record["reason"] = "failed", str(exc)
            summary = getattr(exc, "summary", None)
        record["reason"] = record["reason"].replace(str(scenario), job["scenario_label"])
        if summary is not None:
            record.update(
                simulated_s=summary.simulated_s,
                wall_s=summary.wall_total_s,
                wall_loop_s=summary.wall_loop_s,
                rtf=summary.real_time_factor,
            )
        if record["status"] == "ok":
            record["metrics"] = variant_metrics(output)
        record["mcap_bytes"] = output.read_bytes() if output.is_file() else b""
    record["task_s"] = time.perf_counter() - start
    if job.get("out_dir"):
        record = _store(Path(job["out_dir"]), job["key"][:16], record)
    if summary is not None and summary.interrupt_pending:  # a serial sweep: this one is done
        raise KeyboardInterrupt  # (and stored, when out_dir is given), the sweep stops
    return record


def variant_metrics(mcap: str | Path) -> dict[str, float]:
    """Metrics of a run from its MCAP (at the recorded rate):

    - ``err_max[j]``, ``err_rms[j]``: max |e_j| and sqrt(mean(e_j^2)) of the controller's
      tracking error ``err`` [rad] over the recorded samples, j = 1..6;
    - ``i_q_peak[j]`` [A], ``tau_m_peak[j]`` [N*m]: max |i_q|, max |tau_m| of the drives unit
      (the unit recording both);
    - ``e_dc`` [J]: the drives' DC-bus energy at the last sample.
    Signals a scenario does not record are left out."""
    from master.mcap_info import find_unit_channels

    control, drives = (
        None if channel is None else channel[1]
        for channel in find_unit_channels(mcap, ("err",), ("i_q", "tau_m"))
    )
    metrics: dict[str, float] = {}

    def per_joint(name: str, values: np.ndarray) -> None:
        for j, v in enumerate(np.atleast_1d(values), start=1):
            metrics[f"{name}[{j}]"] = float(v)

    if control is not None:
        err = np.asarray(control["err"], dtype=float).reshape(len(control["err"]), -1)
        if len(err):
            per_joint("err_max", np.max(np.abs(err), axis=0))
            per_joint("err_rms", np.sqrt(np.mean(err**2, axis=0)))
    if drives is not None:
        if len(drives["i_q"]):
            per_joint("i_q_peak", np.max(np.abs(drives["i_q"]), axis=0))
            per_joint("tau_m_peak", np.max(np.abs(drives["tau_m"]), axis=0))
        if "e_dc" in drives and len(drives["e_dc"]):
            last = np.atleast_1d(drives["e_dc"][-1])
            if last.size == 1:
                metrics["e_dc"] = float(last[0])
            else:
                per_joint("e_dc", last)
    return metrics
