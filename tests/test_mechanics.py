"""cosim.mechanics: the Rosenbrock integrator against accurate integration and its order (the
compiled step against this numpy path: tests/test_mechanics_kernel.py)."""

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from cosim.mechanics import RODAS3, ROS34PW2, SOLVERS, FrictionLaw, Interface, Mechanics
from cosim.robot import load_robot

Q0 = np.array([0.1, -0.5, 0.4, 0.2, -0.6, 0.3])
QD0 = np.array([0.3, -0.2, 0.5, 0.4, 0.1, -0.7])


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _interface(mech, stiff: bool, wrench: bool = True):
    g = pin.computeGeneralizedGravity(mech.model, mech.data, Q0)
    slopes = (np.full(6, -50.0), np.full(6, -20.0)) if stiff else (np.zeros(6), np.zeros(6))
    f_ext = np.array([0, 0, -10.0, 0, 0, 0.5]) if wrench else np.zeros(6)
    return Interface(g + np.array([3, 2, 1, 0.5, 0.3, 0.1]), *slopes, f_ext, Q0, QD0)


def _reference(mech, u, t_end):
    def rhs(_, x):
        return np.concatenate([x[6:], mech.acceleration(x[:6], x[6:], u)])

    sol = solve_ivp(
        rhs, (0, t_end), np.concatenate([Q0, QD0]), method="DOP853", rtol=1e-13, atol=1e-13
    )
    return sol.y[:6, -1]


@pytest.mark.parametrize(
    "solver, order", [("ros34pw2", 3), ("ros2", 2), ("linear_implicit_euler", 1)]
)
def test_convergence_order(robot, solver, order):
    """Global error after 10 ms falls as h^order (non-stiff interface: the classical order)."""
    mech = Mechanics(robot)
    u = _interface(mech, stiff=False)
    exact = _reference(mech, u, 0.01)
    errors = []
    for substeps in (2, 4):
        q, qd = Q0, QD0
        for _ in range(10):
            q, qd, _ = mech.step(q, qd, u, 1e-3, solver, substeps)
        errors.append(np.abs(q - exact).max())
    assert 2**order * 0.8 < errors[0] / errors[1] < 2**order * 1.25


def test_rodas3_convergence_order(robot):
    """RODAS3 (the friction-law sub-steps' method): global error after 10 ms falls as h^3
    (with the exact Jacobian: no flange wrench, whose d(J^T f)/dq the step leaves out)."""
    mech = Mechanics(robot)
    u = _interface(mech, stiff=False, wrench=False)
    exact = _reference(mech, u, 0.01)
    errors = []
    for dt in (5e-4, 2.5e-4):
        q, qd = Q0, QD0
        for _ in range(round(0.01 / dt)):
            a0, A_q, A_v = mech._derivatives(q, qd, u)
            q, qd = mech._rosenbrock(RODAS3, q, qd, u, dt, a0, A_q, A_v)
        errors.append(np.abs(q - exact).max())
    assert 8 * 0.8 < errors[0] / errors[1] < 8 * 1.25


@pytest.mark.parametrize("method, lo, hi", [(RODAS3, 0.0, 0.025), (ROS34PW2, 0.36, 0.5)])
def test_error_estimate_of_a_stiff_decay(robot, method, lo, hi):
    """A wrist speed of 0.5 rad/s against a viscous -1000 qd (a sticking joint's friction
    slope) decays within microseconds; after one 1 ms step the error estimate on the wrist's
    speed is |R(z) - R_hat(z)| x 0.5 for the mode's z = h lambda (about -170; -17 to -1700
    bounds it): from the stability functions of the tableaus, 0.0037 (0.025 at most) for
    RODAS3, whose embedded solution is L-stable, and 0.46 (0.36 at least, 0.48 at infinity)
    for ROS34PW2, whose embedded solution is not: a ROS34PW2 estimate would reject every step
    in which a sticking joint's torque changes."""
    mech = Mechanics(robot, armature=True)
    qd = np.zeros(6)
    qd[5] = 0.5
    slope = np.zeros(6)
    slope[5] = -1000.0
    g = pin.computeGeneralizedGravity(mech.model, mech.data, Q0)
    u = Interface(g + slope * qd, np.zeros(6), slope, np.zeros(6), Q0, qd)
    a0, A_q, A_v = mech._derivatives(Q0, qd, u)
    mech._rosenbrock(method, Q0, qd, u, 1e-3, a0, A_q, A_v)
    ratio = abs(mech.last_error[11]) / 0.5
    assert lo <= ratio < hi, ratio


