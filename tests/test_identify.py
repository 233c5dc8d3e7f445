"""Identification on ground truth (issue 12's acceptance): a "true" robot that differs from
the shipped file (masses, centres of mass and inertias by up to 20 % and 1 cm, per-joint
friction unlike the shipped values) runs the twin_excitation scenario on the full twin
(encoder quantisation, averaged drives); `cosim identify`'s estimate from the recording's
encoder angles and motor currents alone is held against the truth:

- the joint torque the identified robot predicts on 300 random states that the excitation
  never visited, within 3 % RMS per joint of the true robot's;
- Coulomb and breakaway torques within 5 %, viscous coefficients within 0.002 N m s/rad;
- with 1 % current noise, the true base parameters within three reported standard deviations;
- the shipped robot's run gives the shipped values back (same bounds).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from ruamel.yaml import YAML

from cosim.app.locations import SCENARIO_DIR, build_stale_fmus, fmu_search
from cosim.friction import friction_torque
from cosim.app.identify_report import load_measurements
from cosim.identification.identify import identify
from cosim.identification.regressor import inverse_dynamics
from cosim.robot import default_robot_path, load_robot
from master.run import run_scenario

SCENARIO = SCENARIO_DIR / "twin_excitation.yaml"
TRUE_FRICTION = {  # per joint, unlike the shipped 10 / 13 N m, 0.1 rad/s, 0.001 N m s/rad
    "coulomb_torque": [8.0, 12.0, 6.0, 3.0, 2.5, 1.5],
    "breakaway_torque": [10.0, 15.0, 8.0, 4.0, 3.5, 2.0],
    "breakaway_velocity": [0.08, 0.12, 0.1, 0.06, 0.09, 0.15],
    "viscous_coefficient": [0.05, 0.08, 0.04, 0.02, 0.015, 0.01],
}
DRIVETRAIN_KEYS = {
    "coulomb_torque": "T_C",
    "breakaway_torque": "T_brk",
    "breakaway_velocity": "w_brk",
    "viscous_coefficient": "f_v",
}


def _true_robot_file(path: Path) -> Path:
    """The shipped file with each link's mass and inertia tensor scaled by 0.8..1.2 and its
    CoM moved by up to 1 cm per axis (seeded), and TRUE_FRICTION."""
    yaml = YAML()
    doc = yaml.load(default_robot_path().read_text())
    rng = np.random.default_rng(12)
    for link in doc["inertial"]:
        link["mass"] = float(link["mass"] * rng.uniform(0.8, 1.2))
        link["com"] = [float(c + rng.uniform(-0.01, 0.01)) for c in link["com"]]
        scale = rng.uniform(0.8, 1.2)
        link["inertia"] = [[float(v * scale) for v in row] for row in link["inertia"]]
    doc["name"] = "at_00011_true"
    for key, values in TRUE_FRICTION.items():
        doc["friction"][key] = values
    with open(path, "w") as handle:
        yaml.dump(doc, handle)
    return path


def _excitation_run(robot_file: Path | None, out: Path) -> Path:
    build_stale_fmus()
    overrides = []
    if robot_file is not None:
        robot = load_robot(robot_file)
        overrides.append(f"mechanics.robot_file={robot_file}")
        fr = robot.friction
        for name, values in (
            ("T_C", fr.T_C),
            ("T_brk", fr.T_brk),
            ("w_brk", fr.w_brk),
            ("f_v", fr.f_v),
        ):
            overrides.append(f"drivetrain.{name}=[{', '.join(repr(float(v)) for v in values)}]")
    summary = run_scenario(
        SCENARIO, out, overrides=overrides, fmu_search=fmu_search(), progress=False
    )
    assert summary.error is None, summary.error
    return out


@pytest.fixture(scope="module")
def true_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("identify")
    robot_file = _true_robot_file(folder / "true_robot.yaml")
    return load_robot(robot_file), _excitation_run(robot_file, folder / "true.mcap")


@pytest.fixture(scope="module")
def shipped_run(tmp_path_factory):
    return load_robot(), _excitation_run(None, tmp_path_factory.mktemp("shipped") / "run.mcap")


def _random_states(robot, count=300, seed=7):
    """States over the whole joint range, speeds to 2 rad/s, accelerations to 10 rad/s^2: the
    excitation keeps 10 degrees from every limit, stays below 4..10 rad/s^2, and passes any
    one point of its 12-dimensional (q, qd) space essentially never."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(robot.q_lower, robot.q_upper, size=(count, 6))
    qd = rng.uniform(-2.0, 2.0, size=(count, 6))
    qdd = rng.uniform(-10.0, 10.0, size=(count, 6))
    return q, qd, qdd


