"""What a robot logs, as the identification needs it: joint angles from the encoders and the
joint torque the motors deliver, both from a recording of the project's MCAP contract.

- **Positions**: the motor encoders' angle ``theta_m`` (the drivetrain's output, quantised here
  to the robot file's ``2**encoder_bits`` counts per revolution, as the encoder delivers it),
  joint side ``q = theta_m / n``; without a ``theta_m`` channel, a channel's ``q`` (an imported
  log's joint encoders) as recorded.
- **Torque**: the motor currents ``i_q`` times the torque constant ``k_t = 1.5 p psi`` of the
  motor data, else the drives' torque estimate ``tau_m``; joint side ``tau = eta n tau_m``
  (Eq. 27). Else a channel's joint torque ``tau_j`` (an imported log's efforts) as recorded.

Never the plant's internal states (link speeds, accelerations, the friction torque).
:func:`prepare` filters both with the same zero-phase low-pass (so the filter delays neither
against the other), differentiates the angles twice and thins the samples to the filter's
band.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

N = 6


class MeasurementError(ValueError):
    """A recording that does not hold what identification needs."""


@dataclass(frozen=True)
class Measurements:
    t: np.ndarray  # (T,) s, uniform
    q: np.ndarray  # (T, 6) rad, joint side, as the encoders give it
    tau: np.ndarray  # (T, 6) N*m, joint side torque the motors deliver through the gears
    sources: dict  # what each came from, for the report


TORQUE_LAG_PERIODS = 0.5  # of a sample period: see _aligned


def quantise(theta_m: np.ndarray, bits: int) -> np.ndarray:
    """A motor angle as an encoder of ``2**bits`` counts per revolution reports it."""
    if bits <= 0:
        return theta_m
    step = 2.0 * np.pi / 2**bits
    return np.round(theta_m / step) * step


def measurements_of(
    path: str | Path, robot, encoder, joint, current, torque, effort
) -> Measurements:
    """Encoder angles and motor torque (see the module docstring) from a recording's unit
    channels, each (times, arrays per field) or None: the first channel recording theta_m,
    q, i_q, tau_m and tau_j (the application reads them: cosim.app.identify_report)."""
    sources = {}
    if encoder is not None:
        t, q = (
            encoder[0],
            quantise(encoder[1]["theta_m"], robot.drive.encoder_bits) / robot.gear_ratio,
        )
        sources["q"] = f"theta_m / n, quantised to 2**{robot.drive.encoder_bits} counts/rev"
    elif joint is not None:
        t, q = joint[0], joint[1]["q"]
        sources["q"] = "q as recorded"
    else:
        raise MeasurementError(f"{path}: no encoder angles (a channel with theta_m or q)")
    if current is not None:
        t_tau = current[0]
        tau = current[1]["i_q"] * robot.motors.k_t * robot.gear_ratio * robot.gear_efficiency
        sources["tau"] = "i_q * k_t * n * eta (motor currents)"
    elif torque is not None:
        t_tau = torque[0]
        tau = torque[1]["tau_m"] * robot.gear_ratio * robot.gear_efficiency
        sources["tau"] = "tau_m * n * eta (drive torque estimate)"
    elif effort is not None:
        t_tau, tau = effort[0], effort[1]["tau_j"]
        sources["tau"] = "tau_j as recorded"
    else:
        raise MeasurementError(
            f"{path}: no motor currents or torques (a channel with i_q, tau_m or tau_j)"
        )
    return _aligned(path, t, np.asarray(q, float), t_tau, np.asarray(tau, float), sources)


def _torque_period(path, t, t_tau) -> float:
    """The torque samples' mean period (s), once they are checked to span the angle samples'
    times to within one period at each end (np.interp would hold the first or last torque
    over any time they leave out)."""
    if len(t_tau) < 2:
        raise MeasurementError(f"{path}: {len(t_tau)} torque sample(s); a series needs two or more")
    period = float(np.mean(np.diff(t_tau)))
    if t[0] < t_tau[0] - period or t[-1] > t_tau[-1] + period:
        raise MeasurementError(
            f"{path}: the torques cover {t_tau[0]:.6g} s to {t_tau[-1]:.6g} s, the angles "
            f"{t[0]:.6g} s to {t[-1]:.6g} s: the torques must cover the angles' times (to "
            f"within one torque period, {period:.3g} s)"
        )
    return period


def _aligned(path, t, q, t_tau, tau, sources) -> Measurements:
    for name, x in (("angles", q), ("torques", tau)):
        if x.ndim != 2 or x.shape[1] != N:
            raise MeasurementError(f"{path}: expected 6 joint {name}, got shape {x.shape}")
    if len(t) < 100:
        raise MeasurementError(f"{path}: {len(t)} samples; identification needs >= 100")
    period = _torque_period(path, t, t_tau)
    # a torque sample stands for the period that ends at its time (the drives step before the
    # mechanics, which hold it over that period): it is read half a period earlier
    t_tau = t_tau - TORQUE_LAG_PERIODS * period
    tau = np.column_stack([np.interp(t, t_tau, tau[:, j]) for j in range(N)])
    dt = np.diff(t)
    if np.ptp(dt) > 1e-6 * dt.mean():
        raise MeasurementError(
            f"{path}: the samples are not evenly spaced (steps {dt.min():.6g} .. {dt.max():.6g} s)"
        )
    return Measurements(t, q, tau, sources)


@dataclass(frozen=True)
class Samples:
    """The filtered, differentiated and thinned data the estimate uses, and what the friction
    columns need at the full rate (see :func:`prepare`)."""

    t: np.ndarray  # (K,)
    q: np.ndarray  # (K, 6)
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    resolved: np.ndarray  # (K, 6) bool: no reversal, stop or stick-slip within the filter's reach
    qd_fine: np.ndarray  # (T, 6) rad/s at the full rate: central differences of the angles
    keep: np.ndarray  # (K,) indices of the samples into the full rate
    sos: np.ndarray  # the low-pass (second-order sections), for the friction columns

    def low_pass(self, x: np.ndarray) -> np.ndarray:
        """A full-rate signal (T, ...) through the same zero-phase low-pass as the torque, at
        the kept samples (K, ...)."""
        from scipy.signal import sosfiltfilt

        return sosfiltfilt(self.sos, x, axis=0)[self.keep]


CUTOFF_HZ = 100.0  # low-pass of angles and torques (the encoders resolve qdd far beyond)
FILTER_ORDER = 4  # Butterworth, run forwards and backwards (zero phase, order 8 in effect)
EDGE_S = 0.25  # dropped at both ends, where the filter has no data on one side
MIN_SPEED = 0.02  # rad/s: slower, the joint is reversing or sticking (see prepare)
UNRESOLVED_SPEED = 0.01  # rad/s of speed above the filter's band: stick-slip (see prepare)
REACH_PERIODS = 2.0  # of the cut-off's period: how far a sample's filtered value looks


def prepare(m: Measurements, cutoff_hz: float = CUTOFF_HZ) -> Samples:
    """Zero-phase Butterworth low-pass of q and tau (the same filter, so that the equation
    tau = Y(q, qd, qdd) beta holds between the filtered signals for the linear terms),
    central differences for qd and qdd, then every k-th sample so that the rate is twice the
    cut-off.

    Friction is not linear in the speed: the filtered torque holds the filtered friction, not
    the friction of the filtered speed, and they differ wherever the friction changes fast
    (a reversal: 2 T_C within a few milliseconds). So the friction columns are made at the
    full rate from the encoders' own speed ``qd_fine`` (central differences of the unfiltered
    angles: the 20-bit encoders resolve 1e-4 rad/s at 1 kHz) and then pass the same filter
    (``Samples.low_pass``: parallel filtering, Gautier 1997). Where even the full rate does
    not resolve the motion - a joint reversing or sticking (``|qd_fine| < MIN_SPEED``: a
    step's friction there depends on the speed inside the step) or in stick-slip (its speed
    differs from the filtered one by more than ``UNRESOLVED_SPEED``: motion beyond the
    filter's band) - the joint's samples within the filter's reach (``REACH_PERIODS`` cut-off
    periods either side) are marked unresolved and left out of its rows."""
    from scipy.ndimage import binary_dilation
    from scipy.signal import butter, sosfiltfilt

    dt = float(np.mean(np.diff(m.t)))
    nyquist = 0.5 / dt
    if cutoff_hz >= nyquist:
        raise MeasurementError(
            f"cut-off {cutoff_hz} Hz is above the Nyquist frequency {nyquist:.6g} Hz of the data"
        )
    sos = butter(FILTER_ORDER, cutoff_hz / nyquist, output="sos")
    q = sosfiltfilt(sos, m.q, axis=0)
    tau = sosfiltfilt(sos, m.tau, axis=0)
    qd = np.gradient(q, dt, axis=0)
    qdd = np.gradient(qd, dt, axis=0)
    qd_fine = np.gradient(m.q, dt, axis=0)
    bad = (np.abs(qd_fine) < MIN_SPEED) | (np.abs(qd_fine - qd) > UNRESOLVED_SPEED)
    reach = int(np.ceil(REACH_PERIODS / (cutoff_hz * dt)))
    bad = binary_dilation(bad, structure=np.ones((2 * reach + 1, 1), bool))
    edge = int(np.ceil(EDGE_S / dt))
    step = max(1, int(round(1.0 / (2.0 * cutoff_hz * dt))))
    keep = np.arange(edge, len(m.t) - edge, step)
    return Samples(
        m.t[keep], q[keep], qd[keep], qdd[keep], tau[keep], ~bad[keep], qd_fine, keep, sos
    )
