"""Cost of one co-simulation step of the drivetrain units: the C FMUs (fmu_sources/drivetrain)
against the Python slaves (fmu_sources/drivetrain.py through the Python front end), rigid and
elastic, through fmpy's raw function pointers (as the master calls them).

Per 1 ms step the master calls a drivetrain twice: its own step (one batched fmi2SetReal of
the 18 inputs tau_m, q, qd; fmi2DoStep; one batched fmi2GetReal of all 39 outputs) and, after
the mechanics stepped, a refresh (fmi2SetReal of q, qd; fmi2GetReal of tau_j, dtau_dq,
dtau_dqd: the direct feedthrough recomputes them). Both are timed, with new input values every
step (made before the timed loop), and reported as microseconds per call, median of the repeats.
"floor" is the cost of three fmi2GetReal calls of one value with nothing to recompute: what
ctypes and the call itself cost, whatever the unit does.

    python benchmarks/bench_drivetrain.py [--steps 2000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import ctypes
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fmpy import extract, read_model_description  # noqa: E402

from fmu_sources import drivetrain  # noqa: E402
from fmu_sources.build import build_fmu  # noqa: E402
from machine import machine_info, run_main, started_fmu2  # noqa: E402
from master.fmi2 import fmi2_functions  # noqa: E402

N = 6
H = 1e-3


def vector_refs(refs: dict[str, int], *bases: str) -> list[int]:
    return [refs[f"{base}[{i}]"] for base in bases for i in range(1, N + 1)]


def inputs(n_steps: int) -> np.ndarray:
    """(n_steps, 18): tau_m N*m, q rad, qd rad/s of a moving arm, through standstill."""
    t = np.arange(n_steps)[:, None] * H
    w = np.array([3.0, 5.0, 7.0, 11.0, 13.0, 17.0])
    tau_m = np.array([1.0, -1.5, 0.8, 0.3, -0.2, 0.1]) * (1.0 + 0.5 * np.sin(9.0 * t))
    return np.hstack([tau_m, 0.5 * np.sin(w * t), 0.5 * w * np.cos(w * t)])


def run(fmu_dir: str, md, n_steps: int) -> tuple[float, float, float]:
    """Seconds per (set inputs + doStep + get outputs), per (set q, qd + get slopes) and per
    three fmi2GetReal calls of one value (the floor)."""
    refs = {v.name: v.valueReference for v in md.modelVariables}
    fmu = started_fmu2(
        fmu_dir, md, md.coSimulation.modelIdentifier, "bench", "friction_model", "stribeck"
    )
    raw, component = fmi2_functions(fmu.dll), fmu.component
    set_real, get_real, do_step = raw["fmi2SetReal"], raw["fmi2GetReal"], raw["fmi2DoStep"]
    in_refs = vector_refs(refs, "tau_m", "q", "qd")
    out_refs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    refresh_in, refresh_out = (
        vector_refs(refs, "q", "qd"),
        vector_refs(refs, "tau_j", "dtau_dq", "dtau_dqd"),
    )
    in_vr = (ctypes.c_uint * len(in_refs))(*in_refs)
    out_vr = (ctypes.c_uint * len(out_refs))(*out_refs)
    out_values = (ctypes.c_double * len(out_refs))()
    r_in_vr = (ctypes.c_uint * len(refresh_in))(*refresh_in)
    r_out_vr = (ctypes.c_uint * len(refresh_out))(*refresh_out)
    r_out_values = (ctypes.c_double * len(refresh_out))()
    u = inputs(n_steps + 1)
    in_values = [(ctypes.c_double * len(in_refs))(*row) for row in u]
    refresh_values = [(ctypes.c_double * len(refresh_in))(*row[N:]) for row in u[1:]]
    step_time = refresh_time = 0.0
    for k in range(n_steps):
        start = time.perf_counter()
        status = set_real(component, in_vr, len(in_refs), in_values[k])
        status |= do_step(component, k * H, H, 1)
        status |= get_real(component, out_vr, len(out_refs), out_values)
        middle = time.perf_counter()
        status |= set_real(component, r_in_vr, len(refresh_in), refresh_values[k])
        status |= get_real(component, r_out_vr, len(refresh_out), r_out_values)
        end = time.perf_counter()
        if status:
            raise RuntimeError(f"FMI call failed at t = {k * H}")
        step_time += middle - start
        refresh_time += end - middle
    one = (ctypes.c_uint * 1)(out_refs[0])
    start = time.perf_counter()
    for _ in range(n_steps):
        get_real(component, one, 1, out_values)
        get_real(component, one, 1, out_values)
        get_real(component, one, 1, out_values)
    floor_time = time.perf_counter() - start
    fmu.terminate()
    fmu.freeInstance()
    fmu.freeLibrary()
    return step_time / n_steps, refresh_time / n_steps, floor_time / n_steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="1 ms steps per run")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(machine_info())
    print(
        f"{args.steps} steps of {H} s, Stribeck friction, median of {args.repeats}; "
        "microseconds per call"
    )
    print(f"  {'unit':32s} {'step':>9s} {'refresh':>9s} {'per 1 ms':>9s} {'floor':>9s}")
    with tempfile.TemporaryDirectory(prefix="bench_drivetrain_") as tmp:
        specs = drivetrain.unit_specs() + drivetrain.python_unit_specs()
        for spec in specs:
            path = build_fmu(spec, Path(tmp))
            md = read_model_description(str(path))
            fmu_dir = extract(str(path), os.path.join(tmp, f"{spec.name}_unzipped"))
            times = [run(fmu_dir, md, args.steps) for _ in range(args.repeats)]
            step = statistics.median(t[0] for t in times) * 1e6
            refresh = statistics.median(t[1] for t in times) * 1e6
            floor = statistics.median(t[2] for t in times) * 1e6
            kind = "Python" if spec.slave else "C"
            print(
                f"  {spec.name + ' (' + kind + ')':32s} {step:9.2f} {refresh:9.2f} "
                f"{step + refresh:9.2f} {floor:9.2f}"
            )


if __name__ == "__main__":
    run_main(main)
