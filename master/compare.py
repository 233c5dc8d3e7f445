"""Run-to-run comparison of two MCAP recordings: match signals, common time grid, max and RMS
difference per signal, machine-readable result.

- **Signals** are the elements of the per-unit channels, named ``<instance>.<FMI name>``
  (``controller.err[3]``, ``drives.p_dc``); the viewer channels (/tf, /joint_states) repeat
  those values and are not compared. A signal is matched by channel and FMI name; signals in
  one run only are listed, not an error.
- **Time grid**, per channel: if both runs recorded the channel at the same times, those times
  (no interpolation, so a run compared with itself differs by exactly zero). Otherwise the
  coarser run's sample times (the run with fewer samples inside the overlap of the two time
  spans) within that overlap; the coarser run's values are used as recorded and the finer run
  is linearly interpolated onto them. Runs at different rates thus compare at the coarser
  run's instants, and a finer grid whose points include the coarser ones (1 ms vs 0.5 ms)
  needs no interpolation at all.
- **Differences** are ``B - A`` on that grid: max |B - A| (and when), RMS (B - A), and max |A|,
  max |B| for scale.
"""

from __future__ import annotations

import fnmatch
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from master.mcap_info import McapReadError, read_summary, read_unit_channel
from support.atomic import write_text

GRID_METHOD = (
    "per channel: the recorded times if both runs share them (no interpolation); "
    "otherwise the coarser run's sample times within the overlap of both runs, the "
    "finer run linearly interpolated onto them"
)


@dataclass
class ChannelData:
    """One unit channel of a run: times (N,) s and per field an (N,) or (N, k) array."""

    topic: str
    t: np.ndarray
    fields: dict[str, np.ndarray]
    names: dict[str, list[str]]  # field -> FMI variable names of its columns
    units: dict[str, str]  # field -> physical unit ('' if unknown)

    @property
    def instance(self) -> str:
        return self.topic.lstrip("/")

    def column(self, field_name: str, k: int) -> np.ndarray:
        values = self.fields[field_name]
        return values if values.ndim == 1 else values[:, k]

    def find(self, fmi_base: str) -> str | None:
        """Field holding FMI array/scalar ``fmi_base`` (e.g. 'i_q'), None if absent."""
        for name, members in self.names.items():
            if members and _base(members[0]) == fmi_base:
                return name
        return None


@dataclass
class RunData:
    path: Path
    name: str  # scenario name (from the metadata), else the file stem
    channels: dict[str, ChannelData]
    metadata: dict[str, dict[str, str]]

    def channel_with(self, *fmi_bases: str) -> ChannelData | None:
        """The first channel that has all these FMI arrays (e.g. 'i_q', 'v_q')."""
        for channel in self.channels.values():
            if all(channel.find(b) is not None for b in fmi_bases):
                return channel
        return None


def _base(fmi_name: str) -> str:
    return re.sub(r"\[\d+\]$", "", fmi_name)


def read_run(path: str | Path) -> RunData:
    """Every per-unit channel of a recording (raises McapReadError naming the file)."""
    path = Path(path)
    channels_info, metadata, _, _ = read_summary(path)
    channels = {}
    for info in sorted(channels_info, key=lambda c: c.topic):
        if "fields" not in info.metadata:
            continue  # a viewer channel (/tf, /joint_states, /robot_description)
        try:
            names = json.loads(info.metadata["fields"])
            units = json.loads(info.metadata.get("units", "{}"))
        except json.JSONDecodeError as exc:
            raise McapReadError(
                f"{path}: {info.topic}: unreadable channel metadata: {exc}"
            ) from None
        t, fields = read_unit_channel(path, info.topic)
        channels[info.topic] = ChannelData(
            info.topic, t, fields, names, {f: units.get(f, "") for f in names}
        )
    name = metadata.get("scenario", {}).get("name") or path.stem
    return RunData(path, name, channels, metadata)


# ---- matching ----------------------------------------------------------------------------------


def signal_names(run: RunData) -> dict[str, tuple[str, str, int]]:
    """``instance.fmi_name`` -> (topic, field, column) of every numeric signal of a run
    (String outputs are not compared)."""
    out = {}
    for topic, channel in run.channels.items():
        for name, members in channel.names.items():
            if channel.fields[name].dtype.kind not in "fiub":
                continue
            for k, fmi in enumerate(members):
                out[f"{channel.instance}.{fmi}"] = (topic, name, k)
    return out


def matches(signal: str, patterns: list[str]) -> bool:
    """Whether a signal is selected: no patterns selects all; a pattern selects a signal it
    names exactly, an array by its base name (``controller.err``), or by a shell-style glob
    (``controller.*``, ``drives.i_?[1]`` with ``[`` taken literally)."""
    if not patterns:
        return True
    for pattern in patterns:
        if signal == pattern or _base(signal) == pattern:
            return True
        glob = pattern.replace("[", "[[]")
        if fnmatch.fnmatchcase(signal, glob) or fnmatch.fnmatchcase(_base(signal), glob):
            return True
    return False


