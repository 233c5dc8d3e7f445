"""The drivetrain units: gear + joint friction, rigid (the paper) or elastic (its future work).

Two FMUs with the same signals, so a scenario swaps one for the other:

- ``drivetrain`` (rigid): algebraic, ``tau_j = eta n tau_m - T_f(qd)``, theta_m = n q. The rotor
  inertia is the mechanics' armature. tau_j depends directly on tau_m and qd.
- ``drivetrain_elastic``: owns the rotors (J_m) and integrates them inside the step
  (:meth:`cosim.drivetrain.ElasticGear.communication_step`: it steps before the mechanics, and
  each step first gives the rotors the impulse they missed in the last one, so the gear's
  torque acts equally on rotor and link); ``tau_j = k (theta_m/n - q) + d (omega_m/n - qd)`` of
  the rotors' mean state over the step; run the mechanics with armature off, at the same step.
  tau_j depends directly on q and qd, not on tau_m.

Both hand the mechanics slopes ``dtau_dq``, ``dtau_dqd`` (docs/architecture.md, Coupling); the
rigid one also hands over the friction law inside ``tau_j`` (``friction_T_brk``,
``friction_w_brk``, ``friction_T_C``, ``friction_f_v``: Stribeck data, T_brk = T_C for Coulomb +
viscous, all 0 for none), so the mechanics can evaluate it within its step. The elastic gear's
friction acts on the rotors, not in tau_j: it hands over none (zeros). Gear and
friction data are parameters whose start values come from the packaged robot file.

The FMUs that :func:`unit_spec` and :func:`elastic_unit_spec` build are pure C
(``fmu_sources/drivetrain``: ``drivetrain_core.c`` ports cosim.drivetrain and cosim.friction,
``drivetrain_fmi.c`` is the glue to the shared C front end ``native/fmi2_cunit.c``,
``rigid.c`` / ``elastic.c`` pick the unit) on the
tables of the Python slaves below, which stay the readable reference and the tables' single
source (:func:`python_unit_specs` packages them as FMUs for comparison).
"""

from __future__ import annotations

import numpy as np

from cosim.drivetrain import ElasticGear, HeldJointError, RigidGear
from cosim.friction import MODELS
from cosim.robot import Friction, load_robot
from fmu_sources.build import UnitSpec, default_robot_file
from fmu_sources.slave import FmuError, Slave
from fmu_sources.variables import Capabilities, Table, Var, vector

N = 6


def _variables(elastic: bool) -> list[Var]:
    robot = load_robot(default_robot_file())
    fr = robot.friction
    v = [Var("friction_model", "parameter", "fixed", type="String", start=fr.model,
             description=f"one of {', '.join(MODELS)}"),
         *vector("n", N, "parameter", variability="fixed", start=list(robot.gear_ratio),
                 unit="1", description="gear ratio theta_m/q (Eq. 27)"),
         *vector("eta", N, "parameter", variability="fixed", start=list(robot.gear_efficiency),
                 unit="1", description="gear efficiency, (0, 1]"),
         *vector("T_brk", N, "parameter", variability="tunable", start=list(fr.T_brk),
                 unit="N.m", description="breakaway friction torque (Eq. 25)"),
         *vector("w_brk", N, "parameter", variability="tunable", start=list(fr.w_brk),
                 unit="rad/s", description="breakaway friction velocity (Eq. 26)"),
         *vector("T_C", N, "parameter", variability="tunable", start=list(fr.T_C), unit="N.m",
                 description="Coulomb friction torque (Eqs. 24-25)"),
         *vector("f_v", N, "parameter", variability="tunable", start=list(fr.f_v),
                 unit="N.m.s/rad", description="viscous friction coefficient")]
    if elastic:
        v += [*vector("J_m", N, "parameter", variability="fixed", start=list(robot.motors.J_m),
                      unit="kg.m2", description="rotor inertia"),
              *vector("k", N, "parameter", variability="fixed", start=list(robot.k_gear),
                      unit="N.m/rad", description="gear stiffness, joint side"),
              *vector("d", N, "parameter", variability="fixed", start=list(robot.d_gear),
                      unit="N.m.s/rad", description="gear damping, joint side"),
              Var("substeps", "parameter", "fixed", type="Integer", start=10,
                  description="internal sub-steps of the rotor integration per step")]
    tau_deps = ("q[{i}]", "qd[{i}]") if elastic else ("tau_m[{i}]", "qd[{i}]")
    motor_deps = () if elastic else ("q[{i}]",)
    speed_deps = () if elastic else ("qd[{i}]",)
    v += [*vector("tau_m", N, "input", unit="N.m", description="motor air-gap torque"),
          *vector("q", N, "input", unit="rad", description="joint angle"),
          *vector("qd", N, "input", unit="rad/s", description="joint speed"),
          *vector("tau_j", N, "output", unit="N.m", depends=tau_deps,
                  description="torque on the joint"),
          *vector("dtau_dq", N, "output", unit="N.m/rad", description="d tau_j / d q"),
          *vector("dtau_dqd", N, "output", unit="N.m.s/rad", depends=speed_deps,
                  description="d tau_j / d qd"),
          *vector("theta_m", N, "output", unit="rad", depends=motor_deps,
                  initial_depends=("q[{i}]",), description="motor angle"),
          *vector("omega_m", N, "output", unit="rad/s", depends=speed_deps,
                  initial_depends=("qd[{i}]",), description="motor speed"),
          *vector("tau_friction", N, "output", unit="N.m", depends=speed_deps,
                  initial_depends=("qd[{i}]",), description="friction torque, joint side"),
          Var("p_friction", "output", unit="W", description="friction power loss",
              depends=() if elastic else ("qd",), initial_depends=("qd",)),
          Var("e_rotor", "output", unit="J", description="rotor kinetic energy (elastic only; "
              "with the rigid gear the mechanics' armature holds it)"),
          Var("e_spring", "output", unit="J", description="energy stored in the gear spring",
              initial_depends=("q",) if elastic else ()),
          *friction_law_outputs()]
    return v


