"""Recursive Newton-Euler dynamics of a revolute modified-DH chain (paper Eqs. 17-21).

Forward recursion in the link frames, i = 1..6, R = i-1 R_i, r = i-1 r_{i-1,i} (Craig, ch. 6):

    iω_i  = Rᵀ ω_{i-1} + θ̇_i z                                                   (Eq. 18)
    iω̇_i  = Rᵀ ω̇_{i-1} + (Rᵀ ω_{i-1}) × θ̇_i z + θ̈_i z
    ia_i  = Rᵀ (a_{i-1} + ω̇_{i-1} × r + ω_{i-1} × (ω_{i-1} × r))
    ia_ci = a_i + ω̇_i × r_ci + ω_i × (ω_i × r_ci)

from ω_0 = ω̇_0 = 0, a_0 = -γ (Eq. 17: gravity enters as an upward base acceleration). The
paper's printed Eq. 18 drops ω̇_{i-1} and the velocity product in the ω̇ line; the lines above are
the correct ones. Backward recursion (Eqs. 19-20; moments about the origin of frame i,
R' = i R_{i+1}, r' = i r_{i,i+1}):

    if_i = R' f_{i+1} + m_i a_ci
    iτ_i = I ω̇_i + ω_i × (I ω_i) + R' τ_{i+1} + r_ci × m_i a_ci + r' × (R' f_{i+1})

(the paper prints r_{i-1,i} in the last term; it is r_{i,i+1}), from f_7 = τ_7 = 0, and the joint
torque is the projection u_i = iτ_iᵀ z (Eq. 21), plus B_m θ̈ with armature (Eq. 30).

Arrangement for speed (the same equations, grouped into matrix products). Per link, after the
rotation into frame i, the state is ``s = [ω_i; ω̇'_i; a_i; θ̇_i]`` (10,) with
ω̇'_i = Rᵀ ω̇_{i-1} + θ̈_i z (ω̇_i without its velocity product). Every quantity the recursions need
is linear in s and in eight products of its entries, ω_a ω_b (a <= b) and ω_x θ̇_i, ω_y θ̇_i (the
velocity product of the ω̇ line is θ̇_i (Rᵀ ω_{i-1}) × z = θ̇_i [ω_y, -ω_x, 0]): the next link's
unrotated state ``[ω_i; ω̇_i; a_i + ω̇_i × r' + ω_i × (ω_i × r'); 0]`` and the link's wrench about
its origin ``[m_i a_ci; I ω̇_i + ω_i × I ω_i + r_ci × m_i a_ci]``. Those coefficients are tabulated
once per robot (:func:`parameters`; the quadratic ones by polarisation of the cross products),
so one link costs one rotation and one product. The backward step is
``[f_i; τ_i] = [[R', 0], [r'× R', R']] [f_{i+1}; τ_{i+1}] + wrench_i``.

The recursion runs on a batch of B states at once (columns): the mass matrix is B = 6
unit-acceleration calls without velocity and gravity, and forward dynamics is one batch of 7
(M and c + g) followed by a Cholesky solve of M θ̈ = τ - c - g.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from cosim.dynamics._linalg import local_rotations as _rotations
from cosim.dynamics._linalg import skew, solve_spd
from cosim.robot import Robot

N = 6
# the per-link state s = [ω; ω̇_raw; a; θ̇] (10,) and the eight products of it that the equations
# need: ω_a ω_b (a <= b) and ω_x θ̇, ω_y θ̇ (for (Rᵀ ω_{i-1}) x θ̇_i z = θ̇_i [ω_y, -ω_x, 0])
_PRODUCT_A = np.array([0, 1, 2, 0, 0, 1, 0, 1])
_PRODUCT_B = np.array([0, 1, 2, 1, 2, 2, 9, 9])
_N_STATE = 10
_DIAG = np.diag_indices(N)
_NEXT = slice(0, 10)  # [ω_i; ω̇_i; a_i + ω̇_i x r' + ω_i x (ω_i x r'); 0], unrotated
_WRENCH = slice(10, 16)  # [m a_ci; I ω̇ + ω x I ω + r_ci x m a_ci]


@dataclass(frozen=True, eq=False)
class NewtonEulerParameters:
    """The chain's constants (joint index 0..5 = joints 1..6), SI units."""

    cos_alpha: np.ndarray  # (6,)
    sin_alpha: np.ndarray  # (6,)
    theta_offset: np.ndarray  # (6,) rad
    skew_r_next: np.ndarray  # (6, 3, 3): i r_{i,i+1} x (zero for the last link)
    link_map: np.ndarray  # (6, 16, 18): outputs of link i from [s; ω_a ω_b] (module docstring)
    armature: np.ndarray  # (6,) kg*m^2 (zeros when off)
    base_acceleration: np.ndarray  # (3,) m/s^2, a_0 = -γ (Eq. 17)


