"""The drivetrain units in Python: the readable reference of the C units (drivetrain_fmi.c),
on the same variable tables (fmu_sources/drivetrain: TABLE, ELASTIC_TABLE).

``RigidSlave`` is :class:`cosim.drivetrain.RigidGear` and ``ElasticSlave``
:meth:`cosim.drivetrain.ElasticGear.communication_step` behind the Python units' front end;
:func:`fmu_sources.drivetrain.python_unit_specs` packages them as FMUs (``drivetrain_py``,
``drivetrain_elastic_py``) that the tests hold the C units to.
"""

from __future__ import annotations

import numpy as np

from cosim.drivetrain import ElasticGear, HeldJointError, RigidGear
from cosim.robot import Friction
from fmu_sources.drivetrain import ELASTIC_TABLE, TABLE, N
from fmu_sources.slave import FmuError, Slave


def friction_law(model: str, friction: Friction, elastic: bool) -> tuple[np.ndarray, ...]:
    """(T_brk, w_brk, T_C, f_v) (6,) of the law the unit puts in tau_j: Stribeck's data, Coulomb
    + viscous as T_brk = T_C, zeros for none or the elastic gear (its friction is on the rotor)."""
    zero = np.zeros(N)
    if elastic or model == "none":
        return zero, zero, zero, zero
    T_brk = friction.T_C if model == "coulomb_viscous" else friction.T_brk
    return (
        np.array(T_brk, float),
        np.array(friction.w_brk, float),
        np.array(friction.T_C, float),
        np.array(friction.f_v, float),
    )


class _DrivetrainSlave(Slave):
    elastic = False

    def _friction(self) -> Friction:
        # views into the parameter buffer: tunable friction data take effect at once
        return Friction(
            self.model, self.view("T_brk"), self.view("w_brk"), self.view("T_C"), self.view("f_v")
        )

    def _publish_linearisation_point(self) -> None:
        """The joint state the outputs were taken about (the q, qd inputs), for the mechanics
        to linearise tau_j about the same point (drivetrain_fmi.c publish_linearisation_point)."""
        self.view("q_lin")[:] = self.view("q")
        self.view("qd_lin")[:] = self.view("qd")
        self.reals[self._refs["lin_given"]] = 1.0

    def _check_parameters(self) -> None:
        """The ranges of the table (as the C front end on set), then the rule a range cannot
        say: T_brk >= T_C (drivetrain_fmi.c check_friction)."""
        name = self.instance_name
        self.model = self.choice("friction_model")
        self.check_bounds()
        below = np.flatnonzero(self.view("T_brk") < self.view("T_C"))
        if below.size:
            i = below[0]
            raise FmuError(
                f"{name}: T_brk[{i + 1}] = {self.view('T_brk')[i]:g} is below "
                f"T_C[{i + 1}] = {self.view('T_C')[i]:g}"
            )


class RigidSlave(_DrivetrainSlave):
    table = TABLE

    def exit_initialization_mode(self, t: float) -> None:
        self._check_parameters()
        self.gear = RigidGear(
            self.view("n").copy(), self.view("eta").copy(), self._friction(), self.model
        )
        self._publish()

    def _publish(self) -> None:
        qd = self.view("qd")
        out = self.gear.output(self.view("tau_m"), self.view("q"), qd)
        self.view("tau_j")[:] = out.tau_j
        self.view("dtau_dq")[:] = out.dtau_dq
        self.view("dtau_dqd")[:] = out.dtau_dqd
        self.view("theta_m")[:] = out.theta_m
        self.view("omega_m")[:] = out.omega_m
        self.view("tau_friction")[:] = out.tau_friction
        self.reals[self._refs["p_friction"]] = float(out.tau_friction @ qd)
        for name, value in zip(
            ("T_brk", "w_brk", "T_C", "f_v"),
            friction_law(self.model, self._friction(), elastic=False),
        ):
            self.view(f"friction_{name}")[:] = value
        self._publish_linearisation_point()

    def do_step(self, t: float, h: float) -> None:
        # algebraic: nothing to integrate; outputs follow the inputs (direct feedthrough)
        self._publish()

    def update_outputs(self) -> None:
        self._publish()


class ElasticSlave(_DrivetrainSlave):
    table = ELASTIC_TABLE
    elastic = True

    def exit_initialization_mode(self, t: float) -> None:
        self._check_parameters()
        self.substeps = int(self.param("substeps"))
        self.gear = ElasticGear(
            self.view("n").copy(),
            self.view("eta").copy(),
            self.view("J_m").copy(),
            self.view("k").copy(),
            self.view("d").copy(),
            self._friction(),
            self.model,
        )
        # start in static balance with the motor torque: windup tau_j / k (eta n tau_m = tau_j)
        self.state = self.gear.static_balance(
            self.view("tau_m").copy(), self.view("q").copy(), self.view("qd").copy()
        )
        self._publish()

    def do_step(self, t: float, h: float) -> None:
        try:
            state = self.gear.communication_step(
                self.state,
                self.view("tau_m").copy(),
                self.view("q").copy(),
                self.view("qd").copy(),
                h,
                self.substeps,
            )
        except HeldJointError as exc:
            raise FmuError(f"{self.instance_name}: fmi2DoStep at t = {t:.9g} s: {exc}") from None
        if not (np.all(np.isfinite(state.theta_m)) and np.all(np.isfinite(state.omega_m))):
            raise FmuError(
                f"{self.instance_name}: rotor state became non-finite in the step "
                f"from t = {t:.9g} s"
            )
        self.state = state
        self._publish()

    def update_outputs(self) -> None:
        self._publish()

    def _publish(self) -> None:
        g, q, qd, state = self.gear, self.view("q"), self.view("qd"), self.state
        # the torque of the rotors' mean state over the last step (communication_step)
        _, _, _, tau_j, tau_f = g.rotor_accel(
            self.view("tau_m"), state.theta_bar, state.omega_bar, q, qd
        )
        self.view("tau_j")[:] = tau_j
        self.view("dtau_dq")[:] = -g.k
        self.view("dtau_dqd")[:] = -g.d
        self.view("theta_m")[:] = state.theta_m
        self.view("omega_m")[:] = state.omega_m
        self.view("tau_friction")[:] = tau_f
        self.reals[self._refs["p_friction"]] = float(tau_f @ (state.omega_bar / g.n))
        self.reals[self._refs["e_rotor"]] = 0.5 * float(g.J_m @ state.omega_m**2)
        windup = state.theta_m / g.n - q
        self.reals[self._refs["e_spring"]] = 0.5 * float(g.k @ windup**2)
        self._publish_linearisation_point()
