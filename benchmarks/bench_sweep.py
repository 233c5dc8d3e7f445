"""Sweep throughput on Dask (LocalCluster, one single-threaded worker process per core) against
running the same variants one after another in one process, and the engine's cost per variant.

Variants: the Figure 16 scenario (computed torque on the full twin, scenarios/paper_ctc_twin.yaml,
the C drives unit, averaged) with Kp stepped over N values.

- serial: for each variant run_scenario + the sweep's metrics, in this process (the code path of
  `cosim run`, after one warm-up pass over the 1-step variants so imports are not counted) -
  what a user does without the sweep engine;
- dask: run_sweep (planning and keys, FMUs shipped, each variant's MCAP and record stored, the
  table) on a LocalCluster started once (its start-up is printed apart), into a fresh folder
  each repeat (else everything would be skipped), after the same warm-up on the workers;
- each repeat runs serial then Dask back to back, so both see about the same load of other
  work on the machine; the speed-up is the median of the repeats' ratios. Besides wall time,
  CPU seconds are counted: serial = this thread's; Dask = every thread of this process (client,
  scheduler, nannies) and of the workers. CPU per variant hardly depends on that load, and
  serial CPU / Dask CPU is the engine's efficiency (x cores = the speed-up on idle cores);
- set-up: short variants (default 12 of 2 ms) by the serial engine, each variant loading its FMUs
  afresh (``reuse_units=False``, before) and in the units the process keeps between variants
  (fmi2Reset and the parameters set again, the default, after), alternating, in one run:
  variants per second and the median ``wall_s`` (run_scenario's whole time) per variant;
- overhead: 1-step variants (stop time = one step: a run's set-up, no stepping) on a one-worker
  LocalCluster against the same serially: (Dask - serial) / variants = what the engine adds per
  variant (planning and keys, scheduling, shipping the FMUs, the worker's FMU cache, storing
  the results, Dask's housekeeping).

    python benchmarks/bench_sweep.py [--variants 8] [--stop-time 0.5] [--repeats 5] [--workers N]
        [--setup-variants 12] [--setup-stop-time 0.002]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

try:
    import cosim  # noqa: F401
except ImportError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import dask

from cosim.app.sweep import dask_client, expand, load_sweep, run_sweep, unit_pool, variant_metrics
from fmu_sources.build import build_all
from machine import machine_info, run_main
from master.run import run_scenario
from cosim.app.locations import SCENARIO_DIR

ROOT = Path(__file__).resolve().parents[1]
UNITS = ["mechanics", "drivetrain", "controller", "drives"]


def prepare(folder: Path) -> tuple[Path, Path, str]:
    """(FMU folder, base scenario, drives unit used) built into ``folder``."""
    fmus = folder / "fmus"
    build_all(fmus, names=UNITS)
    text = (SCENARIO_DIR / "paper_ctc_twin.yaml").read_text()
    drives = "drives.fmu (C, averaged inverter)"
    scenario = folder / "base.yaml"
    scenario.write_text(text)
    return fmus, scenario, drives


def sweep_file(folder: Path, scenario: Path, n: int, stop_time: float, tag: str) -> Path:
    path = folder / f"sweep_{tag}.yaml"
    path.write_text(
        f"name: bench_{tag}\nscenario: {scenario}\nstop_time: {stop_time!r}\n"
        f"axes:\n  controller.kp: {{range: [50.0, 200.0], num: {n}}}\n"
    )
    return path


def _cpu_of(pids) -> float:
    """CPU seconds (user + system, all threads) of the processes ``pids``."""
    import psutil

    total = 0.0
    for pid in set(pids):
        times = psutil.Process(pid).cpu_times()
        total += times.user + times.system
    return total


def serial(scenario: Path, sweep: Path, fmus: Path, folder: Path) -> tuple[float, float]:
    """(wall s, CPU s of this thread) of the sweep's variants run one after another here."""
    variants = expand(load_sweep(sweep), [fmus])
    wall, cpu = time.perf_counter(), time.thread_time()
    for v in variants:
        out = folder / f"serial_{v.index}.mcap"
        run_scenario(scenario, out, v.overrides, fmu_search=[fmus], progress=False)
        variant_metrics(out)
    return time.perf_counter() - wall, time.thread_time() - cpu


