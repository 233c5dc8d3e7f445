"""The C drives FMU (fmu_sources/drives) through fmpy: against the numpy reference
cosim.pmsm.drive_step (an independent implementation of the same physics), energy conservation,
the ideal torque source, the FMI contract (validation, error paths, call sequence) and instances
side by side in one process.

All six axes run at once with their own motor data; two of them are made salient
(L_q = 1.4 L_d) so the general transition matrices are exercised too."""

from __future__ import annotations

import math
import shutil
from dataclasses import replace

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.validation import validate_fmu

from cosim import pmsm
from cosim.robot import load_robot
from fmu_helpers import (
    DRIVE_ENERGY_OUTPUTS,
    DRIVE_OUTPUTS,
    Driven,
    assert_same_records,
    expect_error,
    expect_step_rules,
)
from fmu_sources.build import build_fmu
from fmu_sources.drives import unit_spec

N = 6
T = 1.0 / load_robot().drive.f_pwm  # the PWM period, 1e-4 s
SALIENT = (1, 4)  # axes (0-based) given L_q = 1.4 L_d


@pytest.fixture(scope="module")
def fmu_file(tmp_path_factory):
    return build_fmu(unit_spec(), tmp_path_factory.mktemp("drives_fmu"))


@pytest.fixture(scope="module")
def unzipped(fmu_file, tmp_path_factory):
    """(model description, directory) of the extracted FMU, shared by the tests."""
    directory = tmp_path_factory.mktemp("drives_unzipped")
    extract(str(fmu_file), str(directory))
    return read_model_description(str(fmu_file)), str(directory)


def salient_params() -> pmsm.DriveParams:
    params = pmsm.DriveParams.from_robot(load_robot())
    L_q = params.L_q.copy()
    L_q[list(SALIENT)] *= 1.4
    return replace(params, L_q=L_q)


class Drives(Driven):
    """One instance of the drives FMU on the shared unzipped copy, the fidelity, ``reals`` and
    ``integers`` set in Initialization Mode; ``messages`` holds every logged line (the FMU logs
    errors even with logging off)."""

    def __init__(
        self, unzipped, name="drives", fidelity="averaged", reals=None, integers=None, init=True
    ):
        super().__init__(
            None,
            name,
            inputs={"fidelity": fidelity, **(reals or {}), **(integers or {})},
            init=init,
            unzipped=unzipped,
        )

    def set_inputs(self, tau_m_ref, theta_m, omega_m) -> None:
        self.fmu.setReal(
            self.refs("tau_m_ref") + self.refs("theta_m") + self.refs("omega_m"),
            [*map(float, tau_m_ref), *map(float, theta_m), *map(float, omega_m)],
        )

    def outputs(self) -> dict[str, np.ndarray]:
        return {name: self.get(name) for name in DRIVE_OUTPUTS + DRIVE_ENERGY_OUTPUTS}


def fmu_reals(params: pmsm.DriveParams) -> dict:
    """The FMU's parameters from ``params`` (the same names but the bandwidth's)."""
    same = ("R", "L_d", "L_q", "psi", "pole_pairs", "tau_peak", "v_dc", "f_pwm", "dead_time")
    reals = {name: getattr(params, name) for name in same}
    return reals | {"bandwidth_hz": params.current_bandwidth_hz}


def scenario(params, n_steps: int, periods_per_step: int = 10):
    """Inputs held per communication step: a torque step (0, then 60 % of peak, then -150 %:
    into the current limit), a speed ramp to per-axis speeds of both signs, axis 1 up to 85 %
    of its no-load speed (so the voltage limit and the anti-windup act), and the shaft angle
    integrating the speed. Returns per step (tau_m_ref, theta_m, omega_m), each (n_steps, 6)."""
    h = periods_per_step * params.T_pwm
    s = np.arange(n_steps)[:, None]
    sign = np.array([1.0, -1.0, 1.0, -1.0, 1.0, 1.0])
    level = np.where(s < 2, 0.0, np.where(s < 12, 0.6, -1.5))
    tau = level * sign * params.tau_peak
    no_load = params.v_max / (params.pole_pairs * params.psi)
    final = np.array([0.85, -0.3, 0.5, 0.2, -0.1, 0.05]) * no_load
    omega = final * np.minimum(1.0, s / 15.0)
    theta = np.linspace(0.2, 5.0, N) + np.concatenate(
        [np.zeros((1, N)), np.cumsum(omega * h, axis=0)[:-1]]
    )
    return tau, theta, omega


