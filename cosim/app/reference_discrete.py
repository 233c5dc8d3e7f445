"""The reference's discrete parts: the joint controller at its samples and the drives' FOC
sample at each PWM period."""

from __future__ import annotations

import numpy as np

from cosim.app.reference_config import ControllerConfig, N
from cosim.control import ControllerModel, DifferenceVelocity, Encoder, Gains, joint_torque
from cosim.pmsm import DriveParams, DriveState, sample_foc
from cosim.trajectory import CircleJointReference, eq23_profile


class DiscreteController:
    """The controller unit's sample, with the same :mod:`cosim.control` functions: encoder
    quantisation of q, backward-difference speed, reference, control law, ``tau_m_ref``."""

    def __init__(self, config: ControllerConfig, q0):
        self.c = config
        robot = config.robot
        self.n = robot.gear_ratio.copy()
        self.gains = Gains(config.kp, config.kd)
        self.model = ControllerModel(
            robot,
            armature=config.model_armature,
            friction_model=config.model_friction.model,
            friction=config.model_friction,
        )
        self.encoder = Encoder(self.n, config.encoder_bits)
        self.velocity = DifferenceVelocity(self.encoder.joint_angle(q0), config.sample_time)
        if config.trajectory == "joint":
            self.reference = lambda t: eq23_profile(
                t, config.theta0, config.thetar, config.T_motion
            )
        elif config.trajectory == "hold":
            zero = np.zeros(N)
            self.reference = lambda t: (config.theta0, zero, zero)
        else:
            self.reference = CircleJointReference(
                robot, config.circle, q_seed=np.asarray(q0, float).copy(), branch=config.ik_branch
            )
            self.reference(0.0)

    def sample(self, t: float, q, qd) -> np.ndarray:
        """tau_m_ref (6,) N*m from the joint angle q (rad) and speed qd (rad/s) at t."""
        c = self.c
        q_enc = self.encoder.joint_angle(q)
        qd_diff = self.velocity.update(q_enc)
        qd_used = np.asarray(qd, float).copy() if c.velocity_source == "measured" else qd_diff
        tau = joint_torque(
            c.mode,
            c.friction_feedforward,
            self.model,
            self.gains,
            t,
            q_enc,
            qd_used,
            self.reference(t),
            (c.tau_amplitude, c.tau_period),
        )
        return tau / self.n  # Eq. 34's diag(1/n)


def foc_sample(
    params: DriveParams, state: DriveState, i_dq, tau_m_ref, theta_m, omega_m
) -> DriveState:
    """The drives' sample at a PWM instant t_k (steps 1-2 of :func:`cosim.pmsm.drive_step`):
    phase currents from the true i_dq (6, 2) A at the true theta_m (6,) rad, the encoder
    reading, the FOC with omega_m (6,) rad/s as its speed. Returns the new discrete state; its
    ``v_ab_cmd`` is applied in the NEXT period, while ``state.v_ab_cmd`` is applied in this
    one. ``i_dq`` of the returned state is that of the input (the continuous state lives in
    the solver)."""
    omega_e = params.pole_pairs * omega_m
    theta_e = params.pole_pairs * theta_m
    ctrl = sample_foc(params, state, i_dq, tau_m_ref, theta_m, theta_e, omega_e)
    return DriveState(
        np.asarray(i_dq, float).copy(), ctrl.integrator, ctrl.v_ab_next, ctrl.i_dq_model
    )
