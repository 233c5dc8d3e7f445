"""Sweeps on Dask: the same metrics as the variants run one after another without Dask (bit for
bit), failing variants recorded with their reason while the others complete, a second run that
does no work, the sweep file's file:line errors, and the axes' expansion (ranges, seeded draws
from the stated distributions, base values from the FMU)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cosim.app.sweep import (
    SweepError,
    SweepInterrupted,
    dask_client,
    expand,
    load_sweep,
    read_results,
    run_sweep,
    variant_key,
    variant_metrics,
)
from cosim.app.sweep_plots import plot_sweep
from master.mcap_info import read_summary, read_unit_channel
from master.run import run_scenario
from master.scenario import load_scenario
from cosim.app.locations import SCENARIO_DIR, SWEEP_DIR

ROOT = Path(__file__).resolve().parents[1]
STOP = 0.05


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """The Figure 16 scenario with the ideal drives in place of the modelled C drives."""
    text = (SCENARIO_DIR / "paper_ctc_twin.yaml").read_text()
    swapped = text.replace("fmu: drives.fmu", "fmu: ideal_drives.fmu").replace(
        "    parameters: {fidelity: averaged}\n", ""
    )
    assert swapped.count("ideal_drives.fmu") == 1 and "fidelity" not in swapped
    path = tmp_path_factory.mktemp("scenario") / "twin_ideal_drives.yaml"
    path.write_text(swapped)
    return path


@pytest.fixture(scope="module")
def client():
    with dask_client(workers=2) as c:
        yield c


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _messages(mcap: Path) -> list[tuple[str, int, bytes]]:
    from mcap.reader import make_reader

    with mcap.open("rb") as handle:
        return [
            (channel.topic, message.log_time, message.data)
            for _, channel, message in make_reader(handle).iter_messages()
        ]


GRID = """\
name: grid
scenario: {scenario}
stop_time: {stop}
axes:
  controller.kp: [50.0, 200.0]
  payload:
    targets: [mechanics.payload_mass]
    values: [0.0, 5.0]