# --------------------------------------------------------------------------------------------
# The FMI contract
# --------------------------------------------------------------------------------------------


def test_fmu_is_valid(fmu_file):
    assert validate_fmu(str(fmu_file)) == []
    md = read_model_description(str(fmu_file))
    assert md.coSimulation.canGetAndSetFMUstate
    assert float(md.defaultExperiment.stepSize) == 1e-3


# --------------------------------------------------------------------------------------------
# Against the reference, period by period and per 1 ms step
# --------------------------------------------------------------------------------------------


def relative_error(got, ref) -> float:
    """max |got - ref| over time over max |ref| over time, per axis; the worst axis.
    got, ref: (n_times, n_axes), or (n_times,) for a scalar signal."""
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    if ref.ndim == 1:
        got, ref = got[:, None], ref[:, None]
    scale = np.abs(ref).max(axis=0)
    return float((np.abs(got - ref).max(axis=0) / np.where(scale > 0, scale, 1.0)).max())


@pytest.mark.parametrize("fidelity", ["averaged", "switching"])
def test_matches_reference_period_by_period_and_per_step(unzipped, fidelity):
    """25 steps of 1 ms = 250 PWM periods of the scenario (torque step into the current limit,
    speed ramp into the voltage limit, dead time 1 us, saliency on two axes): the FMU stepped
    at 1e-4 s (one period per doStep) equals drive_step period by period, and the FMU stepped at
    1e-3 s gives the means of the reference's 10 periods, the last period's duties and the
    currents at the step's end, all to 1e-9 of each signal's scale. Energies are the sums of
    the reference's period means times T."""
    params = salient_params()
    n_steps, per = 25, 10
    tau, theta, omega = scenario(params, n_steps, per)
    fine = Drives(unzipped, "fine", fidelity, fmu_reals(params))
    coarse = Drives(unzipped, "coarse", fidelity, fmu_reals(params))
    state = pmsm.initial_state(params)
    ref_periods, fmu_periods, ref_steps, fmu_steps = [], [], [], []
    e_ref = np.zeros(3)
    for s in range(n_steps):
        coarse.set_inputs(tau[s], theta[s], omega[s])
        coarse.step(per * T)
        fmu_steps.append(coarse.outputs())
        period_outputs = []
        for j in range(per):
            theta_j = theta[s] + omega[s] * (j * params.T_pwm)
            state, out = pmsm.drive_step(params, state, tau[s], theta_j, omega[s], fidelity)
            period_outputs.append(out)
            e_ref += params.T_pwm * np.array(
                [out.p_dc_total, out.p_cu.sum(), (out.tau_m * omega[s]).sum()]
            )
            fine.set_inputs(tau[s], theta_j, omega[s])
            fine.step(T)
            fmu_periods.append(fine.outputs())
        ref_periods.extend(period_outputs)
        ref_steps.append(step_reference(period_outputs))
    final_fine, final_coarse = fine.outputs(), coarse.outputs()
    fine.close()
    coarse.close()

    ref_each = [period_reference(out) for out in ref_periods]
    for name in DRIVE_OUTPUTS + ("p_dc",):
        assert (
            relative_error([o[name] for o in fmu_periods], [r[name] for r in ref_each]) <= 1e-9
        ), name
        assert relative_error([o[name] for o in fmu_steps], [r[name] for r in ref_steps]) <= 1e-9, (
            name
        )
    for k, name in enumerate(("e_dc", "e_copper", "e_mech")):
        for final in (final_fine, final_coarse):
            assert abs(final[name] - e_ref[k]) <= 1e-9 * abs(e_ref[k]), name
    # the scenario reaches the current limit (i_q_ref clipped) and, on axis 1, the voltage limit
    assert np.all(np.abs(ref_periods[-1].i_q_ref) == params.i_max)
    v_cmd = np.hypot(ref_periods[-1].v_d_cmd, ref_periods[-1].v_q_cmd)
    assert v_cmd[0] > 0.99 * params.v_max * np.sinc(
        params.pole_pairs[0] * omega[-1, 0] * T / 2 / np.pi
    )


