"""The identification's report: a parameter table with standard deviations, the residual RMS
per joint, and a figure of measured against predicted joint torque."""

from __future__ import annotations

from pathlib import Path


def load_measurements(path, robot):
    """The encoder angles and motor torques of a recording (cosim.identification.data)."""
    from master.mcap_info import find_unit_channels

    from cosim.identification.data import measurements_of

    channels = find_unit_channels(path, ("theta_m",), ("q",), ("i_q",), ("tau_m",), ("tau_j",))
    return measurements_of(path, robot, *channels)


def report_lines(identified, sources: dict) -> list[str]:
    from cosim.identification.estimate import newey_west_lags

    e = identified.estimate
    names = identified.base.names()
    lines = [
        f"measurements: angles {sources['q']}; torque {sources['tau']}",
        f"samples: {len(identified.samples.t)} ({identified.samples.t[0]:.3f} .. "
        f"{identified.samples.t[-1]:.3f} s), rows used per joint: "
        + " ".join(str(n) for n in e.rows_used),
        f"condition number of the weighted regressor (unit-norm columns): {e.condition_number:.1f}",
        "rotor inertia J_m n^2: from the motor data (it adds to link k's I_zz and cannot "
        "be told apart from it)",
        "standard deviations: Newey-West sandwich over "
        f"{newey_west_lags(len(identified.samples.t))} lags (the residual of neighbouring "
        "samples is correlated)",
        "",
        f"base inertial parameters ({identified.base.rank}; beta = phi_b + K phi_d, SI):",
        f"  {'parameter':<18} {'estimate':>12} {'std':>10} {'written':>12} {'prior':>12}",
    ]
    for k, name in enumerate(names):
        lines.append(
            f"  {name:<18} {e.beta[k]:>12.5g} {e.beta_std[k]:>10.2g} "
            f"{identified.beta_written[k]:>12.5g} {identified.beta_true_prior[k]:>12.5g}"
        )
    lines += [
        "",
        "friction per joint (Stribeck, Eqs. 25-26), estimate +- std:",
        f"  {'joint':<6} {'T_C [N m]':>18} {'T_brk [N m]':>18} {'w_brk [rad/s]':>20} "
        f"{'f_v [N m s/rad]':>22}",
    ]
    for j in range(6):
        lines.append(
            f"  {j + 1:<6} {e.T_C[j]:>10.4g} +- {e.T_C_std[j]:<6.2g}"
            f"{e.T_brk[j]:>10.4g} +- {e.T_brk_std[j]:<6.2g}"
            f"{e.w_brk[j]:>12.4g} +- {e.w_brk_std[j]:<6.2g}"
            f"{e.f_v[j]:>14.4g} +- {e.f_v_std[j]:<6.2g}"
        )
    lines += ["", "residual RMS per joint [N m] (and of the measured torque):"]
    lines += [
        f"  joint {j + 1}: {e.residual_rms[j]:.4g}  ({100 * e.residual_rms[j] / e.torque_rms[j]:.2f} "
        f"% of {e.torque_rms[j]:.4g})"
        for j in range(6)
    ]
    return lines


def torque_figure(identified, path: Path) -> Path:
    """Measured and predicted joint torque per joint against time (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, e = identified.samples, identified.estimate
    fig, axes = plt.subplots(6, 1, figsize=(10, 12), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(s.t, s.tau[:, j], lw=1.0, label="measured")
        ax.plot(s.t, e.predicted[:, j], lw=0.8, ls="--", label="predicted (identified)")
        ax.set_ylabel(f"tau {j + 1} [N m]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("joint torque: measured (motor currents) and predicted by the identified model")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def report_json(identified) -> dict:
    e = identified.estimate
    return {
        "base_names": identified.base.names(),
        "beta": e.beta.tolist(),
        "beta_std": e.beta_std.tolist(),
        "beta_written": identified.beta_written.tolist(),
        "T_C": e.T_C.tolist(),
        "T_C_std": e.T_C_std.tolist(),
        "T_brk": e.T_brk.tolist(),
        "T_brk_std": e.T_brk_std.tolist(),
        "w_brk": e.w_brk.tolist(),
        "w_brk_std": e.w_brk_std.tolist(),
        "f_v": e.f_v.tolist(),
        "f_v_std": e.f_v_std.tolist(),
        "residual_rms": e.residual_rms.tolist(),
        "torque_rms": e.torque_rms.tolist(),
        "condition_number": e.condition_number,
    }
