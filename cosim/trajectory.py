"""The paper's reference signals, with analytic derivatives.

- ``sine_blend`` is the normalised profile shared by Eqs. 3 and 23: ``s - sin(2 pi s) / (2 pi)``
  for ``s = (t - t0) / T`` in [0, 1], held at 0 before and 1 after.
- ``eq23_profile``: joint-space motion (Eq. 23; with the Eq. 35 amplitudes for Section 5).
- ``Circle``: the Cartesian circle of Eqs. 3-4 (position, velocity, acceleration; fixed ZYZ
  orientation).
- ``eq22_torque``: the sinusoidal joint torques of the forward-dynamics test (Eq. 22).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * np.pi


def sine_blend(t, T, t0=0.0):
    """Normalised Eq. 3 / Eq. 23 profile and its time derivatives: (b, db/dt, d2b/dt2).

    ``b = s - sin(2 pi s)/(2 pi)``, ``s = (t - t0)/T`` clipped to [0, 1]; b goes 0 -> 1 with zero
    velocity and acceleration at both ends.
    """
    if not T > 0:
        raise ValueError(f"motion time T must be > 0 s, got {T}")
    t = np.asarray(t, dtype=float)
    s = (t - t0) / T
    inside = (s > 0.0) & (s < 1.0)
    s_c = np.clip(s, 0.0, 1.0)
    b = s_c - np.sin(TWO_PI * s_c) / TWO_PI
    db = np.where(inside, (1.0 - np.cos(TWO_PI * s_c)) / T, 0.0)
    ddb = np.where(inside, TWO_PI * np.sin(TWO_PI * s_c) / T**2, 0.0)
    return b, db, ddb


def _sine_blend_scalar(t: float, T: float, t0: float) -> tuple[float, float, float]:
    """:func:`sine_blend` for one time (the controller calls it every sample)."""
    s = (t - t0) / T
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    angle = TWO_PI * s
    return (
        s - math.sin(angle) / TWO_PI,
        (1.0 - math.cos(angle)) / T,
        TWO_PI * math.sin(angle) / T**2,
    )


def eq23_profile(t, theta0, thetar, T, t0=0.0):
    """Eq. 23 joint reference at time ``t`` (scalar): returns (q, qd, qdd), each (6,) in rad.

    ``theta_i(t) = theta_i0 + theta_ir [s - sin(2 pi s)/(2 pi)]``; ``theta0``, ``thetar`` in rad.
    """
    if not T > 0:
        raise ValueError(f"motion time T must be > 0 s, got {T}")
    b, db, ddb = _sine_blend_scalar(float(t), T, t0)
    theta0 = np.asarray(theta0, dtype=float)
    thetar = np.asarray(thetar, dtype=float)
    return theta0 + thetar * b, thetar * db, thetar * ddb


def eq23_profiles(times, theta0, thetar, T, t0=0.0):
    """:func:`eq23_profile` at many times (n,) at once: (q, qd, qdd), each (n, 6), rad."""
    b, db, ddb = sine_blend(np.asarray(times, dtype=float), T, t0)
    theta0 = np.asarray(theta0, dtype=float)
    thetar = np.asarray(thetar, dtype=float)
    return (theta0 + thetar * b[:, None], thetar * db[:, None], thetar * ddb[:, None])


def eq22_torque(t, amplitude=5.0, period=2.0, n_joints=6):
    """Eq. 22: ``tau_i(t) = tau_0 sin(2 pi t / T)`` on every joint (N*m), shape (n_joints,)."""
    return np.full(n_joints, amplitude * np.sin(TWO_PI * float(t) / period))


def eq22_torques(times, amplitude=5.0, period=2.0, n_joints=6):
    """:func:`eq22_torque` at many times (n,) at once: (n, n_joints) N*m."""
    tau = amplitude * np.sin(TWO_PI * np.asarray(times, dtype=float) / period)
    return np.repeat(tau[:, None], n_joints, axis=1)


@dataclass(frozen=True)
class Circle:
    """Eqs. 3-4: flange position on a circle in the XY plane at constant ZYZ orientation.

    ``theta(t) = 2 pi [s - sin(2 pi s)/(2 pi)]``; x = x0 + r cos(theta), y = y0 + r sin(theta),
    z = z0. SI units; ``zyz`` in rad.
    """

    center: np.ndarray  # (3,), m
    radius: float  # m
    zyz: np.ndarray  # (3,), rad
    T: float  # s
    t0: float = 0.0

    @classmethod
    def from_paper(cls, paper: dict) -> "Circle":
        """The circle of the robot file's ``paper.circle`` section (degrees -> rad)."""
        c = paper["circle"]
        return cls(
            np.asarray(c["center"], float),
            float(c["radius"]),
            np.deg2rad(np.asarray(c["zyz_deg"], float)),
            float(c["T"]),
        )

    def angle(self, t):
        """theta(t) of Eq. 3 and its first two derivatives (rad, rad/s, rad/s^2)."""
        b, db, ddb = sine_blend(t, self.T, self.t0)
        return TWO_PI * b, TWO_PI * db, TWO_PI * ddb

    def position(self, t):
        """Eq. 4: flange position, velocity and acceleration at ``t`` (scalar): three (3,)."""
        th, dth, ddth = self.angle(float(t))
        c, s = np.cos(th), np.sin(th)
        r = self.radius
        p = self.center + r * np.array([c, s, 0.0])
        v = r * dth * np.array([-s, c, 0.0])
        a = r * ddth * np.array([-s, c, 0.0]) - r * dth**2 * np.array([c, s, 0.0])
        return p, v, a

    def poses(self, times) -> np.ndarray:
        """(n, 4, 4) flange poses at the times (n,), computed at once (Eqs. 3-4)."""
        from cosim.kinematics import zyz_to_rotation

        th = self.angle(np.asarray(times, dtype=float))[0]
        T = np.zeros((len(th), 4, 4))
        T[:, :3, :3] = zyz_to_rotation(*self.zyz)
        T[:, 0, 3] = self.center[0] + self.radius * np.cos(th)
        T[:, 1, 3] = self.center[1] + self.radius * np.sin(th)
        T[:, 2, 3] = self.center[2]
        T[:, 3, 3] = 1.0
        return T

    def pose(self, t) -> np.ndarray:
        """4x4 homogeneous flange pose at ``t``."""
        from cosim.kinematics import zyz_to_rotation

        T = np.eye(4)
        T[:3, :3] = zyz_to_rotation(*self.zyz)
        T[:3, 3] = self.position(t)[0]
        return T


