"""PMSM drives (cosim.pmsm) against analytic results, conservation laws and independent
integrations. All six axes of the robot run side by side (the module is vectorised), each with
its own motor data; the shaft turns at a constant speed given per test."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm

from cosim import pmsm
from cosim.robot import load_robot

PARAMS = pmsm.DriveParams.from_robot(load_robot())
T = PARAMS.T_pwm
N_AXES = PARAMS.n_axes


def simulate(params, fidelity, tau_m_ref, omega_m, n_periods, theta0=0.3, state=None):
    """Run n_periods PWM periods. tau_m_ref: (n,) or a list of (n,) per period.

    Returns (samples, outputs, state): samples["i_dq"] (N, n, 2) are the currents at the
    period starts t_k (the sampling instants), samples["integrator"] likewise;
    outputs[name] (N, ...) the period outputs stacked.
    """
    state = pmsm.initial_state(params) if state is None else state
    refs = tau_m_ref if isinstance(tau_m_ref, list) else [tau_m_ref] * n_periods
    omega_m = np.broadcast_to(np.asarray(omega_m, float), (params.n_axes,))
    samples = {"i_dq": [], "integrator": []}
    outputs = []
    for k in range(n_periods):
        samples["i_dq"].append(state.i_dq)
        samples["integrator"].append(state.integrator)
        theta_m = theta0 + omega_m * k * params.T_pwm
        state, out = pmsm.drive_step(params, state, refs[k], theta_m, omega_m, fidelity)
        outputs.append(out)
    stacked = {
        name: np.array([getattr(o, name) for o in outputs])
        for name in outputs[0].__dataclass_fields__
    }
    return {k: np.array(v) for k, v in samples.items()}, stacked, state


def magnetic_energy(params, i_dq):
    """Field energy 0.75 (L_d i_d^2 + L_q i_q^2), J (amplitude-invariant dq)."""
    return 0.75 * (params.L_d * i_dq[..., 0] ** 2 + params.L_q * i_dq[..., 1] ** 2)


def rk4(f, x, t0, t1, n_steps):
    h = (t1 - t0) / n_steps
    t = t0
    for _ in range(n_steps):
        k1 = f(t, x)
        k2 = f(t + h / 2, x + h / 2 * k1)
        k3 = f(t + h / 2, x + h / 2 * k2)
        k4 = f(t + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
    return x


# --------------------------------------------------------------------------------------------
# Transforms and building blocks
# --------------------------------------------------------------------------------------------


def test_park_clarke_are_amplitude_invariant():
    """A balanced set I cos(theta_e + phi - 2 pi x / 3) is the dq vector I (cos phi, sin phi);
    the transforms invert each other and the common mode drops out."""
    rng = np.random.default_rng(1)
    theta_e = rng.uniform(-10, 10, 50)
    amplitude, phi = rng.uniform(0.1, 20, 50), rng.uniform(-np.pi, np.pi, 50)
    phases = theta_e[:, None] + phi[:, None] - 2 * np.pi / 3 * np.arange(3)
    i_abc = amplitude[:, None] * np.cos(phases)
    i_dq = pmsm.park(pmsm.clarke(i_abc + 7.0), theta_e)  # + common mode
    assert np.allclose(
        i_dq, amplitude[:, None] * np.stack([np.cos(phi), np.sin(phi)], -1), atol=1e-12
    )
    assert np.allclose(pmsm.dq_to_abc(i_dq, theta_e), i_abc, atol=1e-12)


def test_transition_matrices_equal_scipy_expm():
    """The shared-power Taylor series equals scipy's Pade expm, also past ||A T|| = 1."""
    for omega_m in (0.0, 100.0, 3000.0):  # 3000 rad/s needs the squaring branch
        A = pmsm.electrical_matrix(PARAMS, PARAMS.pole_pairs * omega_m)
        tau = np.linspace(0.0, T, 7)[None].repeat(N_AXES, 0)
        phi = pmsm.transition_matrices(A, T, tau)
        for n in range(N_AXES):
            for m in range(7):
                reference = expm(A[n] * tau[n, m])
                assert np.allclose(
                    phi[n, m], reference, rtol=1e-12, atol=1e-12 * np.abs(reference).max()
                )


