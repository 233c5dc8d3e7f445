"""The estimate: base inertial parameters and per-joint friction from the samples.

The measured joint torque is the links' and rotors' need plus friction (Eqs. 25-27):

    tau = Y_b(q, qd, qdd) beta + B qdd + T_f(qd; T_brk, w_brk, T_C, f_v)

with the rotors' reflected inertia ``B = J_m n^2`` from the motor data (it cannot be told apart
from link k's I_zz; docs/calibration.md). Given the six breakaway speeds w_brk the model is
linear in beta and in (T_brk - T_C, T_C, f_v) per joint; the breakaway speeds are found by
nonlinear least squares (``scipy.optimize.least_squares``) on the residual of that linear
solve (variable projection, Golub and Pereyra 1973), from the best of a coarse grid.

The linear solve is weighted least squares (Gautier and Poignet 2001): each joint's rows are
divided by the standard deviation of its residual, estimated from an ordinary solve, so every
joint counts by its noise. The covariance of the estimate is the sandwich
``A^-1 S A^-1`` (``A = W^T W`` of the weighted regressor W, ``S`` the long-run covariance of
the samples' terms ``W_k^T e_k`` by Newey and West, see :func:`newey_west`), its diagonal's
square roots the reported standard deviations: the residual of neighbouring samples is
correlated (the low-pass leaves 0.09 between neighbours of white noise, and what the model
misses is smooth in time), which ``A^-1`` alone, the covariance of white residuals, ignores
(Newey and West, Econometrica 55(3), 1987).

The friction columns are built at the full rate from the encoders' speed and low-passed like
the torque (parallel filtering); a joint's rows near a reversal, a stop or stick-slip are left
out (``Samples.resolved``, :func:`cosim.identification.data.prepare`): there the friction
torque changes by T_C over w_brk / 10 of speed, faster than the samples resolve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.friction import stribeck_shapes
from cosim.identification.data import MIN_SPEED, Samples
from cosim.identification.regressor import BaseParameters, regressor

N = 6
W_BRK_BOUNDS = (1e-3, 2.0)  # rad/s
W_BRK_GRID = np.geomspace(0.01, 1.0, 15)


@dataclass(frozen=True)
class Estimate:
    beta: np.ndarray  # (r,) base parameters
    beta_std: np.ndarray
    T_C: np.ndarray  # (6,) N*m
    T_C_std: np.ndarray
    T_brk: np.ndarray
    T_brk_std: np.ndarray
    f_v: np.ndarray  # N*m*s/rad
    f_v_std: np.ndarray
    w_brk: np.ndarray  # rad/s
    w_brk_std: np.ndarray
    sigma: np.ndarray  # (6,) residual standard deviation per joint (the weights), N*m
    residual_rms: np.ndarray  # (6,) unweighted, N*m, on the rows used
    torque_rms: np.ndarray  # (6,) RMS of the measured torque on those rows
    condition_number: float  # of the weighted regressor, unit-norm columns
    rows_used: np.ndarray  # (6,) rows per joint
    predicted: np.ndarray  # (K, 6) the model's torque on every sample


class _Problem:
    """The samples as rows: y = tau - B qdd, the base regressor, the row mask; and each joint's
    Gram blocks of the base regressor, so that a solve at new breakaway speeds costs only the
    friction columns' products (each joint's three friction columns touch only its rows)."""

    def __init__(self, robot, base: BaseParameters, s: Samples):
        self.base = base
        self.s = s
        self.r = base.rank
        Yb = base.columns(regressor(robot, s.q, s.qd, s.qdd)).reshape(len(s.t), N, -1)
        y = s.tau - robot.armature * s.qdd  # (K, 6)
        used = s.resolved  # (K, 6)
        self.Yb, self.y, self.used = Yb, y, used
        self.rows = [np.flatnonzero(used[:, j]) for j in range(N)]
        self.Y = [Yb[k, j] for j, k in enumerate(self.rows)]  # joint j's used rows (n_j, r)
        self.yj = [y[k, j] for j, k in enumerate(self.rows)]
        self.G = [Y.T @ Y for Y in self.Y]
        self.g = [Y.T @ yj for Y, yj in zip(self.Y, self.yj)]

    def friction(self, j: int, w_brk: float, rows=None) -> np.ndarray:
        """Joint j's friction columns (T_brk - T_C, T_C, f_v) on its used rows (n_j, 3): made
        at the full rate from the encoders' speed, then low-passed like the torque (parallel
        filtering, :func:`cosim.identification.data.prepare`)."""
        qd = self.s.qd_fine[:, j]
        s_st, _, s_c, _ = stribeck_shapes(qd, w_brk)
        full = np.column_stack([s_st, s_c, qd])
        return self.s.low_pass(full)[self.rows[j] if rows is None else rows]

    def solve(self, w_brk, sigma):
        """Weighted least squares at these breakaway speeds, by the normal equations of the
        weighted regressor W: (theta, the weighted residual on the used rows, W^T W)."""
        r = self.r
        A = np.zeros((r + 3 * N, r + 3 * N))
        b = np.zeros(r + 3 * N)
        F = [self.friction(j, w_brk[j]) for j in range(N)]
        for j in range(N):
            wt = 1.0 / sigma[j] ** 2
            f = slice(r + 3 * j, r + 3 * j + 3)
            A[:r, :r] += wt * self.G[j]
            A[:r, f] = wt * (self.Y[j].T @ F[j])
            A[f, :r] = A[:r, f].T
            A[f, f] = wt * (F[j].T @ F[j])
            b[:r] += wt * self.g[j]
            b[f] = wt * (F[j].T @ self.yj[j])
        theta = np.linalg.solve(A, b)
        res = [
            (self.yj[j] - self.Y[j] @ theta[:r] - F[j] @ theta[r + 3 * j : r + 3 * j + 3])
            / sigma[j]
            for j in range(N)
        ]
        return theta, np.concatenate(res), A

    def sigma_of(self, w_brk, sigma) -> np.ndarray:
        """Each joint's residual standard deviation (degrees of freedom counted per joint)."""
        theta, res, _ = self.solve(w_brk, sigma)
        p = len(theta) / N
        out, start = np.empty(N), 0
        for j in range(N):
            n = len(self.rows[j])
            part = res[start : start + n] * sigma[j]
            out[j] = np.sqrt(np.sum(part**2) / max(n - p, 1.0))
            start += n
        return np.maximum(out, 1e-12)

    def scores(self, theta, w_brk, sigma) -> np.ndarray:
        """Each sample's term W_k^T e_k (K, r + 18) of the weighted normal equations at the
        solution (W the weighted regressor, e the weighted residual; a joint's unused rows add
        nothing): what the sandwich covariance sums over time (:func:`newey_west`)."""
        r = self.r
        out = np.zeros((len(self.s.t), r + 3 * N))
        for j, k in enumerate(self.rows):
            F = self.friction(j, w_brk[j])
            f = slice(r + 3 * j, r + 3 * j + 3)
            e = (self.yj[j] - self.Y[j] @ theta[:r] - F @ theta[f]) / sigma[j] ** 2
            out[k, :r] += self.Y[j] * e[:, None]
            out[k, f] += F * e[:, None]
        return out

    def predict(self, theta, w_brk) -> np.ndarray:
        """The model's y on every sample (K, 6)."""
        r = self.r
        out = self.Yb @ theta[:r]
        every = np.arange(len(self.s.t))
        for j in range(N):
            out[:, j] += self.friction(j, w_brk[j], every) @ theta[r + 3 * j : r + 3 * j + 3]
        return out