def friction_law_outputs() -> list[Var]:
    """The friction law inside tau_j, for the mechanics to evaluate within its step."""
    law = "the friction law inside tau_j (for the mechanics)"
    return [*vector("friction_T_brk", N, "output", unit="N.m", depends=(),
                    description=f"{law}: breakaway torque (T_C for coulomb_viscous)"),
            *vector("friction_w_brk", N, "output", unit="rad/s", depends=(),
                    description=f"{law}: breakaway speed; 0: none"),
            *vector("friction_T_C", N, "output", unit="N.m", depends=(),
                    description=f"{law}: Coulomb torque"),
            *vector("friction_f_v", N, "output", unit="N.m.s/rad", depends=(),
                    description=f"{law}: viscous coefficient")]


def friction_law(model: str, friction: Friction, elastic: bool) -> tuple[np.ndarray, ...]:
    """(T_brk, w_brk, T_C, f_v) (6,) of the law the unit puts in tau_j: Stribeck's data, Coulomb
    + viscous as T_brk = T_C, zeros for none or the elastic gear (its friction is on the rotor)."""
    zero = np.zeros(N)
    if elastic or model == "none":
        return zero, zero, zero, zero
    T_brk = friction.T_C if model == "coulomb_viscous" else friction.T_brk
    return (np.array(T_brk, float), np.array(friction.w_brk, float),
            np.array(friction.T_C, float), np.array(friction.f_v, float))


class _DrivetrainSlave(Slave):
    elastic = False

    def _friction(self) -> Friction:
        # views into the parameter buffer: tunable friction data take effect at once
        return Friction(self.model, self.view("T_brk"), self.view("w_brk"), self.view("T_C"),
                        self.view("f_v"))

    def _check_parameters(self) -> None:
        name = self.instance_name
        self.model = self.param("friction_model")
        if self.model not in MODELS:
            raise FmuError(f"{name}: unknown friction_model {self.model!r}; expected one of "
                           f"{', '.join(MODELS)}")
        checks = [("n", lambda x: x > 0, "> 0"), ("eta", lambda x: (x > 0) & (x <= 1), "in (0, 1]"),
                  ("T_brk", lambda x: x >= 0, ">= 0"), ("T_C", lambda x: x >= 0, ">= 0"),
                  ("w_brk", lambda x: x > 0, "> 0"), ("f_v", lambda x: x >= 0, ">= 0")]
        if self.elastic:
            checks += [("J_m", lambda x: x > 0, "> 0"), ("k", lambda x: x > 0, "> 0"),
                       ("d", lambda x: x >= 0, ">= 0")]
        for base, ok, expected in checks:
            values = self.view(base)
            bad = np.flatnonzero(~ok(values))
            if bad.size:
                raise FmuError(f"{name}: {base}[{bad[0] + 1}] = {values[bad[0]]:g}: expected "
                               f"{expected}")
        below = np.flatnonzero(self.view("T_brk") < self.view("T_C"))
        if below.size:
            i = below[0]
            raise FmuError(f"{name}: T_brk[{i + 1}] = {self.view('T_brk')[i]:g} is below "
                           f"T_C[{i + 1}] = {self.view('T_C')[i]:g}")