@pytest.mark.parametrize("fidelity", ["averaged", "switching"])
def test_matches_reference_far_beyond_base_speed(unzipped, fidelity):
    """At 2000-3000 rad/s (||A T|| > 1, where the reference's Taylor series needs squarings;
    the back-EMF exceeds the DC bus, the voltage sits on its limit) the FMU still follows
    drive_step period by period, currents and torques to 1e-9."""
    params = salient_params()
    omega = np.array([2500.0, -2000.0, 1800.0, 3000.0, -2600.0, 2200.0])
    assert (
        np.abs(pmsm.electrical_matrix(params, params.pole_pairs * omega) * params.T_pwm)
        .sum(axis=-2)
        .max()
        > 1.0
    )
    drives = Drives(unzipped, "fast", fidelity, fmu_reals(params))
    state = pmsm.initial_state(params)
    theta = np.linspace(0.0, 3.0, N)
    tau = 0.3 * params.tau_peak
    got, ref = [], []
    for _ in range(60):
        drives.set_inputs(tau, theta, omega)
        drives.step(T)
        state, out = pmsm.drive_step(params, state, tau, theta, omega, fidelity)
        got.append([drives.get(name) for name in ("i_d", "i_q", "tau_m", "i_a")])
        ref.append([out.i_d, out.i_q, out.tau_m, out.i_abc[:, 0]])
        theta = theta + omega * T
    drives.close()
    got, ref = np.array(got), np.array(ref)
    for signal in range(4):
        assert relative_error(got[:, signal], ref[:, signal]) <= 1e-9


def period_reference(out: pmsm.DriveOutputs) -> dict:
    return {
        "tau_m": out.tau_m,
        "i_d": out.i_d,
        "i_q": out.i_q,
        "v_d": out.v_d,
        "v_q": out.v_q,
        "i_a": out.i_abc[:, 0],
        "i_b": out.i_abc[:, 1],
        "i_c": out.i_abc[:, 2],
        "duty_a": out.duty[:, 0],
        "duty_b": out.duty[:, 1],
        "duty_c": out.duty[:, 2],
        "p_elec": out.p_elec,
        "p_copper": out.p_cu,
        "p_dc": out.p_dc_total,
    }


def step_reference(outs: list[pmsm.DriveOutputs]) -> dict:
    each = [period_reference(o) for o in outs]
    ref = {
        name: np.mean([e[name] for e in each], axis=0)
        for name in ("tau_m", "i_d", "i_q", "v_d", "v_q", "p_elec", "p_copper", "p_dc")
    }
    for name in ("i_a", "i_b", "i_c", "duty_a", "duty_b", "duty_c"):
        ref[name] = each[-1][name]
    return ref


# Steps of any size, in PWM periods: 1.5 (a period carried across the step's end), quarters
# and tenths that complete none, steps that begin and end inside one period, one that ends
# 1.6e-9 periods short of a period's end (OMSimulator's rounding: it completes that period),
# a period that begins inside a step (0.4 periods after its start) and is carried, whole periods
SHORT = 1.6e-9
PARTIAL_STEPS = (
    1.5,
    1.5,
    0.25,
    0.25,
    0.5,
    3.0,
    0.7,
    2.3,
    0.05,
    0.95 - SHORT,
    0.3 + SHORT,
    0.3,
    0.9,
    1.5,
    4.0,
)
TINY_STEP = 1.6e-13  # s: OMSimulator's last step of a run to 0.1 s in 1 ms steps
CLOCK_TOLERANCE = 1e-6  # periods: a step that ends this close to a period's end completes it


def lossless_ideal_period(params, tau_m_ref, theta_m, omega_m) -> dict:
    """The drives' ideal fidelity over one period (its docstring in pmsm_core.h, as
    test_ideal_fidelity_is_a_limited_lossless_torque_source holds it): the limited torque, its
    q current, the lossless motor's voltages, the phase currents at the period's end."""
    tau_m = np.clip(tau_m_ref, -params.tau_peak, params.tau_peak)
    omega_e = params.pole_pairs * omega_m
    i_dq = np.stack([np.zeros(N), tau_m / params.k_t], axis=-1)
    i_abc = pmsm.dq_to_abc(i_dq, params.pole_pairs * theta_m + omega_e * params.T_pwm)
    p_elec = tau_m * omega_m
    return {
        "tau_m": tau_m,
        "i_d": i_dq[:, 0],
        "i_q": i_dq[:, 1],
        "v_d": -omega_e * params.L_q * i_dq[:, 1],
        "v_q": omega_e * params.psi,
        "i_a": i_abc[:, 0],
        "i_b": i_abc[:, 1],
        "i_c": i_abc[:, 2],
        "p_elec": p_elec,
        "p_copper": np.zeros(N),
        "p_dc": p_elec.sum(),
    }


