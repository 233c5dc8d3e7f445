"""Compiled direct and closed-form inverse kinematics (C, ``native/kinematics.c``).

The same algorithms as :mod:`cosim.kinematics` (its numpy functions stay the references; tests
hold both to 1e-12), for loops that solve many poses: :class:`CompiledKinematics` binds one
robot and keeps its argument buffers, so a call costs the C code plus one ctypes call.

- ``fk(q)`` -> (4, 4) flange pose (Eq. 2);
- ``ik_all(T, q_seed)`` -> (q (n, 6), branch indices into ``ALL_BRANCHES`` (n,), fits (n,)):
  every closed-form candidate (up to 8), each angle shifted into its limits nearest the seed;
- ``ik_nearest(T, q_seed)`` -> q (6,): ``cosim.kinematics.ik(robot, T, q_seed).q``, the
  solution within the limits nearest the seed (ValueError when there is none);
- ``ik_closed_form(T, q_seed)`` -> :class:`cosim.kinematics.IKResult`, as the numpy function
  (unreachable poses and poses outside the limits take the numpy path for the reason text);
- ``ik_iterative(T, q0, tol, max_iter, damping)`` -> :class:`cosim.kinematics.IterativeResult`:
  the Levenberg-Marquardt iteration of :func:`cosim.kinematics.ik_iterative` (a Cholesky solve
  of the damped normal equations where numpy uses LU: the iterates agree to rounding).

The library is compiled on first use and cached (:mod:`support.toolchain`).
"""

from __future__ import annotations

import ctypes
from functools import lru_cache
from pathlib import Path

import numpy as np

from cosim import kinematics as ref
from cosim.robot import N_JOINTS, Robot
from support.toolchain import C_FLAGS, shared_library

SOURCE = Path(__file__).with_name("native") / "kinematics.c"
HEADERS = (SOURCE.with_name("kinematics.h"), SOURCE.with_name("spd_solve.h"))  # it includes
MAX_SOLUTIONS = 8
_FITS_MASK = 0xFF
_SINGULAR_BITS = (("shoulder", 8), ("elbow", 9), ("wrist", 10))
_D = ctypes.c_double
_P = ctypes.c_void_p


class _Arm(ctypes.Structure):
    """``cosim_arm`` of native/kinematics.h."""

    _fields_ = [
        (name, _D * N_JOINTS)
        for name in (
            "cos_alpha",
            "sin_alpha",
            "a",
            "y_d",
            "z_d",
            "theta_offset",
            "q_lower",
            "q_upper",
        )
    ]
    _fields_ += [(name, _D) for name in ("a0", "d1", "a1", "a2", "d6", "d_lat", "L", "phi")]


def build_library() -> Path:
    """The compiled kinematics (prebuilt in a wheel, else built once into the cache, keyed by
    source and compiler)."""
    return shared_library("cosim_kinematics", C_FLAGS, [SOURCE], HEADERS, subdir="kinematics")


@lru_cache(maxsize=1)
def _library():
    lib = ctypes.CDLL(str(build_library()))
    lib.cosim_fk.argtypes = [_P, _P, _P]
    lib.cosim_fk.restype = None
    lib.cosim_ik.argtypes = [_P, _P, _P, _P, _P, _P]
    lib.cosim_ik.restype = ctypes.c_int
    lib.cosim_ik_nearest.argtypes = [_P, _P, _P, _P]
    lib.cosim_ik_nearest.restype = ctypes.c_int
    lib.cosim_ik_iterative.argtypes = [_P, _P, _P, _D, ctypes.c_int, _D, _P, _P, _P]
    lib.cosim_ik_iterative.restype = ctypes.c_int
    lib.cosim_fk_many.argtypes = [_P, _P, ctypes.c_long, _P]
    lib.cosim_fk_many.restype = None
    lib.cosim_ik_many.argtypes = [_P, _P, _P, ctypes.c_long, _P, _P, _P, _P]
    lib.cosim_ik_many.restype = None
    return lib


def _arm(robot: Robot) -> _Arm:
    ca, sa, a, y_d, z_d = ref._dh_constants(robot)
    geo = ref._arm_geometry(robot)  # checks the PUMA-type structure
    arm = _Arm()
    for name, value in (
        ("cos_alpha", ca),
        ("sin_alpha", sa),
        ("a", a),
        ("y_d", y_d),
        ("z_d", z_d),
        ("theta_offset", robot.theta_offset),
        ("q_lower", robot.q_lower),
        ("q_upper", robot.q_upper),
    ):
        getattr(arm, name)[:] = np.asarray(value, dtype=float).tolist()
    for name in ("a0", "d1", "a1", "a2", "d6", "d_lat", "L", "phi"):
        setattr(arm, name, float(getattr(geo, name)))
    return arm


