"""The paper's figures from a recorded run, the drives' electrical signals, and comparison plots.

:func:`plot_run` picks, from the scenario named in the run's metadata, the figure it mirrors:

====================================  ==========================================================
scenario                              figure
====================================  ==========================================================
paper_fd                              Figure 9: joint positions and speeds under the Eq. 22
                                      torques (the paper plots the discrepancy between models;
                                      ``cosim compare`` of two runs gives that)
paper_id                              Figure 11: inverse-dynamics tracking error per joint
paper_ctc_model, paper_ctc_twin,      Figures 15-16 (right): computed-torque tracking error per
twin_* (joint-space motions)          joint, Eq. 34 on the Eq. 35 motion
twin_circle                           Figures 6-7: joint positions and velocities on the circle
                                      (Eqs. 3-4), measured against the reference
====================================  ==========================================================

and for every run with a drives unit (a channel with ``i_q``): motor currents ``i_q``/``i_d``,
voltages ``v_q``/``v_d``, air-gap torques ``tau_m`` against the command ``tau_m_ref``, and
electrical power per axis with the DC-bus power. An unknown scenario gets the tracking-error and
joint-motion figures when its run has the signals. Signals are found by their FMI names, all SI.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from master.compare import ChannelData, Comparison, RunData, read_run
from support.atomic import atomic_path

N_JOINTS = 6
DPI = 110


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _figure_name(scenario: str) -> tuple[str, str] | None:
    """(paper figure label, file stem) of the figure a scenario mirrors, None if none."""
    if scenario == "paper_fd":
        return "Figure 9", "fig09_joint_motion"
    if scenario == "paper_id":
        return "Figure 11", "fig11_tracking_error"
    if scenario == "paper_ctc_model":
        return "Figure 15", "fig15_tracking_error"
    if scenario == "paper_ctc_twin":
        return "Figure 16", "fig16_tracking_error"
    if scenario == "twin_circle":
        return "Figures 6-7", "fig06_07_joint_motion"
    if scenario.startswith("twin_"):
        return "Figures 15-16", "fig15_16_tracking_error"
    return None


def _joint_grid(plt, title: str, n: int = N_JOINTS):
    """A figure with one subplot per joint, two per row (joints 1, 2 on top); time on the
    x axis of the bottom row."""
    rows = (n + 1) // 2
    fig, grid = plt.subplots(rows, 2, figsize=(11, 2.3 * rows + 0.8), sharex=True, squeeze=False)
    fig.suptitle(title)
    axes = grid.ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    for ax in grid[-1]:
        ax.set_xlabel("time [s]")
    if n % 2 and rows > 1:  # the bottom-right slot is empty: label the one above it
        grid[-2, 1].set_xlabel("time [s]")
    return fig, axes[:n]


def _save(fig, plt, path: Path, hspace: float = 0.5) -> Path:
    """Fixed margins (tight_layout would double the drawing time of a 12-axes figure)."""
    height = fig.get_size_inches()[1]
    fig.subplots_adjust(
        left=0.08,
        right=0.98,
        bottom=0.5 / height,
        top=1 - 0.75 / height,
        hspace=hspace,
        wspace=0.28,
    )
    try:
        with atomic_path(path) as partial:
            fig.savefig(partial, dpi=DPI)
    finally:
        plt.close(fig)
    return path


def _columns(channel: ChannelData, fmi_base: str) -> np.ndarray | None:
    """(N, k) array of FMI array ``fmi_base`` of a channel, None if absent."""
    name = channel.find(fmi_base) if channel is not None else None
    if name is None:
        return None
    values = channel.fields[name]
    return values[:, None] if values.ndim == 1 else values


def _unit(channel: ChannelData, fmi_base: str, default: str) -> str:
    name = channel.find(fmi_base)
    return (channel.units.get(name) or default) if name else default


# ---- the paper's figures ------------------------------------------------------------------------


def plot_tracking_error(run: RunData, path: Path, figure: str) -> Path | None:
    """Tracking error e = q_ref - q (rad) per joint over time (Figures 11, 15, 16)."""
    controller = run.channel_with("err")
    if controller is None:
        return None
    err = _columns(controller, "err")
    plt = _pyplot()
    fig, axes = _joint_grid(plt, f"{figure}: tracking error per joint - {run.name}", err.shape[1])
    unit = _unit(controller, "err", "rad")
    for j, ax in enumerate(axes):
        ax.plot(controller.t, err[:, j], color=f"C{j}", label=f"e{j + 1} = q_ref - q")
        ax.set_title(f"joint {j + 1}: max |e| = {np.max(np.abs(err[:, j])):.3g} {unit}", fontsize=9)
        ax.set_ylabel(f"error [{unit}]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3))
    return _save(fig, plt, path)


def plot_joint_motion(run: RunData, path: Path, figure: str) -> Path | None:
    """Measured joint positions (rad) and velocities (rad/s) per joint, with the controller's
    reference where the run has one (Figures 6-7; Figure 9's signals)."""
    mechanics = run.channel_with("q", "qd")
    if mechanics is None:
        return None
    reference = run.channel_with("q_ref", "qd_ref")
    q, qd = _columns(mechanics, "q"), _columns(mechanics, "qd")
    n = q.shape[1]
    plt = _pyplot()
    fig, axes = plt.subplots(n, 2, figsize=(11, 1.7 * n + 0.9), sharex=True, squeeze=False)
    fig.suptitle(f"{figure}: joint positions and velocities - {run.name}")
    for col, (values, base, label, unit) in enumerate(
        ((q, "q", "positions", "rad"), (qd, "qd", "velocities", "rad/s"))
    ):
        unit = _unit(mechanics, base, unit)
        ref = _columns(reference, f"{base}_ref") if reference is not None else None
        for j in range(n):
            ax = axes[j, col]
            ax.plot(mechanics.t, values[:, j], color=f"C{j}", label=f"{base}{j + 1} measured")
            if ref is not None:
                ax.plot(reference.t, ref[:, j], "k--", lw=0.9, label=f"{base}{j + 1} reference")
            ax.set_ylabel(f"{base}{j + 1} [{unit}]")
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize=7)
        axes[0, col].set_title(f"joint {label}", fontsize=9)
        axes[-1, col].set_xlabel("time [s]")
    return _save(fig, plt, path, hspace=0.3)