def sampled_reference(params, fidelity, steps, inputs):
    """What a sampled drive gives for steps of any size (the PWM clock, drives.c): period k
    runs [k T, (k + 1) T) with the inputs of the step in which it begins (theta at its start;
    both to CLOCK_TOLERANCE), through cosim.pmsm.drive_step; after each step, the means of the
    periods that ended in it (None: none did), the phase currents of the last, and the
    energies of all ended so far. The ideal fidelity's periods are lossless_ideal_period's."""
    T = params.T_pwm
    ends = np.cumsum(steps)  # in periods
    starts = ends - np.asarray(steps)
    state = pmsm.initial_state(params)
    energy = np.zeros(3)
    out, done = [], 0
    for end in ends:
        periods = []
        while done + 1 <= end + CLOCK_TOLERANCE:  # period `done` ends inside this step
            # it began in the step whose span [start, end) holds its start (to the tolerance)
            owner = int(np.searchsorted(ends - CLOCK_TOLERANCE, done, side="right"))
            tau, theta, omega = inputs[owner]
            offset = done - starts[owner]  # periods; a start this close is the step's start
            theta_start = theta + omega * (offset if offset >= CLOCK_TOLERANCE else 0.0) * T
            if fidelity == "ideal":
                period = lossless_ideal_period(params, tau, theta_start, omega)
            else:
                state, o = pmsm.drive_step(params, state, tau, theta_start, omega, fidelity)
                period = period_reference(o)
            periods.append(period)
            energy += T * np.array(
                [period["p_dc"], period["p_copper"].sum(), (period["tau_m"] * omega).sum()]
            )
            done += 1
        mean = None
        if periods:
            mean = {
                name: np.mean([p[name] for p in periods], axis=0)
                for name in ("tau_m", "i_d", "i_q", "v_d", "v_q", "p_elec", "p_copper", "p_dc")
            }
            mean.update({name: periods[-1][name] for name in ("i_a", "i_b", "i_c")})
        out.append((mean, energy.copy()))
    return out


@pytest.mark.parametrize("fidelity", ["ideal", "averaged", "switching"])
def test_steps_of_any_size_follow_the_pwm_clock(unzipped, fidelity):
    """canHandleVariableCommunicationStepSize, truthfully: steps of 1.5, 0.25, 0.05 ... PWM
    periods run the periods of the drives' own clock, each with the inputs of the step in
    which it begins, as drive_step does period by period (sampled_reference); a step that
    completes no period leaves every output as it was, and so does a last step of 1.6e-13 s.
    All to 1e-12 of each signal's scale (measured: 2.2e-14 ideal, 4.3e-14 averaged, 3.2e-14
    switching; the closed-form transition matrices against the reference's Taylor series)."""
    params = salient_params()
    T = params.T_pwm
    rng = np.random.default_rng(17)
    n = len(PARTIAL_STEPS)
    tau = rng.uniform(-0.8, 0.8, (n, N)) * params.tau_peak
    omega = rng.uniform(-0.3, 0.3, (n, N)) * params.v_max / (params.pole_pairs * params.psi)
    theta = (
        np.concatenate(
            [
                np.zeros((1, N)),
                np.cumsum(omega * np.asarray(PARTIAL_STEPS)[:, None] * T, axis=0)[:-1],
            ]
        )
        + 0.4
    )
    inputs = list(zip(tau, theta, omega))
    reference = sampled_reference(params, fidelity, PARTIAL_STEPS, inputs)
    drives = Drives(unzipped, f"partial_{fidelity}", fidelity, fmu_reals(params))
    before = drives.outputs()
    got = []
    for (tau_k, theta_k, omega_k), periods in zip(inputs, PARTIAL_STEPS):
        drives.set_inputs(tau_k, theta_k, omega_k)
        drives.step(periods * T)
        got.append(drives.outputs())
    drives.set_inputs(-tau[-1], theta[-1], omega[-1])
    drives.step(TINY_STEP)
    after_tiny = drives.outputs()
    drives.close()
    held = 0
    for k, ((mean, energy), out) in enumerate(zip(reference, got)):
        previous = got[k - 1] if k else before
        if mean is None:  # no period ended in the step: the outputs are held
            held += 1
            for name in out:
                assert np.array_equal(out[name], previous[name]), (k, name)
            continue
        for name, ref in mean.items():
            scale = max(np.abs(ref).max(), 1e-300)
            assert np.abs(out[name] - ref).max() <= 1e-12 * scale, (k, name)
        for name, ref in zip(("e_dc", "e_copper", "e_mech"), energy):
            assert abs(out[name] - ref) <= 1e-12 * max(abs(ref), 1e-300), (k, name)
    assert held == 6  # two quarters, 0.7, 0.05 and two 0.3 periods
    assert got[9]["e_dc"] != got[8]["e_dc"]  # the step 1.6e-9 periods short ended a period
    for name in after_tiny:
        assert np.array_equal(after_tiny[name], got[-1][name]), name