def estimate(robot, base: BaseParameters, samples: Samples) -> Estimate:
    """Base parameters, friction and their standard deviations (see the module docstring)."""
    from scipy.optimize import least_squares

    p = _Problem(robot, base, samples)
    if min(len(k) for k in p.rows) < 10:
        raise ValueError(
            "a joint barely moves in this recording (fewer than 10 samples above "
            f"{MIN_SPEED} rad/s and clear of stick-slip): it cannot be identified"
        )
    sigma = np.ones(N)
    w = _grid_start(p, sigma)
    bounds = np.log(W_BRK_BOUNDS)
    for _ in range(2):  # weights from the residual, then the speeds with those weights
        sigma = p.sigma_of(w, sigma)
        fit = least_squares(
            lambda x: p.solve(np.exp(x), sigma)[1],
            np.log(w),
            bounds=bounds,
            method="trf",
            x_scale=1.0,
        )
        w = np.exp(fit.x)
    sigma = p.sigma_of(w, sigma)
    theta, _, A = p.solve(w, sigma)
    A_inv = np.linalg.inv(A)  # (W^T W)^-1 of the weighted regressor
    cov = A_inv @ newey_west(p.scores(theta, w, sigma), newey_west_lags(len(samples.t))) @ A_inv
    J = fit.jac  # of the projected residual in log w, at the last fit's end
    w_std = w * np.sqrt(np.diag(np.linalg.pinv(J.T @ J)))
    return _result(p, theta, cov, w, w_std, A, sigma)


