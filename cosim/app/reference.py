"""Monolithic reference of the twin: one stiff solver between the discrete events, no FMI.

The co-simulation splits the twin into units that exchange held signals once per communication
step (docs/architecture.md, Coupling). This module simulates the same physics in one piece,
so the co-simulation's coupling error can be measured against it (``cosim verify``):

* continuous state ``y = [q, qd, i_d, i_q, (theta_m, omega_m), energies]``: the arm (Pinocchio
  ABA, Eq. 5 / Eq. 30, with the rotors' armature J_m n^2 for the rigid gear), the six PMSMs'
  dq currents (the model of :mod:`cosim.pmsm`), for the elastic gear the rotors, and the
  energy integrals (DC bus, copper, friction, gear damper) as quadratures;
* between two events the ODE is integrated by scipy's Radau IIA (5th order, L-stable) with
  the analytic Jacobian (Pinocchio's ABA derivatives, the friction slope, the motor model's
  partials) at ``rtol = 1e-10``;
* discrete events: every PWM period (10 kHz) the drives' FOC samples the currents and the
  encoder and computes the command applied in the NEXT period (:func:`foc_sample`, the same
  :mod:`cosim.pmsm` functions as :func:`cosim.pmsm.drive_step`); the averaged inverter holds
  that stationary-frame voltage over the period, so in the rotor frame it turns with the
  electrical angle, which here follows the TRUE continuous rotor angle ``p n q`` (rigid) or
  ``p theta_m`` (elastic), and the back-EMF the true speed -- no held speed, no held torque;
  every controller sample (1 kHz) the joint controller samples the encoder (the same
  :mod:`cosim.control` functions as the controller unit) and holds ``tau_m_ref``.
  At a common instant the controller samples first, then the drives (the co-simulation's
  Gauss-Seidel order), so the drives' period starting there uses the new command.

The flange wrench ``f_ext`` (base axes) of the mechanics' inputs enters as J(q)^T f_ext, and
events that set an element of it (``mechanics.f_ext[k]``, on the PWM grid) change it at their
instant, before that period is integrated (as the master sets them before the units step).

What is not modelled: the switching inverter (``fidelity: switching``; the reference is the
averaged inverter or the ideal torque source), events that set anything but the mechanics'
``f_ext``, other non-zero inputs, and a gear efficiency below 1 (it makes the torque
discontinuous in the power-flow direction).

Parameters: :func:`config_from_scenario` reads the scenario YAML with
:func:`master.scenario.load_scenario`. Each unit's parameter names, array sizes and defaults
are those of the unit's variable table in :mod:`fmu_sources` (the FMU's start values; the
table is found by the FMU's file stem); the scenario's ``parameters:`` are set on top as the
master sets them (:func:`master.system.expand_values`). The ``_*_config`` functions below read
every parameter of the table into the physics it sets; a parameter none of them reads (the
unit's numerics aside: ``substeps``, ``solver``) is physics the reference does not model, and
an error names it. Where each parameter goes:

=====================  ===================================================================
unit (FMU)             parameters -> :class:`ReferenceConfig`
=====================  ===================================================================
controller             the model_ robot parameters (a scenario's robot_file among them) ->
                       the controller's model robot; mode, trajectory, sample_time,
                       encoder_bits, velocity_source,
                       friction_feedforward, model_armature, kp, kd, theta0, thetar,
                       T_motion, circle_*, ik_branch, tau_amplitude, tau_period; model_friction
                       and model_T_brk, model_w_brk, model_T_C, model_f_v -> its friction
drives                 fidelity (ideal, averaged), pole_pairs, R, L_d, L_q, psi, tau_peak,
                       v_dc, f_pwm, dead_time, bandwidth_hz, encoder_bits -> DriveParams
ideal_drives           k_t, tau_peak (the rest of DriveParams, e.g. the PWM grid the
                       reference steps on: drives.fmu's start values)
drivetrain(_elastic)   friction_model, T_brk, w_brk, T_C, f_v; n; eta (1 only);
                       elastic: J_m, k, d
mechanics              the robot parameters (a robot_file for them) -> the arm; armature;
                       q0, qd0
=====================  ===================================================================
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.integrate import Radau

from cosim.control import (FRICTION_FEEDFORWARD, MODES, ControllerModel, DifferenceVelocity,
                           Encoder, Gains, computed_torque, id_feedforward, pd_gravity)
from cosim.friction import MODELS
from cosim.pmsm import (DriveParams, DriveState, clarke, current_controller, current_reference,
                        dq_to_abc, encoder_angle, initial_state, park)
from cosim.robot import Friction, Robot, load_robot, pinocchio_model
from cosim.trajectory import Circle, CircleJointReference, eq22_torque, eq23_profile
from fmu_sources.controller import IK_BRANCHES, TRAJECTORIES, VELOCITY_SOURCES, ik_branch
from fmu_sources.mechanics.reference import robot_problem
from fmu_sources.robot_parameters import ROBOT_FILE, robot_file_values, robot_from_values
from master.scenario import Scenario, ScenarioError, load_scenario
from master.system import expand_values, scalar_names, value_type_problem

N = 6
REFERENCE_FIDELITIES = ("ideal", "averaged")
# unit roles by FMU file stem (also the name of the unit's variable table in fmu_sources)
_ROLES = {"controller": "controller", "drives": "drives", "ideal_drives": "drives",
          "drivetrain": "drivetrain", "drivetrain_elastic": "drivetrain",
          "mechanics": "mechanics"}
# parameters that set a unit's numerics only: no physics to model
_NUMERICS = {"drivetrain": {"substeps"}, "mechanics": {"solver", "substeps", "tolerance"}}


# --------------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------------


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
        self.values = {v.name: v.item(v.start) if v.type == "Enumeration" else v.start
                       for v in variables if v.causality == "parameter"}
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
        raise self._error(key, f"expected one of {', '.join(items)} (or 1..{len(items)}), got "
                               f"{value!r}")

    def _error(self, key: str, message: str) -> ValueError:
        if self.scenario is None:
            return ValueError(f"{self.unit}.{key}: {message}")
        return ScenarioError([self.scenario.problem(("units", self.unit, "parameters", key),
                                                    message)])

    def error(self, name: str, message: str) -> ValueError:
        """An error about parameter (or array) ``name``, at the scenario key that set it."""
        keys = [key for scalar, key in self.keys.items() if scalar.split("[")[0] == name]
        if keys:
            return self._error(keys[0], message)
        return ValueError(f"{self.unit}.{name}: {message} (the start value of {self.fmu})")

    def _names(self, name: str) -> list[str]:
        names = scalar_names(self.values, name)
        if not names:
            raise ValueError(f"{self.fmu}: its variable table has no parameter {name!r}, which "
                             "the reference reads (cosim/app/reference.py)")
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
        unread = [n for n in self.values if n not in self.read
                  and n.split("[")[0] not in numerics]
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
    robot = robot_from_values(lambda name: p.array(name) if f"{name}[1]" in p.values
                              else np.array([p.scalar(name)]), load_robot(), prefix, limits)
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
    model_friction = Friction(p.choice("model_friction", MODELS), p.array("model_T_brk"),
                              p.array("model_w_brk"), p.array("model_T_C"),
                              p.array("model_f_v"))
    config = ControllerConfig(
        robot=robot, mode=p.choice("mode", MODES),
        trajectory=p.choice("trajectory", TRAJECTORIES), sample_time=Ts,
        encoder_bits=p.scalar("encoder_bits"),
        velocity_source=p.choice("velocity_source", VELOCITY_SOURCES),
        friction_feedforward=p.choice("friction_feedforward", FRICTION_FEEDFORWARD),
        model_friction=model_friction, model_armature=p.scalar("model_armature"),
        kp=p.array("kp"), kd=p.array("kd"), theta0=p.array("theta0"), thetar=p.array("thetar"),
        T_motion=T_motion,
        circle=Circle(p.array("circle_center"), p.scalar("circle_radius"),
                      p.array("circle_zyz"), T_motion),
        ik_branch=ik_branch(branch),
        tau_amplitude=p.scalar("tau_amplitude"), tau_period=p.scalar("tau_period"))
    p.check_all_read()
    return config


def _drive_params(p: _UnitParameters) -> DriveParams:
    """The drives unit's (drives.fmu) motor and drive data."""
    try:
        return DriveParams(
            R=p.array("R"), L_d=p.array("L_d"), L_q=p.array("L_q"), psi=p.array("psi"),
            pole_pairs=p.array("pole_pairs"), tau_peak=p.array("tau_peak"),
            v_dc=p.scalar("v_dc"), f_pwm=p.scalar("f_pwm"), dead_time=p.scalar("dead_time"),
            current_bandwidth_hz=p.scalar("bandwidth_hz"), encoder_bits=p.scalar("encoder_bits"))
    except ValueError as exc:
        raise ValueError(f"{p.unit} ({p.fmu}): {exc}") from None


