"""Kinematics: FK and Jacobian against Pinocchio and finite differences, ZYZ against scipy,
closed-form IK against FK (every branch) and against the iterative solver, the paper's circle."""

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from cosim.kinematics import (
    ALL_BRANCHES,
    Branch,
    fk,
    frame_poses,
    ik,
    ik_closed_form,
    ik_iterative,
    jacobian,
    nearest_solution,
    pose_from_xyz_zyz,
    pose_to_xyz_zyz,
    rotation_log,
    rotation_to_zyz,
    select_branch,
    zyz_to_rotation,
)
from cosim.robot import load_robot, pinocchio_model
from cosim.trajectory import Circle

N_RANDOM_POSES = 1000
# A pose reproduced to this (m, and rotation-matrix entries) is the same pose (acceptance).
POSE_TOL = 1e-10
# Joint angles recovered from a pose are conditioned like 1/|sin theta5| and 1/|sin psi|; for
# uniform samples those stay above ~1e-4, so rounding (1e-16) gives < 1e-11 rad.
ANGLE_TOL = 1e-9


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def random_q(robot):
    rng = np.random.default_rng(20240611)
    return rng.uniform(robot.q_lower, robot.q_upper, size=(N_RANDOM_POSES, 6))


def _wrapped(dq):
    return (np.asarray(dq) + np.pi) % (2 * np.pi) - np.pi


def _pose_diff(T1, T2):
    """(position error m, max rotation-matrix entry error)."""
    return np.linalg.norm(T1[:3, 3] - T2[:3, 3]), np.abs(T1[:3, :3] - T2[:3, :3]).max()


# --------------------------------------------------------------------------------------------
# FK and Jacobian
# --------------------------------------------------------------------------------------------


def test_fk_and_frames_match_pinocchio(robot, random_q):
    model = pinocchio_model(robot)
    data = model.createData()
    frame_ids = [model.getFrameId(f"link{i}") for i in range(1, 7)]
    flange = model.getFrameId("flange")
    for q in random_q[:200]:
        pin.framesForwardKinematics(model, data, q)
        poses = frame_poses(robot, q)
        assert poses.shape == (7, 4, 4)
        assert np.array_equal(poses[0], np.eye(4))
        for i, fid in enumerate(frame_ids):
            assert np.abs(poses[i + 1] - data.oMf[fid].homogeneous).max() <= 1e-12
        assert np.abs(fk(robot, q) - data.oMf[flange].homogeneous).max() <= 1e-12


def test_jacobian_matches_pinocchio_and_finite_differences(robot, random_q):
    model = pinocchio_model(robot)
    data = model.createData()
    flange = model.getFrameId("flange")
    h = 1e-5  # central differences: truncation ~h^2/6 |f'''| ~ 2e-11, rounding ~eps/h ~ 2e-11
    for q in random_q[:50]:
        J = jacobian(robot, q)
        J_pin = pin.computeFrameJacobian(model, data, q, flange, pin.LOCAL_WORLD_ALIGNED)
        assert np.abs(J - J_pin).max() <= 1e-12
        J_fd = np.empty((6, 6))
        for j in range(6):
            step = np.zeros(6)
            step[j] = h
            T_plus, T_minus = fk(robot, q + step), fk(robot, q - step)
            J_fd[:3, j] = (T_plus[:3, 3] - T_minus[:3, 3]) / (2 * h)
            # angular velocity: rotation vector of R+ R-^T over 2h (scipy, independent log)
            dR = T_plus[:3, :3] @ T_minus[:3, :3].T
            J_fd[3:, j] = Rotation.from_matrix(dR).as_rotvec() / (2 * h)
        assert np.abs(J - J_fd).max() <= 1e-9


# --------------------------------------------------------------------------------------------
# Rotations
# --------------------------------------------------------------------------------------------


