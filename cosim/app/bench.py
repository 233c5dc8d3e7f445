"""``cosim bench``: wall times against the paper's Tables 2-4, the twin's real-time factor, and
the master's cost per FMU call. Medians of several runs; the machine is stated. Times are
printed and written to JSON; no test asserts them.

1. The paper's experiments (the functions of :mod:`cosim.app.paper`): the circle by closed-form
   and by iterative IK (Table 2), the Eq. 22 forward dynamics by each method (Table 3, the
   paper's case without rotors), the Eq. 23 inverse-dynamics control by each method
   (Table 4); our wall time, the paper's (robot.paper["timings_s"]) and the ratio, and the
   same for this process's CPU time (which other jobs on a shared machine hardly change).
2. The full twin: paper_ctc_twin (averaged inverters) and twin_ctc_switching (switching
   inverters), real-time factor = simulated time / the master's stepping-loop wall time (the
   run's own timing, :attr:`master.run.RunSummary.real_time_factor`), with each unit's share;
   beside it the recorded run (the loop and the wait until its recorder's writer thread has
   written every step), the bare loop (the same units without the recorder, no observer
   reading an output) and the recording's cost per step, runs alternated.
3. The master's overhead: (a) the raw calls of :class:`master.fmu.FmuUnit` from Python (one
   batched fmi2SetReal, fmi2DoStep, one batched fmi2GetReal) on a trivial unit, the C drives
   FMU in ``ideal`` fidelity; (b) a scenario of that trivial unit alone, 10 kHz, run by the
   master with recording, by the native (C) stepping loop and by the Python one: the
   stepping-loop time per FMI call and per step, and the master's own share per step (loop
   wall minus the unit's fmi2DoStep time: scheduling, routing, set/get, finiteness checks and
   the MCAP recorder). For the twin, the same share per base step is in section 2.
"""

from __future__ import annotations

import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from support.atomic import write_text

TWIN_SCENARIOS = ("paper_ctc_twin", "twin_ctc_switching")


def _median(values) -> float:
    return float(statistics.median(values))


# ---- 1. the paper's experiments ---------------------------------------------------------------


def paper_timings(repeats: int = 3, quick: bool = False, robot=None) -> list[dict]:
    """Median over ``repeats`` of each Table 2-4 experiment's wall time (scaled to the paper's
    horizon when ``quick`` shortens it, as :func:`cosim.app.paper.timing_table` does)."""
    from cosim.app.paper import (
        Results,
        Settings,
        circle_experiment,
        forward_experiment,
        inverse_experiment,
        timing_table,
    )
    from cosim.robot import load_robot

    robot = robot or load_robot()
    settings = Settings.quick() if quick else Settings()
    settings.circle_tolerances = (min(settings.circle_tolerances),)  # the timed case only
    runs = []
    for _ in range(repeats):
        res = Results()
        res.circle = circle_experiment(robot, settings)
        res.forward = forward_experiment(robot, settings)
        res.inverse = inverse_experiment(robot, settings)
        runs.append(timing_table(robot, res, settings))
    rows = []
    for i, row in enumerate(runs[0]):
        ours = [run[i]["ours_s"] for run in runs]
        cpu = _median(run[i]["ours_cpu_s"] for run in runs)
        median = _median(ours)
        rows.append(
            {
                "table": row["table"],
                "experiment": row["experiment"],
                "ours_s": median,
                "ours_runs_s": ours,
                "paper_s": row["paper_s"],
                "ratio": median / row["paper_s"],
                "ours_cpu_s": cpu,
                "cpu_ratio": cpu / row["paper_s"],
            }
        )
    return rows


# ---- 2. the full twin -------------------------------------------------------------------------