"""


@pytest.fixture(scope="module")
def grid(tmp_path_factory, base, fmu_dir, client):
    folder = tmp_path_factory.mktemp("grid")
    sweep = _write(folder / "grid.yaml", GRID.format(scenario=base, stop=STOP))
    result = run_sweep(sweep, folder / "out", client=client, fmu_search=[fmu_dir], progress=False)
    return sweep, result


def test_dask_sweep_gives_the_serial_runs_metrics_bit_for_bit(grid, base, fmu_dir, tmp_path):
    _, result = grid
    assert [r["status"] for r in result.rows] == ["ok"] * 4, [r["reason"] for r in result.rows]
    assert result.ran == 4 and result.skipped == 0
    assert [(r["controller.kp"], r["payload"]) for r in result.rows] == [
        (50.0, 0.0),
        (50.0, 5.0),
        (200.0, 0.0),
        (200.0, 5.0),
    ]
    assert all(r["worker"].startswith("tcp://") for r in result.rows)  # ran on the workers
    for i, row in enumerate(result.rows):
        mcap = tmp_path / f"serial_{i}.mcap"
        summary = run_scenario(
            base,
            mcap,
            row["overrides"],
            fmu_search=[fmu_dir],
            progress=False,
            summary_signals=("err",),
        )
        # the online extremes of the master (not read back from the MCAP) give the maxima
        for j in range(1, 7):
            assert row[f"err_max[{j}]"] == summary.max_abs["controller"][f"err[{j}]"]
        _, ctrl = read_unit_channel(mcap, "/controller")
        _, drives = read_unit_channel(mcap, "/drives")
        rms = np.sqrt(np.mean(ctrl["err"] ** 2, axis=0))
        assert [row[f"err_rms[{j}]"] for j in range(1, 7)] == rms.tolist()
        assert [row[f"i_q_peak[{j}]"] for j in range(1, 7)] == np.abs(drives["i_q"]).max(
            axis=0
        ).tolist()
        assert [row[f"tau_m_peak[{j}]"] for j in range(1, 7)] == np.abs(drives["tau_m"]).max(
            axis=0
        ).tolist()
        assert row["e_dc"] == drives["e_dc"][-1]
        assert row["simulated_s"] == summary.simulated_s == STOP
        # every message of the sweep's MCAP equals the serial run's, byte for byte
        assert _messages(result.out_dir / row["mcap"]) == _messages(mcap)
        # the workers ran the FMUs shipped to them (their cache), not the client's files
        fmus = read_summary(result.out_dir / row["mcap"])[1]["fmus"]
        for unit, entry in fmus.items():
            entry = json.loads(entry)
            assert "cosim-sweep-cache" in entry["path"] and str(fmu_dir) not in entry["path"]
            assert entry["sha256"] == json.loads(read_summary(mcap)[1]["fmus"][unit])["sha256"]
        assert variant_metrics(mcap) == {m: row[m] for m in result.metrics}


def test_serial_engine_gives_the_dask_engines_results(grid, fmu_dir, tmp_path):
    sweep, on_dask = grid
    serial = run_sweep(
        sweep, tmp_path / "serial", serial=True, fmu_search=[fmu_dir], progress=False
    )
    assert serial.ran == 4 and serial.count("ok") == 4
    for a, b in zip(on_dask.rows, serial.rows):
        assert a["key"] == b["key"] and b["worker"] == "local"
        assert all(a[m] == b[m] for m in on_dask.metrics)
        assert _messages(on_dask.out_dir / a["mcap"]) == _messages(serial.out_dir / b["mcap"])


def test_table_reads_back_exactly_and_an_unmodelled_payload_costs_tracking(grid):
    _, result = grid
    index, rows = read_results(result.out_dir)
    assert index["parameters"] == ["controller.kp", "payload"]
    for written, back in zip(result.rows, rows):
        assert all(back[m] == written[m] for m in result.metrics)
        assert back["status"] == "ok" and back["key"] == written["key"]
    import pyarrow.parquet as pq

    table = pq.read_table(result.table_parquet).to_pylist()
    assert [t["err_rms[2]"] for t in table] == [r["err_rms[2]"] for r in result.rows]
    # the controller does not know the 5 kg: gravity on it is an unmodelled load on joint 2,
    # and a stiffer loop (kp 200) rejects it better than kp 50
    by = {(r["controller.kp"], r["payload"]): r for r in result.rows}
    for kp in (50.0, 200.0):
        assert by[kp, 5.0]["err_rms[2]"] > by[kp, 0.0]["err_rms[2]"]
    assert by[200.0, 5.0]["err_max[2]"] < by[50.0, 5.0]["err_max[2]"]


def test_second_run_does_no_work(grid, fmu_dir):
    sweep, first = grid
    # an unreachable scheduler: any attempt to use an engine would fail
    again = run_sweep(
        sweep, first.out_dir, scheduler="tcp://127.0.0.1:9", fmu_search=[fmu_dir], progress=False
    )
    assert again.ran == 0 and again.skipped == 4
    assert all(r["reused"] for r in again.rows)
    for a, b in zip(first.rows, again.rows):
        assert a["key"] == b["key"] and a["status"] == b["status"]
        assert all(a[m] == b[m] for m in first.metrics)


def test_plot_sweep_writes_one_png_per_parameter(grid, tmp_path):
    _, result = grid
    written = plot_sweep(result.out_dir, tmp_path / "plots")
    assert sorted(p.name for p in written) == ["controller.kp.png", "payload.png"]
    for path in written:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cosim_plot_of_a_sweep_folder(grid, tmp_path):
    from cosim.app.cli import main

    _, result = grid
    out = tmp_path / "cli_plots"
    assert main(["plot", str(result.out_dir), "-o", str(out)]) == 0
    assert sorted(p.name for p in out.glob("*.png")) == ["controller.kp.png", "payload.png"]


FAILING = """\
name: failing
scenario: {scenario}
stop_time: {stop}
axes:
  drivetrain.T_C[1]: [20.0, 10.0]
  controller.sample_time: [1.0e-3, fast]
