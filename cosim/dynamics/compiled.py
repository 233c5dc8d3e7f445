"""Compiled Newton-Euler and Euler-Lagrange dynamics (C), with the RK4 loop of cosim.simulate.

- Newton-Euler: ``native/newton_euler.c``, the recursion of Eqs. 17-21 on the chain's constants
  (filled in at run time from the robot, :class:`_Model`); M from six unit-acceleration passes,
  c + g from one pass, as :mod:`cosim.dynamics.newton_euler` does.
- Euler-Lagrange: the closed form that :mod:`cosim.dynamics.lagrange_symbolic` derives from the
  symbolic model (Eqs. 6-16) and prints as C, one translation unit per robot (and payload).
- ``native/integrate.c``: forward dynamics (Cholesky solve of M θ̈ = τ - c - g), inverse dynamics
  (M θ̈ + c + g) and the fixed-step RK4 of :func:`cosim.simulate.simulate_forward` with the same
  arithmetic in the same order, on torques sampled beforehand.

The numpy modules stay the references; tests hold both to 1e-12. Generated sources and the
libraries are cached by :mod:`support.toolchain` (keyed by the generator, the robot's numbers,
the C sources and the compiler), so only the first use of a robot pays for sympy (seconds) and
the compiler.

A backend object (:data:`NEWTON_EULER`, :data:`LAGRANGE`) has the interface of the numpy
modules: ``parameters(robot, armature, payload)`` -> handle, then ``forward_dynamics``,
``inverse_dynamics``, ``mass_matrix``, ``gravity``, ``coriolis`` on it.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from cosim.robot import N_JOINTS, Robot
from support.toolchain import C_FLAGS, artifact, shared_library

NATIVE = Path(__file__).with_name("native")
SHARED_NATIVE = Path(__file__).parents[1] / "native"  # spd_solve.h, shared with the kinematics
SOURCES = (NATIVE / "newton_euler.c", NATIVE / "integrate.c")
HEADERS = (NATIVE / "dynamics.h", SHARED_NATIVE / "spd_solve.h")
GENERATOR = Path(__file__).with_name("lagrange_symbolic.py")
DYNAMICS_FLAGS = (*C_FLAGS, "-O3")
_METHOD_CODE = {"newton_euler": 0, "lagrange": 1}
_D = ctypes.c_double
_P = ctypes.c_void_p


class _Model(ctypes.Structure):
    """``cosim_model`` of native/dynamics.h."""

    _fields_ = [
        ("cos_alpha", _D * 6),
        ("sin_alpha", _D * 6),
        ("theta_offset", _D * 6),
        ("r_prev", _D * 18),
        ("mass", _D * 6),
        ("com", _D * 18),
        ("inertia", _D * 54),
        ("armature", _D * 6),
        ("base_acceleration", _D * 3),
    ]


def _robot_numbers(robot: Robot, payload: bool) -> str:
    """Every number the generated Euler-Lagrange code depends on, as text (for its cache key)."""
    links = robot.link_inertials(payload)
    parts = [robot.alpha, robot.a, robot.d, robot.theta_offset, robot.gravity]
    parts += [np.r_[link.mass, np.ravel(link.com), np.ravel(link.inertia)] for link in links]
    return ";".join(",".join(repr(float(x)) for x in np.ravel(p)) for p in parts)


def generated_lagrange_source(robot: Robot, payload: bool = True) -> Path:
    """The C file of the Euler-Lagrange closed form for ``robot`` (generated once, cached;
    prebuilt in a wheel for the packaged robot)."""
    import sympy

    def generate(partial: Path) -> None:
        from cosim.dynamics.lagrange_symbolic import c_source

        partial.write_text(c_source(robot, payload))

    return artifact(
        "el",
        ".c",
        [sympy.__version__, _robot_numbers(robot, payload)],
        [GENERATOR],
        generate,
        None,
        subdir="dynamics",
    )


def build_library(robot: Robot, payload: bool = True) -> Path:
    """The shared library of both methods for ``robot`` (compiled once, cached; prebuilt in a
    wheel for the packaged robot)."""
    sources = [*SOURCES, generated_lagrange_source(robot, payload)]
    return shared_library(
        "cosim_dynamics",
        DYNAMICS_FLAGS,
        sources,
        HEADERS,
        include_dirs=(NATIVE, SHARED_NATIVE),
        subdir="dynamics",
    )


@lru_cache(maxsize=16)
def _library(robot: Robot, payload: bool):
    lib = ctypes.CDLL(str(build_library(robot, payload)))
    lib.cosim_forward_dynamics.argtypes = [_P, ctypes.c_int, _P, _P, _P, _P]
    lib.cosim_forward_dynamics.restype = ctypes.c_int
    lib.cosim_inverse_dynamics.argtypes = [_P, ctypes.c_int, _P, _P, _P, _P]
    lib.cosim_inverse_dynamics.restype = None
    lib.cosim_inverse_dynamics_many.argtypes = [_P, ctypes.c_int, _P, _P, _P, ctypes.c_long, _P]
    lib.cosim_inverse_dynamics_many.restype = None
    lib.cosim_terms.argtypes = [_P, ctypes.c_int, _P, _P, _P, _P]
    lib.cosim_terms.restype = None
    lib.cosim_rk4.argtypes = [
        _P,
        ctypes.c_int,
        _P,
        _P,
        _P,
        _D,
        ctypes.c_long,
        ctypes.c_long,
        _P,
        _P,
    ]
    lib.cosim_rk4.restype = ctypes.c_long
    return lib


def _model(robot: Robot, armature: bool, payload: bool) -> _Model:
    links = robot.link_inertials(payload)
    ca, sa = np.cos(robot.alpha), np.sin(robot.alpha)
    r_prev = np.stack([robot.a, -sa * robot.d, ca * robot.d], axis=1)
    model = _Model()
    fields = {
        "cos_alpha": ca,
        "sin_alpha": sa,
        "theta_offset": robot.theta_offset,
        "r_prev": r_prev,
        "mass": [link.mass for link in links],
        "com": [link.com for link in links],
        "inertia": [link.inertia for link in links],
        "armature": robot.armature if armature else np.zeros(N_JOINTS),
        "base_acceleration": -np.asarray(robot.gravity, float),
    }
    for name, value in fields.items():
        getattr(model, name)[:] = np.ravel(np.asarray(value, dtype=float)).tolist()
    return model


class CompiledHandle:
    """One robot's library, model and method, with preallocated argument buffers."""

    def __init__(self, robot: Robot, method: str, armature: bool, payload: bool):
        self.lib = _library(robot, payload)
        self.model = _model(robot, armature, payload)
        self.method = _METHOD_CODE[method]
        self.name = method
        self._model_ptr = ctypes.addressof(self.model)
        self._in = np.zeros((3, N_JOINTS))
        self._M = np.zeros((N_JOINTS, N_JOINTS))
        self._out = np.zeros(N_JOINTS)
        self._ptr = [self._in[i].ctypes.data for i in range(3)]
        self._M_ptr, self._out_ptr = self._M.ctypes.data, self._out.ctypes.data

    def _load(self, *vectors) -> None:
        for i, v in enumerate(vectors):
            self._in[i] = v

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        self._load(q, qd, tau)
        p = self._ptr
        if self.lib.cosim_forward_dynamics(
            self._model_ptr, self.method, p[0], p[1], p[2], self._out_ptr
        ):
            raise ValueError(
                f"expected a positive definite mass matrix at q = "
                f"{self._in[0].tolist()}, Cholesky failed"
            )
        return self._out.copy()

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        self._load(q, qd, qdd)
        p = self._ptr
        self.lib.cosim_inverse_dynamics(
            self._model_ptr, self.method, p[0], p[1], p[2], self._out_ptr
        )
        return self._out.copy()

    def inverse_dynamics_many(self, q, qd, qdd) -> np.ndarray:
        """τ (n, 6) for n states (each argument (n, 6)), in one call."""
        q, qd, qdd = (np.ascontiguousarray(x, dtype=float) for x in (q, qd, qdd))
        if not q.shape == qd.shape == qdd.shape or q.ndim != 2 or q.shape[1] != N_JOINTS:
            raise ValueError(
                f"expected q, qd, qdd of one shape (n, {N_JOINTS}), got "
                f"{q.shape}, {qd.shape}, {qdd.shape}"
            )
        tau = np.empty_like(q)
        self.lib.cosim_inverse_dynamics_many(
            self._model_ptr,
            self.method,
            q.ctypes.data,
            qd.ctypes.data,
            qdd.ctypes.data,
            len(q),
            tau.ctypes.data,
        )
        return tau

    def terms(self, q, qd) -> tuple[np.ndarray, np.ndarray]:
        """(M (6, 6) with armature, c + g (6,))."""
        self._load(q, qd)
        self.lib.cosim_terms(
            self._model_ptr, self.method, self._ptr[0], self._ptr[1], self._M_ptr, self._out_ptr
        )
        return self._M.copy(), self._out.copy()

    def rk4(
        self, tau_samples: np.ndarray, q0, qd0, dt: float, n_steps: int, output_every: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """:func:`cosim.simulate._rk4` in C on ``tau_samples`` (2 n_steps + 1, 6): tau(0), then
        per step k tau(k dt + dt/2), tau(k dt + dt). Returns (q, qd) at the outputs."""
        tau = np.ascontiguousarray(tau_samples, dtype=float)
        if tau.shape != (2 * n_steps + 1, N_JOINTS):
            raise ValueError(
                f"expected tau samples of shape ({2 * n_steps + 1}, {N_JOINTS}), got {tau.shape}"
            )
        q0 = np.ascontiguousarray(q0, dtype=float)
        qd0 = np.ascontiguousarray(qd0, dtype=float)
        n_out = n_steps // output_every + 1
        q_out, qd_out = np.empty((n_out, N_JOINTS)), np.empty((n_out, N_JOINTS))
        failed = self.lib.cosim_rk4(
            self._model_ptr,
            self.method,
            tau.ctypes.data,
            q0.ctypes.data,
            qd0.ctypes.data,
            float(dt),
            int(n_steps),
            int(output_every),
            q_out.ctypes.data,
            qd_out.ctypes.data,
        )
        if failed:
            raise ValueError(
                f"expected a positive definite mass matrix, Cholesky failed in "
                f"RK4 step {failed - 1} (t = {(failed - 1) * dt:g} s)"
            )
        return q_out, qd_out


@dataclass(frozen=True)
class _Backend:
    """The numpy modules' interface on the compiled code of one method."""

    method: str

    def parameters(
        self, robot: Robot, armature: bool = False, payload: bool = True
    ) -> CompiledHandle:
        return _handle(robot, self.method, bool(armature), bool(payload))

    @staticmethod
    def forward_dynamics(h: CompiledHandle, q, qd, tau) -> np.ndarray:
        return h.forward_dynamics(q, qd, tau)

    @staticmethod
    def inverse_dynamics(h: CompiledHandle, q, qd, qdd) -> np.ndarray:
        return h.inverse_dynamics(q, qd, qdd)

    @staticmethod
    def mass_matrix(h: CompiledHandle, q) -> np.ndarray:
        return h.terms(q, np.zeros(N_JOINTS))[0]

    @staticmethod
    def gravity(h: CompiledHandle, q) -> np.ndarray:
        return h.terms(q, np.zeros(N_JOINTS))[1]

    @staticmethod
    def coriolis(h: CompiledHandle, q, qd) -> np.ndarray:
        return h.terms(q, qd)[1] - h.terms(q, np.zeros(N_JOINTS))[1]


@lru_cache(maxsize=64)
def _handle(robot: Robot, method: str, armature: bool, payload: bool) -> CompiledHandle:
    return CompiledHandle(robot, method, armature, payload)


NEWTON_EULER = _Backend("newton_euler")
LAGRANGE = _Backend("lagrange")
BACKENDS = {"newton_euler": NEWTON_EULER, "lagrange": LAGRANGE}