def _drives_config(p: _UnitParameters, ideal_unit: bool) -> tuple[DriveParams, str]:
    if ideal_unit:  # ideal_drives.fmu: k_t = 1.5 p psi and tau_peak are its only motor data
        params = _drive_params(_UnitParameters("drives", "drives", {}))
        params = replace(params, psi=p.array("k_t") / (1.5 * params.pole_pairs),
                         tau_peak=p.array("tau_peak"))
        fidelity = "ideal"
    else:
        fidelity = p.scalar("fidelity")
        if fidelity not in REFERENCE_FIDELITIES:
            raise p.error("fidelity", f"the reference models {' and '.join(REFERENCE_FIDELITIES)}"
                                      f" drives, not {fidelity!r}")
        params = _drive_params(p)
    p.check_all_read()
    return params, fidelity


def _drivetrain_config(p: _UnitParameters, elastic: bool) -> DrivetrainConfig:
    friction = Friction(p.choice("friction_model", MODELS), p.array("T_brk"), p.array("w_brk"),
                        p.array("T_C"), p.array("f_v"))
    not_rigid = np.full(N, np.nan)
    config = DrivetrainConfig(
        elastic=elastic, n=p.array("n"), eta=p.array("eta"), friction=friction,
        J_m=p.array("J_m") if elastic else not_rigid, k=p.array("k") if elastic else not_rigid,
        d=p.array("d") if elastic else not_rigid)
    if np.any(config.eta != 1.0):
        raise p.error("eta", f"the reference models ideal gears (eta = 1), got "
                             f"{config.eta.tolist()}")
    p.check_all_read(_NUMERICS["drivetrain"])
    return config


