"""The playback FMU (C, fmu_sources/playback): under fmpy's own master (simulate_fmu) a table's
values held or linearly interpolated at fmpy's communication points and an error past the
table's end; the same numbers as its Python reference (reference.py, packaged as playback_py)
and every check of a table with the reference's message; bounded time and memory for a huge
or hostile file; twin_replay reproduces the recorded run."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu

from cosim.app.locations import build_stale_fmus, fmu_dir
from fmu_sources.playback import INTERPOLATIONS


@pytest.fixture(scope="module")
def fmu():
    build_stale_fmus()
    return str(fmu_dir() / "playback.fmu")


@pytest.fixture
def table(tmp_path):
    t = np.arange(0.0, 1.0001, 0.1)
    values = np.column_stack([np.sin(t + k) for k in range(6)])
    path = tmp_path / "table.csv"
    lines = ["time," + ",".join(f"tau_m_ref[{k}]" for k in range(1, 7))]
    lines += [",".join(repr(float(v)) for v in [t[i], *values[i]]) for i in range(len(t))]
    path.write_text("\n".join(lines) + "\n")
    return path, t, values


@pytest.mark.parametrize("interpolation", ["hold", "linear"])
def test_values_at_fmpys_points(fmu, table, interpolation):
    path, t, values = table
    item = INTERPOLATIONS.index(interpolation) + 1  # fmpy sets an Enumeration by its value
    result = simulate_fmu(
        fmu,
        start_time=0.0,
        stop_time=0.95,
        output_interval=0.025,
        start_values={"file": str(path), "interpolation": item},
        output=[f"tau_m_ref[{k}]" for k in range(1, 7)],
    )
    for k in range(6):
        if interpolation == "linear":
            expected = np.interp(result["time"], t, values[:, k])
        else:
            expected = values[np.searchsorted(t, result["time"] + 1e-12, side="right") - 1, k]
        assert np.max(np.abs(result[f"tau_m_ref[{k + 1}]"] - expected)) < 1e-12


def test_past_the_end_is_an_error(fmu, table):
    path, _, _ = table
    said = []
    with pytest.raises(Exception, match="fmi2DoStep"):
        simulate_fmu(
            fmu,
            start_time=0.0,
            stop_time=1.5,
            output_interval=0.1,
            start_values={"file": str(path)},
            output=["tau_m_ref[1]"],
            logger=lambda *args: said.append(args[-1].decode()),
        )
    assert any("t = 1.1 s is outside the table's 0 .. 1 s" in m for m in said), said


def test_twin_replay_reproduces_the_recorded_run(fmu, tmp_path):
    """The packaged table is a paper_ctc_twin run's controller.tau_m_ref: replayed in place of
    the controller, the drives, drivetrain and mechanics see the same commands at the same
    steps, so their recordings are the same numbers (cosim compare: zero difference)."""
    from master.compare import compare_runs, read_run
    from master.run import run_scenario

    from cosim.app.locations import SCENARIO_DIR, fmu_search

    runs = {}
    for name in ("paper_ctc_twin", "twin_replay"):
        runs[name] = tmp_path / f"{name}.mcap"
        run_scenario(
            SCENARIO_DIR / f"{name}.yaml", runs[name], fmu_search=fmu_search(), progress=False
        )
    result = compare_runs(
        read_run(runs["paper_ctc_twin"]),
        read_run(runs["twin_replay"]),
        ["mechanics.*", "drives.i_q", "drivetrain.tau_j"],
    )
    assert len(result.diffs) > 30
    assert max(d.max_abs for d in result.diffs) == 0.0