# ---- the common grid and the differences ---------------------------------------------------------


def common_grid(t_a: np.ndarray, t_b: np.ndarray) -> tuple[np.ndarray, str] | None:
    """(grid times (M,) s, which run's times they are: 'both', 'a' or 'b'), or None when the
    two time spans do not overlap."""
    if len(t_a) == 0 or len(t_b) == 0:
        return None
    if len(t_a) == len(t_b) and np.array_equal(t_a, t_b):
        return t_a, "both"
    lo, hi = max(t_a[0], t_b[0]), min(t_a[-1], t_b[-1])
    if lo > hi:
        return None
    in_a = t_a[(t_a >= lo) & (t_a <= hi)]
    in_b = t_b[(t_b >= lo) & (t_b <= hi)]
    return (in_a, "a") if len(in_a) <= len(in_b) else (in_b, "b")


def on_grid(t: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Values (N,) at their times t (N,) on grid (M,): exact where t already holds the grid
    points, else linear interpolation."""
    index = np.searchsorted(t, grid)
    index = np.minimum(index, len(t) - 1)
    if np.array_equal(t[index], grid):
        return values[index]
    return np.interp(grid, t, values)


@dataclass
class SignalDiff:
    name: str
    unit: str
    grid: str  # 'both', 'a' or 'b': whose sample times
    t: np.ndarray = field(repr=False)
    a: np.ndarray = field(repr=False)
    b: np.ndarray = field(repr=False)

    @property
    def diff(self) -> np.ndarray:
        return self.b - self.a

    @property
    def max_abs(self) -> float:
        return float(np.max(np.abs(self.diff))) if len(self.t) else 0.0

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.diff**2))) if len(self.t) else 0.0

    @property
    def t_max(self) -> float:
        return float(self.t[np.argmax(np.abs(self.diff))]) if len(self.t) else 0.0

    def as_dict(self) -> dict:
        return {
            "signal": self.name,
            "unit": self.unit,
            "max_abs_diff": self.max_abs,
            "rms_diff": self.rms,
            "t_max_diff_s": self.t_max,
            "max_abs_a": float(np.max(np.abs(self.a))) if len(self.a) else 0.0,
            "max_abs_b": float(np.max(np.abs(self.b))) if len(self.b) else 0.0,
            "samples": int(len(self.t)),
            "grid": self.grid,
            "t_start_s": float(self.t[0]) if len(self.t) else None,
            "t_end_s": float(self.t[-1]) if len(self.t) else None,
        }


@dataclass
class Comparison:
    a: RunData
    b: RunData
    patterns: list[str]
    diffs: list[SignalDiff]
    only_a: list[str]
    only_b: list[str]
    no_overlap: list[str]

    def as_dict(self) -> dict:
        return {
            "a": {"file": str(self.a.path), "scenario": self.a.name},
            "b": {"file": str(self.b.path), "scenario": self.b.name},
            "signals_pattern": self.patterns,
            "difference": "B - A",
            "time_grid": GRID_METHOD,
            "signals": [d.as_dict() for d in self.diffs],
            "only_in_a": self.only_a,
            "only_in_b": self.only_b,
            "no_time_overlap": self.no_overlap,
        }

    def write_json(self, path: str | Path) -> None:
        write_text(path, json.dumps(self.as_dict(), indent=2) + "\n")


def compare_runs(a: RunData, b: RunData, patterns: list[str] = ()) -> Comparison:
    """Differences B - A of every selected signal present in both runs (see module doc)."""
    patterns = list(patterns)
    names_a = {k: v for k, v in signal_names(a).items() if matches(k, patterns)}
    names_b = {k: v for k, v in signal_names(b).items() if matches(k, patterns)}
    diffs, no_overlap = [], []
    grids: dict[tuple[str, str], tuple | None] = {}
    for name, (topic, fname, k) in names_a.items():
        if name not in names_b:
            continue
        topic_b, fname_b, k_b = names_b[name]
        ch_a, ch_b = a.channels[topic], b.channels[topic_b]
        key = (topic, topic_b)
        if key not in grids:
            grids[key] = common_grid(ch_a.t, ch_b.t)
        grid = grids[key]
        if grid is None:
            no_overlap.append(name)
            continue
        t, which = grid
        diffs.append(
            SignalDiff(
                name,
                ch_a.units.get(fname, "") or ch_b.units.get(fname_b, ""),
                which,
                t,
                on_grid(ch_a.t, ch_a.column(fname, k), t),
                on_grid(ch_b.t, ch_b.column(fname_b, k_b), t),
            )
        )
    only_a = [n for n in names_a if n not in names_b]
    only_b = [n for n in names_b if n not in names_a]
    return Comparison(a, b, patterns, diffs, only_a, only_b, no_overlap)
