"""Joint friction: Coulomb + viscous (Eq. 24) and Stribeck (Eqs. 25-26), value and slope.

Every function takes the joint speed ``qd`` (rad/s, any shape) and per-joint parameters that
broadcast against it, and returns ``(tau_f, dtau_f_dqd)``: the friction torque opposing motion
(N*m, to be subtracted from the driving torque) and its derivative with respect to speed
(N*m*s/rad). The slope is what the drivetrain hands the mechanics for implicit coupling
(docs/architecture.md, Coupling).
"""

from __future__ import annotations

import math

import numpy as np

from cosim.robot import Friction

MODELS = ("none", "coulomb_viscous", "stribeck")


def coulomb_viscous(qd, T_C, f_v, w_coul=None):
    """Eq. 24: ``T = T_C sign(qd) + f_v qd``.

    ``sign`` is not differentiable at 0 and makes any explicit integrator chatter; with
    ``w_coul`` given it is smoothed as ``tanh(qd / w_coul)`` (as Eq. 25 does for its Coulomb
    part). With ``w_coul=None`` the exact sign is used and its slope is taken as 0.
    """
    qd = np.asarray(qd, dtype=float)
    if w_coul is None:
        return T_C * np.sign(qd) + f_v * qd, np.broadcast_to(f_v, qd.shape).astype(float)
    x = qd / w_coul
    th = np.tanh(x)
    tau = T_C * th + f_v * qd
    slope = T_C * (1.0 - th**2) / w_coul + f_v
    return tau, slope


def stribeck_shapes(qd, w_brk):
    """Eqs. 25-26 written as ``T = (T_brk - T_C) s_St(w) + T_C s_C(w) + f w``: the Stribeck and
    Coulomb shapes at joint speeds ``qd`` and their slopes, ``(s_St, ds_St/dw, s_C, ds_C/dw)``.

    ``s_St = sqrt(2e) exp(-(w/w_St)^2) w/w_St`` and ``s_C = tanh(w/w_Coul)`` with
    ``w_St = w_brk sqrt(2)`` and ``w_Coul = w_brk / 10``. The law is linear in its torques, so
    these shapes are also the identification's regressor columns (cosim.identification).

    The paper prints the exponent as ``-(w/w_St)`` without the square; Simscape's block (and
    the factor sqrt(2e), which makes the Stribeck bump peak at exactly T_brk - T_C at
    w = w_St / sqrt(2) = w_brk) needs the square, so the square is used here.
    """
    qd = np.asarray(qd, dtype=float)
    w_st = w_brk * np.sqrt(2.0)  # Eq. 26
    w_coul = w_brk / 10.0  # Eq. 26
    x = qd / w_st
    bump = np.sqrt(2.0 * np.e) * np.exp(-(x**2))
    th = np.tanh(qd / w_coul)
    return bump * x, bump * (1.0 - 2.0 * x**2) / w_st, th, (1.0 - th**2) / w_coul


def stribeck(qd, T_brk, w_brk, T_C, f_v):
    """Eq. 25 (Simscape's Rotational Friction block) on the shapes of :func:`stribeck_shapes`."""
    s_st, ds_st, s_c, ds_c = stribeck_shapes(qd, w_brk)
    tau = (T_brk - T_C) * s_st + T_C * s_c + f_v * np.asarray(qd, dtype=float)  # Eq. 25
    slope = (T_brk - T_C) * ds_st + T_C * ds_c + f_v
    return tau, slope


def friction_torque(friction: Friction, qd, model: str | None = None):
    """Friction of a robot file's ``friction`` section at joint speeds ``qd`` (6,).

    ``model`` overrides the file's model: ``"none"``, ``"coulomb_viscous"`` (Eq. 24, with the
    sign smoothed over w_Coul = w_brk/10 like Eq. 25's Coulomb term) or ``"stribeck"``.
    Returns ``(tau_f, dtau_f_dqd)``.
    """
    model = friction.model if model is None else model
    qd = np.asarray(qd, dtype=float)
    if model == "none":
        zero = np.zeros_like(qd)
        return zero, zero.copy()
    if model == "coulomb_viscous":
        return coulomb_viscous(qd, friction.T_C, friction.f_v, w_coul=friction.w_brk / 10.0)
    if model == "stribeck":
        return stribeck(qd, friction.T_brk, friction.w_brk, friction.T_C, friction.f_v)
    raise ValueError(f"unknown friction model {model!r}; expected one of {MODELS}")


def friction_torque_libm(friction: Friction, qd, model: str | None = None) -> np.ndarray:
    """:func:`friction_torque`'s torque, joint by joint in Python floats through libm (``math``)
    in the order of operations of the units' C friction law (the drivetrain's, which the
    controller unit includes): the same bits as those units, where numpy's vectorised
    ``tanh`` and ``exp`` may differ from libm in the last bit."""
    model = friction.model if model is None else model
    if model not in MODELS:
        raise ValueError(f"unknown friction model {model!r}; expected one of {MODELS}")
    tau = np.zeros(len(qd))
    for i, w in enumerate(np.asarray(qd, dtype=float).tolist()):
        T_C, f_v, w_brk = float(friction.T_C[i]), float(friction.f_v[i]), float(friction.w_brk[i])
        if model == "coulomb_viscous":
            tau[i] = T_C * math.tanh(w / (w_brk / 10.0)) + f_v * w
        elif model == "stribeck":
            x = w / (w_brk * math.sqrt(2.0))
            peak = math.sqrt(2.0 * 2.718281828459045) * (float(friction.T_brk[i]) - T_C)
            tau[i] = peak * math.exp(-(x * x)) * x + T_C * math.tanh(w / (w_brk / 10.0)) + f_v * w
    return tau
