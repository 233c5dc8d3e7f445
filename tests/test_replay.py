"""`cosim compare` and `cosim plot`: the common time grid (analytic cases), a run against itself
(exactly zero), runs at different steps (differences shrink with the step), signals in one run
only, unreadable files (exit 2 naming the file), and the PNG figures each command writes."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from cosim.app.cli import main
from cosim.app.plots import plot_paper_figure
from master.compare import ChannelData, RunData, compare_runs, read_run
from master.mcap_info import read_unit_channel
from master.run import run_scenario

EXIT_OK, EXIT_USAGE = 0, 2
STOP = 0.1

CHAIN = """\
name: {name}
stop_time: {stop}
units:
  controller:
    fmu: controller.fmu
    step: 1.0e-3
    parameters: {{mode: computed_torque, trajectory: joint, sample_time: 1.0e-3, encoder_bits: 0}}
  drives: {{fmu: ideal_drives.fmu, step: {h}}}
  drivetrain: {{fmu: drivetrain.fmu, step: {h}}}
  mechanics:
    fmu: mechanics.fmu
    step: {h}
    parameters: {{armature: true}}
    inputs: {{f_ext: [0, 0, 0, 0, 0, 0]}}
connections:
  - mechanics.q -> controller.q_meas
  - mechanics.qd -> controller.qd_meas
viewer: {{unit: mechanics, frames: [link1, link2, link3, link4, link5, link6]}}
"""
FALLING = """\
name: falling
stop_time: {stop}
units:
  mechanics:
    fmu: mechanics.fmu
    step: 1.0e-3
    inputs: {{tau_j: 0, dtau_dq: 0, dtau_dqd: 0, f_ext: [0, 0, 0, 0, 0, 0]}}
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory, fmu_dir) -> dict[str, Path]:
    """paper_ctc_model-like runs with the plant at 1, 0.5 and 0.25 ms, and a falling arm."""
    folder = tmp_path_factory.mktemp("runs")
    out = {}
    for label, h, stop in (
        ("1ms", 1e-3, STOP),
        ("0.5ms", 5e-4, STOP),
        ("0.25ms", 2.5e-4, STOP),
        ("short", 1e-3, 0.03),
    ):
        scenario = folder / f"{label}.yaml"
        scenario.write_text(CHAIN.format(name="paper_ctc_model", stop=stop, h=h))
        out[label] = folder / f"{label}.mcap"
        run_scenario(scenario, out[label], fmu_search=[fmu_dir], progress=False)
    scenario = folder / "falling.yaml"
    scenario.write_text(FALLING.format(stop=0.05))
    out["falling"] = folder / "falling.mcap"
    run_scenario(scenario, out["falling"], fmu_search=[fmu_dir], progress=False)
    return out


