"""A sweep's result and table: results.csv (and results.parquet) with a row per variant,
sweep.json, and reading them back."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

from cosim.app.sweep_plan import PlannedVariant
from cosim.app.sweep_schema import METRIC_GROUPS, RUN_COLUMNS, Sweep, TEXT_COLUMNS
from support.atomic import atomic_path, write_text


@dataclass
class SweepResult:
    out_dir: Path
    rows: list[dict]  # one per variant, in the sweep's order (see ``columns``)
    columns: list[str]
    parameters: list[str]
    metrics: list[str]
    ran: int  # variants run now
    skipped: int  # variants whose record was reused
    wall_s: float
    table_csv: Path
    table_parquet: Path | None

    def count(self, status: str) -> int:
        return sum(row["status"] == status for row in self.rows)


def _metric_order(name: str) -> tuple:
    base, _, index = name.partition("[")
    group = METRIC_GROUPS.index(base) if base in METRIC_GROUPS else len(METRIC_GROUPS)
    return group, base, int(index.rstrip("]") or 0)


def _write_results(
    sweep: Sweep,
    out_dir: Path,
    planned: list[PlannedVariant],
    records: dict[str, dict],
    ran: int,
    wall_s: float,
    missing: str = "not run",
) -> SweepResult:
    parameters = list(sweep.model.axes)
    metric_names = sorted(
        {m for r in records.values() for m in r.get("metrics", {})}, key=_metric_order
    )
    columns = [
        "variant",
        "key",
        "status",
        "reason",
        *parameters,
        *RUN_COLUMNS,
        *metric_names,
        "reused",
        "worker",
        "task_s",
        "mcap",
        "overrides",
    ]
    rows = []
    for item in planned:
        record = records.get(item.key, {"status": "error", "reason": missing})
        row = {
            "variant": item.variant.index,
            "key": item.short,
            "status": record["status"],
            "reason": record.get("reason", ""),
            **item.variant.params,
        }
        row.update({c: record.get(c) for c in (*RUN_COLUMNS, "worker", "task_s", "mcap")})
        row.update({m: record.get("metrics", {}).get(m) for m in metric_names})
        row["reused"] = bool(record.get("reused"))
        row["overrides"] = item.variant.overrides
        rows.append(row)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / "results.csv"
    _write_csv(csv_path, columns, rows)
    parquet_path = _write_parquet(out_dir / "results.parquet", columns, rows)
    index = {
        "name": sweep.model.name,
        "sweep_file": str(sweep.path),
        "scenario": str(sweep.scenario_path),
        "combine": sweep.model.combine,
        "variants": len(planned),
        "parameters": parameters,
        "relative_axes": [n for n, a in sweep.model.axes.items() if a.relative is not None],
        "metrics": [*metric_names, *RUN_COLUMNS],
        "columns": columns,
    }
    write_text(out_dir / "sweep.json", json.dumps(index, indent=1))
    return SweepResult(
        out_dir,
        rows,
        columns,
        parameters,
        metric_names,
        ran,
        sum(bool(r.get("reused")) for r in records.values()),
        wall_s,
        csv_path,
        parquet_path,
    )


def cell(value) -> str:
    """A table cell as text: numbers exactly (repr), strings as they are, lists as JSON."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, str):
        return value
    return json.dumps(value)


def _write_csv(path: Path, columns: list[str], rows: list[dict]) -> None:
    with atomic_path(path) as partial, partial.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        writer.writerows([cell(row.get(c)) for c in columns] for row in rows)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _write_parquet(path: Path, columns: list[str], rows: list[dict]) -> Path | None:
    """results.parquet: numeric columns as float64 (variant as int64), others as text."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    arrays = {}
    for column in columns:
        values = [row.get(column) for row in rows]
        present = [v for v in values if v is not None]
        if column == "variant":
            arrays[column] = pa.array(values, pa.int64())
        elif present and all(_is_number(v) for v in present):
            arrays[column] = pa.array(
                [None if v is None else float(v) for v in values], pa.float64()
            )
        else:
            arrays[column] = pa.array([None if v is None else cell(v) for v in values], pa.string())
    with atomic_path(path) as partial:
        pq.write_table(pa.table(arrays), partial)
    return path


def read_results(sweep_dir: str | Path) -> tuple[dict, list[dict]]:
    """(sweep.json index, rows of results.csv with numbers as floats) of a sweep folder."""
    sweep_dir = Path(sweep_dir)
    try:
        index = json.loads((sweep_dir / "sweep.json").read_text())
        with (sweep_dir / "results.csv").open(newline="") as handle:
            raw = list(csv.DictReader(handle))
    except (OSError, ValueError) as exc:
        raise ValueError(
            f"{sweep_dir}: expected a sweep folder (sweep.json, results.csv): {exc}"
        ) from None
    rows = []
    for row in raw:
        parsed = {}
        for key, text in row.items():
            if key in TEXT_COLUMNS:
                parsed[key] = text
                continue
            try:
                parsed[key] = float(text) if text != "" else None
            except ValueError:
                parsed[key] = text
        rows.append(parsed)
    return index, rows
