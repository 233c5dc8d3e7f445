"""The compiled dynamics (C Newton-Euler, generated Euler-Lagrange closed form, C RK4) and the
compiled kinematics (C FK and closed-form IK) against their numpy references.

Tolerance: the two implementations evaluate the same equations in a different order, so they
differ by rounding only. Measured over these samples: dynamics <= 3e-15 relative to
max(1, |reference|), RK4 trajectories <= 4e-15 rad, FK <= 5e-16 m, IK <= 5e-14 rad (angles
shifted by 2 pi multiples); the issue's 1e-12 holds with a margin of 20x or more.
"""

from __future__ import annotations

import numpy as np
import pytest

import cosim.dynamics as dyn
from cosim import kinematics as K
from cosim.dynamics import compiled
from cosim.kinematics_compiled import compiled_kinematics
from cosim.robot import load_robot
from cosim.simulate import _rk4, simulate_forward
from cosim.trajectory import eq22_torque

TOL = 1e-12


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _states(n, seed=0):
    rng = np.random.default_rng(seed)
    return [
        (
            rng.uniform(-3, 3, 6),
            rng.uniform(-5, 5, 6),
            rng.uniform(-10, 10, 6),
            rng.uniform(-50, 50, 6),
        )
        for _ in range(n)
    ]


def _rel(a, b) -> float:
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / max(1.0, np.abs(b).max()))


@pytest.mark.parametrize("method", ["lagrange", "newton_euler"])
@pytest.mark.parametrize("armature, payload", [(False, True), (True, True), (False, False)])
def test_compiled_dynamics_equal_the_numpy_reference(robot, method, armature, payload):
    worst = 0.0
    for q, qd, qdd, tau in _states(60):
        for name, args in (
            ("forward_dynamics", (q, qd, tau)),
            ("inverse_dynamics", (q, qd, qdd)),
            ("mass_matrix", (q,)),
            ("gravity", (q,)),
            ("coriolis", (q, qd)),
        ):
            fn = getattr(dyn, name)
            ours = fn(
                robot, *args, method=method, armature=armature, payload=payload, compiled=True
            )
            ref = fn(robot, *args, method=method, armature=armature, payload=payload)
            worst = max(worst, _rel(ours, ref))
    assert worst <= TOL


def test_the_two_compiled_methods_agree_with_pinocchio(robot):
    """An independent third implementation: Pinocchio's ABA and RNEA."""
    for q, qd, qdd, tau in _states(30, seed=3):
        ref_fd = dyn.forward_dynamics(robot, q, qd, tau, armature=True)
        ref_id = dyn.inverse_dynamics(robot, q, qd, qdd, armature=True)
        for method in ("lagrange", "newton_euler"):
            assert (
                _rel(dyn.forward_dynamics(robot, q, qd, tau, method, True, compiled=True), ref_fd)
                <= 1e-10
            )  # ABA vs a Cholesky solve: measured 2e-13
            assert (
                _rel(dyn.inverse_dynamics(robot, q, qd, qdd, method, True, compiled=True), ref_id)
                <= TOL
            )


@pytest.mark.parametrize("method", ["lagrange", "newton_euler"])
def test_the_c_rk4_loop_is_the_python_loop(robot, method):
    """Same arithmetic in the same order: bit-identical to _rk4 on the same compiled dynamics,
    and within 1e-12 of the numpy reference dynamics (Eq. 22 torques, with armature)."""
    dt, n = 1e-3, 300

    def tau(t):
        return eq22_torque(t, 5.0, 2.0)

    t, q_c, qd_c = simulate_forward(
        robot, tau, n * dt, np.zeros(6), np.zeros(6), method, armature=True, dt=dt, compiled=True
    )
    qdd_c = dyn.forward_dynamics_function(robot, method, True, compiled=True)
    q_py, qd_py = _rk4(qdd_c, tau, np.zeros(6), np.zeros(6), dt, n, 1)
    assert np.array_equal(q_c, q_py) and np.array_equal(qd_c, qd_py)
    _, q_ref, _ = simulate_forward(
        robot, tau, n * dt, np.zeros(6), np.zeros(6), method, armature=True, dt=dt
    )
    assert np.abs(q_c - q_ref).max() <= TOL