class DaskSweeps:
    """Sweeps on one cluster, timed in wall and in CPU seconds of every process involved: this
    one (client; a LocalCluster's scheduler and nannies run here too) and the workers."""

    def __init__(self, client, fmus: Path, folder: Path):
        self.client, self.fmus, self.folder, self.count = client, fmus, folder, 0
        self.pids = {os.getpid(), *client.run(os.getpid).values()}

    def __call__(self, sweep: Path) -> tuple[float, float, list]:
        self.count += 1
        cpu0 = _cpu_of(self.pids)
        result = run_sweep(
            sweep,
            self.folder / f"dask_{self.count}",
            client=self.client,
            fmu_search=[self.fmus],
            progress=False,
        )
        cpu = _cpu_of(self.pids) - cpu0
        assert result.count("ok") == len(result.rows), [r["reason"] for r in result.rows]
        return result.wall_s, cpu, result.rows


def setup_cost(
    scenario: Path, fmus: Path, folder: Path, n: int, stop_time: float, repeats: int
) -> None:
    """Serial sweeps of ``n`` short variants, fresh units vs kept units, alternating."""
    sweep = sweep_file(folder, scenario, n, stop_time, "setup")
    walls = {False: [], True: []}
    per_variant = {False: [], True: []}
    cpus = {False: [], True: []}
    for i in range(repeats + 1):  # the first pair warms up (imports, page cache, the pool)
        for reuse in (False, True):
            unit_pool().clear()
            if reuse:  # the pool as a sweep process has it after its first variant
                run_sweep(
                    sweep,
                    folder / f"setup_warm_{i}",
                    serial=True,
                    fmu_search=[fmus],
                    progress=False,
                )
            cpu = time.process_time()
            result = run_sweep(
                sweep,
                folder / f"setup_{reuse}_{i}",
                serial=True,
                fmu_search=[fmus],
                progress=False,
                reuse_units=reuse,
            )
            cpu = time.process_time() - cpu
            assert result.count("ok") == n, [r["reason"] for r in result.rows]
            if i:
                walls[reuse].append(result.wall_s)
                cpus[reuse].append(cpu / n)
                per_variant[reuse] += [r["wall_s"] for r in result.rows]
    unit_pool().clear()
    print(
        f"set-up cost: {n} variants of {stop_time * 1e3:g} ms, serial engine, {repeats} "
        "alternating repeats (load average " + _load() + ")"
    )
    for reuse, label in (
        (False, "before: FMUs loaded per variant"),
        (True, "after: units kept (fmi2Reset)"),
    ):
        total = statistics.median(walls[reuse])
        print(
            f"  {label:34s} {n / total:7.1f} variants/s, median wall_s per variant "
            f"{statistics.median(per_variant[reuse]) * 1e3:6.1f} ms, CPU per variant "
            f"{statistics.median(cpus[reuse]) * 1e3:6.1f} ms (sweep included)"
        )


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", type=int, default=8)
    parser.add_argument("--stop-time", type=float, default=0.5, help="simulated s per variant")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    parser.add_argument("--setup-variants", type=int, default=12)
    parser.add_argument("--setup-stop-time", type=float, default=0.002)
    args = parser.parse_args()
    print(machine_info(f"dask {dask.__version__}", f"load average {_load()}"))
    n, workers, med = args.variants, args.workers, statistics.median
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        folder = Path(tmp)
        fmus, scenario, drives = prepare(folder)
        print(
            f"{n} variants of paper_ctc_twin ({args.stop_time:g} s simulated each, drives: "
            f"{drives}), {workers} workers, medians of {args.repeats} repeats of serial then "
            "Dask back to back",
            flush=True,
        )
        setup_cost(scenario, fmus, folder, args.setup_variants, args.setup_stop_time, args.repeats)
        full = sweep_file(folder, scenario, n, args.stop_time, "full")
        tiny = sweep_file(folder, scenario, n, 1e-3, "tiny")
        serial(scenario, tiny, fmus, folder)  # warm-up: imports, page cache
        start = time.perf_counter()
        with dask_client(workers=workers) as client:
            startup = time.perf_counter() - start
            sweeps = DaskSweeps(client, fmus, folder)
            sweeps(tiny)  # warm-up: each worker imports the project once
            s_full, d_full = [], []
            for i in range(args.repeats):
                load = os.getloadavg()[0]
                s_full.append(serial(scenario, full, fmus, folder))
                d_full.append(sweeps(full)[:2])
                (sw, sc), (dw, dc) = s_full[-1], d_full[-1]
                print(
                    f"  repeat {i + 1}: load {load:4.2f}; serial {sw:6.2f} s, Dask {dw:6.2f} s"
                    f" = {sw / dw:4.2f}x; CPU per variant {sc / n:.3f} s / {dc / n:.3f} s",
                    flush=True,
                )
        with dask_client(workers=1) as client:
            sweeps = DaskSweeps(client, fmus, folder)
            sweeps(tiny)
            s_tiny, d_tiny, extras = [], [], []
            for _ in range(args.repeats):
                s_tiny.append(serial(scenario, tiny, fmus, folder))
                wall, cpu, rows = sweeps(tiny)
                d_tiny.append((wall, cpu))
                extras += [row["task_s"] - row["wall_s"] for row in rows]

    (sw, sc), (dw, dc) = [
        tuple(med(x[i] for x in runs) for i in (0, 1)) for runs in (s_full, d_full)
    ]
    ratios = [s[0] / d[0] for s, d in zip(s_full, d_full)]
    print(f"LocalCluster start-up ({workers} workers): {startup:8.2f} s (once per sweep)")
    print(
        f"serial, one process:     {sw:7.2f} s wall = {n / sw:5.2f} variants/s; "
        f"{sc / n:.3f} CPU s per variant"
    )
    print(
        f"Dask, {workers} workers:         {dw:7.2f} s wall = {n / dw:5.2f} variants/s; "
        f"{dc / n:.3f} CPU s per variant (client + scheduler + workers)"
    )
    print(
        f"speed-up (wall):         {med(ratios):7.2f}x   (median of the repeats' ratios "
        f"{', '.join(f'{r:.2f}' for r in ratios)}; ideal {workers}x)"
    )
    print(
        f"CPU efficiency of Dask:  {sc / dc:7.2f}    -> on {workers} idle cores: "
        f"{workers * sc / dc:.2f}x"
    )
    (tw, tc), (ew, ec) = [
        tuple(med(x[i] for x in runs) for i in (0, 1)) for runs in (s_tiny, d_tiny)
    ]
    print(
        f"1-step variants, serial:           {tw / n * 1e3:7.1f} ms wall, "
        f"{tc / n * 1e3:6.1f} ms CPU per variant"
    )
    print(
        f"1-step variants, Dask, 1 worker:   {ew / n * 1e3:7.1f} ms wall, "
        f"{ec / n * 1e3:6.1f} ms CPU per variant"
    )
    print(
        f"engine overhead per variant:       {(ew - tw) / n * 1e3:7.1f} ms wall, "
        f"{(ec - tc) / n * 1e3:6.1f} ms CPU (on the worker beyond run_scenario: "
        f"{med(extras) * 1e3:.1f} ms)"
    )
    print(f"load average after: {_load()}")


if __name__ == "__main__":
    run_main(main)
