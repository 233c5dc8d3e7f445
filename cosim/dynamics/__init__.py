"""Rigid-body dynamics of the robot, Eq. 5: M(θ) θ̈ + c(θ, θ̇) + g(θ) = u, by three methods.

- ``"lagrange"``: Euler-Lagrange (Eqs. 6-16), numpy, :mod:`cosim.dynamics.lagrange`;
- ``"newton_euler"``: recursive Newton-Euler (Eqs. 17-21), numpy,
  :mod:`cosim.dynamics.newton_euler`;
- ``"pinocchio"``: the library (RNEA, ABA, CRBA), :mod:`cosim.dynamics.library`.

``compiled=True`` runs ``"lagrange"`` and ``"newton_euler"`` as compiled C
(:mod:`cosim.dynamics.compiled`: the Euler-Lagrange closed form generated from the symbolic
model, the Newton-Euler recursion); the numpy modules are their references (equal to 1e-12).
Pinocchio is compiled C++ either way.

Every function takes ``armature`` (add B_m = J_m n² to the diagonal of M, Eqs. 28-30) and
``payload`` (include ``robot.payload`` in link 6). Joint vectors are (6,) in rad, rad/s, rad/s²,
N*m; inputs are checked on entry (ValueError: expected vs got). Friction and gears are not part of
these functions (see cosim.friction, cosim.drivetrain).

For loops that call the dynamics many times, :func:`forward_dynamics_function` and
:func:`inverse_dynamics_function` return unchecked callables bound to one method and model.
"""

from __future__ import annotations

import functools
from typing import Callable

import numpy as np

from cosim.dynamics import compiled, lagrange, library, newton_euler
from cosim.robot import N_JOINTS, Robot

METHODS = ("lagrange", "newton_euler", "pinocchio")
_BACKENDS = {"lagrange": lagrange, "newton_euler": newton_euler, "pinocchio": library}

__all__ = [
    "METHODS",
    "inverse_dynamics",
    "forward_dynamics",
    "mass_matrix",
    "coriolis",
    "gravity",
    "coriolis_matrix",
    "christoffel_symbols",
    "mass_matrix_derivative",
    "forward_dynamics_function",
    "inverse_dynamics_function",
    "check_joint_vector",
    "compiled_handle",
]


def _backend(method: str, compiled_code: bool = False):
    if method not in _BACKENDS:
        raise ValueError(f"expected method in {METHODS}, got {method!r}")
    if compiled_code and method in compiled.BACKENDS:
        return compiled.BACKENDS[method]
    return _BACKENDS[method]


