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

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import Radau

from cosim.app.reference_config import N, ReferenceConfig
from cosim.app.reference_discrete import DiscreteController, foc_sample
from cosim.app.reference_plant import Plant
from cosim.pmsm import initial_state

# the reference's API, from the modules of its parts
from cosim.app.reference_config import config_from_scenario

__all__ = [
    "DiscreteController",
    "Plant",
    "ReferenceConfig",
    "ReferenceResult",
    "config_from_scenario",
    "simulate",
]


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
        stored = sum(
            e[k] - e[k][0] for k in ("e_kin", "e_pot", "e_rotor", "e_spring", "e_magnetic")
        )
        return e["e_dc"] + e["e_ext"] - stored - e["e_copper"] - e["e_friction"] - e["e_damper"]


def _integrate(
    plant: Plant, t0: float, t1: float, y: np.ndarray, rtol: float, atol, first_step: float | None
) -> tuple[np.ndarray, float, int]:
    """Radau IIA from t0 to t1; returns (y(t1), a step size to start the next interval with,
    the number of steps)."""
    if first_step is not None:
        first_step = min(first_step, t1 - t0)
    solver = Radau(plant.rhs, t0, y, t1, first_step=first_step, rtol=rtol, atol=atol, jac=plant.jac)
    steps, proposal = 0, first_step
    while solver.status == "running":
        message = solver.step()
        if solver.status == "failed":
            raise RuntimeError(f"reference: Radau failed at t = {solver.t:.9g} s: {message}")
        steps += 1
        if solver.status == "running":
            proposal = solver.h_abs
    return solver.y, min(proposal or (t1 - t0), t1 - t0), steps


def simulate(
    config: ReferenceConfig,
    stop_time: float | None = None,
    rtol: float = 1e-10,
    kinematic: bool = False,
    record_every: int | None = None,
    held_speed: bool = False,
) -> ReferenceResult:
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
        raise ValueError(f"stop_time {stop:g} s: expected a whole number of PWM periods ({T:g} s)")
    plant = Plant(config, kinematic=kinematic)
    mech = config.mechanics
    controller = DiscreteController(config.controller, mech.q0)
    tau_m_ref = controller.sample(0.0, mech.q0, mech.qd0)
    # the elastic drivetrain starts in balance with the drives' initial torque: 0 for the
    # averaged drives (at rest), the limited command for the ideal ones
    tau_m0 = (
        np.clip(tau_m_ref, -params.tau_peak, params.tau_peak)
        if config.fidelity == "ideal"
        else np.zeros(N)
    )
    y = plant.initial_state(tau_m0)
    drive = initial_state(params)
    atol = plant.atol()
    rows: list[tuple] = []
    s = plant.slices

    def record(t, y, tau_ref):
        theta_m, omega_m = plant.rotor(y)
        rows.append(
            (
                t,
                y[s["q"]].copy(),
                y[s["qd"]].copy(),
                tau_ref.copy(),
                theta_m,
                omega_m,
                plant.currents(y),
                plant.energies(y),
            )
        )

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
        config.name,
        np.array(t),
        np.array(q),
        np.array(qd),
        np.array(tau_ref),
        np.array(theta_m),
        np.array(omega_m),
        np.array(i_dq),
        {k: np.array([e[k] for e in energies]) for k in energies[0]},
        {
            "wall_s": wall,
            "rhs_calls": plant.n_rhs,
            "jacobians": plant.n_jac,
            "steps": total_steps,
            "periods": n_periods,
            "rtol": rtol,
            "held_speed": held_speed,
        },
    )