def _mechanics_config(p: _UnitParameters) -> MechanicsConfig:
    robot = _robot(p)  # the arm of the robot parameters, as the mechanics unit builds it
    config = MechanicsConfig(robot, p.scalar("armature"), p.array("q0"), p.array("qd0"))
    p.check_all_read(_NUMERICS["mechanics"])
    return config


def config_from_scenario(path: str | Path, overrides=(), stop_time: float | None = None
                         ) -> ReferenceConfig:
    """The reference's parameters for a scenario file (with ``--set``-style overrides)."""
    scenario = load_scenario(path, list(overrides))
    model = scenario.model
    roles: dict[str, tuple[str, str, dict]] = {}
    for name, unit in model.units.items():
        if unit.is_external:
            raise ValueError(f"{path}: unit {name} is external ({unit.external}): the "
                             "reference models the project's units only")
        stem = Path(unit.fmu).stem
        role = _ROLES.get(stem)
        if role is None:
            raise ValueError(f"{path}: unit {name} ({unit.fmu}): the reference models "
                             f"{', '.join(sorted(_ROLES))}")
        if role in roles:
            raise ValueError(f"{path}: two {role} units ({roles[role][0]}, {name})")
        roles[role] = (name, stem, unit)
        nonzero = [key for key, v in unit.inputs.items()
                   if np.any(np.asarray(v, dtype=float) != 0)
                   and not (role == "mechanics" and key.split("[")[0] == "f_ext")]
        if nonzero:
            raise ValueError(f"{path}: {name}.inputs.{nonzero[0]}: the reference models zero "
                             "inputs only (and the mechanics' f_ext)")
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
        raise ValueError(f"controller sample_time {controller.sample_time:g} s: expected a whole "
                         f"number of PWM periods (1/f_pwm = {1 / drives.f_pwm:g} s)")
    return ReferenceConfig(model.name, float(stop_time if stop_time is not None
                                             else model.stop_time),
                           controller, drives, fidelity, drivetrain, mechanics, events)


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
        index = [f"f_ext[{k + 1}]" for k in range(6)].index(var) \
            if unit == mechanics and var in [f"f_ext[{k + 1}]" for k in range(6)] else None
        if index is None:
            raise ValueError(f"{path}: events[{i}]: the reference models events that set "
                             f"{mechanics}.f_ext[1..6], not {event.set!r}")
        periods = event.time / T_pwm
        if abs(periods - round(periods)) > 1e-6:
            raise ValueError(f"{path}: events[{i}]: t = {event.time:g} s is not a PWM instant "
                             f"(a multiple of {T_pwm:g} s)")
        out.append((float(event.time), index, float(event.value)))
    return tuple(sorted(out, key=lambda e: e[0]))