"""


def test_failing_variants_are_recorded_with_their_reason_and_the_others_run(
    base, fmu_dir, client, tmp_path, monkeypatch, capsys
):
    from cosim.app import locations
    from cosim.app.cli import EXIT_FAILED, main

    monkeypatch.setattr(locations, "build_stale_fmus", lambda *a: [])
    monkeypatch.setattr(locations, "fmu_search", lambda: [fmu_dir])
    sweep = _write(tmp_path / "failing.yaml", FAILING.format(scenario=base, stop=STOP))
    address = client.scheduler.address
    out = tmp_path / "out"
    assert main(["sweep", str(sweep), "-o", str(out), "--scheduler", address]) == EXIT_FAILED
    _, rows = read_results(out)
    status = {(r["drivetrain.T_C[1]"], r["controller.sample_time"]): r for r in rows}
    assert status[10.0, 1e-3]["status"] == "ok" and status[10.0, 1e-3]["err_max[1]"] >= 0
    init = status[20.0, 1e-3]  # inside T_C's range, but above the breakaway torque (13 N m)
    assert init["status"] == "failed"
    assert "initialization failed" in init["reason"]
    assert "T_brk[1] = 13 is below T_C[1] = 20" in init["reason"]
    for T_C in (20.0, 10.0):
        bad = status[T_C, "fast"]
        assert bad["status"] == "failed" and "expected a Real value" in bad["reason"]
        assert f"{base}:" in bad["reason"]  # names the user's file, not the worker's copy
        assert bad["err_max[1]"] is None
    assert "failed" in capsys.readouterr().out
    # the failures are results too: a second run keeps them and runs nothing
    again = run_sweep(
        sweep, out, scheduler="tcp://127.0.0.1:9", fmu_search=[fmu_dir], progress=False
    )
    assert again.ran == 0 and again.count("failed") == 3 and again.count("ok") == 1


# ---- the sweep file and the axes (no runs) ---------------------------------------------------


def test_bad_sweep_files_are_reported_with_file_and_line(base, tmp_path):
    text = f"""\
name: bad
scenario: {base}
combine: grid
axes:
  controller.kp: [50, 100]
  drivetrain.T_C: {{random: uniform, relative: 0.2}}
  drivetrain.f_v: {{random: normal, mean: 1.0, std: 0.1, relative: 0.1, num: 2}}
  wrong: {{values: [1, 2], stpe: 3}}