def test_stiff_interface_is_damped_not_amplified(robot):
    """A viscous joint torque -1000 qd (the stiction slope of the paper's friction) against
    the wrist's 0.006 kg*m^2: h*lambda ~ 170 at 1 ms, where explicit Euler would amplify by
    ~170 per step. Linearised about each step's start like the drivetrain hands it over, the
    L-stable method lets every speed decay without oscillating (time constants M/1000 <= 10 ms)."""
    mech = Mechanics(robot, armature=True)
    q, qd = Q0, np.full(6, 0.5)
    wrist = []
    for _ in range(60):
        g = pin.computeGeneralizedGravity(mech.model, mech.data, q)
        u = Interface(g - 1000.0 * qd, np.zeros(6), np.full(6, -1000.0), np.zeros(6), q, qd)
        q, qd, _ = mech.step(q, qd, u, 1e-3)
        wrist.append(qd[5])
    assert np.abs(qd).max() < 0.02
    assert np.all(np.diff(np.abs(wrist[:5])) < 0)  # decays, no sign-flipping limit cycle


def test_solvers_listed():
    assert SOLVERS[0] == "ros34pw2"


@pytest.mark.parametrize("dt", [1e-3, 5e-4])
def test_a_kept_jacobian_is_first_order_in_rodas3_and_its_estimate_sees_it(robot, dt):
    """The error-controlled sub-steps keep the arm's part of the Jacobian over several
    sub-steps (JACOBIAN_MAX_AGE). RODAS3 is not a W-method: with W = J + E its solution moves
    by h^2 (1/2 - sum b_i alpha_i) E f = h^2/6 E f to leading order (sum b_i alpha_i = 1/3),
    while its embedded solution is a W-method of order 2 (sum b^_i alpha_i = 1/2,
    sum b^_i (gamma + sum_j gamma_ij) = 0) and moves by O(h^3): the error estimate, their
    difference, carries the kept Jacobian's error in full, so the error control bounds it.
    Non-stiff interface (h ||J|| << 1, the asymptotic regime): the O(h^3) rest measured at
    0.26 % (main) and 0.55 % (embedded) of the shift at 1 ms, halving with h; bound 2 %."""
    mech = Mechanics(robot)
    u = _interface(mech, stiff=False, wrench=False)
    a0, A_q, A_v = mech._derivatives(Q0, QD0, u)
    rng = np.random.default_rng(3)
    E_q, E_v = rng.normal(size=(6, 6)), rng.normal(size=(6, 6))  # an arm Jacobian's change
    runs = []
    for W_q, W_v in ((A_q, A_v), (A_q + E_q, A_v + E_v)):
        q, qd = mech._rosenbrock(RODAS3, Q0, QD0, u, dt, a0, W_q, W_v)
        runs.append((qd, qd - mech.last_error[6:]))  # main and embedded speeds
    predicted = dt**2 / 6 * (E_q @ QD0 + E_v @ a0)
    main_shift = runs[1][0] - runs[0][0]
    embedded_shift = runs[1][1] - runs[0][1]
    assert np.abs(main_shift - predicted).max() < 0.02 * np.abs(predicted).max()
    assert np.abs(embedded_shift).max() < 0.02 * np.abs(predicted).max()


def _two_interfaces(mech, law=None):
    """Two interfaces at (Q0, QD0) that differ in torque, slopes and wrench: a step's and the
    next one's."""
    g = pin.computeGeneralizedGravity(mech.model, mech.data, Q0)

    def interface(offset, slope_q, slope_qd, f_ext):
        return Interface(
            g + np.array(offset),
            np.full(6, slope_q),
            np.full(6, slope_qd),
            np.array(f_ext),
            Q0,
            QD0,
            law,
        )

    return (
        interface([3, 2, 1, 0.5, 0.3, 0.1], -5.0, -2.0, [0, 0, -10.0, 0, 0, 0.5]),
        interface([-4, 6, 2, -1, 0.8, -0.2], -50.0, -20.0, [5.0, 0, -12.0, 0.2, 0, 0.4]),
    )