def _joint_torque(robot, q, qd, qdd):
    """What the joint needs: links and rotors (M(q) qdd + c + g + J_m n^2 qdd) and friction."""
    return inverse_dynamics(robot, q, qd, qdd) + friction_torque(robot.friction, qd)[0]


def _torque_error(truth, identified) -> np.ndarray:
    """RMS per joint of the identified robot's joint torque minus the true robot's on the
    random states, relative to the true torque's RMS."""
    q, qd, qdd = _random_states(truth)
    tau_true = _joint_torque(truth, q, qd, qdd)
    tau_id = _joint_torque(identified.robot, q, qd, qdd)
    return np.sqrt(np.mean((tau_id - tau_true) ** 2, axis=0)) / np.sqrt(
        np.mean(tau_true**2, axis=0)
    )


@pytest.fixture(scope="module")
def identified_true(true_run):
    truth, run = true_run
    prior = load_robot()  # the identification starts from the shipped file
    return truth, identify(load_measurements(run, prior), prior)


@pytest.fixture(scope="module")
def identified_shipped(shipped_run):
    shipped, run = shipped_run
    return shipped, identify(load_measurements(run, shipped), shipped)


@pytest.mark.parametrize("case", ["identified_true", "identified_shipped"])
def test_predicted_joint_torque_within_3_percent(case, request):
    truth, identified = request.getfixturevalue(case)
    relative = _torque_error(truth, identified)
    assert np.all(relative < 0.03), relative


@pytest.mark.parametrize("case", ["identified_true", "identified_shipped"])
def test_coulomb_and_breakaway_within_5_percent(case, request):
    truth, identified = request.getfixturevalue(case)
    fr, ft = identified.robot.friction, truth.friction
    assert np.all(np.abs(fr.T_C - ft.T_C) < 0.05 * ft.T_C), (fr.T_C, ft.T_C)
    assert np.all(np.abs(fr.T_brk - ft.T_brk) < 0.05 * ft.T_brk), (fr.T_brk, ft.T_brk)


@pytest.mark.parametrize("case", ["identified_true", "identified_shipped"])
def test_viscous_within_0_002(case, request):
    truth, identified = request.getfixturevalue(case)
    fr, ft = identified.robot.friction, truth.friction
    assert np.all(np.abs(fr.f_v - ft.f_v) < 0.002), fr.f_v - ft.f_v


def test_three_sigma_with_one_percent_current_noise(true_run):
    truth, run = true_run
    prior = load_robot()
    clean = load_measurements(run, prior)
    rng = np.random.default_rng(3)
    rms = np.sqrt(np.mean(clean.tau**2, axis=0))  # 1 % of each joint's RMS current
    noisy = replace(clean, tau=clean.tau + rng.normal(0.0, 0.01, clean.tau.shape) * rms)
    identified = identify(noisy, prior)
    beta_true = identified.base.of_robot(truth)
    z = (identified.estimate.beta - beta_true) / identified.estimate.beta_std
    assert np.all(np.abs(z) < 3.0), z