class RigidSlave(_DrivetrainSlave):
    table = Table(tuple(_variables(elastic=False)))

    def exit_initialization_mode(self, t: float) -> None:
        self._check_parameters()
        self.gear = RigidGear(self.view("n").copy(), self.view("eta").copy(), self._friction(),
                              self.model)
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
        for name, value in zip(("T_brk", "w_brk", "T_C", "f_v"),
                               friction_law(self.model, self._friction(), elastic=False)):
            self.view(f"friction_{name}")[:] = value

    def do_step(self, t: float, h: float) -> None:
        # algebraic: nothing to integrate; outputs follow the inputs (direct feedthrough)
        self._publish()

    def update_outputs(self) -> None:
        self._publish()


class ElasticSlave(_DrivetrainSlave):
    table = Table(tuple(_variables(elastic=True)))
    elastic = True

    def exit_initialization_mode(self, t: float) -> None:
        self._check_parameters()
        self.substeps = int(self.param("substeps"))
        if self.substeps < 1:
            raise FmuError(f"{self.instance_name}: substeps must be >= 1, got {self.substeps}")
        self.gear = ElasticGear(self.view("n").copy(), self.view("eta").copy(),
                                self.view("J_m").copy(), self.view("k").copy(),
                                self.view("d").copy(), self._friction(), self.model)
        # start in static balance with the motor torque: windup tau_j / k (eta n tau_m = tau_j)
        self.state = self.gear.static_balance(self.view("tau_m").copy(), self.view("q").copy(),
                                              self.view("qd").copy())
        self._publish()

    def do_step(self, t: float, h: float) -> None:
        try:
            state = self.gear.communication_step(
                self.state, self.view("tau_m").copy(), self.view("q").copy(),
                self.view("qd").copy(), h, self.substeps)
        except HeldJointError as exc:
            raise FmuError(f"{self.instance_name}: fmi2DoStep at t = {t:.9g} s: {exc}") \
                from None
        if not (np.all(np.isfinite(state.theta_m)) and np.all(np.isfinite(state.omega_m))):
            raise FmuError(f"{self.instance_name}: rotor state became non-finite in the step "
                           f"from t = {t:.9g} s")
        self.state = state
        self._publish()

    def update_outputs(self) -> None:
        self._publish()

    def _publish(self) -> None:
        g, q, qd, state = self.gear, self.view("q"), self.view("qd"), self.state
        # the torque of the rotors' mean state over the last step (communication_step)
        _, _, _, tau_j, tau_f = g.rotor_accel(self.view("tau_m"), state.theta_bar,
                                              state.omega_bar, q, qd)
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


C_SOURCES_RIGID = ("drivetrain/rigid.c", "drivetrain/drivetrain_core.c")
C_SOURCES_ELASTIC = ("drivetrain/elastic.c", "drivetrain/drivetrain_core.c")


def unit_spec() -> UnitSpec:
    """The rigid unit as a pure-C FMU (fmu_sources/drivetrain) on RigidSlave.table."""
    return UnitSpec(
        name="drivetrain", table=RigidSlave.table, c_sources=C_SOURCES_RIGID,
        description="rigid reduction gears with joint friction (none, Coulomb+viscous Eq. 24, "
                    "Stribeck Eqs. 25-26), torque slopes for implicit coupling; pure C",
        default_step=1e-3,
        capabilities=Capabilities(can_handle_variable_step=True, can_get_and_set_state=True))


def elastic_unit_spec() -> UnitSpec:
    """The elastic unit as a pure-C FMU (fmu_sources/drivetrain) on ElasticSlave.table."""
    return UnitSpec(
        name="drivetrain_elastic", table=ElasticSlave.table, c_sources=C_SOURCES_ELASTIC,
        description="elastic gears (spring + damper) with rotor inertia integrated inside and "
                    "joint friction, torque slopes for implicit coupling; pure C",
        default_step=1e-3,
        capabilities=Capabilities(can_handle_variable_step=True, can_get_and_set_state=True))


def python_unit_specs() -> list[UnitSpec]:
    """The Python slaves above as FMUs (the readable reference; tests and benchmarks compare the
    C units with them). Named ``drivetrain_py`` and ``drivetrain_elastic_py``."""
    return [
        UnitSpec(name="drivetrain_py", table=RigidSlave.table,
                 slave="fmu_sources.drivetrain:RigidSlave",
                 description="rigid reduction gears with joint friction (Python reference)",
                 default_step=1e-3, capabilities=Capabilities(can_handle_variable_step=True)),
        UnitSpec(name="drivetrain_elastic_py", table=ElasticSlave.table,
                 slave="fmu_sources.drivetrain:ElasticSlave",
                 description="elastic gears with rotor inertia and joint friction (Python "
                             "reference)",
                 default_step=1e-3, capabilities=Capabilities(can_handle_variable_step=True))]


def unit_specs() -> list[UnitSpec]:
    return [unit_spec(), elastic_unit_spec()]
