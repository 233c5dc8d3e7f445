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
``rigid.c`` / ``elastic.c`` pick the unit) on the tables below (:data:`TABLE`,
:data:`ELASTIC_TABLE`). The Python slaves of ``reference.py`` stay the readable reference on the
same tables (:func:`python_unit_specs` packages them as FMUs for comparison).

The tables hold the parameters' ranges (min, max): the C front end refuses a value outside them
on set, the Python reference checks them at the exit of initialization
(``Slave.check_bounds``), ``cosim validate`` reports one in a scenario at its line. What a
range cannot say is a rule, written once per language (drivetrain_fmi.c ``check_friction``,
reference.py ``_check_parameters``): the breakaway torque is not below the Coulomb torque.
"""

from __future__ import annotations

from cosim.friction import MODELS
from cosim.robot import load_robot
from fmu_sources.build import UnitSpec, default_robot_file
from fmu_sources.robot_parameters import GEAR_RATIO, ROTOR_INERTIA_KG_M2
from fmu_sources.signal_ranges import ANGLE_RAD, JOINT_SPEED_RAD_S, MOTOR_TORQUE_N_M, symmetric
from fmu_sources.variables import Capabilities, Table, Var, vector

N = 6
# physically meaningful ranges of the parameters (their FMI min/max)
EFFICIENCY = (0.01, 1.0)  # a gear that passes less than 1 % transmits nothing
FRICTION_TORQUE_N_M = 1e5  # breakaway and Coulomb torques, joint side
BREAKAWAY_SPEED_RAD_S = (1e-6, 1e3)
VISCOUS_N_M_S = 1e5
ROTOR_INERTIA_MIN_KG_M2 = 1e-9  # the elastic gear integrates the rotors: J_m > 0
STIFFNESS_N_M_PER_RAD = (1.0, 1e10)
DAMPING_N_M_S = 1e7
SUBSTEPS = (1, 10000)


def _variables(elastic: bool) -> list[Var]:
    robot = load_robot(default_robot_file())
    fr = robot.friction
    v = [
        Var(
            "friction_model",
            "parameter",
            "fixed",
            type="Enumeration",
            items=MODELS,
            declared_type="FrictionModel",
            start=fr.model,
            description=f"one of {', '.join(MODELS)}",
        ),
        *vector(
            "n",
            N,
            "parameter",
            variability="fixed",
            start=list(robot.gear_ratio),
            unit="1",
            min=GEAR_RATIO[0],
            max=GEAR_RATIO[1],
            description="gear ratio theta_m/q (Eq. 27)",
        ),
        *vector(
            "eta",
            N,
            "parameter",
            variability="fixed",
            start=list(robot.gear_efficiency),
            unit="1",
            min=EFFICIENCY[0],
            max=EFFICIENCY[1],
            description="gear efficiency",
        ),
        *vector(
            "T_brk",
            N,
            "parameter",
            variability="tunable",
            start=list(fr.T_brk),
            unit="N.m",
            min=0.0,
            max=FRICTION_TORQUE_N_M,
            description="breakaway friction torque (Eq. 25), >= T_C",
        ),
        *vector(
            "w_brk",
            N,
            "parameter",
            variability="tunable",
            start=list(fr.w_brk),
            unit="rad/s",
            min=BREAKAWAY_SPEED_RAD_S[0],
            max=BREAKAWAY_SPEED_RAD_S[1],
            description="breakaway friction velocity (Eq. 26)",
        ),
        *vector(
            "T_C",
            N,
            "parameter",
            variability="tunable",
            start=list(fr.T_C),
            unit="N.m",
            min=0.0,
            max=FRICTION_TORQUE_N_M,
            description="Coulomb friction torque (Eqs. 24-25)",
        ),
        *vector(
            "f_v",
            N,
            "parameter",
            variability="tunable",
            start=list(fr.f_v),
            unit="N.m.s/rad",
            min=0.0,
            max=VISCOUS_N_M_S,
            description="viscous friction coefficient",
        ),
    ]
    if elastic:
        v += [
            *vector(
                "J_m",
                N,
                "parameter",
                variability="fixed",
                start=list(robot.motors.J_m),
                unit="kg.m2",
                min=ROTOR_INERTIA_MIN_KG_M2,
                max=ROTOR_INERTIA_KG_M2,
                description="rotor inertia",
            ),
            *vector(
                "k",
                N,
                "parameter",
                variability="fixed",
                start=list(robot.k_gear),
                unit="N.m/rad",
                min=STIFFNESS_N_M_PER_RAD[0],
                max=STIFFNESS_N_M_PER_RAD[1],
                description="gear stiffness, joint side",
            ),
            *vector(
                "d",
                N,
                "parameter",
                variability="fixed",
                start=list(robot.d_gear),
                unit="N.m.s/rad",
                min=0.0,
                max=DAMPING_N_M_S,
                description="gear damping, joint side",
            ),
            Var(
                "substeps",
                "parameter",
                "fixed",
                type="Integer",
                start=10,
                min=SUBSTEPS[0],
                max=SUBSTEPS[1],
                description="internal sub-steps of the rotor integration per step",
            ),
        ]
    tau_deps = ("q[{i}]", "qd[{i}]") if elastic else ("tau_m[{i}]", "qd[{i}]")
    motor_deps = () if elastic else ("q[{i}]",)
    speed_deps = () if elastic else ("qd[{i}]",)
    v += [
        *vector(
            "tau_m",
            N,
            "input",
            unit="N.m",
            **symmetric(MOTOR_TORQUE_N_M),
            description="motor air-gap torque",
        ),
        *vector("q", N, "input", unit="rad", **symmetric(ANGLE_RAD), description="joint angle"),
        *vector(
            "qd",
            N,
            "input",
            unit="rad/s",
            **symmetric(JOINT_SPEED_RAD_S),
            description="joint speed",
        ),
        *vector(
            "tau_j", N, "output", unit="N.m", depends=tau_deps, description="torque on the joint"
        ),
        *vector("dtau_dq", N, "output", unit="N.m/rad", description="d tau_j / d q"),
        *vector(
            "dtau_dqd",
            N,
            "output",
            unit="N.m.s/rad",
            depends=speed_deps,
            description="d tau_j / d qd",
        ),
        *vector(
            "theta_m",
            N,
            "output",
            unit="rad",
            depends=motor_deps,
            initial_depends=("q[{i}]",),
            description="motor angle",
        ),
        *vector(
            "omega_m",
            N,
            "output",
            unit="rad/s",
            depends=speed_deps,
            initial_depends=("qd[{i}]",),
            description="motor speed",
        ),
        *vector(
            "tau_friction",
            N,
            "output",
            unit="N.m",
            depends=speed_deps,
            initial_depends=("qd[{i}]",),
            description="friction torque, joint side",
        ),
        Var(
            "p_friction",
            "output",
            unit="W",
            description="friction power loss",
            depends=() if elastic else ("qd",),
            initial_depends=("qd",),
        ),
        Var(
            "e_rotor",
            "output",
            unit="J",
            description="rotor kinetic energy (elastic only; "
            "with the rigid gear the mechanics' armature holds it)",
        ),
        Var(
            "e_spring",
            "output",
            unit="J",
            description="energy stored in the gear spring",
            initial_depends=("q",) if elastic else (),
        ),
        *friction_law_outputs(),
        *linearisation_point_outputs(),
    ]
    return v


def linearisation_point_outputs() -> list[Var]:
    """The joint state tau_j and its slopes were taken about (the q, qd inputs as they are),
    for the mechanics to linearise about the same point (docs/architecture.md, Coupling):
    under a Jacobi master it differs from the mechanics' state at its step's start."""
    point = "the joint state tau_j and its slopes were taken about (for the mechanics)"
    return [
        *vector(
            "q_lin",
            N,
            "output",
            unit="rad",
            depends=("q[{i}]",),
            initial_depends=("q[{i}]",),
            description=f"{point}: angle",
        ),
        *vector(
            "qd_lin",
            N,
            "output",
            unit="rad/s",
            depends=("qd[{i}]",),
            initial_depends=("qd[{i}]",),
            description=f"{point}: speed",
        ),
        Var(
            "lin_given",
            "output",
            unit="1",
            depends=(),
            initial_depends=(),
            description="1: q_lin, qd_lin are handed over (the mechanics linearises about them)",
        ),
    ]


def friction_law_outputs() -> list[Var]:
    """The friction law inside tau_j, for the mechanics to evaluate within its step."""
    law = "the friction law inside tau_j (for the mechanics)"
    return [
        *vector(
            "friction_T_brk",
            N,
            "output",
            unit="N.m",
            depends=(),
            description=f"{law}: breakaway torque (T_C for coulomb_viscous)",
        ),
        *vector(
            "friction_w_brk",
            N,
            "output",
            unit="rad/s",
            depends=(),
            description=f"{law}: breakaway speed; 0: none",
        ),
        *vector(
            "friction_T_C",
            N,
            "output",
            unit="N.m",
            depends=(),
            description=f"{law}: Coulomb torque",
        ),
        *vector(
            "friction_f_v",
            N,
            "output",
            unit="N.m.s/rad",
            depends=(),
            description=f"{law}: viscous coefficient",
        ),
    ]


TABLE = Table(tuple(_variables(elastic=False)))  # the rigid drivetrain
ELASTIC_TABLE = Table(tuple(_variables(elastic=True)))

C_SOURCES_RIGID = ("drivetrain/rigid.c", "drivetrain/drivetrain_core.c")
C_SOURCES_ELASTIC = ("drivetrain/elastic.c", "drivetrain/drivetrain_core.c")


def unit_spec() -> UnitSpec:
    """The rigid unit as a pure-C FMU (fmu_sources/drivetrain) on :data:`TABLE`."""
    return UnitSpec(
        name="drivetrain",
        table=TABLE,
        c_sources=C_SOURCES_RIGID,
        description="rigid reduction gears with joint friction (none, Coulomb+viscous Eq. 24, "
        "Stribeck Eqs. 25-26), torque slopes for implicit coupling; pure C",
        default_step=1e-3,
        capabilities=Capabilities(can_handle_variable_step=True, can_get_and_set_state=True),
    )


def elastic_unit_spec() -> UnitSpec:
    """The elastic unit as a pure-C FMU (fmu_sources/drivetrain) on :data:`ELASTIC_TABLE`."""
    return UnitSpec(
        name="drivetrain_elastic",
        table=ELASTIC_TABLE,
        c_sources=C_SOURCES_ELASTIC,
        description="elastic gears (spring + damper) with rotor inertia integrated inside and "
        "joint friction, torque slopes for implicit coupling; pure C",
        default_step=1e-3,
        capabilities=Capabilities(can_handle_variable_step=True, can_get_and_set_state=True),
    )


def python_unit_specs() -> list[UnitSpec]:
    """The Python slaves of reference.py as FMUs (the readable reference; tests and benchmarks
    compare the C units with them). Named ``drivetrain_py`` and ``drivetrain_elastic_py``."""
    return [
        UnitSpec(
            name="drivetrain_py",
            table=TABLE,
            slave="fmu_sources.drivetrain.reference:RigidSlave",
            description="rigid reduction gears with joint friction (Python reference)",
            default_step=1e-3,
            capabilities=Capabilities(can_handle_variable_step=True),
        ),
        UnitSpec(
            name="drivetrain_elastic_py",
            table=ELASTIC_TABLE,
            slave="fmu_sources.drivetrain.reference:ElasticSlave",
            description="elastic gears with rotor inertia and joint friction (Python reference)",
            default_step=1e-3,
            capabilities=Capabilities(can_handle_variable_step=True),
        ),
    ]


def unit_specs() -> list[UnitSpec]:
    return [unit_spec(), elastic_unit_spec()]