def cli(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def synthetic(name: str, t: np.ndarray, values: np.ndarray) -> RunData:
    channel = ChannelData("/unit", t, {"x": values}, {"x": ["x"]}, {"x": "m"})
    return RunData(Path(f"{name}.mcap"), name, {"/unit": channel}, {})


def assert_png(path: Path, min_bytes: int = 20_000) -> None:
    """A real figure: PNG signature, not tiny, and not blank (many non-background pixels)."""
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", path
    assert path.stat().st_size > min_bytes, path
    image = imread(path)[..., :3]
    ink = np.any(image < 0.9, axis=-1).mean()
    assert 0.01 < ink < 0.9, (path, ink)
    assert image.shape[0] > 300 and image.shape[1] > 600


# ---- the time grid, analytic cases --------------------------------------------------------------


def test_linear_signal_at_unrelated_rates_compares_to_zero():
    """Linear interpolation is exact on a linear signal: 1 ms vs 0.3 ms samples of 2 t + 1 agree
    to rounding on the coarser grid, which lies inside the overlap."""
    t_a = np.arange(0, 1.0 + 1e-12, 1e-3)
    t_b = np.arange(0.05, 0.8, 3e-4)
    result = compare_runs(synthetic("a", t_a, 2 * t_a + 1), synthetic("b", t_b, 2 * t_b + 1))
    (diff,) = result.diffs
    assert diff.grid == "a"  # fewer samples inside the overlap
    assert diff.t[0] >= t_b[0] and diff.t[-1] <= t_b[-1]
    np.testing.assert_array_equal(diff.t, t_a[(t_a >= t_b[0]) & (t_a <= t_b[-1])])
    assert diff.max_abs < 1e-13


def test_interpolation_error_of_a_sine_is_within_the_bound():
    """sin(w t) sampled at h and interpolated: the error is at most h^2 w^2 / 8, and about that."""
    w, h = 2 * np.pi * 5, 1e-3
    t_fine = np.arange(0, 1.0 + 1e-12, h)
    t_coarse = np.arange(0.00037, 1.0, 7.3e-3)
    result = compare_runs(
        synthetic("coarse", t_coarse, np.sin(w * t_coarse)),
        synthetic("fine", t_fine, np.sin(w * t_fine)),
    )
    (diff,) = result.diffs
    bound = h**2 * w**2 / 8
    assert diff.grid == "a" and diff.max_abs <= bound
    assert diff.max_abs > 0.5 * bound  # the grid points fall between the fine samples


# ---- compare on recorded runs -------------------------------------------------------------------


def test_a_run_compared_with_itself_is_exactly_zero(runs, capsys, tmp_path):
    out = tmp_path / "self.json"
    code, stdout, _ = cli(capsys, "compare", runs["1ms"], runs["1ms"], "--json", out)
    assert code == EXIT_OK
    result = json.loads(out.read_text())
    assert len(result["signals"]) > 200
    assert all(
        s["max_abs_diff"] == 0.0 and s["rms_diff"] == 0.0 and s["grid"] == "both"
        for s in result["signals"]
    )
    assert result["only_in_a"] == result["only_in_b"] == result["no_time_overlap"] == []
    assert "controller.err[6]" in stdout and "max |B-A|" in stdout


def test_runs_at_different_steps_compare_on_the_coarser_grid(runs):
    """The plant at 1 ms vs 0.5 ms (controller at 1 kHz in both): compared at the 1 ms instants,
    which the 0.5 ms run also recorded (so its values are taken as recorded, no interpolation).
    The differences are a small fraction of the signals and shrink at least like the step
    (first order) when it halves again: the co-simulation converges."""
    coarse, mid, fine = (read_run(runs[k]) for k in ("1ms", "0.5ms", "0.25ms"))
    first = compare_runs(coarse, mid, ["mechanics.q", "controller.err"])
    second = {d.name: d for d in compare_runs(mid, fine, ["mechanics.q", "controller.err"]).diffs}
    assert len(first.diffs) == len(second) == 12 and first.only_a == first.only_b == []
    t_coarse = coarse.channels["/mechanics"].t
    mid_mech = mid.channels["/mechanics"]
    recorded_at_grid = mid_mech.fields["q"][np.isin(mid_mech.t, t_coarse)]
    converging = 0
    for diff in first.diffs:
        if diff.name.startswith("mechanics."):
            assert diff.grid == "a"
            np.testing.assert_array_equal(diff.t, t_coarse)
            np.testing.assert_array_equal(diff.b, recorded_at_grid[:, int(diff.name[-2]) - 1])
        else:
            assert diff.grid == "both"  # the controller steps at 1 ms in both runs
        assert diff.max_abs < 0.01 * np.abs(diff.a).max(), diff.name
        if diff.max_abs > 1e-8:  # well above rounding: check the rate
            assert diff.max_abs / second[diff.name].max_abs > 1.8, diff.name
            converging += 1
    assert converging >= 4


def test_signals_in_one_run_only_are_listed(runs, capsys, tmp_path):
    out = tmp_path / "one.json"
    code, stdout, _ = cli(capsys, "compare", runs["1ms"], runs["falling"], "--json", out)
    assert code == EXIT_OK
    result = json.loads(out.read_text())
    assert {s["signal"].split(".")[0] for s in result["signals"]} == {"mechanics"}
    assert "controller.err[1]" in result["only_in_a"] and "drives.i_q[6]" in result["only_in_a"]
    assert result["only_in_b"] == []
    assert "only in A" in stdout
    # a shorter run: compared over the overlap only
    code, _, _ = cli(
        capsys, "compare", runs["1ms"], runs["short"], "--signals", "mechanics.q", "--json", out
    )
    result = json.loads(out.read_text())
    assert code == EXIT_OK and all(s["t_end_s"] == pytest.approx(0.03) for s in result["signals"])


def test_compare_writes_overlay_and_difference_plots(runs, capsys, tmp_path):
    code, stdout, _ = cli(
        capsys,
        "compare",
        runs["1ms"],
        runs["0.5ms"],
        "--signals",
        "controller.err,drives.p_dc",
        "-o",
        tmp_path,
    )
    assert code == EXIT_OK
    assert sorted(p.name for p in tmp_path.glob("*.png")) == [
        "compare_controller.err.png",
        "compare_drives.p_dc.png",
    ]
    for path in tmp_path.glob("*.png"):
        assert_png(path)
    assert "mechanics.q[1]" not in stdout


def test_unmatched_pattern_is_a_usage_error(runs, capsys):
    code, _, err = cli(capsys, "compare", runs["1ms"], runs["1ms"], "--signals", "nosuch.*")
    assert code == EXIT_USAGE and "nosuch.*" in err


# ---- unreadable files ---------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["malformed", "truncated", "missing"])
def test_unreadable_mcap_exits_2_naming_the_file(runs, capsys, tmp_path, kind):
    bad = tmp_path / f"{kind}.mcap"
    if kind == "malformed":
        bad.write_bytes(b"this is not an MCAP file\n" * 40)
    elif kind == "truncated":
        data = runs["1ms"].read_bytes()
        bad.write_bytes(data[: len(data) // 2])
    for argv in (
        ("compare", runs["1ms"], bad),
        ("compare", bad, runs["1ms"]),
        ("plot", bad, "-o", tmp_path / "plots"),
    ):
        code, _, err = cli(capsys, *argv)
        assert code == EXIT_USAGE, argv
        assert str(bad) in err and err.startswith(f"cosim {argv[0]}: ")
    assert not (tmp_path / "plots").exists() or not list((tmp_path / "plots").iterdir())


# ---- plot ---------------------------------------------------------------------------------------


@pytest.fixture
def plotted(monkeypatch) -> dict[str, list[dict]]:
    """The lines of every figure the plot functions save: file name -> one dict per axes
    (label -> (x data, y data)), read from the matplotlib figure just before it is written."""
    from cosim.app import plots

    figures, save = {}, plots._save

    def capture(fig, plt, path, *args, **kwargs):
        figures[path.name] = [
            {
                line.get_label(): (np.asarray(line.get_xdata()), np.asarray(line.get_ydata()))
                for line in ax.get_lines()
            }
            for ax in fig.axes
            if ax.get_visible()
        ]
        return save(fig, plt, path, *args, **kwargs)

    monkeypatch.setattr(plots, "_save", capture)
    return figures


def assert_lines(axes: list[dict], expected: list[dict]) -> None:
    """Each axes holds exactly the expected (t, values) lines, value for value."""
    assert len(axes) == len(expected)
    for lines, wanted in zip(axes, expected):
        assert set(lines) == set(wanted)
        for label, (t, values) in wanted.items():
            assert np.array_equal(lines[label][0], t), label
            assert np.array_equal(lines[label][1], values), label


def test_plot_writes_the_papers_figure_and_the_drive_signals(runs, capsys, tmp_path, plotted):
    """Every file is a real figure, and each plots the recording's own values (as
    master.mcap_info reads them) on the recording's own times."""
    code, stdout, _ = cli(capsys, "plot", runs["1ms"], "-o", tmp_path)
    assert code == EXIT_OK
    expected = {
        f"paper_ctc_model_{n}.png"
        for n in (
            "fig15_tracking_error",
            "motor_currents",
            "motor_voltages",
            "motor_torques",
            "power",
        )
    }
    assert {p.name for p in tmp_path.iterdir()} == expected == set(plotted)
    for path in tmp_path.iterdir():
        assert_png(path)
        assert str(path) in stdout
    t_c, ctrl = read_unit_channel(runs["1ms"], "/controller")
    t_d, drv = read_unit_channel(runs["1ms"], "/drives")
    joints = range(6)
    assert_lines(
        plotted["paper_ctc_model_fig15_tracking_error.png"],
        [{f"e{j + 1} = q_ref - q": (t_c, ctrl["err"][:, j])} for j in joints],
    )
    per_joint = {  # figure: {label: (times, the values of every joint)}, an axes per joint
        "motor_currents": {
            "i_q (torque-producing)": (t_d, drv["i_q"]),
            "i_d (field)": (t_d, drv["i_d"]),
        },
        "motor_voltages": {"v_q": (t_d, drv["v_q"]), "v_d": (t_d, drv["v_d"])},
        "motor_torques": {
            "tau_m (air gap)": (t_d, drv["tau_m"]),
            "tau_m_ref (command)": (t_c, ctrl["tau_m_ref"]),
        },
    }
    for figure, curves in per_joint.items():
        assert_lines(
            plotted[f"paper_ctc_model_{figure}.png"],
            [{label: (t, values[:, j]) for label, (t, values) in curves.items()} for j in joints],
        )
    assert_lines(
        plotted["paper_ctc_model_power.png"],
        [
            {f"axis {j + 1}": (t_d, drv["p_elec"][:, j]) for j in joints},
            {
                "p_dc (DC bus)": (t_d, drv["p_dc"]),
                "copper losses": (t_d, drv["p_copper"].sum(axis=1)),
            },
        ],
    )


@pytest.mark.parametrize(
    "scenario, figure",
    [
        ("paper_fd", "fig09_joint_motion"),
        ("paper_id", "fig11_tracking_error"),
        ("twin_circle", "fig06_07_joint_motion"),
        ("paper_ctc_twin", "fig16_tracking_error"),
        ("twin_push", "fig15_16_tracking_error"),
        ("my_experiment", "tracking_error"),
    ],
)
def test_plot_picks_the_figure_of_each_scenario(runs, tmp_path, scenario, figure, plotted):
    """The figure follows the scenario named in the run's metadata and plots the recorded
    tracking error, or the measured joint motion over the controller's reference."""
    run = dataclasses.replace(read_run(runs["short"]), name=scenario)
    written = plot_paper_figure(run, tmp_path, f"{scenario}_")
    assert f"{scenario}_{figure}.png" in {p.name for p in written}
    for path in written:
        assert_png(path)
    t_c, ctrl = read_unit_channel(runs["short"], "/controller")
    t_m, mech = read_unit_channel(runs["short"], "/mechanics")
    joints = range(6)
    lines = {
        "tracking_error": [{f"e{j + 1} = q_ref - q": (t_c, ctrl["err"][:, j])} for j in joints],
        "joint_motion": [
            {
                f"{base}{j + 1} measured": (t_m, mech[base][:, j]),
                f"{base}{j + 1} reference": (t_c, ctrl[f"{base}_ref"][:, j]),
            }
            for j in joints
            for base in ("q", "qd")
        ],
    }
    for path in written:
        kind = "joint_motion" if path.stem.endswith("joint_motion") else "tracking_error"
        assert_lines(plotted[path.name], lines[kind])
