"""Median microseconds per call of the dynamics, per method (no assertions; run by hand).

    python benchmarks/bench_dynamics.py [--calls 2000] [--repeats 7]

Times the public functions of :mod:`cosim.dynamics` (input checks included) on random states of
the paper robot, and the unchecked kernels that the simulations call
(:func:`cosim.dynamics.forward_dynamics_function`), for the numpy methods and their compiled
versions (``compiled=True``), and the compiled RK4 loop's cost per step (four forward-dynamics
calls, no Python in between). Prints the machine first.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cosim.dynamics as dyn  # noqa: E402
from cosim.robot import load_robot  # noqa: E402
from machine import machine_info, run_main  # noqa: E402


def median_us(fn, states, repeats: int) -> float:
    """Median over ``repeats`` of the mean time per call over ``states`` (process CPU time)."""
    samples = []
    for _ in range(repeats):
        start = time.process_time()
        for state in states:
            fn(*state)
        samples.append((time.process_time() - start) / len(states) * 1e6)
    return statistics.median(samples)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=2000, help="states per timing sample")
    parser.add_argument("--repeats", type=int, default=7, help="timing samples per entry")
    args = parser.parse_args()

    import pinocchio

    print(machine_info(f"pinocchio {pinocchio.__version__}"))
    robot = load_robot()
    rng = np.random.default_rng(0)
    states = [
        (rng.uniform(robot.q_lower, robot.q_upper), rng.uniform(-3, 3, 6), rng.uniform(-30, 30, 6))
        for _ in range(args.calls)
    ]
    print(f"\nmedian us per call ({args.calls} random states x {args.repeats} samples)")
    header = f"{'method':<18}{'inverse':>10}{'forward':>10}{'mass':>10}{'fd kernel':>11}"
    print(header)
    print("-" * len(header))
    rows = [(m, False) for m in dyn.METHODS] + [("lagrange", True), ("newton_euler", True)]
    for method, compiled in rows:
        fd_kernel = dyn.forward_dynamics_function(robot, method, compiled=compiled)
        options = {"method": method, "compiled": compiled}
        row = [
            median_us(
                lambda q, qd, a: dyn.inverse_dynamics(robot, q, qd, a, **options),
                states,
                args.repeats,
            ),
            median_us(
                lambda q, qd, a: dyn.forward_dynamics(robot, q, qd, a, **options),
                states,
                args.repeats,
            ),
            median_us(lambda q, qd, a: dyn.mass_matrix(robot, q, **options), states, args.repeats),
            median_us(fd_kernel, states, args.repeats),
        ]
        label = method + (" (C)" if compiled else "")
        print(f"{label:<18}" + "".join(f"{x:>10.1f}" for x in row[:3]) + f"{row[3]:>11.1f}")
    steps = max(args.calls, 100)
    print(f"\ncompiled RK4 loop, us per step (4 forward dynamics), {steps} steps:")
    for method in ("lagrange", "newton_euler"):
        handle = dyn.compiled_handle(robot, method)
        tau = rng.uniform(-5, 5, (2 * steps + 1, 6))
        samples = []
        for _ in range(args.repeats):
            start = time.process_time()
            handle.rk4(tau, np.zeros(6), np.zeros(6), 1e-4, steps, steps)
            samples.append((time.process_time() - start) / steps * 1e6)
        print(f"  {method:<16}{statistics.median(samples):8.2f}")


if __name__ == "__main__":
    run_main(main)
