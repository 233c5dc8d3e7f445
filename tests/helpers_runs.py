"""A shipped scenario recorded as `cosim run` records it, for the tests that read a twin run
(its FMUs rebuilt first where a source is newer, found where `cosim run` finds them)."""

from __future__ import annotations

from pathlib import Path

from cosim.app.locations import SCENARIO_DIR, build_stale_fmus, fmu_search
from master.run import run_scenario


def record_scenario(name: str, out: Path, stop_time: float | None = None) -> Path:
    """``out``: scenarios/<name>.yaml run to ``stop_time`` (None: the scenario's own)."""
    build_stale_fmus()
    run_scenario(
        SCENARIO_DIR / f"{name}.yaml",
        out,
        stop_time=stop_time,
        fmu_search=fmu_search(),
        progress=False,
    )
    return out