# ---- the drives ---------------------------------------------------------------------------------


def _pair_plot(
    plt, run: RunData, channel: ChannelData, series, title: str, ylabel: str, path: Path, extra=None
) -> Path:
    """Per-joint subplots with several (label, (N, 6) array, style) series of one channel."""
    n = next(v.shape[1] for _, v, _ in series)
    fig, axes = _joint_grid(plt, f"{title} - {run.name}", n)
    for j, ax in enumerate(axes):
        for label, values, style in series:
            ax.plot(channel.t, values[:, j], style, lw=1.0, label=label)
        if extra is not None:
            label, t, values, style = extra
            ax.plot(t, values[:, j], style, lw=0.9, label=label)
        ax.set_title(f"axis {j + 1}", fontsize=9)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    return _save(fig, plt, path)


def plot_drives(run: RunData, out_dir: Path, prefix: str) -> list[Path]:
    """Motor currents, voltages, torques and power of a run's drives unit (none if absent)."""
    drives = run.channel_with("i_q", "i_d")
    if drives is None:
        return []
    plt = _pyplot()
    written = []
    i_q, i_d = _columns(drives, "i_q"), _columns(drives, "i_d")
    written.append(
        _pair_plot(
            plt,
            run,
            drives,
            [("i_q (torque-producing)", i_q, "C0-"), ("i_d (field)", i_d, "C1-")],
            "Motor currents (dq frame)",
            f"current [{_unit(drives, 'i_q', 'A')}]",
            out_dir / f"{prefix}motor_currents.png",
        )
    )
    v_q, v_d = _columns(drives, "v_q"), _columns(drives, "v_d")
    if v_q is not None and v_d is not None:
        written.append(
            _pair_plot(
                plt,
                run,
                drives,
                [("v_q", v_q, "C0-"), ("v_d", v_d, "C1-")],
                "Motor voltages (dq frame)",
                f"voltage [{_unit(drives, 'v_q', 'V')}]",
                out_dir / f"{prefix}motor_voltages.png",
            )
        )
    tau_m = _columns(drives, "tau_m")
    if tau_m is not None:
        controller = run.channel_with("tau_m_ref")
        extra = (
            ("tau_m_ref (command)", controller.t, _columns(controller, "tau_m_ref"), "k--")
            if controller is not None
            else None
        )
        written.append(
            _pair_plot(
                plt,
                run,
                drives,
                [("tau_m (air gap)", tau_m, "C2-")],
                "Motor torques",
                f"torque [{_unit(drives, 'tau_m', 'N.m')}]",
                out_dir / f"{prefix}motor_torques.png",
                extra,
            )
        )
    p_elec = _columns(drives, "p_elec")
    if p_elec is not None:
        written.append(_plot_power(plt, run, drives, p_elec, out_dir / f"{prefix}power.png"))
    return written


