"""Timing of cosim.kinematics: median microseconds per call.

fk, jacobian, closed-form IK (all branches), and iterative IK along the paper's circle (Eqs. 3-4,
1 ms steps) warm-started from the previous step's solution and from a cold seed (q = 0); then
the compiled FK and closed-form IK (cosim.kinematics_compiled): per call from Python, and per
solve in C (a batch of poses in one call, so the caller's per-call cost is not counted).
Run: ``python benchmarks/bench_kinematics.py [--repeat N] [--samples 500] [--circle-samples 2001]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from cosim.kinematics import (
    Branch,
    fk,
    ik,
    ik_closed_form,
    ik_iterative,
    jacobian,
    nearest_solution,
)
from cosim.kinematics_compiled import compiled_kinematics
from cosim.robot import load_robot
from cosim.trajectory import Circle
from machine import machine_info, run_main


def median_us(fn, args_list, repeat: int = 1) -> float:
    """Median wall time (us) of ``fn(*args)`` over every args in ``args_list`` (x repeat)."""
    times = []
    for _ in range(repeat):
        for args in args_list:
            t0 = time.perf_counter_ns()
            fn(*args)
            times.append(time.perf_counter_ns() - t0)
    return float(np.median(times)) / 1e3


def batch_us(fn, n: int, repeat: int) -> float:
    """Median over ``repeat`` of one batched call's time per item (us)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter_ns()
        fn()
        times.append((time.perf_counter_ns() - t0) / n)
    return float(np.median(times)) / 1e3


def compiled_rows(robot, qs, poses, circle_poses, q_path, repeat: int) -> None:
    ck = compiled_kinematics(robot)
    Q, T = np.array(qs), np.array(poses)
    seeds = np.array(qs[::-1])
    print("\ncompiled (C):")
    rows = [
        ("fk, per call from Python", median_us(ck.fk, [(q,) for q in qs], repeat)),
        ("fk, per pose in C (batch)", batch_us(lambda: ck.fk_many(Q), len(Q), repeat)),
        (
            "ik, all branches, per call from Python",
            median_us(ck.ik_all, list(zip(poses, seeds)), repeat),
        ),
        (
            "ik, all branches, per pose in C (batch)",
            batch_us(lambda: ck.ik_many(T, seeds), len(T), repeat),
        ),
        (
            "ik nearest the previous, circle step, from Python",
            median_us(ck.ik_nearest, list(zip(circle_poses[1:], q_path[:-1])), repeat),
        ),
    ]
    for name, us in rows:
        print(f"{name:48s} {us:9.2f} us")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="passes over the sample set")
    parser.add_argument("--samples", type=int, default=500, help="random poses")
    parser.add_argument("--circle-samples", type=int, default=2001, help="1 ms circle samples")
    args = parser.parse_args()

    robot = load_robot()
    rng = np.random.default_rng(0)
    qs = rng.uniform(robot.q_lower, robot.q_upper, size=(args.samples, 6))
    poses = [fk(robot, q) for q in qs]

    circle = Circle.from_paper(robot.paper)
    times = np.arange(0, args.circle_samples) * 1e-3
    circle_poses = [circle.pose(t) for t in times]
    q_path = [ik(robot, circle_poses[0], branch=Branch("front", "up", "noflip")).q]
    for T in circle_poses[1:]:
        q_path.append(nearest_solution(ik_closed_form(robot, T, q_seed=q_path[-1]), q_path[-1]).q)

    print(f"machine: {machine_info()}")
    print(f"robot: {robot.name}; medians over {args.repeat} passes\n")
    rows = [
        ("fk", median_us(lambda q: fk(robot, q), [(q,) for q in qs], args.repeat)),
        ("jacobian", median_us(lambda q: jacobian(robot, q), [(q,) for q in qs], args.repeat)),
        (
            "ik_closed_form, random poses (all branches)",
            median_us(lambda T: ik_closed_form(robot, T), [(T,) for T in poses], args.repeat),
        ),
        (
            "ik_closed_form + nearest, circle step",
            median_us(
                lambda T, q: nearest_solution(ik_closed_form(robot, T, q_seed=q), q),
                list(zip(circle_poses[1:], q_path[:-1])),
                args.repeat,
            ),
        ),
    ]
    warm = [ik_iterative(robot, T, q) for T, q in zip(circle_poses[1:], q_path[:-1])]
    cold = [ik_iterative(robot, T, np.zeros(6)) for T in circle_poses[::10]]
    rows += [
        (
            "ik_iterative, circle, seed = previous step",
            median_us(
                lambda T, q: ik_iterative(robot, T, q), list(zip(circle_poses[1:], q_path[:-1])), 1
            ),
        ),
        (
            "ik_iterative, circle, cold seed q = 0",
            median_us(
                lambda T: ik_iterative(robot, T, np.zeros(6)), [(T,) for T in circle_poses[::10]], 1
            ),
        ),
    ]
    for name, us in rows:
        print(f"{name:48s} {us:9.1f} us")
    compiled_rows(robot, qs, poses, circle_poses, q_path, args.repeat)

    for label, results in (("warm", warm), ("cold", cold)):
        iters = [r.iterations for r in results]
        print(
            f"\niterative ({label}): {sum(r.converged for r in results)}/{len(results)} "
            f"converged, iterations median {np.median(iters):.0f}, max {max(iters)}, "
            f"max error {max(r.error for r in results):.2e}"
        )
    n_steps = len(circle_poses) - 1
    closed_total = rows[3][1] * n_steps * 1e-6
    warm_total = rows[4][1] * n_steps * 1e-6
    timings = robot.paper.get("timings_s", {})
    print(
        f"\ncircle, {n_steps} steps of 1 ms: closed form {closed_total:.3f} s, iterative (warm) "
        f"{warm_total:.3f} s of IK time; the paper's Table 2 (whole Simulink run): closed form "
        f"{timings.get('ik_closed_form', '?')} s, toolbox {timings.get('ik_toolbox', '?')} s"
    )


if __name__ == "__main__":
    run_main(main)
