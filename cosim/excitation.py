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
    return Limits(robot.q_lower + POSITION_MARGIN, robot.q_upper - POSITION_MARGIN,
                  SPEED_FRACTION * robot.motors.omega_max / robot.gear_ratio, QDD_MAX.copy(),
                  TORQUE_FRACTION * robot.motors.tau_peak * robot.gear_ratio)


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
    return {"position": np.abs(q - mid).max(axis=0) / half,
            "speed": np.abs(qd).max(axis=0) / limits.qd_max,
            "acceleration": np.abs(qdd).max(axis=0) / limits.qdd_max,
            "torque": np.abs(tau).max(axis=0) / limits.tau_max}


@dataclass(frozen=True)
class Design:
    series: FourierSeries
    condition_number: float  # of the base regressor over one period (unit-norm columns)
    usage: dict  # limit_usage of the series


def design_excitation(robot, base_frequency_hz: float = 0.1, q_start=None,
                      limits: Limits | None = None, seed: int = 0, iterations: int = 150,
                      samples: int = 200) -> Design:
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
    w_f = 2.0 * np.pi * base_frequency_hz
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
    return Design(series, condition_number(base, robot, q, qd, qdd),
                  limit_usage(series, robot, limits))


def _shrink_to_limits(series: FourierSeries, robot, limits: Limits) -> FourierSeries:
    """The series with each joint's coefficients scaled down until it uses <= 98 % of every
    limit (scaling a joint's coefficients scales its excursion, speed and acceleration)."""
    for _ in range(50):
        usage = limit_usage(series, robot, limits)
        worst = np.max(np.vstack(list(usage.values())), axis=0)
        if worst.max() <= 0.98:
            return series
        scale = np.where(worst > 0.98, 0.97 / worst, 1.0)[:, None]
        series = FourierSeries(series.w_f, series.q_start, series.a * scale, series.b * scale)
    raise ValueError("no excitation inside the limits found (the torque limit cannot be met?)")