def test_pi_gains_tend_to_the_continuous_design():
    """kp -> L w_c and ki -> R w_c as the sampling period goes to zero."""
    fast = replace(PARAMS, f_pwm=1e8, dead_time=0.0)
    kp, ki = pmsm.current_pi_gains(fast)
    w_c = 2 * np.pi * PARAMS.current_bandwidth_hz
    assert np.allclose(kp, np.stack([PARAMS.L_d, PARAMS.L_q], -1) * w_c, rtol=1e-4)
    assert np.allclose(ki, PARAMS.R[:, None] * w_c, rtol=1e-4)


def test_encoder_reads_whole_counts():
    theta_m = np.random.default_rng(2).uniform(-50, 50, N_AXES)
    reading = pmsm.encoder_angle(PARAMS, theta_m)
    count = 2 * np.pi / 2**PARAMS.encoder_bits
    error = np.mod(theta_m, 2 * np.pi) - reading
    assert np.all((error >= 0) & (error < count))
    assert np.allclose(reading / count, np.round(reading / count), atol=1e-6)


def test_phase_model_equals_dq_model_with_saliency():
    """The abc form (inductance matrix L_abc(theta_e), PM flux linkages) seen through Park
    gives the dq equations: d/dt Park(i_abc) = Park(di_abc/dt) + w_e (i_q, -i_d)."""
    params = replace(PARAMS, L_q=1.7 * PARAMS.L_d)
    rng = np.random.default_rng(3)
    i_dq, v_dq = rng.normal(0, 10, (N_AXES, 2)), rng.normal(0, 100, (N_AXES, 2))
    theta_e, omega_e = rng.uniform(-7, 7, N_AXES), rng.uniform(-3000, 3000, N_AXES)
    v_abc = pmsm.dq_to_abc(v_dq, theta_e) + rng.normal(0, 50, (N_AXES, 1))  # + common mode
    di_abc = pmsm.phase_current_derivative(
        params, pmsm.dq_to_abc(i_dq, theta_e), v_abc, theta_e, omega_e
    )
    assert np.allclose(di_abc.sum(axis=1), 0.0, atol=1e-9 * np.abs(di_abc).max())
    di_dq = pmsm.park(pmsm.clarke(di_abc), theta_e) + omega_e[:, None] * np.stack(
        [i_dq[:, 1], -i_dq[:, 0]], -1
    )
    expected = pmsm.motor_dq_derivative(params, i_dq, v_dq, omega_e)
    assert np.allclose(di_dq, expected, rtol=1e-10, atol=1e-9 * np.abs(expected).max())


