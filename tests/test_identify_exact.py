"""Identification on data computed exactly from a known robot, without a simulation: the
shipped excitation's Fourier series (cosim/app/scenarios/twin_excitation.yaml) gives the joint
angles, Pinocchio's ``rnea`` on the true robot (links and rotors) plus the Stribeck law of
cosim.friction gives the joint torque, recorded as the drives record it: motor currents
``i_q = tau / (k_t n eta)`` whose sample at t_k stands for the period ending at t_k (the
torque at t_k - dt/2), and motor angles ``theta_m = n q``. Nothing is noisy, so what
identification gets wrong is its own error: the true torque and friction come back to a few
parts in 1e5 (the filter's and central differences' errors)."""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from ruamel.yaml import YAML

from cosim.app.locations import SCENARIO_DIR
from cosim.excitation import FourierSeries
from cosim.friction import friction_torque
from cosim.identification.data import MeasurementError, measurements_of, prepare
from cosim.identification.identify import identify, write_robot_file
from cosim.robot import Friction, default_robot_path, load_robot, pinocchio_model


def _shipped_excitation() -> FourierSeries:
    """The Fourier series of the shipped excitation (twin_excitation.yaml's controller: its
    frequency in Hz, a and b as six rows of five, in rad/s), about q = 0."""
    scenario = YAML(typ="safe").load((SCENARIO_DIR / "twin_excitation.yaml").read_text())
    p = scenario["units"]["controller"]["parameters"]
    a, b = (np.reshape(p[key], (6, 5)) for key in ("fourier_a", "fourier_b"))
    return FourierSeries(2.0 * np.pi * p["fourier_frequency"], np.zeros(6), a, b)


TRUE_FRICTION = Friction(  # per joint, unlike the shipped 13 / 10 N m, 0.1 rad/s, 0.001
    "stribeck",
    T_brk=np.array([10.0, 15.0, 8.0, 4.0, 3.5, 2.0]),
    w_brk=np.array([0.08, 0.12, 0.1, 0.06, 0.09, 0.15]),
    T_C=np.array([8.0, 12.0, 6.0, 3.0, 2.5, 1.5]),
    f_v=np.array([0.05, 0.08, 0.04, 0.02, 0.015, 0.01]),
)
DT = 1e-3  # s, the drives' and encoders' rate
DURATION = 20.0  # s, two periods of the series


def _true_robot():
    """The shipped robot with each link's mass and tensor scaled by 0.8..1.2 and its CoM moved
    by up to 1 cm per axis (seeded), and TRUE_FRICTION."""
    shipped = load_robot()
    rng = np.random.default_rng(4)
    links = tuple(
        replace(
            link,
            mass=link.mass * rng.uniform(0.8, 1.2),
            com=link.com + rng.uniform(-0.01, 0.01, 3),
            inertia=link.inertia * rng.uniform(0.8, 1.2),
        )
        for link in shipped.links
    )
    return replace(shipped, links=links, friction=TRUE_FRICTION)


def _joint_torque(robot, q, qd, qdd):
    """Links and rotors by Pinocchio's rnea (the model's armature is J_m n^2) plus friction."""
    model = pinocchio_model(robot, armature=True)
    data = model.createData()
    rigid = np.array([pin.rnea(model, data, q[k], qd[k], qdd[k]) for k in range(len(q))])
    return rigid + friction_torque(robot.friction, qd)[0]


def _recording(robot, duration=DURATION, dt=DT):
    """(t, motor angles, motor currents) as the twin's drives and encoders record them."""
    series = _shipped_excitation()
    t = np.arange(0.0, duration + dt / 2, dt)
    q = series(t)[0]
    tau = _joint_torque(robot, *series(t - dt / 2))  # the period that ends at t
    i_q = tau / (robot.motors.k_t * robot.gear_ratio * robot.gear_efficiency)
    return t, q * robot.gear_ratio, i_q


def _measurements(robot, t, theta_m, i_q, torques_kept=slice(None)):
    """The recording's measurements, of only the torque samples ``torques_kept``."""
    t_tau, i_q = t[torques_kept], i_q[torques_kept]
    return measurements_of(
        "exact.mcap", robot, (t, {"theta_m": theta_m}), None, (t_tau, {"i_q": i_q}), None, None
    )


@pytest.fixture(scope="module")
def truth():
    return _true_robot()


