"""Six PMSM servo drives: dq motor model, FOC current loops, SVPWM inverter.

This module is the readable reference of the drives unit (a C implementation inside the FMU is
tested against it). The paper models the drives with Simscape Electrical (Section 4.3, Figure 14)
and gives no equations for them; what follows is the textbook model, stated here in full.

Conventions
-----------
* Amplitude-invariant Clarke/Park transforms: a balanced phase-current set of amplitude I has
  ``|i_dq| = I``; powers carry the factor 1.5 (``p = 1.5 (v_d i_d + v_q i_q)``).
* Surface or interior PMSM in the rotor (dq) frame, ``w_e = p omega_m``::

      L_d di_d/dt = v_d - R i_d + w_e L_q i_q
      L_q di_q/dt = v_q - R i_q - w_e (L_d i_d + psi)
      tau_m = 1.5 p (psi i_q + (L_d - L_q) i_d i_q)

  ``psi`` is the amplitude-invariant PM flux, so ``k_t = 1.5 p psi`` for ``L_d = L_q``.
* Arrays are per axis: shape ``(n,)``; dq / alpha-beta vectors ``(n, 2)``; phase (abc)
  quantities ``(n, 3)``. SI units throughout (A, V, ohm, H, Wb, rad, s, N*m, W).

One PWM period, ``[t_k, t_k + T)``, is one call of :func:`drive_step` (a discrete-time state
machine, state :class:`DriveState`):

1. at ``t_k`` (carrier peak, centre of the zero vector 000) the phase currents are sampled
   and the motor-side encoder angle is read (quantised to ``2**encoder_bits`` counts/rev);
2. the FOC computes a new voltage command from that sample; it is applied during the NEXT
   period ``[t_k + T, t_k + 2T)`` (one period of computation delay). Meanwhile the command
   computed at ``t_{k-1}`` (held in the state) is applied by the inverter;
3. the motor's electrical ODE is integrated exactly over the period (fidelity "averaged":
   one constant stationary-frame voltage; "switching": the inverter's leg states between
   the exact switching instants, with dead time).

The electrical angle advances as ``theta_e(t) = p (theta_m + omega_m t)`` inside the period.

Design choices (each documented where it is implemented)
--------------------------------------------------------
* PI gains: the pole-zero-cancellation design (Kp = L w_c, Ki = R w_c) in its exact
  discrete form (:func:`current_pi_gains`); i_d reference 0, i_q = tau_m_ref / k_t within
  +-tau_peak / k_t (:func:`current_reference`).
* Delay compensation by a one-period model prediction with offset correction, decoupling
  and back-EMF feed-forward, voltage limit |v| <= v_dc / sqrt(3) with d-axis priority,
  anti-windup by integrator tracking (:func:`current_controller`).
* SVPWM by min-max injection, duties clipped to [0, 1 - 2 t_dead f_pwm] (:func:`svpwm_duty`);
  dead time with diode conduction set by the phase current's sign (:func:`leg_states`).
* "ideal" limits tau_m to +-tau_peak like the real drives, so only the dynamics differ.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from cosim.robot import Robot

FIDELITIES = ("ideal", "averaged", "switching")

_SQRT3 = np.sqrt(3.0)
# Gauss-Legendre nodes and weights on [0, 1]: exact period means of the (smooth, slowly
# varying) trajectory between switching instants; error ~ (w h)^6, w h <= 0.3.
_GL_NODES = np.array([0.5 - 0.5 * np.sqrt(0.6), 0.5, 0.5 + 0.5 * np.sqrt(0.6)])
_GL_WEIGHTS = np.array([5.0, 8.0, 5.0]) / 18.0
_FRACTIONS = np.append(_GL_NODES, 1.0)  # the three nodes, then the segment's end


# --------------------------------------------------------------------------------------------
# Clarke / Park (amplitude invariant)
# --------------------------------------------------------------------------------------------


def clarke(x_abc):
    """abc (..., 3) -> alpha-beta (..., 2); the zero-sequence (common-mode) part drops out."""
    x_abc = np.asarray(x_abc, dtype=float)
    a, b, c = x_abc[..., 0], x_abc[..., 1], x_abc[..., 2]
    return np.stack([(2.0 * a - b - c) / 3.0, (b - c) / _SQRT3], axis=-1)


def inverse_clarke(x_ab):
    """alpha-beta (..., 2) -> abc (..., 3) with zero sum."""
    x_ab = np.asarray(x_ab, dtype=float)
    alpha, beta = x_ab[..., 0], x_ab[..., 1]
    return np.stack(
        [alpha, -0.5 * alpha + 0.5 * _SQRT3 * beta, -0.5 * alpha - 0.5 * _SQRT3 * beta], axis=-1
    )


def park(x_ab, theta_e):
    """alpha-beta (..., 2) -> dq (..., 2) at the electrical angle theta_e (...,) rad."""
    x_ab = np.asarray(x_ab, dtype=float)
    c, s = np.cos(theta_e), np.sin(theta_e)
    alpha, beta = x_ab[..., 0], x_ab[..., 1]
    return np.stack([c * alpha + s * beta, -s * alpha + c * beta], axis=-1)


def inverse_park(x_dq, theta_e):
    """dq (..., 2) -> alpha-beta (..., 2) at the electrical angle theta_e (...,) rad."""
    x_dq = np.asarray(x_dq, dtype=float)
    c, s = np.cos(theta_e), np.sin(theta_e)
    d, q = x_dq[..., 0], x_dq[..., 1]
    return np.stack([c * d - s * q, s * d + c * q], axis=-1)


def dq_to_abc(x_dq, theta_e):
    """dq (..., 2) -> phase quantities (..., 3)."""
    return inverse_clarke(inverse_park(x_dq, theta_e))


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class DriveParams:
    """Motor and drive data of n axes. Per-axis fields are (n,) arrays.

    Derived quantities (properties): ``T_pwm = 1/f_pwm``, ``k_t = 1.5 p psi`` (N*m/A),
    ``i_max = tau_peak / k_t`` (A, the current limit), ``v_max = v_dc / sqrt(3)`` (V, the
    inscribed circle of the SVPWM hexagon: the linear range of the modulator), ``omega_c``
    (rad/s, the current-loop bandwidth).
    """

    R: np.ndarray  # phase resistance, ohm
    L_d: np.ndarray  # H
    L_q: np.ndarray  # H
    psi: np.ndarray  # PM flux linkage (amplitude invariant), Wb
    pole_pairs: np.ndarray  # p
    tau_peak: np.ndarray  # peak torque, N*m (sets the current limit)
    v_dc: float  # DC bus, V
    f_pwm: float  # PWM (and current-sampling) frequency, Hz
    dead_time: float  # s
    current_bandwidth_hz: float  # closed current-loop bandwidth, Hz
    encoder_bits: int  # motor-side encoder: 2**bits counts per revolution

    def __post_init__(self):
        names = ("R", "L_d", "L_q", "psi", "pole_pairs", "tau_peak")
        arrays = [np.atleast_1d(np.asarray(getattr(self, k), dtype=float)) for k in names]
        n = arrays[0].shape
        for name, value in zip(names, arrays):
            if value.ndim != 1 or value.shape != n:
                raise ValueError(f"{name}: expected shape {n} like R, got {value.shape}")
            if not np.all(np.isfinite(value)) or np.any(value <= 0):
                raise ValueError(f"{name}: expected finite values > 0, got {value.tolist()}")
            object.__setattr__(self, name, value)
        for name in ("v_dc", "f_pwm", "current_bandwidth_hz", "encoder_bits"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: expected > 0, got {getattr(self, name)}")
        if not 0 <= self.dead_time < 0.5 / self.f_pwm:
            raise ValueError(
                f"dead_time: expected in [0, {0.5 / self.f_pwm}) s "
                f"(half a PWM period), got {self.dead_time}"
            )

    @classmethod
    def from_robot(cls, robot: Robot, axes=None) -> "DriveParams":
        """The drives of ``robot`` (robot.motors, robot.drive); ``axes`` picks a subset
        (indices 0..5), default all six."""
        idx = np.arange(robot.n_joints) if axes is None else np.atleast_1d(axes)
        m, d = robot.motors, robot.drive
        return cls(
            R=m.R[idx],
            L_d=m.L_d[idx],
            L_q=m.L_q[idx],
            psi=m.psi[idx],
            pole_pairs=m.pole_pairs[idx],
            tau_peak=m.tau_peak[idx],
            v_dc=d.v_dc,
            f_pwm=d.f_pwm,
            dead_time=d.dead_time,
            current_bandwidth_hz=d.current_bandwidth_hz,
            encoder_bits=d.encoder_bits,
        )

    @property
    def n_axes(self) -> int:
        return self.R.shape[0]

    @property
    def T_pwm(self) -> float:
        return 1.0 / self.f_pwm

    @property
    def k_t(self) -> np.ndarray:
        return 1.5 * self.pole_pairs * self.psi

    @property
    def i_max(self) -> np.ndarray:
        return self.tau_peak / self.k_t

    @property
    def v_max(self) -> float:
        return self.v_dc / _SQRT3

    @property
    def omega_c(self) -> float:
        return 2.0 * np.pi * self.current_bandwidth_hz

    @property
    def duty_max(self) -> float:
        """Largest duty cycle: every dead interval must end inside its own PWM period."""
        return 1.0 - 2.0 * self.dead_time * self.f_pwm

    @cached_property
    def pi_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """(kp, ki), each (n, 2) for the d and q loops: see :func:`current_pi_gains`."""
        return current_pi_gains(self)


def current_pi_gains(params: DriveParams) -> tuple[np.ndarray, np.ndarray]:
    """PI gains of the d and q current loops, (kp V/A, ki V/(A*s)), each (n, 2).

    Design by pole-zero cancellation: the PI zero cancels the winding's pole R/L and the
    closed loop becomes first order at ``w_c = 2 pi current_bandwidth_hz``; in continuous time
    ``Kp = L w_c``, ``Ki = R w_c``. The loop runs once per PWM period T with w_c T = 0.63 for
    the robot's data, where those continuous gains, used as they are, would place the sampled
    closed-loop pole at 1 - w_c T = 0.37 instead of exp(-w_c T) = 0.53 (36 % too fast). So the
    gains are the design's exact discrete (matched-pole) form for the plant sampled with a
    zero-order hold, ``i[k+1] = a i[k] + b u[k]``, ``a = exp(-R T / L)``, ``b = (1 - a) / R``::

        kp = R (1 - exp(-w_c T)) / (1 - a)        -> L w_c  as T -> 0
        ki = R (1 - exp(-w_c T)) / T              -> R w_c  as T -> 0

    With the controller ``u[k] = kp e[k] + x[k]``, ``x[k+1] = x[k] + ki T e[k]`` the zero sits
    at ``a`` and the closed-loop pole at ``exp(-w_c T)``: a sampled first-order response with
    time constant 1/w_c.
    """
    T = params.T_pwm
    L = np.stack([params.L_d, params.L_q], axis=-1)
    R = params.R[:, None]
    a = np.exp(-R * T / L)
    pole = np.exp(-params.omega_c * T)
    kp = R * (1.0 - pole) / (1.0 - a)
    ki = np.broadcast_to(R * (1.0 - pole) / T, kp.shape).copy()
    return kp, ki


# --------------------------------------------------------------------------------------------
# Motor model
# --------------------------------------------------------------------------------------------


def motor_dq_derivative(params: DriveParams, i_dq, v_dq, omega_e):
    """di_dq/dt (n, 2), A/s, of the dq model for currents i_dq (n, 2), voltages v_dq (n, 2)
    and electrical speed omega_e (n,) rad/s."""
    i_d, i_q = i_dq[..., 0], i_dq[..., 1]
    di_d = (v_dq[..., 0] - params.R * i_d + omega_e * params.L_q * i_q) / params.L_d
    di_q = (v_dq[..., 1] - params.R * i_q - omega_e * (params.L_d * i_d + params.psi)) / params.L_q
    return np.stack([di_d, di_q], axis=-1)


def air_gap_torque(params: DriveParams, i_d, i_q):
    """tau_m = 1.5 p (psi i_q + (L_d - L_q) i_d i_q), N*m; i_d, i_q (n, ...) A."""
    axis = (slice(None),) + (None,) * (np.ndim(i_q) - 1)  # broadcast the (n,) data
    p, psi = params.pole_pairs[axis], params.psi[axis]
    saliency = (params.L_d - params.L_q)[axis]
    return 1.5 * p * (psi * i_q + saliency * i_d * i_q)


def phase_current_derivative(params: DriveParams, i_abc, v_abc, theta_e, omega_e):
    """di_abc/dt (n, 3), A/s, of the star-connected motor (isolated neutral) in phase form.

    Flux linkages ``lambda_abc = L_abc(theta_e) i_abc + psi cos(theta_e - 2 pi x / 3)`` with
    the inductance matrix ``L_abc = S P + D C(2 theta_e)``, ``S = (L_d + L_q)/2``,
    ``D = (L_d - L_q)/2``, ``P = I - 1 1^T / 3`` (self minus mutual inductance) and
    ``C_xy = (2/3) cos(2 theta_e - 2 pi (x + y) / 3)`` (saliency); ``v_abc = R i_abc +
    d lambda_abc/dt`` for the phase-to-neutral voltages. ``v_abc`` may be leg voltages
    (against the DC minus rail): the neutral's common-mode voltage is projected out.
    i_abc must sum to zero; theta_e (n,), omega_e (n,) rad/s.
    """
    n = params.n_axes
    offsets = 2.0 * np.pi / 3.0 * np.arange(3)
    theta_x = np.asarray(theta_e, dtype=float)[:, None] - offsets  # (n, 3)
    sum_xy = theta_x[:, :, None] + theta_x[:, None, :]  # 2 theta_e - 2 pi (x + y) / 3
    P = np.eye(3) - 1.0 / 3.0
    S = (0.5 * (params.L_d + params.L_q))[:, None, None]
    D = (0.5 * (params.L_d - params.L_q))[:, None, None]
    L_abc = S * P + D * (2.0 / 3.0) * np.cos(sum_xy)
    dL_dtheta = -D * (4.0 / 3.0) * np.sin(sum_xy)
    dpsi_dtheta = -params.psi[:, None] * np.sin(theta_x)
    w = np.asarray(omega_e, dtype=float)[:, None]
    rhs = (
        np.einsum("xy,ny->nx", P, v_abc)
        - params.R[:, None] * i_abc
        - w * np.einsum("nxy,ny->nx", dL_dtheta, i_abc)
        - w * dpsi_dtheta
    )
    # L_abc is singular along (1,1,1); adding S 1 1^T / 3 makes it invertible without
    # changing it on the zero-sum currents.
    return np.linalg.solve(L_abc + S * np.ones((n, 3, 3)) / 3.0, rhs[..., None])[..., 0]


def electrical_matrix(params: DriveParams, omega_e) -> np.ndarray:
    """System matrix A (n, 5, 5) of the electrical ODE d(xi)/dt = A xi between two switching
    instants, for the augmented state ``xi = [i_d, i_q, u_d, u_q, e]``.

    ``u_dq`` is the applied voltage seen in the rotor frame: a voltage held constant in the
    stationary frame (a constant inverter state) rotates there at -w_e
    (``du_d/dt = w_e u_q``, ``du_q/dt = -w_e u_d``); ``e = w_e psi`` is the back-EMF (V,
    constant at frozen speed). The system is linear and time invariant, so it is integrated
    exactly by the matrix exponential (:func:`transition_matrices`).
    """
    n = params.n_axes
    w = np.broadcast_to(np.asarray(omega_e, dtype=float), (n,))
    R, L_d, L_q = params.R, params.L_d, params.L_q
    A = np.zeros((n, 5, 5))
    A[:, 0, 0], A[:, 0, 1], A[:, 0, 2] = -R / L_d, w * L_q / L_d, 1.0 / L_d
    A[:, 1, 0], A[:, 1, 1], A[:, 1, 3], A[:, 1, 4] = -w * L_d / L_q, -R / L_q, 1.0 / L_q, -1.0 / L_q
    A[:, 2, 3], A[:, 3, 2] = w, -w
    return A


def transition_matrices(A: np.ndarray, T: float, tau: np.ndarray) -> np.ndarray:
    """exp(A tau) (n, m, k, k) for one system matrix per axis, A (n, k, k), and many time
    offsets tau (n, m) in [0, T].

    Taylor series sum_j (A tau)^j / j! on the powers of A T, which are formed once and
    shared by all offsets (the same A holds for the whole PWM period); 18 terms for
    ||A T||_1 <= 1 leave a truncation error < 1e-16. For ||A T||_1 > 1 (very high speed) the
    offsets are divided by 2**s and the results squared s times.
    """
    n, k = A.shape[0], A.shape[-1]
    norm = float(np.abs(A * T).sum(axis=-2).max(initial=0.0))
    squarings = int(np.ceil(np.log2(norm))) if norm > 1.0 else 0
    AT = A * (T / 2.0**squarings)
    n_terms = 18
    powers = np.empty((n, n_terms + 1, k, k))
    powers[:, 0] = np.eye(k)
    for j in range(1, n_terms + 1):
        powers[:, j] = powers[:, j - 1] @ AT / j  # (A T)^j / j!
    x = np.asarray(tau, dtype=float) / T  # (n, m) in [0, 1]: (A T / 2**s) x = A tau / 2**s
    coefficients = x[..., None] ** np.arange(n_terms + 1)  # (n, m, terms)
    phi = (coefficients @ powers.reshape(n, n_terms + 1, k * k)).reshape(*x.shape, k, k)
    for _ in range(squarings):
        phi = phi @ phi
    return phi


def steady_state_voltage(params: DriveParams, i_dq, omega_e):
    """v_dq (n, 2) that holds the currents i_dq (n, 2) constant at electrical speed omega_e."""
    i_d, i_q = i_dq[..., 0], i_dq[..., 1]
    return np.stack(
        [
            params.R * i_d - omega_e * params.L_q * i_q,
            params.R * i_q + omega_e * (params.L_d * i_d + params.psi),
        ],
        axis=-1,
    )


# --------------------------------------------------------------------------------------------
# Controller (FOC current loops)
# --------------------------------------------------------------------------------------------


def encoder_angle(params: DriveParams, theta_m):
    """Motor-side encoder reading (n,) rad in [0, 2 pi): theta_m truncated to whole counts."""
    counts = 2.0**params.encoder_bits
    turn = np.mod(theta_m, 2.0 * np.pi) / (2.0 * np.pi)
    return np.floor(turn * counts) / counts * 2.0 * np.pi


def current_reference(params: DriveParams, tau_m_ref):
    """i_dq reference (n, 2): i_d = 0, i_q = tau_m_ref / k_t limited to +-i_max."""
    i_q = np.clip(tau_m_ref / params.k_t, -params.i_max, params.i_max)
    return np.stack([np.zeros_like(i_q), i_q], axis=-1)


def limit_voltage(v_dq, v_max):
    """Limit v_dq (n, 2) to the circle |v| <= v_max with d-axis priority.

    v_d keeps up to v_max, v_q gets what is left, ``sqrt(v_max^2 - v_d^2)``: the d loop (which
    holds i_d = 0 against the w_e L_q i_q coupling at speed) never loses its voltage.
    Returns (v_limited (n, 2), saturated (n, 2) bool per component).
    """
    v_d = np.clip(v_dq[:, 0], -v_max, v_max)
    v_q_max = np.sqrt(np.maximum(v_max**2 - v_d**2, 0.0))
    v_q = np.clip(v_dq[:, 1], -v_q_max, v_q_max)
    saturated = np.stack([np.abs(v_dq[:, 0]) > v_max, np.abs(v_dq[:, 1]) > v_q_max], axis=-1)
    return np.stack([v_d, v_q], axis=-1), saturated


@dataclass(frozen=True, eq=False)
class ControllerOutput:
    v_ab_next: np.ndarray  # (n, 2) V, stationary-frame command for the next period
    integrator: np.ndarray  # (n, 2) V, updated PI integrators
    i_dq_model: np.ndarray  # (n, 2) A, the model's prediction of the current at t_k + T
    i_dq_fb: np.ndarray  # (n, 2) A, the corrected prediction the PI acted on
    v_dq: np.ndarray  # (n, 2) V, limited command in the controller's dq frame
    i_dq_ref: np.ndarray  # (n, 2) A


def current_controller(
    params: DriveParams,
    integrator,
    i_dq_model_prev,
    i_dq_meas,
    v_ab_now,
    i_dq_ref,
    theta_e_hat,
    omega_e,
) -> ControllerOutput:
    """One sample (at t_k) of the two PI current loops; the result is applied in
    [t_k + T, t_k + 2T).

    * Delay compensation: the PI acts on the current predicted for t_k + T, when its output
      starts to act: the drive's own averaged motor model (:func:`electrical_matrix`) run
      over one period from the sample with the voltage v_ab_now being applied until then,
      plus the model's last prediction error ``i_dq_meas - i_dq_model_prev`` (which makes the
      prediction offset-free under an unmodelled voltage such as the dead time's). With an
      exact model this turns the one-period computation delay into a pure delay outside the
      loop (a Smith predictor): the loop keeps its first-order design response
      (:func:`current_pi_gains`), shifted by T.
    * Feed-forward: decoupling and back-EMF, ``v_ff = [-w_e L_q i_q, w_e (L_d i_d + psi)]``
      at the predicted current, so the PI only sees R and L.
    * Voltage limit |v| <= v_dc / sqrt(3) with d priority (:func:`limit_voltage`).
    * Anti-windup by integrator tracking (a back-calculation): while a component is
      limited, its integrator is set to ``R i[k+1]``, R times the current the limited
      voltage drives by the next sample -- the value the integrator holds in steady state at
      that current (the feed-forward carries the rest). The loop thus leaves the limit from
      an equilibrium of its own and follows its first-order response from there, without
      the overshoot or the slow (L/R) tail a frozen (clamped) integrator leaves with a
      pole-zero cancelling PI; the integrator stays within R i of the reachable currents.
    * The command is rotated to the stationary frame at the electrical angle expected at
      the middle of the period in which it is applied, theta_e_hat + 1.5 w_e T.

    integrator, i_dq_model_prev, i_dq_meas (in the encoder's dq frame), v_ab_now, i_dq_ref:
    (n, 2); theta_e_hat, omega_e: (n,).
    """
    T = params.T_pwm
    kp, ki = params.pi_gains
    e_bemf = omega_e * params.psi
    xi = np.concatenate([i_dq_meas, park(v_ab_now, theta_e_hat), e_bemf[:, None]], axis=-1)
    phi = transition_matrices(electrical_matrix(params, omega_e), T, np.full((len(xi), 1), T))
    i_model = np.einsum("nij,nj->ni", phi[:, 0], xi)[:, :2]
    i_fb = i_model + (i_dq_meas - i_dq_model_prev)
    v_ff = np.stack(
        [-omega_e * params.L_q * i_fb[:, 1], omega_e * (params.L_d * i_fb[:, 0] + params.psi)],
        axis=-1,
    )
    error = i_dq_ref - i_fb
    v_unlimited = v_ff + kp * error + integrator
    v_dq, saturated = limit_voltage(v_unlimited, params.v_max)
    # integrator tracking while limited: R times the current the limited voltage drives by
    # the next sample, i[k+1] = a i[k] + (1 - a) (v - v_ff) / R (the sampled winding)
    R = params.R[:, None]
    a = np.exp(-R * T / np.stack([params.L_d, params.L_q], axis=-1))
    tracked = a * R * i_fb + (1.0 - a) * (v_dq - v_ff)
    integrator = np.where(saturated, tracked, integrator + ki * T * error)
    v_ab_next = inverse_park(v_dq, theta_e_hat + 1.5 * omega_e * T)
    return ControllerOutput(v_ab_next, integrator, i_model, i_fb, v_dq, i_dq_ref)


# --------------------------------------------------------------------------------------------
# Inverter: SVPWM and the switching pattern
# --------------------------------------------------------------------------------------------


def svpwm_duty(params: DriveParams, v_ab):
    """Duty cycles (n, 3) of the three legs for the stationary-frame command v_ab (n, 2).

    Min-max (zero-sequence) injection: ``d_x = 1/2 + (v_x - (max + min)/2) / v_dc``, which is
    centre-aligned SVPWM; the mean phase-to-neutral voltages equal the command as long as
    |v_ab| <= v_dc / sqrt(3). Clipped to [0, duty_max] (dead intervals end in their period).
    """
    v_abc = inverse_clarke(v_ab)
    offset = -0.5 * (v_abc.max(axis=-1) + v_abc.min(axis=-1))
    duty = 0.5 + (v_abc + offset[:, None]) / params.v_dc
    return np.clip(duty, 0.0, params.duty_max)


def switching_times(params: DriveParams, duty):
    """Ideal gate edges of each leg within the period, (t_on, t_off) each (n, 3), s from t_k.

    Triangle carrier, peak at the period's start and end, valley at T/2: a leg is commanded
    high while the carrier is below its duty, i.e. on ``[T (1 - d)/2, T (1 + d)/2)``, centred
    in the period (the sampling instant t_k is the centre of the zero vector 000).
    """
    T = params.T_pwm
    return 0.5 * T * (1.0 - duty), 0.5 * T * (1.0 + duty)


def segment_boundaries(params: DriveParams, duty):
    """Sorted instants (n, 14), s from t_k, at which some switch changes: 0, T and for each leg
    t_on, t_on + t_dead (upper switch on), t_off, t_off + t_dead (lower switch on); clipped to
    [0, T]. Between two of them every leg's state is constant."""
    t_on, t_off = switching_times(params, duty)
    td = params.dead_time
    n = params.n_axes
    times = np.concatenate(
        [np.zeros((n, 1)), np.full((n, 1), params.T_pwm), t_on, t_on + td, t_off, t_off + td],
        axis=1,
    )
    return np.sort(np.clip(times, 0.0, params.T_pwm), axis=1)


def leg_states(params: DriveParams, duty, t, i_abc):
    """Leg connections s (n, 3) in {0, 1} (1: phase tied to the DC plus rail) at time t (n,)
    inside the period, given the phase currents i_abc (n, 3) at the segment's start.

    Gate logic with dead time: upper switch on during ``[t_on + t_dead, t_off)``, lower switch
    on during ``[0, t_on)`` and ``[t_off + t_dead, T)``. In between both are off and a diode
    conducts: the lower one (s = 0) for a current leaving the leg (i > 0), the upper one
    (s = 1) for i < 0, taken at the segment's start (a zero crossing inside a dead interval
    is not resolved). A leg with d = 0 does not switch (compare never matches).
    """
    t_on, t_off = switching_times(params, duty)
    td = params.dead_time
    t = t[:, None]
    upper = (t >= t_on + td) & (t < t_off)
    lower = (t < t_on) | (t >= t_off + td) | (duty <= 0.0)
    return np.where(upper, 1.0, np.where(lower, 0.0, (i_abc < 0.0).astype(float)))


# --------------------------------------------------------------------------------------------
# State, outputs and the PWM period
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class DriveState:
    """What the drives remember from one PWM period to the next (all (n, 2)); immutable,
    :func:`drive_step` returns a new one.

    i_dq: the motor currents in the rotor frame at t_k (A) -- the electrical state;
    integrator: the PI integrators of the d and q loops (V);
    v_ab_cmd: the stationary-frame voltage command computed at t_{k-1} and applied by the
    inverter during [t_k, t_k + T) (V) -- the one-period computation delay;
    i_dq_model: the controller's model prediction, made at t_{k-1}, of the current it
    measures at t_k (A, dq) -- its error corrects the next prediction.
    """

    i_dq: np.ndarray
    integrator: np.ndarray
    v_ab_cmd: np.ndarray
    i_dq_model: np.ndarray


def initial_state(params: DriveParams) -> DriveState:
    """Drives at rest: no current, empty integrators, no voltage."""
    zeros = np.zeros((params.n_axes, 2))
    return DriveState(zeros, zeros.copy(), zeros.copy(), zeros.copy())


@dataclass(frozen=True, eq=False)
class DriveOutputs:
    """One PWM period's outputs, (n,) unless stated. "mean" = average over the period."""

    tau_m: np.ndarray  # mean air-gap torque, N*m
    i_d: np.ndarray  # mean, A
    i_q: np.ndarray  # mean, A
    i_q_ref: np.ndarray  # current reference after the limit, A
    i_abc: np.ndarray  # (n, 3) phase currents at the period's end, A
    i_abc_pp: np.ndarray  # (n, 3) peak-to-peak phase current within the period, A
    v_d: np.ndarray  # mean applied voltage, rotor frame, V
    v_q: np.ndarray
    v_d_cmd: np.ndarray  # mean of the commanded voltage, rotor frame, V (= v_d for averaged)
    v_q_cmd: np.ndarray
    duty: np.ndarray  # (n, 3) duty cycles of the period
    p_elec: np.ndarray  # mean 1.5 (v_d i_d + v_q i_q), W
    p_cu: np.ndarray  # mean copper loss 1.5 R (i_d^2 + i_q^2), W
    p_dc: np.ndarray  # mean DC-bus power v_dc i_dc drawn by each axis' inverter, W

    @property
    def p_dc_total(self) -> float:
        """Mean power drawn from the shared DC bus by all axes, W."""
        return float(self.p_dc.sum())


def _axis_array(name, value, n):
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = np.full(n, float(array))
    if array.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},) (one value per axis), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: expected finite values, got {array.tolist()}")
    return array


