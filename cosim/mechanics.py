"""Rigid multibody mechanics with interface-Jacobian coupling (docs/architecture.md, Coupling).

Over one communication step the drivetrain's torque is known as a linearisation about the
joint state the drivetrain took it at ``(q_s, qd_s)`` (its ``q_lin``, ``qd_lin`` outputs; under
Gauss-Seidel the mechanics' state at the step's start, under a Jacobi master the previous
communication point's):

    tau(q, qd) = tau_j + K (q - q_s) + D (qd - qd_s),   K = diag(dtau_dq), D = diag(dtau_dqd)

and the mechanics integrates

    M(q) qdd = tau(q, qd) - c(q, qd) - g(q) + J(q)^T f_ext                    (Eq. 5 / Eq. 30)

with a linearly implicit (Rosenbrock) method whose Jacobian includes K and D, so the stiff
friction slope near zero speed (~1000 N*m*s/rad against ~0.006 kg*m^2 on joint 6) is damped,
not amplified. The Jacobian of the multibody part comes from Pinocchio's analytical ABA
derivatives. Methods:

- ``"ros34pw2"`` (default): the four-stage, third-order, L-stable and stiffly accurate
  Rosenbrock-W method ROS34PW2 (Rang & Angermann, BIT 45, 2005);
- ``"ros2"``: the two-stage, L-stable Rosenbrock method ROS2 (Verwer et al., SIAM J. Sci.
  Comput. 20, 1999), second order for any Jacobian approximation;
- ``"linear_implicit_euler"``: one stage, first order, L-stable.

Friction inside the step: when the drivetrain also hands over its joint friction law T_f
(:class:`FrictionLaw`, Eqs. 24-26), the torque over the step is the linearisation with the
law's nonlinear remainder added back,

    tau(q, qd) = tau_j + K (q - q_s) + D (qd - qd_s) - [T_f(qd) - T_f(qd_s) - T_f'(qd_s) (qd - qd_s)]

(exact for the rigid gear, whose D is -T_f'(qd_s)), and the step runs in sub-steps of RODAS3
(Sandu et al. 1997: third order, its embedded second-order solution L-stable too, so that a
sticking joint's microsecond relaxation after its torque jumps does not show in the error
estimate, as it does in ROS34PW2's) whose size that embedded solution controls
(``tolerance``), so the switches between sticking and sliding inside a communication step are
resolved.

A step ends with one evaluation at its end, with its interface (:meth:`Mechanics.evaluate_end`):
qdd there is the step's output, and the next step starts from it. Eq. 5 is linear in the
torque, qdd(tau') = qdd(tau) + M^-1 (tau' - tau) with M^-1 of q alone, so that start's f(x) is
exact from one product. Equal sub-steps evaluate the ABA derivatives at the end, and the next
start's Jacobian has the arm's d qdd/dq of the previous torque (d qdd/dqd and M^-1 do not
depend on it; K and D are the new step's), which ROS34PW2 and ROS2, W-methods, keep their
order with. The error control evaluates one ABA at the end, whose factors give M^-1, and
its Jacobian where it uses it (RODAS3 is not a W-method).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import scipy.linalg.lapack

from cosim.friction import stribeck
from cosim.robot import Robot, pinocchio_model

SOLVERS = ("ros34pw2", "ros2", "linear_implicit_euler")


@dataclass(frozen=True)
class Tableau:
    """A four-stage Rosenbrock method in the form
    (I - h g J) K_i = h f(x + sum_j a_ij K_j) + h J sum_j g_ij K_j,  x_new = x + sum_i b_i K_i,
    with the error estimate sum_i e_i K_i (e = b - b_hat of an embedded solution)."""

    g: float
    a: np.ndarray  # (4, 4) strictly lower
    gamma: np.ndarray  # (4, 4) strictly lower
    b: np.ndarray
    e: np.ndarray

    @classmethod
    def of(cls, g, a_rows, gamma_rows, b, b_hat):
        a, gamma = np.zeros((4, 4)), np.zeros((4, 4))
        for i in range(1, 4):
            a[i, :i], gamma[i, :i] = a_rows[i - 1], gamma_rows[i - 1]
        return cls(g, a, gamma, np.array(b), np.array(b) - np.array(b_hat))


# ROS34PW2 (Rang & Angermann 2005, Table 4.1): third order, L-stable, stiffly accurate (b = the
# last row), a W-method; its embedded second-order solution is not L-stable (R(inf) = -0.478)
ROS34PW2 = Tableau.of(
    4.3586652150845900e-01,
    [(8.7173304301691801e-01,), (8.4457060015369423e-01, -1.1299064236484185e-01), (0.0, 0.0, 1.0)],
    [
        (-8.7173304301691801e-01,),
        (-9.0338057013044082e-01, 5.4180672388095326e-02),
        (2.4212380706095346e-01, -1.2232505839045147e00, 5.4526025533510214e-01),
    ],
    (2.4212380706095346e-01, -1.2232505839045147e00, 1.5452602553351020e00, 4.3586652150845900e-01),
    (3.7810903145819369e-01, -9.6042292212423178e-02, 0.5, 2.1793326075422950e-01),
)
# RODAS3 (Sandu et al., Atmos. Environ. 31, 1997), in the form above: third order with a
# second-order embedded solution, both L-stable, so that the fast decay of a stiff mode - a
# sticking joint after its torque jumped - does not show in the error estimate. Its second
# stage's argument is x itself (a_2j = 0): f(x) is reused.
RODAS3 = Tableau.of(
    0.5,
    [(0.0,), (1.0, 0.0), (0.75, -0.25, 0.5)],
    [(1.0,), (-0.25, -0.25), (1.0 / 12.0, 1.0 / 12.0, -2.0 / 3.0)],
    (5.0 / 6.0, -1.0 / 6.0, -1.0 / 6.0, 0.5),
    (0.75, -0.25, 0.5, 0.0),
)
_EYE12 = np.eye(12)
_EYE6 = np.eye(6)
_ZERO6 = np.zeros(6)
# 6x6 solves through LAPACK directly: numpy.linalg's checks cost more than the solve
_dgesv = scipy.linalg.lapack.dgesv
_dgetrf = scipy.linalg.lapack.dgetrf
_dgetrs = scipy.linalg.lapack.dgetrs
GAMMA_ROS2 = 1.0 + 1.0 / np.sqrt(2.0)


# the error control's bounds (the native unit's, fmu_sources/mechanics/mechanics.cpp): a
# sub-step below MIN_SUBSTEP of the communication step, or more than MAX_ADAPTIVE_SUBSTEPS
# sub-steps tried in one, fail the step (StepFailed) instead of running on
MIN_SUBSTEP = 1e-12
MAX_ADAPTIVE_SUBSTEPS = 10000
# the error control's sub-steps reuse the arm's part of the Jacobian (d qdd/dq, d qdd/dqd,
# M^-1) over at most this many accepted sub-steps (docs/architecture.md, Coupling)
JACOBIAN_MAX_AGE = 8


def _worst(scaled, rejected) -> str:
    return worst_component(scaled if rejected is None else rejected, rejected is not None)


class StepFailed(RuntimeError):
    """The error control could not complete the step within its bounds; the message names
    the joint whose error estimate was the worst and the reason."""


def worst_component(scaled_error: np.ndarray, rejected: bool) -> str:
    """'joint k angle|speed error x of its tolerance' for the largest of the 12 scaled
    error components (q then qd) of the last rejected sub-step (or of the last one)."""
    i = int(np.argmax(np.abs(scaled_error)))
    return (
        f"{'last rejected sub-step' if rejected else 'last sub-step'}: joint {i % 6 + 1} "
        f"{'angle' if i < 6 else 'speed'} error {abs(scaled_error[i]):.3g} x its tolerance"
    )


@dataclass
class FrictionLaw:
    """The drivetrain's joint friction law (6,) arrays: Stribeck, Eqs. 25-26 (Coulomb +
    viscous, Eq. 24 smoothed, is T_brk = T_C). A joint with w_brk = 0 has none."""

    T_brk: np.ndarray
    w_brk: np.ndarray
    T_C: np.ndarray
    f_v: np.ndarray

    def __post_init__(self):
        self.on = np.asarray(self.w_brk) > 0.0
        self.any = bool(self.on.any())

    def __call__(self, w):
        """(T_f, dT_f/dw) at joint speeds w, 0 where there is no law."""
        w_brk = np.where(self.on, self.w_brk, 1.0)
        tau, slope = stribeck(w, self.T_brk, w_brk, self.T_C, self.f_v)
        return np.where(self.on, tau, 0.0), np.where(self.on, slope, 0.0)


@dataclass
class Interface:
    """Inputs held over a step: joint torque and its slopes (6,), flange wrench (6,) [f; m]
    in the base frame, and the state the drivetrain took them about (its q_lin, qd_lin;
    the law is added back there, so the torque is the drivetrain's at any state)."""

    tau_j: np.ndarray
    dtau_dq: np.ndarray
    dtau_dqd: np.ndarray
    f_ext: np.ndarray
    q_s: np.ndarray
    qd_s: np.ndarray
    law: FrictionLaw | None = None  # the drivetrain's friction law in tau_j, if handed over

    def __post_init__(self):
        self.has_wrench = bool(self.f_ext.any())
        if self.law is not None and not self.law.any:
            self.law = None
        self.d_lin = self.dtau_dqd  # tau = tau_0 + K q + d_lin qd (- T_f(qd) with a law)
        if self.law is None:
            self._tau_0 = self.tau_j - self.dtau_dq * self.q_s - self.dtau_dqd * self.qd_s
            return
        f_s, df_s = self.law(self.qd_s)
        self.d_lin = self.dtau_dqd + df_s
        self._tau_0 = self.tau_j + f_s - self.dtau_dq * self.q_s - self.d_lin * self.qd_s

    def torque(self, q, qd) -> np.ndarray:
        tau = self._tau_0 + self.dtau_dq * q + self.d_lin * qd
        return tau if self.law is None else tau - self.law(qd)[0]

    def torque_slope_qd(self, qd) -> np.ndarray:
        """d tau / d qd (6,) at qd."""
        return self.d_lin if self.law is None else self.d_lin - self.law(qd)[1]


class Mechanics:
    """Pinocchio model + workspace of one robot; functions of the state (the one thing kept
    between steps is the error control's sub-step proposal, ``dt_proposal``).

    This is the reference implementation; the mechanics FMU runs the same step compiled
    (fmu_sources/mechanics/mechanics.cpp), and the tests hold the two together.
    """

    def __init__(self, robot: Robot, armature: bool = True, payload: bool = True):
        self.robot = robot
        self.model = pinocchio_model(robot, armature=armature, payload=payload)
        self.data = self.model.createData()
        self.flange = self.model.getFrameId("flange")
        self._J = np.zeros((12, 12))  # workspaces of the Rosenbrock step
        self._J[:6, 6:] = np.eye(6)
        self._K = np.zeros((4, 12))
        self._f = np.zeros(12)
        self.dt_proposal = 0.0  # the error control's next sub-step (0: the whole step)
        self.substep_count = 0  # sub-steps tried under error control
        self.derivative_count = 0  # of them, those that evaluated the ABA derivatives
        # the arm's part of the Jacobian kept for them (d qdd/dq, d qdd/dqd, M^-1) and its
        # age in accepted sub-steps
        self.kept: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.kept_age = 0
        # the last end evaluation (evaluate_end): the state, the torque tau + J^T f_ext, qdd
        # and whether the ABA derivatives were evaluated there (then kept, age 0), else the
        # ABA's factors of M(q)
        self.end: tuple | None = None

    def generalized_wrench(self, q, f_ext) -> np.ndarray:
        """J(q)^T f_ext: joint torques of a flange wrench [force; moment] in base axes."""
        J = pin.computeFrameJacobian(self.model, self.data, q, self.flange, pin.LOCAL_WORLD_ALIGNED)
        return J.T @ f_ext

    def _total_torque(self, q, qd, u: Interface) -> np.ndarray:
        """tau(q, qd) + J(q)^T f_ext: the right-hand side's torque in Eq. 5."""
        tau = u.torque(q, qd)
        if u.has_wrench:
            tau = tau + self.generalized_wrench(q, u.f_ext)
        return tau

    def acceleration(self, q, qd, u: Interface) -> np.ndarray:
        """qdd (6,) of Eq. 5 with the linearised interface torque."""
        tau = self._total_torque(q, qd, u)
        # the WORLD convention, as the compiled kernel (mechanics.cpp): ~15 % faster
        return pin.aba(self.model, self.data, q, qd, tau, pin.Convention.WORLD).copy()

    @staticmethod
    def error_controlled(u: Interface, solver: str, tolerance: float) -> bool:
        """Whether a step with this interface runs under error control (else equal sub-steps)."""
        return u.law is not None and solver == "ros34pw2" and tolerance > 0

    def begin(self, q, qd, u: Interface, solver: str = "ros34pw2", tolerance: float = 0.0):
        """qdd at the start state, evaluated as a step's end for the first step to start
        from (the kernel's Stepper::start)."""
        self.kept = None
        return self.evaluate_end(q, qd, u, self.error_controlled(u, solver, tolerance))

    def evaluate_end(self, q, qd, u: Interface, error_controlled: bool) -> np.ndarray:
        """qdd at the end (q, qd) of a step with its interface u, and what the next start
        needs (the kernel's evaluate_end): for equal sub-steps (W-methods) the ABA
        derivatives, kept with age 0; under error control one ABA (RODAS3, not a W-method,
        evaluates its Jacobian at the torque it uses it with)."""
        tau = self._total_torque(q, qd, u)
        derivatives = not error_controlled
        if derivatives:
            self.derivative_count += 1
            ddq_dq, ddq_dv, minv = pin.computeABADerivatives(self.model, self.data, q, qd, tau)
            self.kept, self.kept_age = (ddq_dq.copy(), ddq_dv.copy(), minv.copy()), 0
            ddq = self.data.ddq.copy()
        else:
            ddq = pin.aba(self.model, self.data, q, qd, tau, pin.Convention.WORLD).copy()
        factors = None if derivatives else self._aba_factors()
        self.end = (q.copy(), qd.copy(), tau, ddq, derivatives, factors)
        return ddq

    def _aba_factors(self):
        """The articulated-body factors of M(q) the last ABA (WORLD convention) left, per
        joint: its axis S, U D^-1 and D^-1 in world axes (the kernel's
        arm_aba_keeping_factors)."""
        joints = [self.data.joints[i] for i in range(1, self.model.njoints)]
        u_dinv = np.column_stack([joint.UDinv for joint in joints])
        return self.data.J.copy(), u_dinv, np.array([joint.Dinv[0, 0] for joint in joints])

    def _minv_times(self, factors, x) -> np.ndarray:
        """M(q)^-1 x from the ABA's factors: its second and third passes with x for the torque,
        no velocity, no gravity (exact: the ABA is linear in the torque, its factors of q
        alone; the kernel's arm_minv_times)."""
        axis, u_dinv, d_inv = factors
        parents, n = self.model.parents, self.model.njoints
        force, accel = np.zeros((6, n)), np.zeros((6, n))
        u, out = np.empty(n - 1), np.empty(n - 1)
        for i in range(n - 1, 0, -1):  # the joint's force; its parent feels f + U D^-1 u
            k = self.model.joints[i].idx_v
            u[k] = x[k] - axis[:, k].dot(force[:, i])
            if parents[i] > 0:
                force[:, parents[i]] += force[:, i] + u_dinv[:, k] * u[k]
        for i in range(1, n):  # qdd = D^-1 u - (U D^-1)^T a_parent, a = a_parent + S qdd
            k = self.model.joints[i].idx_v
            out[k] = d_inv[k] * u[k] - u_dinv[:, k].dot(accel[:, parents[i]])
            accel[:, i] = accel[:, parents[i]] + axis[:, k] * out[k]
        return out

    def _acceleration_from_end(self, q, qd, u: Interface) -> np.ndarray:
        """qdd at (q, qd) with u from the last end evaluation there: qdd + M^-1 (tau' - tau),
        exact (Eq. 5 is linear in the torque)."""
        _, _, tau_end, ddq, derivatives, factors = self.end
        dtau = self._total_torque(q, qd, u) - tau_end
        minv_dtau = self.kept[2] @ dtau if derivatives else self._minv_times(factors, dtau)
        return ddq + minv_dtau

    def _from_end(self, q, qd, u: Interface):
        """a0, A_q, A_v at (q, qd) from the last end evaluation there, with the kept arm
        Jacobian."""
        return self._acceleration_from_end(q, qd, u), *self._jacobian_blocks(qd, u, *self.kept)

    def _at_end(self, q, qd) -> bool:
        """Whether the last end evaluation is at (q, qd)."""
        return (
            self.end is not None
            and np.array_equal(self.end[0], q)
            and np.array_equal(self.end[1], qd)
        )

    def _derivatives(self, q, qd, u: Interface):
        """qdd and its Jacobian blocks d qdd/dq, d qdd/dqd including the interface slopes
        (J^T f_ext is held constant over a step: ROS34PW2, a W-method, keeps its order with
        this inexact Jacobian; RODAS3 is first order in that term, and its error control sees
        it)."""
        tau = self._total_torque(q, qd, u)
        ddq_dq, ddq_dv, minv = pin.computeABADerivatives(self.model, self.data, q, qd, tau)
        self._arm_jacobian = (ddq_dq.copy(), ddq_dv.copy(), minv.copy())
        return (self.data.ddq.copy(), *self._jacobian_blocks(qd, u, *self._arm_jacobian))

    @staticmethod
    def _jacobian_blocks(qd, u: Interface, ddq_dq, ddq_dv, minv):
        """A_q, A_v: the arm's part and the interface's slopes at qd."""
        return ddq_dq + minv * u.dtau_dq, ddq_dv + minv * u.torque_slope_qd(qd)

    def _substep_start(self, q, qd, u: Interface, fresh: bool):
        """a0, A_q, A_v at the start of an error-controlled sub-step and whether they were all
        evaluated there: the arm's part of the Jacobian kept while it is younger than
        JACOBIAN_MAX_AGE accepted sub-steps and not ``fresh`` (a0 then from one ABA, the
        interface's slopes at this start). A W-method would keep its order with any Jacobian;
        RODAS3 is first order in the kept part's error, h^2/6 (J_kept - J) f, and its embedded
        solution, a W-method of order 2, is not: the estimate sees that error in full."""
        if fresh or self.kept is None or self.kept_age >= JACOBIAN_MAX_AGE:
            self.derivative_count += 1
            a0, A_q, A_v = self._derivatives(q, qd, u)
            self.kept, self.kept_age = self._arm_jacobian, 0
            return a0, A_q, A_v, True
        a0 = self.acceleration(q, qd, u)
        return a0, *self._jacobian_blocks(qd, u, *self.kept), False

    @staticmethod
    def _solve_stage(A_q, A_v, gh, r_q, r_v):
        """(I - gh J) k = r for J = [[0, I], [A_q, A_v]], by the 6x6 Schur complement."""
        S = _EYE6 - gh * A_v - (gh * gh) * A_q
        k_v = _dgesv(S, r_v + gh * A_q.dot(r_q))[2]
        return r_q + gh * k_v, k_v

    def _rosenbrock(self, m: Tableau, q, qd, u: Interface, dt: float, a0, A_q, A_v):
        """One step of the Rosenbrock method m of x = (q, qd): the 12x12 stage matrix
        I - h g J is factorised once, the stage combinations are products with the tableau
        (few numpy calls: on this 6-DOF system their count, not their flops, is the cost)."""
        J = self._J
        J[6:, :6] = A_q
        J[6:, 6:] = A_v
        lu, piv, _ = _dgetrf(_EYE12 - (m.g * dt) * J)
        x = np.concatenate([q, qd])
        K = self._K
        f = self._f
        f[:6], f[6:] = qd, a0
        K[0] = _dgetrs(lu, piv, dt * f)[0]
        for i in (1, 2, 3):
            if m.a[i, :i].any():
                y = x + m.a[i, :i].dot(K[:i])
                f[:6] = y[6:]
                f[6:] = self.acceleration(y[:6], y[6:], u)
            else:  # the stage's argument is x: f(x)
                f[:6], f[6:] = qd, a0
            K[i] = _dgetrs(lu, piv, dt * (f + J.dot(m.gamma[i, :i].dot(K[:i]))))[0]
        self.last_error = m.e.dot(K)  # the embedded solution's difference
        x = x + m.b.dot(K)
        return x[:6], x[6:]

    def _adaptive(self, q, qd, u: Interface, h: float, tolerance: float):
        """[0, h] in RODAS3 sub-steps under error control (the kernel's ``adaptive``): the
        next sub-step sized as if the error were first order in it (0.9 / err, within
        [0.2, 4]: what the estimate does where a joint creeps or sticks), and a sub-step
        rejected a second time in a row shrinks by 10 (its error did not fall with the step
        even so: a sticking joint's fast relaxation)."""
        done, dt = 0.0, min(self.dt_proposal, h) if self.dt_proposal > 0 else h
        rejections = tried = 0
        scaled = None  # the scaled error estimate of the last sub-step
        rejected = None  # the scaled error estimate of the last rejected sub-step
        fresh = False  # a0, A_q, A_v all evaluated at this sub-step's start
        while done < h:
            if tried == MAX_ADAPTIVE_SUBSTEPS:
                raise StepFailed(
                    f"{tried} sub-steps reached only {done:.6g} s of the "
                    f"{h:g} s step ({_worst(scaled, rejected)})"
                )
            tried += 1
            last = dt >= h - done
            this_dt = h - done if last else dt
            kept_ok = self.kept is not None and self.kept_age < JACOBIAN_MAX_AGE
            if rejections == 0 and done == 0.0 and kept_ok and self._at_end(q, qd):
                a0, A_q, A_v = self._from_end(q, qd, u)
                fresh = self.end[4]
            elif rejections == 0:
                a0, A_q, A_v, fresh = self._substep_start(q, qd, u, False)
            elif not fresh:  # rejected with the kept Jacobian: this start's own
                a0, A_q, A_v, fresh = self._substep_start(q, qd, u, True)
            q1, qd1 = self._rosenbrock(RODAS3, q, qd, u, this_dt, a0, A_q, A_v)
            scale = tolerance * h * (1.0 + np.abs(np.concatenate([q, qd])))
            with np.errstate(over="ignore"):  # an estimate beyond any tolerance: inf
                scaled = self.last_error / scale
                err = float(np.sqrt(np.mean(scaled**2)))
            self.substep_count += 1
            if not np.isfinite(q1.sum() + qd1.sum()):
                return q1, qd1  # the caller finds the state non-finite
            if not err <= np.finfo(float).max:  # a finite estimate beyond any tolerance
                err = np.finfo(float).max
            factor = min(4.0, max(0.2, 0.9 / max(err, 1e-12)))
            if err > 1.0:
                rejected = scaled
                rejections += 1
                dt = this_dt * (0.1 if rejections >= 2 else factor)
                if dt < MIN_SUBSTEP * h:
                    raise StepFailed(
                        f"the error control asked for a sub-step of {dt:.3g} s, "
                        f"below {MIN_SUBSTEP:g} of the step, at {done:.6g} s "
                        f"into it ({_worst(scaled, rejected)})"
                    )
                continue
            rejections = 0
            self.kept_age += 1
            q, qd = q1, qd1
            done = h if last else done + this_dt
            if not last or this_dt == dt:
                dt = this_dt * factor
        self.dt_proposal = dt
        return q, qd

    def step(
        self,
        q,
        qd,
        u: Interface,
        h: float,
        solver: str = "ros34pw2",
        substeps: int = 1,
        tolerance: float = 0.0,
    ):
        """Advance (q, qd) by ``h`` seconds in ``substeps`` equal sub-steps (with a friction
        law, the default solver and ``tolerance`` > 0 - the mechanics unit's parameter: RODAS3
        sub-steps under error control to ``tolerance`` x ``h``);
        returns (q, qd, qdd at the end)."""
        if self.error_controlled(u, solver, tolerance):
            q, qd = self._adaptive(q, qd, u, h, tolerance)
            return q, qd, self.evaluate_end(q, qd, u, error_controlled=True)
        dt = h / substeps
        for s in range(substeps):
            if s == 0 and self._at_end(q, qd) and self.end[4]:
                a0, A_q, A_v = self._from_end(q, qd, u)
            else:
                a0, A_q, A_v = self._derivatives(q, qd, u)
            if solver == "ros34pw2":
                q, qd = self._rosenbrock(ROS34PW2, q, qd, u, dt, a0, A_q, A_v)
                continue
            if solver == "linear_implicit_euler":
                k_q, k_v = self._solve_stage(A_q, A_v, dt, qd, a0)
                q, qd = q + dt * k_q, qd + dt * k_v
                continue
            gh = GAMMA_ROS2 * dt
            k1_q, k1_v = self._solve_stage(A_q, A_v, gh, qd, a0)
            q1, qd1 = q + dt * k1_q, qd + dt * k1_v
            a1 = self.acceleration(q1, qd1, u)
            k2_q, k2_v = self._solve_stage(A_q, A_v, gh, qd1 - 2.0 * k1_q, a1 - 2.0 * k1_v)
            q = q + dt * (1.5 * k1_q + 0.5 * k2_q)
            qd = qd + dt * (1.5 * k1_v + 0.5 * k2_v)
        return q, qd, self.evaluate_end(q, qd, u, error_controlled=False)

    # ---- outputs --------------------------------------------------------------------------

    def link_poses(self, q) -> np.ndarray:
        """(42,) poses of DH frames 1..6 in the base frame, each position (m) then quaternion
        x y z w."""
        pin.forwardKinematics(self.model, self.data, q)
        oMi = self.data.oMi
        return np.concatenate([pin.SE3ToXYZQUAT(oMi[i]) for i in range(1, 7)])

    def flange_pose(self):
        """pin.SE3 of the flange; call after :meth:`link_poses` (forward kinematics) at q."""
        return pin.updateFramePlacement(self.model, self.data, self.flange)

    def energies(self, q, qd) -> tuple[float, float, float]:
        """(link kinetic, rotor kinetic, potential) energy in J; rotor = 1/2 B_m qd^2 (Eq. 29)."""
        e_total = float(pin.computeKineticEnergy(self.model, self.data, q, qd))  # with armature
        e_rotor = 0.5 * float(self.model.armature @ (qd * qd))
        return (
            e_total - e_rotor,
            e_rotor,
            float(pin.computePotentialEnergy(self.model, self.data, q)),
        )