def test_m_inverse_from_the_aba_factors_is_pinocchios(robot):
    """M(q)^-1 x from the factors an ABA leaves (its second and third passes, x for the
    torque, no velocity, no gravity) against Pinocchio's computeMinverse times x, at random
    states, with and without armature (whose M(q) is the worse conditioned): measured worst
    relative difference 4.9e-16; bound 1e-14 (20x)."""
    rng = np.random.default_rng(5)
    worst = 0.0
    for armature in (True, False):
        mech = Mechanics(robot, armature=armature)
        for _ in range(50):
            q, qd, tau, x = (rng.uniform(-2, 2, 6) for _ in range(4))
            pin.aba(mech.model, mech.data, q, qd, tau, pin.Convention.WORLD)
            ours = mech._minv_times(mech._aba_factors(), x)
            upper = pin.computeMinverse(mech.model, mech.model.createData(), q)
            theirs = (np.triu(upper) + np.triu(upper, 1).T) @ x
            worst = max(worst, np.abs(ours - theirs).max() / np.abs(theirs).max())
    print(f"M^-1 x from the ABA's factors: {worst:.1e}")
    assert worst < 1e-14


@pytest.mark.parametrize("error_controlled", [False, True])
def test_a_step_starts_from_the_last_end_exactly(robot, error_controlled):
    """The next step's f(x) from the last step's end evaluation, qdd(tau) + M^-1 (tau' - tau)
    (Eq. 5 is linear in the torque), against a fresh ABA at the new interface: the same to
    rounding, whichever M^-1 gave it (the ABA derivatives' for equal sub-steps, the ABA's
    factors under error control). Measured relative differences 3.0e-17 and 1.2e-16; bound
    1e-14 (80x)."""
    mech = Mechanics(robot)
    law = FrictionLaw(*(np.full(6, v) for v in (3.0, 0.1, 2.0, 0.05)))
    first, second = _two_interfaces(mech, law if error_controlled else None)
    mech.begin(Q0, QD0, first, "ros34pw2", 1e-6 if error_controlled else 0.0)
    assert mech.end[4] is not error_controlled  # derivatives for equal sub-steps only
    a0 = mech._acceleration_from_end(Q0, QD0, second)
    fresh = mech.acceleration(Q0, QD0, second)
    assert np.abs(a0 - mech.acceleration(Q0, QD0, first)).max() > 1.0  # the torque moved it
    difference = np.abs(a0 - fresh).max() / np.abs(fresh).max()
    print(f"f(x) from the last end: {difference:.1e} of |qdd|")
    assert difference < 1e-14


@pytest.mark.parametrize("solver, order", [("ros34pw2", 3), ("ros2", 2)])
def test_w_methods_keep_their_order_with_the_last_ends_jacobian(robot, solver, order):
    """A step of equal sub-steps starts with the Jacobian of the last step's end, whose arm
    part d qdd/dq is that of the previous torque: ROS34PW2 and ROS2 are W-methods, of their
    order for any Jacobian. One step from (Q0, QD0) with the new interface, the Jacobian of
    the previous one, against accurate integration: the local error falls as h^(order + 1)
    (stiff slopes off: the classical order)."""
    mech = Mechanics(robot)
    first, second = _two_interfaces(mech)
    second = Interface(second.tau_j, np.zeros(6), np.zeros(6), np.zeros(6), Q0, QD0)
    errors = []
    for h in (2e-3, 1e-3):
        mech.begin(Q0, QD0, first, solver)
        q, _, _ = mech.step(Q0, QD0, second, h, solver)
        errors.append(np.abs(q - _reference(mech, second, h)).max())
    ratio = errors[0] / errors[1]
    print(f"{solver}: local errors {errors[0]:.2e}, {errors[1]:.2e}, ratio {ratio:.1f}")
    assert 2 ** (order + 1) * 0.8 < ratio < 2 ** (order + 1) * 1.25