def _check_state(state: DriveState, n: int):
    for name in ("i_dq", "integrator", "v_ab_cmd", "i_dq_model"):
        shape = np.shape(getattr(state, name))
        if shape != (n, 2):
            raise ValueError(f"state.{name}: expected shape ({n}, 2), got {shape}")


def sample_foc(params: DriveParams, state: DriveState, i_dq, tau_m_ref, theta_m, theta_e, omega_e):
    """Steps 1-2 of :func:`drive_step` at a PWM instant: the phase currents of the currents
    i_dq (n, 2) A at the electrical angle theta_e, the encoder's reading of theta_m, then the
    FOC (:func:`current_controller`, omega_e its speed) on ``state``'s controller state."""
    i_abc_sample = dq_to_abc(i_dq, theta_e)
    theta_e_hat = params.pole_pairs * encoder_angle(params, theta_m)
    i_dq_meas = park(clarke(i_abc_sample), theta_e_hat)
    return current_controller(
        params,
        state.integrator,
        state.i_dq_model,
        i_dq_meas,
        state.v_ab_cmd,
        current_reference(params, tau_m_ref),
        theta_e_hat,
        omega_e,
    )


def drive_step(
    params: DriveParams, state: DriveState, tau_m_ref, theta_m, omega_m, fidelity: str = "averaged"
) -> tuple[DriveState, DriveOutputs]:
    """Advance the n drives by exactly one PWM period [t_k, t_k + T).

    tau_m_ref (n,) N*m: torque command; theta_m (n,) rad: motor shaft angle at t_k;
    omega_m (n,) rad/s: shaft speed, constant over the period (the drive also uses it as its
    speed measurement for feed-forward). fidelity: "ideal" (tau_m = tau_m_ref within
    +-tau_peak, no electrical state: the state is returned unchanged, the electrical outputs
    are the steady state at i_d = 0), "averaged" or "switching" (see the module docstring).
    Returns (state at t_k + T, outputs of the period).
    """
    if fidelity not in FIDELITIES:
        raise ValueError(f"fidelity: expected one of {FIDELITIES}, got {fidelity!r}")
    n = params.n_axes
    tau_m_ref = _axis_array("tau_m_ref", tau_m_ref, n)
    theta_m = _axis_array("theta_m", theta_m, n)
    omega_m = _axis_array("omega_m", omega_m, n)
    _check_state(state, n)
    omega_e = params.pole_pairs * omega_m
    theta_e = params.pole_pairs * theta_m
    if fidelity == "ideal":
        return state, _ideal_outputs(params, tau_m_ref, theta_e, omega_e)

    # 1. sample at t_k: phase currents, encoder; 2. FOC -> command for the next period
    ctrl = sample_foc(params, state, state.i_dq, tau_m_ref, theta_m, theta_e, omega_e)
    # 3. the inverter applies the previous command while the motor runs through the period
    duty = svpwm_duty(params, state.v_ab_cmd)
    if fidelity == "averaged":
        times = np.array([[0.0, params.T_pwm]]).repeat(n, axis=0)
    else:
        times = segment_boundaries(params, duty)
    path = _integrate_period(
        params,
        state.i_dq,
        theta_e,
        omega_e,
        times,
        state.v_ab_cmd if fidelity == "averaged" else None,
        duty,
    )
    new_state = DriveState(
        path.xi_end[:, :2].copy(), ctrl.integrator, ctrl.v_ab_next, ctrl.i_dq_model
    )
    return new_state, _period_outputs(params, path, state.v_ab_cmd, duty, ctrl.i_dq_ref[:, 1])