@pytest.fixture(scope="module")
def identified(truth):
    prior = load_robot()  # the identification starts from the shipped file
    return identify(_measurements(truth, *_recording(truth)), prior)


def _unseen_states(robot, count=200, seed=7):
    rng = np.random.default_rng(seed)
    q = rng.uniform(robot.q_lower, robot.q_upper, size=(count, 6))
    qd = rng.uniform(-2.0, 2.0, size=(count, 6))
    qdd = rng.uniform(-10.0, 10.0, size=(count, 6))
    return q, qd, qdd


def test_the_true_joint_torque_comes_back_on_states_never_visited(truth, identified):
    """The identified robot's torque (its links through Pinocchio, its friction through the
    Stribeck law) against the true robot's, per joint RMS relative to the true torque's."""
    states = _unseen_states(truth)
    tau_true = _joint_torque(truth, *states)
    tau_identified = _joint_torque(identified.robot, *states)
    relative = np.sqrt(np.mean((tau_identified - tau_true) ** 2, axis=0)) / np.sqrt(
        np.mean(tau_true**2, axis=0)
    )
    assert np.all(relative < 1e-4), relative


def test_the_true_friction_comes_back(identified):
    fr = identified.robot.friction
    assert np.allclose(fr.T_C, TRUE_FRICTION.T_C, rtol=0, atol=1e-3), fr.T_C
    assert np.allclose(fr.T_brk, TRUE_FRICTION.T_brk, rtol=0, atol=1e-3), fr.T_brk
    assert np.allclose(fr.f_v, TRUE_FRICTION.f_v, rtol=0, atol=1e-3), fr.f_v
    assert np.allclose(fr.w_brk, TRUE_FRICTION.w_brk, rtol=1e-3, atol=0), fr.w_brk
    assert fr.model == "stribeck"


def test_the_written_robot_file_gives_the_same_torque(truth, identified, tmp_path):
    """Written to 7 significant figures and loaded again (load_robot's checks), the file's
    robot predicts what the identified robot predicts (the payload is in link 6 now). The
    file goes where it is asked to, folders that are not there yet made."""
    out = tmp_path / "identified" / "robots" / "robot_identified.yaml"
    write_robot_file(identified, default_robot_path(), out, "exact data")
    written = load_robot(out)
    assert written.payload.mass == 0.0
    states = _unseen_states(truth, count=50, seed=9)
    tau_file = _joint_torque(written, *states)
    tau_identified = _joint_torque(identified.robot, *states)
    assert np.allclose(tau_file, tau_identified, rtol=1e-5, atol=1e-6 * np.abs(tau_file).max())


def _joint_angles(robot, t, theta_m, i_q):
    """The angles as a channel's q gives them (an imported log's joint encoders, no
    quantisation), the torque from the motor currents."""
    return measurements_of(
        "exact.mcap",
        robot,
        None,
        (t, {"q": theta_m / robot.gear_ratio}),
        (t, {"i_q": i_q}),
        None,
        None,
    )


def test_the_samples_are_the_kept_rate_and_the_edges_dropped(truth):
    """prepare at its 100 Hz cut-off on 1 kHz data: every 5th sample (twice the cut-off), none
    within 0.25 s of either end; the filtered angle, speed and acceleration of the smooth
    series (harmonics up to 0.5 Hz, far inside the band) are the series' own at those times,
    and so is the torque, read half a period earlier than its sample's time: off by RMS
    at most 3e-4 of its own RMS (the filtered friction is not the friction of the filtered
    speed at reversals), where a torque read at its own time is off by up to 3e-3."""
    t, theta_m, i_q = _recording(truth, duration=4.0)
    m = _joint_angles(truth, t, theta_m, i_q)
    assert m.sources == {"q": "q as recorded", "tau": "i_q * k_t * n * eta (motor currents)"}
    samples = prepare(m)
    assert np.allclose(np.diff(samples.t), 5 * DT)
    assert samples.t[0] == pytest.approx(0.25) and samples.t[-1] <= 4.0 - 0.25 + 1e-9
    assert samples.t[-1] > 4.0 - 0.25 - 5 * DT
    series = _shipped_excitation()
    q, qd, qdd = series(samples.t)
    assert np.allclose(samples.q, q, rtol=0, atol=1e-7)
    assert np.allclose(samples.qd, qd, rtol=0, atol=1e-5)
    assert np.allclose(samples.qdd, qdd, rtol=0, atol=1e-3)
    tau = _joint_torque(truth, q, qd, qdd)
    rms = np.sqrt(np.mean((samples.tau - tau) ** 2, axis=0)) / np.sqrt(np.mean(tau**2, axis=0))
    assert np.all(rms < 5e-4), rms


