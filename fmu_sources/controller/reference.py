"""The controller unit's Python reference: the slave of :data:`fmu_sources.controller.TABLE` on
the physics packages (cosim.control, cosim.trajectory, cosim.excitation, cosim.friction), run
in-process by the tests that hold the native FMU (controller.cpp and its parts) to it.

Its model robot is the ``model_`` robot parameters (:func:`robot_from_values`, joint limits
included for the IK), the rest of the robot (motors but J_m, drive data) from the packaged
robot file.
"""

from __future__ import annotations

import numpy as np

from cosim.control import ControllerModel, DifferenceVelocity, Encoder, Gains, joint_torque
from cosim.excitation import HARMONICS, FourierSeries
from cosim.robot import Friction, load_robot
from cosim.trajectory import Circle, CircleJointReference, eq23_profile
from fmu_sources.build import default_robot_file
from fmu_sources.controller import N, TABLE, ik_branch
from fmu_sources.robot_parameters import robot_from_values
from fmu_sources.slave import FmuError, Slave


class ControllerSlave(Slave):
    table = TABLE

    def exit_initialization_mode(self, t: float) -> None:
        name = self.instance_name
        self.mode = self.choice("mode")
        self.trajectory = self.choice("trajectory")
        self.velocity_source = self.choice("velocity_source")
        self.friction_ff = self.choice("friction_feedforward")
        model_friction = self.choice("model_friction")
        self.Ts = self.real("sample_time")
        if not self.Ts > 0:
            raise FmuError(f"{name}: sample_time must be > 0 s, got {self.Ts}")
        if self.real("T_motion") <= 0:
            raise FmuError(f"{name}: T_motion must be > 0 s, got {self.real('T_motion')}")
        robot = robot_from_values(
            self.view, load_robot(default_robot_file()), prefix="model_", limits=True
        )
        self.n = robot.gear_ratio.copy()
        self.gains = Gains(self.view("kp"), self.view("kd"))
        friction = Friction(
            model_friction,
            self.view("model_T_brk").copy(),
            self.view("model_w_brk").copy(),
            self.view("model_T_C").copy(),
            self.view("model_f_v").copy(),
        )
        if np.any(friction.w_brk <= 0) or np.any(friction.T_C < 0) or np.any(friction.f_v < 0):
            raise FmuError(
                f"{name}: model friction needs model_w_brk > 0, model_T_C >= 0 and model_f_v >= 0"
            )
        self.model = ControllerModel(
            robot,
            armature=bool(self.param("model_armature")),
            friction_model=model_friction,
            friction=friction,
        )
        bits = int(self.param("encoder_bits"))
        if not 0 <= bits <= 48:
            raise FmuError(f"{name}: encoder_bits must be in 0..48, got {bits}")
        self.encoder = Encoder(self.n, bits)
        self.reference = self._make_reference(robot)
        q_enc = self.encoder.joint_angle(self.view("q_meas"))
        self.velocity = DifferenceVelocity(q_enc, self.Ts)
        self.next_sample = t
        self._sample(t)

    def _make_reference(self, robot):
        theta0, thetar = self.view("theta0").copy(), self.view("thetar").copy()
        T = self.real("T_motion")
        if self.trajectory == "joint":
            return lambda t: eq23_profile(t, theta0, thetar, T)
        if self.trajectory == "hold":
            zero = np.zeros(N)
            return lambda t: (theta0, zero, zero)
        if self.trajectory == "fourier":
            return self._fourier_series(theta0)
        circle = Circle(
            self.view("circle_center").copy(),
            self.real("circle_radius"),
            self.view("circle_zyz").copy(),
            T,
        )
        reference = CircleJointReference(
            robot,
            circle,
            q_seed=self.view("q_meas").copy(),
            branch=ik_branch(self.choice("ik_branch")),
        )
        self._reference_at(reference, 0.0)
        return reference

    def _fourier_series(self, theta0: np.ndarray) -> FourierSeries:
        """The excitation series of the parameters, written so that it starts at rest at theta0
        (cosim.excitation: the first harmonic is the one the coefficients' sums fix)."""
        f = self.real("fourier_frequency")
        if not f > 0:
            raise FmuError(f"{self.instance_name}: fourier_frequency must be > 0 Hz, got {f}")
        a = self.view("fourier_a").reshape(N, HARMONICS).copy()
        b = self.view("fourier_b").reshape(N, HARMONICS).copy()
        l = np.arange(1, HARMONICS + 1)
        for name, residue in (("fourier_a", a.sum(axis=1)), ("fourier_b", (l * b).sum(axis=1))):
            bad = np.flatnonzero(np.abs(residue) > 1e-9)
            if bad.size:
                raise FmuError(
                    f"{self.instance_name}: {name} of joint {bad[0] + 1} does not "
                    f"start at rest (sum {'' if name == 'fourier_a' else 'l * '}"
                    f"{name[-1]}_l = {residue[bad[0]]:.3g}, expected 0)"
                )
        return FourierSeries(2.0 * np.pi * f, theta0, a, b)

    def _reference_at(self, reference, t: float):
        """(q_d, qd_d, qdd_d) at t; FmuError naming the time when the circle cannot be
        followed there (a pose out of reach or the limits, a singular flange Jacobian)."""
        try:
            return reference(t)
        except ValueError as exc:
            raise FmuError(f"{self.instance_name}: {exc}") from None
        except np.linalg.LinAlgError:
            raise FmuError(
                f"{self.instance_name}: circle at t = {t:.6g} s: the flange Jacobian is singular"
            ) from None

    def _sample(self, t: float) -> None:
        """One controller period starting at t: read the inputs, compute, hold the outputs."""
        q = self.encoder.joint_angle(self.view("q_meas"))
        qd_diff = self.velocity.update(q)
        qd = self.view("qd_meas").copy() if self.velocity_source == "measured" else qd_diff
        q_d, qd_d, qdd_d = self._reference_at(self.reference, t)
        open_loop = (self.real("tau_amplitude"), self.real("tau_period"))
        # self.gains: views, tunable gains take effect at the next sample
        tau = joint_torque(
            self.mode,
            self.friction_ff,
            self.model,
            self.gains,
            t,
            q,
            qd,
            (q_d, qd_d, qdd_d),
            open_loop,
        )
        self.view("tau_ref")[:] = tau
        self.view("tau_m_ref")[:] = tau / self.n  # Eq. 34's diag(1/n)
        self.view("q_ref")[:] = q_d
        self.view("qd_ref")[:] = qd_d
        self.view("qdd_ref")[:] = qdd_d
        self.view("err")[:] = q_d - q
        self.view("qd_est")[:] = qd
        self.next_sample = t + self.Ts

    def do_step(self, t: float, h: float) -> None:
        # samples fall at t0 + k*Ts; a step may cover several (or none) of them
        end = t + h
        tolerance = 1e-9 * self.Ts
        while self.next_sample < end - tolerance:
            if self.next_sample < t - tolerance:  # a master stepping past samples: catch up
                self.next_sample = t
            self._sample(self.next_sample)