def twin_real_time(
    scenarios=TWIN_SCENARIOS,
    repeats: int = 3,
    stop_time: float | None = None,
    workdir: Path | None = None,
) -> list[dict]:
    """Real-time factor of each scenario (median over ``repeats`` runs of the master)."""
    from cosim.app.locations import fmu_search
    from cosim.app.verify import scenario_path
    from master.run import run_scenario

    rows = []
    with tempfile.TemporaryDirectory(prefix="cosim_bench_") as tmp:
        work = Path(workdir) if workdir else Path(tmp)
        for name in scenarios:
            summaries, bare = [], []
            for _ in range(repeats):  # alternated: the load changes over the runs
                summaries.append(
                    run_scenario(
                        scenario_path(name),
                        work / f"{name}.mcap",
                        stop_time=stop_time,
                        fmu_search=fmu_search(),
                        progress=False,
                    )
                )
                bare.append(bare_loop_s(scenario_path(name), stop_time))
            loop = [s.wall_loop_s for s in summaries]
            recorded = [s.wall_recorded_s for s in summaries]
            k = int(np.argsort(loop)[len(loop) // 2])  # the median run's breakdown
            s = summaries[k]
            base_steps = max(s.steps.values())
            rows.append(
                {
                    "wall_recorded_s": _median(recorded),
                    "wall_recorded_runs_s": recorded,
                    "wall_bare_s": _median(bare),
                    "wall_bare_runs_s": bare,
                    "recorded_us_per_step": _median(recorded) / base_steps * 1e6,
                    "bare_us_per_step": _median(bare) / base_steps * 1e6,
                    "recorded_over_bare": _median(recorded) / _median(bare),
                    "scenario": s.scenario,
                    "simulated_s": s.simulated_s,
                    "wall_loop_s": _median(loop),
                    "wall_loop_runs_s": loop,
                    "real_time_factor": s.simulated_s / _median(loop),
                    "per_unit_s": s.per_unit_s,
                    "do_step_s": s.do_step_s,
                    "master_s": s.master_s,
                    "master_us_per_step": s.master_s / base_steps * 1e6,
                    "steps": s.steps,
                    "fmi_calls": s.fmi_calls,
                }
            )
    return rows


def bare_loop_s(path: Path, stop_time: float | None = None) -> float:
    """The stepping-loop wall time of a scenario's units without the recorder (no observer
    reads an output: the loop fetches only the routed ones)."""
    from cosim.app.locations import fmu_search
    from master.fmu import FmuUnit
    from master.observer import Observer
    from master.scenario import load_scenario, to_ns
    from master.schedule import Simulation
    from master.system import require_system

    class ReadsNothing(Observer):
        def reads(self, sim):
            return {}

    overrides = [f"stop_time={stop_time!r}"] if stop_time is not None else []
    scenario = load_scenario(path, overrides)
    system = require_system(scenario, list(fmu_search()), [])
    units = {name: FmuUnit(system.descriptions[name], name) for name in scenario.model.units}
    sim = Simulation(system, units, [ReadsNothing()])
    try:
        sim.initialize(scenario.model.stop_time)
        sim.run(to_ns(scenario.model.stop_time))
        return sim.timing.wall_loop_s
    finally:
        sim.close()


# ---- 3. the master's overhead -----------------------------------------------------------------

_TRIVIAL = """\
name: trivial_drives
description: one trivial unit (ideal drives, a clip per axis) stepped at 10 kHz
stop_time: {stop_time}
units:
  drives:
    fmu: {fmu}
    step: 1.0e-4
    parameters: {{fidelity: ideal}}
    inputs: {{tau_m_ref: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1], theta_m: [0, 0, 0, 0, 0, 0],
              omega_m: [0, 0, 0, 0, 0, 0]}}
"""


def _drives_fmu() -> Path:
    from cosim.app.locations import fmu_search

    for folder in fmu_search():
        if (folder / "drives.fmu").is_file():
            return folder / "drives.fmu"
    raise FileNotFoundError("drives.fmu not found: run `cosim build`")


def raw_call_overhead(calls: int = 20000, repeats: int = 5) -> dict:
    """Microseconds per FmuUnit.set_inputs / do_step / get_outputs on the C drives FMU in
    ideal fidelity (18 inputs, 101 outputs, a clip per axis inside): the cost of the master's
    FMI call path itself."""
    from master.fmu import FmuDescription, FmuUnit

    unit = FmuUnit(FmuDescription(_drives_fmu()), "drives")
    try:
        unit.instantiate()
        unit.setup_experiment(0.0, None)
        unit.set_value("fidelity", "ideal")
        unit.enter_initialization_mode()
        unit.exit_initialization_mode()
        desc = unit.desc
        unit.prepare_io(
            [v.name for v in desc.of_causality("output")],
            [v.name for v in desc.of_causality("input")],
        )
        unit.inputs[:] = 0.1
        out = {}
        h = 1e-4
        for name, call in (("set_inputs", unit.set_inputs), ("get_outputs", unit.get_outputs)):
            out[name] = _median(_time_calls(call, calls) for _ in range(repeats))
        t = [0.0]

        def step():
            unit.do_step(t[0], h)
            t[0] += h

        out["do_step"] = _median(_time_calls(step, calls) for _ in range(repeats))
        out["inputs"], out["outputs"] = len(unit.inputs), len(unit.outputs)
        return out
    finally:
        unit.terminate()
        unit.free()


def _time_calls(call, calls: int) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        call()
    return (time.perf_counter() - start) / calls * 1e6


def master_overhead(stop_time: float = 1.0, repeats: int = 3, engines=("native", "python")) -> dict:
    """The master's stepping-loop time for one trivial unit at 10 kHz, with the MCAP recorder
    (median of ``repeats``), per engine."""
    from master.run import run_scenario

    out = {}
    with tempfile.TemporaryDirectory(prefix="cosim_bench_") as tmp:
        path = Path(tmp) / "trivial.yaml"
        path.write_text(_TRIVIAL.format(stop_time=stop_time, fmu=_drives_fmu()))
        for engine in engines:
            summaries = [
                run_scenario(path, Path(tmp) / "trivial.mcap", progress=False, engine=engine)
                for _ in range(repeats)
            ]
            loop = _median(s.wall_loop_s for s in summaries)
            master = _median(s.master_s for s in summaries)
            calls = summaries[0].fmi_calls
            steps = sum(summaries[0].steps.values())
            out[engine] = {
                "steps": steps,
                "fmi_calls": calls,
                "wall_loop_s": loop,
                "master_s": master,
                "us_per_call": loop / calls * 1e6,
                "us_per_step": loop / steps * 1e6,
                "master_us_per_step": master / steps * 1e6,
            }
    return out


# ---- all of it ----------------------------------------------------------------------------------


def bench(
    repeats: int = 3,
    quick: bool = False,
    stop_time: float | None = None,
    json_path: Path | None = None,
    progress=None,
) -> dict:
    from cosim.app.paper import machine_info

    from support.pyspeed import python_speed_us

    say = progress or (lambda message: None)
    results = {"machine": machine_info(), "repeats": repeats, "quick": quick}
    results["python_speed_us_before"] = python_speed_us()
    say("paper experiments (Tables 2-4) ...")
    results["paper"] = paper_timings(repeats, quick)
    say("full twin real-time factor ...")
    results["twin"] = twin_real_time(repeats=repeats, stop_time=stop_time)
    say("master overhead ...")
    results["fmu_call"] = raw_call_overhead()
    results["master"] = master_overhead(stop_time=0.2 if quick else 1.0, repeats=repeats)
    results["python_speed_us_after"] = python_speed_us()
    results["note"] = (
        "medians of the repeats; the paper's times are Simulink on a machine it "
        "does not state; this machine's cores are shared, so times are noisy; Python speed: "
        "a fixed pure-Python loop (support/pyspeed.py), us, larger is slower"
    )
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        write_text(json_path, json.dumps(results, indent=2))
    return results


def print_bench(results: dict, console) -> None:
    from cosim.app.tables import right_aligned

    m = results["machine"]
    console.print(
        right_aligned(
            f"Wall times vs the paper's Tables 2-4, median of {results['repeats']} "
            f"(here: {m['cpu']}, {m['cores']} cores, Python {m['python']})",
            (
                "table",
                "experiment",
                "ours [s]",
                "paper [s]",
                "ours / paper",
                "ours CPU [s]",
                "CPU / paper",
            ),
            (
                (
                    r["table"],
                    r["experiment"],
                    f"{r['ours_s']:.3g}",
                    f"{r['paper_s']:.2f}",
                    f"{r['ratio']:.2g}",
                    f"{r['ours_cpu_s']:.3g}",
                    f"{r['cpu_ratio']:.2g}",
                )
                for r in results["paper"]
            ),
        )
    )
    console.print(
        right_aligned(
            "The full twin: real-time factor (simulated time / stepping-loop wall time)",
            (
                "scenario",
                "simulated [s]",
                "loop wall [s]",
                "real-time factor",
                "master [us/step]",
                "doStep per unit [s]",
            ),
            (
                (
                    r["scenario"],
                    f"{r['simulated_s']:g}",
                    f"{r['wall_loop_s']:.2f}",
                    f"{r['real_time_factor']:.2f}x",
                    f"{r['master_us_per_step']:.1f}",
                    ", ".join(f"{u} {s:.2f}" for u, s in r["do_step_s"].items()),
                )
                for r in results["twin"]
            ),
        )
    )
    console.print(
        right_aligned(
            "Recording every signal: the recorded run (loop + the writer's end), the bare "
            "loop (no recorder), the recording's cost",
            (
                "scenario",
                "cosim run [us/step]",
                "bare loop [us/step]",
                "recording [us/step]",
                "run / bare",
            ),
            (
                (
                    r["scenario"],
                    f"{r['recorded_us_per_step']:.1f}",
                    f"{r['bare_us_per_step']:.1f}",
                    f"{r['recorded_us_per_step'] - r['bare_us_per_step']:.1f}",
                    f"{r['recorded_over_bare']:.2f}",
                )
                for r in results["twin"]
            ),
        )
    )
    console.print(
        f"Python speed (support/pyspeed.py, larger is slower): "
        f"{results['python_speed_us_before']:.0f} us before, "
        f"{results['python_speed_us_after']:.0f} us after"
    )
    f = results["fmu_call"]
    console.print(
        f"FMU call path from Python (C drives FMU, ideal; {f['inputs']} inputs, "
        f"{f['outputs']} outputs): set_inputs {f['set_inputs']:.1f} us, do_step "
        f"{f['do_step']:.1f} us, get_outputs {f['get_outputs']:.1f} us per call"
    )
    for engine, s in results["master"].items():
        console.print(
            f"master loop ({engine}) with that one unit at 10 kHz, recording: "
            f"{s['us_per_call']:.1f} us per FMI call, {s['us_per_step']:.1f} us per "
            f"step, of which the master's own {s['master_us_per_step']:.1f} us "
            f"({s['fmi_calls']} calls)"
        )
    console.print(results["note"])


def run_bench(
    repeats: int = 3,
    quick: bool = False,
    stop_time: float | None = None,
    json_path: str | None = "runs/bench.json",
) -> int:
    import sys

    from rich.console import Console

    from cosim.app.locations import build_stale_fmus

    build_stale_fmus()
    results = bench(
        repeats,
        quick,
        stop_time,
        json_path,
        progress=lambda m: print(m, file=sys.stderr, flush=True),
    )
    print_bench(results, Console(width=150))
    if json_path:
        print(f"results: {json_path}")
    return 0