def _link_map(mass, com, inertia, r_next) -> np.ndarray:
    """(16, 18) coefficients of one link's outputs in [s; products] (Eqs. 18, 20).

    ``s = [ω; ω̇_raw; a; θ̇]`` with ω̇_raw = Rᵀ ω̇_{i-1} + θ̈_i z; the velocity product of the ω̇ line
    of Eq. 18, θ̇_i (Rᵀ ω_{i-1}) x z = θ̇_i [ω_y, -ω_x, 0], comes in through the products ω_x θ̇
    and ω_y θ̇. Rows: the next link's unrotated state (10), then the wrench (6).
    """
    S_c, S_n, eye = skew(com), skew(r_next), np.eye(3)
    L = np.zeros((16, _N_STATE + len(_PRODUCT_A)))
    # linear in ω̇ and a; columns 3:6 act on the true ω̇
    L[0:3, 0:3] = eye  # ω_i
    L[3:6, 3:6] = eye  # ω̇_i
    L[6:9, 3:6], L[6:9, 6:9] = -S_n, eye  # a_i + ω̇ x r'
    L[10:13, 3:6], L[10:13, 6:9] = -mass * S_c, mass * eye  # m (a_i + ω̇ x r_c)
    L[13:16, 3:6] = inertia - mass * S_c @ S_c  # I ω̇ + r_c x m (ω̇ x r_c)
    L[13:16, 6:9] = mass * S_c  # r_c x m a_i

    def quadratic(w):  # the terms quadratic in ω, (16,)
        out = np.zeros(16)
        out[6:9] = np.cross(w, np.cross(w, r_next))
        w_w_c = np.cross(w, np.cross(w, com))
        out[10:13] = mass * w_w_c
        out[13:16] = np.cross(w, inertia @ w) + mass * np.cross(com, w_w_c)
        return out

    unit = np.eye(3)
    for col, (a, b) in enumerate(zip(_PRODUCT_A[:6], _PRODUCT_B[:6])):  # polarisation
        if a == b:
            L[:, _N_STATE + col] = quadratic(unit[a])
        else:
            L[:, _N_STATE + col] = (
                quadratic(unit[a] + unit[b]) - quadratic(unit[a]) - quadratic(unit[b])
            )
    L[:, _N_STATE + 6] = -L[:, 4]  # ω_x θ̇ enters ω̇_y with a minus sign
    L[:, _N_STATE + 7] = L[:, 3]  # ω_y θ̇ enters ω̇_x
    return L


@lru_cache(maxsize=64)
def parameters(robot: Robot, armature: bool = False, payload: bool = True) -> NewtonEulerParameters:
    """Arrays of ``robot`` for this module (cached per robot and flags)."""
    links = robot.link_inertials(payload)
    ca, sa = np.cos(robot.alpha), np.sin(robot.alpha)
    r_prev = np.stack([robot.a, -sa * robot.d, ca * robot.d], axis=1)
    r_next = np.vstack([r_prev[1:], np.zeros((1, 3))])
    link_map = np.array(
        [
            _link_map(
                link.mass, np.asarray(link.com, float), np.asarray(link.inertia, float), r_next[i]
            )
            for i, link in enumerate(links)
        ]
    )
    return NewtonEulerParameters(
        cos_alpha=ca,
        sin_alpha=sa,
        theta_offset=np.asarray(robot.theta_offset, dtype=float),
        skew_r_next=np.array([skew(r) for r in r_next]),
        link_map=link_map,
        armature=robot.armature.copy() if armature else np.zeros(N),
        base_acceleration=-np.asarray(robot.gravity, dtype=float),
    )


def _local_rotations(p, q: np.ndarray) -> np.ndarray:
    """i-1 R_i = Rx(alpha_{i-1}) Rz(theta_i) for all joints (Eq. 1): (6, 3, 3)."""
    return _rotations(q, p.theta_offset, p.cos_alpha, p.sin_alpha)


