"""``cosim plot SWEEP_DIR``: each metric of a sweep against each swept parameter (PNG).

One figure per parameter, ``<out_dir>/<parameter>.png``, with one panel per metric group
(max and RMS tracking error, peak |i_q| and |tau_m| per joint - one marker series per joint -,
DC energy, wall time, real-time factor). Numeric parameters go on a linear axis (log when the
values span more than two decades and are positive); text parameters (e.g. the drives'
fidelity) become categories. A relative axis is plotted by its factor. Only variants with
status ok are drawn; the title counts the others. Parameters whose values are lists (a whole
gain vector per variant) are skipped.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from cosim.app.sweep import read_results
from support.atomic import atomic_path

PANELS = (
    ("err_max", "max |tracking error| [rad]"),
    ("err_rms", "RMS tracking error [rad]"),
    ("i_q_peak", "peak |i_q| [A]"),
    ("tau_m_peak", "peak |tau_m| [N*m]"),
    ("e_dc", "DC energy [J]"),
    ("wall_s", "wall time per variant [s]"),
    ("rtf", "real-time factor (loop)"),
)


def _file_name(parameter: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", parameter).strip("_") or "parameter"


def _columns_of(group: str, columns: list[str]) -> list[str]:
    return [c for c in columns if c == group or re.fullmatch(re.escape(group) + r"\[\d+\]", c)]


def _x_axis(values: list) -> tuple[np.ndarray, list[str] | None, bool]:
    """(x positions, category labels or None, log scale?)."""
    if all(isinstance(v, float) for v in values):
        x = np.array(values, dtype=float)
        positive = x[np.isfinite(x)]
        log = positive.size > 1 and positive.min() > 0 and positive.max() / positive.min() > 100
        return x, None, bool(log)
    labels = sorted({str(v) for v in values})
    return np.array([labels.index(str(v)) for v in values], dtype=float), labels, False


def _plot_parameter(parameter, rows, columns, n_other, out: Path, title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(g, label, _columns_of(g, columns)) for g, label in PANELS]
    panels = [p for p in panels if p[2]]
    ncols = 2
    nrows = math.ceil(len(panels) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(11, 3.0 * nrows), squeeze=False)
    x, labels, log = _x_axis([row[parameter] for row in rows])
    for ax, (group, label, cols) in zip(axes.flat, panels):
        for col in cols:
            y = np.array([np.nan if row.get(col) is None else row[col] for row in rows], float)
            ax.plot(
                x,
                y,
                "o",
                ms=4,
                alpha=0.8,
                label=col.replace(group, "joint ").replace("[", "").replace("]", "")
                if col != group
                else None,
            )
        ax.set_ylabel(label, fontsize=8)
        ax.set_xlabel(parameter, fontsize=8)
        ax.grid(True, alpha=0.3)
        if labels is not None:
            ax.set_xticks(range(len(labels)), labels)
        elif log:
            ax.set_xscale("log")
        if len(cols) > 1:
            ax.legend(fontsize=6, ncol=3)
    for ax in list(axes.flat)[len(panels) :]:
        ax.axis("off")
    extra = f" ({n_other} variants not ok, not drawn)" if n_other else ""
    fig.suptitle(f"{title}: metrics against {parameter}{extra}", fontsize=10)
    fig.tight_layout()
    try:
        with atomic_path(out) as partial:
            fig.savefig(partial, dpi=110)
    finally:
        plt.close(fig)


def plot_sweep(sweep_dir: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """Write ``<out_dir>/<parameter>.png`` for each swept parameter (default out_dir:
    ``<sweep_dir>/plots``); returns the files. Raises ValueError for a folder that is not a
    sweep's output or has no successful variant."""
    sweep_dir = Path(sweep_dir)
    index, rows = read_results(sweep_dir)
    ok = [row for row in rows if row.get("status") == "ok"]
    if not ok:
        raise ValueError(f"{sweep_dir}: no variant with status ok to plot")
    out = Path(out_dir) if out_dir else sweep_dir / "plots"
    out.mkdir(parents=True, exist_ok=True)
    columns = index.get("columns", list(rows[0]))
    written = []
    for parameter in index["parameters"]:
        values = [row.get(parameter) for row in ok]
        if any(v is None or (isinstance(v, str) and v.startswith("[")) for v in values):
            continue  # list-valued (or missing) parameter: no single x value
        path = out / f"{_file_name(parameter)}.png"
        _plot_parameter(parameter, ok, columns, len(rows) - len(ok), path, index["name"])
        written.append(path)
    return written