@dataclass(frozen=True, eq=False)
class _PeriodPath:
    """The electrical trajectory of one period: m segments, each with its three Gauss nodes
    and its end. xi (n, m, 4, 5) = [i_d, i_q, u_d, u_q, e]; legs (n, m, 3) or None."""

    times: np.ndarray  # (n, m + 1) segment boundaries, s from t_k
    xi: np.ndarray
    legs: np.ndarray | None
    theta_e0: np.ndarray  # (n,) electrical angle at t_k
    omega_e: np.ndarray  # (n,)
    i_dq0: np.ndarray  # (n, 2) currents at t_k

    @property
    def xi_end(self) -> np.ndarray:
        return self.xi[:, -1, -1]


def _integrate_period(params: DriveParams, i_dq, theta_e0, omega_e, times, v_ab, duty):
    """Integrate the electrical ODE exactly over the segments [times[j], times[j+1]).

    v_ab (n, 2): the stationary-frame voltage held over the whole period (averaged inverter);
    None: the switching inverter, whose leg states (:func:`leg_states`) set each segment's
    voltage. The segment boundaries do not depend on the state, so all transition matrices
    of the period are formed at once; only the dead intervals' diode states need the
    current at each segment's start, which is why the segments are walked in order.
    """
    n, m = times.shape[0], times.shape[1] - 1
    h = np.diff(times, axis=1)
    offsets = (h[..., None] * _FRACTIONS).reshape(n, 4 * m)
    phi = transition_matrices(electrical_matrix(params, omega_e), params.T_pwm, offsets)
    phi = phi.reshape(n, m, 4, 5, 5)
    xi = np.concatenate([i_dq, np.zeros((n, 2)), (omega_e * params.psi)[:, None]], axis=-1)
    path = np.empty((n, m, 4, 5))
    legs = None if v_ab is not None else np.empty((n, m, 3))
    for j in range(m):
        theta_start = theta_e0 + omega_e * times[:, j]
        if legs is not None:
            i_abc_start = dq_to_abc(xi[:, :2], theta_start)
            legs[:, j] = leg_states(params, duty, times[:, j] + 0.5 * h[:, j], i_abc_start)
            v_ab = clarke(legs[:, j] * params.v_dc)
        xi[:, 2:4] = park(v_ab, theta_start)
        path[:, j] = np.einsum("nkij,nj->nki", phi[:, j], xi)
        xi = path[:, j, -1].copy()
    return _PeriodPath(times, path, legs, theta_e0, omega_e, i_dq)


