"""The joint-torque regressor and the robot's base inertial parameters.

Newton-Euler dynamics are linear in the ten inertial parameters of each link (Atkeson, An,
Hollerbach 1986): ``tau = Y(q, qd, qdd) phi`` with, per link, ``phi_k = [m, m c_x, m c_y,
m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` (inertia about the joint frame's origin, Pinocchio's
``Inertia.toDynamicParameters`` order); ``Y`` is Pinocchio's ``computeJointTorqueRegressor``.
The rotors' reflected inertia ``B = J_m n^2`` is known from the motor data and kept out of phi
(it adds to link k's I_zz and cannot be told apart from it).

Some columns of Y are zero or combinations of others for every motion: only the base
parameters ``beta = phi_b + K phi_d`` are identifiable (Gautier 1990). They are found by a QR
decomposition with column pivoting of Y stacked over random states (the structure of the arm,
not of any data set): ``Y P = Q R``, rank r, ``beta = P_b^T phi + R11^-1 R12 P_d^T phi``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.friction import stribeck_shapes

N = 6
PARAMS_PER_LINK = 10
PARAM_NAMES = ("m", "mc_x", "mc_y", "mc_z", "I_xx", "I_xy", "I_yy", "I_xz", "I_yz", "I_zz")
RANK_TOLERANCE = 1e-8  # |R_kk| / |R_00| below this: a dependent column


def _model(robot):
    from cosim.robot import pinocchio_model

    return pinocchio_model(robot, armature=False)


def inertial_parameters(robot) -> np.ndarray:
    """phi (60,): the robot's links (payload merged into link 6) as Pinocchio dynamic
    parameters, link after link."""
    model = _model(robot)
    return np.concatenate([model.inertias[k].toDynamicParameters() for k in range(1, N + 1)])


def parameter_names() -> list[str]:
    return [f"{name}[{k + 1}]" for k in range(N) for name in PARAM_NAMES]


def regressor(robot, q, qd, qdd, model=None) -> np.ndarray:
    """Y stacked over samples: (T*6, 60) for (T, 6) arrays; rows sample after sample."""
    import pinocchio as pin

    model = model or _model(robot)
    data = model.createData()
    q, qd, qdd = (np.atleast_2d(np.asarray(x, float)) for x in (q, qd, qdd))
    rows = np.empty((len(q) * N, N * PARAMS_PER_LINK))
    for k in range(len(q)):
        rows[k * N : (k + 1) * N] = pin.computeJointTorqueRegressor(
            model, data, q[k], qd[k], qdd[k]
        )
    return rows


def inverse_dynamics(robot, q, qd, qdd) -> np.ndarray:
    """Joint torque (T, 6) the links and rotors need: M(q) qdd + c + g + B qdd (N*m).

    Pinocchio's ``rnea`` adds the model's ``armature`` (B = J_m n^2) times qdd itself (the
    Pinocchio 4 in use does), so it is not added again here."""
    import pinocchio as pin

    from cosim.robot import pinocchio_model

    model = pinocchio_model(robot, armature=True)
    data = model.createData()
    q, qd, qdd = (np.atleast_2d(np.asarray(x, float)) for x in (q, qd, qdd))
    return np.array([pin.rnea(model, data, q[k], qd[k], qdd[k]) for k in range(len(q))])


@dataclass(frozen=True)
class BaseParameters:
    """Which combinations of phi are identifiable: ``beta = E phi`` (r, 60)."""

    independent: np.ndarray  # indices into phi of the r base columns
    dependent: np.ndarray  # indices of the others
    K: np.ndarray  # (r, 60 - r): beta = phi[independent] + K phi[dependent]
    E: np.ndarray  # (r, 60)

    @property
    def rank(self) -> int:
        return len(self.independent)

    def names(self) -> list[str]:
        """A readable name per base parameter: its leading full parameter and what joins it."""
        full = parameter_names()
        out = []
        for row, k in enumerate(self.independent):
            extra = [full[self.dependent[j]] for j in np.flatnonzero(np.abs(self.K[row]) > 1e-9)]
            out.append(full[k] + (f" (+{len(extra)})" if extra else ""))
        return out

    def of_robot(self, robot) -> np.ndarray:
        return self.E @ inertial_parameters(robot)

    def columns(self, Y: np.ndarray) -> np.ndarray:
        """The base regressor Y_b (rows, r): Y phi = Y_b beta for every phi."""
        return Y[:, self.independent]

    @classmethod
    def of(cls, robot, samples: int = 60, seed: int = 1) -> "BaseParameters":
        """From Y over ``samples`` random states (q in the limits, qd, qdd in +-3)."""
        from scipy.linalg import qr

        rng = np.random.default_rng(seed)
        q = rng.uniform(robot.q_lower, robot.q_upper, size=(samples, N))
        qd, qdd = rng.uniform(-3, 3, size=(2, samples, N))
        Y = regressor(robot, q, qd, qdd)
        _, R, P = qr(Y, mode="economic", pivoting=True)
        diag = np.abs(np.diag(R))
        r = int(np.sum(diag > RANK_TOLERANCE * diag[0]))
        K = np.linalg.solve(R[:r, :r], R[:r, r:])
        K[np.abs(K) < 1e-10] = 0.0
        independent, dependent = P[:r], P[r:]
        E = np.zeros((r, Y.shape[1]))
        E[np.arange(r), independent] = 1.0
        E[:, dependent] = K
        return cls(independent, dependent, K, E)


def friction_columns(qd: np.ndarray, w_brk: np.ndarray) -> np.ndarray:
    """Regressor of the Stribeck friction (Eqs. 25-26) for given breakaway speeds: per joint
    the columns of (T_brk - T_C), T_C and f_v; (T*6, 18) rows as :func:`regressor`.

    ``T_f = sqrt(2e) (T_brk - T_C) exp(-(w/w_St)^2) w/w_St + T_C tanh(w/w_Coul) + f_v w``,
    ``w_St = w_brk sqrt(2)``, ``w_Coul = w_brk / 10``.
    """
    qd = np.atleast_2d(qd)
    T = len(qd)
    s_st, _, s_c, _ = stribeck_shapes(qd, w_brk)
    cols = np.zeros((T, N, 3 * N))
    for j in range(N):
        cols[:, j, 3 * j] = s_st[:, j]
        cols[:, j, 3 * j + 1] = s_c[:, j]
        cols[:, j, 3 * j + 2] = qd[:, j]
    return cols.reshape(T * N, 3 * N)


def condition_number(base: BaseParameters, robot, q, qd, qdd, w_brk=None) -> float:
    """cond of [Y_b, friction columns] over the samples, each column scaled to unit norm."""
    w_brk = robot.friction.w_brk if w_brk is None else w_brk
    W = np.hstack([base.columns(regressor(robot, q, qd, qdd)), friction_columns(qd, w_brk)])
    W = W / np.maximum(np.linalg.norm(W, axis=0), 1e-300)
    s = np.linalg.svd(W, compute_uv=False)
    return float(s[0] / s[-1])
