"""Excitation trajectories for identification: a finite Fourier series per joint.

The standard periodic excitation of robot identification (Swevers, Ganseman, Tukel, De
Schutter, Van Brussel, "Optimal robot excitation and identification", IEEE T-RA 13(5), 1997,
Eq. 9): for joint i, base angular frequency ``w_f`` and ``L`` harmonics,

    q_i(t)   = q_i0 + sum_l [ a_il / (w_f l) sin(w_f l t) - b_il / (w_f l) cos(w_f l t) ]
    qd_i(t)  = sum_l [ a_il cos(w_f l t) + b_il sin(w_f l t) ]
    qdd_i(t) = sum_l [ -a_il w_f l sin(w_f l t) + b_il w_f l cos(w_f l t) ]

The series here starts at rest at ``q_start``: ``sum_l a_il = 0`` (qd(0) = 0),
``sum_l l b_il = 0`` (qdd(0) = 0) and ``q_i0 = q_start_i + sum_l b_il / (w_f l)``; the first
harmonic's coefficients are the ones these two conditions fix (:meth:`FourierSeries.from_free`).

:func:`design_excitation` chooses the free coefficients so that every joint stays inside its
position, speed, acceleration and torque limits and the identification regressor
(:mod:`cosim.identification.regressor`) is well conditioned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N = 6
HARMONICS = 5  # L: the controller's table holds 6 x 5 coefficients a and b


@dataclass(frozen=True)
class FourierSeries:
    """A finite Fourier series per joint; ``a``, ``b`` (6, L) in rad/s, ``w_f`` in rad/s."""

    w_f: float
    q_start: np.ndarray  # (6,), rad: the pose at t = 0 (at rest)
    a: np.ndarray  # (6, L)
    b: np.ndarray  # (6, L)

    @property
    def period(self) -> float:
        return 2.0 * np.pi / self.w_f

    @property
    def q_offset(self) -> np.ndarray:
        """q_i0 of the series (the pose it oscillates about), rad."""
        l = np.arange(1, self.a.shape[1] + 1)
        return self.q_start + (self.b / (self.w_f * l)).sum(axis=1)

    @classmethod
    def from_free(cls, w_f: float, q_start, free: np.ndarray) -> "FourierSeries":
        """The series whose harmonics 2..L are ``free`` (6, 2, L-1: a then b) and whose first
        harmonic makes it start at rest (qd(0) = qdd(0) = 0)."""
        free = np.asarray(free, float).reshape(N, 2, -1)
        l = np.arange(2, free.shape[2] + 2)
        a1 = -free[:, 0].sum(axis=1)
        b1 = -(l * free[:, 1]).sum(axis=1)
        a = np.column_stack([a1, free[:, 0]])
        b = np.column_stack([b1, free[:, 1]])
        return cls(float(w_f), np.asarray(q_start, float), a, b)

    def __call__(self, t):
        """(q, qd, qdd) at time(s) ``t``: each (6,) for a scalar t, else (len(t), 6)."""
        t = np.asarray(t, dtype=float)
        scalar = t.ndim == 0
        t = np.atleast_1d(t)
        l = np.arange(1, self.a.shape[1] + 1)
        w = self.w_f * l  # (L,)
        s, c = np.sin(np.outer(t, w)), np.cos(np.outer(t, w))  # (T, L)
        q = self.q_offset + s @ (self.a / w).T - c @ (self.b / w).T
        qd = c @ self.a.T + s @ self.b.T
        qdd = -s @ (self.a * w).T + c @ (self.b * w).T
        if scalar:
            return q[0], qd[0], qdd[0]
        return q, qd, qdd


class ExcitationError(ValueError):
    """No excitation can be designed inside the limits; the message names the joints."""


def _joints(mask) -> str:
    return ", ".join(str(j + 1) for j in np.flatnonzero(mask))


@dataclass(frozen=True)
class Limits:
    """What the excitation must stay inside, per joint (rad, rad/s, rad/s^2, N*m joint side)."""

    q_lower: np.ndarray
    q_upper: np.ndarray
    qd_max: np.ndarray
    qdd_max: np.ndarray
    tau_max: np.ndarray


# Acceleration limits of the excitation (rad/s^2): the robot file has none; these are a
# cautious tenth of what this class of arm reaches, with the wrist allowed more.
QDD_MAX = np.array([4.0, 4.0, 5.0, 8.0, 8.0, 10.0])
POSITION_MARGIN = np.deg2rad(10.0)  # kept from every joint limit
SPEED_FRACTION = 0.25  # of the motor's maximum speed / n
TORQUE_FRACTION = 0.7  # of the motor's peak torque * n, friction included


def default_limits(robot) -> Limits:
    """The robot file's joint limits less 10 degrees, a quarter of the motors' top speed, the
    accelerations of :data:`QDD_MAX` and 70 % of the motors' peak torque (joint side)."""
    return Limits(
        robot.q_lower + POSITION_MARGIN,
        robot.q_upper - POSITION_MARGIN,
        SPEED_FRACTION * robot.motors.omega_max / robot.gear_ratio,
        QDD_MAX.copy(),
        TORQUE_FRACTION * robot.motors.tau_peak * robot.gear_ratio,
    )