def _effort(truth, t, theta_m, tau):
    """The joint torque as an imported log's efforts give it (tau_j as recorded)."""
    return measurements_of(
        "exact.mcap", truth, (t, {"theta_m": theta_m}), None, None, None, (t, {"tau_j": tau})
    )


@pytest.mark.parametrize(
    "change, expected",
    [
        (lambda t, th, i: (t[:99], th[:99], i[:99]), "99 samples; identification needs >= 100"),
        (
            lambda t, th, i: (np.where(t > 1.0, t + DT / 2, t), th, i),
            "the samples are not evenly spaced (steps 0.001 .. 0.0015 s)",
        ),
    ],
)
def test_a_recording_that_is_no_uniform_six_joint_series_is_refused(truth, change, expected):
    t, theta_m, i_q = change(*_recording(truth, duration=2.0))
    with pytest.raises(MeasurementError) as refused:
        _measurements(truth, t, theta_m, i_q)
    assert str(refused.value) == f"exact.mcap: {expected}"


def test_angles_or_efforts_of_five_joints_are_refused(truth):
    t, theta_m, i_q = _recording(truth, duration=2.0)
    tau = i_q * truth.motors.k_t * truth.gear_ratio * truth.gear_efficiency
    assert _effort(truth, t, theta_m, tau).sources["tau"] == "tau_j as recorded"
    with pytest.raises(MeasurementError) as refused:
        _effort(truth, t, theta_m, tau[:, :5])
    assert str(refused.value) == "exact.mcap: expected 6 joint torques, got shape (2001, 5)"
    q = theta_m / truth.gear_ratio
    with pytest.raises(MeasurementError) as refused:
        measurements_of(
            "exact.mcap", truth, None, (t, {"q": q[:, :5]}), (t, {"i_q": i_q}), None, None
        )
    assert str(refused.value) == "exact.mcap: expected 6 joint angles, got shape (2001, 5)"


def test_a_cut_off_at_or_above_nyquist_is_refused(truth):
    t, theta_m, i_q = _recording(truth, duration=1.0, dt=5e-3)  # Nyquist 100 Hz
    m = _measurements(truth, t, theta_m, i_q)
    with pytest.raises(MeasurementError, match=r"cut-off 100.0 Hz is above the Nyquist "):
        prepare(m)
    assert len(prepare(m, cutoff_hz=99.0).t) > 0