def test_averaged_period_matches_rk4_of_the_dq_ode():
    """One averaged period (the stationary-frame voltage held, the rotor turning, L_d != L_q)
    equals an RK4 integration of the dq ODE, currents and period means."""
    params = replace(PARAMS, L_q=1.5 * PARAMS.L_d)
    rng = np.random.default_rng(4)
    i_dq0 = rng.normal(0, 5, (N_AXES, 2))
    v_ab = rng.normal(0, 80, (N_AXES, 2))
    theta_m, omega_m = rng.uniform(0, 6, N_AXES), np.full(N_AXES, 400.0)
    state = replace(pmsm.initial_state(params), i_dq=i_dq0, v_ab_cmd=v_ab)
    new, out = pmsm.drive_step(params, state, np.zeros(N_AXES), theta_m, omega_m, "averaged")

    p, w_e = params.pole_pairs, params.pole_pairs * omega_m
    R, L_d, L_q, psi = params.R, params.L_d, params.L_q, params.psi

    def f(t, x):  # x = [i_d, i_q, integral of i_d, i_q, p_elec, tau_m]
        # the dq equations written out here, not taken from cosim.pmsm
        theta_e = p * theta_m + w_e * t
        v_d = np.cos(theta_e) * v_ab[:, 0] + np.sin(theta_e) * v_ab[:, 1]
        v_q = -np.sin(theta_e) * v_ab[:, 0] + np.cos(theta_e) * v_ab[:, 1]
        i_d, i_q = x[:, 0], x[:, 1]
        di_d = (v_d - R * i_d + w_e * L_q * i_q) / L_d
        di_q = (v_q - R * i_q - w_e * (L_d * i_d + psi)) / L_q
        p_elec = 1.5 * (v_d * i_d + v_q * i_q)
        tau = 1.5 * p * (psi * i_q + (L_d - L_q) * i_d * i_q)
        return np.column_stack([di_d, di_q, i_d, i_q, p_elec, tau])

    x = rk4(f, np.column_stack([i_dq0, np.zeros((N_AXES, 4))]), 0.0, T, 400)
    assert np.allclose(new.i_dq, x[:, :2], rtol=0, atol=1e-9)
    # period means by 3-node Gauss-Legendre per segment: agree to 1e-7 of full scale
    assert np.allclose(out.i_d, x[:, 2] / T, rtol=0, atol=1e-7)
    assert np.allclose(out.i_q, x[:, 3] / T, rtol=0, atol=1e-7)
    assert np.allclose(out.p_elec, x[:, 4] / T, rtol=0, atol=1e-7 * np.abs(out.p_elec).max())
    assert np.allclose(out.tau_m, x[:, 5] / T, rtol=0, atol=1e-7 * params.tau_peak.max())


def test_switching_period_matches_time_stepped_phase_model():
    """One switching period (exact segments in dq) against an independent simulation: the
    carrier compared with the duty cycles on a fine time grid, dead time as the ideal gate
    signal delayed on each rising edge, diodes by the current's sign, and RK4 on the abc
    model. Saliency on (L_q = 1.5 L_d), 100 rad/s, currents of both signs.

    The grid places the edges within dt/2, so currents agree to about
    n_edges * (v_dc / L) * dt / 2 (~30 mA here, on ripples of ~1 A)."""
    params = replace(PARAMS, L_q=1.5 * PARAMS.L_d)
    rng = np.random.default_rng(5)
    i_dq0 = rng.normal(0, 4, (N_AXES, 2))
    v_ab = 0.8 * params.v_max * np.stack([np.cos(a := rng.uniform(0, 6.3, N_AXES)), np.sin(a)], -1)
    theta_m, omega_m = rng.uniform(0, 6, N_AXES), np.full(N_AXES, 100.0)
    state = replace(pmsm.initial_state(params), i_dq=i_dq0, v_ab_cmd=v_ab)
    _, out = pmsm.drive_step(params, state, np.zeros(N_AXES), theta_m, omega_m, "switching")

    duty = out.duty
    p, td, v_dc = params.pole_pairs, params.dead_time, params.v_dc
    # the SVPWM duties reproduce the commanded phase voltages on average
    v_leg_mean = duty * v_dc
    assert np.allclose(
        v_leg_mean - v_leg_mean.mean(1, keepdims=True), pmsm.inverse_clarke(v_ab), atol=1e-9
    )

    def ideal_gate(t):  # triangle carrier: 1 at t = 0 and T, 0 at T/2; high below the duty
        carrier = np.abs(1.0 - 2.0 * t / T)
        return carrier[:, None] < duty

    n_steps = 4000
    dt = T / n_steps
    i_abc = pmsm.dq_to_abc(i_dq0, p * theta_m)
    i_abc_min, i_abc_max = i_abc.copy(), i_abc.copy()
    energy_dc = np.zeros(N_AXES)
    for k in range(n_steps):
        t_mid = np.full(N_AXES, (k + 0.5) * dt)
        now, before = ideal_gate(t_mid), ideal_gate(t_mid - td)
        upper, lower = now & before, ~now & ~before
        legs = np.where(upper, 1.0, np.where(lower, 0.0, (i_abc < 0).astype(float)))
        v_legs = legs * v_dc

        def f(t, i):
            return pmsm.phase_current_derivative(
                params, i, v_legs, p * (theta_m + omega_m * t), p * omega_m
            )

        i_new = rk4(f, i_abc, k * dt, (k + 1) * dt, 1)
        energy_dc += np.sum(v_legs * 0.5 * (i_abc + i_new), axis=1) * dt
        i_abc = i_new
        i_abc_min, i_abc_max = np.minimum(i_abc_min, i_abc), np.maximum(i_abc_max, i_abc)

    tolerance = 12 * v_dc / params.L_d.min() * dt / 2
    assert np.allclose(out.i_abc, i_abc, atol=tolerance)
    assert np.allclose(out.i_abc_pp, i_abc_max - i_abc_min, atol=2 * tolerance)
    assert np.allclose(out.p_dc, energy_dc / T, atol=v_dc * tolerance)