def _period_outputs(params: DriveParams, path: _PeriodPath, v_ab_cmd, duty, i_q_ref):
    """Period means by Gauss-Legendre quadrature over each segment (on which the solution is
    a smooth sum of slow exponentials), ripple and end values."""
    T = params.T_pwm
    h = np.diff(path.times, axis=1)  # (n, m)
    weights = h[..., None] * _GL_WEIGHTS / T  # (n, m, 3)
    t = path.times[:, :-1, None] + h[..., None] * _FRACTIONS  # (n, m, 4)
    theta = path.theta_e0[:, None, None] + path.omega_e[:, None, None] * t
    i_abc = dq_to_abc(path.xi[..., :2], theta)  # (n, m, 4, 3)
    node = path.xi[:, :, :3]
    i_d, i_q, v_d, v_q = (node[..., c] for c in range(4))
    p_elec = 1.5 * (v_d * i_d + v_q * i_q)
    R = params.R[:, None, None]

    def mean(value):
        return np.sum(weights * value, axis=(1, 2))

    if path.legs is None:  # averaged inverter: lossless
        p_dc = mean(p_elec)
    else:
        i_dc = np.einsum("nmx,nmkx->nmk", path.legs, i_abc[:, :, :3])
        p_dc = params.v_dc * mean(i_dc)
    all_i_abc = np.concatenate(
        [dq_to_abc(path.i_dq0, path.theta_e0)[:, None], i_abc.reshape(params.n_axes, -1, 3)], axis=1
    )
    half_turn = 0.5 * path.omega_e * T  # mean of the held command in the rotor frame
    v_cmd = np.sinc(half_turn / np.pi)[:, None] * park(v_ab_cmd, path.theta_e0 + half_turn)
    return DriveOutputs(
        tau_m=mean(air_gap_torque(params, i_d, i_q)),
        i_d=mean(i_d),
        i_q=mean(i_q),
        i_q_ref=i_q_ref,
        i_abc=i_abc[:, -1, -1],
        i_abc_pp=np.ptp(all_i_abc, axis=1),
        v_d=mean(v_d),
        v_q=mean(v_q),
        v_d_cmd=v_cmd[:, 0],
        v_q_cmd=v_cmd[:, 1],
        duty=duty,
        p_elec=mean(p_elec),
        p_cu=mean(1.5 * R * (i_d**2 + i_q**2)),
        p_dc=p_dc,
    )