def test_written_file_loads_and_reproduces_the_estimate(identified_true, tmp_path):
    """The robot file written is valid (load_robot's checks: positive masses, positive
    definite tensors meeting the triangle inequality, friction lists of six) and its links
    give back the identified base parameters."""
    from cosim.identification.identify import write_robot_file
    from cosim.identification.regressor import BaseParameters

    _, identified = identified_true
    out = tmp_path / "robot_identified.yaml"
    write_robot_file(identified, default_robot_path(), out, "test")
    robot = load_robot(out)
    beta = BaseParameters.of(robot).E @ __import__(
        "cosim.identification.regressor", fromlist=["x"]
    ).inertial_parameters(robot)
    e = identified.estimate
    assert np.all(np.abs(beta - e.beta) < 3 * e.beta_std + 1e-6 * np.abs(e.beta))
    assert np.allclose(robot.friction.T_C, identified.robot.friction.T_C, rtol=1e-6)


def test_inverse_dynamics_counts_the_rotor_inertia_once():
    """M(q) qdd + c + g of the links (Pinocchio's crba and nonLinearEffects on the model
    without armature) plus J_m n^2 qdd from the motor data: the rotors' reflected inertia
    enters once (Pinocchio's rnea already adds the model's armature)."""
    import pinocchio as pin

    from cosim.robot import pinocchio_model

    robot = load_robot()
    links = pinocchio_model(robot, armature=False)
    data = links.createData()
    J_m, n = np.asarray(robot.motors.J_m, float), np.asarray(robot.gear_ratio, float)
    q, qd, qdd = _random_states(robot, count=20, seed=5)
    for k in range(len(q)):
        M = pin.crba(links, data, q[k])
        M = np.triu(M) + np.triu(M, 1).T
        expected = M @ qdd[k] + pin.nonLinearEffects(links, data, q[k], qd[k]) + J_m * n**2 * qdd[k]
        assert np.allclose(
            inverse_dynamics(robot, q[k], qd[k], qdd[k])[0], expected, rtol=1e-9, atol=1e-9
        )


def test_newey_west_gives_the_long_run_variance_of_correlated_scores():
    """For x_k = e_k + a e_(k-1) (e white, unit variance) the variance of the sum over K
    samples is K (1 + a)^2, not the K (1 + a^2) that white residuals would give; the Bartlett
    window over L lags takes 1/(L+1) of the lag-1 term off."""
    from cosim.identification.estimate import newey_west

    rng = np.random.default_rng(11)
    K, a, lags = 400_000, 0.5, 20
    e = rng.normal(size=K + 1)
    x = (e[1:] + a * e[:-1])[:, None]
    expected = 1.0 + a**2 + 2.0 * a * (1.0 - 1.0 / (lags + 1.0))
    assert abs(newey_west(x, lags)[0, 0] / K - expected) < 0.02 * expected
    assert abs(newey_west(x, 0)[0, 0] / K - (1.0 + a**2)) < 0.02 * (1.0 + a**2)


def test_a_robot_file_that_would_not_load_is_not_written(identified_true, tmp_path):
    """The last check before the outputs appear: the robot file is loaded under its temporary
    name; one that does not load (here a link's mass made negative) leaves no robot file,
    figure or JSON."""
    from argparse import Namespace
    from dataclasses import replace as swap

    from cosim.app.calibration_cli import _write_identified
    from cosim.robot import RobotFileError

    _, identified = identified_true
    links = list(identified.robot.links)
    links[2] = swap(links[2], mass=-1.0)
    broken = swap(identified, robot=swap(identified.robot, links=tuple(links)))
    args = Namespace(run="run.mcap", json=str(tmp_path / "id.json"))
    with pytest.raises(RobotFileError, match=r"robot\.yaml:\d+: inertial\[2\]\.mass"):
        _write_identified(
            broken,
            args,
            default_robot_path(),
            tmp_path / "robot.yaml",
            tmp_path / "robot_torque.png",
        )
    assert list(tmp_path.iterdir()) == []
    _write_identified(
        identified,
        args,
        default_robot_path(),
        tmp_path / "robot.yaml",
        tmp_path / "robot_torque.png",
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "id.json",
        "robot.yaml",
        "robot_torque.png",
    ]