# --------------------------------------------------------------------------------------------
# Acceptance: current loop, inverter, limits, energy
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("omega_m", [0.0, 100.0])
def test_averaged_step_response_is_first_order_at_the_bandwidth(omega_m):
    """i_q after a torque step (10 % of peak, well inside the voltage limit) is first order
    with time constant 1/(2 pi 1000 Hz).

    Measured on the currents at the sampling instants t_k (what the drive sees). The
    voltage computed from the sample at the step (t_0) acts from t_0 + T (one period of
    computation delay), so the model is i_q(t) = r (1 - exp(-(t - t_0 - T) / tau)) for
    t >= t_0 + T; tau and the delay are fitted on ln(1 - i_q / r) over the first 12 samples."""
    settle = 300 if omega_m else 1  # let the start-up at speed die out (L/R ~ 7.5 ms)
    tau_ref = 0.1 * PARAMS.tau_peak
    refs = [np.zeros(N_AXES)] * settle + [tau_ref] * 40
    samples, out, _ = simulate(PARAMS, "averaged", refs, omega_m, len(refs))
    r = tau_ref / PARAMS.k_t
    i_q = samples["i_dq"][settle:, :, 1] - samples["i_dq"][settle, :, 1]
    k = np.arange(2, 14)  # samples t_0 + 2T ... (t_0 + T is the response's start)
    t = k * T
    tau_design = 1.0 / (2 * np.pi * PARAMS.current_bandwidth_hz)
    for axis in range(N_AXES):
        y = np.log(1.0 - i_q[k, axis] / r[axis])
        slope, intercept = np.polyfit(t, y, 1)
        tau_fit, delay_fit = -1.0 / slope, -intercept / slope
        assert abs(tau_fit / tau_design - 1.0) < 0.10
        assert abs(delay_fit - T) < 0.1 * T  # the response starts one period late
        fit = r[axis] * (1.0 - np.exp(-(np.arange(40) * T - T) / tau_fit))
        assert np.max(np.abs(i_q[1:, axis] - fit[1:])) < 0.02 * r[axis]
        assert abs(i_q[1, axis]) < 0.01 * r[axis]  # nothing moves before t_0 + T
        assert i_q[:, axis].max() < 1.01 * r[axis]  # no overshoot


@pytest.mark.parametrize("omega_m", [0.0, 100.0])
def test_switching_period_means_agree_with_averaged(omega_m):
    """Steady state after a torque step (50 % of peak): the PWM-period means of i_d and i_q
    with the switching inverter (dead time included) agree with the averaged inverter within
    2 % of the i_q step."""
    tau_ref = 0.5 * PARAMS.tau_peak
    r = tau_ref / PARAMS.k_t
    _, avg, _ = simulate(PARAMS, "averaged", tau_ref, omega_m, 200)
    _, sw, _ = simulate(PARAMS, "switching", tau_ref, omega_m, 200)
    steady = slice(100, 200)
    for name in ("i_d", "i_q"):
        difference = np.abs(sw[name][steady] - avg[name][steady]).max(axis=0)
        assert np.all(difference < 0.02 * r), name
    assert np.allclose(sw["i_q"][steady].mean(0), r, rtol=0.01)


