"""Friction (Eqs. 24-26) and gear relations (Eqs. 27-31) against their analytic properties."""

import numpy as np
import pytest

from cosim import drivetrain
from cosim.friction import coulomb_viscous, friction_torque, stribeck
from cosim.robot import load_robot

T_BRK, W_BRK, T_C, F_V = 13.0, 0.1, 10.0, 0.001  # the paper, Section 4.1


def test_stribeck_bump_peaks_at_breakaway():
    """With T_C = f = 0 Eq. 25 is the Stribeck bump alone: its maximum is T_brk at w_brk
    (sqrt(2e) normalisation with w_St = sqrt(2) w_brk, Eq. 26)."""
    w = np.linspace(0.0, 1.0, 200001)
    tau, _ = stribeck(w, T_BRK, W_BRK, 0.0, 0.0)
    assert np.isclose(tau.max(), T_BRK, rtol=1e-9)
    assert abs(w[np.argmax(tau)] - W_BRK) < 1e-5


def test_stribeck_limits_and_symmetry():
    w = np.array([1e-4, 0.05, 0.1, 2.0, 50.0])
    tau, _ = stribeck(w, T_BRK, W_BRK, T_C, F_V)
    tau_neg, _ = stribeck(-w, T_BRK, W_BRK, T_C, F_V)
    assert np.allclose(tau_neg, -tau, atol=0)
    # far from zero speed: Coulomb plus viscous (Stribeck term ~ exp(-(50/0.141)^2) = 0)
    assert np.isclose(tau[-1], T_C + F_V * 50.0, rtol=1e-12)
    # breakaway torque at w_brk, within the tanh(10) and viscous contributions
    assert abs(tau[2] - T_BRK) < 1e-3
    # near zero the slope is set by the Coulomb threshold w_Coul = w_brk/10 (~1000 N*m*s/rad)
    _, slope0 = stribeck(0.0, T_BRK, W_BRK, T_C, F_V)
    expected = np.sqrt(2 * np.e) * (T_BRK - T_C) / (W_BRK * np.sqrt(2)) + T_C / (W_BRK / 10) + F_V
    assert np.isclose(slope0, expected, rtol=1e-12)


@pytest.mark.parametrize("model", ["coulomb_viscous", "stribeck"])
def test_slope_is_the_derivative(model):
    """The returned slope equals a central difference of the returned torque (O(h^2))."""
    friction = load_robot().friction
    w = np.linspace(-0.5, 0.5, 6) + 0.0123
    h = 1e-6
    _, slope = friction_torque(friction, w, model)
    tau_p, _ = friction_torque(friction, w + h, model)
    tau_m, _ = friction_torque(friction, w - h, model)
    assert np.allclose(slope, (tau_p - tau_m) / (2 * h), rtol=1e-6, atol=1e-6)


def test_coulomb_viscous_exact_and_smoothed():
    """Eq. 24: T_C sign(w) + f w; the tanh smoothing tends to it as w_Coul -> 0."""
    w = np.array([-2.0, -0.3, 0.0, 0.3, 2.0])
    exact, slope = coulomb_viscous(w, T_C, F_V)
    assert np.array_equal(exact, T_C * np.sign(w) + F_V * w) and np.all(slope == F_V)
    smooth, _ = coulomb_viscous(w, T_C, F_V, w_coul=1e-4)
    assert np.allclose(smooth, exact, atol=1e-12)


def test_friction_model_none_and_unknown():
    friction = load_robot().friction
    tau, slope = friction_torque(friction, np.ones(6), "none")
    assert not tau.any() and not slope.any()
    with pytest.raises(ValueError, match="unknown friction model 'lugre'"):
        friction_torque(friction, np.ones(6), "lugre")