# --------------------------------------------------------------------------------------------
# Physics without the reference
# --------------------------------------------------------------------------------------------


def park_of_phases(i_abc, theta_e):
    """Amplitude-invariant Clarke then Park: (n, 3) phase currents -> (n, 2) dq."""
    alpha = (2.0 * i_abc[:, 0] - i_abc[:, 1] - i_abc[:, 2]) / 3.0
    beta = (i_abc[:, 1] - i_abc[:, 2]) / math.sqrt(3.0)
    c, s = np.cos(theta_e), np.sin(theta_e)
    return np.stack([c * alpha + s * beta, -s * alpha + c * beta], axis=-1)


@pytest.mark.parametrize("fidelity", ["averaged", "switching"])
def test_energy_balance_over_100_ms(unzipped, fidelity):
    """0.1 s with sine torque commands, speeds swinging through zero (motoring and braking) and
    steps of 0.5, 1 and 2 ms (variable step): the energy drawn from the DC bus equals the
    copper loss plus the work of tau_m on the rotors plus the field energy
    0.75 (L_d i_d^2 + L_q i_q^2) left at the end (the drives start without current), within
    1e-6. The end currents are the phase currents i_abc at t = 0.1 s seen in the rotor frame at
    p theta_m(0.1 s)."""
    params = salient_params()
    drives = Drives(unzipped, "energy", fidelity, fmu_reals(params))
    rng = np.random.default_rng(7)
    amplitude = rng.uniform(0.3, 0.6, N) * params.tau_peak
    phase = rng.uniform(-1.0, 1.0, N)
    sign = np.where(rng.uniform(size=N) < 0.5, -1.0, 1.0)
    omega_top = sign * rng.uniform(0.2, 0.5, N) * params.v_max / (params.pole_pairs * params.psi)
    steps = [5e-4, 1e-3, 2e-3] * 25 + [5e-4] + [2e-3] * 6  # 0.1 s
    theta = np.zeros(N)
    t = 0.0
    for h in steps:
        tau = amplitude * (
            sign * np.cos(2 * np.pi * 10.0 * t + phase) + 0.3 * np.sin(2 * np.pi * 70.0 * t)
        )
        omega = omega_top * np.cos(2 * np.pi * 10.0 * t)
        drives.set_inputs(tau, theta, omega)
        drives.step(h)
        theta = theta + omega * h
        t += h
    assert abs(drives.t - 0.1) < 1e-12
    out = drives.outputs()
    drives.close()
    i_abc = np.stack([out["i_a"], out["i_b"], out["i_c"]], axis=-1)
    i_dq = park_of_phases(i_abc, params.pole_pairs * theta)
    field = 0.75 * np.sum(params.L_d * i_dq[:, 0] ** 2 + params.L_q * i_dq[:, 1] ** 2)
    balance = out["e_copper"] + out["e_mech"] + field
    assert out["e_copper"] > 0 and field > 0 and abs(out["e_mech"]) > 0.1 * out["e_copper"]
    assert abs(out["e_dc"] - balance) <= 1e-6 * abs(out["e_dc"])


