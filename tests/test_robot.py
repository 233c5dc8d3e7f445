"""Robot file loading: the paper's data comes through intact, and every bad file is named."""

import re

import numpy as np
import pinocchio as pin
import pytest
from ruamel.yaml import YAML

from cosim.robot import RobotFileError, default_robot_path, load_robot, pinocchio_model
from cosim.urdf import to_urdf


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def test_paper_table_1_and_eq_33(robot):
    """Table 1 (degrees, mm) and Eq. 33 reach the model in SI units."""
    assert np.allclose(np.rad2deg(robot.alpha), [0, -90, 0, -90, 90, -90])
    assert np.allclose(robot.a * 1000, [0, 150, 400, 100, 0, 0])
    assert np.allclose(robot.d * 1000, [500, 0, 0, 540, 0, 100])
    assert np.allclose(robot.gear_ratio, [80, 50, 50, 30, 30, 15])
    assert np.allclose(robot.friction.T_brk, 13.0) and np.allclose(robot.friction.T_C, 10.0)


def test_armature_is_reflected_rotor_inertia(robot):
    """Eq. 28: B_m = I_m n^2, and Pinocchio's M gains exactly that diagonal."""
    q = np.array([0.3, -0.4, 0.5, 0.2, -0.7, 1.1])
    m0, m1 = pinocchio_model(robot), pinocchio_model(robot, armature=True)
    M0 = pin.crba(m0, m0.createData(), q)
    M1 = pin.crba(m1, m1.createData(), q)
    M0, M1 = np.triu(M0) + np.triu(M0, 1).T, np.triu(M1) + np.triu(M1, 1).T
    assert np.allclose(M1 - M0, np.diag(robot.motors.J_m * robot.gear_ratio**2), atol=1e-14)


def test_payload_mass_adds_to_static_load(robot):
    """A payload of m kg at the flange raises the base joint-2 gravity torque by m g times
    the horizontal lever arm of the flange (a static balance independent of the model)."""
    q = np.array([0.0, -0.3, 0.4, 0.0, 0.5, 0.0])
    mass = 4.0
    m0 = pinocchio_model(robot)
    m1 = pinocchio_model(robot.with_payload(mass))
    d0, d1 = m0.createData(), m1.createData()
    g0 = pin.computeGeneralizedGravity(m0, d0, q)
    g1 = pin.computeGeneralizedGravity(m1, d1, q)
    pin.framesForwardKinematics(m0, d0, q)
    p_flange = d0.oMf[m0.getFrameId("flange")].translation
    axis2 = d0.oMi[2]
    lever = np.cross(axis2.rotation[:, 2], p_flange - axis2.translation)
    expected = -mass * lever @ robot.gravity  # tau = -(z x r) . (m gvec)
    assert np.isclose(g1[1] - g0[1], expected, rtol=1e-12)


def test_urdf_round_trip_same_mass_matrix(robot):
    """Pinocchio's URDF parser reading our URDF gives the same M(q), g(q) to 1e-12."""
    r = robot.with_payload(3.0, [0.01, 0.0, 0.03], np.diag([0.01, 0.01, 0.005]))
    ours = pinocchio_model(r)
    parsed = pin.buildModelFromXML(to_urdf(r))
    d_ours, d_parsed = ours.createData(), parsed.createData()
    rng = np.random.default_rng(1)
    for _ in range(200):
        q = rng.uniform(r.q_lower, r.q_upper)
        M_ours, M_parsed = pin.crba(ours, d_ours, q), pin.crba(parsed, d_parsed, q)
        assert np.abs(M_parsed - M_ours).max() <= 1e-12 * np.abs(M_ours).max()
        g_ours = pin.computeGeneralizedGravity(ours, d_ours, q)
        g_parsed = pin.computeGeneralizedGravity(parsed, d_parsed, q)
        assert np.abs(g_parsed - g_ours).max() <= 1e-12 * np.abs(g_ours).max()


