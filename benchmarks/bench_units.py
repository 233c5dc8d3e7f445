"""Microseconds per doStep of each unit at its default step, driven through the master's FMU
layer (fmpy raw function pointers): one set of the inputs, one doStep, one get of the outputs.

    python benchmarks/bench_units.py [--steps N] [--repeats R]

Prints the machine, then the median over R repeats of the mean over N steps, per unit.

Inputs are held constant, except the joint position of the drivetrains: it moves at the given
joint speed (q = q0 + qd t, as the mechanics would feed it), because the elastic drivetrain
refuses held joint inputs that contradict their speed (fmi2Error "q[k] did not change").
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.app.locations import build_stale_fmus, fmu_dir  # noqa: E402
from fmu_sources.build import project_units  # noqa: E402
from machine import machine_info, run_main  # noqa: E402
from master.fmu import FmuDescription, FmuUnit  # noqa: E402

# inputs that keep each unit busy like in the full twin (held constant here)
INPUTS = {
    "controller": {"q_meas": 0.1, "qd_meas": 0.2},
    "drives": {"tau_m_ref": 0.5, "omega_m": 50.0},
    "ideal_drives": {"tau_m_ref": 0.5, "omega_m": 50.0},
    "drivetrain": {"tau_m": 0.5, "q": 0.1, "qd": 0.05},
    "drivetrain_elastic": {"tau_m": 0.5, "q": 0.1, "qd": 0.05},
    "mechanics": {"tau_j": 1.0, "dtau_dq": 0.0, "dtau_dqd": -1000.0},
}
PARAMETERS = {"drives_switching": ("drives", {"fidelity": "switching"})}
# units whose position input moves with their speed input: (position, speed) variable bases
MOVING = {"drivetrain": ("q", "qd"), "drivetrain_elastic": ("q", "qd")}


def _moving_inputs(unit_name: str, inputs: list[str]) -> tuple[list[int], list[int]]:
    """Indices (position, speed) of the inputs that move together, matched by joint."""
    if unit_name not in MOVING:
        return [], []
    position, speed = MOVING[unit_name]
    index = {name: i for i, name in enumerate(inputs)}
    pairs = [
        (i, index[name.replace(position, speed, 1)])
        for i, name in enumerate(inputs)
        if name.split("[")[0] == position and name.replace(position, speed, 1) in index
    ]
    return [p for p, _ in pairs], [v for _, v in pairs]


def playback_table(folder: Path, seconds: float, h: float) -> Path:
    """A playback table (tau_m_ref, a slow sine) covering the benchmark's horizon: the
    packaged one is 2.5 s, and the playback unit refuses steps past its table's end."""
    t = np.arange(0.0, seconds + 2 * h, h)
    table = np.column_stack([t] + [np.sin(t + k) for k in range(6)])
    path = folder / "playback_table.csv"
    header = "time," + ",".join(f"tau_m_ref[{k}]" for k in range(1, 7))
    np.savetxt(path, table, delimiter=",", header=header, comments="")
    return path


def time_unit(path: Path, name: str, parameters: dict, steps: int, repeats: int) -> float:
    desc = FmuDescription(path)
    unit = FmuUnit(desc, name)
    unit.instantiate()
    unit.setup_experiment(0.0, None)
    for key, value in parameters.items():
        unit.set_value(key, value)
    unit.enter_initialization_mode()
    inputs = [v.name for v in desc.of_causality("input")]
    unit.prepare_io([v.name for v in desc.of_causality("output")], inputs)
    for i, var in enumerate(inputs):
        unit.inputs[i] = INPUTS.get(path.stem, {}).get(var.split("[")[0], 0.0)
    moving, speeds = _moving_inputs(path.stem, inputs)
    q0, qd = unit.inputs[moving].copy(), unit.inputs[speeds].copy()
    unit.set_inputs()
    unit.exit_initialization_mode()
    h = desc.default_step or 1e-3
    t = 0.0
    means = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(steps):
            if moving:
                unit.inputs[moving] = q0 + qd * t
            unit.set_inputs()
            unit.do_step(t, h)
            unit.get_outputs()
            t += h
        means.append((time.perf_counter() - start) / steps * 1e6)
    unit.terminate()
    unit.free()
    return statistics.median(means)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(f"machine: {machine_info()}")
    build_stale_fmus()  # the FMUs `cosim build` makes, rebuilt only when their sources changed
    fmus = {spec.name: fmu_dir() / f"{spec.name}.fmu" for spec in project_units()}
    rows = [(name, path, {}) for name, path in fmus.items()]
    rows += [(label, fmus[base], params) for label, (base, params) in PARAMETERS.items()]
    print(f"median over {args.repeats} repeats of {args.steps} steps (set + doStep + get):")
    with tempfile.TemporaryDirectory() as folder:
        for label, path, params in rows:
            step = FmuDescription(path).default_step or 1e-3
            if label == "playback":
                seconds = args.steps * args.repeats * step
                params = {"file": str(playback_table(Path(folder), seconds, step))}
            us = time_unit(path, label, params, args.steps, args.repeats)
            print(f"  {label:<20} {us:8.1f} us per step of {step * 1e3:g} ms")


if __name__ == "__main__":
    run_main(main)
