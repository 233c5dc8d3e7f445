"""The reference's configuration: the units' parameters of a scenario (its values, else the
FMUs' start values from their tables) as the data the monolithic reference simulates."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from cosim.control import FRICTION_FEEDFORWARD, MODES
from cosim.friction import MODELS
from cosim.pmsm import DriveParams
from cosim.robot import Friction, Robot, load_robot
from cosim.trajectory import Circle
from fmu_sources.controller import IK_BRANCHES, TRAJECTORIES, VELOCITY_SOURCES, ik_branch
from fmu_sources.mechanics.reference import robot_problem
from fmu_sources.robot_parameters import ROBOT_FILE, robot_file_values, robot_from_values
from master.scenario import Scenario, ScenarioError, load_scenario
from master.system import expand_values, scalar_names, value_type_problem

N = 6
REFERENCE_FIDELITIES = ("ideal", "averaged")
# unit roles by FMU file stem (also the name of the unit's variable table in fmu_sources)
_ROLES = {
    "controller": "controller",
    "drives": "drives",
    "ideal_drives": "drives",
    "drivetrain": "drivetrain",
    "drivetrain_elastic": "drivetrain",
    "mechanics": "mechanics",
}
# parameters that set a unit's numerics only: no physics to model
_NUMERICS = {"drivetrain": {"substeps"}, "mechanics": {"solver", "substeps", "tolerance"}}


@dataclass(frozen=True, eq=False)
class ControllerConfig:
    """The discrete joint controller (the controller unit's parameters, SI units)."""

    robot: Robot  # the controller's model robot (its payload assumption included)
    mode: str
    trajectory: str
    sample_time: float  # s
    encoder_bits: int
    velocity_source: str
    friction_feedforward: str
    model_friction: Friction  # the friction of the controller's model (its model and data)
    model_armature: bool
    kp: np.ndarray  # (6,)
    kd: np.ndarray  # (6,)
    theta0: np.ndarray  # (6,) rad
    thetar: np.ndarray  # (6,) rad
    T_motion: float  # s
    circle: Circle
    ik_branch: tuple[str, ...] | None
    tau_amplitude: float  # N*m
    tau_period: float  # s


@dataclass(frozen=True, eq=False)
class DrivetrainConfig:
    """Gear and joint friction (rigid or elastic), per joint (6,) arrays."""

    elastic: bool
    n: np.ndarray
    eta: np.ndarray
    friction: Friction
    # elastic only (the rigid gear's rotors are the mechanics' armature): NaN for the rigid one
    J_m: np.ndarray  # kg*m^2, the drivetrain's rotors
    k: np.ndarray  # N*m/rad, joint side
    d: np.ndarray  # N*m*s/rad, joint side


@dataclass(frozen=True, eq=False)
class MechanicsConfig:
    robot: Robot  # with the scenario's payload
    armature: bool
    q0: np.ndarray  # (6,) rad
    qd0: np.ndarray  # (6,) rad/s
    f_ext0: np.ndarray = field(default_factory=lambda: np.zeros(6))  # flange wrench, base axes


@dataclass(frozen=True, eq=False)
class ReferenceConfig:
    name: str
    stop_time: float  # s
    controller: ControllerConfig
    drives: DriveParams
    fidelity: str  # "ideal" | "averaged"
    drivetrain: DrivetrainConfig
    mechanics: MechanicsConfig
    # (time s, element 0..5 of f_ext, value N or N*m), in time order
    wrench_events: tuple[tuple[float, int, float], ...] = ()


@functools.cache
def _tables() -> dict:
    """FMU file stem -> the unit's variable table (:class:`fmu_sources.variables.Table`)."""
    from fmu_sources.build import project_units

    return {spec.name: spec.table for spec in project_units()}


class _UnitParameters:
    """One unit's parameters as its FMU starts with them: the start values of the unit's
    variable table, with the scenario's ``parameters:`` set on top as the master sets them
    (a scalar sets every element of an array, ``name: [list]`` each, ``name[i]: value`` one).
    The configs read them by name (:meth:`scalar`, :meth:`array`); :meth:`check_all_read`
    then names the parameters none of them read."""

    def __init__(self, unit: str, stem: str, values: dict, scenario: Scenario | None = None):
        self.unit, self.fmu, self.scenario = unit, f"{stem}.fmu", scenario
        variables = _tables()[stem].variables
        self.values = {
            v.name: v.item(v.start) if v.type == "Enumeration" else v.start
            for v in variables
            if v.causality == "parameter"
        }
        self.types = {v.name: v.type for v in variables}
        self.items = {v.name: v.items for v in variables if v.type == "Enumeration"}
        self.keys: dict[str, str] = {}  # scalar name -> the scenario key that set it
        self.read: set[str] = set()
        names = [v.name for v in variables]
        values = dict(values)
        if ROBOT_FILE in values and ROBOT_FILE not in names:  # the robot parameters' values
            robot = robot_file_values(set(names), values.pop(ROBOT_FILE))
            if isinstance(robot, str):
                raise self._error(ROBOT_FILE, robot)
            self.values.update(robot)
        for key, value in values.items():
            expanded = expand_values(names, key, value, self.fmu)
            if isinstance(expanded, str):
                raise self._error(key, expanded)
            for scalar, v in expanded:
                if scalar in self.items:  # an Enumeration: kept as its item's name
                    v = self._item(key, scalar, v)
                elif (message := value_type_problem(self.types[scalar], v)) is not None:
                    raise self._error(key, message)
                self.values[scalar] = v
                self.keys[scalar] = key

    def _item(self, key: str, name: str, value) -> str:
        """The item name of a scenario's value (a name or a 1-based value) for Enumeration
        ``name``, as the master maps it."""
        items = self.items[name]
        if isinstance(value, str) and value in items:
            return value
        if not isinstance(value, bool) and isinstance(value, int) and 1 <= value <= len(items):
            return items[value - 1]
        raise self._error(
            key, f"expected one of {', '.join(items)} (or 1..{len(items)}), got {value!r}"
        )

    def _error(self, key: str, message: str) -> ValueError:
        if self.scenario is None:
            return ValueError(f"{self.unit}.{key}: {message}")
        return ScenarioError(
            [self.scenario.problem(("units", self.unit, "parameters", key), message)]
        )

    def error(self, name: str, message: str) -> ValueError:
        """An error about parameter (or array) ``name``, at the scenario key that set it."""
        keys = [key for scalar, key in self.keys.items() if scalar.split("[")[0] == name]
        if keys:
            return self._error(keys[0], message)
        return ValueError(f"{self.unit}.{name}: {message} (the start value of {self.fmu})")

    def _names(self, name: str) -> list[str]:
        names = scalar_names(self.values, name)
        if not names:
            raise ValueError(
                f"{self.fmu}: its variable table has no parameter {name!r}, which "
                "the reference reads (cosim/app/reference.py)"
            )
        self.read.update(names)
        return names

    def scalar(self, name: str):
        """The value (float for a Real, the item's name for an Enumeration, else int, bool or
        str as the table types it)."""
        names = self._names(name)
        if names != [name]:
            raise ValueError(f"{self.fmu}: {name} is an array; the reference reads a scalar")
        value = self.values[name]
        return float(value) if self.types[name] == "Real" else value

    def array(self, name: str) -> np.ndarray:
        names = self._names(name)
        if names == [name]:
            raise ValueError(f"{self.fmu}: {name} is a scalar; the reference reads an array")
        return np.array([self.values[n] for n in names], dtype=float)

    def choice(self, name: str, allowed) -> str:
        value = self.scalar(name)
        if value not in allowed:
            raise self.error(name, f"expected one of {', '.join(allowed)}, got {value!r}")
        return value

    def check_all_read(self, numerics: set[str] = frozenset()) -> None:
        """Every parameter of the table went into the physics (or is numerics only)."""
        unread = [n for n in self.values if n not in self.read and n.split("[")[0] not in numerics]
        if not unread:
            return
        names = ", ".join(dict.fromkeys(n.split("[")[0] for n in unread))
        message = f"the reference does not model parameter(s) {names} of {self.fmu}"
        set_here = [n for n in unread if n in self.keys]
        if set_here:
            raise self._error(self.keys[set_here[0]], message)
        raise ValueError(f"{self.unit}: {message} (its start values)")


def _robot(p: _UnitParameters, prefix: str = "", limits: bool = False) -> Robot:
    """The arm of a unit's robot parameters, as the unit builds it (the packaged robot's other
    data); ValueError naming a body that cannot be."""
    robot = robot_from_values(
        lambda name: p.array(name) if f"{name}[1]" in p.values else np.array([p.scalar(name)]),
        load_robot(),
        prefix,
        limits,
    )
    if problem := robot_problem(robot):
        raise ValueError(f"{p.unit} ({p.fmu}): {prefix}{problem}")
    return robot


def _controller_config(p: _UnitParameters) -> ControllerConfig:
    # the controller's model robot: its model_ robot parameters (the joint limits for the IK)
    robot = _robot(p, prefix="model_", limits=True)
    branch = p.choice("ik_branch", IK_BRANCHES)
    Ts = p.scalar("sample_time")
    if not Ts > 0:
        raise p.error("sample_time", f"expected > 0 s, got {Ts}")
    T_motion = p.scalar("T_motion")
    if p.choice("trajectory", TRAJECTORIES) == "fourier":
        raise p.error("trajectory", "the reference does not model the fourier excitation")
    for name in ("fourier_a", "fourier_b"):  # the excitation's: unused by the others
        p.array(name)
    p.scalar("fourier_frequency")
    model_friction = _friction(p, "model_friction", prefix="model_")
    config = ControllerConfig(
        robot=robot,
        mode=p.choice("mode", MODES),
        trajectory=p.choice("trajectory", TRAJECTORIES),
        sample_time=Ts,
        encoder_bits=p.scalar("encoder_bits"),
        velocity_source=p.choice("velocity_source", VELOCITY_SOURCES),
        friction_feedforward=p.choice("friction_feedforward", FRICTION_FEEDFORWARD),
        model_friction=model_friction,
        model_armature=p.scalar("model_armature"),
        kp=p.array("kp"),
        kd=p.array("kd"),
        theta0=p.array("theta0"),
        thetar=p.array("thetar"),
        T_motion=T_motion,
        circle=Circle(
            p.array("circle_center"), p.scalar("circle_radius"), p.array("circle_zyz"), T_motion
        ),
        ik_branch=ik_branch(branch),
        tau_amplitude=p.scalar("tau_amplitude"),
        tau_period=p.scalar("tau_period"),
    )
    p.check_all_read()
    return config


def _friction(p: _UnitParameters, law: str, prefix: str = "") -> Friction:
    """The friction of the parameters ``law`` (its model) and <prefix>T_brk, w_brk, T_C, f_v."""
    return Friction(
        p.choice(law, MODELS),
        *(p.array(prefix + name) for name in ("T_brk", "w_brk", "T_C", "f_v")),
    )


def _drive_params(p: _UnitParameters) -> DriveParams:
    """The drives unit's (drives.fmu) motor and drive data."""
    try:
        return DriveParams(
            R=p.array("R"),
            L_d=p.array("L_d"),
            L_q=p.array("L_q"),
            psi=p.array("psi"),
            pole_pairs=p.array("pole_pairs"),
            tau_peak=p.array("tau_peak"),
            v_dc=p.scalar("v_dc"),
            f_pwm=p.scalar("f_pwm"),
            dead_time=p.scalar("dead_time"),
            current_bandwidth_hz=p.scalar("bandwidth_hz"),
            encoder_bits=p.scalar("encoder_bits"),
        )
    except ValueError as exc:
        raise ValueError(f"{p.unit} ({p.fmu}): {exc}") from None


def _drives_config(p: _UnitParameters, ideal_unit: bool) -> tuple[DriveParams, str]:
    if ideal_unit:  # ideal_drives.fmu: k_t = 1.5 p psi and tau_peak are its only motor data
        params = _drive_params(_UnitParameters("drives", "drives", {}))
        params = replace(
            params, psi=p.array("k_t") / (1.5 * params.pole_pairs), tau_peak=p.array("tau_peak")
        )
        fidelity = "ideal"
    else:
        fidelity = p.scalar("fidelity")
        if fidelity not in REFERENCE_FIDELITIES:
            raise p.error(
                "fidelity",
                f"the reference models {' and '.join(REFERENCE_FIDELITIES)}"
                f" drives, not {fidelity!r}",
            )
        params = _drive_params(p)
    p.check_all_read()
    return params, fidelity


def _drivetrain_config(p: _UnitParameters, elastic: bool) -> DrivetrainConfig:
    friction = _friction(p, "friction_model")
    not_rigid = np.full(N, np.nan)
    config = DrivetrainConfig(
        elastic=elastic,
        n=p.array("n"),
        eta=p.array("eta"),
        friction=friction,
        J_m=p.array("J_m") if elastic else not_rigid,
        k=p.array("k") if elastic else not_rigid,
        d=p.array("d") if elastic else not_rigid,
    )
    if np.any(config.eta != 1.0):
        raise p.error(
            "eta", f"the reference models ideal gears (eta = 1), got {config.eta.tolist()}"
        )
    p.check_all_read(_NUMERICS["drivetrain"])
    return config


def _mechanics_config(p: _UnitParameters) -> MechanicsConfig:
    robot = _robot(p)  # the arm of the robot parameters, as the mechanics unit builds it
    config = MechanicsConfig(robot, p.scalar("armature"), p.array("q0"), p.array("qd0"))
    p.check_all_read(_NUMERICS["mechanics"])
    return config


def config_from_scenario(
    path: str | Path, overrides=(), stop_time: float | None = None
) -> ReferenceConfig:
    """The reference's parameters for a scenario file (with ``--set``-style overrides)."""
    scenario = load_scenario(path, list(overrides))
    model = scenario.model
    roles: dict[str, tuple[str, str, dict]] = {}
    for name, unit in model.units.items():
        if unit.is_external:
            raise ValueError(
                f"{path}: unit {name} is external ({unit.external}): the "
                "reference models the project's units only"
            )
        stem = Path(unit.fmu).stem
        role = _ROLES.get(stem)
        if role is None:
            raise ValueError(
                f"{path}: unit {name} ({unit.fmu}): the reference models "
                f"{', '.join(sorted(_ROLES))}"
            )
        if role in roles:
            raise ValueError(f"{path}: two {role} units ({roles[role][0]}, {name})")
        roles[role] = (name, stem, unit)
        nonzero = [
            key
            for key, v in unit.inputs.items()
            if np.any(np.asarray(v, dtype=float) != 0)
            and not (role == "mechanics" and key.split("[")[0] == "f_ext")
        ]
        if nonzero:
            raise ValueError(
                f"{path}: {name}.inputs.{nonzero[0]}: the reference models zero "
                "inputs only (and the mechanics' f_ext)"
            )
    missing = {"controller", "drives", "drivetrain", "mechanics"} - set(roles)
    if missing:
        raise ValueError(f"{path}: no {', '.join(sorted(missing))} unit")

    def params(role):
        name, stem, unit = roles[role]
        return _UnitParameters(name, stem, unit.parameters, scenario), stem

    p, _ = params("controller")
    controller = _controller_config(p)
    p, stem = params("drives")
    drives, fidelity = _drives_config(p, stem == "ideal_drives")
    p, stem = params("drivetrain")
    drivetrain = _drivetrain_config(p, stem == "drivetrain_elastic")
    p, _ = params("mechanics")
    mechanics = _mechanics_config(p)
    mech_name, mech_stem, mech_unit = roles["mechanics"]
    f_ext0 = _wrench_inputs(mech_name, mech_stem, mech_unit.inputs, path)
    mechanics = replace(mechanics, f_ext0=f_ext0)
    events = _wrench_events(model.events, mech_name, 1.0 / drives.f_pwm, path)
    ratio = controller.sample_time * drives.f_pwm
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        raise ValueError(
            f"controller sample_time {controller.sample_time:g} s: expected a whole "
            f"number of PWM periods (1/f_pwm = {1 / drives.f_pwm:g} s)"
        )
    return ReferenceConfig(
        model.name,
        float(stop_time if stop_time is not None else model.stop_time),
        controller,
        drives,
        fidelity,
        drivetrain,
        mechanics,
        events,
    )


def _wrench_inputs(unit: str, stem: str, inputs: dict, path) -> np.ndarray:
    """The mechanics' f_ext (6,) as the scenario's ``inputs:`` set it (0 where not set)."""
    names = [f"f_ext[{i + 1}]" for i in range(6)]
    f_ext = np.zeros(6)
    for key, value in inputs.items():
        if key.split("[")[0] != "f_ext":
            continue
        expanded = expand_values(names, key, value, f"{stem}.fmu")
        if isinstance(expanded, str):
            raise ValueError(f"{path}: {unit}.inputs.{key}: {expanded}")
        for scalar, v in expanded:
            f_ext[names.index(scalar)] = float(v)
    return f_ext


def _wrench_events(events, mechanics: str, T_pwm: float, path) -> tuple:
    """The scenario's events as (time, f_ext element, value); each must set the mechanics'
    f_ext at a PWM instant."""
    out = []
    for i, event in enumerate(events):
        unit, _, var = event.set.partition(".")
        index = (
            [f"f_ext[{k + 1}]" for k in range(6)].index(var)
            if unit == mechanics and var in [f"f_ext[{k + 1}]" for k in range(6)]
            else None
        )
        if index is None:
            raise ValueError(
                f"{path}: events[{i}]: the reference models events that set "
                f"{mechanics}.f_ext[1..6], not {event.set!r}"
            )
        periods = event.time / T_pwm
        if abs(periods - round(periods)) > 1e-6:
            raise ValueError(
                f"{path}: events[{i}]: t = {event.time:g} s is not a PWM instant "
                f"(a multiple of {T_pwm:g} s)"
            )
        out.append((float(event.time), index, float(event.value)))
    return tuple(sorted(out, key=lambda e: e[0]))