# --------------------------------------------------------------------------------------------
# Discrete parts: the joint controller and the FOC sample
# --------------------------------------------------------------------------------------------


class DiscreteController:
    """The controller unit's sample, with the same :mod:`cosim.control` functions: encoder
    quantisation of q, backward-difference speed, reference, control law, ``tau_m_ref``."""

    def __init__(self, config: ControllerConfig, q0):
        self.c = config
        robot = config.robot
        self.n = robot.gear_ratio.copy()
        self.gains = Gains(config.kp, config.kd)
        self.model = ControllerModel(robot, armature=config.model_armature,
                                     friction_model=config.model_friction.model,
                                     friction=config.model_friction)
        self.encoder = Encoder(self.n, config.encoder_bits)
        self.velocity = DifferenceVelocity(self.encoder.joint_angle(q0), config.sample_time)
        if config.trajectory == "joint":
            self.reference = lambda t: eq23_profile(t, config.theta0, config.thetar,
                                                    config.T_motion)
        elif config.trajectory == "hold":
            zero = np.zeros(N)
            self.reference = lambda t: (config.theta0, zero, zero)
        else:
            self.reference = CircleJointReference(robot, config.circle,
                                                  q_seed=np.asarray(q0, float).copy(),
                                                  branch=config.ik_branch)
            self.reference(0.0)

    def sample(self, t: float, q, qd) -> np.ndarray:
        """tau_m_ref (6,) N*m from the joint angle q (rad) and speed qd (rad/s) at t."""
        c = self.c
        q_enc = self.encoder.joint_angle(q)
        qd_diff = self.velocity.update(q_enc)
        qd_used = np.asarray(qd, float).copy() if c.velocity_source == "measured" else qd_diff
        q_d, qd_d, qdd_d = self.reference(t)
        if c.mode == "open_loop_torque":
            tau = eq22_torque(t, c.tau_amplitude, c.tau_period)
        elif c.mode == "id_feedforward":
            tau = id_feedforward(self.model, q_d, qd_d, qdd_d,
                                 friction=c.friction_feedforward != "none")
        elif c.mode == "pd_gravity":
            tau = pd_gravity(self.model, self.gains, q_enc, qd_used, q_d, qd_d)
        else:
            speed = {"none": None, "measured": qd_used, "reference": qd_d}[
                c.friction_feedforward]
            tau = computed_torque(self.model, self.gains, q_enc, qd_used, q_d, qd_d, qdd_d,
                                  speed)
        return tau / self.n  # Eq. 34's diag(1/n)


