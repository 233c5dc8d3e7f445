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

import numpy as np

from cosim.control import FRICTION_FEEDFORWARD, KD_EQ36_1_S, KP_EQ36_1_S2, MODES
from cosim.excitation import HARMONICS
from cosim.friction import MODELS
from cosim.kinematics import ALL_BRANCHES
from cosim.kinematics_compiled import SOURCE as KINEMATICS_SOURCE
from cosim.robot import load_robot
from fmu_sources.build import UnitSpec, default_robot_file
from fmu_sources.robot_parameters import LENGTH_M, robot_variables
from fmu_sources.variables import Capabilities, Table, Var, vector

N = 6
TRAJECTORIES = ("joint", "circle", "hold", "fourier")
VELOCITY_SOURCES = ("encoder_difference", "measured")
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
# physically meaningful ranges (FMI min/max; the front end refuses a value outside them)
ANGLE_RAD = 2 * np.pi
MEASURED_RAD = 1e6  # q_meas: a free joint may turn many times (paper_fd's wrist: 1.6e4 rad)
SPEED_RAD_S = 1e6
TORQUE_N_M = 1e5
# the default gains: the paper's computed-torque gains (Eq. 36)
KP_1_S2, KD_1_S = KP_EQ36_1_S2, KD_EQ36_1_S


def ik_branch(item: str) -> tuple[str, str, str] | None:
    """The branch (shoulder, elbow, wrist) of an ``ik_branch`` item; None for nearest."""
    return None if item == IK_NEAREST else tuple(item.split(","))


def _enumeration(name: str, declared_type: str, items, start: str, description: str) -> Var:
    return Var(
        name,
        "parameter",
        "fixed",
        type="Enumeration",
        items=tuple(items),
        declared_type=declared_type,
        start=start,
        description=description,
    )


def _options() -> list[Var]:
    return [
        _enumeration(
            "mode", "ControlMode", MODES, "computed_torque", f"control law: {', '.join(MODES)}"
        ),
        _enumeration(
            "trajectory",
            "Trajectory",
            TRAJECTORIES,
            "joint",
            "reference: joint (Eq. 23), circle (Eqs. 3-4 via closed-form IK), hold "
            "(theta0), fourier (excitation series from theta0, at rest)",
        ),
        _enumeration(
            "velocity_source",
            "VelocitySource",
            VELOCITY_SOURCES,
            "encoder_difference",
            "encoder_difference (the paper) or measured (the qd_meas input)",
        ),
        _enumeration(
            "friction_feedforward",
            "FrictionFeedforward",
            FRICTION_FEEDFORWARD,
            "measured",
            "friction term of f (Eq. 32) at the measured or the reference speed, or none",
        ),
        _enumeration(
            "model_friction",
            "FrictionModel",
            MODELS,
            "coulomb_viscous",
            f"friction model of the controller's model: {', '.join(MODELS)}",
        ),
        _enumeration(
            "ik_branch",
            "IkBranch",
            IK_BRANCHES,
            IK_NEAREST,
            "closed-form IK branch 'shoulder,elbow,wrist' (e.g. front,up,noflip), or "
            "nearest: the solution nearest the previous sample's",
        ),
    ]


