"""The reference's continuous plant between two events: rigid-body dynamics, gear, friction
and the motors' currents as one ODE system."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from cosim.app.reference_config import N, ReferenceConfig
from cosim.friction import friction_torque
from cosim.robot import Friction, pinocchio_model


class FrictionCurve:
    """Joint friction torque and slope (Eqs. 24-26) of a robot file's friction section, as
    :func:`cosim.friction.friction_torque` gives them, the law's one Python implementation."""

    def __init__(self, friction: Friction):
        self.friction = friction

    def __call__(self, w) -> tuple[np.ndarray, np.ndarray]:
        """(tau_f, d tau_f / d w) at joint-side speed w (6,) rad/s."""
        return friction_torque(self.friction, w)


class Plant:
    """ODE right-hand side and analytic Jacobian of the twin's continuous part.

    State layout (``slices``): q (6) rad, qd (6) rad/s, then with electrical drives i_d (6),
    i_q (6) A, then with the elastic gear theta_m (6) rad, omega_m (6) rad/s, then the energy
    quadratures e_dc, e_copper, e_friction, e_damper (J). The input held over an interval is
    ``v_ab`` (6, 2) V, the inverter's stationary-frame voltage (averaged drives), or
    ``tau_m_in`` (6,) N*m (ideal drives). ``kinematic=True`` prescribes the joint motion
    (qdd = 0: a locked or constant-speed joint side).

    Equations (per axis; ``theta_e = p theta_m``, ``w_e = p omega_m``, rigid gear
    ``theta_m = n q``)::

        v_dq = park(v_ab, theta_e)                           (the held inverter voltage)
        L_d di_d/dt = v_d - R i_d + w_e L_q i_q
        L_q di_q/dt = v_q - R i_q - w_e (L_d i_d + psi)
        tau_m = 1.5 p (psi i_q + (L_d - L_q) i_d i_q)
        rigid:   tau_j = n tau_m - T_f(qd)                   (Eq. 27, eta = 1)
        elastic: tau_j = k (theta_m/n - q) + d (omega_m/n - qd)
                 J_m domega_m/dt = tau_m - (tau_j + T_f(omega_m/n)) / n
        M(q) qdd + c(q, qd) + g(q) = tau_j                   (Eq. 5 / Eq. 30, Pinocchio ABA)

    The right-hand side is written out here rather than calling :mod:`cosim.pmsm` and
    :mod:`cosim.friction` (the tests check it against them): it is evaluated ~10^5 times.
    """

    ENERGIES = ("e_dc", "e_copper", "e_friction", "e_damper", "e_ext")

    def __init__(self, config: ReferenceConfig, kinematic: bool = False):
        self.config = config
        mech, gear, drv = config.mechanics, config.drivetrain, config.drives
        self.elastic = gear.elastic
        self.electrical = config.fidelity == "averaged"
        self.kinematic = kinematic
        self.model = pinocchio_model(mech.robot, armature=mech.armature)
        self.data = self.model.createData()
        self.armature = (
            np.asarray(self.model.armature, float).copy() if mech.armature else np.zeros(N)
        )
        self.params = drv
        self.n, self.friction = gear.n, FrictionCurve(gear.friction)
        self.J_m, self.k, self.d = gear.J_m, gear.k, gear.d
        self.k_over_n, self.d_over_n = gear.k / gear.n, gear.d / gear.n
        self.inv_n, self.inv_nJ = 1.0 / gear.n, 1.0 / (gear.n * gear.J_m)
        p = drv.pole_pairs
        self.p, self.k_t = p, drv.k_t
        # electrical angle and speed per unit of the state they follow
        self.ratio = p if self.elastic else p * gear.n
        self.R, self.L_d, self.L_q, self.psi = drv.R, drv.L_d, drv.L_q, drv.psi
        self.inv_Ld, self.inv_Lq = 1.0 / drv.L_d, 1.0 / drv.L_q
        self.R_Ld, self.R_Lq = drv.R / drv.L_d, drv.R / drv.L_q
        self.Lq_Ld, self.Ld_Lq = drv.L_q / drv.L_d, drv.L_d / drv.L_q
        self.tm_gain = 1.5 * p  # tau_m = 1.5 p (psi i_q + (L_d - L_q) i_d i_q)
        self.saliency = drv.L_d - drv.L_q
        self.R15 = 1.5 * drv.R
        size = 12
        s = {"q": slice(0, 6), "qd": slice(6, 12)}
        if self.electrical:
            s["i_d"], s["i_q"] = slice(size, size + 6), slice(size + 6, size + 12)
            size += 12
        if self.elastic:
            s["theta_m"], s["omega_m"] = slice(size, size + 6), slice(size + 6, size + 12)
            size += 12
        s["energy"] = slice(size, size + len(self.ENERGIES))
        size += len(self.ENERGIES)
        self.slices, self.size = s, size
        self.v_ab = np.zeros((N, 2))
        self.tau_m_in = np.zeros(N)
        self.f_ext = np.array(mech.f_ext0, float)  # flange wrench (6,), base axes; events set it
        self.flange = self.model.getFrameId("flange")
        self.n_rhs = self.n_jac = 0
        self._eye = np.eye(N)
        self.held = None  # (t0, theta_e0, w_e0) in held_speed mode

    # ---- state helpers ------------------------------------------------------------------

    def initial_state(self, tau_m0=None) -> np.ndarray:
        """Arm at (q0, qd0), currents 0; elastic rotors in static balance with ``tau_m0``
        (the elastic drivetrain unit's start: theta_m = n (q0 + n tau_m0 / k))."""
        m = self.config.mechanics
        y = np.zeros(self.size)
        y[self.slices["q"]], y[self.slices["qd"]] = m.q0, m.qd0
        if self.elastic:
            tau0 = np.zeros(N) if tau_m0 is None else np.asarray(tau_m0, float)
            y[self.slices["theta_m"]] = self.n * (m.q0 + self.n * tau0 / self.k)
            y[self.slices["omega_m"]] = self.n * m.qd0
        return y

    def rotor(self, y) -> tuple[np.ndarray, np.ndarray]:
        """Motor shaft angle (rad) and speed (rad/s), (6,) each."""
        s = self.slices
        if self.elastic:
            return y[s["theta_m"]].copy(), y[s["omega_m"]].copy()
        return self.n * y[s["q"]], self.n * y[s["qd"]]

    def currents(self, y) -> np.ndarray:
        """i_dq (6, 2) A (ideal drives: the steady state i_d = 0, i_q = tau_m / k_t)."""
        if not self.electrical:
            return np.stack([np.zeros(N), self.tau_m_in / self.k_t], axis=-1)
        s = self.slices
        return np.stack([y[s["i_d"]], y[s["i_q"]]], axis=-1)

    def energies(self, y) -> dict[str, float]:
        """Stored energies (J) of the state: link kinetic, rotor kinetic, potential, spring,
        magnetic; and the quadratures (drawn / dissipated since t = 0)."""
        s = self.slices
        q, qd = y[s["q"]], y[s["qd"]]
        e_total = float(pin.computeKineticEnergy(self.model, self.data, q, qd))
        e_arm = 0.5 * float(self.armature @ (qd * qd))
        out = {
            "e_kin": e_total - e_arm,
            "e_pot": float(pin.computePotentialEnergy(self.model, self.data, q)),
            "e_rotor": e_arm,
            "e_spring": 0.0,
        }
        if self.elastic:
            th, om = y[s["theta_m"]], y[s["omega_m"]]
            out["e_rotor"] = e_arm + 0.5 * float(self.J_m @ (om * om))
            out["e_spring"] = 0.5 * float(self.k @ (th / self.n - q) ** 2)
        i_dq = self.currents(y)
        out["e_magnetic"] = (
            0.75 * float(self.L_d @ i_dq[:, 0] ** 2 + self.L_q @ i_dq[:, 1] ** 2)
            if self.electrical
            else 0.0
        )
        for name, value in zip(self.ENERGIES, y[s["energy"]]):
            out[name] = float(value)
        return out

    # ---- the ODE ------------------------------------------------------------------------

    def _angle_speed(self, y):
        """The states theta_e and w_e follow (theta_m, omega_m or q, qd), (6,) each."""
        s = self.slices
        if self.elastic:
            return y[s["theta_m"]], y[s["omega_m"]]
        return y[s["q"]], y[s["qd"]]

    def hold_speed(self, t0: float, y) -> None:
        """Freeze the motor model's speed for the period starting at t0 (``held_speed``
        mode): w_e = p omega_m(t0), theta_e = p (theta_m(t0) + omega_m(t0) (t - t0))."""
        theta_m, omega_m = self.rotor(y)
        self.held = (t0, self.p * theta_m, self.p * omega_m)

    def _electrical_angle_speed(self, t, y):
        """theta_e (rad) and w_e (rad/s), (6,) each: of the true rotor, or held."""
        if self.held is not None:
            t0, theta_e0, w_e0 = self.held
            return theta_e0 + w_e0 * (t - t0), w_e0
        angle, speed = self._angle_speed(y)
        return self.ratio * angle, self.ratio * speed

    def _voltage(self, theta_e):
        """v_d, v_q (6,) V: the held stationary-frame voltage in the rotor frame (Park)."""
        c, sn = np.cos(theta_e), np.sin(theta_e)
        va, vb = self.v_ab[:, 0], self.v_ab[:, 1]
        return c * va + sn * vb, c * vb - sn * va

    def rhs(self, t, y) -> np.ndarray:
        self.n_rhs += 1
        s = self.slices
        q, qd = y[s["q"]], y[s["qd"]]
        dy = np.empty(self.size)
        dy[s["q"]] = qd
        if self.electrical:
            i_d, i_q = y[s["i_d"]], y[s["i_q"]]
            theta_e, w_e = self._electrical_angle_speed(t, y)
            v_d, v_q = self._voltage(theta_e)
            dy[s["i_d"]] = v_d * self.inv_Ld - self.R_Ld * i_d + w_e * self.Lq_Ld * i_q
            dy[s["i_q"]] = (
                v_q * self.inv_Lq
                - self.R_Lq * i_q
                - w_e * (self.Ld_Lq * i_d + self.psi * self.inv_Lq)
            )
            tau_m = self.tm_gain * i_q * (self.psi + self.saliency * i_d)
            p_dc = 1.5 * (v_d.dot(i_d) + v_q.dot(i_q))
            p_cu = self.R15.dot(i_d * i_d + i_q * i_q)
        else:  # the ideal torque source: lossless, the DC bus delivers the shaft power
            tau_m = self.tau_m_in
            p_cu = 0.0
            speed = self._angle_speed(y)[1]
            omega_m = speed if self.elastic else self.n * speed
            p_dc = tau_m.dot(omega_m)
        if self.elastic:
            th, om = y[s["theta_m"]], y[s["omega_m"]]
            w_out = om * self.inv_n
            twist_rate = w_out - qd
            tau_j = self.k * (th * self.inv_n - q) + self.d * twist_rate
            tau_f = self.friction(w_out)[0]
            dy[s["theta_m"]] = om
            dy[s["omega_m"]] = tau_m / self.J_m - (tau_j + tau_f) * self.inv_nJ
            p_fric = tau_f.dot(w_out)
            p_damp = self.d.dot(twist_rate * twist_rate)
        else:
            tau_f = self.friction(qd)[0]
            tau_j = self.n * tau_m - tau_f
            p_fric = tau_f.dot(qd)
            p_damp = 0.0
        p_ext = 0.0
        if self.f_ext.any():
            tau_ext = self.wrench_torque(q)
            tau_j = tau_j + tau_ext
            p_ext = tau_ext.dot(qd)
        dy[s["qd"]] = 0.0 if self.kinematic else pin.aba(self.model, self.data, q, qd, tau_j)
        dy[s["energy"]] = (p_dc, p_cu, p_fric, p_damp, p_ext)
        return dy

    def wrench_torque(self, q) -> np.ndarray:
        """J(q)^T f_ext (6,) N*m: the joint torques of the flange wrench (base axes)."""
        J = pin.computeFrameJacobian(self.model, self.data, q, self.flange, pin.LOCAL_WORLD_ALIGNED)
        return J.T @ self.f_ext

    def jac(self, t, y) -> np.ndarray:
        """d rhs / d y (size, size); the energy rows are left 0 (no state depends on them,
        so Newton's iteration still converges, only without its quadratic rate for them)."""
        self.n_jac += 1
        s = self.slices
        q, qd = y[s["q"]], y[s["qd"]]
        J = np.zeros((self.size, self.size))
        J[s["q"], s["qd"]] = self._eye
        angle_key, speed_key = ("theta_m", "omega_m") if self.elastic else ("q", "qd")
        ratio = self.ratio
        if self.electrical:
            i_d, i_q = y[s["i_d"]], y[s["i_q"]]
            theta_e, w_e = self._electrical_angle_speed(t, y)
            v_d, v_q = self._voltage(theta_e)
            ID, IQ = s["i_d"], s["i_q"]
            J[ID, ID] = np.diag(-self.R_Ld)
            J[ID, IQ] = np.diag(w_e * self.Lq_Ld)
            J[IQ, ID] = np.diag(-w_e * self.Ld_Lq)
            J[IQ, IQ] = np.diag(-self.R_Lq)
            if self.held is None:  # d v_d / d theta_e = v_q, d v_q / d theta_e = -v_d
                J[ID, s[angle_key]] = np.diag(ratio * v_q * self.inv_Ld)
                J[IQ, s[angle_key]] = np.diag(-ratio * v_d * self.inv_Lq)
                J[ID, s[speed_key]] = np.diag(ratio * self.Lq_Ld * i_q)
                J[IQ, s[speed_key]] = np.diag(-ratio * (self.Ld_Lq * i_d + self.psi * self.inv_Lq))
            dtm_did = self.tm_gain * self.saliency * i_q
            dtm_diq = self.tm_gain * (self.psi + self.saliency * i_d)
            tau_m = self.tm_gain * i_q * (self.psi + self.saliency * i_d)
        else:
            tau_m = self.tau_m_in
        if self.elastic:
            th, om = y[s["theta_m"]], y[s["omega_m"]]
            w_out = om * self.inv_n
            tau_j = self.k * (th * self.inv_n - q) + self.d * (w_out - qd)
            dtau_f = self.friction(w_out)[1]
            TH, OM = s["theta_m"], s["omega_m"]
            J[TH, OM] = self._eye
            J[OM, s["q"]] = np.diag(self.k * self.inv_nJ)
            J[OM, s["qd"]] = np.diag(self.d * self.inv_nJ)
            J[OM, TH] = np.diag(-self.k_over_n * self.inv_nJ)
            J[OM, OM] = np.diag(-(self.d + dtau_f) * self.inv_n * self.inv_nJ)
            if self.electrical:
                J[OM, s["i_d"]] = np.diag(dtm_did / self.J_m)
                J[OM, s["i_q"]] = np.diag(dtm_diq / self.J_m)
            dtau_dq, dtau_dqd = -self.k, -self.d
        else:
            tau_f, dtau_f = self.friction(qd)
            tau_j = self.n * tau_m - tau_f
            dtau_dq, dtau_dqd = np.zeros(N), -dtau_f
        if self.kinematic:
            return J
        if self.f_ext.any():  # its own slope in q is left out (Newton converges without it)
            tau_j = tau_j + self.wrench_torque(q)
        ddq_dq, ddq_dv, minv = pin.computeABADerivatives(self.model, self.data, q, qd, tau_j)
        V = s["qd"]
        J[V, s["q"]] = ddq_dq + minv * dtau_dq
        J[V, V] = ddq_dv + minv * dtau_dqd
        if self.elastic:
            J[V, s["theta_m"]] = minv * self.k_over_n
            J[V, s["omega_m"]] = minv * self.d_over_n
        elif self.electrical:
            J[V, s["i_d"]] = minv * (self.n * dtm_did)
            J[V, s["i_q"]] = minv * (self.n * dtm_diq)
        return J

    def atol(self) -> np.ndarray:
        """Absolute tolerances per state, in the state's unit. Below them rtol rules; they
        are loose on the speeds, whose tiny values at a sticking joint would otherwise set
        the step (their effect on q: < 1e-13 rad, measured against 1e-4 times tighter)."""
        s = self.slices
        atol = np.empty(self.size)
        atol[s["q"]], atol[s["qd"]] = 1e-10, 1e-6
        if self.electrical:
            atol[s["i_d"]], atol[s["i_q"]] = 1e-8, 1e-8
        if self.elastic:
            atol[s["theta_m"]], atol[s["omega_m"]] = 1e-10 * self.n, 1e-6 * self.n
        atol[s["energy"]] = 1e-8
        return atol