def test_urdf_flange_frame_matches(robot):
    parsed = pin.buildModelFromXML(to_urdf(robot))
    ours = pinocchio_model(robot)
    q = np.array([0.1, -0.5, 0.7, 1.0, -0.4, 2.0])
    d_p, d_o = parsed.createData(), ours.createData()
    pin.framesForwardKinematics(parsed, d_p, q)
    pin.framesForwardKinematics(ours, d_o, q)
    T_p = d_p.oMf[parsed.getFrameId("flange")].homogeneous
    T_o = d_o.oMf[ours.getFrameId("flange")].homogeneous
    assert np.abs(T_p - T_o).max() < 1e-12


# ---- bad robot files: one test per kind, the message names the file, line and key ----------


def _write_modified(tmp_path, edit):
    yaml = YAML(typ="rt")
    document = yaml.load(default_robot_path().read_text())
    edit(document)
    path = tmp_path / "bad_robot.yaml"
    with path.open("w") as handle:
        yaml.dump(document, handle)
    return path


def _error_for(tmp_path, edit) -> str:
    path = _write_modified(tmp_path, edit)
    with pytest.raises(RobotFileError) as info:
        load_robot(path)
    message = str(info.value)
    assert "bad_robot.yaml" in message
    return message


def test_wrong_array_length(tmp_path):
    message = _error_for(tmp_path, lambda doc: doc["dh"]["a"].pop())
    assert re.search(r"bad_robot\.yaml:\d+: dh\.a: expected 6 values .* got 5", message)


def test_wrong_gear_ratio_count(tmp_path):
    message = _error_for(tmp_path, lambda doc: doc["gear_ratios"].append(10))
    assert "gear_ratios: expected 6 values" in message


def test_non_positive_mass(tmp_path):
    def edit(doc):
        doc["inertial"][2]["mass"] = 0.0

    message = _error_for(tmp_path, edit)
    assert re.search(r"inertial\[2\]\.mass: mass must be > 0", message)


def test_inertia_not_positive_definite(tmp_path):
    def edit(doc):
        doc["inertial"][1]["inertia"][0][0] = -0.01

    message = _error_for(tmp_path, edit)
    assert "inertial[1].inertia: inertia tensor is not positive definite" in message


def test_inertia_breaks_triangle_inequality(tmp_path):
    def edit(doc):
        doc["inertial"][4]["inertia"] = [[0.001, 0, 0], [0, 0.001, 0], [0, 0, 0.005]]

    message = _error_for(tmp_path, edit)
    assert "inertial[4].inertia: inertia tensor breaks the triangle inequality" in message


def test_unknown_key(tmp_path):
    def edit(doc):
        doc["motors"]["rotor_inertai"] = [1e-4] * 6

    message = _error_for(tmp_path, edit)
    assert re.search(r"bad_robot\.yaml:\d+: motors\.rotor_inertai: unknown key", message)


def test_unknown_top_level_key_line_number(tmp_path):
    path = tmp_path / "bad_robot.yaml"
    path.write_text(default_robot_path().read_text() + "\nsurprise: 1\n")
    with pytest.raises(RobotFileError) as info:
        load_robot(path)
    line = len(path.read_text().splitlines())
    assert f"bad_robot.yaml:{line}: surprise: unknown key" in str(info.value)


def test_missing_key(tmp_path):
    message = _error_for(tmp_path, lambda doc: doc["drive"].pop("pwm_frequency"))
    assert "drive.pwm_frequency: missing key" in message


def test_non_positive_gear_ratio(tmp_path):
    def edit(doc):
        doc["gear_ratios"][3] = 0

    assert "gear_ratios: gear ratios must be > 0" in _error_for(tmp_path, edit)


def test_unreadable_and_invalid_yaml(tmp_path):
    with pytest.raises(RobotFileError, match="cannot read robot file"):
        load_robot(tmp_path / "absent.yaml")
    path = tmp_path / "broken.yaml"
    path.write_text("dh: [1, 2\n")
    with pytest.raises(RobotFileError, match=r"broken.yaml:2: not valid YAML"):
        load_robot(path)
