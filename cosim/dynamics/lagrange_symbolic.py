"""Euler-Lagrange dynamics in closed form: the symbolic model of the paper (Eqs. 6-16) derived
with sympy and printed as straight-line C.

Derivation, as the paper does it, on symbols q_i, θ̇_i (written ``qd_i``):

- the moving-frames recursion (Eqs. 12-13) gives each link's angular velocity iω_i and CoM
  velocity iv_ci in its own frame, as expressions in sin/cos(q_i + offset_i) and θ̇;
- kinetic energy T = Σ ½ m_i |iv_ci|² + ½ iω_iᵀ I_i iω_i (Eq. 11), potential
  U = -Σ m_i γᵀ 0r_ci (Eq. 8, CoM positions from Eq. 10);
- M(θ) = ∇²_θ̇ T (Eq. 14), g(θ) = ∇_θ U (Eq. 14), and the Coriolis/centrifugal vector from
  Lagrange's equation d/dt(∂T/∂θ̇) - ∂T/∂θ = M θ̈ + c with
  c_i = Σ_k ∂(∂T/∂θ̇_i)/∂θ_k θ̇_k - ∂T/∂θ_i, which equals Σ_jk c_ijk θ̇_j θ̇_k with the
  Christoffel symbols of Eq. 16 (both are ∂M_ij/∂θ_k θ̇_j θ̇_k - ½ ∂M_jk/∂θ_i θ̇_j θ̇_k).

Common subexpressions are shared (``sympy.cse``); no simplification is attempted. The robot's
numbers enter as named constants printed with 17 significant digits (exact for doubles), except
exact zeros and ones of the geometry (cos/sin of twists of 0 and +-90 deg), which prune the
expressions. The rotor armature (Eq. 30) is not part of the generated code: it is added to the
diagonal at run time. The C function is

    void el_terms(const double q[6], const double qd[6], double M[36], double bias[6])

with M row-major (symmetric, without armature) and bias = c + g, so u = M θ̈ + bias (Eq. 5).
Generating takes seconds to tens of seconds; the result is cached by :mod:`cosim.dynamics.compiled`.
"""

from __future__ import annotations

import numpy as np

from cosim.robot import Robot

N = 6
FUNCTION = "el_terms"
_EXACT = (0.0, 1.0, -1.0)
_EXACT_TOL = 1e-15  # |cos(90 deg)| in double is 6.1e-17: taken as the exact 0 it is


class _Constants:
    """Numbers of the robot as sympy symbols ``k<n>`` (exact 0 / +-1 kept as integers)."""

    def __init__(self, sp):
        self.sp = sp
        self.values: list[float] = []

    def __call__(self, value: float, exact_tol: float = 0.0):
        value = float(value)
        for exact in _EXACT:
            if abs(value - exact) <= exact_tol:
                return self.sp.Integer(int(exact))
        if value in self.values:
            return self.sp.Symbol(f"k{self.values.index(value)}")
        self.values.append(value)
        return self.sp.Symbol(f"k{len(self.values) - 1}")


def _energies(sp, robot: Robot, payload: bool, q, qd, k: _Constants):
    """(T, U): kinetic energy (Eq. 11, moving frames Eqs. 12-13) and potential energy (Eq. 8)."""
    links = robot.link_inertials(payload)
    gravity = sp.Matrix([k(x) for x in robot.gravity])
    w, v = sp.zeros(3, 1), sp.zeros(3, 1)  # iω_i, iv_i (origin of frame i), link frame i
    R, origin = sp.eye(3), sp.zeros(3, 1)  # 0R_i, 0r_i
    T, U = 0, 0
    for i in range(N):
        ca = k(np.cos(robot.alpha[i]), _EXACT_TOL)
        sa = k(np.sin(robot.alpha[i]), _EXACT_TOL)
        theta = q[i] + k(robot.theta_offset[i])
        ct, st = sp.cos(theta), sp.sin(theta)
        R_local = sp.Matrix([[ct, -st, 0], [ca * st, ca * ct, -sa], [sa * st, sa * ct, ca]])
        r_prev = sp.Matrix([k(robot.a[i]), -sa * k(robot.d[i]), ca * k(robot.d[i])])
        v = R_local.T * (v + w.cross(r_prev))  # Eq. 13
        w = R_local.T * w + sp.Matrix([0, 0, qd[i]])  # Eq. 12
        link = links[i]
        com = sp.Matrix([k(c) for c in link.com])
        inertia = sp.Matrix(3, 3, [k(x) for x in np.asarray(link.inertia, float).ravel()])
        v_c = v + w.cross(com)
        mass = k(link.mass)
        T += mass * (v_c.T * v_c)[0] / 2 + (w.T * inertia * w)[0] / 2  # Eq. 11
        origin = origin + R * r_prev
        R = R * R_local
        U -= mass * (gravity.T * (origin + R * com))[0]  # Eq. 8
    return T, U


def derive(robot: Robot, payload: bool = True):
    """Symbolic (q, qd, M, bias, constants): M (6, 6) list of expressions, bias = c + g (6,)."""
    import sympy as sp

    q, qd = sp.symbols("q0:6"), sp.symbols("qd0:6")
    k = _Constants(sp)
    T, U = _energies(sp, robot, payload, q, qd, k)
    p = [sp.diff(T, x) for x in qd]  # ∂T/∂θ̇ = M θ̇
    M = [[sp.diff(p[i], qd[j]) for j in range(N)] for i in range(N)]  # Eq. 14
    gravity = [sp.diff(U, x) for x in q]  # Eq. 14
    coriolis = [
        sum(sp.diff(p[i], q[j]) * qd[j] for j in range(N)) - sp.diff(T, q[i]) for i in range(N)
    ]  # Lagrange's equation, = Eq. 15-16
    bias = [coriolis[i] + gravity[i] for i in range(N)]
    return q, qd, M, bias, k.values


def c_source(robot: Robot, payload: bool = True) -> str:
    """The C translation unit defining :data:`FUNCTION` for ``robot`` (see the docstring)."""
    import sympy as sp
    from sympy.printing.c import C99CodePrinter

    q, qd, M, bias, constants = derive(robot, payload)
    names = {x: sp.Symbol(f"q[{i}]") for i, x in enumerate(q)}
    names.update({x: sp.Symbol(f"qd[{i}]") for i, x in enumerate(qd)})
    upper = [(i, j) for i in range(N) for j in range(i, N)]
    outputs = [M[i][j] for i, j in upper] + bias
    outputs = [sp.sympify(e).xreplace(names) for e in outputs]
    replacements, reduced = sp.cse(outputs, symbols=sp.numbered_symbols("x"))
    printer = C99CodePrinter()
    lines = [
        "/* generated by cosim.dynamics.lagrange_symbolic from the robot's symbolic model "
        "(Euler-Lagrange, Eqs. 6-16); do not edit */",
        "#include <math.h>",
        "",
    ]
    lines += [f"static const double k{n} = {value!r};" for n, value in enumerate(constants)]
    lines += [
        "",
        f"void {FUNCTION}(const double *q, const double *qd, double *M, double *bias)",
        "{",
    ]
    lines += [f"    const double {name} = {printer.doprint(expr)};" for name, expr in replacements]
    for (i, j), expr in zip(upper, reduced):
        lines.append(f"    M[{i * N + j}] = {printer.doprint(expr)};")
        if i != j:
            lines.append(f"    M[{j * N + i}] = M[{i * N + j}];")
    for i, expr in enumerate(reduced[len(upper) :]):
        lines.append(f"    bias[{i}] = {printer.doprint(expr)};")
    lines.append("}")
    return "\n".join(lines) + "\n"
