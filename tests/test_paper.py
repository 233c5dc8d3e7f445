"""`cosim paper` end to end (shortened horizons): the Section 2-3 claims hold on its path."""

import json

import pytest

from cosim.app.cli import main
from cosim.app.paper import Settings, reproduce
from cosim.robot import load_robot


@pytest.fixture(scope="module")
def results():
    return reproduce(load_robot(), Settings.quick())


def test_circle_closed_form_exact_and_iterative_converges(results):
    rows = results.circle["rows"]
    closed = rows[0]
    assert closed["flange_error_m"] <= 1e-9
    tight = next(r for r in rows if r["tol"] == 1e-10)
    assert tight["converged"] == results.circle["samples"]
    assert tight["flange_error_m"] <= 1e-9
    # a tight iterative solve follows the closed-form path: no velocity spikes
    assert tight["max_qd_jump"] < 1e-5
    loose = next(r for r in rows if r["tol"] == 1e-4)
    assert loose["max_qd_jump"] > 1e3 * tight["max_qd_jump"]  # exit conditions make spikes


def test_forward_dynamics_models_agree(results):
    for row in results.forward["armature"]["rows"]:
        assert row["max_diff_rad"] <= 1e-9
    for row in results.forward["ideal"]["rows"]:
        assert row["max_diff_first_s_rad"] <= 1e-9


def test_inverse_dynamics_control_tracks(results):
    for row in results.inverse["rows"]:
        assert row["max_error_rad"] <= 1e-10


def test_timing_table_covers_tables_2_to_4(results):
    tables = {r["table"] for r in results.timings["rows"]}
    assert tables == {"Table 2", "Table 3", "Table 4"}
    assert all(
        r["ours_s"] > 0 and r["ratio"] == r["ours_s"] / r["paper_s"]
        for r in results.timings["rows"]
    )


def test_cli_writes_json(tmp_path, capsys, monkeypatch):
    tiny = Settings(
        circle_dt=0.05,
        circle_tolerances=(1e-10,),
        fd_t_end=0.1,
        fd_dt_ideal=1e-3,
        fd_t_end_ideal=0.1,
        id_t_end=0.1,
    )
    monkeypatch.setattr(Settings, "quick", classmethod(lambda cls: tiny))
    out = tmp_path / "paper.json"
    assert main(["paper", "--quick", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert set(data) >= {"circle", "forward", "inverse", "timings", "machine"}
    assert "Section 3.3" in capsys.readouterr().out
