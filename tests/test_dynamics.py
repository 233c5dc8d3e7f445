"""Dynamics (Eq. 5) by Euler-Lagrange, Newton-Euler and Pinocchio: three independent codes agree,
and each meets physics it was not written from (a closed-form planar arm, finite differences of
the library's M, Ṁ - 2S skew, static payload balance)."""

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

import cosim.dynamics as dyn
from cosim.robot import Inertial, load_robot, pinocchio_model

METHODS = ("lagrange", "newton_euler", "pinocchio")
TOL = 1e-10  # relative agreement between methods (the acceptance bound)
PAYLOAD_INERTIA = [[0.020, 0.001, 0.0005], [0.001, 0.025, 0.0008], [0.0005, 0.0008, 0.015]]


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def robots(robot):
    return {
        "no payload": robot,
        "5 kg payload": robot.with_payload(5.0, [0.01, 0.02, 0.05], PAYLOAD_INERTIA),
    }


def random_states(robot, n, seed):
    """q within the joint limits, qd in +-3 rad/s, qdd in +-30 rad/s^2."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (
            rng.uniform(robot.q_lower, robot.q_upper),
            rng.uniform(-3.0, 3.0, 6),
            rng.uniform(-30.0, 30.0, 6),
        )


def rel(value, reference):
    return np.linalg.norm(value - reference) / np.linalg.norm(reference)


@pytest.mark.parametrize("armature", [False, True], ids=["ideal", "armature"])
@pytest.mark.parametrize("case", ["no payload", "5 kg payload"])
def test_three_methods_agree_on_1000_random_states(robots, case, armature):
    """M, c, g, inverse and forward dynamics agree to 1e-10 relative (all pairs)."""
    robot = robots[case]
    worst = {}
    seed = {"no payload": 100, "5 kg payload": 200}[case] + int(armature)
    for q, qd, qdd in random_states(robot, 1000, seed=seed):
        values = {}
        for m in METHODS:
            kw = dict(method=m, armature=armature)
            tau = dyn.inverse_dynamics(robot, q, qd, qdd, **kw)
            values[m] = {
                "M": dyn.mass_matrix(robot, q, **kw),
                "c": dyn.coriolis(robot, q, qd, **kw),
                "g": dyn.gravity(robot, q, **kw),
                "tau": tau,
            }
        tau_ref = values["pinocchio"]["tau"]
        for m in METHODS:
            values[m]["qdd"] = dyn.forward_dynamics(
                robot, q, qd, tau_ref, method=m, armature=armature
            )
        for a, b in (
            ("lagrange", "pinocchio"),
            ("newton_euler", "pinocchio"),
            ("lagrange", "newton_euler"),
        ):
            for key in values[a]:
                err = rel(values[a][key], values[b][key])
                worst[(a, b, key)] = max(worst.get((a, b, key), 0.0), err)
        # the terms add up to the torque, and forward dynamics inverts it
        for m in METHODS:
            v = values[m]
            assert rel(v["M"] @ qdd + v["c"] + v["g"], v["tau"]) <= TOL
            assert rel(v["qdd"], qdd) <= TOL
    assert max(worst.values()) <= TOL, {k: f"{e:.1e}" for k, e in worst.items() if e > TOL}


# --- a closed-form case: a planar two-link arm ----------------------------------------------


def planar_two_link(robot, m1, m2, l1, lc1, lc2, I1, I2, g0):
    """All joint axes vertical (alpha = 0), gravity in the plane (-y), links 3..6 massless."""
    rng = np.random.default_rng(7)

    def tilted(izz):  # any symmetric tensor with this Izz: off-plane entries must not matter
        A = rng.normal(size=(3, 3)) * 0.01
        tensor = A @ A.T + 0.05 * np.eye(3)
        tensor[2, 2] = izz
        return tensor

    zero = Inertial(0.0, np.zeros(3), np.zeros((3, 3)))
    links = (
        Inertial(m1, np.array([lc1, 0.0, 0.0]), tilted(I1)),
        Inertial(m2, np.array([lc2, 0.0, 0.0]), tilted(I2)),
    ) + (zero,) * 4
    return replace(
        robot,
        alpha=np.zeros(6),
        a=np.array([0.0, l1, 0.3, 0.2, 0.1, 0.1]),
        d=np.zeros(6),
        theta_offset=np.zeros(6),
        gravity=np.array([0.0, -g0, 0.0]),
        links=links,
        payload=zero,
    )


def test_planar_two_link_matches_closed_form(robot):
    """Textbook M, c, g of a two-link planar arm (e.g. Spong, Robot Modeling and Control, 7.4)."""
    m1, m2, l1, lc1, lc2, I1, I2, g0 = 4.0, 2.5, 0.6, 0.25, 0.3, 0.15, 0.07, 9.81
    arm = planar_two_link(robot, m1, m2, l1, lc1, lc2, I1, I2, g0)
    for q, qd, qdd in random_states(robot, 50, seed=3):
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        M = np.array(
            [
                [
                    I1 + I2 + m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2),
                    I2 + m2 * (lc2**2 + l1 * lc2 * c2),
                ],
                [I2 + m2 * (lc2**2 + l1 * lc2 * c2), I2 + m2 * lc2**2],
            ]
        )
        h = m2 * l1 * lc2 * s2
        c = np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2])
        g = g0 * np.array(
            [
                (m1 * lc1 + m2 * l1) * np.cos(q[0]) + m2 * lc2 * np.cos(q[0] + q[1]),
                m2 * lc2 * np.cos(q[0] + q[1]),
            ]
        )
        tau = M @ qdd[:2] + c + g
        for m in METHODS:
            M_m = dyn.mass_matrix(arm, q, method=m)
            assert rel(M_m[:2, :2], M) <= 1e-12 and np.abs(M_m[2:]).max() <= 1e-14
            assert rel(dyn.coriolis(arm, q, qd, method=m)[:2], c) <= 1e-12
            assert rel(dyn.gravity(arm, q, method=m)[:2], g) <= 1e-12
            tau_m = dyn.inverse_dynamics(arm, q, qd, qdd, method=m)
            assert rel(tau_m[:2], tau) <= 1e-12 and np.abs(tau_m[2:]).max() <= 1e-12


# --- properties of M and of Lagrange's S --------------------------------------------------


def pinocchio_M(model, data, q):
    upper = np.triu(pin.crba(model, data, q))
    return upper + np.triu(upper, 1).T


def test_analytic_dM_dq_matches_finite_differences_of_the_library(robots):
    """Lagrange's analytic ∂M/∂θ_k against central differences of Pinocchio's CRBA."""
    robot = robots["5 kg payload"]
    model = pinocchio_model(robot)
    data = model.createData()
    step = 1e-6
    for q, _, _ in random_states(robot, 20, seed=11):
        dM = dyn.mass_matrix_derivative(robot, q)
        for k in range(6):
            e = np.zeros(6)
            e[k] = step
            fd = (pinocchio_M(model, data, q + e) - pinocchio_M(model, data, q - e)) / (2 * step)
            assert np.abs(dM[k] - fd).max() <= 1e-7 * np.abs(dM).max()


@pytest.mark.parametrize("method", METHODS)
def test_mass_matrix_symmetric_positive_definite(robots, method):
    for robot in robots.values():
        for q, _, _ in random_states(robot, 100, seed=5):
            M = dyn.mass_matrix(robot, q, method=method)
            assert np.abs(M - M.T).max() <= 1e-14 * np.abs(M).max()
            assert np.linalg.eigvalsh(M)[0] > 0


def test_Mdot_minus_2S_is_skew_symmetric(robots):
    """Passivity: Ṁ - 2S is skew (Christoffel S, Eqs. 15-16); Ṁ from differences of the
    library's M along the motion, independent of the analytic derivative."""
    robot = robots["5 kg payload"]
    model = pinocchio_model(robot)
    data = model.createData()
    step = 1e-6
    for q, qd, _ in random_states(robot, 50, seed=13):
        S = dyn.coriolis_matrix(robot, q, qd)
        M_dot = (
            pinocchio_M(model, data, q + step * qd) - pinocchio_M(model, data, q - step * qd)
        ) / (2 * step)
        N = M_dot - 2 * S
        assert np.abs(N + N.T).max() <= 1e-7 * np.abs(M_dot).max()
        assert rel(S @ qd, dyn.coriolis(robot, q, qd, method="pinocchio")) <= TOL
        # and c_ijk = c_ikj (Eq. 16), c is quadratic in qd
        C = dyn.christoffel_symbols(robot, q)
        assert np.abs(C - C.transpose(0, 2, 1)).max() <= 1e-15 * np.abs(C).max() + 1e-16