def _ideal_outputs(params: DriveParams, tau_m_ref, theta_e, omega_e) -> DriveOutputs:
    """Ideal torque source: tau_m = tau_m_ref within +-tau_peak; the electrical outputs are
    the steady state at i_d = 0 (no ripple, lossless inverter)."""
    tau_m = np.clip(tau_m_ref, -params.tau_peak, params.tau_peak)
    i_dq = np.stack([np.zeros_like(tau_m), tau_m / params.k_t], axis=-1)
    v_dq = steady_state_voltage(params, i_dq, omega_e)
    p_elec = 1.5 * np.sum(v_dq * i_dq, axis=-1)
    T = params.T_pwm
    v_ab = inverse_park(v_dq, theta_e + 0.5 * omega_e * T)
    return DriveOutputs(
        tau_m=tau_m,
        i_d=i_dq[:, 0],
        i_q=i_dq[:, 1],
        i_q_ref=i_dq[:, 1],
        i_abc=dq_to_abc(i_dq, theta_e + omega_e * T),
        i_abc_pp=np.zeros((params.n_axes, 3)),
        v_d=v_dq[:, 0],
        v_q=v_dq[:, 1],
        v_d_cmd=v_dq[:, 0],
        v_q_cmd=v_dq[:, 1],
        duty=svpwm_duty(params, v_ab),
        p_elec=p_elec,
        p_cu=1.5 * params.R * i_dq[:, 1] ** 2,
        p_dc=p_elec,
    )
