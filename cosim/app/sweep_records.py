"""A sweep's records: each variant's MCAP and JSON record under DIR/runs, and what a task
is handed of a variant."""

from __future__ import annotations

import json
from pathlib import Path

from cosim.app.sweep_plan import PlannedVariant
from cosim.app.sweep_schema import Sweep
from support.atomic import atomic_path, write_text


def _records_dir(out_dir: Path) -> Path:
    return out_dir / "runs"


def _load_record(out_dir: Path, item: PlannedVariant) -> dict | None:
    path = _records_dir(out_dir) / f"{item.short}.json"
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if record.get("key") != item.key:
        return None
    if record.get("mcap") and not (out_dir / record["mcap"]).is_file():
        return None
    return record


def _store(out_dir: Path, short: str, record: dict) -> dict:
    """Write the MCAP and the record of variant ``short`` (atomically); returns the record
    without the bytes."""
    folder = _records_dir(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    data = record.pop("mcap_bytes", b"")
    if data:
        mcap = folder / f"{short}.mcap"
        with atomic_path(mcap) as partial:
            partial.write_bytes(data)
        record["mcap"] = str(mcap.relative_to(out_dir))
    if record["status"] in ("ok", "failed"):  # "error" is not a result: retried next time
        write_text(folder / f"{short}.json", json.dumps(record, indent=1))
    return record


def _job(item: PlannedVariant, sweep: Sweep, out_dir: Path | None, reuse: bool = True) -> dict:
    """What a task needs of a variant; ``out_dir``: the sweep folder when the task runs on
    this machine (it stores its results there itself), else None (it returns them);
    ``reuse``: run in the process's loaded units (:func:`unit_pool`)."""
    return {
        "key": item.key,
        "overrides": item.variant.overrides,
        "reuse_units": reuse,
        "scenario_file": sweep.scenario_path.name,
        "scenario_label": str(sweep.scenario_path),
        "out_dir": str(out_dir.resolve()) if out_dir is not None else None,
    }
