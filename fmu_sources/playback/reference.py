"""The playback unit in Python: the readable reference of playback.c, on the same table
(fmu_sources/playback TABLE); python_unit_spec() packages it for the tests.

:func:`read_table` makes playback.c's checks in the same order with the same messages: a
regular file of at most MAX_BYTES bytes, read as bytes (latin-1: one byte is one character,
as in C) by Python's csv module (whose field limit is MAX_FIELD), the header's names stripped
of ASCII spaces, at most MAX_ROWS data rows whose seven fields are decimal numbers
(:data:`NUMBER`; Python's float() would also take ``1_000``, which C's strtod does not),
finite, with the times strictly increasing.
"""

from __future__ import annotations

import csv
import math
import os
import re
import stat

import numpy as np

from fmu_sources.playback import DEFAULT_TABLE, MAX_BYTES, MAX_FIELD, MAX_ROWS, N, TABLE
from fmu_sources.slave import FmuError, Slave

SPACES = " \t\n\r\x0b\x0c"  # C's isspace
_S = "[ \t\n\r\x0b\x0c]*"
#: a decimal number: an optional sign, digits with an optional point, an optional exponent
NUMBER = re.compile(_S + r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?" + _S)
#: what float() reads as a non-finite number
NON_FINITE = re.compile(_S + r"[+-]?(?:inf|infinity|nan)" + _S, re.IGNORECASE)


def _open(path: str, where: str):
    """The file, opened without blocking (a FIFO does not hang the open), as bytes-as-text."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        raise FmuError(f"{where}: {exc.strerror}") from None
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_BYTES:
        os.close(fd)
        raise FmuError(
            f"{where}: not a regular file"
            if not stat.S_ISREG(info.st_mode)
            else f"{where}: larger than {MAX_BYTES} bytes"
        )
    return os.fdopen(fd, newline="", encoding="latin-1")


def _row(record: list[str], columns: list[int], names: list[str], where: str) -> list[float]:
    """The seven numbers of a data row, checked in the names' order: each field there and a
    number, then each finite."""
    for name, column in zip(names, columns):
        if column >= len(record):
            raise FmuError(f"{where}: no {name} (the row has {len(record)} fields)")
        if not (NUMBER.fullmatch(record[column]) or NON_FINITE.fullmatch(record[column])):
            raise FmuError(f"{where}: {name} is not a number")
    values = [float(record[column]) for column in columns]
    for name, value in zip(names, values):
        if not math.isfinite(value):
            raise FmuError(f"{where}: {name} is not finite")
    return values


def read_table(path: str, signal: str) -> tuple[np.ndarray, np.ndarray]:
    """(t (T,), values (T, 6)) of a playback table; FmuError naming the file and line."""
    where = f"playback: {path}"
    names = ["time"] + [f"{signal}[{k}]" for k in range(1, N + 1)]
    columns, rows, bad_time = None, [], 0
    with _open(path, where) as handle:
        reader = csv.reader(handle)
        try:
            for record in reader:
                line = reader.line_num
                if columns is None:
                    header = [name.strip(SPACES) for name in record]
                    missing = [n for n in names if n not in header]
                    if missing:
                        raise FmuError(f"{where}:{line}: missing column(s) {', '.join(missing)}")
                    columns = [header.index(n) for n in names]
                    continue
                if len(rows) == MAX_ROWS:
                    raise FmuError(f"{where}: more than {MAX_ROWS} data rows")
                values = _row(record, columns, names, f"{where}:{line}")
                if rows and not values[0] > rows[-1][0] and not bad_time:
                    bad_time = line
                rows.append(values)
        except csv.Error as exc:  # the field limit
            text = (
                f"a field longer than {MAX_FIELD} characters"
                if "field limit" in str(exc)
                else str(exc)
            )
            raise FmuError(f"{where}:{reader.line_num}: {text}") from None
        except OSError as exc:
            raise FmuError(f"{where}: {exc.strerror}") from None
    if columns is None:
        raise FmuError(f"{where}: empty file")
    if not rows:
        raise FmuError(f"{where}: no data rows")
    if bad_time:
        raise FmuError(f"{where}:{bad_time}: time does not increase")
    data = np.array(rows, dtype=float)
    return data[:, 0], data[:, 1:]


class PlaybackSlave(Slave):
    table = TABLE

    def exit_initialization_mode(self, t: float) -> None:
        self.interpolation = self.choice("interpolation")
        path = self.param("file") or str(self.resources / DEFAULT_TABLE)
        self.t, self.values = read_table(path, self.param("signal"))
        self._publish(t)

    def value_at(self, t: float) -> np.ndarray:
        if t < self.t[0] - 1e-12 or t > self.t[-1] + 1e-12:
            raise FmuError(
                f"{self.instance_name}: t = {t:.9g} s is outside the table's "
                f"{self.t[0]:.9g} .. {self.t[-1]:.9g} s"
            )
        if self.interpolation == "linear":
            return np.array([np.interp(t, self.t, self.values[:, j]) for j in range(N)])
        k = int(np.searchsorted(self.t, t + 1e-12, side="right")) - 1
        return self.values[max(k, 0)]

    def _publish(self, t: float) -> None:
        self.view("tau_m_ref")[:] = self.value_at(t)

    def do_step(self, t: float, h: float) -> None:
        self._publish(t + h)