def test_eq31_motor_side_equals_eq30_joint_side():
    """Eq. 31 (motor side) and Eq. 30 (joint side) are the same dynamics: tau_m = tau / n."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(6, 6))
    M = A @ A.T + 6 * np.eye(6)
    f, qdd = rng.normal(size=6), rng.normal(size=6)
    robot = load_robot()
    n, J_m = robot.gear_ratio, robot.motors.J_m
    B_m = drivetrain.reflected_inertia(J_m, n)
    tau_joint = (M + np.diag(B_m)) @ qdd + f  # Eq. 30
    tau_m = drivetrain.motor_side_torque(M, f, qdd, n, J_m)  # Eq. 31
    assert np.allclose(tau_m * n, tau_joint, rtol=1e-13, atol=1e-13)


def test_rigid_gear_power_balance():
    """Ideal rigid gear: motor power = joint power + friction loss; theta_m = n q."""
    robot = load_robot()
    tau_m = np.array([1.0, -2.0, 0.5, 0.3, -0.2, 0.1])
    q = np.linspace(-1, 1, 6)
    qd = np.array([0.5, -0.2, 0.05, 1.0, -1.0, 0.001])
    out = drivetrain.rigid(robot, tau_m, q, qd)
    assert np.allclose(out.theta_m, robot.gear_ratio * q) and np.allclose(
        out.omega_m, robot.gear_ratio * qd
    )
    assert np.allclose(tau_m * out.omega_m, out.tau_j * qd + out.tau_friction * qd, rtol=1e-13)
    _, slope = friction_torque(robot.friction, qd)
    assert np.array_equal(out.dtau_dqd, -slope) and not out.dtau_dq.any()


def test_gear_efficiency_never_creates_power():
    n, eta = 50.0, 0.8
    for tau_m, omega_m in [(2.0, 100.0), (2.0, -100.0), (-2.0, 100.0), (-2.0, -100.0)]:
        tau_j = drivetrain.joint_torque_from_motor(n, tau_m, eta, omega_m)
        p_motor, p_joint = tau_m * omega_m, tau_j * omega_m / n
        # motoring: joint receives eta * p_motor; generating: motor receives eta * p_joint
        if p_motor > 0:
            assert np.isclose(p_joint, eta * p_motor)
        else:
            assert np.isclose(p_motor, eta * p_joint)


def test_elastic_gear_static_balance():
    """At rest and in balance the spring carries the motor torque times n: windup = tau_j / k,
    and the motor-side acceleration is then zero (friction off)."""
    robot = load_robot()
    tau_m = np.array([3.0, -4.0, 2.0, 1.0, -1.0, 0.5])
    tau_j = robot.gear_ratio * tau_m
    q = np.linspace(-0.5, 0.5, 6)
    theta_m = robot.gear_ratio * (q + drivetrain.static_deflection(robot, tau_j))
    gear = drivetrain.ElasticGear.from_robot(robot, friction_model="none")
    accel, _, _, spring, _ = gear.rotor_accel(tau_m, theta_m, np.zeros(6), q, np.zeros(6))
    assert np.allclose(spring, tau_j, rtol=1e-12) and np.allclose(accel, 0.0, atol=1e-9)


def test_elastic_rotor_oscillates_at_its_natural_frequency():
    """Joint held still, friction off, damping off: the rotor is a mass-spring oscillator,
    theta_m(t) = A cos(w t) with w^2 = k / (n^2 J_m); the integrator follows it (ROS2 error
    O(h^2)) and halving the sub-step cuts the error about fourfold."""
    import dataclasses

    robot = load_robot()
    gear = dataclasses.replace(drivetrain.ElasticGear.from_robot(robot, "none"), d=np.zeros(6))
    w = np.sqrt(gear.k / (gear.n**2 * gear.J_m))
    theta0 = gear.n * 1e-3
    t_end = 0.01
    errors = []
    for substeps in (40, 80):
        theta, omega = theta0.copy(), np.zeros(6)
        for _ in range(10):
            theta, omega = gear.step(
                theta, omega, np.zeros(6), np.zeros(6), np.zeros(6), t_end / 10, substeps
            )
        errors.append(np.abs(theta - theta0 * np.cos(w * t_end)).max() / theta0.max())
    assert errors[0] < 2e-2
    assert 3.0 < errors[0] / errors[1] < 5.0


def test_elastic_step_keeps_the_sliding_balance():
    """Joint sliding at a constant speed v with the rotor in its sliding balance (windup
    (eta n tau_m - T_f(v)) / k, omega_m = n v) is an exact solution of the rotor's ODE; the
    rotor step, whose ODE depends on time through the joint's motion, stays on it to rounding
    (the non-autonomous ROS2). Stribeck friction, an efficiency below 1."""
    import dataclasses

    robot = load_robot()
    gear = dataclasses.replace(
        drivetrain.ElasticGear.from_robot(robot, "stribeck"), eta=np.full(6, 0.9)
    )
    v = np.array([2.5, -1.0, 0.3, 2.5, -2.5, 4.0])
    tau_m = np.array([1.0, -2.0, 0.5, 0.4, -0.3, 0.1])
    q0 = np.linspace(-0.5, 0.5, 6)
    tau_f, _ = friction_torque(gear.friction, v, "stribeck")
    windup = (gear.eta * gear.n * tau_m - tau_f) / gear.k
    for h, substeps in [(1e-4, 1), (1e-3, 3)]:
        theta, omega = gear.step(gear.n * (q0 + windup), gear.n * v, tau_m, q0, v, h, substeps)
        assert np.allclose(theta / gear.n - (q0 + v * h), windup, rtol=1e-9, atol=1e-15)
        assert np.allclose(omega, gear.n * v, rtol=1e-13, atol=0)


def two_mass_exact(gear, J_l, tau_m, t_end):
    """Rotor - spring/damper - link, friction off, tau_m constant, from static balance at rest:
    (q, qd) at t_end of the linear ODE, by the matrix exponential (eta = 1)."""
    from scipy.linalg import expm

    n, J_m, k, d = (float(x[0]) for x in (gear.n, gear.J_m, gear.k, gear.d))
    A = np.zeros((5, 5))  # x = [theta_m, omega_m, q, qd, 1]
    A[0, 1] = A[2, 3] = 1.0
    A[1] = [-k / n**2 / J_m, -d / n**2 / J_m, k / (n * J_m), d / (n * J_m), tau_m / J_m]
    A[3] = [k / (n * J_l), d / (n * J_l), -k / J_l, -d / J_l, 0.0]
    x = expm(A * t_end) @ np.array([n * n * tau_m / k, 0.0, 0.0, 0.0, 1.0])
    return x[2], x[3]


def two_mass_cosimulation(gear, J_l, tau_m, t_end, h):
    """The same system co-simulated like the master runs twin_ctc_elastic: each step the
    drivetrain (communication_step) with the link's state at the step's start, then the link
    over the step under the drivetrain's torque and slopes, tau_j + dtau_dq (q - q_s) +
    dtau_dqd (qd - qd_s) = k (theta_bar/n - q) + d (omega_bar/n - qd), integrated exactly (the
    mechanics' contract without its integration error)."""
    from scipy.linalg import expm

    n, k, d = float(gear.n[0]), float(gear.k[0]), float(gear.d[0])
    state = gear.static_balance(np.array([tau_m]), np.zeros(1), np.zeros(1))
    link = np.array([0.0, 0.0, 1.0])  # q, qd, 1
    for _ in range(round(t_end / h)):
        state = gear.communication_step(
            state, np.array([tau_m]), link[:1].copy(), link[1:2].copy(), h, 1
        )
        force = (k * state.theta_bar[0] / n + d * state.omega_bar[0] / n) / J_l
        A = np.array([[0.0, 1.0, 0.0], [-k / J_l, -d / J_l, force], [0.0, 0.0, 0.0]])
        link = expm(A * h) @ link
    return link[0], link[1]


def test_elastic_coupling_converges_at_second_order():
    """The wrist's gear (n 30, J_m 0.486e-4, k 1e4, d 10) between a motor at 0.5 N*m and a
    0.01 kg*m^2 link, co-simulated in the master's Gauss-Seidel order, against the exact
    solution: halving the step cuts the error in q and qd about fourfold (second order: the
    rotors take the impulse the linear prediction of the link missed, so the damper does not
    see the link's speed h/2 late, which alone is first order)."""
    one = lambda x: np.array([float(x)])  # noqa: E731
    gear = drivetrain.ElasticGear(
        one(30), one(1), one(0.486e-4), one(1e4), one(10.0), load_robot().friction, "none"
    )
    J_l, tau_m, t_end = 0.01, 0.5, 0.02
    q_ref, qd_ref = two_mass_exact(gear, J_l, tau_m, t_end)
    errors = []
    for h in (1e-4, 5e-5, 2.5e-5):
        q, qd = two_mass_cosimulation(gear, J_l, tau_m, t_end, h)
        errors.append((abs(q - q_ref), abs(qd - qd_ref)))
    errors = np.array(errors)
    assert errors[0, 0] < 5e-3 * abs(q_ref)
    assert np.all(errors[:-1] / errors[1:] > 3.4)