def test_zyz_matches_scipy_intrinsic_euler():
    rng = np.random.default_rng(1)
    for alpha, beta, gamma in rng.uniform([-np.pi, 0, -np.pi], [np.pi, np.pi, np.pi], (200, 3)):
        R_ref = Rotation.from_euler("ZYZ", [alpha, beta, gamma]).as_matrix()
        assert np.abs(zyz_to_rotation(alpha, beta, gamma) - R_ref).max() <= 1e-15 * 4
        a, b, g = rotation_to_zyz(R_ref)
        assert abs(b - beta) <= 1e-12 and np.abs(_wrapped([a - alpha, g - gamma])).max() <= 1e-12


def test_zyz_round_trip_every_rotation_including_singular():
    rng = np.random.default_rng(2)
    rotations = list(Rotation.random(300, random_state=3).as_matrix())
    for alpha, gamma in rng.uniform(-np.pi, np.pi, (30, 2)):
        for beta in (0.0, np.pi, 1e-15, 1e-13, 1e-9, np.pi - 1e-13, np.pi - 1e-9):
            rotations.append(zyz_to_rotation(alpha, beta, gamma))
    for R in rotations:
        a, b, g = rotation_to_zyz(R)
        assert 0.0 <= b <= np.pi and -np.pi < a <= np.pi and -np.pi < g <= np.pi
        assert np.abs(zyz_to_rotation(a, b, g) - R).max() <= 1e-14


def test_zyz_singular_convention_alpha_zero():
    rng = np.random.default_rng(4)
    for alpha, gamma in rng.uniform(-np.pi, np.pi, (50, 2)):
        a, b, g = rotation_to_zyz(zyz_to_rotation(alpha, 0.0, gamma))
        assert a == 0.0 and b == 0.0 and abs(_wrapped(g - (alpha + gamma))) <= 1e-15 * 8
        a, b, g = rotation_to_zyz(zyz_to_rotation(alpha, np.pi, gamma))
        # Rz(a) Ry(pi) Rz(g) = Ry(pi) Rz(g - a): only gamma - alpha is defined
        assert a == 0.0 and b == np.pi and abs(_wrapped(g - (gamma - alpha))) <= 1e-15 * 8
    # the paper's circle orientation, (0, 180, 180) deg -> diag(1, -1, -1), comes back unchanged
    R = zyz_to_rotation(0.0, np.pi, np.pi)
    assert np.abs(R - np.diag([1.0, -1.0, -1.0])).max() <= 1e-15
    a, b, g = rotation_to_zyz(np.diag([1.0, -1.0, -1.0]))
    assert (a, b, g) == (0.0, np.pi, np.pi)


def test_pose_xyz_zyz_round_trip():
    p, zyz = np.array([0.6, -0.1, 0.5]), np.array([0.3, 2.0, -1.2])
    T = pose_from_xyz_zyz(p, zyz)
    assert np.array_equal(T[3], [0, 0, 0, 1]) and np.array_equal(T[:3, 3], p)
    p2, zyz2 = pose_to_xyz_zyz(T)
    assert np.array_equal(p2, p) and np.abs(zyz2 - zyz).max() <= 1e-14