def test_ripple_matches_centre_aligned_svpwm_estimate():
    """Peak-to-peak phase-current ripple at zero speed, no dead time, current vector on
    phase a (theta_e = -pi/2, q axis along a).

    Derivation: the mean phase voltages are V = R i_q on a and -V/2 on b, c. Min-max
    injection gives d_a = 1/2 + 3V/(4 v_dc), d_b = d_c = 1/2 - 3V/(4 v_dc). In the active
    vector 100 (a high) phase a sees 2 v_dc/3, in the zero vectors 000 and 111 it sees 0;
    neglecting R over a period, di_a/dt = (v_a(t) - V)/L. The ripple is point symmetric about
    T/2, and over the centre zero vector 111 (duration d_b T) the current falls by V d_b T/L
    from its maximum to its minimum, so

        delta_i_a = V T d_b / L,      delta_i_b = delta_i_c = V T d_b / (2 L).

    Neglected: the resistive drop of the ripple itself, R delta_i << V, so the estimate holds
    far better than the 20 % asked for; 1 % is asserted as well."""
    params = replace(PARAMS, dead_time=0.0)
    theta_m = -np.pi / 2 / params.pole_pairs
    tau_ref = 0.8 * params.tau_peak
    _, out, _ = simulate(params, "switching", tau_ref, 0.0, 60, theta0=theta_m)
    i_q = tau_ref / params.k_t
    V = params.R * i_q
    d_b = 0.5 - 0.75 * V / params.v_dc
    ripple_a = V * T * d_b / params.L_q
    expected = np.stack([ripple_a, ripple_a / 2, ripple_a / 2], axis=-1)
    assert np.allclose(out["duty"][-1, :, 0], 0.5 + 0.75 * V / params.v_dc, rtol=1e-3)
    assert np.allclose(out["i_abc_pp"][-1], expected, rtol=0.20)
    assert np.allclose(out["i_abc_pp"][-1], expected, rtol=0.01)


def test_switching_copper_loss_exceeds_averaged():
    """The PWM ripple adds copper loss: same mean currents, larger mean i^2. At 100 rad/s and
    low torque (ripple ~ 30 % of the current) without dead time, so that the means agree."""
    params = replace(PARAMS, dead_time=0.0)
    tau_ref = 0.1 * params.tau_peak
    _, avg, _ = simulate(params, "averaged", tau_ref, 100.0, 120)
    _, sw, _ = simulate(params, "switching", tau_ref, 100.0, 120)
    steady = slice(60, 120)
    assert np.allclose(sw["i_q"][steady].mean(0), avg["i_q"][steady].mean(0), rtol=2e-3)
    p_avg, p_sw = avg["p_cu"][steady].mean(0), sw["p_cu"][steady].mean(0)
    assert np.all(p_sw > p_avg)
    # the excess is the ripple's own loss: positive and of the ripple's size
    ripple_rms_sq = (sw["i_abc_pp"][steady].mean(0) ** 2 / 12).sum(axis=1) / 1.5
    assert np.all((p_sw - p_avg) < 3.0 * 1.5 * params.R * ripple_rms_sq)