def foc_sample(params: DriveParams, state: DriveState, i_dq, tau_m_ref, theta_m, omega_m
               ) -> DriveState:
    """The drives' sample at a PWM instant t_k (steps 1-2 of :func:`cosim.pmsm.drive_step`):
    phase currents from the true i_dq (6, 2) A at the true theta_m (6,) rad, the encoder
    reading, the FOC with omega_m (6,) rad/s as its speed. Returns the new discrete state; its
    ``v_ab_cmd`` is applied in the NEXT period, while ``state.v_ab_cmd`` is applied in this
    one. ``i_dq`` of the returned state is that of the input (the continuous state lives in
    the solver)."""
    omega_e = params.pole_pairs * omega_m
    theta_e = params.pole_pairs * theta_m
    i_abc_sample = dq_to_abc(i_dq, theta_e)
    theta_e_hat = params.pole_pairs * encoder_angle(params, theta_m)
    i_dq_meas = park(clarke(i_abc_sample), theta_e_hat)
    ctrl = current_controller(params, state.integrator, state.i_dq_model, i_dq_meas,
                              state.v_ab_cmd, current_reference(params, tau_m_ref),
                              theta_e_hat, omega_e)
    return DriveState(np.asarray(i_dq, float).copy(), ctrl.integrator, ctrl.v_ab_next,
                      ctrl.i_dq_model)


# --------------------------------------------------------------------------------------------
# The continuous plant between two events
# --------------------------------------------------------------------------------------------


class FrictionCurve:
    """Joint friction torque and slope of :mod:`cosim.friction` (Eqs. 24-26) with the
    per-joint constants formed once (the solver evaluates it some 10^5 times)."""

    def __init__(self, friction: Friction):
        self.model = friction.model
        w_coul = friction.w_brk / 10.0  # Eq. 26 (also the smoothing of Eq. 24's sign)
        self.inv_w_coul = 1.0 / w_coul
        self.T_C, self.f_v = friction.T_C, friction.f_v
        self.slope_coul = friction.T_C / w_coul
        w_st = friction.w_brk * np.sqrt(2.0)  # Eq. 26
        self.inv_w_st = 1.0 / w_st
        self.peak = np.sqrt(2.0 * np.e) * (friction.T_brk - friction.T_C)
        self.slope_st = self.peak / w_st

    def __call__(self, w) -> tuple[np.ndarray, np.ndarray]:
        """(tau_f, d tau_f / d w) at joint-side speed w (6,) rad/s."""
        if self.model == "none":
            return np.zeros(N), np.zeros(N)
        th = np.tanh(w * self.inv_w_coul)
        tau = self.T_C * th + self.f_v * w
        slope = self.slope_coul * (1.0 - th * th) + self.f_v
        if self.model == "stribeck":  # Eq. 25
            x = w * self.inv_w_st
            x2 = x * x
            bump = np.exp(-x2)
            tau = tau + self.peak * bump * x
            slope = slope + self.slope_st * bump * (1.0 - 2.0 * x2)
        return tau, slope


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
        self.armature = np.asarray(self.model.armature, float).copy() if mech.armature \
            else np.zeros(N)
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
        out = {"e_kin": e_total - e_arm, "e_pot": float(pin.computePotentialEnergy(
            self.model, self.data, q)), "e_rotor": e_arm, "e_spring": 0.0}
        if self.elastic:
            th, om = y[s["theta_m"]], y[s["omega_m"]]
            out["e_rotor"] = e_arm + 0.5 * float(self.J_m @ (om * om))
            out["e_spring"] = 0.5 * float(self.k @ (th / self.n - q) ** 2)
        i_dq = self.currents(y)
        out["e_magnetic"] = 0.75 * float(self.L_d @ i_dq[:, 0] ** 2 + self.L_q @ i_dq[:, 1] ** 2) \
            if self.electrical else 0.0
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
            dy[s["i_q"]] = v_q * self.inv_Lq - self.R_Lq * i_q - w_e * (self.Ld_Lq * i_d
                                                                        + self.psi * self.inv_Lq)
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
        J = pin.computeFrameJacobian(self.model, self.data, q, self.flange,
                                     pin.LOCAL_WORLD_ALIGNED)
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
                J[IQ, s[speed_key]] = np.diag(-ratio * (self.Ld_Lq * i_d
                                                        + self.psi * self.inv_Lq))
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