def test_a_singular_mass_matrix_is_a_clear_error(robot):
    handle = dyn.compiled_handle(robot, "newton_euler")
    broken = compiled._model(robot, False, True)
    broken.mass[:] = [0.0] * 6
    broken.inertia[:] = [0.0] * 54
    handle_model, handle.model = handle.model, broken
    handle._model_ptr = compiled._P(compiled.ctypes.addressof(broken))
    try:
        with pytest.raises(ValueError, match="positive definite"):
            handle.forward_dynamics(np.zeros(6), np.zeros(6), np.zeros(6))
    finally:
        handle.model = handle_model
        handle._model_ptr = compiled._P(compiled.ctypes.addressof(handle_model))


def _poses(robot, n, seed=1):
    rng = np.random.default_rng(seed)
    qs = list(rng.uniform(robot.q_lower, robot.q_upper, (n, 6)))
    q_wrist = qs[0].copy()
    q_wrist[4] = 0.0  # wrist singular
    q_elbow = qs[1].copy()
    q_elbow[2] = -np.arctan2(robot.d[3], robot.a[3])  # arm stretched: elbow singular
    return qs + [q_wrist, q_elbow], rng


def test_compiled_fk_equals_the_reference(robot):
    ck = compiled_kinematics(robot)
    qs, _ = _poses(robot, 300)
    assert max(np.abs(ck.fk(q) - K.fk(robot, q)).max() for q in qs) <= TOL
    many = ck.fk_many(np.array(qs))
    assert max(np.abs(many[i] - K.fk(robot, q)).max() for i, q in enumerate(qs)) <= TOL


def test_compiled_ik_gives_the_references_solutions(robot):
    """Same branches, singular flags and angles (all 8 branches where they exist)."""
    ck = compiled_kinematics(robot)
    qs, rng = _poses(robot, 300)
    seen_branches, seen_singular = set(), set()
    for i, q in enumerate(qs):
        T = K.fk(robot, q)
        seed = rng.uniform(robot.q_lower, robot.q_upper) if i % 2 else None
        ref, ours = K.ik_closed_form(robot, T, seed), ck.ik_closed_form(T, seed)
        assert [s.branch for s in ours] == [s.branch for s in ref]
        assert [s.singular for s in ours] == [s.singular for s in ref]
        assert ours.n_candidates == ref.n_candidates
        for a, b in zip(ours, ref):
            assert np.abs(a.q - b.q).max() <= TOL
            assert np.abs(K.fk(robot, a.q) - T).max() <= 1e-9  # it reaches the pose
        seen_branches |= {s.branch for s in ours}
        seen_singular |= {f for s in ours for f in s.singular}
        if seed is not None:
            assert np.abs(ck.ik_nearest(T, seed) - K.ik(robot, T, seed).q).max() <= TOL
    assert seen_branches == set(K.ALL_BRANCHES)
    assert seen_singular == {"wrist", "elbow"}


def test_compiled_ik_many_is_ik_all(robot):
    ck = compiled_kinematics(robot)
    qs, rng = _poses(robot, 50, seed=4)
    T = np.array([K.fk(robot, q) for q in qs])
    seeds = rng.uniform(robot.q_lower, robot.q_upper, (len(qs), 6))
    q_many, branch_many, fits_many, count = ck.ik_many(T, seeds)
    for i in range(len(qs)):
        q_all, branch, fits = ck.ik_all(T[i], seeds[i])
        assert count[i] == len(q_all)
        assert np.array_equal(q_many[i, : count[i]], q_all)
        assert np.array_equal(branch_many[i, : count[i]], branch)
        assert np.array_equal(fits_many[i, : count[i]], fits)


def test_compiled_ik_of_an_unreachable_pose_gives_the_reason(robot):
    ck = compiled_kinematics(robot)
    T = np.eye(4)
    T[:3, 3] = [5.0, 0.0, 0.5]
    result = ck.ik_closed_form(T)
    assert not result.ok and result.reason == K.ik_closed_form(robot, T).reason
    with pytest.raises(ValueError, match="no inverse-kinematics solution"):
        ck.ik_nearest(T, np.zeros(6))


