"""The controller unit: a discrete joint controller sampled every ``sample_time`` (Section 5).

At each sample instant it reads ``q_meas`` (as the motor encoders see it: quantised to
2**encoder_bits counts per motor revolution), estimates the speed by backward difference of the
samples (or takes ``qd_meas`` when ``velocity_source = measured``), evaluates the reference
(Eq. 23, theta0 held, the Eq. 3-4 circle through closed-form IK, or a Fourier series) and the
control law (computed torque Eq. 34, inverse-dynamics feed-forward, PD + gravity, Eq. 22
open-loop torques), and holds ``tau_m_ref`` until the next sample. Its outputs change only in
doStep (no direct feedthrough).

The FMU is native C++ (``controller.cpp``, ``references.cpp``, ``circle.cpp``, ``laws.cpp`` on
the C front end ``native/fmi2_cunit.c``; the closed-form IK of ``cosim/native/kinematics.c``);
it runs without Python. Its model of the arm is the robot parameters with the prefix ``model_``
(:mod:`fmu_sources.robot_parameters`, joint limits included for the IK). :mod:`.reference`
holds the Python reference (:class:`.reference.ControllerSlave`) the tests hold it to.
"""

from __future__ import annotations

from pathlib import Path

from cosim.control import FRICTION_FEEDFORWARD, KD_EQ36_1_S, KP_EQ36_1_S2, MODES
from cosim.excitation import HARMONICS
from cosim.friction import MODELS
from cosim.kinematics import ALL_BRANCHES
from cosim.kinematics_compiled import SOURCE as KINEMATICS_SOURCE
from cosim.robot import load_robot
from fmu_sources.build import UnitSpec, default_robot_file, native_unit
from fmu_sources.robot_parameters import robot_variables
from fmu_sources.variable_file import variable_file
from fmu_sources.variables import Table, Var

N = 6
IK_NEAREST = "nearest"  # ik_branch: the solution nearest the previous sample's
# ik_branch's items: nearest, then every branch 'shoulder,elbow,wrist' in ALL_BRANCHES's order
IK_BRANCHES = (IK_NEAREST, *(",".join(branch) for branch in ALL_BRANCHES))
SOURCES = (
    "controller/controller.cpp",
    "controller/references.cpp",
    "controller/circle.cpp",
    "controller/laws.cpp",
    str(KINEMATICS_SOURCE),
)
DESCRIPTION = (  # the FMU's
    "discrete joint controller: computed torque (Eq. 34), inverse-dynamics "
    "feed-forward, PD+gravity or the Eq. 22 open-loop torques; Eq. 23, circle "
    "or Fourier references; encoder quantisation and differenced speed"
)
# the default gains: the paper's computed-torque gains (Eq. 36)
KP_1_S2, KD_1_S = KP_EQ36_1_S2, KD_EQ36_1_S
# the table, its ranges among it (fmu_sources/variable_file.py)
FILE = variable_file(Path(__file__).resolve().parent / "variables.yaml")


def ik_branch(item: str) -> tuple[str, str, str] | None:
    """The branch (shoulder, elbow, wrist) of an ``ik_branch`` item; None for nearest."""
    return None if item == IK_NEAREST else tuple(item.split(","))


def _variables() -> list[Var]:
    robot = load_robot(default_robot_file())
    code = {"MODES": MODES, "FRICTION_FEEDFORWARD": FRICTION_FEEDFORWARD, "MODELS": MODELS}
    code |= {"IK_BRANCHES": IK_BRANCHES, "IK_NEAREST": IK_NEAREST}
    code |= {"KP_1_S2": KP_1_S2, "KD_1_S": KD_1_S, "FOURIER_COEFFICIENTS": N * HARMONICS}
    model = robot_variables(robot, prefix="model_", limits=True)
    return FILE.variables(
        sources={"robot": robot, "code": code}, inserts={"robot_parameters": model}
    )


TABLE = Table(tuple(_variables()))
TRAJECTORIES = TABLE.by_name("trajectory").items
VELOCITY_SOURCES = TABLE.by_name("velocity_source").items


def unit_spec() -> UnitSpec:
    return native_unit("controller", TABLE, SOURCES, DESCRIPTION)
