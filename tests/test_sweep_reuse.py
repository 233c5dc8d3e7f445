"""Variants run in kept units (master.pool: fmi2Reset instead of loading and instantiating the
FMUs again) give exactly the results of fresh runs: every MCAP message byte for byte, and the
sweep's metrics. Covers the Python units (mechanics, controller: their slave made anew) and the
C units (drives, drivetrain: their state block reset to the start values), and a parameter set
by one run and not by the next (the reset restores the start value)."""

from __future__ import annotations

from pathlib import Path

import pytest

from cosim.app.locations import SCENARIO_DIR
from cosim.app.sweep import run_sweep, unit_pool, variant_metrics
from master.pool import UnitPool
from master.run import run_scenario
from master.scenario import ScenarioError

STOP = 0.02
UNITS = ("mechanics", "drivetrain", "controller", "drives")
SCENARIO = SCENARIO_DIR / "paper_ctc_twin.yaml"


def _messages(mcap: Path) -> list[tuple[str, int, bytes]]:
    from mcap.reader import make_reader

    with mcap.open("rb") as handle:
        return [
            (channel.topic, message.log_time, message.data)
            for _, channel, message in make_reader(handle).iter_messages()
        ]


def _fresh(tmp_path: Path, fmu_dir: Path, overrides: list[str], tag: str) -> Path:
    out = tmp_path / f"fresh_{tag}.mcap"
    run_scenario(
        SCENARIO, out, [f"stop_time={STOP}", *overrides], fmu_search=[fmu_dir], progress=False
    )
    return out


def test_runs_in_kept_units_equal_fresh_runs(fmu_dir, tmp_path):
    pool = UnitPool()
    runs = [
        ["controller.kp=50.0", "mechanics.payload_mass=5.0"],
        ["controller.kp=200.0"],  # payload_mass back to its start value by the reset
        ["controller.kp=50.0", "mechanics.payload_mass=5.0"],
    ]
    units_seen = []
    for i, overrides in enumerate(runs):
        out = tmp_path / f"pooled_{i}.mcap"
        run_scenario(
            SCENARIO,
            out,
            [f"stop_time={STOP}", *overrides],
            fmu_search=[fmu_dir],
            progress=False,
            pool=pool,
        )
        assert len(pool) == len(UNITS)  # given back after the run
        units_seen.append({id(u) for units in pool._idle.values() for u in units})
        fresh = _fresh(tmp_path, fmu_dir, overrides, str(i))
        assert _messages(out) == _messages(fresh), overrides
        assert variant_metrics(out) == variant_metrics(fresh)
    assert units_seen[0] == units_seen[1] == units_seen[2]  # the same instances every time
    pool.clear()
    assert len(pool) == 0


def test_a_serial_sweep_reuses_its_units_and_gives_the_fresh_results(fmu_dir, tmp_path):
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(
        f"name: reuse\nscenario: {SCENARIO}\nstop_time: {STOP}\n"
        "axes:\n  controller.kp: [50.0, 120.0, 200.0]\n"
    )
    reused = run_sweep(
        sweep, tmp_path / "reused", serial=True, fmu_search=[fmu_dir], progress=False
    )
    assert reused.count("ok") == 3 and len(unit_pool()) >= len(UNITS)
    for i, row in enumerate(reused.rows):
        fresh = _fresh(tmp_path, fmu_dir, row["overrides"], f"sweep{i}")
        assert _messages(reused.out_dir / row["mcap"]) == _messages(fresh)
        assert {m: row[m] for m in reused.metrics} == variant_metrics(fresh)
    unit_pool().clear()


def test_a_failed_run_does_not_keep_its_units(fmu_dir, tmp_path):
    pool = UnitPool()
    with pytest.raises(ScenarioError, match="cannot read robot file"):
        run_scenario(
            SCENARIO,
            tmp_path / "bad.mcap",
            [f"stop_time={STOP}", "controller.robot_file=/no/such/robot.yaml"],
            fmu_search=[fmu_dir],
            progress=False,
            pool=pool,
        )
    assert len(pool) == 0
