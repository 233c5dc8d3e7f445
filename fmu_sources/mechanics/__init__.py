"""The mechanics unit: Pinocchio rigid-body dynamics of the arm (docs/architecture.md, Units).

Inputs ``tau_j``, ``dtau_dq``, ``dtau_dqd`` (the drivetrain's torque and its slopes, held over
the step and applied as a linearisation about the state at the step's start), optionally the
drivetrain's joint friction law ``friction_T_brk``, ``friction_w_brk``, ``friction_T_C``,
``friction_f_v`` (evaluated inside the step; 0 = none, the start values), optionally the joint
state the drivetrain took them about, ``q_lin``, ``qd_lin`` with ``lin_given`` = 1 (else, the
start value 0, the linearisation is about this unit's state at the step's start: the same
under Gauss-Seidel, not under a Jacobi master) and ``f_ext`` (flange wrench in base axes). The arm is the robot parameters
(fmu_sources/robot_parameters.py, start values from the packaged robot file). No output
depends directly on an input: the state changes only in doStep, which is what lets a master
order the units.

The FMU is native C++ on Pinocchio's headers (``mechanics/*.cpp`` on the C front end
``native/fmi2_cunit.c``): it needs no Python. :mod:`fmu_sources.mechanics.reference` is the
same unit in Python on :class:`cosim.mechanics.Mechanics` (the numpy reference path the tests
hold the FMU to).

The inputs' ranges (FMI min/max; the front end refuses a value outside with fmi2Error, and
``cosim validate`` reports it at its line) are physical limits well beyond any industrial
arm, this one's peak joint torques being ~130 N*m: joint torques and friction torques
1e5 N*m (the base axes of the largest payload class), torque slopes 1e9 N*m/rad and
N*m*s/rad (a friction slope T_C / (w_brk / 10) of 1e4 N*m over 1e-5 rad/s), breakaway speeds
1e3 rad/s, viscous coefficients 1e5 N*m*s/rad, flange forces 1e5 N (a 10 t load) and moments
1e4 N*m; the initial state 1e3 rad and rad/s.
"""

from __future__ import annotations

from cosim.robot import load_robot
from cosim.urdf import to_urdf
from fmu_sources.build import UnitSpec, default_robot_file
from fmu_sources.robot_parameters import robot_variables
from fmu_sources.signal_ranges import ANGLE_RAD as LIN_ANGLE_RAD
from fmu_sources.signal_ranges import JOINT_SPEED_RAD_S as LIN_SPEED_RAD_S
from fmu_sources.signal_ranges import symmetric
from fmu_sources.variables import Capabilities, Table, Var, vector

N = 6
DEFAULT_STEP = 1e-3
SOLVERS = ("ros34pw2", "ros2", "linear_implicit_euler")  # cosim.mechanics.SOLVERS
# the inputs' physical ranges (see the module docstring)
TORQUE_N_M = 1e5
SLOPE = 1e9  # N*m/rad and N*m*s/rad
SPEED_RAD_S = 1e3
VISCOUS_N_M_S = 1e5  # N*m*s/rad
ANGLE_RAD = 1e3  # of the initial state (turns of a multi-turn joint)
FORCE_N = 1e5
MOMENT_N_M = 1e4
MAX_SUBSTEPS = 1000  # the substeps parameter's max (fixed sub-steps per communication step)
C_SOURCES = (
    "mechanics/mechanics.cpp",
    "mechanics/mechanics_fmi.cpp",
    "mechanics/arm_model.cpp",
    "mechanics/arm_aba.cpp",
    "mechanics/arm_derivatives.cpp",
    "mechanics/arm_kinematics.cpp",
    "drivetrain/drivetrain_core.c",
)


