"""Whether the data can identify the robot at all, checked before and after the estimate:
long enough, every joint excited, and the regressor conditioned well enough for the data's own
misfit. A recording that fails is refused (MeasurementError naming the joints), so no robot
file is written from numbers the data do not determine.

- **Length**: :func:`cosim.identification.data.prepare` drops ``EDGE_S`` at each end (the
  filter's edges) and thins to twice the cut-off; the weighted least squares has ``r + 3 N``
  unknowns (r base parameters, three friction parameters per joint), so at least that many
  samples must remain.
- **Each joint's motion** (:func:`check_joints`): its friction is fitted from three columns of
  its speed, the Stribeck term ``x exp(-x^2)`` (``x = qd / (sqrt 2 w_brk)``), the smoothed
  Coulomb term ``tanh(10 qd / w_brk)`` and the viscous ``qd``. Over a speed interval of width
  ``D`` each is a straight line in qd up to a term of relative size ``(D / w_brk)^2`` (its
  curvature has the scale w_brk), and the straight lines are spanned by two of them: the
  three columns are nearly collinear unless the joint's usable speeds span at least about
  w_brk. So a joint is excited when its usable samples (``Samples.resolved``) number at least
  MIN_ROWS and their speeds span at least ``SPAN_OF_W_BRK * w_brk`` of the prior's breakaway
  speed. (A joint that creeps at one speed, like the stuck wrist of paper_ctc_twin, spans
  2e-4 rad/s; the shipped excitation's joints span 1.4 to 7.3 rad/s, paper_ctc_model's
  point-to-point move 0.5 to 1.6.)
- **Conditioning** (:func:`check_conditioning`): a relative error ``e`` of the torques moves the
  least-squares solution, column-scaled, by up to ``kappa e`` relative to its size (first
  order, Golub and Van Loan, Matrix Computations, Thm. 5.3.1), kappa the condition number of
  the weighted regressor with unit-norm columns. The data's own misfit ``rho`` (each joint's
  residual RMS over its torque RMS, the worst joint) is such an error at least; where
  ``kappa rho >= 1`` the weakest combination of parameters may be off by as much as itself,
  and the data are refused. (The shipped excitation: kappa 18.5, rho 6.8e-4, 0.013;
  paper_ctc_model's point-to-point move: 2856 x 6.6e-4 = 1.9; paper_ctc_twin: kappa NaN.)
"""

from __future__ import annotations

import numpy as np

from cosim.identification.data import CUTOFF_HZ, EDGE_S, MeasurementError, Samples

N = 6
MIN_ROWS = 10  # usable samples of a joint, at least (three friction unknowns, and margin)
SPAN_OF_W_BRK = 1.0  # the usable speeds' span, in breakaway speeds (module docstring)
MAX_KAPPA_RHO = 1.0  # condition number x relative misfit, at most (module docstring)


def _where(source: str) -> str:
    return f"{source}: " if source else ""


def check_length(
    samples: Samples,
    unknowns: int,
    t_full: np.ndarray,
    source: str = "",
    cutoff_hz: float = CUTOFF_HZ,
) -> None:
    """At least ``unknowns`` samples left after the filter's edges are dropped."""
    if len(samples.t) >= unknowns:
        return
    dt = float(np.mean(np.diff(t_full)))
    rate = 1.0 / (max(1, int(round(1.0 / (2.0 * cutoff_hz * dt)))) * dt)  # as prepare thins
    raise MeasurementError(
        f"{_where(source)}{t_full[-1] - t_full[0]:.3g} s of data leave {len(samples.t)} samples "
        f"after dropping {EDGE_S} s at each end (the filter's edges); identification has "
        f"{unknowns} unknowns and needs as many samples, {unknowns / rate:.3g} s at "
        f"{rate:.4g} samples/s: record at least {2 * EDGE_S + unknowns / rate:.3g} s"
    )


def joint_speed_spans(samples: Samples) -> list[tuple[int, float, float]]:
    """Per joint: (usable samples, lowest and highest speed on them, rad/s), the speeds the
    friction columns see (the encoders' own, at the kept samples)."""
    qd = samples.qd_fine[samples.keep]
    out = []
    for j in range(N):
        used = qd[samples.resolved[:, j], j]
        out.append(
            (
                len(used),
                float(used.min()) if len(used) else 0.0,
                float(used.max()) if len(used) else 0.0,
            )
        )
    return out


def check_joints(samples: Samples, w_brk: np.ndarray, source: str = "") -> None:
    """Every joint excited (module docstring); the message names those that are not."""
    from cosim.identification.data import MIN_SPEED

    lines = []
    for j, (rows, low, high) in enumerate(joint_speed_spans(samples)):
        if rows < MIN_ROWS:
            lines.append(
                f"joint {j + 1} moves faster than {MIN_SPEED} rad/s clear of reversals "
                f"and stick-slip in {rows} samples (needs >= {MIN_ROWS})"
            )
        elif high - low < SPAN_OF_W_BRK * w_brk[j]:
            lines.append(
                f"joint {j + 1}'s usable speeds span {low:.4g} .. {high:.4g} rad/s, "
                f"less than its breakaway speed {w_brk[j]:.4g} rad/s"
            )
    if lines:
        raise MeasurementError(
            f"{_where(source)}the data do not excite every joint: "
            + "; ".join(lines)
            + " (its friction terms cannot be told apart; an excitation designed by "
            "`cosim excitation` moves each joint through a range of speeds)"
        )


def check_conditioning(estimate, source: str = "") -> None:
    """kappa rho < MAX_KAPPA_RHO (module docstring)."""
    rho = estimate.residual_rms / estimate.torque_rms
    worst = int(np.nanargmax(rho)) if np.isfinite(rho).any() else 0
    kappa = estimate.condition_number
    product = kappa * rho[worst]
    if np.isfinite(product) and product < MAX_KAPPA_RHO:
        return
    raise MeasurementError(
        f"{_where(source)}the data do not determine the parameters: the weighted regressor's "
        f"condition number {kappa:.4g} times the relative torque misfit {rho[worst]:.2g} (joint "
        f"{worst + 1}) is {product:.2g}, not below {MAX_KAPPA_RHO:g}: its weakest combination of "
        "parameters may be off by as much as itself (a motion that excites every parameter: "
        "`cosim excitation`)"
    )