def test_dead_time_voltage_error():
    """Zero speed, a steady current: with dead time the mean applied voltage differs from the
    command by -v_dc t_dead f_pwm sign(i_x) per leg, i.e. in alpha-beta by
    Clarke(-v_dc t_dead f_pwm sign(i_abc)), magnitude (4/3) v_dc t_dead f_pwm = 4.3 V --
    exactly, as long as no phase current changes sign within the period. Without dead time
    the SVPWM applies the command exactly on average."""
    rng = np.random.default_rng(6)
    # current vector at least pi/12 away from any phase current's zero crossing
    sector, offset = rng.integers(0, 6, N_AXES), rng.uniform(-1, 1, N_AXES) * np.pi / 12
    theta_e = np.pi / 2 + sector * np.pi / 3 + offset
    theta_m = theta_e / PARAMS.pole_pairs
    tau_ref = 0.6 * PARAMS.tau_peak
    V0 = PARAMS.v_dc * PARAMS.dead_time * PARAMS.f_pwm
    _, out, _ = simulate(PARAMS, "switching", tau_ref, 0.0, 150, theta0=theta_m)
    i_abc = out["i_abc"][-1]
    assert np.all(np.abs(i_abc) > 5 * out["i_abc_pp"][-1])  # no sign change within a period
    expected = pmsm.park(pmsm.clarke(-V0 * np.sign(i_abc)), theta_e)
    error = np.stack(
        [out["v_d"][-1] - out["v_d_cmd"][-1], out["v_q"][-1] - out["v_q_cmd"][-1]], axis=-1
    )
    assert np.allclose(np.linalg.norm(expected, axis=1), 4 / 3 * V0, rtol=1e-9)
    assert np.all(np.linalg.norm(error - expected, axis=1) < 1e-6 * 4 / 3 * V0)

    _, ideal, _ = simulate(
        replace(PARAMS, dead_time=0.0), "switching", tau_ref, 0.0, 3, theta0=theta_m
    )
    assert np.allclose(ideal["v_d"], ideal["v_d_cmd"], atol=1e-9 * PARAMS.v_dc)
    assert np.allclose(ideal["v_q"], ideal["v_q_cmd"], atol=1e-9 * PARAMS.v_dc)


def test_current_limit():
    """A torque request far beyond the peak gives i_q = tau_peak / k_t and tau_m = tau_peak."""
    _, out, _ = simulate(PARAMS, "averaged", 1e3 * PARAMS.tau_peak, 0.0, 80)
    assert np.allclose(out["i_q_ref"][-1], PARAMS.tau_peak / PARAMS.k_t, rtol=1e-12)
    assert np.allclose(out["i_q"][-1], PARAMS.i_max, rtol=1e-3)
    assert np.allclose(out["tau_m"][-1], PARAMS.tau_peak, rtol=1e-3)
    assert np.all(out["i_q"].max(axis=0) < 1.01 * PARAMS.i_max)
    _, neg, _ = simulate(PARAMS, "averaged", -1e3 * PARAMS.tau_peak, 0.0, 80)
    assert np.allclose(neg["tau_m"][-1], -PARAMS.tau_peak, rtol=1e-3)


def test_voltage_limit_and_anti_windup():
    """At a speed where the back-EMF takes 75 % of v_dc/sqrt(3), a peak-torque request
    saturates the voltage: the applied voltage sits on the limit (its mean over the period in
    the rotor frame is v_max sinc(w_e T/2)), i_q settles where the steady-state motor equations
    meet |v| = that limit, the integrators stay bounded, and when the request drops to 30 % of
    the reachable current the loop recovers without overshoot (< 2 % of the step)."""
    omega_m = 0.75 * PARAMS.v_max / (PARAMS.pole_pairs * PARAMS.psi)
    w_e = PARAMS.pole_pairs * omega_m
    v_limit = PARAMS.v_max * np.sinc(w_e * T / 2 / np.pi)
    n_rest, n_sat, n_low = 300, 300, 60
    high = [np.zeros(N_AXES)] * n_rest + [PARAMS.tau_peak] * n_sat
    samples, out, state = simulate(PARAMS, "averaged", high, omega_m, len(high))
    end = -1
    assert np.allclose(np.hypot(out["v_d_cmd"][end], out["v_q_cmd"][end]), v_limit, rtol=1e-9)
    # steady-state motor equations at the measured mean i_d with |v| = v_limit, solved for i_q
    i_d = out["i_d"][end]
    a = (w_e * PARAMS.L_q) ** 2 + PARAMS.R**2
    b = 2 * PARAMS.R * w_e * (PARAMS.L_d * i_d + PARAMS.psi) - 2 * PARAMS.R * w_e * PARAMS.L_q * i_d
    c = (PARAMS.R * i_d) ** 2 + (w_e * (PARAMS.L_d * i_d + PARAMS.psi)) ** 2 - v_limit**2
    i_q_reachable = (-b + np.sqrt(b**2 - 4 * a * c)) / (2 * a)
    assert np.all(i_q_reachable < 0.5 * PARAMS.i_max)  # really limited by the voltage
    assert np.allclose(out["i_q"][end], i_q_reachable, rtol=2e-3)
    bound = (PARAMS.R * PARAMS.i_max)[None, :, None]  # R i at the current limit
    assert np.all(np.abs(samples["integrator"]) <= bound)

    low_current = 0.3 * out["i_q"][end]
    low = [low_current * PARAMS.k_t] * n_low
    theta0 = 0.3 + omega_m * len(high) * T
    rec, _, _ = simulate(PARAMS, "averaged", low, omega_m, n_low, theta0=theta0, state=state)
    i_q = rec["i_dq"][:, :, 1]  # at the sampling instants: what the loop regulates
    step = i_q[0] - low_current
    assert np.all(step > 0.6 * i_q[0])
    assert np.all(low_current - i_q.min(axis=0) < 0.02 * step)  # no undershoot
    assert np.allclose(i_q[-1], low_current, rtol=0.01)


