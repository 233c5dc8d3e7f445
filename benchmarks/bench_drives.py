"""Wall time of the C drives FMU: 1 s of all six axes at 10 kHz PWM, stepped at 1 ms through
fmpy's raw function pointers (one batched fmi2SetReal of the 18 inputs, fmi2DoStep, one batched
fmi2GetReal of all 82 outputs per step, as the master does; the input values are made before
the timed loop), median of 5 runs per fidelity. Targets on the 2-core machine:
averaged <= 0.1 s, switching <= 2 s.

The shafts turn at constant, different speeds while the torque commands follow sines (as in
benchmarks/bench_pmsm.py, the numpy reference's benchmark), so the current loops, the inverter
and, for "switching", the dead-time logic all work.

    python benchmarks/bench_drives.py [--duration 1.0] [--repeats 5] [--step 1e-3]
                                      [--fidelity averaged switching] [--fmu path/to/drives.fmu]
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

from fmu_sources.build import build_fmu  # noqa: E402
from fmu_sources.drives import unit_spec  # noqa: E402
from machine import machine_info, run_main, started_fmu2  # noqa: E402
from master.fmi2 import fmi2_functions  # noqa: E402

N_AXES = 6


def vector_refs(refs: dict[str, int], base: str) -> list[int]:
    return [refs[f"{base}[{i}]"] for i in range(1, N_AXES + 1)]


def run(fmu_dir: str, md, fidelity: str, duration: float, step: float) -> float:
    """Simulate ``duration`` s at communication step ``step``; returns the loop's wall time, s."""
    refs = {v.name: v.valueReference for v in md.modelVariables}
    fmu = started_fmu2(fmu_dir, md, "drives", f"bench_{fidelity}", "fidelity", fidelity)
    raw, component = fmi2_functions(fmu.dll), fmu.component
    set_real, get_real, do_step = raw["fmi2SetReal"], raw["fmi2GetReal"], raw["fmi2DoStep"]
    inputs = (
        vector_refs(refs, "tau_m_ref") + vector_refs(refs, "theta_m") + vector_refs(refs, "omega_m")
    )
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    in_vr = (ctypes.c_uint * len(inputs))(*inputs)
    out_vr = (ctypes.c_uint * len(outputs))(*outputs)
    out_values = (ctypes.c_double * len(outputs))()
    starts = {v.name: v.start for v in md.modelVariables}
    tau_peak = np.array([float(starts[f"tau_peak[{i}]"]) for i in range(1, N_AXES + 1)])
    omega_m = np.linspace(20.0, 120.0, N_AXES)  # rad/s, motor side
    n_steps = int(round(duration / step))
    t = np.arange(n_steps)[:, None] * step
    u = np.hstack(
        [
            0.5 * tau_peak * np.sin(2 * np.pi * 5.0 * t + np.arange(N_AXES)),
            0.3 + omega_m * t,
            np.broadcast_to(omega_m, (n_steps, N_AXES)),
        ]
    )
    # the inputs of every step made beforehand: the loop times the FMU and the calls only
    in_values = [(ctypes.c_double * len(inputs))(*row) for row in u]
    n_in, n_out = len(inputs), len(outputs)
    start = time.perf_counter()
    for k in range(n_steps):
        status = set_real(component, in_vr, n_in, in_values[k])
        status |= do_step(component, k * step, step, 1)
        status |= get_real(component, out_vr, n_out, out_values)
        if status:
            raise RuntimeError(f"FMI call failed at t = {k * step}")
    elapsed = time.perf_counter() - start
    fmu.terminate()
    fmu.freeInstance()
    fmu.freeLibrary()
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1.0, help="simulated time, s")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--step", type=float, default=1e-3, help="communication step, s")
    parser.add_argument(
        "--fidelity",
        nargs="+",
        default=["averaged", "switching"],
        choices=["ideal", "averaged", "switching"],
    )
    parser.add_argument("--fmu", type=Path, help="a built drives.fmu (default: build one)")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="bench_drives_") as tmp:
        path = args.fmu or build_fmu(unit_spec(), Path(tmp))
        md = read_model_description(str(path))
        fmu_dir = extract(str(path), os.path.join(tmp, "unzipped"))
        print(machine_info())
        print(
            f"{N_AXES} axes, 10 kHz PWM, simulated {args.duration} s at a {args.step} s "
            f"communication step, median of {args.repeats}"
        )
        for fidelity in args.fidelity:
            times = [
                run(fmu_dir, md, fidelity, args.duration, args.step) for _ in range(args.repeats)
            ]
            median = statistics.median(times)
            print(
                f"  {fidelity:9s}: {median:8.4f} s wall  ({median / args.duration:7.4f} x real "
                f"time; min {min(times):.4f} s, max {max(times):.4f} s)"
            )


if __name__ == "__main__":
    run_main(main)