def test_rotation_log_matches_scipy_near_zero_and_pi():
    rng = np.random.default_rng(5)
    axes = rng.normal(size=(60, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = [1e-12, 1e-6, 1e-4, 0.3, 2.0, np.pi - 1e-4, np.pi - 1e-7, np.pi - 1e-10]
    for axis in axes:
        for angle in angles:
            omega = angle * axis
            R = Rotation.from_rotvec(omega).as_matrix()
            got = rotation_log(R)
            # the rotation vector is ill-conditioned near pi (sign flips); compare rotations too
            assert np.abs(Rotation.from_rotvec(got).as_matrix() - R).max() <= 1e-14
            if angle < np.pi - 1e-6:
                assert np.abs(got - omega).max() <= 1e-14


# --------------------------------------------------------------------------------------------
# Closed-form IK
# --------------------------------------------------------------------------------------------


def test_closed_form_every_branch_reproduces_the_pose(robot, random_q):
    """>= 1000 random reachable poses: every solution is a solution, the generator is found."""
    reach = robot.a[2] + np.hypot(robot.a[3], robot.d[3])  # a2 + |elbow -> wrist centre|
    fold = abs(robot.a[2] - np.hypot(robot.a[3], robot.d[3]))
    for q in random_q:
        T = fk(robot, q)
        result = ik_closed_form(robot, T)
        assert result.ok and result.reason == ""
        branches = [sol.branch for sol in result]
        assert len(set(branches)) == len(branches) and set(branches) <= set(ALL_BRANCHES)
        for sol in result:
            dp, dR = _pose_diff(fk(robot, sol.q), T)
            assert dp <= POSE_TOL and dR <= POSE_TOL
            assert np.all(sol.q >= robot.q_lower) and np.all(sol.q <= robot.q_upper)
        gaps = [np.abs(_wrapped(sol.q - q)).max() for sol in result]
        assert min(gaps) <= ANGLE_TOL
        # 4 solutions with the shoulder in front; the 4 reaching over backwards exist exactly
        # when the wrist centre is within the arm's reach of the mirrored joint-2 axis
        frames = frame_poses(robot, q)
        wrist_centre = frames[4, :3, 3]
        o2 = frames[2, :3, 3]
        mirrored_shoulder = np.array([-o2[0], -o2[1], o2[2]])  # joint 1 turned by pi
        d_back = np.linalg.norm(wrist_centre - mirrored_shoulder)
        assert result.n_candidates == (8 if fold <= d_back <= reach else 4)


def test_branch_flags_match_the_geometry(robot, random_q):
    for q in random_q[:200]:
        result = ik_closed_form(robot, fk(robot, q))
        by_branch = {sol.branch: sol for sol in result}
        for sol in result:
            frames = frame_poses(robot, sol.q)
            o1, o2, o3, wc = (frames[i, :3, 3] for i in (1, 2, 3, 4))
            x1 = frames[1, :3, 0]
            assert (sol.shoulder == "front") == ((wc - o1) @ x1 > 0)
            # arm plane: u = horizontal towards the wrist centre, w = up
            e = wc[:2] / np.linalg.norm(wc[:2])
            uw = [np.array([p[:2] @ e, p[2]]) for p in (o2, o3, wc)]
            s, el, w = uw
            cross = (w - s)[0] * (el - s)[1] - (w - s)[1] * (el - s)[0]
            assert (sol.elbow == "up") == (cross > 0)
            assert (sol.wrist == "noflip") == (np.sin(sol.q[4]) >= 0)
            partner = by_branch.get(
                sol.branch._replace(wrist="flip" if sol.wrist == "noflip" else "noflip")
            )
            if partner is not None:  # Ry(a + pi) Rz(-b) Ry(c + pi) = Ry(a) Rz(b) Ry(c)
                flipped = sol.q + np.array([0, 0, 0, np.pi, 0, np.pi])
                flipped[4] = -sol.q[4]
                assert np.abs(_wrapped(partner.q - flipped)).max() <= 1e-12


def test_select_branch_nearest_and_ik(robot, random_q):
    rng = np.random.default_rng(6)
    for q in random_q[:100]:
        T = fk(robot, q)
        result = ik_closed_form(robot, T)
        seed = q + rng.normal(scale=0.01, size=6)
        best = nearest_solution(result, seed)
        assert np.abs(_wrapped(best.q - q)).max() <= ANGLE_TOL
        chosen = select_branch(result, *best.branch)
        assert len(chosen) == 1 and chosen[0] is best
        assert len(select_branch(result, shoulder=best.shoulder)) == sum(
            sol.shoulder == best.shoulder for sol in result
        )
        nearest = ik(robot, T, q_seed=seed)
        assert np.abs(nearest.q - q).max() <= ANGLE_TOL  # representation nearest the seed
        assert np.abs(ik(robot, T, branch=best.branch).q - best.q).max() == 0.0
    with pytest.raises(ValueError, match="expected elbow"):
        select_branch(result, elbow="middle")


def test_joint6_representation_follows_the_seed(robot):
    """Joint 6 (+-350 deg) can reach the same pose as q6 and q6 - 2 pi: the seed decides."""
    q = np.array([0.2, -1.0, 0.5, 0.3, 0.8, np.deg2rad(300.0)])
    T = fk(robot, q)
    near_300 = ik(robot, T, q_seed=q, branch=ik(robot, T, q_seed=q).solutions[0].branch)
    assert abs(near_300.q[5] - q[5]) <= ANGLE_TOL
    near_minus_60 = ik(robot, T, q_seed=np.zeros(6), branch=near_300[0].branch)
    assert abs(near_minus_60.q[5] - (q[5] - 2 * np.pi)) <= ANGLE_TOL


def test_wrist_singularity_takes_theta4_from_the_seed(robot):
    q = np.array([0.3, -1.2, 0.4, 0.7, 0.0, -0.5])
    T = fk(robot, q)
    seed = np.array([0.3, -1.2, 0.4, 0.2, 0.0, 0.0])
    result = ik_closed_form(robot, T, q_seed=seed)
    sol = select_branch(result, *nearest_solution(result, q).branch)[0]
    assert "wrist" in sol.singular
    assert sol.q[3] == 0.2 and abs(sol.q[4]) <= 1e-15  # theta4 = seed, theta5 = 0
    assert abs(_wrapped(sol.q[3] + sol.q[5] - (q[3] + q[5]))) <= 1e-12  # only the sum matters
    for s in result:
        dp, dR = _pose_diff(fk(robot, s.q), T)
        assert dp <= POSE_TOL and dR <= POSE_TOL


def test_shoulder_singularity_takes_theta1_from_the_seed(robot):
    """Wrist centre on the joint-1 axis: theta1 is free; front uses the seed, back seed + pi."""
    T = pose_from_xyz_zyz([0.0, 0.0, 1.0 + robot.d[5]], [0.0, 0.0, 0.0])  # z6 up
    seed = np.array([0.3, 0, 0, 0, 0, 0])
    result = ik_closed_form(robot, T, q_seed=seed)
    assert result.ok
    for sol in result:
        assert "shoulder" in sol.singular
        expected_q1 = 0.3 if sol.shoulder == "front" else 0.3 - np.pi
        assert abs(sol.q[0] - expected_q1) <= 1e-15
        dp, dR = _pose_diff(fk(robot, sol.q), T)
        assert dp <= POSE_TOL and dR <= POSE_TOL


@pytest.mark.filterwarnings("error")  # no NaN / arccos warnings from inside numpy
def test_unreachable_pose_gives_a_reason(robot):
    far = pose_from_xyz_zyz([2.0, 0.5, 0.5], [0.0, np.pi, 0.0])
    result = ik_closed_form(robot, far)
    assert not result.ok and len(result) == 0 and not result and result.n_candidates == 0
    assert "from the shoulder" in result.reason and "reach is 0.9492 m" in result.reason
    with pytest.raises(ValueError, match="reach"):
        _ = result.q
    assert not ik(robot, far, q_seed=np.zeros(6)).ok
    # reachable by the arm, but every solution needs joint 1 outside a narrowed range
    from dataclasses import replace

    narrow = replace(
        robot, q_lower=np.r_[-0.1, robot.q_lower[1:]], q_upper=np.r_[0.1, robot.q_upper[1:]]
    )
    T = fk(robot, np.array([1.5, -1.0, 0.5, 0.3, 0.8, 0.1]))
    blocked = ik_closed_form(narrow, T)
    assert not blocked.ok and blocked.n_candidates == 8 and "joint limits" in blocked.reason
    # a branch that is not available says so
    circle_start = Circle.from_paper(robot.paper).pose(0.0)
    none_back = ik(robot, circle_start, branch=Branch("back", "up", "noflip"))
    assert not none_back.ok and "shoulder=back" in none_back.reason


def test_input_checks(robot):
    with pytest.raises(ValueError, match=r"expected T of shape \(4, 4\)"):
        ik_closed_form(robot, np.eye(3))
    with pytest.raises(ValueError, match="rotation matrix"):
        ik_closed_form(robot, np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(ValueError, match=r"expected q of shape \(6,\)"):
        fk(robot, np.zeros(5))
    with pytest.raises(ValueError, match="finite"):
        jacobian(robot, np.full(6, np.nan))


# --------------------------------------------------------------------------------------------
# The paper's circle (Eqs. 3-4) at 1 ms
# --------------------------------------------------------------------------------------------


def test_paper_circle_followed_continuously(robot):
    circle = Circle.from_paper(robot.paper)
    # Section 2.4: centre (600, 0, 500) mm, r = 100 mm, ZYZ (0, 180, 180) deg, T = 2 s
    assert np.allclose(circle.center, [0.6, 0.0, 0.5]) and circle.radius == 0.1
    assert np.allclose(circle.zyz, np.deg2rad([0, 180, 180])) and circle.T == 2.0
    dt = 1e-3
    times = np.arange(0, 2001) * dt
    q_prev = ik(robot, circle.pose(0.0), branch=Branch("front", "up", "noflip")).q
    branch = Branch("front", "up", "noflip")
    worst_p, worst_R, worst_step, worst_second_order = 0.0, 0.0, 0.0, 0.0
    for t in times[1:]:
        T = circle.pose(t)
        sol = nearest_solution(ik_closed_form(robot, T, q_seed=q_prev), q_prev)
        assert sol.branch == branch
        dp, dR = _pose_diff(fk(robot, sol.q), T)
        worst_p, worst_R = max(worst_p, dp), max(worst_R, dR)
        # continuity: the joint step is the Jacobian's first-order answer to the pose step
        dx = np.r_[T[:3, 3] - fk(robot, q_prev)[:3, 3], np.zeros(3)]
        dq_lin = np.linalg.solve(jacobian(robot, q_prev), dx)
        step = sol.q - q_prev
        worst_step = max(worst_step, np.abs(step).max())
        worst_second_order = max(worst_second_order, np.abs(step - dq_lin).max())
        q_prev = sol.q
    assert worst_p <= 1e-9 and worst_R <= 1e-9
    # peak flange speed r * 2 * 2 pi / T = 0.63 m/s -> 0.63 mm per ms: small joint steps whose
    # deviation from the linear prediction is second order (~ step^2)
    assert worst_step <= 5e-3
    assert worst_second_order <= 10 * worst_step**2
    assert np.abs(_wrapped(q_prev - ik(robot, circle.pose(0.0), branch=branch).q)).max() <= 1e-9


# --------------------------------------------------------------------------------------------
# Iterative IK
# --------------------------------------------------------------------------------------------


def test_iterative_converges_from_nearby_seed(robot, random_q):
    rng = np.random.default_rng(7)
    for q in random_q[:30]:
        T = fk(robot, q)
        q0 = np.clip(q + rng.normal(scale=0.05, size=6), robot.q_lower, robot.q_upper)
        res = ik_iterative(robot, T, q0)
        assert res.converged and res.error <= 1e-10 and res.iterations < 50
        dp, dR = _pose_diff(fk(robot, res.q), T)
        assert dp <= 1e-10 and dR <= 1e-10
        assert np.abs(res.q - q).max() <= 1e-6  # the same local solution it started next to


@pytest.mark.filterwarnings("error")
def test_iterative_reports_failure_for_unreachable_pose(robot):
    res = ik_iterative(
        robot, pose_from_xyz_zyz([2.0, 0.0, 0.5], [0, np.pi, 0]), np.zeros(6), max_iter=100
    )
    assert not res.converged and res.reason and res.iterations <= 100
    assert res.error > 2.0 - 1.3  # at least the distance beyond the reach (~1.05 m from base)
    assert np.all(np.isfinite(res.q))
    assert np.all(res.q >= robot.q_lower) and np.all(res.q <= robot.q_upper)


def test_iterative_solutions_are_among_the_closed_form_ones(robot, random_q):
    """Completeness: whatever the iterative solver finds from random seeds is a closed-form
    solution (the two methods share only fk)."""
    rng = np.random.default_rng(8)
    for q in random_q[:4]:
        T = fk(robot, q)
        closed = ik_closed_form(robot, T)
        found = 0
        for q0 in rng.uniform(robot.q_lower, robot.q_upper, size=(15, 6)):
            res = ik_iterative(robot, T, q0)
            if not res.converged:
                continue
            found += 1
            gaps = [np.abs(_wrapped(sol.q - res.q)).max() for sol in closed]
            assert min(gaps) <= 1e-8
        assert found >= 1
