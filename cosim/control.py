"""Joint controllers of the twin (Section 5) and the encoder model.

All laws return the motor-side torque command ``tau_m_ref`` (N*m, before the gears), as the
paper's Eq. 34 does with its ``diag(1/n)``:

- ``computed_torque``: Eq. 34,
  ``tau_m = diag(1/n) M(q) [qdd_d + Kp (q_d - q) + Kd (qd_d - qd)] + diag(1/n) f(q, qd)``,
  with ``f = c + g + friction`` (Eq. 32);
- ``id_feedforward``: the Section 3.4 scheme, ``tau_m = diag(1/n) [M(q_d) qdd_d + f(q_d, qd_d)]``
  with no feedback;
- ``pd_gravity``: ``tau_m = diag(1/n) [Kp (q_d - q) + Kd (qd_d - qd) + g(q)]`` (gains in
  N*m/rad and N*m*s/rad);
- ``open_loop_torque``: the Eq. 22 joint torques, ``tau_m = diag(1/n) tau(t)``.

The controller's model (M, c, g from Pinocchio) may differ from the plant's: another payload,
no armature, another friction model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from cosim.friction import friction_torque, friction_torque_libm
from cosim.robot import Friction, Robot, pinocchio_model
from cosim.trajectory import eq22_torque

_LOWER = np.tril_indices(6, -1)
MODES = ("computed_torque", "id_feedforward", "pd_gravity", "open_loop_torque")
FRICTION_FEEDFORWARD = ("none", "measured", "reference")
# the paper's computed-torque gains (Eq. 36): kp = w^2 and kd = 2 w, a critically damped error
# of natural frequency w = 10 rad/s (the controller unit's defaults, and the client's)
KP_EQ36_1_S2 = 100.0
KD_EQ36_1_S = 20.0


class ControllerModel:
    """The controller's own dynamic model: M(q), f(q, qd) of Eqs. 30-32."""

    def __init__(
        self,
        robot: Robot,
        armature: bool = True,
        friction_model: str = "none",
        friction: Friction | None = None,
    ):
        self.model = pinocchio_model(robot, armature=armature)
        self.data = self.model.createData()
        self.n = robot.gear_ratio.copy()
        self.friction = friction or robot.friction
        self.friction_model = friction_model

    def mass_matrix(self, q) -> np.ndarray:
        M = pin.crba(self.model, self.data, q).copy()  # Pinocchio fills the upper triangle
        M[_LOWER] = M.T[_LOWER]
        return M

    def bias(self, q, qd) -> np.ndarray:
        """c(q, qd) + g(q) (N*m)."""
        return pin.nonLinearEffects(self.model, self.data, q, qd).copy()

    def gravity(self, q) -> np.ndarray:
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def friction_torque(self, qd) -> np.ndarray:
        return friction_torque(self.friction, qd, self.friction_model)[0]


@dataclass(frozen=True)
class Gains:
    kp: np.ndarray  # 1/s^2 for computed torque, N*m/rad for PD+gravity
    kd: np.ndarray  # 1/s for computed torque, N*m*s/rad for PD+gravity


def computed_torque(
    model: ControllerModel, gains: Gains, q, qd, q_d, qd_d, qdd_d, friction_speed=None
) -> np.ndarray:
    """Eq. 34 (joint side before the division by n); ``friction_speed`` is the speed the
    friction term of f is evaluated at (the measured one in Eq. 32; None: no friction)."""
    v = qdd_d + gains.kp * (q_d - q) + gains.kd * (qd_d - qd)
    tau = model.mass_matrix(q) @ v + model.bias(q, qd)
    if friction_speed is not None:
        tau = tau + model.friction_torque(friction_speed)
    return tau


def computed_torque_rnea(
    model: ControllerModel, gains: Gains, q, qd, q_d, qd_d, qdd_d, friction_speed=None
) -> np.ndarray:
    """Eq. 34 as the controller unit computes it: ``M(q) v + c(q, qd) + g(q)`` is the inverse
    dynamics at the acceleration ``v = qdd_d + Kp (q_d - q) + Kd (qd_d - qd)``, one RNEA pass
    (:func:`computed_torque` forms ``M v + b``: the same torque to rounding), and the friction
    term through libm (:func:`cosim.friction.friction_torque_libm`): the unit's numbers to the
    bit, for a controller outside the twin that must reproduce it (cosim.ctc_client)."""
    v = qdd_d + gains.kp * (q_d - q) + gains.kd * (qd_d - qd)
    tau = pin.rnea(model.model, model.data, q, qd, v).copy()
    if friction_speed is not None:
        tau = tau + friction_torque_libm(model.friction, friction_speed, model.friction_model)
    return tau


def id_feedforward(model: ControllerModel, q_d, qd_d, qdd_d, friction: bool = False):
    """Inverse dynamics of the reference (Section 3.4), joint side."""
    tau = pin.rnea(model.model, model.data, q_d, qd_d, qdd_d).copy()
    return tau + model.friction_torque(qd_d) if friction else tau


def pd_gravity(model: ControllerModel, gains: Gains, q, qd, q_d, qd_d) -> np.ndarray:
    return gains.kp * (q_d - q) + gains.kd * (qd_d - qd) + model.gravity(q)


def joint_torque(
    mode: str,
    friction_feedforward: str,
    model: ControllerModel,
    gains: Gains,
    t,
    q,
    qd,
    reference,
    open_loop,
) -> np.ndarray:
    """The joint torques (6,) N*m of the law ``mode`` (one of the above by name) at t from the
    measured ``q``, ``qd`` and ``reference`` (q_d, qd_d, qdd_d); ``friction_feedforward``
    "none", "measured" (at qd) or "reference" (at qd_d); ``open_loop``: Eq. 22's amplitude
    (N*m) and period (s)."""
    q_d, qd_d, qdd_d = reference
    if mode == "open_loop_torque":
        return eq22_torque(t, *open_loop)
    if mode == "id_feedforward":
        return id_feedforward(model, q_d, qd_d, qdd_d, friction=friction_feedforward != "none")
    if mode == "pd_gravity":
        return pd_gravity(model, gains, q, qd, q_d, qd_d)
    speed = {"none": None, "measured": qd, "reference": qd_d}[friction_feedforward]
    return computed_torque(model, gains, q, qd, q_d, qd_d, qdd_d, speed)


class Encoder:
    """Motor-side absolute encoder: 2**bits counts per motor revolution (0 bits: ideal)."""

    def __init__(self, n: np.ndarray, bits: int):
        self.n = n
        self.resolution = 2 * np.pi / 2**bits if bits > 0 else 0.0  # rad, motor side

    def joint_angle(self, q) -> np.ndarray:
        """The joint angle the controller sees: motor angle n q quantised, divided by n."""
        if not self.resolution:
            return np.asarray(q, dtype=float).copy()
        return np.round(self.n * q / self.resolution) * self.resolution / self.n


class DifferenceVelocity:
    """qd estimate by backward difference of successive encoder samples (the paper: 'typically
    estimated by numerical differentiation of the encoder measurements')."""

    def __init__(self, q0, sample_time: float):
        self.q_prev = np.asarray(q0, dtype=float).copy()
        self.Ts = sample_time

    def update(self, q_enc) -> np.ndarray:
        qd = (q_enc - self.q_prev) / self.Ts
        self.q_prev = q_enc.copy()
        return qd