def _variables() -> list[Var]:
    robot = load_robot(default_robot_file())
    paper = robot.paper
    ctc = paper["ctc_motion"]
    circle = paper["circle"]
    friction = robot.friction
    torque = dict(unit="N.m", min=0.0, max=TORQUE_N_M)
    angle = dict(unit="rad", min=-ANGLE_RAD, max=ANGLE_RAD)
    return [
        *_options(),
        Var(
            "sample_time",
            "parameter",
            "fixed",
            start=1e-3,
            unit="s",
            min=1e-6,
            max=10.0,
            description="controller sample period",
        ),
        Var(
            "encoder_bits",
            "parameter",
            "fixed",
            type="Integer",
            start=robot.drive.encoder_bits,
            min=0,
            max=48,
            description="motor encoder resolution, counts per revolution = 2**bits (0: ideal)",
        ),
        *vector(
            "model_T_C",
            N,
            "parameter",
            variability="fixed",
            start=list(friction.T_C),
            description="Coulomb friction of the controller's model",
            **torque,
        ),
        *vector(
            "model_T_brk",
            N,
            "parameter",
            variability="fixed",
            start=list(friction.T_brk),
            description="breakaway friction of the controller's model (stribeck)",
            **torque,
        ),
        *vector(
            "model_w_brk",
            N,
            "parameter",
            variability="fixed",
            start=list(friction.w_brk),
            unit="rad/s",
            min=0.0,
            max=1e3,
            description="breakaway velocity of the controller's model (> 0)",
        ),
        *vector(
            "model_f_v",
            N,
            "parameter",
            variability="fixed",
            start=list(friction.f_v),
            unit="N.m.s/rad",
            min=0.0,
            max=TORQUE_N_M,
            description="viscous friction of the controller's model",
        ),
        Var(
            "model_armature",
            "parameter",
            "fixed",
            type="Boolean",
            start=True,
            description="the controller's model includes the rotor inertia J_m n^2",
        ),
        *robot_variables(robot, prefix="model_", limits=True),
        *vector(
            "kp",
            N,
            "parameter",
            variability="tunable",
            start=KP_1_S2,
            unit="1/s2",
            min=0.0,
            max=1e7,
            description="proportional gain (Eq. 34; in pd_gravity it is read as N*m/rad)",
        ),
        *vector(
            "kd",
            N,
            "parameter",
            variability="tunable",
            start=KD_1_S,
            unit="1/s",
            min=0.0,
            max=1e5,
            description="derivative gain (Eq. 34; in pd_gravity it is read as N*m*s/rad)",
        ),
        *vector(
            "theta0",
            N,
            "parameter",
            variability="fixed",
            start=list(np.deg2rad(ctc["theta0_deg"])),
            description="Eq. 23 initial angle",
            **angle,
        ),
        *vector(
            "thetar",
            N,
            "parameter",
            variability="fixed",
            start=list(np.deg2rad(ctc["thetar_deg"])),
            unit="rad",
            min=-2 * ANGLE_RAD,
            max=2 * ANGLE_RAD,
            description="Eq. 23 displacement (Eq. 35 defaults)",
        ),
        Var(
            "fourier_frequency",
            "parameter",
            "fixed",
            start=0.1,
            unit="Hz",
            min=1e-4,
            max=1e3,
            description="fourier: base frequency w_f / (2 pi) of the excitation series",
        ),
        *vector(
            "fourier_a",
            N * HARMONICS,
            "parameter",
            variability="fixed",
            start=0.0,
            unit="rad/s",
            min=-1e3,
            max=1e3,
            description="fourier: cosine coefficients of qd, joint-major (joint i harmonic l "
            "at (i-1)*5 + l)",
        ),
        *vector(
            "fourier_b",
            N * HARMONICS,
            "parameter",
            variability="fixed",
            start=0.0,
            unit="rad/s",
            min=-1e3,
            max=1e3,
            description="fourier: sine coefficients of qd, joint-major",
        ),
        Var(
            "T_motion",
            "parameter",
            "fixed",
            start=float(ctc["T"]),
            unit="s",
            min=1e-3,
            max=1e5,
            description="Eq. 23 / Eq. 3 motion time",
        ),
        *vector(
            "circle_center",
            3,
            "parameter",
            variability="fixed",
            start=list(circle["center"]),
            unit="m",
            min=-LENGTH_M,
            max=LENGTH_M,
            description="Eq. 4 centre",
        ),
        Var(
            "circle_radius",
            "parameter",
            "fixed",
            start=float(circle["radius"]),
            unit="m",
            min=0.0,
            max=LENGTH_M,
            description="Eq. 4 radius",
        ),
        *vector(
            "circle_zyz",
            3,
            "parameter",
            variability="fixed",
            start=list(np.deg2rad(circle["zyz_deg"])),
            description="Eq. 4 flange orientation",
            **angle,
        ),
        Var(
            "tau_amplitude",
            "parameter",
            "fixed",
            start=float(paper["fd_torque"]["amplitude"]),
            unit="N.m",
            min=-TORQUE_N_M,
            max=TORQUE_N_M,
            description="Eq. 22 amplitude (open_loop_torque)",
        ),
        Var(
            "tau_period",
            "parameter",
            "fixed",
            start=float(paper["fd_torque"]["period"]),
            unit="s",
            min=1e-6,
            max=1e6,
            description="Eq. 22 period",
        ),
        *vector(
            "q_meas",
            N,
            "input",
            unit="rad",
            min=-MEASURED_RAD,
            max=MEASURED_RAD,
            description="measured joint angle",
        ),
        *vector(
            "qd_meas",
            N,
            "input",
            unit="rad/s",
            min=-SPEED_RAD_S,
            max=SPEED_RAD_S,
            description="measured joint speed (used with velocity_source = measured)",
        ),
        *vector(
            "tau_m_ref",
            N,
            "output",
            unit="N.m",
            initial_depends=("q_meas", "qd_meas"),
            description="motor torque command (Eq. 34, after diag(1/n))",
        ),
        *vector(
            "tau_ref",
            N,
            "output",
            unit="N.m",
            initial_depends=("q_meas", "qd_meas"),
            description="joint torque command (before diag(1/n))",
        ),
        *vector("q_ref", N, "output", unit="rad", description="reference angle"),
        *vector("qd_ref", N, "output", unit="rad/s", description="reference speed"),
        *vector("qdd_ref", N, "output", unit="rad/s2", description="reference acceleration"),
        *vector(
            "err",
            N,
            "output",
            unit="rad",
            initial_depends=("q_meas",),
            description="tracking error q_ref - q_meas at the last sample",
        ),
        *vector(
            "qd_est",
            N,
            "output",
            unit="rad/s",
            initial_depends=("q_meas", "qd_meas"),
            description="speed estimate used by the law",
        ),
    ]


TABLE = Table(tuple(_variables()))


def unit_spec() -> UnitSpec:
    return UnitSpec(
        name="controller",
        table=TABLE,
        c_sources=SOURCES,
        description="discrete joint controller: computed torque (Eq. 34), inverse-dynamics "
        "feed-forward, PD+gravity or the Eq. 22 open-loop torques; Eq. 23, circle "
        "or Fourier references; encoder quantisation and differenced speed",
        default_step=1e-3,
        capabilities=Capabilities(can_handle_variable_step=True, can_get_and_set_state=True),
    )