class CircleJointReference:
    """Joint reference (q, qd, qdd) for the Eq. 3-4 circle via closed-form IK.

    Each call takes the solution nearest the previous one (optionally on a fixed branch), so
    the joint path is continuous. Velocities and accelerations are exact for the Cartesian
    motion: ``qd = J^-1 [v; 0]``, ``qdd = J^-1 ([a; 0] - Jdot qd)`` (orientation is constant),
    with J and Jdot qd from Pinocchio.
    """

    def __init__(self, robot, circle: Circle, q_seed=None, branch=None):
        import pinocchio as pin

        from cosim.robot import pinocchio_model

        self.robot, self.circle, self.branch = robot, circle, branch
        self.model = pinocchio_model(robot)
        self.data = self.model.createData()
        self.flange = self.model.getFrameId("flange")
        self._pin = pin
        self.q_prev = None if q_seed is None else np.asarray(q_seed, dtype=float)

    def __call__(self, t):
        from cosim.kinematics import ik

        pin = self._pin
        p, v, a = self.circle.position(t)
        T = self.circle.pose(t)
        result = ik(self.robot, T, q_seed=self.q_prev, branch=self.branch)
        if not result.ok:
            raise ValueError(f"circle at t = {t:.6g} s unreachable: {result.reason}")
        q = result.q
        J = pin.computeFrameJacobian(self.model, self.data, q, self.flange, pin.LOCAL_WORLD_ALIGNED)
        qd = np.linalg.solve(J, np.concatenate([v, np.zeros(3)]))
        pin.forwardKinematics(self.model, self.data, q, qd, np.zeros(6))
        bias = pin.getFrameClassicalAcceleration(
            self.model, self.data, self.flange, pin.LOCAL_WORLD_ALIGNED
        ).vector
        qdd = np.linalg.solve(J, np.concatenate([a, np.zeros(3)]) - bias)
        self.q_prev = q
        return q, qd, qdd