def test_standard_deviations_are_those_of_the_correlated_noise_added(truth):
    """The exact samples' torque plus AR(1) noise (correlation 0.5 between neighbouring
    samples, 1e-3 of each joint's RMS torque): at the estimate's breakaway speeds and weights
    the estimate is linear in the torque, theta = A^-1 W^T e (W the weighted regressor), so
    its covariance is A^-1 W^T C W A^-1 with the noise's own covariance C (s_j^2 0.5^|k-l|,
    summed here to the lag where 0.5^l is 1e-9). Newey-West's 9 lags (for 3900 samples)
    recover 1 + 2 sum (1 - l/10) 0.5^l (l = 1..9) = 2.61 of the long-run variance's
    (1 + 0.5) / (1 - 0.5) = 3: reported / true about sqrt(0.87) = 0.93; the white residuals'
    A^-1 alone would give sqrt(1/3) = 0.58."""
    from scipy.signal import lfilter

    from cosim.identification.estimate import _Problem, estimate
    from cosim.identification.regressor import BaseParameters

    prior = load_robot()
    base = BaseParameters.of(prior)
    samples = prepare(_measurements(truth, *_recording(truth)))
    K, rho = len(samples.t), 0.5
    scale = 1e-3 * np.sqrt(np.mean(samples.tau**2, axis=0))
    white = np.random.default_rng(5).normal(size=(K, 6)) * np.sqrt(1.0 - rho**2)
    noise = lfilter([1.0], [1.0, -rho], white, axis=0) * scale
    est = estimate(prior, base, replace(samples, tau=samples.tau + noise))

    p = _Problem(prior, base, samples)
    r = p.r
    A = np.zeros((r + 18, r + 18))
    B = np.zeros((r + 18, r + 18))  # W^T C W
    stacked = []
    for j, rows in enumerate(p.rows):
        W = np.zeros((K, r + 18))  # joint j's weighted rows on the whole grid (0 if unused)
        W[rows, :r] = p.Y[j]
        W[rows, r + 3 * j : r + 3 * j + 3] = p.friction(j, est.w_brk[j])
        W /= est.sigma[j]
        A += W.T @ W
        V = W * scale[j] / est.sigma[j]  # the weighted noise's standard deviation
        B += V.T @ V
        for lag in range(1, 31):
            G = V[lag:].T @ V[:-lag]
            B += rho**lag * (G + G.T)
        stacked.append(W[rows])
    # the condition number reported: of the weighted regressor with unit-norm columns
    stacked = np.vstack(stacked)
    unit = stacked / np.linalg.norm(stacked, axis=0)
    assert est.condition_number == pytest.approx(np.linalg.cond(unit), rel=1e-6)
    A_inv = np.linalg.inv(A)
    cov = A_inv @ B @ A_inv
    std = np.sqrt(np.diag(cov))
    T_brk_std = [
        np.sqrt(cov[r + 3 * j : r + 3 * j + 2, r + 3 * j : r + 3 * j + 2].sum()) for j in range(6)
    ]
    reported = np.concatenate([est.beta_std, est.T_C_std, est.f_v_std, est.T_brk_std])
    true = np.concatenate([std[:r], std[r + 1 :: 3], std[r + 2 :: 3], T_brk_std])
    ratio = reported / true
    assert 0.85 < np.median(ratio) < 1.0, np.median(ratio)
    assert np.all((ratio > 0.7) & (ratio < 1.2)), ratio


def test_the_friction_columns_times_the_friction_parameters_are_the_stribeck_law():
    """regressor.friction_columns (the excitation design's conditioning) against
    cosim.friction's law: rows sample after sample, joint j's three columns (T_brk - T_C, T_C,
    f_v) at 3 j .. 3 j + 2, zero elsewhere."""
    from cosim.identification.regressor import friction_columns

    fr = TRUE_FRICTION
    qd = np.random.default_rng(2).uniform(-1.0, 1.0, size=(40, 6))
    columns = friction_columns(qd, fr.w_brk)
    assert columns.shape == (40 * 6, 18)
    theta = np.column_stack([fr.T_brk - fr.T_C, fr.T_C, fr.f_v]).ravel()
    expected = friction_torque(fr, qd)[0]
    assert np.allclose((columns @ theta).reshape(40, 6), expected, rtol=1e-12, atol=1e-12)
    for j in range(6):
        own = np.zeros(18, bool)
        own[3 * j : 3 * j + 3] = True
        assert np.all(columns[j::6, ~own] == 0.0), j
        assert np.array_equal(columns[j::6, 3 * j + 2], qd[:, j]), j


def test_the_drives_torque_estimate_gives_the_same_samples_as_the_currents(truth):
    """tau_m = k_t i_q (the drives' estimate): the joint torque n eta tau_m of either source."""
    t, theta_m, i_q = _recording(truth, duration=2.0)
    from_currents = _measurements(truth, t, theta_m, i_q)
    tau_m = i_q * truth.motors.k_t
    from_estimate = measurements_of(
        "exact.mcap", truth, (t, {"theta_m": theta_m}), None, None, (t, {"tau_m": tau_m}), None
    )
    assert from_estimate.sources["tau"] == "tau_m * n * eta (drive torque estimate)"
    assert np.allclose(from_estimate.tau, from_currents.tau, rtol=1e-12, atol=1e-12)
    assert np.allclose(from_estimate.q, from_currents.q, rtol=0, atol=0)


def test_a_recording_too_short_for_the_unknowns_is_refused_with_what_it_needs(truth):
    """0.2 s at 1 kHz: prepare drops 0.25 s at each end and leaves no sample; 36 base
    parameters and 3 friction parameters per joint are 54 unknowns, at 200 samples/s (twice
    the 100 Hz cut-off) 0.27 s, so 0.77 s with the edges."""
    with pytest.raises(MeasurementError) as refused:
        identify(_measurements(truth, *_recording(truth, duration=0.2)), load_robot(), "x.mcap")
    assert str(refused.value) == (
        "x.mcap: 0.2 s of data leave 0 samples after dropping 0.25 s at each end (the filter's "
        "edges); identification has 54 unknowns and needs as many samples, 0.27 s at 200 "
        "samples/s: record at least 0.77 s"
    )