def test_the_friction_speed_column_is_the_low_passed_encoder_speed(identified_true):
    """The friction columns are built at the full rate from the encoders' speed and low-passed
    like the torque (parallel filtering): the viscous column f_v's regressor is then the
    low-passed central difference of the raw angles, which is the central difference of the
    low-passed angles, ``Samples.qd``, computed the other way round (both operations linear,
    the filter's edges dropped). The Coulomb column has the speed's sign on every row used."""
    from cosim.identification.estimate import _Problem

    _, identified = identified_true
    samples, est = identified.samples, identified.estimate
    problem = _Problem(load_robot(), identified.base, samples)
    for j in range(6):
        rows = problem.rows[j]
        columns = problem.friction(j, est.w_brk[j])
        speed = samples.qd[rows, j]
        assert np.max(np.abs(columns[:, 2] - speed)) < 1e-9 * np.max(np.abs(speed)), j
        assert np.all(np.sign(columns[:, 1]) == np.sign(speed)), j


def test_standard_deviations_are_the_spread_under_correlated_noise(identified_true):
    """The reported standard deviations against the spread they stand for: the excitation
    run's torques plus AR(1) noise (correlation 0.5 between neighbouring samples, 20 times
    the clean fit's residual) are identified once; at that fit's breakaway speeds and weights
    the estimate is linear in the torque, so its spread over 300 further noise draws comes
    from the normal equations (solved here, not by the estimate's code). For AR(1) noise the
    Newey-West window of 9 lags recovers 87 % of the long-run variance (1 + 2 sum (1 - l/10)
    0.5^l over l = 1..9 against (1 + 0.5) / (1 - 0.5)): reported / spread about 0.93; white
    residuals' sandwich would give 0.58."""
    from dataclasses import replace as with_

    from scipy.signal import lfilter

    from cosim.identification.estimate import _Problem, estimate

    _, identified = identified_true
    samples, base, prior = identified.samples, identified.base, load_robot()
    K, rho = len(samples.t), 0.5
    scale = 20.0 * identified.estimate.sigma
    rng = np.random.default_rng(5)

    def noise(draws):
        white = rng.normal(size=(draws, K, 6)) * np.sqrt(1.0 - rho**2)
        return lfilter([1.0], [1.0, -rho], white, axis=1) * scale

    est = estimate(prior, base, with_(samples, tau=samples.tau + noise(1)[0]))
    p = _Problem(prior, base, samples)
    r = p.r
    F = [p.friction(j, est.w_brk[j]) for j in range(6)]
    A = np.zeros((r + 18, r + 18))
    for j in range(6):
        X = np.zeros((len(p.rows[j]), r + 18))
        X[:, :r], X[:, r + 3 * j : r + 3 * j + 3] = p.Y[j], F[j]
        A += X.T @ X / est.sigma[j] ** 2
    thetas = []
    for n in noise(300):
        b = np.zeros(r + 18)
        for j, rows in enumerate(p.rows):
            b[:r] += p.Y[j].T @ n[rows, j] / est.sigma[j] ** 2
            b[r + 3 * j : r + 3 * j + 3] += F[j].T @ n[rows, j] / est.sigma[j] ** 2
        thetas.append(np.linalg.solve(A, b))
    spread = np.std(thetas, axis=0)
    reported = np.concatenate([est.beta_std, est.T_C_std, est.f_v_std])
    truth = np.concatenate([spread[:r], spread[r + 1 :: 3], spread[r + 2 :: 3]])
    ratio = reported / truth
    assert 0.8 < np.median(ratio) < 1.1