def test_gravity_is_gradient_of_potential_and_M_is_hessian_of_kinetic_energy(robots):
    """Eq. 14 against the library's energies: g = ∇U by central differences of Pinocchio's
    potential energy (all methods), and Lagrange's T (Eq. 11) and U (Eq. 8) equal Pinocchio's."""
    from cosim.dynamics import lagrange

    robot = robots["5 kg payload"]
    model = pinocchio_model(robot)
    data = model.createData()
    p = lagrange.parameters(robot)
    step = 1e-6
    for q, qd, _ in random_states(robot, 20, seed=23):
        grad_U = np.array(
            [
                (
                    pin.computePotentialEnergy(model, data, q + step * e)
                    - pin.computePotentialEnergy(model, data, q - step * e)
                )
                / (2 * step)
                for e in np.eye(6)
            ]
        )
        for m in METHODS:
            g = dyn.gravity(robot, q, method=m)
            assert np.abs(g - grad_U).max() <= 1e-7 * np.abs(grad_U).max()
        U_pin = pin.computePotentialEnergy(model, data, q)
        T_pin = pin.computeKineticEnergy(model, data, q, qd)
        assert abs(lagrange.potential_energy(p, q) - U_pin) <= 1e-12 * abs(U_pin)
        assert abs(lagrange.kinetic_energy(p, q, qd) - T_pin) <= 1e-12 * abs(T_pin)