def check_joint_vector(name: str, value) -> np.ndarray:
    """``value`` as a float array of shape (6,), finite; ValueError naming ``name`` otherwise."""
    array = np.asarray(value, dtype=float)
    if array.shape != (N_JOINTS,):
        raise ValueError(f"expected {name} of shape ({N_JOINTS},), got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"expected finite {name}, got {array.tolist()}")
    return array


_vector = check_joint_vector


def _handle(robot: Robot, method: str, armature: bool, payload: bool, compiled_code=False):
    if not isinstance(robot, Robot):
        raise ValueError(f"expected a cosim.robot.Robot, got {type(robot).__name__}")
    return _backend(method, compiled_code).parameters(robot, bool(armature), bool(payload))


def _bound(function: str, robot: Robot, method: str, armature, payload, compiled_code):
    """The backend's ``function`` ("inverse_dynamics", ...) of ``method`` with its first
    argument, the model of ``robot``, bound: unchecked, a function of the joint vectors."""
    backend = _backend(method, compiled_code)
    model = _handle(robot, method, armature, payload, compiled_code)
    return functools.partial(getattr(backend, function), model)


def _checked(function: str, robot: Robot, options: tuple, **vectors) -> np.ndarray:
    """The backend's ``function`` of the joint ``vectors`` (checked, by name in its order);
    ``options``: (method, armature, payload, compiled)."""
    bound = _bound(function, robot, *options)
    return bound(*(_vector(name, value) for name, value in vectors.items()))


def inverse_dynamics(
    robot: Robot, q, qd, qdd, method="pinocchio", armature=False, payload=True, compiled=False
) -> np.ndarray:
    """Joint torques u = M θ̈ + c + g (6,) N*m for the state (q, qd, qdd) (Eq. 5 / Eq. 30)."""
    options = (method, armature, payload, compiled)
    return _checked("inverse_dynamics", robot, options, q=q, qd=qd, qdd=qdd)


def forward_dynamics(
    robot: Robot, q, qd, tau, method="pinocchio", armature=False, payload=True, compiled=False
) -> np.ndarray:
    """Joint accelerations θ̈ = M⁻¹ (u - c - g) (6,) rad/s² for joint torques ``tau``."""
    options = (method, armature, payload, compiled)
    return _checked("forward_dynamics", robot, options, q=q, qd=qd, tau=tau)


def mass_matrix(
    robot: Robot, q, method="pinocchio", armature=False, payload=True, compiled=False
) -> np.ndarray:
    """Joint-space inertia matrix M(θ) (6, 6) kg*m² (+ B_m on the diagonal with armature)."""
    options = (method, armature, payload, compiled)
    return _checked("mass_matrix", robot, options, q=q)


def coriolis(
    robot: Robot, q, qd, method="pinocchio", armature=False, payload=True, compiled=False
) -> np.ndarray:
    """Coriolis and centrifugal torques c(θ, θ̇) (6,) N*m (Eq. 5; Eq. 15 for Lagrange)."""
    options = (method, armature, payload, compiled)
    return _checked("coriolis", robot, options, q=q, qd=qd)


def gravity(
    robot: Robot, q, method="pinocchio", armature=False, payload=True, compiled=False
) -> np.ndarray:
    """Gravity torques g(θ) = ∇U (6,) N*m (Eq. 14)."""
    options = (method, armature, payload, compiled)
    return _checked("gravity", robot, options, q=q)


def coriolis_matrix(robot: Robot, q, qd, payload: bool = True) -> np.ndarray:
    """Lagrange's S(θ, θ̇) (6, 6) with c = S θ̇ (Eq. 15) and Ṁ - 2S skew-symmetric."""
    h = _handle(robot, "lagrange", False, payload)
    return lagrange.coriolis_matrix(h, _vector("q", q), _vector("qd", qd))


def christoffel_symbols(robot: Robot, q, payload: bool = True) -> np.ndarray:
    """Christoffel symbols c_ijk (6, 6, 6) of M(θ), indexed [i, j, k] (Eq. 16)."""
    return lagrange.christoffel_symbols(_handle(robot, "lagrange", False, payload), _vector("q", q))


def mass_matrix_derivative(robot: Robot, q, payload: bool = True) -> np.ndarray:
    """Analytic ∂M/∂θ (6, 6, 6), indexed [k, i, j] = ∂M_ij/∂θ_k (Lagrange)."""
    return lagrange.mass_matrix_derivative(
        _handle(robot, "lagrange", False, payload), _vector("q", q)
    )


def forward_dynamics_function(
    robot: Robot, method="pinocchio", armature=False, payload=True, compiled=False
) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """Unchecked ``f(q, qd, tau) -> qdd`` for inner loops (arrays must be float (6,))."""
    return _bound("forward_dynamics", robot, method, armature, payload, compiled)


def inverse_dynamics_function(
    robot: Robot, method="pinocchio", armature=False, payload=True, compiled=False
) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """Unchecked ``f(q, qd, qdd) -> tau`` for inner loops (arrays must be float (6,))."""
    return _bound("inverse_dynamics", robot, method, armature, payload, compiled)


def compiled_handle(robot: Robot, method: str, armature: bool = False, payload: bool = True):
    """The compiled code of ``method`` ("lagrange" or "newton_euler") bound to ``robot``
    (:class:`cosim.dynamics.compiled.CompiledHandle`: its RK4 loop, M and c + g)."""
    if method not in compiled.BACKENDS:
        raise ValueError(
            f"expected a compiled method in {tuple(compiled.BACKENDS)}, got {method!r}"
        )
    return _handle(robot, method, armature, payload, True)