def test_inverse_dynamics_control_on_sampled_references_equals_the_scalar_path(robot):
    """Eq. 23 control: references and torques computed for all RK4 instants at once (compiled
    ID, vectorised profile) give the trajectory of the call-per-instant numpy path."""
    from cosim.simulate import simulate_inverse_dynamics_control
    from cosim.trajectory import eq23_profile, eq23_profiles

    theta0, thetar = np.zeros(6), np.deg2rad(np.full(6, 10.0))

    def q_ref(t):
        return eq23_profile(t, theta0, thetar, 2.0)

    def q_ref_many(times):
        return eq23_profiles(times, theta0, thetar, 2.0)

    for method in ("lagrange", "newton_euler", "pinocchio"):
        t, q, qr = simulate_inverse_dynamics_control(robot, q_ref, 0.3, method)
        t_c, q_c, qr_c = simulate_inverse_dynamics_control(
            robot, q_ref, 0.3, method, compiled=True, q_ref_many=q_ref_many
        )
        assert np.array_equal(t, t_c)
        assert np.abs(q_c - q).max() <= TOL and np.abs(qr_c - qr).max() <= TOL


def test_compiled_iterative_ik_follows_the_reference(robot):
    """Levenberg-Marquardt in C: along the paper's circle (seeded from the previous sample, as
    Table 2 runs it) the same iterations and q to 1e-12 (measured 9e-16); from cold seeds the
    same outcome, and the same pose error (stalls in a local minimum may be declared an
    iteration apart: the stall test is a rounding threshold); converged q to 1e-10 (measured
    1.3e-12, the LU of numpy against the Cholesky here)."""
    from cosim.trajectory import Circle

    ck = compiled_kinematics(robot)
    poses = Circle.from_paper(robot.paper).poses(np.arange(0, 2001, 10) * 1e-3)
    q = K.ik(robot, poses[0]).q
    for T in poses:
        ref, ours = K.ik_iterative(robot, T, q), ck.ik_iterative(T, q)
        assert ours.converged and ref.converged and ours.iterations == ref.iterations
        assert np.abs(ours.q - ref.q).max() <= TOL
        q = ref.q
    rng = np.random.default_rng(5)
    converged = 0
    for _ in range(100):
        T = K.fk(robot, rng.uniform(robot.q_lower, robot.q_upper))
        q0 = rng.uniform(robot.q_lower, robot.q_upper)
        ref, ours = K.ik_iterative(robot, T, q0), ck.ik_iterative(T, q0)
        assert ours.converged == ref.converged
        assert abs(ours.error - ref.error) <= 1e-9 * max(1.0, ref.error)
        if ref.converged:
            converged += 1
            assert np.abs(ours.q - ref.q).max() <= 1e-10
            assert np.abs(K.fk(robot, ours.q) - T).max() <= 1e-9
        else:
            assert ours.reason.split(" at")[0] == ref.reason.split(" at")[0]
    assert converged > 10


def test_the_arm_made_in_c_is_the_one_python_hands_over(robot):
    """cosim_arm_init (what a native unit builds from DH parameters) gives the arm that
    kinematics_compiled builds from cosim.kinematics' geometry, bit for bit, and refuses the
    arms the closed form does not cover, as cosim.kinematics._arm_geometry does."""
    import ctypes
    from dataclasses import replace

    from cosim.kinematics_compiled import _Arm, _arm, _library

    lib = _library()
    lib.cosim_arm_init.restype = ctypes.c_int

    def made_in_c(r):
        arm = _Arm()
        arrays = [
            np.ascontiguousarray(x, dtype=float)
            for x in (r.alpha, r.a, r.d, r.theta_offset, r.q_lower, r.q_upper)
        ]
        status = lib.cosim_arm_init(
            ctypes.byref(arm), *(a.ctypes.data_as(ctypes.c_void_p) for a in arrays)
        )
        return status, arm

    status, arm = made_in_c(robot)
    expected = _arm(robot)
    assert status == 0
    for name, _ in _Arm._fields_:
        ours, theirs = getattr(arm, name), getattr(expected, name)
        assert list(ours) == list(theirs) if isinstance(theirs, ctypes.Array) else ours == theirs, (
            name
        )
    twisted = replace(robot, alpha=robot.alpha + np.array([0, 0, 1e-9, 0, 0, 0]))
    offset_wrist = replace(robot, a=robot.a + np.array([0, 0, 0, 0, 0.01, 0]))
    no_upper_arm = replace(robot, a=robot.a * np.array([1, 1, 0, 1, 1, 1]))
    for bad, code, reason in (
        (twisted, 1, "twists"),
        (offset_wrist, 2, "spherical wrist"),
        (no_upper_arm, 3, "upper arm"),
    ):
        assert made_in_c(bad)[0] == code
        with pytest.raises(ValueError, match=reason):
            K._arm_geometry(bad)
