"""The playback unit: recorded signals played back as outputs, for driving the twin by
measured commands (docs/calibration.md, Playback).

It reads a CSV table named by the parameter ``file`` - a ``time`` column (s, strictly
increasing) and the six columns ``<signal>[1]`` .. ``<signal>[6]`` (``signal`` a parameter,
default ``tau_m_ref``), as ``cosim export RUN.mcap --format csv`` writes a unit's table - and
outputs them as ``tau_m_ref[1..6]`` (the controller's command, so it takes the
controller's place in a scenario) at every communication point: held from the last sample at or
before the time (``interpolation = hold``) or linearly interpolated between samples
(``linear``). A step that ends past the table's last time is an error naming both times.
With ``file`` empty it plays the packaged table: the controller's ``tau_m_ref`` of a
``paper_ctc_twin`` run (``cosim export runs/paper_ctc_twin.mcap --format csv --signals
controller.tau_m_ref``), which the ``twin_replay`` scenario uses.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from fmu_sources.build import UnitSpec
from fmu_sources.slave import FmuError, Slave
from fmu_sources.variables import Capabilities, Table, Var, vector

N = 6
INTERPOLATIONS = ("hold", "linear")
DEFAULT_TABLE = "table.csv"  # in resources/: the paper_ctc_twin run's controller.tau_m_ref
DEFAULT_TABLE_SOURCE = Path(__file__).resolve().parent / \
    "paper_ctc_twin_tau_m_ref.csv"


def _variables() -> list[Var]:
    return [
        Var("file", "parameter", "fixed", type="String", start="",
            description="CSV table: a time column (s) and the columns <signal>[1..6]; empty: "
                        "the packaged one (the Figure 16 run's tau_m_ref)"),
        Var("signal", "parameter", "fixed", type="String", start="tau_m_ref",
            description="base name of the six columns played back"),
        Var("interpolation", "parameter", "fixed", type="String", start="hold",
            description="hold (last sample at or before t) or linear"),
        *vector("tau_m_ref", N, "output", unit="N.m",
                description="the played-back motor torque command at t (the controller's "
                            "output of the same name)"),
    ]


TABLE = Table(tuple(_variables()))


def read_table(path: str, signal: str) -> tuple[np.ndarray, np.ndarray]:
    """(t (T,), values (T, 6)) of a playback table; FmuError naming the file and row."""
    try:
        with open(path, newline="") as handle:
            rows = list(csv.reader(handle))
    except OSError as exc:
        raise FmuError(f"playback: file {path!r}: {exc.strerror}") from None
    if not rows:
        raise FmuError(f"playback: {path}: empty file")
    header = [h.strip() for h in rows[0]]
    names = ["time"] + [f"{signal}[{k}]" for k in range(1, N + 1)]
    missing = [n for n in names if n not in header]
    if missing:
        raise FmuError(f"playback: {path}: missing column(s) {', '.join(missing)}")
    columns = [header.index(n) for n in names]
    data = np.empty((len(rows) - 1, N + 1))
    for k, row in enumerate(rows[1:]):
        try:
            data[k] = [float(row[c]) for c in columns]
        except (ValueError, IndexError):
            raise FmuError(f"playback: {path}: row {k + 1}: not {N + 1} numbers") from None
        if not np.all(np.isfinite(data[k])):
            raise FmuError(f"playback: {path}: row {k + 1}: value is not finite")
    if len(data) < 1:
        raise FmuError(f"playback: {path}: no data rows")
    bad = np.flatnonzero(np.diff(data[:, 0]) <= 0)
    if bad.size:
        raise FmuError(f"playback: {path}: row {bad[0] + 2}: time does not increase")
    return data[:, 0], data[:, 1:]


class PlaybackSlave(Slave):
    table = TABLE

    def exit_initialization_mode(self, t: float) -> None:
        name = self.instance_name
        self.interpolation = self.param("interpolation")
        if self.interpolation not in INTERPOLATIONS:
            raise FmuError(f"{name}: unknown interpolation {self.interpolation!r}; expected "
                           f"one of {', '.join(INTERPOLATIONS)}")
        path = self.param("file") or str(self.resources / DEFAULT_TABLE)
        self.t, self.values = read_table(path, self.param("signal"))
        self._publish(t)

    def value_at(self, t: float) -> np.ndarray:
        if t < self.t[0] - 1e-12 or t > self.t[-1] + 1e-12:
            raise FmuError(f"{self.instance_name}: t = {t:.9g} s is outside the table's "
                           f"{self.t[0]:.9g} .. {self.t[-1]:.9g} s")
        if self.interpolation == "linear":
            return np.array([np.interp(t, self.t, self.values[:, j]) for j in range(N)])
        k = int(np.searchsorted(self.t, t + 1e-12, side="right")) - 1
        return self.values[max(k, 0)]

    def _publish(self, t: float) -> None:
        self.view("tau_m_ref")[:] = self.value_at(t)

    def do_step(self, t: float, h: float) -> None:
        self._publish(t + h)


def unit_spec() -> UnitSpec:
    return UnitSpec(name="playback", table=TABLE, slave="fmu_sources.playback:PlaybackSlave",
                    description="recorded signals played back from a CSV table, held or "
                                "linearly interpolated",
                    default_step=1e-3, capabilities=Capabilities(can_handle_variable_step=True),
                    resource_files={DEFAULT_TABLE: DEFAULT_TABLE_SOURCE})