def _plot_power(plt, run: RunData, drives: ChannelData, p_elec: np.ndarray, path: Path) -> Path:
    fig, (ax_axes, ax_bus) = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True)
    fig.suptitle(f"Electrical power - {run.name}")
    unit = _unit(drives, "p_elec", "W")
    for j in range(p_elec.shape[1]):
        ax_axes.plot(drives.t, p_elec[:, j], color=f"C{j}", lw=1.0, label=f"axis {j + 1}")
    ax_axes.set_ylabel(f"p_elec per axis [{unit}]")
    ax_axes.legend(loc="best", fontsize=8, ncol=3)
    ax_axes.grid(True, alpha=0.3)
    p_dc = _columns(drives, "p_dc")
    total = p_dc[:, 0] if p_dc is not None else p_elec.sum(axis=1)
    ax_bus.plot(
        drives.t,
        total,
        "k-",
        lw=1.0,
        label="p_dc (DC bus)" if p_dc is not None else "sum of p_elec",
    )
    p_copper = _columns(drives, "p_copper")
    if p_copper is not None:
        ax_bus.plot(drives.t, p_copper.sum(axis=1), "C3--", lw=1.0, label="copper losses")
    ax_bus.set_ylabel(f"power [{unit}]")
    ax_bus.set_xlabel("time [s]")
    ax_bus.legend(loc="best", fontsize=8)
    ax_bus.grid(True, alpha=0.3)
    return _save(fig, plt, path, hspace=0.2)


# ---- a whole run --------------------------------------------------------------------------------


def plot_paper_figure(run: RunData, out_dir: Path, prefix: str = "") -> list[Path]:
    """The paper's figure the run's scenario mirrors (module table); for an unknown scenario
    the tracking-error and joint-motion figures its signals allow. Returns the files written."""
    choice = _figure_name(run.name)
    if choice is None:
        figures = [
            plot_tracking_error(run, out_dir / f"{prefix}tracking_error.png", "Tracking error"),
            plot_joint_motion(run, out_dir / f"{prefix}joint_motion.png", "Joint motion"),
        ]
    else:
        label, stem = choice
        plot = plot_joint_motion if stem.endswith("joint_motion") else plot_tracking_error
        figures = [plot(run, out_dir / f"{prefix}{stem}.png", label)]
    return [f for f in figures if f is not None]


def plot_run(path: str | Path, out_dir: str | Path) -> list[Path]:
    """Write the PNG figures of one recorded run into out_dir (``<scenario>_<figure>.png``):
    the paper's figure, then the drives' signals. Returns the files written."""
    run = read_run(path)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    prefix = f"{_slug(run.name)}_"
    return plot_paper_figure(run, out_dir, prefix) + plot_drives(run, out_dir, prefix)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "run"


# ---- comparisons --------------------------------------------------------------------------------


def plot_comparison(comparison: Comparison, out_dir: str | Path) -> list[Path]:
    """One PNG per compared array (``<instance>.<array>``): left the two runs overlaid, right
    their difference B - A, one row per element."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    groups: dict[str, list] = {}
    for diff in comparison.diffs:
        groups.setdefault(re.sub(r"\[\d+\]$", "", diff.name), []).append(diff)
    plt = _pyplot()
    label_a, label_b = _labels(comparison)
    written = []
    for base, diffs in groups.items():
        n = len(diffs)
        fig, axes = plt.subplots(n, 2, figsize=(11, 1.8 * n + 1.0), sharex=True, squeeze=False)
        fig.suptitle(f"{base}: {label_a} (A) vs {label_b} (B)")
        for row, diff in zip(axes, diffs):
            unit = f" [{diff.unit}]" if diff.unit else ""
            row[0].plot(diff.t, diff.a, "C0-", lw=1.0, label=f"A: {label_a}")
            row[0].plot(diff.t, diff.b, "C3--", lw=1.0, label=f"B: {label_b}")
            row[0].set_ylabel(f"{diff.name.split('.', 1)[1]}{unit}")
            row[0].legend(loc="best", fontsize=7)
            row[1].plot(diff.t, diff.diff, "k-", lw=1.0, label="B - A")
            row[1].set_ylabel(f"B - A{unit}")
            row[1].set_title(f"max |B - A| = {diff.max_abs:.3g}, RMS = {diff.rms:.3g}", fontsize=8)
            row[1].legend(loc="best", fontsize=7)
            for ax in row:
                ax.grid(True, alpha=0.3)
        axes[0, 0].set_title("A and B overlaid", fontsize=8)
        for ax in axes[-1]:
            ax.set_xlabel("time [s]")
        written.append(_save(fig, plt, out_dir / f"compare_{_slug(base)}.png"))
    return written


def _labels(comparison: Comparison) -> tuple[str, str]:
    a, b = comparison.a.name, comparison.b.name
    if a == b:
        a, b = comparison.a.path.stem, comparison.b.path.stem
    return a, b
