"""The monolithic reference (cosim.app.reference) and the co-simulation measured against it.

Its configuration: every shipped scenario it can model gets one, holding what the scenario's
built FMUs run with (the master's parameter values over the FMUs' start values); a unit
parameter it has no model of is an error that names it.

Reference self-checks: its right-hand side agrees with the library models it writes out
(cosim.pmsm, cosim.friction, cosim.drivetrain, Pinocchio), its Jacobian with finite
differences, its mechanics conserves energy with no motor torque and no friction, its PMSM
with a locked (or constant-speed) rotor matches cosim.pmsm.drive_step's averaged mode, and
its own energy quadratures close the balance.

Co-simulation against it on a short horizon (the full 2.5 s run is ``cosim verify``): the
error bound at default rates, the coupling error shrinking at least 5x for 10x smaller
steps, the energy balance of paper_ctc_twin from the recorded signals within 1 %.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from cosim.drivetrain import ElasticGear, elastic_joint_torque
from cosim.friction import friction_torque
from cosim.pmsm import air_gap_torque, drive_step, initial_state, motor_dq_derivative, park
from cosim.app import reference_config
from cosim.app.reference import DiscreteController, Plant, config_from_scenario, simulate
from cosim.app.verify import (
    ENERGY_BOUND,
    ERROR_BOUND_RAD,
    MIN_SHRINK,
    energy_balance,
    joint_error,
    reference_energy,
    run_cosim,
)
from cosim.app.locations import SCENARIO_DIR
from master.scenario import load_scenario
from master.system import expand_name, require_system

ROOT = Path(__file__).resolve().parents[1]
RIGID = SCENARIO_DIR / "paper_ctc_twin.yaml"
ELASTIC = SCENARIO_DIR / "twin_ctc_elastic.yaml"
HORIZON = 0.2  # s
# The elastic twin's coupling error is below the floors the step factor cannot touch until the
# joints move fast (on 0.2 s it is < 1e-6 rad: the drives' PWM-period torque hold, their held
# speed, encoder counts); by 0.5 s joints 1-3 turn at 0.3-0.8 rad/s and it stands out.
ELASTIC_HORIZON = 0.5  # s
RNG = np.random.default_rng(20240614)


def _random_state(plant: Plant) -> np.ndarray:
    y = np.zeros(plant.size)
    s = plant.slices
    y[s["q"]] = RNG.uniform(-1.0, 1.0, 6)
    y[s["qd"]] = RNG.uniform(-0.05, 0.05, 6)  # inside the friction's steep part
    if plant.electrical:
        y[s["i_d"]], y[s["i_q"]] = RNG.uniform(-2, 2, 6), RNG.uniform(-5, 5, 6)
    if plant.elastic:
        y[s["theta_m"]] = plant.n * (y[s["q"]] + RNG.uniform(-1e-3, 1e-3, 6))
        y[s["omega_m"]] = plant.n * (y[s["qd"]] + RNG.uniform(-0.02, 0.02, 6))
    return y


# ---- reference self-checks --------------------------------------------------------------------


def test_the_continuous_variant_turns_every_encoder_off(tmp_path):
    """cosim verify's variant for the convergence check: the reference and the co-simulation
    both run it with the controller's angles unquantised, and a scenario whose controller
    does not quantise has none."""
    from cosim.app.verify import without_quantisation

    circle = SCENARIO_DIR / "twin_circle.yaml"
    assert config_from_scenario(circle).controller.encoder_bits > 0
    variant = without_quantisation(circle, tmp_path / "continuous.yaml")
    config = config_from_scenario(variant)
    assert config.controller.encoder_bits == 0
    assert without_quantisation(variant, tmp_path / "again.yaml") is None


def test_scenario_parameters_reach_the_reference():
    from cosim.robot import load_robot

    robot = load_robot()
    config = config_from_scenario(
        RIGID,
        [
            "drives.R[2]=0.7",
            "drivetrain.T_C=[1, 2, 3, 4, 5, 6]",
            "controller.kp=50",
            "mechanics.q0=0.1",
        ],
    )
    assert config.drives.R[1] == 0.7 and config.drives.R[0] == robot.motors.R[0]
    assert config.drivetrain.friction.T_C.tolist() == [1, 2, 3, 4, 5, 6]
    assert config.drivetrain.friction.model == "stribeck"  # the scenario's choice
    assert np.all(config.controller.kp == 50) and np.all(config.mechanics.q0 == 0.1)
    assert config.mechanics.armature and not config.drivetrain.elastic
    assert config_from_scenario(ELASTIC).drivetrain.elastic
    with pytest.raises(ValueError, match="no variable 'bogus' in mechanics.fmu"):
        config_from_scenario(RIGID, ["mechanics.bogus=1"])
    with pytest.raises(ValueError, match="fidelity: the reference models ideal and averaged"):
        config_from_scenario(RIGID, ["drives.fidelity=switching"])
    with pytest.raises(ValueError, match="drivetrain.parameters.T_C: T_C has 6 elements"):
        config_from_scenario(RIGID, ["drivetrain.T_C=[1, 2]"])


# what a unit's parameter sets in the reference's configuration (the elastic gear's J_m, k, d
# where the unit has them); the controller's model friction as its discrete controller uses it
def _model_friction(config):
    return DiscreteController(config.controller, config.mechanics.q0).model.friction


READS = {
    "controller": {
        "sample_time": lambda c: c.controller.sample_time,
        "encoder_bits": lambda c: c.controller.encoder_bits,
        "kp": lambda c: c.controller.kp,
        "kd": lambda c: c.controller.kd,
        "theta0": lambda c: c.controller.theta0,
        "thetar": lambda c: c.controller.thetar,
        "T_motion": lambda c: c.controller.T_motion,
        "circle_radius": lambda c: c.controller.circle.radius,
        "tau_amplitude": lambda c: c.controller.tau_amplitude,
        "model_T_C": lambda c: _model_friction(c).T_C,
        "model_T_brk": lambda c: _model_friction(c).T_brk,
        "model_w_brk": lambda c: _model_friction(c).w_brk,
        "model_f_v": lambda c: _model_friction(c).f_v,
    },
    "drives": {
        name: (lambda c, name=name: getattr(c.drives, name))
        for name in (
            "R",
            "L_d",
            "L_q",
            "psi",
            "pole_pairs",
            "tau_peak",
            "v_dc",
            "f_pwm",
            "dead_time",
            "encoder_bits",
        )
    },
    "drivetrain": {
        "n": lambda c: c.drivetrain.n,
        "J_m": lambda c: c.drivetrain.J_m,
        "k": lambda c: c.drivetrain.k,
        "d": lambda c: c.drivetrain.d,
        **{
            name: (lambda c, name=name: getattr(c.drivetrain.friction, name))
            for name in ("T_C", "T_brk", "w_brk", "f_v")
        },
    },
    "mechanics": {"q0": lambda c: c.mechanics.q0, "qd0": lambda c: c.mechanics.qd0},
}
SHIPPED = sorted(SCENARIO_DIR.glob("*.yaml"))


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_every_shipped_scenario_has_a_reference_configuration(path, fmu_dir):
    """Each shipped scenario the reference can model (no switching inverter, one arm) gets a
    configuration, and it holds what the scenario's FMUs run with: the master's parameter
    values on top of the built FMU's start values (its modelDescription.xml), and the events
    that set the flange wrench."""
    scenario = load_scenario(path)
    fidelities = [unit.parameters.get("fidelity") for unit in scenario.model.units.values()]
    if "switching" in fidelities:
        with pytest.raises(ValueError, match="not 'switching'"):
            config_from_scenario(path)
        return
    fmus = [unit.fmu for unit in scenario.model.units.values()]
    trajectories = [unit.parameters.get("trajectory") for unit in scenario.model.units.values()]
    refused = (
        "two controller units"
        if len(set(fmus)) < len(fmus)  # several arms
        else "does not model the fourier excitation"
        if "fourier" in trajectories
        else "the reference models controller"
        if "playback.fmu" in fmus
        else None
    )
    if refused:  # what the one-arm, controller-driven reference cannot model, by name
        with pytest.raises(ValueError, match=refused):
            config_from_scenario(path)
        return
    config = config_from_scenario(path)
    system = require_system(scenario, [fmu_dir])
    wrench = [
        (round(t_ns * 1e-3), int(var[len("f_ext[") : -1]) - 1, float(value))
        for t_ns, unit, var, value in system.events
    ]  # times in microseconds
    assert all(unit == "mechanics" for _, unit, _, _ in system.events)
    assert [(round(t * 1e6), i, v) for t, i, v in config.wrench_events] == wrench
    checked = 0
    for unit, desc in system.descriptions.items():
        for name, read in READS[unit].items():
            scalars = expand_name(desc, name)
            if not scalars:
                continue  # not a parameter of this unit (the rigid gear's k, say)
            runs_with = [
                float(system.parameters[unit].get(s, desc.variables[s].start)) for s in scalars
            ]
            np.testing.assert_array_equal(
                np.atleast_1d(read(config)), runs_with, err_msg=f"{path.stem}: {unit}.{name}"
            )
            checked += 1
    assert checked >= 30


def test_an_event_other_than_the_flange_wrench_is_refused(tmp_path):
    text = (
        (SCENARIO_DIR / "twin_push.yaml")
        .read_text()
        .replace('set: "mechanics.f_ext[1]", value: 50.0', 'set: "drivetrain.T_C[1]", value: 5.0')
    )
    path = tmp_path / "push_friction.yaml"
    path.write_text(text)
    with pytest.raises(
        ValueError,
        match=r"events\[0\]: the reference models events that set "
        r"mechanics.f_ext\[1..6\], not 'drivetrain.T_C\[1\]'",
    ):
        config_from_scenario(path)


def test_a_table_parameter_the_reference_does_not_model_is_named(monkeypatch):
    """A unit that gains a parameter (new physics) the reference has no model of: an error
    naming it, whether the scenario sets it or not."""
    from fmu_sources.variables import Table, Var

    tables = dict(reference_config._tables())
    backlash = Var("backlash", "parameter", "fixed", start=0.0, unit="rad")
    tables["drivetrain"] = Table(tables["drivetrain"].variables + (backlash,))
    monkeypatch.setattr(reference_config, "_tables", lambda: tables)
    with pytest.raises(
        ValueError,
        match=r"does not model parameter\(s\) backlash of "
        r"drivetrain.fmu \(its start values\)",
    ):
        config_from_scenario(RIGID)
    with pytest.raises(
        ValueError,
        match=r"paper_ctc_twin.yaml.*drivetrain.parameters.backlash:"
        r" the reference does not model parameter\(s\) "
        "backlash",
    ):
        config_from_scenario(RIGID, ["drivetrain.backlash=0.001"])


@pytest.mark.parametrize("path", [RIGID, ELASTIC], ids=["rigid", "elastic"])
def test_rhs_agrees_with_the_library_models(path):
    config = config_from_scenario(path)
    plant = Plant(config)
    plant.v_ab = RNG.uniform(-50, 50, (6, 2))
    y = _random_state(plant)
    s = plant.slices
    dy = plant.rhs(0.0, y)
    q, qd = y[s["q"]], y[s["qd"]]
    params, gear = config.drives, config.drivetrain
    theta_m, omega_m = (
        (y[s["theta_m"]], y[s["omega_m"]]) if plant.elastic else (gear.n * q, gear.n * qd)
    )
    i_dq = np.stack([y[s["i_d"]], y[s["i_q"]]], axis=-1)
    theta_e, omega_e = params.pole_pairs * theta_m, params.pole_pairs * omega_m
    di = motor_dq_derivative(params, i_dq, park(plant.v_ab, theta_e), omega_e)
    np.testing.assert_allclose(dy[s["i_d"]], di[:, 0], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(dy[s["i_q"]], di[:, 1], rtol=1e-12, atol=1e-9)
    tau_m = air_gap_torque(params, i_dq[:, 0], i_dq[:, 1])
    if plant.elastic:
        g = ElasticGear(
            gear.n, gear.eta, gear.J_m, gear.k, gear.d, gear.friction, gear.friction.model
        )
        accel = g.rotor_accel(tau_m, theta_m, omega_m, q, qd)[0]
        np.testing.assert_allclose(dy[s["omega_m"]], accel, rtol=1e-10, atol=1e-8)
        tau_j = elastic_joint_torque(gear.k, gear.d, gear.n, theta_m, omega_m, q, qd)
    else:
        tau_j = gear.n * tau_m - friction_torque(gear.friction, qd)[0]
    qdd = pin.aba(plant.model, plant.data, q, qd, tau_j)
    np.testing.assert_allclose(dy[s["qd"]], qdd, rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize("path", [RIGID, ELASTIC], ids=["rigid", "elastic"])
def test_jacobian_matches_finite_differences(path):
    plant = Plant(config_from_scenario(path))
    plant.v_ab = RNG.uniform(-50, 50, (6, 2))
    y = _random_state(plant)
    J = plant.jac(0.0, y)
    states = slice(0, plant.slices["energy"].start)  # the quadratures' rows are left 0
    fd = np.empty_like(J)
    for j in range(plant.size):
        h = 1e-6 * max(1.0, abs(y[j]))
        e = np.zeros(plant.size)
        e[j] = h
        fd[:, j] = (plant.rhs(0.0, y + e) - plant.rhs(0.0, y - e)) / (2 * h)
    scale = np.abs(fd[states]).max(axis=0) + 1e-9
    assert np.max(np.abs(J[states] - fd[states]) / scale) < 1e-5


@pytest.mark.parametrize(
    "path, extra",
    [(RIGID, []), (ELASTIC, ["drivetrain.d=0"])],
    ids=["rigid with armature", "elastic undamped"],
)
def test_mechanics_conserves_energy_without_torque_and_friction(path, extra):
    overrides = [
        "drives.fidelity=ideal",
        "controller.mode=open_loop_torque",
        "controller.tau_amplitude=0",
        "drivetrain.friction_model=none",
        "mechanics.q0=[0.3, -0.6, 0.5, 0.4, -0.8, 0.2]",
        "mechanics.qd0=[0.8, -0.5, 1.0, 2.0, -1.5, 3.0]",
        *extra,
    ]
    result = simulate(config_from_scenario(path, overrides, stop_time=0.05))
    e = result.energies
    total = e["e_kin"] + e["e_pot"] + e["e_rotor"] + e["e_spring"]
    assert np.all(e["e_dc"] == 0.0) and np.all(e["e_friction"] == 0.0)
    swing = e["e_kin"].max() - e["e_kin"].min()
    assert swing > 0.1  # energy moves between its forms
    assert np.abs(total - total[0]).max() < 1e-9 * swing


@pytest.mark.parametrize("qd0", [0.0, 0.4], ids=["locked", "constant speed"])
def test_pmsm_with_a_prescribed_rotor_matches_drive_step(qd0):
    """Locked (or constant-speed) joints: the reference's Radau integration of the PMSM with
    the drives' discrete FOC against cosim.pmsm.drive_step's exact per-period integration."""
    q0 = np.array([0.3, -0.2, 0.5, 1.0, -0.7, 0.4])
    overrides = [
        "controller.mode=open_loop_torque",
        "controller.tau_amplitude=150",
        "controller.tau_period=0.004",
        f"mechanics.q0={q0.tolist()}",
        f"mechanics.qd0={[qd0] * 6}",
    ]
    config = config_from_scenario(RIGID, overrides, stop_time=0.006)
    ref = simulate(config, kinematic=True, record_every=1)
    params, n = config.drives, config.drivetrain.n
    state = initial_state(params)
    currents = [state.i_dq]
    for k in range(len(ref.t) - 1):
        state, _ = drive_step(
            params, state, ref.tau_m_ref[k], n * (q0 + qd0 * ref.t[k]), n * qd0, "averaged"
        )
        currents.append(state.i_dq)
    currents = np.array(currents)
    assert np.abs(currents).max() > 1.0  # the loops drive real currents
    assert np.abs(ref.i_dq - currents).max() < 1e-9 * np.abs(currents).max()


# ---- co-simulation against the reference ----------------------------------------------------


@pytest.fixture(scope="module")
def rigid(fmu_dir, tmp_path_factory):
    work = tmp_path_factory.mktemp("rigid")
    config = config_from_scenario(RIGID, stop_time=HORIZON)
    runs = {f: run_cosim(RIGID, f, HORIZON, work, [fmu_dir]) for f in (1, 10)}
    return config, simulate(config), simulate(config, held_speed=True), runs


@pytest.fixture(scope="module")
def elastic(fmu_dir, tmp_path_factory):
    work = tmp_path_factory.mktemp("elastic")
    config = config_from_scenario(ELASTIC, stop_time=ELASTIC_HORIZON)
    runs = {f: run_cosim(ELASTIC, f, ELASTIC_HORIZON, work, [fmu_dir]) for f in (1, 10)}
    return config, simulate(config), runs


# Measured errors at the default rates over these horizons: rigid 1.31e-6 rad, elastic 8.15e-6
# rad (the drives' floor, docs/verification.md). The tests hold them to 4x that, so a change
# of the coupling that stays under the product's 1e-3 rad bound (a reversed unit order gives
# 5.5e-4) still fails.
RIGID_MEASURED, ELASTIC_MEASURED = 1.31e-6, 8.15e-6


def test_rigid_error_at_default_rates_within_bound(rigid):
    _, ref, _, runs = rigid
    error = joint_error(ref, runs[1].t, runs[1].q).max()
    assert error <= ERROR_BOUND_RAD and error <= 4 * RIGID_MEASURED


def test_rigid_coupling_error_shrinks_with_10x_smaller_steps(rigid):
    """Against the reference with the drives' own held speed per PWM period: what remains is
    the coupling error, and it must shrink (the step is 1 ms -> 0.1 ms for every unit)."""
    _, _, held, runs = rigid
    assert runs[10].steps == {
        "controller": 1e-4,
        "drives": 1e-4,
        "drivetrain": 1e-4,
        "mechanics": 1e-4,
    }
    coarse = joint_error(held, runs[1].t, runs[1].q).max()
    fine = joint_error(held, runs[10].t, runs[10].q).max()
    assert coarse / fine >= MIN_SHRINK


def test_rigid_energy_balance_within_one_percent(rigid):
    config, ref, _, runs = rigid
    balance = energy_balance(runs[1].mcap, config)
    assert balance["terms"]["e_dc"] > 1.0
    assert abs(balance["relative"]) <= ENERGY_BOUND
    assert abs(reference_energy(ref)["relative"]) < 1e-8  # the reference's own quadratures


def test_elastic_error_at_default_rates_within_bound(elastic):
    """On this horizon (the full 2.5 s run, with the wrist's breakaway, is ``cosim verify``)."""
    _, ref, runs = elastic
    error = joint_error(ref, runs[1].t, runs[1].q).max()
    assert error <= ERROR_BOUND_RAD and error <= 4 * ELASTIC_MEASURED


def test_elastic_error_shrinks_with_10x_smaller_steps(elastic):
    _, ref, runs = elastic
    assert runs[10].notes  # the drives cannot go below one PWM period
    assert runs[10].steps["drives"] == pytest.approx(1e-4)
    assert runs[10].steps["mechanics"] == pytest.approx(1e-5)
    coarse = joint_error(ref, runs[1].t, runs[1].q).max()
    fine = joint_error(ref, runs[10].t, runs[10].q).max()
    assert coarse / fine >= MIN_SHRINK
