"""Forward simulation of the rigid robot (paper Sections 3.3-3.4) with any dynamics method.

Integrator. ``integrator="rk4"`` (default) is the classical fixed-step 4th-order Runge-Kutta on the
state (q, qd), with the torque sampled at t, t + dt/2 and t + dt. The step sequence does not depend
on the dynamics, so the three methods integrated at the same ``dt`` see exactly the same
arithmetic outside the dynamics call: their trajectories differ only by the dynamics' rounding
(~1e-15 relative per call), amplified by the motion's own sensitivity. ``integrator="dop853"``
(scipy's adaptive 8th-order Dormand-Prince, ``rtol``/``atol``) serves as an accuracy reference; its
step choices depend on the rounding of the error estimate, so it is not the one for comparing
methods.

Accuracy of rk4 (global error ~ dt^4), measured on this robot, max over joints of |q| error:

- Eq. 22 with armature (B_m = J_m n^2), against DOP853 at rtol = atol = 1e-13: at 1 s,
  dt = 2e-3 -> 3.5e-7 rad, 1e-3 -> 1.7e-8 rad, 5e-4 -> 9.4e-10 rad; at 4 s (q6 has turned
  ~1000 rad), dt = 2e-3 -> 1.4e-5, 1e-3 -> 9.6e-7, 5e-4 -> 6.3e-8 rad;
- Eq. 22 without armature (the paper's ideal case; the wrist reaches ~8000 rad/s at 1 s), at 1 s,
  difference to half the step: dt = 1e-4 -> 4.5e-2 rad, 5e-5 -> 1.6e-3, 2.5e-5 -> 5.3e-5,
  1.25e-5 -> 1.8e-6 rad;
- Eq. 23 inverse-dynamics control (Section 3.4), tracking error over 2 s: dt = 5e-3 -> 7.5e-10,
  2e-3 -> 1.9e-11, 1e-3 -> 1.2e-12 rad.

The step must resolve the fastest joint rotation (|qd| dt << 1); choose dt for the motion at hand.

``compiled=True`` uses the compiled dynamics (:mod:`cosim.dynamics.compiled`); for
``"lagrange"`` and ``"newton_euler"`` with rk4 the whole loop then runs in C on the torques
sampled beforehand at the same instants (t, t + dt/2, t + dt), with the arithmetic of
:func:`_rk4` in its order.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from cosim.dynamics import (
    METHODS,
    check_joint_vector,
    compiled_handle,
    forward_dynamics_function,
    inverse_dynamics_function,
)
from cosim.robot import N_JOINTS, Robot

INTEGRATORS = ("rk4", "dop853")


def _step_count(t_end: float, dt: float, output_every: int) -> int:
    if not dt > 0:
        raise ValueError(f"expected dt > 0 s, got {dt}")
    if not t_end > 0:
        raise ValueError(f"expected t_end > 0 s, got {t_end}")
    if int(output_every) != output_every or output_every < 1:
        raise ValueError(f"expected output_every a positive integer, got {output_every}")
    n_steps = int(round(t_end / dt))
    if abs(n_steps * dt - t_end) > 1e-9 * t_end or n_steps % output_every:
        raise ValueError(
            f"expected t_end a multiple of dt * output_every, got t_end = {t_end}, "
            f"dt = {dt}, output_every = {output_every}"
        )
    return n_steps


def _rk4(
    qdd_of,
    tau_of_t,
    q,
    qd,
    dt: float,
    n_steps: int,
    output_every: int,
    tau_samples: np.ndarray | None = None,
):
    """Fixed-step RK4 on q' = qd, qd' = qdd_of(q, qd, tau(t)); returns (q, qd) at the outputs.
    ``tau_samples`` (:func:`_tau_samples`), when given, replaces the calls of ``tau_of_t``."""
    n_out = n_steps // output_every + 1
    q_out = np.empty((n_out, N_JOINTS))
    qd_out = np.empty((n_out, N_JOINTS))
    q_out[0], qd_out[0] = q, qd
    half, sixth = 0.5 * dt, dt / 6.0
    tau_start = tau_of_t(0.0) if tau_samples is None else tau_samples[0]
    for k in range(n_steps):
        if tau_samples is None:
            t = k * dt
            tau_mid = tau_of_t(t + half)
            tau_end = tau_of_t(t + dt)
        else:
            tau_mid, tau_end = tau_samples[2 * k + 1], tau_samples[2 * k + 2]
        a1 = qdd_of(q, qd, tau_start)
        v2 = qd + half * a1
        a2 = qdd_of(q + half * qd, v2, tau_mid)
        v3 = qd + half * a2
        a3 = qdd_of(q + half * v2, v3, tau_mid)
        v4 = qd + dt * a3
        a4 = qdd_of(q + dt * v3, v4, tau_end)
        q = q + sixth * (qd + 2.0 * (v2 + v3) + v4)
        qd = qd + sixth * (a1 + 2.0 * (a2 + a3) + a4)
        tau_start = tau_end
        if (k + 1) % output_every == 0:
            j = (k + 1) // output_every
            q_out[j], qd_out[j] = q, qd
    return q_out, qd_out


def _tau_samples(tau_of_t, dt: float, n_steps: int, tau_many=None) -> np.ndarray:
    """(2 n_steps + 1, 6): tau(0), then per step k tau(k dt + dt/2), tau(k dt + dt), the
    instants :func:`_rk4` samples (computed by the same expressions); ``tau_many(times)``
    (n,) -> (n, 6), when given, evaluates them in one call."""
    if tau_many is not None:
        start = np.arange(n_steps) * dt
        times = np.empty(2 * n_steps + 1)
        times[0], times[1::2], times[2::2] = 0.0, start + 0.5 * dt, start + dt
        out = np.asarray(tau_many(times), dtype=float)
        if out.shape != (len(times), N_JOINTS):
            raise ValueError(
                f"expected tau_many(times) of shape ({len(times)}, {N_JOINTS}), got {out.shape}"
            )
        return out
    out = np.empty((2 * n_steps + 1, N_JOINTS))
    out[0] = tau_of_t(0.0)
    half = 0.5 * dt
    for k in range(n_steps):
        t = k * dt
        out[2 * k + 1] = tau_of_t(t + half)
        out[2 * k + 2] = tau_of_t(t + dt)
    return out


def _dop853(qdd_of, tau_of_t, q, qd, t_out: np.ndarray, rtol: float, atol: float):
    from scipy.integrate import solve_ivp

    def rhs(t, x):
        return np.concatenate((x[N_JOINTS:], qdd_of(x[:N_JOINTS], x[N_JOINTS:], tau_of_t(t))))

    sol = solve_ivp(
        rhs,
        (0.0, t_out[-1]),
        np.concatenate((q, qd)),
        method="DOP853",
        t_eval=t_out,
        rtol=rtol,
        atol=atol,
    )
    if not sol.success:
        raise RuntimeError(f"DOP853 failed: {sol.message}")
    return sol.y[:N_JOINTS].T.copy(), sol.y[N_JOINTS:].T.copy()


def simulate_forward(
    robot: Robot,
    tau_of_t: Callable[[float], np.ndarray],
    t_end: float,
    q0,
    qd0,
    method: str = "pinocchio",
    armature: bool = False,
    payload: bool = True,
    dt: float = 1e-4,
    integrator: str = "rk4",
    output_every: int = 1,
    rtol: float = 1e-12,
    atol: float = 1e-12,
    compiled: bool = False,
    tau_many: Callable[[np.ndarray], np.ndarray] | None = None,
):
    """Integrate M(q) qdd + c + g = tau(t) from (q0, qd0) over [0, t_end] (Eq. 5, Section 3.3).

    ``tau_of_t(t)`` returns the joint torques (6,) N*m. Returns ``t`` (N,) s, ``q`` (N, 6) rad and
    ``qd`` (N, 6) rad/s at t = 0, output_every*dt, ..., t_end (t_end must be a multiple of
    dt*output_every). ``dt`` is the RK4 step; with ``integrator="dop853"`` it only sets the output
    grid and the accuracy comes from ``rtol``/``atol``. ``compiled``: see the module docstring;
    ``tau_many(times)`` (n,) -> (n, 6), optional, is ``tau_of_t`` at many times in one call, for
    the compiled loop's samples.
    """
    if method not in METHODS:
        raise ValueError(f"expected method in {METHODS}, got {method!r}")
    if integrator not in INTEGRATORS:
        raise ValueError(f"expected integrator in {INTEGRATORS}, got {integrator!r}")
    n_steps = _step_count(t_end, dt, output_every)
    q0, qd0 = check_joint_vector("q0", q0), check_joint_vector("qd0", qd0)
    check_joint_vector("tau_of_t(0)", tau_of_t(0.0))
    t = np.arange(n_steps // output_every + 1) * (dt * output_every)
    samples = None
    if integrator == "rk4" and (compiled or tau_many is not None):
        samples = _tau_samples(tau_of_t, dt, n_steps, tau_many)
    if compiled and integrator == "rk4" and method != "pinocchio":
        handle = compiled_handle(robot, method, armature, payload)
        q, qd = handle.rk4(samples, q0, qd0, dt, n_steps, int(output_every))
        return t, q, qd
    qdd_of = forward_dynamics_function(robot, method, armature, payload, compiled)
    if integrator == "rk4":
        q, qd = _rk4(qdd_of, tau_of_t, q0, qd0, dt, n_steps, int(output_every), samples)
    else:
        q, qd = _dop853(qdd_of, tau_of_t, q0, qd0, t, rtol, atol)
    return t, q, qd


def simulate_inverse_dynamics_control(
    robot: Robot,
    q_ref_fn,
    t_end: float,
    method_id: str,
    plant_method: str = "pinocchio",
    armature: bool = False,
    payload: bool = True,
    dt: float = 1e-3,
    integrator: str = "rk4",
    output_every: int = 1,
    compiled: bool = False,
    q_ref_many=None,
):
    """Open-loop inverse-dynamics control (Section 3.4, Figure 10).

    The torques tau(t) = ID_{method_id}(q_ref(t), qd_ref(t), qdd_ref(t)) drive the forward-dynamics
    plant (``plant_method``), started on the reference, q(0) = q_ref(0), qd(0) = qd_ref(0).
    ``q_ref_fn(t)`` returns (q, qd, qdd), each (6,). Model and plant share ``armature`` and
    ``payload`` (ideal conditions), so q - q_ref is the integration error alone.
    ``compiled`` selects the compiled dynamics for both (see the module docstring);
    ``q_ref_many(times)`` (n,) -> (q, qd, qdd) each (n, 6), optional, is ``q_ref_fn`` at many
    times in one call (the torques are then computed for all RK4 instants at once).
    Returns ``t`` (N,), ``q`` (N, 6) and ``q_ref`` (N, 6).
    """
    if method_id not in METHODS:
        raise ValueError(f"expected method_id in {METHODS}, got {method_id!r}")
    reference = tuple(q_ref_fn(0.0))
    if len(reference) != 3:
        raise ValueError(
            f"expected q_ref_fn(t) to return (q, qd, qdd), got {len(reference)} values"
        )
    names = ("q_ref(0)", "qd_ref(0)", "qdd_ref(0)")
    q0, qd0, _ = (check_joint_vector(name, x) for name, x in zip(names, reference))
    tau_id = inverse_dynamics_function(robot, method_id, armature, payload, compiled)

    def tau_of_t(t: float) -> np.ndarray:
        q_r, qd_r, qdd_r = q_ref_fn(t)
        return tau_id(np.asarray(q_r, float), np.asarray(qd_r, float), np.asarray(qdd_r, float))

    tau_many = None
    if q_ref_many is not None:

        def tau_many(times: np.ndarray) -> np.ndarray:
            refs = [np.asarray(x, dtype=float) for x in q_ref_many(times)]
            if compiled and method_id != "pinocchio":
                return compiled_handle(robot, method_id, armature, payload).inverse_dynamics_many(
                    *refs
                )
            return np.array([tau_id(*row) for row in zip(*refs)])

    t, q, _ = simulate_forward(
        robot,
        tau_of_t,
        t_end,
        q0,
        qd0,
        method=plant_method,
        armature=armature,
        payload=payload,
        dt=dt,
        integrator=integrator,
        output_every=output_every,
        compiled=compiled,
        tau_many=tau_many,
    )
    if q_ref_many is not None:
        return t, q, np.asarray(q_ref_many(t)[0], dtype=float)
    q_ref = np.array([check_joint_vector("q_ref", q_ref_fn(float(ti))[0]) for ti in t])
    return t, q, q_ref