def test_the_full_parameters_are_named_link_by_link_from_1():
    """Pinocchio's dynamic-parameter order per link, links 1..6 (docs/calibration.md)."""
    from cosim.identification.regressor import parameter_names

    names = parameter_names()
    assert len(names) == 60
    assert names[:3] == ["m[1]", "mc_x[1]", "mc_y[1]"]
    assert names[9] == "I_zz[1]" and names[10] == "m[2]" and names[-1] == "I_zz[6]"


def test_base_parameters_known_exactly_keep_a_prior_that_meets_them():
    """Standard deviations of 0 (base parameters known exactly) and a prior whose base
    parameters they are: the consistent set is the prior itself (its residual is 0 from the
    start), not a division by zero."""
    from cosim.identification.consistent import consistent_parameters, is_consistent
    from cosim.identification.regressor import BaseParameters, inertial_parameters

    prior = load_robot()
    base = BaseParameters.of(prior)
    phi_prior = inertial_parameters(prior)
    beta = base.E @ phi_prior
    phi = consistent_parameters(base.E, beta, np.zeros_like(beta), phi_prior)
    assert is_consistent(phi)
    assert np.allclose(phi, phi_prior, rtol=1e-9, atol=1e-12)


def test_an_estimate_of_a_joint_with_9_usable_samples_is_refused(truth):
    """Three friction unknowns per joint need rows to spare: fewer than 10 usable samples of a
    joint are refused by the estimate itself (identify's check_joints refuses them first)."""
    from cosim.identification.estimate import estimate
    from cosim.identification.regressor import BaseParameters

    prior = load_robot()
    samples = prepare(_measurements(truth, *_recording(truth, duration=4.0)))
    resolved = samples.resolved.copy()
    resolved[np.flatnonzero(resolved[:, 5])[9:], 5] = False  # joint 6: 9 samples left
    with pytest.raises(ValueError, match="a joint barely moves in this recording"):
        estimate(prior, BaseParameters.of(prior), replace(samples, resolved=resolved))


def test_the_base_parameters_do_not_depend_on_the_regressor_s_scale(monkeypatch):
    """Which columns of the regressor are independent is a property of its column space:
    Y and 2**-30 Y (torques in other units; a power of two scales floating point exactly)
    have the same base parameters and dependencies, and as many as numpy's SVD rank of Y."""
    from cosim.identification import regressor as module

    robot = load_robot()
    base = module.BaseParameters.of(robot)
    true_regressor = module.regressor
    rng = np.random.default_rng(1)  # the states BaseParameters.of draws (its seed 1)
    q = rng.uniform(robot.q_lower, robot.q_upper, size=(60, 6))
    qd, qdd = rng.uniform(-3, 3, size=(2, 60, 6))
    assert len(base.independent) == np.linalg.matrix_rank(true_regressor(robot, q, qd, qdd))
    monkeypatch.setattr(module, "regressor", lambda *args: 2.0**-30 * true_regressor(*args))
    scaled = module.BaseParameters.of(robot)
    assert np.array_equal(scaled.independent, base.independent)
    assert np.array_equal(scaled.dependent, base.dependent)
    assert np.array_equal(scaled.K, base.K)


@pytest.mark.parametrize(
    "kept, expected",
    [
        (slice(0, 1), "1 torque sample(s); a series needs two or more"),
        (slice(0, 1001), "the torques cover 0 s to 1 s, the angles 0 s to 2 s"),
        (slice(3, None), "the torques cover 0.003 s to 2 s, the angles 0 s to 2 s"),
    ],
)
def test_torques_that_leave_out_angle_samples_are_refused(truth, kept, expected):
    """np.interp holds the first or last torque over the times a torque series leaves out: a
    series of one sample, or one that ends (starts) more than a period before (after) the angles
    is refused with both spans (2 s of angles at 1 ms; the torques cut by hand), and no numpy
    warning reaches the user on the way."""
    import warnings

    t, theta_m, i_q = _recording(truth, duration=2.0)
    with warnings.catch_warnings(), pytest.raises(MeasurementError, match=re.escape(expected)):
        warnings.simplefilter("error")
        _measurements(truth, t, theta_m, i_q, kept)


