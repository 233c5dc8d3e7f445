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

from pathlib import Path

from cosim.robot import load_robot
from cosim.urdf import to_urdf
from fmu_sources.build import UnitSpec, default_robot_file, native_unit
from fmu_sources.robot_parameters import robot_variables
from fmu_sources.variable_file import variable_file
from fmu_sources.variables import Table, Var

N = 6
C_SOURCES = (
    "mechanics/mechanics.cpp",
    "mechanics/mechanics_fmi.cpp",
    "mechanics/arm_model.cpp",
    "mechanics/arm_aba.cpp",
    "mechanics/arm_derivatives.cpp",
    "mechanics/arm_kinematics.cpp",
    "drivetrain/drivetrain_core.c",
)
# the table, the inputs' ranges among it (fmu_sources/variable_file.py)
FILE = variable_file(Path(__file__).resolve().parent / "variables.yaml")


def _variables() -> list[Var]:
    links = [v for k in range(1, N + 1) for v in FILE.variables("link", fill={"link": str(k)})]
    robot = robot_variables(load_robot(default_robot_file()), prefix="")
    inserts = {"robot_parameters": robot, "links": links}
    return FILE.variables(inserts=inserts)


TABLE = Table(tuple(_variables()))
SOLVERS = TABLE.by_name("solver").items  # cosim.mechanics.SOLVERS


def unit_spec() -> UnitSpec:
    description = (
        "6-DOF arm rigid-body dynamics (Pinocchio), implicit in the drivetrain's "
        "torque slopes; native C++"
    )
    urdf = {"robot.urdf": to_urdf(load_robot(default_robot_file()))}
    return native_unit("mechanics", TABLE, C_SOURCES, description, resource_texts=urdf)