def test_ideal_fidelity_is_a_limited_lossless_torque_source(unzipped):
    """fidelity "ideal": tau_m = tau_m_ref within +-tau_peak from the start (initial outputs,
    also read in Initialization Mode),
    i_q = tau_m / k_t, i_d = 0, no losses (p_elec = tau_m omega_m, p_copper = 0), e_mech = e_dc =
    the integral of tau_m omega_m; the phase currents at the step's end are the dq current at
    the rotor angle reached."""
    params = pmsm.DriveParams.from_robot(load_robot())
    k_t = 1.5 * params.pole_pairs * params.psi
    tau_ref = np.array([1.0, -3.0, 100.0, -100.0, 0.5, 0.0])
    expected = np.clip(tau_ref, -params.tau_peak, params.tau_peak)
    drives = Drives(unzipped, "ideal", "ideal", init=False)
    drives.fmu.enterInitializationMode()
    drives.set("fidelity", "ideal")
    drives.set("tau_m_ref", tau_ref)
    assert np.array_equal(drives.get("tau_m"), expected)  # an InitialUnknown, in the mode
    drives.fmu.exitInitializationMode()
    assert np.array_equal(drives.get("tau_m"), expected)
    assert np.allclose(drives.get("i_q"), expected / k_t, rtol=1e-15)
    assert np.all(drives.get("i_d") == 0.0)

    omega = np.linspace(-100.0, 150.0, N)
    theta = np.linspace(0.0, 1.0, N)
    e_mech = 0.0
    for h in (1e-3, 2e-3, 1e-4):
        drives.set_inputs(tau_ref, theta, omega)
        drives.step(h)
        e_mech += np.sum(expected * omega) * h
        theta = theta + omega * h
    out = drives.outputs()
    drives.close()
    assert np.array_equal(out["tau_m"], expected)
    assert np.allclose(out["p_elec"], expected * omega, rtol=1e-15)
    assert np.all(out["p_copper"] == 0.0) and out["e_copper"] == 0.0
    assert math.isclose(out["p_dc"], np.sum(expected * omega), rel_tol=1e-12)
    assert math.isclose(out["e_mech"], e_mech, rel_tol=1e-12)
    assert math.isclose(out["e_dc"], e_mech, rel_tol=1e-12)
    i_abc = np.stack([out["i_a"], out["i_b"], out["i_c"]], axis=-1)
    i_dq = park_of_phases(i_abc, params.pole_pairs * theta)
    assert np.allclose(i_dq, np.stack([np.zeros(N), expected / k_t], -1), atol=1e-12)


def test_averaged_and_switching_start_at_rest(unzipped):
    for fidelity in ("averaged", "switching"):
        drives = Drives(unzipped, "rest", fidelity, init=False)
        drives.fmu.enterInitializationMode()
        drives.set("fidelity", fidelity)
        drives.set("tau_m_ref", 5.0)
        drives.fmu.exitInitializationMode()
        out = drives.outputs()
        drives.close()
        for name in ("tau_m", "i_d", "i_q", "i_a", "i_b", "i_c", "p_elec", "p_copper"):
            assert np.all(out[name] == 0.0), name
        assert out["e_dc"] == out["e_mech"] == out["e_copper"] == 0.0
        assert np.all(out["duty_a"] == 0.5)  # the duties of a zero voltage command


# --------------------------------------------------------------------------------------------
# Error paths: fmi2Error (FMICallException status 3) and a logged message naming the variable
# --------------------------------------------------------------------------------------------


OUT_OF_RANGE = [  # a value outside the table's range: refused on set, naming the bound
    ("R[2]", 0.0, "R[2] = 0: expected >= 9.9999999999999995e-07 (its min)"),
    ("L_d[1]", -1e-3, "L_d[1] = -0.001: expected >= 1.0000000000000001e-09 (its min)"),
    ("L_q[6]", 0.0, "L_q[6] = 0: expected >= 1.0000000000000001e-09 (its min)"),
    ("psi[3]", -0.1, "psi[3] = -0.10000000000000001: expected >= 9.9999999999999995e-07"),
    ("pole_pairs[4]", 0.0, "pole_pairs[4] = 0: expected >= 1 (its min)"),
    ("tau_peak[5]", -1.0, "tau_peak[5] = -1: expected >= 9.9999999999999995e-07 (its min)"),
    ("v_dc", 0.0, "v_dc = 0: expected >= 1 (its min)"),
    ("f_pwm", -1e4, "f_pwm = -10000: expected >= 1 (its min)"),
    ("bandwidth_hz", 0.0, "bandwidth_hz = 0: expected >= 0.001 (its min)"),
    ("dead_time", -1e-9, "dead_time = -1.0000000000000001e-09: expected >= 0 (its min)"),
    ("dead_time", 0.1, "dead_time = 0.10000000000000001: expected <= 0.001 (its max)"),
    ("tau_m_ref[1]", 1e30, "tau_m_ref[1] = 1e+30: expected <= 1000000 (its max)"),
    ("omega_m[6]", -1e8, "omega_m[6] = -100000000: expected >= -10000000 (its min)"),
]