def test_torques_within_a_period_of_the_angles_ends_are_taken(truth):
    """The drives' torque of the last period is sampled at the run's last time like the angles:
    torques that end or start one sample inside the angles' span are still taken."""
    t, theta_m, i_q = _recording(truth, duration=2.0)
    for kept in (slice(0, -1), slice(1, None)):
        measured = _measurements(truth, t, theta_m, i_q, kept)
        assert measured.tau.shape == (len(t), 6)


def test_a_reversal_leaves_out_the_samples_within_two_cut_off_periods():
    """A joint reversing at t = 1 s (q = cos(pi t), so qd = -pi sin(pi t)): its speed is
    below MIN_SPEED = 0.02 rad/s where pi^2 |t - 1| < 0.02, at the 1 kHz samples 0.998 s to
    1.002 s (pi sin(0.002 pi) = 0.0197; at 0.003 s 0.0296). Two periods of the 100 Hz
    cut-off either side are 20 samples: the joint is unresolved from 0.978 s to 1.022 s, of
    the kept samples (every 5th) 0.980 s to 1.020 s. The other joints move at 1 rad/s."""
    from cosim.identification.data import Measurements

    t = np.arange(0.0, 2.0 + DT / 2, DT)
    q = np.column_stack([np.cos(np.pi * t)] + [t + k for k in range(5)])
    samples = prepare(Measurements(t, q, np.zeros_like(q), {}))
    unresolved = np.round(samples.t[~samples.resolved[:, 0]], 6)
    assert unresolved.tolist() == np.round(np.arange(0.980, 1.0201, 0.005), 6).tolist()
    assert samples.resolved[:, 1:].all()


def test_the_rank_check_draws_speeds_and_accelerations_in_plus_minus_3(monkeypatch):
    """BaseParameters.of takes its random states with qd and qdd in +-3 (rad/s, rad/s^2; its
    docstring): which columns its pivoted QR keeps as independent depends on the states, so
    the range is part of what the base parameters are (the excitation's condition number and
    the report's names are of them). Of 60 x 6 uniform draws on [-3, 3], the largest is
    below 2.8 with probability (5.8/6)^360 = 5e-6 (so is the smallest above -2.8); on the
    mutated [-4, 3], none is below -3 with probability (6/7)^360 = 1e-24."""
    from cosim.identification import regressor as module

    seen = []
    true_regressor = module.regressor

    def recorded(robot, q, qd, qdd):
        seen.append((qd, qdd))
        return true_regressor(robot, q, qd, qdd)

    monkeypatch.setattr(module, "regressor", recorded)
    module.BaseParameters.of(load_robot())
    ((qd, qdd),) = seen
    for states in (qd, qdd):
        assert -3.0 <= states.min() < -2.8 and 2.8 < states.max() <= 3.0


def test_the_condition_number_is_the_largest_over_the_smallest_singular_value(monkeypatch):
    """cond(W) = s_max / s_min of W with unit-norm columns. By hand: unit columns (1, 0, 0),
    (c, s, 0), (0, 0, 1) with c = 0.8, s = 0.6 have the Gram matrix [[1, c, 0], [c, 1, 0],
    [0, 0, 1]], eigenvalues 1 + c, 1, 1 - c: singular values 3/sqrt(5), 1, 1/sqrt(5) and
    cond 3 (the middle one would give 3/sqrt(5)). Given with the columns scaled by 0.5, 7 and
    -2 (the scaling is undone), as the base columns of a regressor with no friction columns."""
    from types import SimpleNamespace

    from cosim.identification import regressor as module

    W = np.array([[1.0, 0.8, 0.0], [0.0, 0.6, 0.0], [0.0, 0.0, 1.0]]) * [0.5, 7.0, -2.0]
    monkeypatch.setattr(module, "regressor", lambda robot, q, qd, qdd: None)
    monkeypatch.setattr(module, "friction_columns", lambda qd, w_brk: np.zeros((3, 0)))
    base = SimpleNamespace(columns=lambda Y: W)
    kappa = module.condition_number(base, None, None, None, None, w_brk=0.0)
    assert kappa == pytest.approx(3.0, rel=1e-12)
