"""Kinematics of the 6R spherical-wrist arm, in numpy straight from the modified DH table.

- ``fk``, ``frame_poses``: direct kinematics (paper Eqs. 1-2), ``jacobian``: geometric Jacobian.
- ``zyz_to_rotation`` / ``rotation_to_zyz``, ``pose_from_xyz_zyz`` / ``pose_to_xyz_zyz``: the ZYZ
  Euler angles the paper specifies its circle in (Eq. 4).
- ``ik_closed_form``: every solution (up to 8) of the PUMA-type arm (Craig, ch. 4, adapted to a
  shoulder offset a1, an elbow offset a3 and the flange distance d6), with configuration flags;
  ``select_branch``, ``nearest_solution`` and ``ik`` choose among them.
- ``ik_iterative``: damped least squares (Levenberg-Marquardt) on the 6D pose error, the
  counterpart of the toolbox's iterative solver the paper compares against (Section 2.4, Table 2).

Conventions: SI units, angles in rad, joint index 0..5 = joints 1..6. A pose is a 4x4 homogeneous
matrix of the flange (DH frame 6) in the base frame. Theta of DH row i is ``q[i] +
robot.theta_offset[i]``. Nothing here holds state: every function takes the robot and q.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Iterable, Iterator, NamedTuple

import numpy as np

from cosim.robot import N_JOINTS, Robot

TWO_PI = 2.0 * math.pi

# |sin| below which an Euler/wrist angle pair is degenerate (only their sum is determined).
_SINGULAR_SIN = 1e-12
# ZYZ: below this sin(beta) alpha is set to 0. Tiny, because gamma absorbs any alpha (see below).
_ZYZ_SINGULAR_SIN = 1e-14
# slack (rad) when testing a joint angle against its limit, for values that sit on the limit
_LIMIT_SLACK = 1e-12
_EYE3 = np.eye(3)

# --------------------------------------------------------------------------------------------
# Input checks (once, on entry)
# --------------------------------------------------------------------------------------------


def _as_q(q, name: str = "q") -> np.ndarray:
    arr = np.asarray(q, dtype=float)
    if arr.shape != (N_JOINTS,):
        raise ValueError(f"expected {name} of shape ({N_JOINTS},), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"expected finite {name}, got {arr.tolist()}")
    return arr


def _as_rotation(R, name: str = "R", tol: float = 1e-6) -> np.ndarray:
    arr = np.asarray(R, dtype=float)
    if arr.shape != (3, 3):
        raise ValueError(f"expected {name} of shape (3, 3), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"expected a finite rotation matrix {name}, got {arr.tolist()}")
    ortho = float(np.abs(arr.T @ arr - _EYE3).max())
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = arr.tolist()
    det = (
        r00 * (r11 * r22 - r12 * r21)
        - r01 * (r10 * r22 - r12 * r20)
        + r02 * (r10 * r21 - r11 * r20)
    )
    if ortho > tol or det < 0:
        raise ValueError(
            f"expected {name} to be a rotation matrix (R^T R = I to {tol}, "
            f"det +1), got |R^T R - I| = {ortho:.3g}, det {det:.6g}"
        )
    return arr


def _as_pose(T, name: str = "T") -> np.ndarray:
    arr = np.asarray(T, dtype=float)
    if arr.shape != (4, 4):
        raise ValueError(f"expected {name} of shape (4, 4), got shape {arr.shape}")
    x, y, z, one = arr[3].tolist()
    if max(abs(x), abs(y), abs(z), abs(one - 1.0)) > 1e-12:
        raise ValueError(
            f"expected the last row of {name} to be [0, 0, 0, 1], got {arr[3].tolist()}"
        )
    if not np.isfinite(arr[:3, 3]).all():
        raise ValueError(f"expected a finite position in {name}, got {arr[:3, 3].tolist()}")
    _as_rotation(arr[:3, :3], f"{name}[:3, :3]")
    return arr


# --------------------------------------------------------------------------------------------
# Direct kinematics (Eqs. 1-2) and the geometric Jacobian
# --------------------------------------------------------------------------------------------


@lru_cache(maxsize=32)
def _dh_constants(robot: Robot) -> tuple[np.ndarray, ...]:
    """Per-row constants of Eq. 1: cos/sin(alpha[i-1]), a[i-1], -sin(alpha) d_i, cos(alpha) d_i."""
    ca, sa = np.cos(robot.alpha), np.sin(robot.alpha)
    return ca, sa, robot.a.copy(), -sa * robot.d, ca * robot.d


def link_transforms(robot: Robot, q) -> np.ndarray:
    """(6, 4, 4): ``T[i]`` = frame i -> frame i+1 (DH row i+1) at joint angles ``q`` (rad), Eq. 1.

    ``Rx(alpha[i-1]) Dx(a[i-1]) Rz(theta_i) Dz(d_i)`` multiplied out, theta_i = q_i + offset_i.
    """
    q = _as_q(q)
    return _link_transforms(robot, q)


def _link_transforms(robot: Robot, q: np.ndarray) -> np.ndarray:
    ca, sa, a, y_d, z_d = _dh_constants(robot)
    theta = q + robot.theta_offset
    ct, st = np.cos(theta), np.sin(theta)
    T = np.zeros((N_JOINTS, 4, 4))
    T[:, 0, 0], T[:, 0, 1], T[:, 0, 3] = ct, -st, a
    T[:, 1, 0], T[:, 1, 1], T[:, 1, 2], T[:, 1, 3] = st * ca, ct * ca, -sa, y_d
    T[:, 2, 0], T[:, 2, 1], T[:, 2, 2], T[:, 2, 3] = st * sa, ct * sa, ca, z_d
    T[:, 3, 3] = 1.0
    return T


def frame_poses(robot: Robot, q) -> np.ndarray:
    """(7, 4, 4): DH frames 0 (base, identity) .. 6 (flange) in the base frame, Eq. 2 prefixes."""
    links = _link_transforms(robot, _as_q(q))
    poses = np.empty((N_JOINTS + 1, 4, 4))
    poses[0] = np.eye(4)
    for i in range(N_JOINTS):
        poses[i + 1] = poses[i] @ links[i]
    return poses


def fk(robot: Robot, q) -> np.ndarray:
    """(4, 4) flange pose 0T6 = 0T1 1T2 ... 5T6 (Eq. 2) at joint angles ``q`` (6,), rad; m."""
    links = _link_transforms(robot, _as_q(q))
    T = links[0]
    for i in range(1, N_JOINTS):
        T = T @ links[i]
    return T


def jacobian(robot: Robot, q) -> np.ndarray:
    """(6, 6) geometric Jacobian of the flange in the base frame: [v; omega] = J qd.

    Column i: ``[z_i x (p_6 - o_i); z_i]`` with z_i, o_i the axis and origin of DH frame i (in
    modified DH, joint i turns about z_i). Rows: linear velocity of the flange origin (m/s per
    rad/s), then angular velocity (rad/s per rad/s); = Pinocchio's LOCAL_WORLD_ALIGNED frame
    Jacobian of "flange".
    """
    return _jacobian_from_poses(frame_poses(robot, q))


def _jacobian_from_poses(poses: np.ndarray) -> np.ndarray:
    z = poses[1:, :3, 2]
    o = poses[1:, :3, 3]
    p = poses[-1, :3, 3]
    r = p - o
    J = np.empty((6, N_JOINTS))
    J[0] = z[:, 1] * r[:, 2] - z[:, 2] * r[:, 1]  # z x r
    J[1] = z[:, 2] * r[:, 0] - z[:, 0] * r[:, 2]
    J[2] = z[:, 0] * r[:, 1] - z[:, 1] * r[:, 0]
    J[3:] = z.T
    return J


# --------------------------------------------------------------------------------------------
# Rotations: ZYZ Euler angles, the rotation log and the 6D pose error
# --------------------------------------------------------------------------------------------


def _rz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def zyz_to_rotation(alpha: float, beta: float, gamma: float) -> np.ndarray:
    """(3, 3) rotation ``Rz(alpha) Ry(beta) Rz(gamma)`` (intrinsic Z-Y'-Z'', as in Eq. 4), rad."""
    return _rz(float(alpha)) @ _ry(float(beta)) @ _rz(float(gamma))


def _wrap_pi(angle: float) -> float:
    """Angle in (-pi, pi]."""
    return angle if angle > -math.pi else angle + TWO_PI


def rotation_to_zyz(R, check: bool = True) -> tuple[float, float, float]:
    """ZYZ Euler angles (alpha, beta, gamma) of a rotation matrix, rad.

    Ranges: beta in [0, pi], alpha and gamma in (-pi, pi]. beta = atan2(|R[0:2, 2]|, R[2, 2]),
    alpha = atan2(R[1, 2], R[0, 2]); gamma is then read off the remaining rotation
    ``Ry(beta)^T Rz(alpha)^T R = Rz(gamma)``, so ``zyz_to_rotation(rotation_to_zyz(R)) == R`` to
    rounding even where alpha is poorly conditioned (beta near 0 or pi).
    Singular convention: when sin(beta) < 1e-14 (beta = 0 or pi, only alpha +- gamma is
    defined) alpha = 0 and gamma carries the whole rotation about z; e.g. the paper's circle
    orientation (0, 180, 180) deg comes back as (0, pi, pi).
    ``check=False`` skips the input check (for inner loops that pass a rotation they made).
    """
    R = _as_rotation(R) if check else R
    s_beta = math.hypot(R[0, 2], R[1, 2])
    beta = math.atan2(s_beta, R[2, 2])
    alpha = math.atan2(R[1, 2], R[0, 2]) if s_beta >= _ZYZ_SINGULAR_SIN else 0.0
    rest = _ry(beta).T @ _rz(alpha).T @ R
    gamma = math.atan2(rest[1, 0], rest[0, 0])
    return _wrap_pi(alpha), beta, _wrap_pi(gamma)


def pose_from_xyz_zyz(p, zyz) -> np.ndarray:
    """(4, 4) pose from a position (3,) in m and ZYZ angles (3,) in rad."""
    p = np.asarray(p, dtype=float)
    zyz = np.asarray(zyz, dtype=float)
    if p.shape != (3,) or zyz.shape != (3,):
        raise ValueError(f"expected p and zyz of shape (3,), got {p.shape} and {zyz.shape}")
    T = np.eye(4)
    T[:3, :3] = zyz_to_rotation(*zyz)
    T[:3, 3] = p
    return T


def pose_to_xyz_zyz(T) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`pose_from_xyz_zyz`: (position (3,) m, ZYZ angles (3,) rad)."""
    T = _as_pose(T)
    return T[:3, 3].copy(), np.array(rotation_to_zyz(T[:3, :3]))


def rotation_log(R) -> np.ndarray:
    """(3,) rotation vector omega (rad) with ``expm(skew(omega)) = R``, |omega| in [0, pi].

    Stable at both ends: near 0 by the series of theta/sin(theta); above pi/2 the axis u comes
    from the symmetric part ``(R + R^T)/2 - cos(theta) I = (1 - cos(theta)) u u^T`` and only its
    sign from the antisymmetric part (at exactly pi either sign is right).
    """
    R = np.asarray(R, dtype=float)
    v = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])  # sin(th) u
    s = math.sqrt(v @ v)
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    theta = math.atan2(s, c)
    if theta < 1e-4:
        return v * (1.0 + theta * theta / 6.0)  # theta / sin(theta), error O(theta^4)
    if c >= 0.0:  # theta <= pi/2: v / sin(theta) has absolute error ~eps
        return v * (theta / s)
    # theta > pi/2: the axis from v = sin(theta) u would lose digits as sin(theta) -> 0
    B = 0.5 * (R + R.T) - c * np.eye(3)
    k = int(np.argmax(np.diag(B)))
    u = B[:, k] / math.sqrt(B[k, k] * (1.0 - c))
    if u @ v < 0.0:
        u = -u
    return theta * u


def pose_error(T_target, T) -> np.ndarray:
    """(6,) error of pose ``T`` w.r.t. ``T_target``: [p_target - p (m); log(R_target R^T) (rad)].

    Both parts are in the base frame, so ``pose_error ~ J dq`` for a small joint step dq.
    """
    e = np.empty(6)
    e[:3] = T_target[:3, 3] - T[:3, 3]
    e[3:] = rotation_log(T_target[:3, :3] @ T[:3, :3].T)
    return e


# --------------------------------------------------------------------------------------------
# Closed-form inverse kinematics
# --------------------------------------------------------------------------------------------


class Branch(NamedTuple):
    """Configuration flags of a closed-form IK solution.

    - shoulder: "front" when the wrist centre lies on the +x1 side of the joint-1 axis (where the
      shoulder offset a1 points), "back" when the arm reaches over backwards (theta1 + pi).
    - elbow: "up" when, seen in the arm plane with the wrist centre to the right of the joint-1
      axis, the elbow (origin of frame 3) lies left of (above) the line from the joint-2 axis to
      the wrist centre; "down" otherwise.
    - wrist: "noflip" when sin(theta5) >= 0, "flip" for the partner (theta4 + pi, -theta5,
      theta6 + pi) with the same flange pose.
    """

    shoulder: str
    elbow: str
    wrist: str


SHOULDERS = ("front", "back")
ELBOWS = ("up", "down")
WRISTS = ("noflip", "flip")
ALL_BRANCHES = tuple(Branch(s, e, w) for s in SHOULDERS for e in ELBOWS for w in WRISTS)


@dataclass(frozen=True)
class IKSolution:
    """One joint vector q (6,), rad, within the joint limits, reaching the requested pose."""

    q: np.ndarray
    branch: Branch
    singular: tuple[str, ...] = ()  # subset of ("shoulder", "elbow", "wrist") met at this pose

    @property
    def shoulder(self) -> str:
        return self.branch.shoulder

    @property
    def elbow(self) -> str:
        return self.branch.elbow

    @property
    def wrist(self) -> str:
        return self.branch.wrist


@dataclass(frozen=True)
class IKResult:
    """Solutions of an IK request; a sequence of :class:`IKSolution` (empty -> ``ok`` False).

    ``reason`` says why it is empty (unreachable, joint limits, no such branch);
    ``n_candidates`` counts the solutions found before the joint limits were applied.
    """

    solutions: tuple[IKSolution, ...]
    reason: str = ""
    n_candidates: int = 0

    @property
    def ok(self) -> bool:
        return len(self.solutions) > 0

    @property
    def q(self) -> np.ndarray:
        """The first solution's q (6,); ValueError with the reason when there is none."""
        if not self.solutions:
            raise ValueError(f"no inverse-kinematics solution: {self.reason}")
        return self.solutions[0].q

    def __len__(self) -> int:
        return len(self.solutions)

    def __iter__(self) -> Iterator[IKSolution]:
        return iter(self.solutions)

    def __getitem__(self, index: int) -> IKSolution:
        return self.solutions[index]


@dataclass(frozen=True)
class _ArmGeometry:
    """The DH lengths the closed form needs (Craig's PUMA naming), m."""

    a0: float  # joint-1 axis offset along x0
    d1: float  # shoulder height
    a1: float  # shoulder offset
    a2: float  # upper arm
    a3: float  # elbow offset
    d4: float  # forearm
    d6: float  # wrist centre -> flange
    d_lat: float  # lateral offset d2 + d3
    L: float  # elbow -> wrist centre distance, hypot(a3, d4)
    phi: float  # atan2(d4, a3)


_ALPHA_PATTERN = np.array([0.0, -0.5, 0.0, -0.5, 0.5, -0.5]) * math.pi


@lru_cache(maxsize=32)
def _arm_geometry(robot: Robot) -> _ArmGeometry:
    if np.abs(robot.alpha - _ALPHA_PATTERN).max() > 1e-12:
        raise ValueError(
            "closed-form IK expects the PUMA-type twists alpha = [0, -90, 0, -90, "
            f"90, -90] deg, got {np.rad2deg(robot.alpha).round(6).tolist()} deg"
        )
    if abs(robot.a[4]) > 1e-12 or abs(robot.a[5]) > 1e-12 or abs(robot.d[4]) > 1e-12:
        raise ValueError(
            "closed-form IK expects a spherical wrist (a4 = a5 = d5 = 0), got "
            f"a4 = {robot.a[4]}, a5 = {robot.a[5]}, d5 = {robot.d[4]} m"
        )
    if not abs(robot.a[2]) > 0:
        raise ValueError(f"closed-form IK expects an upper arm a2 != 0, got {robot.a[2]} m")
    a, d = robot.a, robot.d
    return _ArmGeometry(
        a0=a[0],
        d1=d[0],
        a1=a[1],
        a2=a[2],
        a3=a[3],
        d4=d[3],
        d6=d[5],
        d_lat=d[1] + d[2],
        L=math.hypot(a[3], d[3]),
        phi=math.atan2(d[3], a[3]),
    )


def _rot_link(robot: Robot, i: int, theta: float) -> np.ndarray:
    """Rotation part of Eq. 1 for DH row i: Rx(alpha[i-1]) Rz(theta)."""
    ca, sa = _dh_constants(robot)[:2]
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [ca[i] * s, ca[i] * c, -sa[i]], [sa[i] * s, sa[i] * c, ca[i]]])


