"""Gear relations (Eqs. 27-31) and the rigid / elastic transmission between motor and joint.

Sign conventions: ``tau_m`` is the motor's air-gap torque (motor side), ``tau_j`` the torque
the transmission applies to the joint (joint side, what the mechanics receives), ``tau_f`` the
friction torque opposing motion. All functions are vectorised over the six joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.friction import friction_torque
from cosim.robot import Friction, Robot


def motor_angle(n, q):
    """Eq. 27: theta_m = n q (rad, motor side)."""
    return n * q


def joint_torque_from_motor(n, tau_m, eta=1.0, omega_m=None):
    """Eq. 27 with a gear efficiency: tau = n eta tau_m when the motor drives the load, and
    n tau_m / eta when the load drives the motor (power flowing back); ``eta = 1`` is the
    paper's ideal gear. Without ``omega_m`` the motoring direction is assumed.
    """
    tau_m = np.asarray(tau_m, dtype=float)
    if omega_m is None or np.all(np.asarray(eta) == 1.0):
        return n * eta * tau_m
    motoring = tau_m * np.asarray(omega_m) >= 0.0
    return np.where(motoring, n * eta * tau_m, n * tau_m / eta)


def reflected_inertia(J_m, n):
    """Eq. 28: rotor inertia seen from the joint, B_m = J_m n^2 (kg*m^2)."""
    return J_m * n**2


def motor_side_torque(M, f, qdd, n, J_m):
    """Eq. 31: motor torques needed for joint accelerations ``qdd``.

    ``(I_m + diag(m_ii / n^2)) theta_m_dd + diag(1/n) (sum_j Mbar_j qdd_j + f) = tau_m``,
    with theta_m_dd = n qdd and Mbar the mass matrix without its diagonal. ``M`` (6,6) is the
    link mass matrix (no rotor), ``f`` (6,) = c + g + friction (Eq. 32).
    """
    M = np.asarray(M, dtype=float)
    diag = np.diag(M)
    M_bar = M - np.diag(diag)
    thetadd_m = n * qdd
    return (J_m + diag / n**2) * thetadd_m + (M_bar @ qdd + f) / n


@dataclass(frozen=True)
class RigidOutput:
    tau_j: np.ndarray  # joint torque into the mechanics, N*m
    dtau_dq: np.ndarray  # d tau_j / d q, N*m/rad
    dtau_dqd: np.ndarray  # d tau_j / d qd, N*m*s/rad
    theta_m: np.ndarray  # rad
    omega_m: np.ndarray  # rad/s
    tau_friction: np.ndarray  # joint-side friction torque, N*m


def _gear_of(robot: Robot, friction_model: str | None) -> dict:
    """What both gears take from the robot: ratio, efficiency and the joint-side friction (its
    law ``friction_model``, else the robot file's)."""
    return {
        "n": robot.gear_ratio,
        "eta": robot.gear_efficiency,
        "friction": robot.friction,
        "friction_model": friction_model or robot.friction.model,
    }


@dataclass(frozen=True)
class RigidGear:
    """Per-joint data of the rigid transmission (arrays (6,)) and its joint-side friction."""

    n: np.ndarray
    eta: np.ndarray
    friction: Friction
    friction_model: str

    @classmethod
    def from_robot(cls, robot: Robot, friction_model: str | None = None) -> "RigidGear":
        return cls(**_gear_of(robot, friction_model))

    def output(self, tau_m, q, qd) -> RigidOutput:
        """Rigid gear (the paper, Section 4.2): ``tau_j = eta n tau_m - T_f(qd)``,
        theta_m = n q (Eq. 27). The rotor inertia is NOT here: it is the mechanics' armature
        J_m n^2 (Eq. 30)."""
        tau_f, dtau_f = friction_torque(self.friction, qd, self.friction_model)
        omega_m = self.n * qd
        tau_j = joint_torque_from_motor(self.n, tau_m, self.eta, omega_m) - tau_f
        return RigidOutput(
            tau_j, np.zeros_like(tau_j), -dtau_f, motor_angle(self.n, q), omega_m, tau_f
        )


def rigid(robot: Robot, tau_m, q, qd, friction_model: str | None = None) -> RigidOutput:
    """:meth:`RigidGear.output` with the robot file's data."""
    return RigidGear.from_robot(robot, friction_model).output(tau_m, q, qd)


def elastic_joint_torque(k, d, n, theta_m, omega_m, q, qd):
    """Spring-damper gear: ``tau_j = k (theta_m/n - q) + d (omega_m/n - qd)`` (joint side)."""
    return k * (theta_m / n - q) + d * (omega_m / n - qd)


def static_deflection(robot: Robot, tau_j):
    """Joint-side windup of the elastic gear at rest under torque ``tau_j``: tau_j / k (rad)."""
    return np.asarray(tau_j, dtype=float) / robot.k_gear


@dataclass(frozen=True)
class RotorState:
    """The elastic gear's state between communication steps (arrays (6,)): the rotors (rad,
    rad/s, motor side), their mean over the last step (the state whose torque the link felt
    over it) and that step's start of the joint and size, ``(q, qd, h)`` (None before the
    first step)."""

    theta_m: np.ndarray
    omega_m: np.ndarray
    theta_bar: np.ndarray
    omega_bar: np.ndarray
    last_step: tuple | None = None


class HeldJointError(ValueError):
    """The elastic gear's joint inputs did not change over a step in which the joint moved."""

    def __init__(self, joint: int, qd: float, h: float):
        self.joint = joint
        super().__init__(
            f"q[{joint + 1}] did not change over the last step (h = {h:g} s) although "
            f"qd[{joint + 1}] = {qd:.6g} rad/s: the joint inputs are held, so the mechanics "
            f"steps slower than this unit; step the mechanics at this unit's rate"
        )


def held_joint(q0, qd0, q1, h: float) -> int | None:
    """The first joint whose angle stayed bit-identical over a step of ``h`` although its speed
    at the start, qd0, should have moved it by far more than rounding (|qd0| h > 1e-12 rad
    (1 + |q0|)): the sign of inputs held by a slower source. None when every joint is fresh."""
    moved = np.abs(qd0) * h > 1e-12 * (1.0 + np.abs(q0))
    held = np.flatnonzero(moved & (q1 == q0))
    return int(held[0]) if held.size else None


@dataclass(frozen=True)
class ElasticGear:
    """Per-joint data of the elastic transmission (arrays (6,)): ratio, efficiency, rotor
    inertia (kg*m^2), stiffness (N*m/rad) and damping (N*m*s/rad) on the joint side, and the
    joint-side friction at the gear output."""

    n: np.ndarray
    eta: np.ndarray
    J_m: np.ndarray
    k: np.ndarray
    d: np.ndarray
    friction: Friction
    friction_model: str

    @classmethod
    def from_robot(cls, robot: Robot, friction_model: str | None = None) -> "ElasticGear":
        return cls(
            **_gear_of(robot, friction_model),
            J_m=robot.motors.J_m,
            k=robot.k_gear,
            d=robot.d_gear,
        )

    def joint_torque(self, theta_m, omega_m, q, qd):
        return elastic_joint_torque(self.k, self.d, self.n, theta_m, omega_m, q, qd)

    def rotor_accel(self, tau_m, theta_m, omega_m, q, qd):
        """(omega_m_dot, its slopes d/dtheta_m and d/domega_m, tau_j, tau_f)."""
        tau_j = self.joint_torque(theta_m, omega_m, q, qd)
        tau_f, dtau_f = friction_torque(self.friction, omega_m / self.n, self.friction_model)
        scale = 1.0 / (self.n * self.eta * self.J_m)
        accel = tau_m / self.J_m - (tau_j + tau_f) * scale
        d_theta = -self.k / self.n * scale
        d_omega = -(self.d + dtau_f) / self.n * scale
        return accel, d_theta, d_omega, tau_j, tau_f

    def static_balance(self, tau_m, q, qd) -> RotorState:
        """The rotors in static balance with the motor torque (windup tau_j / k with
        tau_j = eta n tau_m), turning with the joint (omega_m = n qd)."""
        tau_static = self.eta * self.n * tau_m
        theta_m = self.n * (q + tau_static / self.k)
        omega_m = self.n * qd
        return RotorState(theta_m, omega_m, theta_m, omega_m)

    def communication_step(
        self, state: RotorState, tau_m, q, qd, h: float, substeps: int
    ) -> RotorState:
        """One communication step of the elastic drivetrain unit, which steps before the
        mechanics (Gauss-Seidel): the joint's (q, qd) are its state at the step's start.

        1. The last step moved the joint at its start speed (:meth:`step`), but the link went
           to (q, qd): the rotors take the impulse they missed (:meth:`missed_impulse`) into
           their momentum now, so over every step the gear's torque acts equally on rotor and
           link (action = reaction). Without it the rotor sees the link's speed h/2 late,
           and the spring-damper's internal torque creates momentum d h/2 per unit of the
           link's speed change: a first-order error (twin_ctc_elastic at 0.1 ms steps,
           where the wrist breaks away: 6.1e-3 rad without, 2.3e-4 rad with).
        2. The rotors over [t, t + h) with tau_m held (:meth:`step`).
        3. The link feels the spring over the whole step the mechanics takes next: the
           outputs use the rotors' mean state over the step (trapezoid), not the end state,
           which would lead by half a step (a negative damping k h / 2).

        Needs fresh joint inputs at every step (the mechanics steps with this unit): raises
        :class:`HeldJointError` when the joint's inputs held still over the last step while
        its speed says it moved (:func:`held_joint`)."""
        omega_start = state.omega_m
        if state.last_step is not None:
            q0, qd0, h0 = state.last_step
            joint = held_joint(q0, qd0, q, h0)
            if joint is not None:
                raise HeldJointError(joint, qd0[joint], h0)
            omega_start = omega_start + self.missed_impulse(q0, qd0, q, qd, h0) / (
                self.n * self.eta * self.J_m
            )
        theta_m, omega_m = self.step(state.theta_m, omega_start, tau_m, q, qd, h, substeps)
        return RotorState(
            theta_m,
            omega_m,
            0.5 * (state.theta_m + theta_m),
            0.5 * (omega_start + omega_m),
            (q, qd, h),
        )

    def missed_impulse(self, q0, qd0, q1, qd1, h: float):
        """The joint-side impulse (N*m*s) the rotors missed in a step of ``h`` in which
        :meth:`step` moved the joint as q0 + qd0 (t - t0), while it really went from
        (q0, qd0) to (q1, qd1): the integral of k (q - q_pred) + d (qd - qd_pred) over the
        step. The damper part is exact, d ((q1 - q0) - qd0 h); the spring part takes the
        joint's path as the cubic Hermite between the two ends,
        integral of q - q_pred = h/2 ((q1 - q0) - qd0 h) + h^2 (qd0 - qd1) / 12.
        The link felt the rotors' mean state over the step, so adding this to the rotors'
        momentum makes the gear's torque act equally on both sides (action = reaction)."""
        dq = (q1 - q0) - qd0 * h
        return (self.k * (0.5 * h) + self.d) * dq + self.k * (h * h) * (qd0 - qd1) / 12.0

    def joint_motion_rate(self, qd):
        """d omega_m_dot / dt from the joint moving at ``qd`` (the spring's end moves): the
        explicit time dependence of the rotor's ODE, k qd / (n eta J_m) (rad/s^3)."""
        return self.k * qd / (self.n * self.eta * self.J_m)

    def step(self, theta_m, omega_m, tau_m, q, qd, h: float, substeps: int):
        """Advance the rotors over ``h`` with tau_m held and the joint moving as
        q + qd*(t - t0) (its value and speed at the step's start). ROS2 (two-stage, L-stable
        Rosenbrock) per sub-step in its non-autonomous form: the joint's motion is an
        explicit time dependence of the rotor's ODE, and its rate a_t (joint_motion_rate)
        enters the stages as + g a_t and - g a_t (Verwer et al., SIAM J. Sci. Comput. 20,
        1999; the autonomous form on (rotor, t)). Without it the step is not exact on the
        sliding solution (joint and rotor turning together at a constant speed): it leaves
        an O(h^3) error in the rotor's speed every step (3.3e-4 rad/s joint side for the
        wrist sliding at 2.5 rad/s, h = 0.1 ms). The 2x2 stage systems are solved per joint
        in closed form. Returns (theta_m, omega_m)."""
        dt = h / substeps
        g = (1.0 + 1.0 / np.sqrt(2.0)) * dt
        g_a_t = g * self.joint_motion_rate(qd)
        for j in range(substeps):
            s0 = j * dt
            a0, a_th, a_om, _, _ = self.rotor_accel(tau_m, theta_m, omega_m, q + qd * s0, qd)
            det = 1.0 - g * a_om - g * g * a_th

            def solve(r_th, r_om):
                k_om = (r_om + g * a_th * r_th) / det
                return r_th + g * k_om, k_om

            k1_th, k1_om = solve(omega_m, a0 + g_a_t)
            th1, om1 = theta_m + dt * k1_th, omega_m + dt * k1_om
            a1 = self.rotor_accel(tau_m, th1, om1, q + qd * (s0 + dt), qd)[0]
            k2_th, k2_om = solve(om1 - 2.0 * k1_th, a1 - 2.0 * k1_om - g_a_t)
            theta_m = theta_m + dt * (1.5 * k1_th + 0.5 * k2_th)
            omega_m = omega_m + dt * (1.5 * k1_om + 0.5 * k2_om)
        return theta_m, omega_m
