"""Wall time of the numpy reference drives (cosim.pmsm): six axes, 10 kHz PWM, averaged and
switching inverter, for a given simulated duration (default 1 s = 10 000 PWM periods).

The shafts turn at constant, different speeds while the torque commands follow sines, so the
current loops, the inverter and (for "switching") the dead-time logic all work. This is the
readable reference, not the fast one: the C drives unit is measured separately.

    python benchmarks/bench_pmsm.py [--duration 1.0] [--repeats 3] [--fidelity averaged switching]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

try:
    from cosim import pmsm
except ImportError:  # run from a checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from cosim import pmsm
from cosim.robot import load_robot
from machine import machine_info, run_main


def run(params: pmsm.DriveParams, fidelity: str, n_periods: int) -> float:
    """Simulate n_periods PWM periods of all axes; returns the wall time in s."""
    T = params.T_pwm
    omega_m = np.linspace(20.0, 120.0, params.n_axes)  # rad/s, motor side
    state = pmsm.initial_state(params)
    start = time.perf_counter()
    for k in range(n_periods):
        t = k * T
        tau_m_ref = 0.5 * params.tau_peak * np.sin(2 * np.pi * 5.0 * t + np.arange(params.n_axes))
        state, _ = pmsm.drive_step(params, state, tau_m_ref, 0.3 + omega_m * t, omega_m, fidelity)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1.0, help="simulated time, s")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--fidelity", nargs="+", default=["averaged", "switching"], choices=pmsm.FIDELITIES
    )
    args = parser.parse_args()

    params = pmsm.DriveParams.from_robot(load_robot())
    n_periods = int(round(args.duration * params.f_pwm))
    print(machine_info())
    print(
        f"{params.n_axes} axes, f_pwm = {params.f_pwm:.0f} Hz, simulated {args.duration} s "
        f"= {n_periods} PWM periods, median of {args.repeats}"
    )
    for fidelity in args.fidelity:
        times = [run(params, fidelity, n_periods) for _ in range(args.repeats)]
        median = statistics.median(times)
        print(
            f"  {fidelity:9s}: {median:8.2f} s wall  ({median / args.duration:7.2f} x real time, "
            f"{1e6 * median / n_periods:7.1f} us per PWM period)"
        )


if __name__ == "__main__":
    run_main(main)
