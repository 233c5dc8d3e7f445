"""``cosim paper``: the paper's Sections 2-3 reproduced, as tables.

1. Kinematic control of the circle (Section 2.4, Figures 6-7, Table 2): closed-form IK vs the
   iterative (Levenberg-Marquardt) solver, flange error, joint-velocity continuity, time.
2. Forward dynamics of the Eq. 22 test (Section 3.3, Figure 9, Table 3): the three models'
   discrepancy over time, with and without the rotors' armature.
3. Inverse-dynamics control (Section 3.4, Figure 11, Table 4): tracking error per method.
4. Wall times next to the paper's Tables 2-4, as ratios.
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.dynamics import METHODS
from cosim.kinematics import fk, ik, ik_iterative
from cosim.robot import Robot, load_robot
from cosim.simulate import simulate_forward, simulate_inverse_dynamics_control
from cosim.trajectory import Circle, eq22_torque, eq22_torques, eq23_profile, eq23_profiles
from support.atomic import write_text

METHOD_NAMES = {
    "lagrange": "Euler-Lagrange",
    "newton_euler": "Newton-Euler",
    "pinocchio": "Pinocchio",
}


@dataclass
class Settings:
    """Horizons and steps of the reproduction (``quick`` shortens them for the tests)."""

    circle_dt: float = 1e-3
    circle_tolerances: tuple[float, ...] = (1e-10, 1e-6, 1e-4)
    fd_t_end: float = 4.0
    fd_dt_armature: float = 1e-3
    fd_dt_ideal: float = 1e-4
    fd_t_end_ideal: float = 4.0
    id_t_end: float = 2.0
    id_dt: float = 1e-3
    methods: tuple[str, ...] = METHODS
    compiled: bool = True  # compiled NE, EL, FK and IK (cosim.dynamics.compiled, ...)

    @classmethod
    def quick(cls) -> "Settings":
        return cls(
            circle_dt=4e-3,
            circle_tolerances=(1e-10, 1e-4),
            fd_t_end=1.0,
            fd_dt_ideal=2e-4,
            fd_t_end_ideal=1.0,
            id_t_end=0.5,
        )


@dataclass
class Results:
    circle: dict = field(default_factory=dict)
    forward: dict = field(default_factory=dict)
    inverse: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    machine: dict = field(default_factory=dict)


class _Clock:
    """Wall time and this process's CPU time since it was made (the CPU time hardly depends on
    other jobs on the machine; the wall time does)."""

    def __init__(self):
        self.wall0, self.cpu0 = time.perf_counter(), time.process_time()

    def stop(self) -> tuple[float, float]:
        return time.perf_counter() - self.wall0, time.process_time() - self.cpu0


# ---- 1. kinematic control of the circle -----------------------------------------------------


def _circle_closed_form(robot: Robot, circle: Circle, times: np.ndarray, compiled: bool):
    """The closed-form IK along the circle, each solution nearest the previous one; with
    ``compiled`` the C solver (cosim.kinematics_compiled), else the numpy one."""
    if compiled:
        from cosim.kinematics_compiled import compiled_kinematics

        nearest = compiled_kinematics(robot).ik_nearest
    else:

        def nearest(T, q_seed):
            return ik(robot, T, q_seed=q_seed).q

    q = ik(robot, circle.pose(times[0])).q  # the first branch: front, up, noflip
    out = np.empty((len(times), 6))
    clock = _Clock()
    for k, T in enumerate(circle.poses(times)):
        q = nearest(T, q)
        out[k] = q
    return out, clock.stop()


def _circle_iterative(
    robot: Robot, circle: Circle, times: np.ndarray, q_start, tol: float, compiled: bool
):
    """The iterative IK along the circle from the previous sample's solution; with
    ``compiled`` the C iteration (cosim.kinematics_compiled), else the numpy one."""
    if compiled:
        from cosim.kinematics_compiled import compiled_kinematics

        solve = compiled_kinematics(robot).ik_iterative
    else:

        def solve(T, q0, tol, max_iter):
            return ik_iterative(robot, T, q0, tol=tol, max_iter=max_iter)

    q = np.asarray(q_start, float)
    out = np.empty((len(times), 6))
    iterations = np.empty(len(times), dtype=int)
    converged = 0
    clock = _Clock()
    for k, T in enumerate(circle.poses(times)):
        result = solve(T, q, tol=tol, max_iter=200)
        q = result.q
        out[k], iterations[k] = q, result.iterations
        converged += result.converged
    return out, iterations, converged, clock.stop()


def _flange_error(robot: Robot, circle: Circle, times, qs) -> float:
    return max(
        float(np.linalg.norm(fk(robot, q)[:3, 3] - circle.position(t)[0]))
        for t, q in zip(times, qs)
    )


def circle_experiment(robot: Robot, s: Settings) -> dict:
    """Section 2.4: both IK solvers along the circle, sampled every ``circle_dt``."""
    circle = Circle.from_paper(robot.paper)
    times = np.arange(0.0, circle.T + s.circle_dt / 2, s.circle_dt)
    q_cf, (t_cf, cpu_cf) = _circle_closed_form(robot, circle, times, s.compiled)
    qd_cf = np.diff(q_cf, axis=0) / s.circle_dt
    rows = [
        {
            "solver": "closed form",
            "tol": None,
            "flange_error_m": _flange_error(robot, circle, times, q_cf),
            "max_qd_jump": 0.0,
            "t_jump": None,
            "iterations": "-",
            "converged": len(times),
            "us_per_solve": t_cf / len(times) * 1e6,
            "run_s": t_cf,
            "cpu_s": cpu_cf,
        }
    ]
    for tol in s.circle_tolerances:
        q_it, its, conv, (t_it, cpu_it) = _circle_iterative(
            robot, circle, times, q_cf[0], tol, s.compiled
        )
        jump = np.abs(np.diff(q_it, axis=0) / s.circle_dt - qd_cf).max(axis=1)
        k = int(np.argmax(jump))
        rows.append(
            {
                "solver": "iterative (LM)",
                "tol": tol,
                "flange_error_m": _flange_error(robot, circle, times, q_it),
                "max_qd_jump": float(jump[k]),
                "t_jump": float(times[k + 1]),
                "iterations": f"{its.min()}-{its.max()}",
                "converged": int(conv),
                "us_per_solve": t_it / len(times) * 1e6,
                "run_s": t_it,
                "cpu_s": cpu_it,
            }
        )
    return {"samples": len(times), "dt": s.circle_dt, "rows": rows}


# ---- 2. forward dynamics of the Eq. 22 test ------------------------------------------------


def _first_crossing(t, diff, level) -> float | None:
    above = np.flatnonzero(diff > level)
    return float(t[above[0]]) if above.size else None


def forward_experiment(robot: Robot, s: Settings) -> dict:
    """Section 3.3: Eq. 22 torques into each model; discrepancy to the Pinocchio trajectory."""
    fd = robot.paper["fd_torque"]

    def tau(t):
        return eq22_torque(t, fd["amplitude"], fd["period"])

    def tau_many(times):
        return eq22_torques(times, fd["amplitude"], fd["period"])

    out = {}
    for armature, t_end, dt in (
        (True, s.fd_t_end, s.fd_dt_armature),
        (False, s.fd_t_end_ideal, s.fd_dt_ideal),
    ):
        runs, walls = {}, {}
        for method in s.methods:
            clock = _Clock()
            t, q, qd = simulate_forward(
                robot,
                tau,
                t_end,
                np.zeros(6),
                np.zeros(6),
                method=method,
                armature=armature,
                dt=dt,
                compiled=s.compiled,
                tau_many=tau_many,
            )
            walls[method] = clock.stop()
            runs[method] = (q, qd)
        reference = runs["pinocchio"][0]
        rows = []
        for method in s.methods:
            diff = np.abs(runs[method][0] - reference).max(axis=1)
            in_first = t <= 1.0 + 1e-12
            rows.append(
                {
                    "method": method,
                    "max_diff_rad": float(diff.max()),
                    "max_diff_first_s_rad": float(diff[in_first].max()),
                    "t_1e-9": _first_crossing(t, diff, 1e-9),
                    "t_1e-6": _first_crossing(t, diff, 1e-6),
                    "t_1e-3": _first_crossing(t, diff, 1e-3),
                    "run_s": walls[method][0],
                    "cpu_s": walls[method][1],
                }
            )
        key = "armature" if armature else "ideal"
        out[key] = {
            "t_end": t_end,
            "dt": dt,
            "rows": rows,
            "max_wrist_speed": float(np.abs(runs["pinocchio"][1][:, 5]).max()),
        }
    return out


# ---- 3. inverse-dynamics control ------------------------------------------------------------


def inverse_experiment(robot: Robot, s: Settings) -> dict:
    """Section 3.4: Eq. 23 (theta_r = 10 deg) through each inverse-dynamics method."""
    motion = robot.paper["id_motion"]
    theta0 = np.deg2rad(motion["theta0_deg"])
    thetar = np.deg2rad(motion["thetar_deg"])

    def q_ref(t):
        return eq23_profile(t, theta0, thetar, motion["T"])

    def q_ref_many(times):
        return eq23_profiles(times, theta0, thetar, motion["T"])

    rows = []
    for method in s.methods:
        clock = _Clock()
        t, q, qr = simulate_inverse_dynamics_control(
            robot, q_ref, s.id_t_end, method, dt=s.id_dt, compiled=s.compiled, q_ref_many=q_ref_many
        )
        wall, cpu = clock.stop()
        rows.append(
            {
                "method": method,
                "max_error_rad": float(np.abs(q - qr).max()),
                "run_s": wall,
                "cpu_s": cpu,
            }
        )
    return {"t_end": s.id_t_end, "dt": s.id_dt, "rows": rows}


# ---- 4. timings against Tables 2-4 -----------------------------------------------------------


def timing_table(robot: Robot, res: Results, s: Settings) -> list[dict]:
    paper = robot.paper["timings_s"]
    rows = []
    cf = res.circle["rows"][0]
    it = next(r for r in res.circle["rows"][1:] if r["tol"] == min(s.circle_tolerances))
    rows.append(("Table 2", "circle, closed-form IK", cf, 1.0, paper["ik_closed_form"]))
    rows.append(("Table 2", "circle, iterative IK", it, 1.0, paper["ik_toolbox"]))
    for table, experiment, results, paper_horizon_s, prefix in (
        ("Table 3", "Eq. 22 forward dynamics", res.forward["ideal"], 4.0, "fd"),  # the paper's case
        ("Table 4", "inverse-dynamics control", res.inverse, 2.0, "id"),
    ):
        by_method = {r["method"]: r for r in results["rows"]}
        for method, key in (
            ("newton_euler", f"{prefix}_newton_euler"),
            ("lagrange", f"{prefix}_euler_lagrange"),
            ("pinocchio", f"{prefix}_toolbox"),
        ):
            if method in by_method:
                rows.append(
                    (
                        table,
                        f"{experiment}, {METHOD_NAMES[method]}",
                        by_method[method],
                        paper_horizon_s / results["t_end"],
                        paper[key],
                    )
                )
    return [
        {
            "table": a,
            "experiment": b,
            "ours_s": r["run_s"] * k,
            "ours_cpu_s": r["cpu_s"] * k,
            "paper_s": d,
            "ratio": r["run_s"] * k / d,
            "cpu_ratio": r["cpu_s"] * k / d,
        }
        for a, b, r, k, d in rows
    ]


def machine_info() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os

    return {
        "platform": platform.platform(),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
    }


def reproduce(robot: Robot, settings: Settings) -> Results:
    res = Results(machine=machine_info())
    res.circle = circle_experiment(robot, settings)
    res.forward = forward_experiment(robot, settings)
    res.inverse = inverse_experiment(robot, settings)
    res.timings = {
        "rows": timing_table(robot, res, settings),
        "note": "ours: wall time of the same experiment here (scaled to the paper's "
        "horizon when shortened); paper: Simulink, machine not stated",
    }
    return res


# ---- printing --------------------------------------------------------------------------------


def _fmt(x, spec=".2e") -> str:
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    return format(x, spec)


def print_results(res: Results, console) -> None:
    from cosim.app.tables import right_aligned

    c = res.circle
    console.print(
        right_aligned(
            f"Section 2.4 - kinematic control of the circle ({c['samples']} samples, "
            f"every {c['dt'] * 1e3:g} ms)",
            (
                "solver",
                "tol",
                "flange error [m]",
                "max |dqd| vs closed form [rad/s]",
                "at t [s]",
                "iterations",
                "converged",
                "us/solve",
                "run [s]",
            ),
            (
                (
                    r["solver"],
                    _fmt(r["tol"], ".0e"),
                    _fmt(r["flange_error_m"]),
                    _fmt(r["max_qd_jump"]),
                    _fmt(r["t_jump"], ".3f"),
                    r["iterations"],
                    str(r["converged"]),
                    _fmt(r["us_per_solve"], ".0f"),
                    _fmt(r["run_s"], ".2f"),
                )
                for r in c["rows"]
            ),
        )
    )

    for key, title in (
        ("armature", "with rotor armature J_m n^2"),
        ("ideal", "ideal: no gears, no rotors (the paper's case)"),
    ):
        f = res.forward[key]
        console.print(
            right_aligned(
                f"Section 3.3 - Eq. 22 forward dynamics, {title}: |q - q_pinocchio|, "
                f"{f['t_end']:g} s, RK4 dt = {f['dt']:g} s (max wrist speed "
                f"{f['max_wrist_speed']:.0f} rad/s)",
                ("method", "max [rad]", "max over 0-1 s [rad]")
                + tuple(f"> {bound} at [s]" for bound in ("1e-9", "1e-6", "1e-3"))
                + ("run [s]",),
                (
                    (
                        METHOD_NAMES[r["method"]],
                        _fmt(r["max_diff_rad"]),
                        _fmt(r["max_diff_first_s_rad"]),
                        *(_fmt(r[f"t_{bound}"], ".3f") for bound in ("1e-9", "1e-6", "1e-3")),
                        _fmt(r["run_s"], ".2f"),
                    )
                    for r in f["rows"]
                ),
            )
        )

    i = res.inverse
    console.print(
        right_aligned(
            f"Section 3.4 - inverse-dynamics control, Eq. 23 (10 deg), {i['t_end']:g} "
            f"s, Pinocchio plant, RK4 dt = {i['dt']:g} s",
            ("inverse dynamics", "max |q - q_ref| [rad]", "run [s]"),
            (
                (METHOD_NAMES[r["method"]], _fmt(r["max_error_rad"]), _fmt(r["run_s"], ".2f"))
                for r in i["rows"]
            ),
        )
    )

    console.print(
        right_aligned(
            f"Wall times vs the paper's Tables 2-4 (here: {res.machine['cpu']}, "
            f"{res.machine['cores']} cores)",
            ("table", "experiment", "ours [s]", "paper [s]", "ours / paper"),
            (
                (
                    r["table"],
                    r["experiment"],
                    _fmt(r["ours_s"], ".3g"),
                    _fmt(r["paper_s"], ".2f"),
                    _fmt(r["ratio"], ".2g"),
                )
                for r in res.timings["rows"]
            ),
        )
    )


def run_paper(robot_path=None, json_path=None, quick: bool = False) -> int:
    from rich.console import Console

    robot = load_robot(robot_path)
    settings = Settings.quick() if quick else Settings()
    res = reproduce(robot, settings)
    print_results(res, Console(width=160))
    if json_path:
        write_text(json_path, json.dumps(res.__dict__, indent=2, default=float))
    return 0