def rnea(
    p: NewtonEulerParameters, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, a0: np.ndarray
) -> np.ndarray:
    """Eqs. 17-21 on a batch: q (6,), qd and qdd (6, B), a0 (3, B) base accelerations -> u (6, B).

    Armature is not included (see :func:`inverse_dynamics`).
    """
    R_local = _local_rotations(p, q)
    B = qd.shape[1]
    rotate = np.zeros((N, _N_STATE, _N_STATE))  # Rᵀ on each of ω, ω̇, a (θ̇ is replaced)
    for block in (slice(0, 3), slice(3, 6), slice(6, 9)):
        rotate[:, block, block] = R_local.transpose(0, 2, 1)
    joint_rates = np.zeros((N, _N_STATE, B))  # + θ̇_i z, + θ̈_i z, θ̇_i
    joint_rates[:, 2] = joint_rates[:, 9] = qd
    joint_rates[:, 5] = qdd
    state = np.zeros((_N_STATE, B))  # ω_0 = ω̇_0 = 0, a_0 (Eq. 17)
    state[6:9] = a0
    wrenches = []
    for i in range(N):  # forward recursion, Eq. 18
        state = rotate[i] @ state + joint_rates[i]
        products = state[_PRODUCT_A] * state[_PRODUCT_B]
        out = p.link_map[i] @ np.concatenate((state, products))
        wrenches.append(out[_WRENCH])
        state = out[_NEXT]
    back = np.zeros((N - 1, 6, 6))  # [[R', 0], [r' x R', R']]
    back[:, 0:3, 0:3] = back[:, 3:6, 3:6] = R_local[1:]
    back[:, 3:6, 0:3] = p.skew_r_next[:-1] @ R_local[1:]
    u = np.empty((N, B))
    wrench = wrenches[N - 1]  # Eq. 19: f_7 = τ_7 = 0
    u[N - 1] = wrench[5]
    for i in range(N - 2, -1, -1):  # backward recursion, Eq. 20
        wrench = back[i] @ wrench + wrenches[i]
        u[i] = wrench[5]  # Eq. 21: u_i = τ_iᵀ z
    return u


def _column(x: np.ndarray) -> np.ndarray:
    return np.asarray(x, dtype=float).reshape(N, 1)


def inverse_dynamics(p: NewtonEulerParameters, q, qd, qdd) -> np.ndarray:
    """u = RNEA(θ, θ̇, θ̈) + B_m θ̈ (6,) N*m (Eqs. 17-21, 30)."""
    tau = rnea(p, q, _column(qd), _column(qdd), p.base_acceleration.reshape(3, 1))[:, 0]
    return tau + p.armature * qdd


def mass_matrix(p: NewtonEulerParameters, q) -> np.ndarray:
    """M(θ) (6, 6): column j is RNEA with θ̈ = e_j, no velocity, no gravity (+ B_m)."""
    M = rnea(p, q, np.zeros((N, N)), np.eye(N), np.zeros((3, N)))
    M[_DIAG] += p.armature
    return M


def gravity(p: NewtonEulerParameters, q) -> np.ndarray:
    """g(θ) (6,): RNEA at rest."""
    zero = np.zeros((N, 1))
    return rnea(p, q, zero, zero, p.base_acceleration.reshape(3, 1))[:, 0]


def coriolis(p: NewtonEulerParameters, q, qd) -> np.ndarray:
    """c(θ, θ̇) (6,): RNEA with θ̈ = 0 and no gravity."""
    return rnea(p, q, _column(qd), np.zeros((N, 1)), np.zeros((3, 1)))[:, 0]


def _mass_matrix_and_bias(p: NewtonEulerParameters, q, qd):
    """One batch of 7: columns 0..5 give M (+ B_m), column 6 gives c + g."""
    qd_batch = np.zeros((N, N + 1))
    qd_batch[:, N] = qd
    qdd_batch = np.eye(N, N + 1)
    a0 = np.zeros((3, N + 1))
    a0[:, N] = p.base_acceleration
    u = rnea(p, q, qd_batch, qdd_batch, a0)
    M = u[:, :N].copy()
    M[_DIAG] += p.armature
    return M, u[:, N]


def forward_dynamics(p: NewtonEulerParameters, q, qd, tau) -> np.ndarray:
    """θ̈ (6,) rad/s² solving M θ̈ = τ - c - g by Cholesky, M and c + g from one RNEA batch."""
    M, bias = _mass_matrix_and_bias(p, q, qd)
    return solve_spd(M, tau - bias)
