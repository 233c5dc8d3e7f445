"""A physically consistent set of link inertials that produces identified base parameters.

Each link's ten parameters are written through its pseudo-inertia matrix (Wensing, Kim,
Slotine, "Linear matrix inequalities for physically consistent inertial parameter
identification", IEEE RA-L 3(1), 2018, Eq. 7):

    J = [[Sigma, h], [h^T, m]],  Sigma = tr(I_o)/2 1 - I_o,  h = m c

(I_o the inertia about the link frame's origin). J positive definite is exactly a mass
distribution of positive density: positive mass, positive definite inertia about the CoM
meeting the triangle inequality. With ``J = L L^T``, L lower triangular with positive
(exponential) diagonal - the log-Cholesky parametrisation (Rucker and Wensing, IEEE RA-L 7(2),
2022) - every value of the 10 numbers is consistent, so an unconstrained nonlinear least
squares finds the set: match the base parameters (scaled by their standard deviations) and,
with a small weight, stay near a prior set (the robot file the identification started from)
along what the data cannot see.
"""

from __future__ import annotations

import numpy as np

from cosim.identification.regressor import PARAMS_PER_LINK

N = 6
_LOWER = np.tril_indices(4)
_DIAG = np.array([i == j for i, j in zip(*_LOWER)])
PRIOR_WEIGHT = 3e-2  # of the prior's pull (relative) against the base parameters' fit (in std)
MAX_EVALUATIONS = 300  # of the fit (each one costs a numerical Jacobian of 60 columns)
ROUND_EVALUATIONS = 30  # the fit runs in rounds of this many, see consistent_parameters
COST_RESOLUTION = 1e-3  # a round's drop of the cost (squares of standard deviations) below this
# changes no written value by a measurable amount: the fit stops


def pseudo_inertia(phi_link: np.ndarray) -> np.ndarray:
    m, h = phi_link[0], phi_link[1:4]
    ixx, ixy, iyy, ixz, iyz, izz = phi_link[4:]
    I_o = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    J = np.empty((4, 4))
    J[:3, :3] = 0.5 * np.trace(I_o) * np.eye(3) - I_o
    J[:3, 3] = J[3, :3] = h
    J[3, 3] = m
    return J


def parameters_of(J: np.ndarray) -> np.ndarray:
    Sigma = J[:3, :3]
    I_o = np.trace(Sigma) * np.eye(3) - Sigma
    return np.array(
        [J[3, 3], *J[:3, 3], I_o[0, 0], I_o[0, 1], I_o[1, 1], I_o[0, 2], I_o[1, 2], I_o[2, 2]]
    )


def _theta_of(phi: np.ndarray) -> np.ndarray:
    out = []
    for k in range(N):
        L = np.linalg.cholesky(pseudo_inertia(phi[k * PARAMS_PER_LINK : (k + 1) * PARAMS_PER_LINK]))
        values = L[_LOWER].copy()
        values[_DIAG] = np.log(values[_DIAG])
        out.append(values)
    return np.concatenate(out)


def _phi_of(theta: np.ndarray) -> np.ndarray:
    out = []
    for values in theta.reshape(N, PARAMS_PER_LINK):
        L = np.zeros((4, 4))
        v = values.copy()
        v[_DIAG] = np.exp(v[_DIAG])
        L[_LOWER] = v
        out.append(parameters_of(L @ L.T))
    return np.concatenate(out)


def is_consistent(phi: np.ndarray) -> bool:
    return all(
        np.linalg.eigvalsh(pseudo_inertia(phi[k * 10 : (k + 1) * 10]))[0] > 0 for k in range(N)
    )


def consistent_parameters(
    E: np.ndarray, beta: np.ndarray, beta_std: np.ndarray, phi_prior: np.ndarray
) -> np.ndarray:
    """Full parameters phi (60,), every link physically consistent, with ``E phi`` ~ beta."""
    from scipy.optimize import least_squares

    scale_beta = np.maximum(beta_std, 1e-9 * np.maximum(np.abs(beta), 1e-9))
    scale_prior = np.maximum(np.abs(phi_prior), 1e-4)

    def residual(theta):
        # a trial step far out overflows exp (a Cholesky diagonal): its residual is inf or NaN,
        # which least_squares rejects as a step, so it is no error to warn about
        with np.errstate(over="ignore", invalid="ignore"):
            phi = _phi_of(theta)
            return np.concatenate(
                [(E @ phi - beta) / scale_beta, PRIOR_WEIGHT * (phi - phi_prior) / scale_prior]
            )

    # in rounds, stopping when a round gains nothing measurable: least_squares' tolerances are
    # relative to the cost, and when the prior already meets the base parameters (a robot
    # identified against its own file) the cost is ~1e-3 and each iteration crawls along the
    # flat valley of what the data cannot see, to the evaluation limit
    theta, cost, used = _theta_of(phi_prior), np.inf, 0
    while used < MAX_EVALUATIONS:
        fit = least_squares(
            residual,
            theta,
            method="trf",
            x_scale="jac",
            max_nfev=min(ROUND_EVALUATIONS, MAX_EVALUATIONS - used),
        )
        used, theta = used + fit.nfev, fit.x
        if fit.status != 0 or cost - fit.cost < COST_RESOLUTION:  # converged, or no gain
            break
        cost = fit.cost
    return _phi_of(theta)