def limit_usage(series: FourierSeries, robot, limits: Limits, samples: int = 400) -> dict:
    """How much of each limit the series uses over one period: ratios per joint (<= 1 inside).

    The torque is the joint-side torque of the robot file's rigid-body model, armature and
    friction included.
    """
    from cosim.friction import friction_torque
    from cosim.identification.regressor import inverse_dynamics

    t = np.linspace(0.0, series.period, samples, endpoint=False)
    q, qd, qdd = series(t)
    mid = 0.5 * (limits.q_upper + limits.q_lower)
    half = 0.5 * (limits.q_upper - limits.q_lower)
    tau = inverse_dynamics(robot, q, qd, qdd) + friction_torque(robot.friction, qd)[0]
    return {
        "position": np.abs(q - mid).max(axis=0) / half,
        "speed": np.abs(qd).max(axis=0) / limits.qd_max,
        "acceleration": np.abs(qdd).max(axis=0) / limits.qdd_max,
        "torque": np.abs(tau).max(axis=0) / limits.tau_max,
    }


def _check_frequency(robot, limits: Limits, w_f: float) -> None:
    """ExcitationError unless some joint motion at ``w_f`` can be excited inside the limits.

    Identification needs each joint's speeds to span at least its breakaway speed w_brk
    (cosim.identification.excited): a harmonic of speed amplitude v >= w_brk / 2 at w moves
    the joint by v / w and accelerates it by v w, so it fits a half range h and an
    acceleration limit a only for w_brk / (2 h) <= w <= 2 a / w_brk (for the shipped robot
    0.0042 .. 13 Hz); the series' higher harmonics need more, not less."""
    from cosim.identification.excited import SPAN_OF_W_BRK

    v = 0.5 * SPAN_OF_W_BRK * robot.friction.w_brk
    half = 0.5 * (limits.q_upper - limits.q_lower)
    low, high = v / half, limits.qdd_max / v
    bad = (w_f < low) | (w_f > high)
    if bad.any():
        raise ExcitationError(
            f"at {w_f / (2 * np.pi):g} Hz joint(s) {_joints(bad)} cannot reach speeds spanning "
            "their breakaway speed inside their position and acceleration limits (they allow "
            + ", ".join(
                f"{lo / (2 * np.pi):.3g} .. {hi / (2 * np.pi):.3g} Hz"
                for lo, hi in zip(low[bad], high[bad])
            )
            + ")"
        )