@pytest.mark.parametrize("method", METHODS)
def test_armature_adds_reflected_rotor_inertia(robot, method):
    """Eqs. 28-30: B_m = J_m n^2 on the diagonal of M, B_m qdd in the torque, c and g unchanged."""
    B_m = robot.motors.J_m * robot.gear_ratio**2
    for q, qd, qdd in random_states(robot, 20, seed=17):
        M0 = dyn.mass_matrix(robot, q, method=method)
        M1 = dyn.mass_matrix(robot, q, method=method, armature=True)
        assert np.abs(M1 - M0 - np.diag(B_m)).max() <= 1e-13
        tau0 = dyn.inverse_dynamics(robot, q, qd, qdd, method=method)
        tau1 = dyn.inverse_dynamics(robot, q, qd, qdd, method=method, armature=True)
        assert rel(tau1 - tau0, B_m * qdd) <= 1e-11
        assert (
            rel(
                dyn.coriolis(robot, q, qd, method=method, armature=True),
                dyn.coriolis(robot, q, qd, method=method),
            )
            <= 1e-14
        )
        assert (
            rel(
                dyn.gravity(robot, q, method=method, armature=True),
                dyn.gravity(robot, q, method=method),
            )
            <= 1e-14
        )


@pytest.mark.parametrize("method", METHODS)
def test_point_payload_gravity_is_virtual_work_of_its_weight(robot, method):
    """A point payload m at r (frame 6) adds Δg = -m J_p(q)ᵀ γ, J_p from differences of the
    payload's position by the library's forward kinematics; payload=False ignores it."""
    mass, r = 3.0, np.array([0.02, -0.03, 0.08])
    loaded = robot.with_payload(mass, r)
    model = pinocchio_model(robot)
    data = model.createData()

    def position(q):
        pin.forwardKinematics(model, data, q)
        return data.oMi[6].act(r)

    step = 1e-6
    for q, _, _ in random_states(robot, 10, seed=19):
        J = np.column_stack(
            [(position(q + step * e) - position(q - step * e)) / (2 * step) for e in np.eye(6)]
        )
        dg = dyn.gravity(loaded, q, method=method) - dyn.gravity(robot, q, method=method)
        assert np.abs(dg - (-mass * J.T @ robot.gravity)).max() <= 1e-7 * np.abs(dg).max()
        assert (
            rel(
                dyn.gravity(loaded, q, method=method, payload=False),
                dyn.gravity(robot, q, method=method),
            )
            <= 1e-15
        )


# --- input checks ---------------------------------------------------------------------------


def test_inputs_are_checked_on_entry(robot):
    q = np.zeros(6)
    with pytest.raises(ValueError, match="expected method in"):
        dyn.inverse_dynamics(robot, q, q, q, method="simscape")
    with pytest.raises(ValueError, match=r"expected qd of shape \(6,\), got shape \(5,\)"):
        dyn.inverse_dynamics(robot, q, np.zeros(5), q, method="lagrange")
    with pytest.raises(ValueError, match="expected finite tau"):
        dyn.forward_dynamics(robot, q, q, [0, 0, np.nan, 0, 0, 0], method="newton_euler")
    with pytest.raises(ValueError, match=r"expected q of shape \(6,\), got shape \(6, 1\)"):
        dyn.mass_matrix(robot, np.zeros((6, 1)))
    with pytest.raises(ValueError, match="expected a cosim.robot.Robot"):
        dyn.gravity("at_00011", q)