@pytest.mark.parametrize("name, value, message", OUT_OF_RANGE)
def test_a_value_outside_the_tables_range_is_refused_when_set(unzipped, name, value, message):
    drives = Drives(unzipped, "bad", init=False)
    start = drives.get(name)
    expect_error(
        drives, lambda: drives.fmu.setReal([drives.vr[name]], [value]), f"fmi2SetReal: {message}"
    )
    assert drives.get(name) == start  # not stored
    drives.fmu.freeInstance()


def test_dead_time_of_half_a_period_is_rejected_at_exit_of_initialization(unzipped):
    """What a range cannot say (dead_time < 1 / (2 f_pwm)) is checked with all parameters."""
    drives = Drives(unzipped, "bad", init=False)
    drives.fmu.enterInitializationMode()
    drives.fmu.setReal([drives.vr["dead_time"]], [5e-5])
    expect_error(
        drives,
        drives.fmu.exitInitializationMode,
        "fmi2ExitInitializationMode",
        "dead_time = 5.0000000000000002e-05 s: expected dead_time < 5",
    )
    drives.fmu.freeInstance()


@pytest.mark.parametrize("bits", [0, 31])
def test_bad_encoder_bits_and_fidelity_are_refused_when_set(unzipped, bits):
    drives = Drives(unzipped, "bad", init=False)
    expect_error(
        drives,
        lambda: drives.fmu.setInteger([drives.vr["encoder_bits"]], [bits]),
        f"fmi2SetInteger: encoder_bits = {bits}: expected 1..30",
    )
    expect_error(
        drives,
        lambda: drives.fmu.setInteger([drives.vr["fidelity"]], [bits * 4]),
        f"fmi2SetInteger: fidelity = {bits * 4}: expected 1..3",
    )
    drives.fmu.freeInstance()


def test_fidelity_is_an_enumeration(fmu_file):
    variable = next(
        v for v in read_model_description(str(fmu_file)).modelVariables if v.name == "fidelity"
    )
    assert variable.type == "Enumeration" and variable.start == "2"  # averaged
    assert [(i.name, int(i.value)) for i in variable.declaredType.items] == [
        ("ideal", 1),
        ("averaged", 2),
        ("switching", 3),
    ]


def test_non_finite_values_are_rejected(unzipped):
    drives = Drives(unzipped, "nan", init=False)
    expect_error(
        drives,
        lambda: drives.fmu.setReal([drives.vr["R[1]"]], [math.inf]),
        "fmi2SetReal: R[1] = inf",
        "expected a finite number",
    )
    drives.fmu.enterInitializationMode()
    drives.fmu.exitInitializationMode()
    expect_error(
        drives,
        lambda: drives.fmu.setReal([drives.vr["tau_m_ref[3]"]], [math.nan]),
        "fmi2SetReal: tau_m_ref[3] = nan",
        "expected a finite number",
    )
    # nothing of a rejected batch is applied
    expect_error(
        drives,
        lambda: drives.fmu.setReal(
            [drives.vr["omega_m[1]"], drives.vr["omega_m[2]"]], [5.0, -math.inf]
        ),
        "omega_m[2]",
    )
    assert drives.get("omega_m")[0] == 0.0
    drives.close()


def test_what_cannot_be_set(unzipped):
    drives = Drives(unzipped, "fixed")
    expect_error(
        drives,
        lambda: drives.fmu.setReal([drives.vr["R[1]"]], [0.5]),
        "R[1] is a fixed parameter",
        "before fmi2ExitInitializationMode",
    )
    expect_error(drives, lambda: drives.set("fidelity", "ideal"), "fidelity is a fixed parameter")
    expect_error(
        drives,
        lambda: drives.fmu.setInteger([drives.vr["encoder_bits"]], [12]),
        "encoder_bits is a fixed parameter",
    )
    expect_error(
        drives,
        lambda: drives.fmu.setReal([drives.vr["tau_m[2]"]], [1.0]),
        "tau_m[2] is an output: it cannot be set",
    )
    expect_error(
        drives, lambda: drives.fmu.setReal([drives.vr["e_dc"]], [1.0]), "e_dc is an output"
    )
    drives.close()
    fresh = Drives(unzipped, "fresh", init=False)  # outputs are never settable
    expect_error(
        fresh, lambda: fresh.fmu.setReal([fresh.vr["i_q[1]"]], [1.0]), "i_q[1] is an output"
    )
    fresh.fmu.freeInstance()