# --------------------------------------------------------------------------------------------
# The simulation
# --------------------------------------------------------------------------------------------


@dataclass
class ReferenceResult:
    """Samples at every ``record_every``-th PWM instant (default: the controller samples).

    t (N,) s; q, qd, tau_m_ref, theta_m, omega_m (N, 6); i_dq (N, 6, 2) A; energies: name ->
    (N,) J (see :meth:`Plant.energies`); stats: solver counts and wall time.
    """

    name: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau_m_ref: np.ndarray
    theta_m: np.ndarray
    omega_m: np.ndarray
    i_dq: np.ndarray
    energies: dict[str, np.ndarray]
    stats: dict = field(default_factory=dict)

    def energy_residual(self) -> np.ndarray:
        """(N,) J: DC-bus energy and the flange wrench's work minus every sink and store (0 up
        to the solver's error): e_dc + e_ext - [change of kinetic + potential + rotor + spring
        + magnetic energy + copper + friction + damper loss]."""
        e = self.energies
        stored = sum(e[k] - e[k][0] for k in ("e_kin", "e_pot", "e_rotor", "e_spring",
                                              "e_magnetic"))
        return (e["e_dc"] + e["e_ext"] - stored - e["e_copper"] - e["e_friction"]
                - e["e_damper"])


def _integrate(plant: Plant, t0: float, t1: float, y: np.ndarray, rtol: float, atol,
               first_step: float | None) -> tuple[np.ndarray, float, int]:
    """Radau IIA from t0 to t1; returns (y(t1), a step size to start the next interval with,
    the number of steps)."""
    if first_step is not None:
        first_step = min(first_step, t1 - t0)
    solver = Radau(plant.rhs, t0, y, t1, first_step=first_step, rtol=rtol, atol=atol,
                   jac=plant.jac)
    steps, proposal = 0, first_step
    while solver.status == "running":
        message = solver.step()
        if solver.status == "failed":
            raise RuntimeError(f"reference: Radau failed at t = {solver.t:.9g} s: {message}")
        steps += 1
        if solver.status == "running":
            proposal = solver.h_abs
    return solver.y, min(proposal or (t1 - t0), t1 - t0), steps