colour: red
"""
    path = _write(tmp_path / "bad.yaml", text)
    with pytest.raises(SweepError) as info:
        load_sweep(path)
    found = {(p.line, p.key): p.message for p in info.value.problems}
    assert any(line == 9 and key == "colour" for line, key in found), found
    assert any(
        line == 8 and key.startswith("axes.wrong") and "unknown" in m
        for (line, key), m in found.items()
    ), found
    assert any(line == 7 and "not both" in m for (line, key), m in found.items()), found
    # once the schema holds: the checks across keys (a random axis in a grid needs num)
    path = _write(
        tmp_path / "num.yaml",
        "\n".join(
            line
            for line in text.splitlines()
            if not line.startswith(("  drivetrain.f_v", "  wrong", "colour"))
        )
        + "\n",
    )
    with pytest.raises(SweepError) as info:
        load_sweep(path)
    [problem] = info.value.problems
    assert (problem.line, problem.key) == (6, "axes.drivetrain.T_C")
    assert "needs num" in problem.message and str(path) in str(problem)
    unknown_unit = _write(
        tmp_path / "unit.yaml", f"name: u\nscenario: {base}\naxes:\n  gripper.force: [1, 2]\n"
    )
    with pytest.raises(SweepError) as info:
        expand(load_sweep(unknown_unit))
    [problem] = info.value.problems
    assert problem.line == 4 and "no unit 'gripper'" in problem.message


def _sweep(tmp_path, base, axes: str, extra: str = "") -> object:
    return load_sweep(
        _write(tmp_path / "s.yaml", f"name: s\nscenario: {base}\n{extra}axes:\n{axes}")
    )


def _values(variants, target):
    prefix = target + "="
    return [
        json.loads(next(o for o in v.overrides if o.startswith(prefix))[len(prefix) :])
        for v in variants
    ]


def test_grid_of_lists_and_ranges(base, tmp_path, fmu_dir):
    sweep = _sweep(
        tmp_path,
        base,
        "  controller.kp: [50, 100, 200]\n"
        "  mechanics.payload_mass: {range: [0, 10], num: 5}\n"
        "  controller.sample_time: {range: [1.0e-4, 1.0e-2], num: 3,"
        " scale: log}\n",
    )
    variants = expand(sweep, [fmu_dir], stop_time=0.1)
    assert len(variants) == 3 * 5 * 3
    assert all("stop_time=0.1" in v.overrides for v in variants)
    mass = sorted({v.params["mechanics.payload_mass"] for v in variants})
    assert mass[0] == 0.0 and mass[-1] == 10.0
    assert np.allclose(np.diff(mass), 2.5, rtol=0, atol=1e-12)
    sample = sorted({v.params["controller.sample_time"] for v in variants})
    assert sample[0] == 1e-4 and sample[-1] == 1e-2
    assert math.isclose(sample[1] / sample[0], sample[2] / sample[1], rel_tol=1e-12)
    # grid order: the last axis varies fastest
    assert [v.params["controller.sample_time"] for v in variants[:3]] == sample
    assert len({tuple(sorted(v.params.items())) for v in variants}) == len(variants)


def test_relative_draws_scale_the_fmu_start_values_with_one_factor(base, tmp_path, fmu_dir):
    axes = (
        "  friction:\n    targets: [drivetrain.T_C, drivetrain.T_brk]\n"
        "    random: uniform\n    relative: 0.2\n"
    )
    sweep = _sweep(tmp_path, base, axes, "combine: sample\nsamples: 4000\nseed: 7\n")
    variants = expand(sweep, [fmu_dir])
    factors = np.array([v.params["friction"] for v in variants])
    t_c, t_brk = (
        np.array(_values(variants, "drivetrain.T_C")),
        np.array(_values(variants, "drivetrain.T_brk")),
    )
    # the drivetrain FMU's start values: T_C = 10, T_brk = 13 N*m on every joint (Eqs. 25-26)
    assert np.allclose(t_c, 10.0 * factors[:, None], rtol=1e-15)
    assert np.allclose(t_brk, 13.0 * factors[:, None], rtol=1e-15)
    assert factors.min() >= 0.8 and factors.max() <= 1.2
    # U(0.8, 1.2): mean 1, variance 0.4^2/12; four standard errors
    n = len(factors)
    assert abs(factors.mean() - 1.0) < 4 * 0.4 / math.sqrt(12 * n)
    assert abs(factors.var() - 0.4**2 / 12) < 4 * 0.4**2 / 12 * math.sqrt(0.8 / n)
    # seeded: the same file gives the same draws, another seed other draws
    assert [v.overrides for v in expand(sweep, [fmu_dir])] == [v.overrides for v in variants]
    other = _sweep(tmp_path, base, axes, "combine: sample\nsamples: 4000\nseed: 8\n")
    assert [v.params for v in expand(other, [fmu_dir])][:5] != [v.params for v in variants][:5]


def test_normal_and_loguniform_draws_and_independent_axes(base, tmp_path, fmu_dir):
    n = 4000
    axes = (
        "  drivetrain.f_v: {random: normal, mean: 1.0e-3, std: 2.0e-4}\n"
        "  controller.kp: {random: loguniform, low: 10, high: 1000}\n"
        "  drives.k_t[1]: [0.40, 0.42]\n"
    )
    sweep = _sweep(tmp_path, base, axes, f"combine: sample\nsamples: {n}\n")
    variants = expand(sweep, [fmu_dir])
    f_v = np.array([v.params["drivetrain.f_v"] for v in variants])
    assert abs(f_v.mean() - 1e-3) < 4 * 2e-4 / math.sqrt(n)
    assert abs(f_v.std() / 2e-4 - 1) < 4 / math.sqrt(2 * n)
    log_kp = np.log10([v.params["controller.kp"] for v in variants])
    assert log_kp.min() >= 1 and log_kp.max() <= 3
    assert abs(log_kp.mean() - 2.0) < 4 * (2 / math.sqrt(12)) / math.sqrt(n)
    picks = [v.params["drives.k_t[1]"] for v in variants]
    assert set(picks) == {0.40, 0.42} and abs(picks.count(0.40) / n - 0.5) < 4 * 0.5 / n**0.5
    # an axis's draws depend on the seed and its name only: dropping another axis keeps them
    alone = _sweep(tmp_path, base, axes.split("\n")[0] + "\n", f"combine: sample\nsamples: {n}\n")
    assert [v.params["drivetrain.f_v"] for v in expand(alone, [fmu_dir])] == f_v.tolist()


def test_variant_key_follows_scenario_text_and_fmu_content(base):
    model = load_scenario(base, ["controller.kp=50"]).model
    text = base.read_text()
    fmus = {"controller": "a" * 64}
    key = variant_key(model, text, fmus)
    assert key == variant_key(load_scenario(base, ["controller.kp=50"]).model, text, fmus)
    assert key != variant_key(load_scenario(base, ["controller.kp=51"]).model, text, fmus)
    assert key != variant_key(model, text + "# a comment\n", fmus)
    assert key != variant_key(model, text, {"controller": "b" * 64})


def test_the_example_sweeps_expand(fmu_dir):
    counts = {}
    for path in sorted(SWEEP_DIR.glob("*.yaml")):
        variants = expand(load_sweep(path), [fmu_dir])
        counts[path.stem] = len(variants)
        assert len({tuple(v.overrides) for v in variants}) == len(variants)
    assert counts == {"friction_payload": 32, "gains_grid": 9}


INTERRUPTED = """\
name: interrupted
scenario: {scenario}
stop_time: 2.0
axes:
  controller.kp: [40.0, 60.0, 80.0, 100.0, 120.0, 140.0, 160.0, 180.0]