_RX_PLUS_90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def _wrist_angles(M: np.ndarray, theta4_seed: float) -> list[tuple[float, float, float, bool]]:
    """Both (theta4, theta5, theta6, singular) with ``Ry(theta4) Rz(theta5) Ry(theta6) = M``.

    With the twists -90, 90, -90 deg, 3R6 = Ry(th4) Rz(th5) Ry(th6) Rx(-90), so M = 3R6 Rx(90).
    Its column 1 is (-c4 s5, c5, s4 s5): theta5 = atan2(+-|.|, M11), theta4 from the column;
    theta6 is read off the remainder ``Rz(th5)^T Ry(th4)^T M = Ry(th6)``, which keeps the
    product exact even when theta4 is ill-conditioned. At |sin theta5| < 1e-12 (wrist
    singularity, only theta4 + theta6 defined) theta4 = ``theta4_seed``.
    """
    m0, m1, m2 = M.tolist()
    s5 = math.hypot(m0[1], m2[1])
    singular = s5 < _SINGULAR_SIN
    theta4 = theta4_seed if singular else math.atan2(m2[1], -m0[1])
    theta5 = math.atan2(s5, m1[1])
    out = []
    for th4, th5 in ((theta4, theta5), (theta4 + math.pi, -theta5)):
        c4, s4, c5, s5 = math.cos(th4), math.sin(th4), math.cos(th5), math.sin(th5)
        # row 0 of Rz(th5)^T Ry(th4)^T M = c5 (c4 m0 - s4 m2) + s5 m1 = (c6, 0, s6)
        n00 = c5 * (c4 * m0[0] - s4 * m2[0]) + s5 * m1[0]
        n02 = c5 * (c4 * m0[2] - s4 * m2[2]) + s5 * m1[2]
        out.append((th4, th5, math.atan2(n02, n00), singular))
    return out


