"""Robot description: load a robot file, check it, build the Pinocchio model, export a URDF.

A :class:`Robot` is a frozen description in SI units (angles in rad). Nothing in it holds a
"current" joint state: algorithms take both as arguments (docs/architecture.md, How the code reads).

Conventions (paper Section 2.1, Table 1): modified DH (Craig),
``T(i-1, i) = Rx(alpha[i-1]) Dx(a[i-1]) Rz(theta[i]) Dz(d[i])`` (Eq. 1), joint i rotates link i,
link i's centre of mass and inertia tensor (about the CoM, axes parallel to frame i) are given in
DH frame i (Eqs. 6-7).
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError, field_validator, model_validator

from support.yamlsource import YamlSourceError, load_yaml, pydantic_problems

N_JOINTS = 6


class RobotFileError(ValueError):
    """A robot file that cannot be used; the message names the file, the key and the problem."""


# --------------------------------------------------------------------------------------------
# File schema (pydantic). Every key is known; arrays have their lengths checked.
# --------------------------------------------------------------------------------------------


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _six(values: list[float]) -> list[float]:
    if len(values) != N_JOINTS:
        raise ValueError(f"expected {N_JOINTS} values (one per joint), got {len(values)}")
    return values


def _three(values: list[float]) -> list[float]:
    if len(values) != 3:
        raise ValueError(f"expected 3 values (x, y, z), got {len(values)}")
    return values


def _six_positive(values: list[float]) -> list[float]:
    _six(values)
    if min(values) <= 0:
        raise ValueError(f"values must be > 0, got {values}")
    return values


def _check_inertia_tensor(inertia: list[list[float]], allow_zero: bool) -> list[list[float]]:
    tensor = np.asarray(inertia, dtype=float)
    if tensor.shape != (3, 3):
        raise ValueError(f"expected a 3x3 matrix, got shape {tensor.shape}")
    if not np.allclose(tensor, tensor.T, rtol=0, atol=1e-12):
        raise ValueError("inertia tensor is not symmetric")
    if allow_zero and not tensor.any():
        return inertia
    eig = np.linalg.eigvalsh(tensor)
    if eig[0] <= 0:
        raise ValueError(f"inertia tensor is not positive definite (eigenvalues {eig.tolist()})")
    # principal moments of a real body satisfy the triangle inequality A + B >= C
    slack = 1e-12 * eig[-1]
    if eig[0] + eig[1] < eig[2] - slack:
        raise ValueError(
            "inertia tensor breaks the triangle inequality: principal moments "
            f"{eig.tolist()} need I1 + I2 >= I3"
        )
    return inertia


class _DHFile(_Strict):
    alpha_deg: list[float]
    a: list[float]
    d: list[float]
    theta_offset_deg: list[float] = [0.0] * N_JOINTS

    _six = field_validator("alpha_deg", "a", "d", "theta_offset_deg")(_six)


class _InertialFile(_Strict):
    mass: float
    com: list[float]
    inertia: list[list[float]]

    _may_be_absent: ClassVar[bool] = False  # mass 0 and a zero tensor allowed

    @field_validator("mass")
    @classmethod
    def _positive_mass(cls, mass: float) -> float:
        if cls._may_be_absent:
            if mass < 0:
                raise ValueError(f"payload mass must be >= 0 kg, got {mass}")
        elif not mass > 0:
            raise ValueError(f"mass must be > 0 kg, got {mass}")
        return mass

    _three = field_validator("com")(_three)

    @field_validator("inertia")
    @classmethod
    def _tensor(cls, inertia: list[list[float]]) -> list[list[float]]:
        return _check_inertia_tensor(inertia, allow_zero=cls._may_be_absent)


class _PayloadFile(_InertialFile):
    """A payload may be absent (mass 0, zero tensor)."""

    _may_be_absent: ClassVar[bool] = True


class _LimitsFile(_Strict):
    lower: list[float]
    upper: list[float]

    _six = field_validator("lower", "upper")(_six)

    @model_validator(mode="after")
    def _ordered(self) -> "_LimitsFile":
        for i, (lo, hi) in enumerate(zip(self.lower, self.upper)):
            if not lo < hi:
                raise ValueError(f"joint {i + 1}: lower limit {lo} is not below upper {hi}")
        return self


def _per_joint(value: float | list[float]) -> list[float]:
    values = [value] * N_JOINTS if isinstance(value, (int, float)) else list(value)
    return _six(values)


class _FrictionFile(_Strict):
    model: Literal["none", "coulomb_viscous", "stribeck"]
    breakaway_torque: float | list[float]
    breakaway_velocity: float | list[float]
    coulomb_torque: float | list[float]
    viscous_coefficient: float | list[float]

    @field_validator(
        "breakaway_torque", "breakaway_velocity", "coulomb_torque", "viscous_coefficient"
    )
    @classmethod
    def _non_negative(cls, value: float | list[float]) -> list[float]:
        values = _per_joint(value)
        if min(values) < 0:
            raise ValueError(f"friction parameters must be >= 0, got {values}")
        return values

    @model_validator(mode="after")
    def _consistent(self) -> "_FrictionFile":
        if min(self.breakaway_velocity) <= 0:
            raise ValueError("breakaway_velocity must be > 0 rad/s")
        for i, (t_brk, t_c) in enumerate(zip(self.breakaway_torque, self.coulomb_torque)):
            if t_brk < t_c:
                raise ValueError(f"joint {i + 1}: breakaway_torque {t_brk} < coulomb_torque {t_c}")
        return self


class _StiffnessFile(_Strict):
    stiffness: list[float]
    damping: list[float]

    _positive = field_validator("stiffness", "damping")(_six_positive)


class _MotorsFile(_Strict):
    model: list[str]
    pole_pairs: list[int]
    resistance: list[float]
    inductance_d: list[float]
    inductance_q: list[float]
    flux_linkage: list[float]
    rotor_inertia: list[float]
    rated_torque: list[float]
    peak_torque: list[float]
    max_speed_rpm: list[float]

    _names = field_validator("model")(_six)

    _positive = field_validator(
        "pole_pairs",
        "resistance",
        "inductance_d",
        "inductance_q",
        "flux_linkage",
        "rotor_inertia",
        "rated_torque",
        "peak_torque",
        "max_speed_rpm",
    )(_six_positive)


class _DriveFile(_Strict):
    dc_bus_voltage: float
    pwm_frequency: float
    dead_time: float
    current_loop_bandwidth_hz: float
    encoder_bits: int

    @model_validator(mode="after")
    def _positive(self) -> "_DriveFile":
        for key in ("dc_bus_voltage", "pwm_frequency", "current_loop_bandwidth_hz", "encoder_bits"):
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be > 0, got {getattr(self, key)}")
        if not 0 <= self.dead_time < 0.5 / self.pwm_frequency:
            raise ValueError(f"dead_time must be in [0, half a PWM period), got {self.dead_time}")
        return self


class _RobotFile(_Strict):
    name: str
    convention: Literal["modified_dh"]
    dh: _DHFile
    gravity: list[float]
    inertial: list[_InertialFile]
    payload: _PayloadFile | None = None
    joint_limits_deg: _LimitsFile
    gear_ratios: list[float]
    gear_efficiency: list[float] = [1.0] * N_JOINTS
    friction: _FrictionFile
    gear_stiffness: _StiffnessFile
    motors: _MotorsFile
    drive: _DriveFile
    paper: dict = {}

    _three = field_validator("gravity")(_three)

    @field_validator("inertial")
    @classmethod
    def _one_per_link(cls, values: list) -> list:
        if len(values) != N_JOINTS:
            raise ValueError(f"expected {N_JOINTS} links, got {len(values)}")
        return values

    @field_validator("gear_ratios")
    @classmethod
    def _ratios(cls, values: list[float]) -> list[float]:
        _six(values)
        if min(values) <= 0:
            raise ValueError(f"gear ratios must be > 0, got {values}")
        return values

    @field_validator("gear_efficiency")
    @classmethod
    def _efficiency(cls, values: list[float]) -> list[float]:
        _six(values)
        if min(values) <= 0 or max(values) > 1:
            raise ValueError(f"gear efficiencies must be in (0, 1], got {values}")
        return values


# --------------------------------------------------------------------------------------------
# The frozen description
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Inertial:
    """Mass (kg), CoM (m, link frame) and inertia tensor about the CoM (kg*m^2), Eqs. 6-7."""

    mass: float
    com: np.ndarray  # (3,)
    inertia: np.ndarray  # (3, 3)


@dataclass(frozen=True)
class Friction:
    """Joint-side friction, one value per joint (Eqs. 24-26)."""

    model: str  # "none" | "coulomb_viscous" | "stribeck"
    T_brk: np.ndarray  # breakaway torque, N*m
    w_brk: np.ndarray  # breakaway velocity, rad/s
    T_C: np.ndarray  # Coulomb torque, N*m
    f_v: np.ndarray  # viscous coefficient, N*m*s/rad


@dataclass(frozen=True)
class Motors:
    """Surface PMSM data per axis; psi is the amplitude-invariant flux (T = 1.5 p psi i_q)."""

    model: tuple[str, ...]
    pole_pairs: np.ndarray
    R: np.ndarray  # ohm per phase
    L_d: np.ndarray  # H
    L_q: np.ndarray  # H
    psi: np.ndarray  # Wb
    J_m: np.ndarray  # rotor inertia, kg*m^2
    tau_rated: np.ndarray  # N*m
    tau_peak: np.ndarray  # N*m
    omega_max: np.ndarray  # rad/s (motor side)

    @property
    def k_t(self) -> np.ndarray:
        """Torque constant N*m/A (peak phase current)."""
        return 1.5 * self.pole_pairs * self.psi


@dataclass(frozen=True)
class Drive:
    """Servo-drive settings, the same on every axis."""

    v_dc: float  # V
    f_pwm: float  # Hz
    dead_time: float  # s
    current_bandwidth_hz: float  # Hz
    encoder_bits: int  # counts per motor revolution = 2**bits


@dataclass(frozen=True, eq=False)
class Robot:
    """A 6-DOF modified-DH robot in SI units. Arrays are indexed by joint 0..5 (= joints 1..6)."""

    name: str
    alpha: np.ndarray  # alpha[i-1], rad
    a: np.ndarray  # a[i-1], m
    d: np.ndarray  # d[i], m
    theta_offset: np.ndarray  # rad
    gravity: np.ndarray  # (3,), m/s^2, base frame
    links: tuple[Inertial, ...]
    payload: Inertial  # fixed to frame 6; mass 0 when absent
    q_lower: np.ndarray  # rad
    q_upper: np.ndarray  # rad
    gear_ratio: np.ndarray  # n: theta_m = n*q, tau = n*tau_m (Eq. 27)
    gear_efficiency: np.ndarray
    friction: Friction
    k_gear: np.ndarray  # elastic gear stiffness, N*m/rad (joint side)
    d_gear: np.ndarray  # elastic gear damping, N*m*s/rad (joint side)
    motors: Motors
    drive: Drive
    paper: dict  # the paper's experiment parameters and timings, as in the file
    source: Path

    @property
    def n_joints(self) -> int:
        return N_JOINTS

    @property
    def armature(self) -> np.ndarray:
        """Rotor inertia reflected to the joint, B_m = J_m n^2 (Eq. 28), kg*m^2."""
        return self.motors.J_m * self.gear_ratio**2

    def with_payload(self, mass: float, com=(0.0, 0.0, 0.0), inertia=None) -> "Robot":
        """A copy with another payload on the flange (frame 6)."""
        inertia = np.zeros((3, 3)) if inertia is None else np.asarray(inertia, float)
        payload = Inertial(float(mass), np.asarray(com, float), inertia)
        return _replace(self, payload=payload)

    def with_friction(self, friction: Friction) -> "Robot":
        return _replace(self, friction=friction)

    def link_inertials(self, payload: bool = True) -> tuple[Inertial, ...]:
        """The six links' inertials, the payload merged into link 6 when ``payload``.

        Merging (mass, CoM, tensor about the joint CoM by the parallel-axis theorem) keeps the
        hand-written dynamics free of payload special cases.
        """
        if not payload or self.payload.mass == 0:
            return self.links
        return self.links[:-1] + (merge_inertials(self.links[-1], self.payload),)


def merge_inertials(a: Inertial, b: Inertial) -> Inertial:
    """Two bodies rigidly joined, both given in the same frame -> one body (parallel axes)."""
    mass = a.mass + b.mass
    com = (a.mass * a.com + b.mass * b.com) / mass
    inertia = np.zeros((3, 3))
    for part in (a, b):
        r = part.com - com
        inertia += part.inertia + part.mass * (r @ r * np.eye(3) - np.outer(r, r))
    return Inertial(mass, com, inertia)


def _replace(robot: Robot, **changes) -> Robot:
    from dataclasses import replace

    return replace(robot, **changes)


DEFAULT_ROBOT_FILE = "at_00011.yaml"


def default_robot_path() -> Path:
    """The project's copy of the paper robot's data file."""
    return Path(str(resources.files("cosim") / "robots" / DEFAULT_ROBOT_FILE))


_LOADED: dict[tuple[Path, bytes], Robot] = {}  # (resolved path, file bytes) -> its Robot
_PARSED: dict[bytes, Robot] = {}  # file bytes -> the Robot first read from them


def load_robot(path: str | Path | None = None) -> Robot:
    """Read and check a robot file (default: the project's at_00011.yaml).

    Raises :class:`RobotFileError` naming the file, the line and the key of every problem.
    Bytes read before are not parsed again: the same file gives the same (immutable) Robot,
    another file with the same bytes a copy with its own ``source`` (the units of a run, and
    the runs of a sweep in one process, share the parsing).
    """
    path = Path(path) if path is not None else default_robot_path()
    try:
        key = (path.resolve(), path.read_bytes())
    except OSError:
        return _parse_robot_file(path)  # which reports it
    if key not in _LOADED:
        if key[1] in _PARSED:
            _LOADED[key] = _replace(_PARSED[key[1]], source=path)
        else:
            _LOADED[key] = _PARSED[key[1]] = _parse_robot_file(path)
    return _LOADED[key]


def _parse_robot_file(path: Path) -> Robot:
    try:
        document, data = load_yaml(path)
    except YamlSourceError as exc:
        raise RobotFileError(str(exc).replace("cannot read:", "cannot read robot file:")) from None
    try:
        parsed = _RobotFile.model_validate(data)
    except ValidationError as exc:
        raise RobotFileError(_describe(path, document, exc)) from None
    return _from_file(parsed, path)


def _describe(path: Path, document, exc: ValidationError) -> str:
    return "invalid robot file\n  " + "\n  ".join(
        str(p) for p in pydantic_problems(path, document, exc)
    )


def _inertial(link: _InertialFile) -> Inertial:
    return Inertial(float(link.mass), np.array(link.com, float), np.array(link.inertia, float))


def _from_file(f: _RobotFile, path: Path) -> Robot:
    arr = lambda values: np.array(values, dtype=float)  # noqa: E731
    payload = f.payload or _PayloadFile(mass=0.0, com=[0, 0, 0], inertia=[[0] * 3] * 3)
    fr = f.friction
    m = f.motors
    return Robot(
        name=f.name,
        alpha=np.deg2rad(arr(f.dh.alpha_deg)),
        a=arr(f.dh.a),
        d=arr(f.dh.d),
        theta_offset=np.deg2rad(arr(f.dh.theta_offset_deg)),
        gravity=arr(f.gravity),
        links=tuple(_inertial(link) for link in f.inertial),
        payload=_inertial(payload),
        q_lower=np.deg2rad(arr(f.joint_limits_deg.lower)),
        q_upper=np.deg2rad(arr(f.joint_limits_deg.upper)),
        gear_ratio=arr(f.gear_ratios),
        gear_efficiency=arr(f.gear_efficiency),
        friction=Friction(
            fr.model,
            arr(fr.breakaway_torque),
            arr(fr.breakaway_velocity),
            arr(fr.coulomb_torque),
            arr(fr.viscous_coefficient),
        ),
        k_gear=arr(f.gear_stiffness.stiffness),
        d_gear=arr(f.gear_stiffness.damping),
        motors=Motors(
            tuple(m.model),
            np.array(m.pole_pairs, dtype=int),
            arr(m.resistance),
            arr(m.inductance_d),
            arr(m.inductance_q),
            arr(m.flux_linkage),
            arr(m.rotor_inertia),
            arr(m.rated_torque),
            arr(m.peak_torque),
            arr(m.max_speed_rpm) * 2 * np.pi / 60,
        ),
        drive=Drive(
            f.drive.dc_bus_voltage,
            f.drive.pwm_frequency,
            f.drive.dead_time,
            f.drive.current_loop_bandwidth_hz,
            f.drive.encoder_bits,
        ),
        paper=f.paper,
        source=path,
    )


# --------------------------------------------------------------------------------------------
# Pinocchio model straight from the DH table
# --------------------------------------------------------------------------------------------


def dh_placement(robot: Robot, i: int) -> np.ndarray:
    """4x4 transform frame i-1 -> frame i at q_i = 0 (Eq. 1; joint index i = 0..5)."""
    ca, sa = np.cos(robot.alpha[i]), np.sin(robot.alpha[i])
    ct, st = np.cos(robot.theta_offset[i]), np.sin(robot.theta_offset[i])
    rot_x = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    rot_z = np.array([[ct, -st, 0], [st, ct, 0], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = rot_x @ rot_z
    T[:3, 3] = [robot.a[i], -sa * robot.d[i], ca * robot.d[i]]
    return T


def pinocchio_model(robot: Robot, armature: bool = False, payload: bool = True):
    """Pinocchio model of ``robot``: six revolute-z joints placed by the modified DH table.

    Joint i's frame is DH frame i; link i's inertia sits on joint i; the payload is added to
    link 6. ``armature`` sets ``model.armature = J_m n^2`` (Eq. 28). The frame "flange" is DH
    frame 6. Gravity is the robot file's.
    """
    import pinocchio as pin

    model = pin.Model()
    model.name = robot.name
    parent = 0
    for i, link in enumerate(robot.links):
        T = dh_placement(robot, i)
        placement = pin.SE3(T[:3, :3], T[:3, 3])
        joint = model.addJoint(
            parent,
            pin.JointModelRZ(),
            placement,
            f"joint{i + 1}",
            max_effort=np.full(1, np.inf),
            max_velocity=np.full(1, np.inf),
            min_config=np.full(1, robot.q_lower[i]),
            max_config=np.full(1, robot.q_upper[i]),
        )
        inertia = pin.Inertia(link.mass, link.com, link.inertia)
        if i == N_JOINTS - 1 and payload and robot.payload.mass > 0:
            p = robot.payload
            inertia = inertia + pin.Inertia(p.mass, p.com, p.inertia)
        model.appendBodyToJoint(joint, inertia, pin.SE3.Identity())
        model.addFrame(pin.Frame(f"link{i + 1}", joint, pin.SE3.Identity(), pin.FrameType.BODY))
        parent = joint
    model.addFrame(pin.Frame("flange", parent, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    model.gravity = pin.Motion(robot.gravity, np.zeros(3))
    if armature:
        model.armature = robot.armature.copy()
    return model
