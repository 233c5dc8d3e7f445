"""Forward simulation (Sections 3.3-3.4): the three dynamics methods give the same trajectories,
RK4 converges at 4th order, energy is conserved, and inverse-dynamics control tracks exactly."""

import numpy as np
import pinocchio as pin
import pytest

from cosim.robot import load_robot, pinocchio_model
from cosim.simulate import simulate_forward, simulate_inverse_dynamics_control
from cosim.trajectory import eq22_torque, eq23_profile

METHODS = ("lagrange", "newton_euler", "pinocchio")


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def eq22_runs(robot, armature, t_end, dt):
    """Eq. 22 (5 N*m sine, period 2 s on every joint) from rest, one run per method."""
    zero = np.zeros(6)
    return {
        m: simulate_forward(
            robot, eq22_torque, t_end, zero, zero, method=m, armature=armature, dt=dt
        )
        for m in METHODS
    }


def max_pairwise_difference(runs):
    qs = [q for _, q, _ in runs.values()]
    return max(np.abs(a - b).max() for i, a in enumerate(qs) for b in qs[i + 1 :])


def test_eq22_with_armature_three_methods_agree_over_4_s(robot):
    """With the reflected rotor inertias the motion is tame: agreement to 1e-9 rad for 4 s."""
    runs = eq22_runs(robot, armature=True, t_end=4.0, dt=1e-3)
    assert max_pairwise_difference(runs) <= 1e-9
    t, q, _ = runs["pinocchio"]
    assert t[-1] == 4.0 and q.shape == (4001, 6)


def test_eq22_ideal_three_methods_agree_over_first_second(robot):
    """The paper's ideal case (no gears): the free wrist spins up to ~8000 rad/s and the motion
    is chaotic later, but over the first second the three models agree to 1e-9 rad."""
    runs = eq22_runs(robot, armature=False, t_end=1.0, dt=2e-4)
    assert max_pairwise_difference(runs) <= 1e-9
    # the wrist really spins: q6 ~ tau0 T / (pi I6) ~ thousands of rad (no loss of the test's bite)
    assert runs["pinocchio"][1][-1, 5] > 1000.0


def test_rk4_converges_at_fourth_order(robot):
    """Global error against a tight DOP853 run falls as dt^4 (Eq. 22 with armature, 1 s)."""
    zero = np.zeros(6)
    _, q_ref, _ = simulate_forward(
        robot,
        eq22_torque,
        1.0,
        zero,
        zero,
        armature=True,
        dt=1e-3,
        integrator="dop853",
        rtol=1e-13,
        atol=1e-13,
    )
    errors = []
    for dt in (1e-3, 5e-4):
        _, q, _ = simulate_forward(robot, eq22_torque, 1.0, zero, zero, armature=True, dt=dt)
        errors.append(np.abs(q[-1] - q_ref[-1]).max())
    order = np.log2(errors[0] / errors[1])
    assert 3.5 < order < 4.5, (errors, order)
    assert errors[0] < 1e-7


def total_energy(robot, armature):
    """T + U from Pinocchio's energy routines (+ ½ B_m qd² of the rotors, Eq. 29)."""
    model = pinocchio_model(robot)
    data = model.createData()
    B_m = robot.armature if armature else np.zeros(6)

    def energy(q, qd):
        return (
            pin.computeKineticEnergy(model, data, q, qd)
            + pin.computePotentialEnergy(model, data, q)
            + 0.5 * B_m @ qd**2
        )

    return energy


@pytest.mark.parametrize("armature", [False, True], ids=["ideal", "armature"])
@pytest.mark.parametrize("method", METHODS)
def test_free_motion_conserves_energy(robot, method, armature):
    """No torque, gravity on, no friction: T + U constant (up to the RK4 error, ~dt^4)."""
    q0 = np.array([0.3, -0.8, 0.6, 0.4, -0.7, 0.2])
    qd0 = np.array([1.0, -1.0, 1.5, 2.0, -2.0, 3.0])
    _, q, qd = simulate_forward(
        robot, lambda t: np.zeros(6), 0.5, q0, qd0, method=method, armature=armature, dt=1e-3
    )
    energy = total_energy(robot, armature)
    E = np.array([energy(a, b) for a, b in zip(q, qd)])
    assert np.abs(E - E[0]).max() <= 1e-7 * abs(E[0])
    assert np.abs(qd).max() > 10.0  # it did move (the arm falls and swings)


@pytest.mark.parametrize("method_id", METHODS)
def test_inverse_dynamics_control_tracks_eq23(robot, method_id):
    """Section 3.4: Eq. 23 (0 -> 10 deg on every joint in T = 2 s); torques from inverse dynamics
    drive the Pinocchio plant open loop; the tracking error stays below 1e-10 rad."""
    thetar = np.full(6, np.deg2rad(10.0))

    def q_ref(t):
        return eq23_profile(t, np.zeros(6), thetar, 2.0)

    t, q, q_r = simulate_inverse_dynamics_control(
        robot, q_ref, 2.0, method_id, plant_method="pinocchio", dt=1e-3
    )
    assert np.abs(q - q_r).max() <= 1e-10
    assert np.allclose(q_r[-1], thetar) and t.shape == (2001,)


def test_inputs_are_checked(robot):
    zero = np.zeros(6)
    with pytest.raises(ValueError, match="expected t_end a multiple of dt"):
        simulate_forward(robot, eq22_torque, 1.0, zero, zero, dt=3e-4)
    with pytest.raises(ValueError, match="expected integrator in"):
        simulate_forward(robot, eq22_torque, 1.0, zero, zero, integrator="euler")
    with pytest.raises(ValueError, match="expected method in"):
        simulate_forward(robot, eq22_torque, 1.0, zero, zero, method="simscape")
    with pytest.raises(ValueError, match=r"expected q0 of shape \(6,\)"):
        simulate_forward(robot, eq22_torque, 1.0, np.zeros(7), zero)
    with pytest.raises(ValueError, match=r"expected tau_of_t\(0\) of shape \(6,\)"):
        simulate_forward(robot, lambda t: np.zeros(3), 1.0, zero, zero)
    with pytest.raises(ValueError, match="expected method_id in"):
        simulate_inverse_dynamics_control(robot, lambda t: (zero, zero, zero), 1.0, "toolbox")