def _into_limits(
    q: np.ndarray, lower: np.ndarray, upper: np.ndarray, seed: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Shift each angle of ``q`` (n, 6) by a multiple of 2 pi into [lower, upper], nearest ``seed``.

    Returns (q shifted (n, 6), fits (n, 6) bool: False where no representation is in the limits).
    """
    k_lo = np.ceil((lower - _LIMIT_SLACK - q) / TWO_PI)
    k_hi = np.floor((upper + _LIMIT_SLACK - q) / TWO_PI)
    k = np.minimum(np.maximum(np.round((seed - q) / TWO_PI), k_lo), k_hi)
    return np.clip(q + TWO_PI * k, lower, upper), k_lo <= k_hi


def _reach_reason(geo: _ArmGeometry, distances: list[float], rho: float) -> str:
    """Why no shoulder branch reaches the wrist centre (distances: front, back; m)."""
    if rho < abs(geo.d_lat):
        return (
            f"wrist centre {rho:.4g} m from the joint-1 axis, closer than the lateral "
            f"offset {abs(geo.d_lat):.4g} m"
        )
    reach_max, reach_min = abs(geo.a2) + geo.L, abs(abs(geo.a2) - geo.L)
    if min(distances) > reach_max:
        return (
            f"wrist centre {min(distances):.4g} m from the shoulder (joint-2 axis), "
            f"reach is {reach_max:.4g} m"
        )
    return (
        f"wrist centre {distances[0]:.4g} m (front) and {distances[1]:.4g} m (back) from the "
        f"shoulder (joint-2 axis), outside the arm's {reach_min:.4g}..{reach_max:.4g} m"
    )


def ik_closed_form(robot: Robot, T, q_seed=None) -> IKResult:
    """Every closed-form IK solution (up to 8) for the flange pose ``T`` (4, 4), within limits.

    Derivation (Craig's PUMA solution with a shoulder offset a1, lateral offset d2 + d3, elbow
    offset a3, forearm d4): the wrist centre w = p - d6 z6 (origin of frames 4, 5) depends on
    theta1..3 only, ``w = Rz(th1) [a1 + X, d_lat] + [a0, 0, d1]`` in the horizontal plane and
    height ``d1 - Y``, with ``(X, Y) = Rot(th2) (a2 + L cos psi, L sin psi)``, psi = th3 + phi,
    L = hypot(a3, d4), phi = atan2(d4, a3). Hence
    theta1 = atan2(w_y, w_x) - atan2(d_lat, +-r), r = sqrt(rho^2 - d_lat^2) (front / back);
    cos psi = (X^2 + Y^2 - a2^2 - L^2) / (2 a2 L) (checked to be in [-1, 1] before use; elbow
    up / down); theta2 = atan2(Y, X) - atan2(L sin psi, a2 + L cos psi); the wrist angles from
    3R6 = 0R3^T R (see ``_wrist_angles``; noflip / flip).

    Joint limits: each angle is shifted by a multiple of 2 pi into [q_lower, q_upper]; where two
    representations fit (joint 6 at +-350 deg, joint 4 at +-185 deg, joint 2 below -180 deg) the
    one nearest ``q_seed`` (default zeros) is returned, so a branch appears once. Solutions that
    fit no representation are dropped.
    Singularities: wrist (sin theta5 = 0): theta4 = q_seed[3] (noflip; +pi for flip), theta6
    takes the rest. Shoulder (wrist centre on the joint-1 axis): theta1 = q_seed[0] (front; +pi
    for back). Elbow (arm stretched or folded): the up/down solutions coincide; both returned.
    Unreachable poses and poses whose solutions all violate the limits give an empty result with
    the reason; no exception, no NaN.
    """
    geo = _arm_geometry(robot)
    T = _as_pose(T)
    seed = np.zeros(N_JOINTS) if q_seed is None else _as_q(q_seed, "q_seed")
    theta_seed = (seed + robot.theta_offset).tolist()
    R = T[:3, :3]
    wx, wy, wz = (T[:3, 3] - geo.d6 * R[:, 2]).tolist()  # wrist centre, base frame
    wx, Y = wx - geo.a0, geo.d1 - wz
    rho = math.hypot(wx, wy)
    r2 = rho * rho - geo.d_lat * geo.d_lat
    if r2 < -1e-12:
        return IKResult((), _reach_reason(geo, [math.inf], rho), 0)
    r0 = math.sqrt(max(r2, 0.0))
    shoulder_singular = rho < _SINGULAR_SIN

    candidates: list[tuple[tuple[float, ...], Branch, tuple[str, ...]]] = []
    distances = []
    for shoulder, sign in zip(SHOULDERS, (1.0, -1.0)):
        r = sign * r0
        if shoulder_singular:
            theta1 = theta_seed[0] + (0.0 if shoulder == "front" else math.pi)
        else:
            theta1 = math.atan2(wy, wx) - math.atan2(geo.d_lat, r)
        X = r - geo.a1
        distances.append(math.hypot(X, Y))
        K = (X * X + Y * Y - geo.a2 * geo.a2 - geo.L * geo.L) / (2.0 * geo.a2)  # = L cos psi
        if abs(K) > geo.L * (1.0 + 1e-12):
            continue
        root = math.sqrt(max((geo.L - K) * (geo.L + K), 0.0))  # = L |sin psi|
        elbow_singular = root < _SINGULAR_SIN * geo.L
        R01 = _rot_link(robot, 0, theta1)
        R_rx90 = R @ _RX_PLUS_90
        for elbow in ELBOWS:
            s = root if (elbow == "up") == (shoulder == "front") else -root
            theta3 = math.atan2(s, K) - geo.phi
            theta2 = math.atan2(Y, X) - math.atan2(s, geo.a2 + K)
            R03 = R01 @ _rot_link(robot, 1, theta2) @ _rot_link(robot, 2, theta3)
            M = R03.T @ R_rx90
            for wrist, (th4, th5, th6, wrist_singular) in zip(
                WRISTS, _wrist_angles(M, theta_seed[3])
            ):
                theta = (theta1, theta2, theta3, th4, th5, th6)
                flags = tuple(
                    name
                    for name, on in (
                        ("shoulder", shoulder_singular),
                        ("elbow", elbow_singular),
                        ("wrist", wrist_singular),
                    )
                    if on
                )
                candidates.append((theta, Branch(shoulder, elbow, wrist), flags))
    if not candidates:
        return IKResult((), _reach_reason(geo, distances, rho), 0)

    thetas = np.array([theta for theta, _, _ in candidates])
    q_all, fits = _into_limits(thetas - robot.theta_offset, robot.q_lower, robot.q_upper, seed)
    keep = fits.all(axis=1)
    solutions = tuple(
        IKSolution(q, branch, flags)
        for (_, branch, flags), q, ok in zip(candidates, q_all, keep)
        if ok
    )
    if solutions:
        return IKResult(solutions, "", len(candidates))
    rejected = "; ".join(
        f"{'/'.join(branch)}: joint " + ", ".join(str(j + 1) for j in np.flatnonzero(~ok))
        for (_, branch, _), ok in zip(candidates, fits)
    )
    return IKResult(
        (),
        f"all {len(candidates)} solutions violate the joint limits ({rejected})",
        len(candidates),
    )


def _check_choice(name: str, value, allowed: tuple[str, ...]) -> None:
    if value is not None and value not in allowed:
        raise ValueError(f"expected {name} in {allowed} or None, got {value!r}")


def select_branch(
    solutions: Iterable[IKSolution],
    shoulder: str | None = None,
    elbow: str | None = None,
    wrist: str | None = None,
) -> IKResult:
    """The solutions on the given branch (None = any), as an :class:`IKResult`.

    ``select_branch(ik_closed_form(robot, T), "front", "up", "noflip").q`` is that branch's q.
    """
    _check_choice("shoulder", shoulder, SHOULDERS)
    _check_choice("elbow", elbow, ELBOWS)
    _check_choice("wrist", wrist, WRISTS)
    wanted = {"shoulder": shoulder, "elbow": elbow, "wrist": wrist}
    chosen = tuple(
        sol
        for sol in solutions
        if all(v is None or getattr(sol, k) == v for k, v in wanted.items())
    )
    n_candidates = getattr(solutions, "n_candidates", len(chosen))
    if chosen:
        return IKResult(chosen, "", n_candidates)
    text = ", ".join(f"{k}={v}" for k, v in wanted.items() if v is not None)
    reason = f"no solution with {text} within the joint limits"
    if getattr(solutions, "reason", ""):
        reason += f" ({solutions.reason})"
    return IKResult((), reason, n_candidates)


def _joint_distance(q: np.ndarray, q_seed: np.ndarray, wrap: bool) -> float:
    dq = q - q_seed
    if wrap:
        dq = (dq + math.pi) % TWO_PI - math.pi
    return float(np.sqrt(dq @ dq))


def nearest_solution(
    solutions: Iterable[IKSolution], q_seed, wrap: bool = True
) -> IKSolution | None:
    """The solution nearest ``q_seed`` (6,) in joint space (Euclidean, rad); None if empty.

    ``wrap=True`` measures each joint difference modulo 2 pi (in [-pi, pi)); ``wrap=False``
    uses the plain difference, the motion the joints would really make.
    """
    q_seed = _as_q(q_seed, "q_seed")
    best, best_d = None, math.inf
    for sol in solutions:
        dist = _joint_distance(sol.q, q_seed, wrap)
        if dist < best_d:
            best, best_d = sol, dist
    return best


def ik(
    robot: Robot, T, q_seed=None, branch: Branch | tuple[str, str, str] | None = None
) -> IKResult:
    """Closed-form IK, optionally on one ``branch``, nearest to ``q_seed`` first.

    With a seed, each angle takes its representation nearest the seed (see ``ik_closed_form``),
    then the solutions are sorted by plain joint distance to the seed, so ``ik(...).q`` is the
    closest reachable configuration. Without a seed the branch order of ``ALL_BRANCHES`` is kept.
    """
    result = ik_closed_form(robot, T, q_seed)
    if branch is not None:
        if len(branch) != 3:
            raise ValueError(f"expected branch = (shoulder, elbow, wrist), got {branch!r}")
        result = select_branch(result, *branch)
    if q_seed is None or not result.ok:
        return result
    seed = _as_q(q_seed, "q_seed")
    ordered = sorted(result.solutions, key=lambda sol: _joint_distance(sol.q, seed, wrap=False))
    return IKResult(tuple(ordered), result.reason, result.n_candidates)


# --------------------------------------------------------------------------------------------
# Iterative inverse kinematics (Levenberg-Marquardt)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class IterativeResult:
    """Outcome of :func:`ik_iterative`.

    q (6,) rad, the last accepted iterate (within the joint limits); ``error`` = |pose_error|
    (position m and rotation rad in one 6-vector) there; ``iterations`` = steps tried.
    """

    q: np.ndarray
    converged: bool
    iterations: int
    error: float
    reason: str = ""


def ik_iterative(
    robot: Robot, T, q0, tol: float = 1e-10, max_iter: int = 200, damping: float = 1e-3
) -> IterativeResult:
    """Damped least squares (Levenberg-Marquardt) on the 6D pose error, from ``q0`` (6,), rad.

    Step ``(J^T J + mu I) dq = J^T e`` with e = ``pose_error(T, fk(q))`` and J the geometric
    Jacobian; mu starts at ``damping * max diag(J^T J)`` and adapts by the gain ratio (Nielsen's
    rule): small near a solution (Gauss-Newton speed), large far from it or near singularities.
    Each iterate is clipped into the joint limits (like the toolbox's solver the paper used,
    Section 2.4). Converged when |e| <= ``tol``. Never raises for an unreachable pose: it stops
    at a stationary point or after ``max_iter`` steps with ``converged=False`` and the reason.
    """
    T = _as_pose(T)
    if not tol > 0 or not damping > 0 or int(max_iter) < 1:
        raise ValueError(
            f"expected tol > 0, damping > 0, max_iter >= 1, got tol={tol}, "
            f"damping={damping}, max_iter={max_iter}"
        )
    lower, upper = robot.q_lower, robot.q_upper
    q = np.clip(_as_q(q0, "q0"), lower, upper)
    poses = frame_poses(robot, q)
    e = pose_error(T, poses[-1])
    err = float(np.linalg.norm(e))
    J = _jacobian_from_poses(poses)
    mu = damping * float(np.max(np.einsum("ij,ij->j", J, J)))
    nu = 2.0
    for it in range(int(max_iter)):
        if err <= tol:
            return IterativeResult(q, True, it, err)
        g = J.T @ e
        dq = np.linalg.solve(J.T @ J + mu * np.eye(N_JOINTS), g)
        if float(np.linalg.norm(dq)) <= 1e-15 * (1.0 + float(np.linalg.norm(q))):
            return IterativeResult(
                q,
                False,
                it,
                err,
                f"stalled at pose error {err:.3g} (local minimum, unreachable pose or joint limit)",
            )
        q_new = np.clip(q + dq, lower, upper)
        poses = frame_poses(robot, q_new)
        e_new = pose_error(T, poses[-1])
        err_new = float(np.linalg.norm(e_new))
        predicted = 0.5 * float(dq @ (mu * dq + g))
        gain = 0.5 * (err * err - err_new * err_new) / predicted if predicted > 0 else -1.0
        if gain > 0:
            q, e, err = q_new, e_new, err_new
            J = _jacobian_from_poses(poses)
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
            nu = 2.0
        else:
            mu *= nu
            nu *= 2.0
    if err <= tol:
        return IterativeResult(q, True, int(max_iter), err)
    return IterativeResult(
        q,
        False,
        int(max_iter),
        err,
        f"no convergence in {int(max_iter)} iterations, pose error {err:.3g}",
    )