def _variables() -> list[Var]:
    torque = dict(unit="N.m", min=-TORQUE_N_M, max=TORQUE_N_M)
    v = [
        Var(
            "armature",
            "parameter",
            "fixed",
            type="Boolean",
            start=True,
            description="add the reflected rotor inertia J_m*n^2 (rigid gear); off for the "
            "elastic drivetrain, which owns the rotor",
        ),
        *robot_variables(load_robot(default_robot_file()), prefix=""),
        *vector(
            "q0",
            N,
            "parameter",
            variability="fixed",
            unit="rad",
            min=-ANGLE_RAD,
            max=ANGLE_RAD,
            description="initial joint angle",
        ),
        *vector(
            "qd0",
            N,
            "parameter",
            variability="fixed",
            unit="rad/s",
            min=-SPEED_RAD_S,
            max=SPEED_RAD_S,
            description="initial joint speed",
        ),
        Var(
            "solver",
            "parameter",
            "fixed",
            type="Enumeration",
            items=SOLVERS,
            declared_type="Solver",
            start="ros34pw2",
            description="internal integrator: ros34pw2 (3rd order, L-stable), ros2 (2nd "
            "order, L-stable) or linear_implicit_euler (1st order)",
        ),
        Var(
            "substeps",
            "parameter",
            "fixed",
            type="Integer",
            start=1,
            min=1,
            max=MAX_SUBSTEPS,
            description="internal sub-steps per communication step (without a friction law)",
        ),
        Var(
            "tolerance",
            "parameter",
            "fixed",
            start=2e-3,
            unit="Hz",
            min=0.0,
            description="with a friction law handed over: error tolerance of the adaptive "
            "RODAS3 sub-steps per second of communication step (x h: rad, "
            "rad/s per sub-step relative to 1 + |x|); 0: fixed sub-steps",
        ),
        *vector("tau_j", N, "input", description="joint torque from the drivetrain", **torque),
        *vector(
            "dtau_dq",
            N,
            "input",
            unit="N.m/rad",
            min=-SLOPE,
            max=SLOPE,
            description="d tau_j / d q",
        ),
        *vector(
            "dtau_dqd",
            N,
            "input",
            unit="N.m.s/rad",
            min=-SLOPE,
            max=SLOPE,
            description="d tau_j / d qd",
        ),
        *vector(
            "friction_T_brk",
            N,
            "input",
            unit="N.m",
            min=0.0,
            max=TORQUE_N_M,
            description="the drivetrain's joint friction law in tau_j: breakaway torque",
        ),
        *vector(
            "friction_w_brk",
            N,
            "input",
            unit="rad/s",
            min=0.0,
            max=SPEED_RAD_S,
            description="its breakaway speed (Eq. 26); 0: no friction law handed over",
        ),
        *vector(
            "friction_T_C",
            N,
            "input",
            unit="N.m",
            min=0.0,
            max=TORQUE_N_M,
            description="its Coulomb torque",
        ),
        *vector(
            "friction_f_v",
            N,
            "input",
            unit="N.m.s/rad",
            min=0.0,
            max=VISCOUS_N_M_S,
            description="its viscous coefficient",
        ),
        *vector(
            "q_lin",
            N,
            "input",
            unit="rad",
            **symmetric(LIN_ANGLE_RAD),
            description="the joint angle tau_j and its slopes were taken about (with "
            "lin_given = 1)",
        ),
        *vector(
            "qd_lin",
            N,
            "input",
            unit="rad/s",
            **symmetric(LIN_SPEED_RAD_S),
            description="the joint speed tau_j and its slopes were taken about (with "
            "lin_given = 1)",
        ),
        Var(
            "lin_given",
            "input",
            start=0.0,
            unit="1",
            min=0.0,
            max=1.0,
            description="1: linearise tau_j about q_lin, qd_lin (the drivetrain's); 0: about "
            "this unit's state at the step's start",
        ),
        *[
            Var(
                f"f_ext[{i + 1}]",
                "input",
                start=0.0,
                unit=u,
                min=-bound,
                max=bound,
                description=f"flange {kind} {axis} (base axes)",
            )
            for i, (u, bound, kind, axis) in enumerate(
                [
                    ("N", FORCE_N, "force", "x"),
                    ("N", FORCE_N, "force", "y"),
                    ("N", FORCE_N, "force", "z"),
                    ("N.m", MOMENT_N_M, "moment", "x"),
                    ("N.m", MOMENT_N_M, "moment", "y"),
                    ("N.m", MOMENT_N_M, "moment", "z"),
                ]
            )
        ],
        *vector(
            "q", N, "output", unit="rad", description="joint angle", initial_depends=("q0[{i}]",)
        ),
        *vector(
            "qd",
            N,
            "output",
            unit="rad/s",
            description="joint speed",
            initial_depends=("qd0[{i}]",),
        ),
        *vector(
            "qdd",
            N,
            "output",
            unit="rad/s2",
            description="joint acceleration",
            initial_depends=("q0", "qd0", "tau_j", "f_ext"),
        ),
        *vector(
            "ee_pos",
            3,
            "output",
            unit="m",
            description="flange position (base frame)",
            initial_depends=("q0",),
        ),
        *vector(
            "ee_zyz",
            3,
            "output",
            unit="rad",
            description="flange ZYZ Euler angles",
            initial_depends=("q0",),
        ),
    ]
    for link in range(1, N + 1):
        v += vector(
            f"link{link}_pos",
            3,
            "output",
            unit="m",
            initial_depends=("q0",),
            description=f"origin of DH frame {link} (base frame)",
        )
        v += vector(
            f"link{link}_quat",
            4,
            "output",
            unit="1",
            initial_depends=("q0",),
            description=f"orientation of DH frame {link}, quaternion x y z w",
        )
    v += [
        Var(
            "e_kin",
            "output",
            unit="J",
            description="kinetic energy of the links",
            initial_depends=("q0", "qd0"),
        ),
        Var(
            "e_rotor",
            "output",
            unit="J",
            description="kinetic energy of the rotors (armature)",
            initial_depends=("qd0",),
        ),
        Var("e_pot", "output", unit="J", description="potential energy", initial_depends=("q0",)),
        Var("w_joint", "output", unit="J", description="work done by tau_j since t=0"),
        Var("w_ext", "output", unit="J", description="work done by f_ext since t=0"),
    ]
    return v


TABLE = Table(tuple(_variables()))


def unit_spec() -> UnitSpec:
    return UnitSpec(
        name="mechanics",
        table=TABLE,
        c_sources=C_SOURCES,
        description="6-DOF arm rigid-body dynamics (Pinocchio), implicit in the drivetrain's "
        "torque slopes; native C++",
        default_step=DEFAULT_STEP,
        capabilities=Capabilities(can_handle_variable_step=True, can_get_and_set_state=True),
        resource_texts={"robot.urdf": to_urdf(load_robot(default_robot_file()))},
    )