def check_limits(robot, limits: Limits, q_start: np.ndarray, w_f: float) -> None:
    """ExcitationError unless an excitation from rest at ``q_start`` can exist inside
    ``limits``: each joint's position range not empty and holding q_start, positive speed,
    acceleration and torque limits, and the torque that holds the start pose (gravity: the
    series starts at rest there) inside the torque limit."""
    from cosim.identification.regressor import inverse_dynamics

    empty = ~(limits.q_lower < limits.q_upper)
    if empty.any():
        raise ExcitationError(
            f"joint(s) {_joints(empty)}: the joint limits less the {np.rad2deg(POSITION_MARGIN):g}"
            " degree margin leave no range ("
            + ", ".join(
                f"{np.rad2deg(lo):.4g}..{np.rad2deg(hi):.4g} deg"
                for lo, hi in zip(limits.q_lower[empty], limits.q_upper[empty])
            )
            + ")"
        )
    outside = (q_start < limits.q_lower) | (q_start > limits.q_upper)
    if outside.any():
        raise ExcitationError(
            f"joint(s) {_joints(outside)}: the start pose is outside the joint "
            "limits less their margin"
        )
    for name in ("qd_max", "qdd_max", "tau_max"):
        bad = ~(getattr(limits, name) > 0)
        if bad.any():
            raise ExcitationError(f"joint(s) {_joints(bad)}: the {name} limit is not > 0")
    _check_frequency(robot, limits, w_f)
    hold = np.abs(inverse_dynamics(robot, q_start[None], np.zeros((1, N)), np.zeros((1, N)))[0])
    _check_torque(
        hold,
        limits,
        "holding the start pose",
        f": {100 * TORQUE_FRACTION:g} % of the motors' peak torque",
        "no excitation from rest there stays inside it",
    )
    _check_friction(robot, limits)


def _check_torque(torque, limits: Limits, what: str, limit_note: str, why: str) -> None:
    """ExcitationError naming the joints whose |torque| ``what`` takes alone is above the torque
    limit (shrunk by SHRUNK_USAGE), the torques and the limits, then ``why`` that is fatal."""
    over = torque > SHRUNK_USAGE * limits.tau_max
    if over.any():
        raise ExcitationError(
            f"joint(s) {_joints(over)}: {what} takes "
            + ", ".join(f"{t:.4g} N m" for t in torque[over])
            + ", more than the torque limit ("
            + ", ".join(f"{m:.4g} N m" for m in limits.tau_max[over])
            + f"{limit_note}): {why}"
        )


def _check_friction(robot, limits: Limits) -> None:
    """ExcitationError for joints whose friction at half their breakaway speed (a speed an
    excited joint reaches: its speeds, from rest, span w_brk) alone is above the torque limit,
    gravity and inertia aside."""
    from cosim.friction import friction_torque
    from cosim.identification.excited import SPAN_OF_W_BRK

    v = 0.5 * SPAN_OF_W_BRK * robot.friction.w_brk
    friction = np.abs(friction_torque(robot.friction, v)[0])
    _check_torque(
        friction,
        limits,
        "friction at half the breakaway speed",
        "",
        "no excitation inside it moves the joint enough to identify it",
    )


@dataclass(frozen=True)
class Design:
    series: FourierSeries
    condition_number: float  # of the base regressor over one period (unit-norm columns)
    usage: dict  # limit_usage of the series