class CompiledKinematics:
    """FK and closed-form IK of one robot in C (see the module docstring)."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.lib = _library()
        self.arm = _arm(robot)
        self._arm_ptr = _P(ctypes.addressof(self.arm))
        self._T = np.zeros((4, 4))
        self._q = np.zeros(N_JOINTS)
        self._seed = np.zeros(N_JOINTS)
        self._q_all = np.zeros((MAX_SOLUTIONS, N_JOINTS))
        self._branch = np.zeros(MAX_SOLUTIONS, dtype=np.intc)
        self._flags = np.zeros(MAX_SOLUTIONS, dtype=np.intc)
        # pointers made once: a ctypes call then converts nothing
        self._T_ptr, self._q_ptr = _P(self._T.ctypes.data), _P(self._q.ctypes.data)
        self._seed_ptr, self._q_all_ptr = _P(self._seed.ctypes.data), _P(self._q_all.ctypes.data)
        self._branch_ptr = _P(self._branch.ctypes.data)
        self._flags_ptr = _P(self._flags.ctypes.data)

    def fk(self, q) -> np.ndarray:
        """(4, 4) flange pose 0T6 at ``q`` (6,) rad (unchecked: float (6,))."""
        self._q[:] = q
        self.lib.cosim_fk(self._arm_ptr, self._q_ptr, self._T_ptr)
        return self._T.copy()

    def _solve(self, T, q_seed) -> int:
        self._T[:] = T
        self._seed[:] = 0.0 if q_seed is None else q_seed
        return self.lib.cosim_ik(
            self._arm_ptr,
            self._T_ptr,
            self._seed_ptr,
            self._q_all_ptr,
            self._branch_ptr,
            self._flags_ptr,
        )

    def ik_all(self, T, q_seed=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every candidate: (q (n, 6), branch index (n,), fits the limits (n,) bool)."""
        n = self._solve(T, q_seed)
        return (
            self._q_all[:n].copy(),
            self._branch[:n].copy(),
            (self._flags[:n] & _FITS_MASK) == 0,
        )

    def ik_nearest(self, T, q_seed) -> np.ndarray:
        """The solution within the limits nearest ``q_seed`` (plain joint distance), (6,)."""
        self._T[:] = T
        self._seed[:] = q_seed
        if self.lib.cosim_ik_nearest(self._arm_ptr, self._T_ptr, self._seed_ptr, self._q_ptr) < 0:
            raise ValueError(
                f"no inverse-kinematics solution: "
                f"{ref.ik_closed_form(self.robot, T, q_seed).reason}"
            )
        return self._q.copy()

    def ik_iterative(
        self, T, q0, tol: float = 1e-10, max_iter: int = 200, damping: float = 1e-3
    ) -> ref.IterativeResult:
        """:func:`cosim.kinematics.ik_iterative` in C (inputs unchecked: float (4, 4), (6,))."""
        self._T[:] = T
        self._seed[:] = q0
        iterations, error = ctypes.c_int(0), ctypes.c_double(0.0)
        status = self.lib.cosim_ik_iterative(
            self._arm_ptr,
            self._T_ptr,
            self._seed_ptr,
            float(tol),
            int(max_iter),
            float(damping),
            self._q_ptr,
            ctypes.byref(iterations),
            ctypes.byref(error),
        )
        q, its, err = self._q.copy(), iterations.value, error.value
        if status == 0:
            return ref.IterativeResult(q, True, its, err)
        reason = {
            1: f"stalled at pose error {err:.3g} (local minimum, unreachable pose or joint limit)",
            2: f"no convergence in {int(max_iter)} iterations, pose error {err:.3g}",
            3: f"singular damped normal equations at pose error {err:.3g}",
        }[status]
        return ref.IterativeResult(q, False, its, err, reason)

    def fk_many(self, q: np.ndarray) -> np.ndarray:
        """Flange poses (n, 4, 4) of joint vectors ``q`` (n, 6), in one call."""
        q = np.ascontiguousarray(q, dtype=float)
        T = np.empty((len(q), 4, 4))
        self.lib.cosim_fk_many(self._arm_ptr, q.ctypes.data, len(q), T.ctypes.data)
        return T

    def ik_many(self, T: np.ndarray, q_seed: np.ndarray):
        """:meth:`ik_all` for poses (n, 4, 4) and seeds (n, 6) in one call: (q (n, 8, 6),
        branch (n, 8), fits (n, 8), count (n,)); entries past ``count`` are unset."""
        T = np.ascontiguousarray(T, dtype=float)
        seed = np.ascontiguousarray(q_seed, dtype=float)
        n = len(T)
        q = np.zeros((n, MAX_SOLUTIONS, N_JOINTS))
        branch = np.zeros((n, MAX_SOLUTIONS), dtype=np.intc)
        flags = np.zeros((n, MAX_SOLUTIONS), dtype=np.intc)
        count = np.zeros(n, dtype=np.intc)
        self.lib.cosim_ik_many(
            self._arm_ptr,
            T.ctypes.data,
            seed.ctypes.data,
            n,
            q.ctypes.data,
            branch.ctypes.data,
            flags.ctypes.data,
            count.ctypes.data,
        )
        return q, branch, (flags & _FITS_MASK) == 0, count

    def ik_closed_form(self, T, q_seed=None) -> ref.IKResult:
        """:func:`cosim.kinematics.ik_closed_form` computed in C (checked inputs)."""
        T = ref._as_pose(T)
        seed = None if q_seed is None else ref._as_q(q_seed, "q_seed")
        n = self._solve(T, seed)
        flags = self._flags[:n]
        keep = (flags & _FITS_MASK) == 0
        if n == 0 or not keep.any():
            return ref.ik_closed_form(self.robot, T, seed)  # the reason, from the reference
        solutions = tuple(
            ref.IKSolution(
                self._q_all[c].copy(),
                ref.ALL_BRANCHES[self._branch[c]],
                tuple(name for name, bit in _SINGULAR_BITS if flags[c] >> bit & 1),
            )
            for c in range(n)
            if keep[c]
        )
        return ref.IKResult(solutions, "", n)


@lru_cache(maxsize=16)
def compiled_kinematics(robot: Robot) -> CompiledKinematics:
    """The :class:`CompiledKinematics` of ``robot`` (one per robot)."""
    return CompiledKinematics(robot)