def simulate(config: ReferenceConfig, stop_time: float | None = None, rtol: float = 1e-10,
             kinematic: bool = False, record_every: int | None = None,
             held_speed: bool = False) -> ReferenceResult:
    """Run the monolithic reference from 0 to ``stop_time`` (default: the scenario's).

    Events at every PWM instant j T (T = 1/f_pwm): first, when j T is a controller sample,
    the controller samples q and holds tau_m_ref; then the drives' FOC samples (averaged
    drives; ideal drives apply clip(tau_m_ref, +-tau_peak) at once); then Radau integrates
    the period with the inverter voltage (or torque) held. ``record_every`` PWM periods a
    sample is recorded (default: one per controller sample), the first at t = 0.

    ``held_speed=True`` makes the motor model take the drives unit's approximation: in each
    PWM period the speed of the period's start and an angle advancing linearly from there
    (:func:`cosim.pmsm.drive_step` integrates exactly under that assumption). The default,
    False, is the physics: the true continuous rotor angle and speed. The difference between
    the two is an error of the drives unit at its PWM period that no communication step
    removes; the co-simulation's coupling error alone is measured against ``held_speed``.
    """
    stop = float(config.stop_time if stop_time is None else stop_time)
    if not stop > 0:
        raise ValueError(f"stop_time: expected > 0 s, got {stop}")
    if not 0 < rtol < 1e-3:
        raise ValueError(f"rtol: expected in (0, 1e-3), got {rtol}")
    params = config.drives
    T = params.T_pwm
    per_sample = round(config.controller.sample_time / T)
    record_every = per_sample if record_every is None else int(record_every)
    if record_every < 1:
        raise ValueError(f"record_every: expected >= 1 PWM period, got {record_every}")
    n_periods = round(stop / T)
    if abs(n_periods * T - stop) > 1e-9 * stop:
        raise ValueError(f"stop_time {stop:g} s: expected a whole number of PWM periods "
                         f"({T:g} s)")
    plant = Plant(config, kinematic=kinematic)
    mech = config.mechanics
    controller = DiscreteController(config.controller, mech.q0)
    tau_m_ref = controller.sample(0.0, mech.q0, mech.qd0)
    # the elastic drivetrain starts in balance with the drives' initial torque: 0 for the
    # averaged drives (at rest), the limited command for the ideal ones
    tau_m0 = np.clip(tau_m_ref, -params.tau_peak, params.tau_peak) \
        if config.fidelity == "ideal" else np.zeros(N)
    y = plant.initial_state(tau_m0)
    drive = initial_state(params)
    atol = plant.atol()
    rows: list[tuple] = []
    s = plant.slices

    def record(t, y, tau_ref):
        theta_m, omega_m = plant.rotor(y)
        rows.append((t, y[s["q"]].copy(), y[s["qd"]].copy(), tau_ref.copy(), theta_m, omega_m,
                     plant.currents(y), plant.energies(y)))

    wall = time.perf_counter()
    first_step, total_steps = None, 0
    events = {}
    for t_event, index, value in config.wrench_events:
        events.setdefault(round(t_event / T), []).append((index, value))
    for j in range(n_periods):
        t = j * T
        for index, value in events.get(j, ()):
            plant.f_ext[index] = value
            first_step = None  # a jump in the forcing: let Radau pick its step anew
        if j and j % per_sample == 0:
            tau_m_ref = controller.sample(t, y[s["q"]], y[s["qd"]])
        if config.fidelity == "averaged":
            theta_m, omega_m = plant.rotor(y)
            plant.v_ab = drive.v_ab_cmd  # computed at the previous sample: the one-period delay
            drive = foc_sample(params, drive, plant.currents(y), tau_m_ref, theta_m, omega_m)
        else:
            plant.tau_m_in = np.clip(tau_m_ref, -params.tau_peak, params.tau_peak)
        if held_speed:
            plant.hold_speed(t, y)
        if j % record_every == 0:
            record(t, y, tau_m_ref)
        y, first_step, steps = _integrate(plant, t, (j + 1) * T, y, rtol, atol, first_step)
        total_steps += steps
    record(n_periods * T, y, tau_m_ref)
    wall = time.perf_counter() - wall
    t, q, qd, tau_ref, theta_m, omega_m, i_dq, energies = zip(*rows)
    return ReferenceResult(
        config.name, np.array(t), np.array(q), np.array(qd), np.array(tau_ref),
        np.array(theta_m), np.array(omega_m), np.array(i_dq),
        {k: np.array([e[k] for e in energies]) for k in energies[0]},
        {"wall_s": wall, "rhs_calls": plant.n_rhs, "jacobians": plant.n_jac,
         "steps": total_steps, "periods": n_periods, "rtol": rtol, "held_speed": held_speed})