def newey_west(scores: np.ndarray, lags: int) -> np.ndarray:
    """Long-run covariance of a series of score vectors (K, p), Bartlett weights over ``lags``
    lags (Newey and West 1987): positive semi-definite, and the plain sum of outer products
    for white scores."""
    S = scores.T @ scores
    for lag in range(1, lags + 1):
        G = scores[lag:].T @ scores[:-lag]
        S += (1.0 - lag / (lags + 1.0)) * (G + G.T)
    return S


def newey_west_lags(samples: int) -> int:
    """Newey and West's (1994) rule for the Bartlett window: ``floor(4 (K/100)^(2/9))`` lags
    for K samples (9 for a 20 s run at 200 samples/s)."""
    return int(4.0 * (samples / 100.0) ** (2.0 / 9.0))


def _grid_start(p: _Problem, sigma) -> np.ndarray:
    """Per joint, the grid speed with the smallest residual on that joint's rows (all joints
    tried at the same grid speed: each joint's friction columns touch only its own rows)."""
    best = np.full(N, np.inf)
    w = np.full(N, W_BRK_GRID[0])
    sizes = np.cumsum([0] + [len(k) for k in p.rows])
    for value in W_BRK_GRID:
        res = p.solve(np.full(N, value), sigma)[1]
        per_joint = np.array([np.sum(res[sizes[j] : sizes[j + 1]] ** 2) for j in range(N)])
        better = per_joint < best
        best[better], w[better] = per_joint[better], value
    return w


def _result(p: _Problem, theta, cov, w, w_std, A, sigma) -> Estimate:
    r = p.r
    std = np.sqrt(np.diag(cov))
    fr = theta[r:].reshape(N, 3)  # (T_brk - T_C, T_C, f_v) per joint
    fr_std = std[r:].reshape(N, 3)
    T_brk_std = np.array(
        [np.sqrt(cov[r + 3 * j : r + 3 * j + 2, r + 3 * j : r + 3 * j + 2].sum()) for j in range(N)]
    )  # var(d + T_C)
    y_model = p.predict(theta, w)
    predicted = y_model + (p.s.tau - p.y)  # + B qdd
    rms = np.array(
        [np.sqrt(np.mean((p.y[k, j] - y_model[k, j]) ** 2)) for j, k in enumerate(p.rows)]
    )
    tau_rms = np.array([np.sqrt(np.mean(p.s.tau[k, j] ** 2)) for j, k in enumerate(p.rows)])
    scale = np.sqrt(np.diag(A))
    eig = np.linalg.eigvalsh(A / np.outer(scale, scale))
    return Estimate(
        theta[:r],
        std[:r],
        fr[:, 1],
        fr_std[:, 1],
        fr[:, 0] + fr[:, 1],
        T_brk_std,
        fr[:, 2],
        fr_std[:, 2],
        w,
        w_std,
        sigma,
        rms,
        tau_rms,
        float(np.sqrt(eig[-1] / eig[0])),
        np.array([len(k) for k in p.rows]),
        predicted,
    )