def test_do_step_checks_sequence_and_step(unzipped):
    drives = Drives(unzipped, "sequence", init=False)
    expect_error(drives, lambda: drives.fmu.doStep(0.0, 1e-3), "fmi2DoStep: illegal call sequence")
    drives.fmu.enterInitializationMode()
    expect_error(drives, lambda: drives.fmu.doStep(0.0, 1e-3), "fmi2DoStep: illegal call sequence")
    drives.fmu.exitInitializationMode()
    expect_error(
        drives,
        lambda: drives.fmu.doStep(0.0, 2e4 + 1e-4),
        "spans 200000001 PWM periods",
        "at most 100000000: take shorter steps",
    )
    expect_step_rules(drives, 1e-4)
    expect_error(
        drives,
        drives.fmu.exitInitializationMode,
        "fmi2ExitInitializationMode: illegal call sequence",
    )
    drives.fmu.terminate()
    expect_error(
        drives, lambda: drives.fmu.doStep(1.1e-3, 1e-4), "fmi2DoStep: illegal call sequence"
    )
    drives.fmu.freeInstance()


# --------------------------------------------------------------------------------------------
# Instances side by side, FMU state
# --------------------------------------------------------------------------------------------


def run_steps(drives_list, inputs, h=1e-3):
    """Step every instance through the same input sequence, interleaved; outputs per step."""
    records = [[] for _ in drives_list]
    for tau, theta, omega in inputs:
        for drives, record in zip(drives_list, records):
            drives.set_inputs(tau, theta, omega)
            drives.step(h)
            record.append(drives.outputs())
    return records


def test_instances_do_not_interfere(unzipped, fmu_file, tmp_path):
    """Two switching instances of one library, a third from a second copy of the FMU (another
    shared library in the process) running averaged with other inputs, all interleaved: the
    two switching ones agree exactly, and with a run made alone after the others were freed
    (instantiate - free - instantiate)."""
    params = pmsm.DriveParams.from_robot(load_robot())
    tau, theta, omega = scenario(params, 8)
    inputs = list(zip(tau, theta, omega))
    other_dir = tmp_path / "second_copy"
    extract(str(fmu_file), str(other_dir))
    a = Drives(unzipped, "a", "switching")
    b = Drives(unzipped, "b", "switching")
    c = Drives((unzipped[0], str(other_dir)), "c", "averaged")
    other_inputs = [(-t, th + 1.0, -w) for t, th, w in inputs]
    records = [[] for _ in range(3)]
    for k in range(len(inputs)):
        for drives, record, feed in zip((a, b, c), records, (inputs, inputs, other_inputs)):
            drives.set_inputs(*feed[k])
            drives.step(1e-3)
            record.append(drives.outputs())
    for drives in (a, b, c):
        drives.close()
    c.fmu.freeLibrary()
    alone = Drives(unzipped, "alone", "switching")
    solo = run_steps([alone], inputs)[0]
    alone.close()
    for step_a, step_b, step_solo in zip(records[0], records[1], solo):
        for name in step_a:
            assert np.array_equal(step_a[name], step_b[name]), name
            assert np.array_equal(step_a[name], step_solo[name]), name
    assert not np.allclose(records[2][-1]["tau_m"], records[0][-1]["tau_m"])
    shutil.rmtree(other_dir, ignore_errors=True)


def test_fmu_state_and_reset_restore_the_run(unzipped):
    """fmi2GetFMUstate / fmi2SetFMUstate: rewinding to a saved state repeats the run exactly;
    fmi2Reset gives a fresh instance again."""
    params = pmsm.DriveParams.from_robot(load_robot())
    tau, theta, omega = scenario(params, 10)
    inputs = list(zip(tau, theta, omega))
    drives = Drives(unzipped, "state", "switching")
    run_steps([drives], inputs[:4])
    assert_same_records(*drives.rewound(lambda: run_steps([drives], inputs[4:])[0]))

    drives.restart()
    drives.fmu.enterInitializationMode()
    drives.set("fidelity", "switching")
    drives.fmu.exitInitializationMode()
    after_reset = run_steps([drives], inputs)[0]
    drives.close()
    fresh = Drives(unzipped, "fresh", "switching")
    reference = run_steps([fresh], inputs)[0]
    fresh.close()
    assert_same_records(after_reset, reference)