"""


@pytest.mark.parametrize("engine", [["--workers", "2"], ["--serial"]])
def test_ctrl_c_on_a_sweep_keeps_what_finished_and_the_rerun_completes_it(
    base, fmu_dir, tmp_path, engine
):
    """Ctrl-C at the terminal (SIGINT to the whole process group, Dask's workers included)
    ends the sweep in well under a second (measured 0.34 s with Dask, 0.5-0.8 s serial;
    asserted below 2 s on a loaded machine) with no traceback; the table marks each variant
    that finished ok, the others interrupted; the same command then runs only those, and the
    table equals an uninterrupted sweep's metric for metric."""
    import os
    import signal
    import time

    sweep = _write(tmp_path / "interrupted.yaml", INTERRUPTED.format(scenario=base))
    out = tmp_path / "out"
    proc = _sweep_process(sweep, out, fmu_dir, *engine)
    _first_variant_stored(proc, out)
    sent = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    took = time.monotonic() - sent
    assert proc.returncode == 1 and "Traceback" not in stdout + stderr, stderr
    assert "interrupted" in stderr and took < 2.0, (took, stderr)
    finished = _finished_ok_others_interrupted(out)

    rerun = run_sweep(sweep, out, serial=True, fmu_search=[fmu_dir], progress=False)
    fresh = run_sweep(sweep, tmp_path / "fresh", serial=True, fmu_search=[fmu_dir], progress=False)
    assert rerun.ran == 8 - len(finished) and rerun.count("ok") == 8
    metrics = fresh.metrics
    assert metrics and [[r[m] for m in metrics] for r in rerun.rows] == [
        [r[m] for m in metrics] for r in fresh.rows
    ]


SHORT_INTERRUPTED = INTERRUPTED.replace("stop_time: 2.0", "stop_time: 0.002")


def test_ctrl_c_while_planning_a_variant_leaves_every_variant_in_the_table(
    base, fmu_dir, tmp_path, monkeypatch
):
    """Ctrl-C inside the plan's generator (resolving the next variant's scenario) ends that
    generator: the table still lists all 8 variants, the first ok and the others
    interrupted (it listed 1 when the rest was taken from the dead generator)."""
    import cosim.app.sweep_plan as plan_module

    sweep = _write(tmp_path / "interrupted.yaml", SHORT_INTERRUPTED.format(scenario=base))
    real_key, calls = plan_module.variant_key, []

    def key_then_ctrl_c(*args):
        calls.append(1)
        if len(calls) == 2:  # planning the second variant
            raise KeyboardInterrupt
        return real_key(*args)

    monkeypatch.setattr(plan_module, "variant_key", key_then_ctrl_c)
    with pytest.raises(SweepInterrupted) as stop:
        run_sweep(sweep, tmp_path / "out", serial=True, fmu_search=[fmu_dir], progress=False)
    rows = stop.value.result.rows
    assert [row["status"] for row in rows] == ["ok"] + ["error"] * 7
    assert all(row["reason"] == "interrupted" for row in rows[1:])


def test_ctrl_c_that_python_drops_still_stops_the_sweep(base, fmu_dir, tmp_path, monkeypatch):
    """A KeyboardInterrupt raised where it is swallowed (as Python does in a finalizer,
    "Exception ignored in ...") while the first variant is looked up: the sweep still stops
    after that variant instead of running all 8."""
    import signal

    import cosim.app.sweep as sweep_module

    sweep = _write(tmp_path / "interrupted.yaml", SHORT_INTERRUPTED.format(scenario=base))
    real_known, calls = sweep_module._known_record, []

    def swallowed_ctrl_c(*args):
        calls.append(1)
        if len(calls) == 1:
            try:
                signal.raise_signal(signal.SIGINT)
            except KeyboardInterrupt:
                pass
        return real_known(*args)

    monkeypatch.setattr(sweep_module, "_known_record", swallowed_ctrl_c)
    with pytest.raises(SweepInterrupted) as stop:
        run_sweep(sweep, tmp_path / "out", serial=True, fmu_search=[fmu_dir], progress=False)
    assert [row["status"] for row in stop.value.result.rows] == ["ok"] + ["error"] * 7


def test_ctrl_c_as_a_variant_finishes_stops_the_sweep_after_it(
    base, fmu_dir, tmp_path, monkeypatch
):
    """Ctrl-C while the first variant's recording is being finished (where the run defers
    it: the recording completes) stops a serial sweep after that variant, which is stored
    ok; the press was dropped before, and the sweep ran all 8 with exit code 0."""
    import signal

    import master.run as run_module

    sweep = _write(tmp_path / "interrupted.yaml", SHORT_INTERRUPTED.format(scenario=base))
    real_finish = run_module._finish

    def ctrl_c_then_finish(*args):
        signal.raise_signal(signal.SIGINT)
        real_finish(*args)

    monkeypatch.setattr(run_module, "_finish", ctrl_c_then_finish)
    with pytest.raises(SweepInterrupted) as stop:
        run_sweep(sweep, tmp_path / "out", serial=True, fmu_search=[fmu_dir], progress=False)
    rows = stop.value.result.rows
    assert [row["status"] for row in rows] == ["ok"] + ["error"] * 7
    _, metadata, _, _ = read_summary(tmp_path / "out" / rows[0]["mcap"])
    assert metadata["run"]["status"] == "ok"


def _sweep_process(sweep, out, fmu_dir, *engine):
    """`cosim sweep` in a child process of its own session, with these FMUs."""
    import os
    import subprocess
    import sys

    script = (
        "import sys; from pathlib import Path; from cosim.app import cli, locations; "
        f"locations.fmu_search = lambda: [Path('{fmu_dir}')]; "
        "locations.build_stale_fmus = lambda *_: []; "
        "sys.exit(cli.main(sys.argv[1:]))"
    )
    return subprocess.Popen(
        [sys.executable, "-c", script, "sweep", str(sweep), "-o", str(out), *engine],
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _finished_ok_others_interrupted(out) -> set[str]:
    """The table of an interrupted sweep of 8 variants: those stored (some, not all) ok, the
    others interrupted; the keys of those stored."""
    _, rows = read_results(out)
    finished = {p.stem for p in (out / "runs").glob("*.json")}
    assert len(rows) == 8 and 1 <= len(finished) < 8
    for row in rows:
        expected = ("ok", "") if row["key"] in finished else ("error", "interrupted")
        assert (row["status"], row["reason"]) == expected, row
    return finished


def _first_variant_stored(proc, out) -> None:
    import time

    deadline = time.time() + 120
    while not list((out / "runs").glob("*.json")):
        assert time.time() < deadline and proc.poll() is None, proc.communicate()
        time.sleep(0.02)


def test_a_second_sweep_into_the_same_folder_is_refused_while_the_first_runs(
    base, fmu_dir, tmp_path, capsys
):
    """Both used to end with exit 0 and the table held one sweep's rows: the folder is locked
    (flock on the folder itself) while a sweep writes there; the second is refused at once
    with one line, the first finishes every variant, and the lock goes with it."""
    from cosim.app.cli import main

    sweep = _write(tmp_path / "interrupted.yaml", INTERRUPTED.format(scenario=base))
    out = tmp_path / "out"
    first = _sweep_process(sweep, out, fmu_dir, "--serial")
    _first_variant_stored(first, out)
    code = main(["sweep", str(sweep), "-o", str(out), "--serial"])
    err = capsys.readouterr().err
    assert code == 2 and err.strip() == (
        f"-o: {out}: another sweep is writing into this "
        "folder now (it is locked): wait for it, or choose "
        "another -o"
    ), err
    stdout, stderr = first.communicate(timeout=300)
    assert first.returncode == 0, stderr
    _, rows = read_results(out)
    assert [r["status"] for r in rows] == ["ok"] * 8
    again = run_sweep(sweep, out, serial=True, fmu_search=[fmu_dir], progress=False)
    assert again.ran == 0 and again.skipped == 8  # the lock went with the first sweep


@pytest.mark.parametrize("engine", [["--workers", "2"], ["--serial"]])
def test_sigterm_ends_a_sweep_as_ctrl_c_does(base, fmu_dir, tmp_path, engine):
    """SIGTERM to the sweep's own process (not its group: a service manager's stop) ends it
    as Ctrl-C does: exit 1, one line saying how far it got, the table with the finished
    variants ok and the others interrupted, no traceback, no partial file."""
    import signal

    sweep = _write(tmp_path / "interrupted.yaml", INTERRUPTED.format(scenario=base))
    out = tmp_path / "out"
    proc = _sweep_process(sweep, out, fmu_dir, *engine)
    _first_variant_stored(proc, out)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 1 and "Traceback" not in stdout + stderr, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cosim sweep: interrupted after "), stderr
    _finished_ok_others_interrupted(out)
    assert not [p for p in out.rglob("*") if ".part" in p.name]