def design_excitation(
    robot,
    base_frequency_hz: float = 0.1,
    q_start=None,
    limits: Limits | None = None,
    seed: int = 0,
    iterations: int = 150,
    samples: int = 200,
) -> Design:
    """Fourier coefficients that keep every joint inside ``limits`` (default
    :func:`default_limits`) and make the identification regressor well conditioned.

    Minimises log cond(W) of the base regressor with Coulomb, viscous and Stribeck columns
    over one period (``samples`` points, columns scaled to unit norm) plus a quadratic penalty
    on every limit used beyond 95 %, from a seeded random start, by L-BFGS-B; then shrinks the
    series' amplitude until every limit is met (the design is feasible by construction).
    """
    from scipy.optimize import minimize

    from cosim.identification.regressor import BaseParameters, condition_number

    limits = limits or default_limits(robot)
    q_start = np.zeros(N) if q_start is None else np.asarray(q_start, float)
    if not (np.isfinite(base_frequency_hz) and base_frequency_hz > 0):
        raise ExcitationError(
            f"the base frequency must be a finite number > 0 Hz, got {base_frequency_hz}"
        )
    w_f = 2.0 * np.pi * base_frequency_hz
    check_limits(robot, limits, q_start, w_f)
    base = BaseParameters.of(robot)
    t = np.linspace(0.0, 1.0 / base_frequency_hz, samples, endpoint=False)
    rng = np.random.default_rng(seed)
    x0 = rng.normal(0.0, 0.15, size=N * 2 * (HARMONICS - 1))

    def series_of(x):
        return FourierSeries.from_free(w_f, q_start, x)

    def cost(x):
        series = series_of(x)
        q, qd, qdd = series(t)
        usage = limit_usage(series, robot, limits, samples=samples // 2)
        excess = np.concatenate([np.maximum(u - 0.95, 0.0) for u in usage.values()])
        return np.log(condition_number(base, robot, q, qd, qdd)) + 1e3 * excess @ excess

    x = minimize(cost, x0, method="L-BFGS-B", options={"maxiter": iterations}).x
    series = _shrink_to_limits(series_of(x), robot, limits)
    q, qd, qdd = series(t)
    design = Design(
        series, condition_number(base, robot, q, qd, qdd), limit_usage(series, robot, limits)
    )
    _check_excited(design, robot)
    return design


def _check_excited(design: Design, robot) -> None:
    """ExcitationError naming the joints whose speeds, inside the limits, span less than their
    breakaway speed over a period (identification would refuse the run:
    cosim.identification.excited), with the limit that held each back."""
    from cosim.identification.excited import SPAN_OF_W_BRK

    _, qd, _ = design.series(np.linspace(0.0, design.series.period, 400, endpoint=False))
    span = np.ptp(qd, axis=0)
    weak = span < SPAN_OF_W_BRK * robot.friction.w_brk
    if weak.any() or not np.isfinite(design.condition_number):
        names = list(design.usage)
        usage = np.vstack([design.usage[n] for n in names])
        raise ExcitationError(
            "inside the limits joint(s) "
            + ", ".join(
                f"{j + 1} (speeds spanning {span[j]:.3g} rad/s, below its breakaway speed "
                f"{robot.friction.w_brk[j]:.3g} rad/s; its {names[int(np.argmax(usage[:, j]))]} "
                f"limit {100 * usage[:, j].max():.1f} % used)"
                for j in np.flatnonzero(weak)
            )
            + " move too little to be identified; condition number "
            f"{design.condition_number:.4g}"
        )


SHRUNK_USAGE = 0.98  # of every limit, at most, after _shrink_to_limits
SHRINK_ROUNDS = 50


def _shrink_to_limits(series: FourierSeries, robot, limits: Limits) -> FourierSeries:
    """The series with each joint's coefficients scaled down until it uses <= 98 % of every
    limit (scaling a joint's coefficients scales its excursion, speed and acceleration; the
    torque keeps what gravity needs); ExcitationError naming the joints and limits still
    exceeded after SHRINK_ROUNDS rounds."""
    for _ in range(SHRINK_ROUNDS):
        usage = limit_usage(series, robot, limits)
        worst = np.max(np.vstack(list(usage.values())), axis=0)
        if worst.max() <= SHRUNK_USAGE:
            return series
        scale = np.where(worst > SHRUNK_USAGE, 0.97 / worst, 1.0)[:, None]
        series = FourierSeries(series.w_f, series.q_start, series.a * scale, series.b * scale)
    over = [
        f"joint {j + 1} {name} {100 * u[j]:.1f} %"
        for name, u in usage.items()
        for j in np.flatnonzero(u > SHRUNK_USAGE)
    ]
    raise ExcitationError(
        f"no excitation inside the limits found: after scaling the series "
        f"down {SHRINK_ROUNDS} times it still uses " + ", ".join(over) + " of the limit"
    )