@pytest.mark.parametrize("fidelity", ["averaged", "switching"])
def test_energy_balance(fidelity):
    """Over each steady period: power in = copper loss + mechanical power tau_m omega_m +
    change of field energy, within 1 %. Power in is 1.5 (v_d i_d + v_q i_q) for the averaged
    inverter and the DC side v_dc i_dc (sum of leg connection x phase current) for the
    switching one."""
    omega_m = 100.0
    samples, out, state = simulate(PARAMS, fidelity, 0.5 * PARAMS.tau_peak, omega_m, 60)
    i_dq = np.concatenate([samples["i_dq"], state.i_dq[None]])
    d_field = np.diff(magnetic_energy(PARAMS, i_dq), axis=0) / T  # (N, n)
    p_in = out["p_dc"] if fidelity == "switching" else out["p_elec"]
    balance = out["p_cu"] + out["tau_m"] * omega_m + d_field
    steady = slice(30, 60)
    assert np.all(np.abs(p_in[steady] - balance[steady]) < 0.01 * np.abs(p_in[steady]))
    # the transient (field energy changing fast) balances as well
    assert np.all(np.abs(p_in[:30] - balance[:30]) < 0.01 * np.abs(p_in).max(axis=0))


def test_ideal_fidelity_is_a_limited_torque_source():
    state = pmsm.initial_state(PARAMS)
    tau_ref = np.array([1.0, -3.0, 100.0, -100.0, 0.5, 0.0])
    new, out = pmsm.drive_step(PARAMS, state, tau_ref, 0.1, 50.0, "ideal")
    assert new is state
    assert np.allclose(out.tau_m, np.clip(tau_ref, -PARAMS.tau_peak, PARAMS.tau_peak))
    assert np.allclose(out.p_elec, out.p_cu + out.tau_m * 50.0, rtol=1e-12)
    assert np.isclose(out.p_dc_total, out.p_dc.sum())


def test_inputs_are_checked():
    state = pmsm.initial_state(PARAMS)
    with pytest.raises(ValueError, match="fidelity: expected"):
        pmsm.drive_step(PARAMS, state, 0.0, 0.0, 0.0, "exact")
    with pytest.raises(ValueError, match=r"tau_m_ref: expected shape \(6,\)"):
        pmsm.drive_step(PARAMS, state, np.zeros(5), 0.0, 0.0)
    with pytest.raises(ValueError, match="omega_m: expected finite"):
        pmsm.drive_step(PARAMS, state, 0.0, 0.0, np.nan)
    with pytest.raises(ValueError, match=r"state.i_dq: expected shape \(6, 2\)"):
        pmsm.drive_step(PARAMS, replace(state, i_dq=np.zeros((6, 3))), 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="dead_time: expected"):
        replace(PARAMS, dead_time=1e-3)
    with pytest.raises(ValueError, match="L_q: expected shape"):
        replace(PARAMS, L_q=np.ones(5))
