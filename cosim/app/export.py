"""``cosim export RUN.mcap``: the recorded signals as one table per unit (CSV or Parquet).

Every unit channel ``/<instance>`` of a master recording becomes ``<out>/<instance>.csv`` (or
``.parquet``): a column ``time`` [s] (the simulated time of each message, log_time / 1e9) and one
column per recorded output, named as in the FMU (``q[1]``, ..., ``e_dc``). CSV numbers are
written exactly (the shortest text that reads back to the same double). Channels that are not
unit channels (viewer topics such as /tf) are left out.

``signals``: comma-separated patterns; a column is kept when a pattern equals, or matches as a
shell glob (fnmatch), its FMI name, its base name (``q`` for ``q[3]``) or either prefixed with
the unit (``mechanics.q``). ``q[1]`` is taken literally (not as a glob character class).
"""

from __future__ import annotations

import csv
import fnmatch
import json
from pathlib import Path

import numpy as np

from master.mcap_info import McapReadError, read_summary, read_unit_channel
from support.atomic import atomic_path

FORMATS = ("csv", "parquet")
TIME_COLUMN = "time"


def _patterns(signals: str | list[str] | None) -> list[str] | None:
    if signals is None:
        return None
    parts = signals.split(",") if isinstance(signals, str) else list(signals)
    patterns = [p.strip() for p in parts if p.strip()]
    if not patterns:
        raise ValueError(f"expected signal patterns such as 'q,err*,drives.i_q', got {signals!r}")
    return patterns


def _selected(unit: str, name: str, patterns: list[str] | None) -> bool:
    if patterns is None:
        return True
    base = name.split("[", 1)[0]
    candidates = (name, base, f"{unit}.{name}", f"{unit}.{base}")
    return any(
        p in candidates or any(fnmatch.fnmatchcase(c, p) for c in candidates) for p in patterns
    )


def unit_tables(
    mcap: str | Path, signals: str | list[str] | None = None
) -> dict[str, tuple[list[str], np.ndarray]]:
    """unit -> (column names, values (N, 1 + k)): ``time`` [s] then the selected numeric FMI
    outputs in recording order (Integer and Boolean as numbers; String outputs left out). Units with no selected column are left out. Raises McapReadError."""
    patterns = _patterns(signals)
    channels, _, _, _ = read_summary(mcap)
    tables = {}
    for channel in sorted(channels, key=lambda c: c.topic):
        if "fields" not in channel.metadata or channel.encoding != "cdr":
            continue
        unit = channel.topic.lstrip("/")
        fields = json.loads(channel.metadata["fields"])
        t, data = read_unit_channel(mcap, channel.topic)
        names, blocks = [], []
        for fname, members in fields.items():
            if data[fname].dtype.kind not in "fiub":
                continue  # a String output: the tables are numeric
            block = np.asarray(data[fname], dtype=float).reshape(len(t), len(members))
            for k, member in enumerate(members):
                if _selected(unit, member, patterns):
                    names.append(member)
                    blocks.append(block[:, k])
        if names:
            tables[unit] = ([TIME_COLUMN, *names], np.column_stack([t, *blocks]))
    return tables


def _write_csv(path: Path, columns: list[str], values: np.ndarray) -> None:
    with atomic_path(path) as partial, partial.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        writer.writerows([repr(x) for x in row] for row in values.tolist())


def _write_parquet(
    path: Path, columns: list[str], values: np.ndarray, unit: str, source: Path
) -> None:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ValueError(
            "Parquet export needs pyarrow (pip install pyarrow); or use --format csv"
        ) from None
    table = pa.table({c: pa.array(values[:, i], pa.float64()) for i, c in enumerate(columns)})
    table = table.replace_schema_metadata({"unit": unit, "source": str(source), "time_unit": "s"})
    with atomic_path(path) as partial:
        pq.write_table(table, partial)


def export_mcap(
    mcap: str | Path,
    fmt: str = "csv",
    signals: str | list[str] | None = None,
    out_dir: str | Path | None = None,
) -> list[Path]:
    """Write one table per unit; returns the files. ``out_dir`` defaults to the MCAP's folder /
    its stem (runs/x.mcap -> runs/x/). Raises ValueError (McapReadError) for bad input."""
    if fmt not in FORMATS:
        raise ValueError(f"expected a format in {FORMATS}, got {fmt!r}")
    mcap = Path(mcap)
    tables = unit_tables(mcap, signals)
    if not tables:
        raise ValueError(
            f"{mcap}: no recorded signal matches {signals!r}"
            if signals
            else f"{mcap}: no unit channels"
        )
    out = Path(out_dir) if out_dir else mcap.with_suffix("")
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for unit, (columns, values) in tables.items():
        path = out / f"{unit}.{fmt}"
        if fmt == "csv":
            _write_csv(path, columns, values)
        else:
            _write_parquet(path, columns, values, unit, mcap)
        written.append(path)
    return written


__all__ = ["export_mcap", "unit_tables", "McapReadError", "FORMATS", "TIME_COLUMN"]
