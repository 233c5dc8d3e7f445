"""The calibration commands (`import`, `identify`, `excitation`) under bad input (issue 29): each
refuses it with exit 2 and one line naming the file and the row, message, joint or option, no
traceback and no warning, and leaves no file behind (the input folder holds what it held)."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from helpers_ros import JOINT_STATE
from helpers_runs import record_scenario
from cosim.app.cli import EXIT_USAGE, main

POSITION = ["--position", "q1,q2,q3,q4,q5,q6"]
HEADER = "t,q1,q2,q3,q4,q5,q6\n"


def refused(argv: list[str], folder: Path, capsys) -> str:
    """Run ``cosim argv`` with every warning an error; assert exit 2, one line on stderr, no
    traceback, nothing new in ``folder``; return the line."""
    before = sorted(folder.iterdir())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        code = main(argv)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == EXIT_USAGE, captured
    assert len(lines) == 1 and "Traceback" not in captured.err, captured.err
    assert sorted(folder.iterdir()) == before
    return lines[0]


def write_bag(path: Path, messages: list[dict]) -> Path:
    """A ROS 2 MCAP bag of JointState messages on /joint_states, 1 ms apart."""
    from mcap_ros2.writer import Writer

    with open(path, "wb") as handle:
        writer = Writer(handle)
        schema = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        for k, fields in enumerate(messages):
            ns = 1_000_000_000 + 1_000_000 * k
            message = {
                "header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": ""},
                "name": [f"j{i}" for i in range(1, 7)],
                "position": [0.1] * 6,
                "velocity": [],
                "effort": [],
            }
            message.update(fields)
            writer.write_message("/joint_states", schema, message, log_time=ns, publish_time=ns)
        writer.finish()
    return path


@pytest.mark.parametrize(
    "name, text, expected",
    [
        ("header_only", HEADER, "0 sample(s); a recording needs at least 2"),
        ("one_row", HEADER + "0,1,2,3,4,5,6\n", "1 sample(s); a recording needs at least 2"),
        (
            "duplicate",
            "t,q1,q2,q3,q4,q5,q6,q1\n0,1,2,3,4,5,6,7\n1,1,2,3,4,5,6,7\n",
            "column(s) 'q1' appear more than once in the header",
        ),
        (
            "huge_time",
            HEADER + "0,1,2,3,4,5,6\n1e300,1,2,3,4,5,6\n",
            "the times span 1e+300 s; a recording holds at most 9223372036.854775807 s",
        ),
        (
            "sub_ns",
            HEADER + "0,1,2,3,4,5,6\n1e-10,1,2,3,4,5,6\n",
            "row 2: time 1e-10 s is within a nanosecond of the previous row's 0 s",
        ),
        (
            "latin1",
            "t\udce9," + HEADER[2:] + "0,1,2,3,4,5,6\n1,1,2,3,4,5,6\n",
            "cannot read the table: 'utf-8' codec can't decode byte 0xe9",
        ),
    ],
)
def test_a_csv_that_cannot_be_a_recording_is_refused(name, text, expected, tmp_path, capsys):
    log = tmp_path / f"{name}.csv"
    log.write_bytes(text.encode("utf-8", "surrogateescape"))
    line = refused(
        ["import", str(log), *POSITION, "-o", str(tmp_path / "out.mcap")], tmp_path, capsys
    )
    assert line.startswith(f"cosim import: {log}: {expected}"), line


def test_a_parquet_table_with_a_column_name_twice_is_refused(tmp_path, capsys):
    """pyarrow reads such a table but cannot select the column: its error spans the schema's
    lines. The header is checked from the file's schema first."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    log = tmp_path / "log.parquet"
    columns = [pa.array([0.0, 1.0])] * 8
    pq.write_table(
        pa.Table.from_arrays(columns, names=["t", "q1", "q2", "q3", "q4", "q5", "q6", "q2"]), log
    )
    line = refused(
        ["import", str(log), *POSITION, "-o", str(tmp_path / "out.mcap")], tmp_path, capsys
    )
    assert line == f"cosim import: {log}: column(s) 'q2' appear more than once in the header"


@pytest.mark.parametrize(
    "fields, expected",
    [
        ({"position": [0.1] * 4}, "message 1: 4 position value(s) for 6 joint names"),
        ({"velocity": [0.0] * 7}, "message 1: 7 velocity value(s) for 6 joint names"),
    ],
)
def test_a_joint_state_whose_arrays_do_not_match_its_names_is_refused(
    fields, expected, tmp_path, capsys
):
    bag = write_bag(tmp_path / "bag.mcap", [{}, fields, {}])
    line = refused(["import", str(bag), "-o", str(tmp_path / "out.mcap")], tmp_path, capsys)
    assert line == f"cosim import: {bag}: {expected}"


def test_a_bag_of_one_message_is_refused(tmp_path, capsys):
    bag = write_bag(tmp_path / "bag.mcap", [{}])
    line = refused(["import", str(bag), "-o", str(tmp_path / "out.mcap")], tmp_path, capsys)
    assert line == (
        f"cosim import: {bag}: 1 sample(s); a recording needs at least 2 (it has "
        "a step between samples)"
    )


def test_an_import_that_fails_while_writing_leaves_nothing(tmp_path, capsys, monkeypatch):
    """A failure inside the writer (here: an error in the records' encoder) leaves neither the
    recording nor a partial file."""
    import master.recorder

    log = tmp_path / "log.csv"
    log.write_text(HEADER + "0,1,2,3,4,5,6\n0.001,1,2,3,4,5,6\n")

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(master.recorder, "cdr_records", broken)
    assert main(["import", str(log), *POSITION, "-o", str(tmp_path / "out.mcap")]) == 1
    assert "No space left on device" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.csv"]


# ---- cosim excitation ------------------------------------------------------------------------


def robot_file(folder: Path, old: str, new: str) -> Path:
    """The shipped robot file with one line changed."""
    from cosim.robot import default_robot_path

    text = default_robot_path().read_text()
    assert old in text
    path = folder / "robot.yaml"
    path.write_text(text.replace(old, new))
    return path


LIMITS = (
    "  lower: [-170, -190, -120, -185, -120, -350]\n  upper: [ 170,   45,  156,  185,  120,  350]"
)
PEAK = "peak_torque:    [14.7, 23.9, 14.7, 4.46, 4.46, 2.23]"


def test_excitation_refuses_joint_limits_narrower_than_its_margin(tmp_path, capsys):
    robot = robot_file(
        tmp_path, LIMITS, "  lower: [-5, -5, -5, -5, -5, -5]\n  upper: [5, 5, 5, 5, 5, 5]"
    )
    line = refused(
        ["excitation", "--robot", str(robot), "-o", str(tmp_path / "x.yaml")], tmp_path, capsys
    )
    assert line == (
        f"cosim excitation: {robot}: joint(s) 1, 2, 3, 4, 5, 6: the joint limits "
        "less the 10 degree margin leave no range (" + ", ".join(["5..-5 deg"] * 6) + ")"
    )


def test_excitation_refuses_a_torque_limit_below_what_holds_the_start_pose(tmp_path, capsys):
    """Joint 2 holds the arm stretched out against gravity at the start pose (q = 0): 99.96 N m
    by the robot's rigid-body model; 70 % of a 0.5 N m motor's peak torque through a 50:1 gear
    is 17.5 N m."""
    robot = robot_file(tmp_path, PEAK, PEAK.replace("23.9", "0.5"))
    line = refused(["excitation", "--robot", str(robot)], tmp_path, capsys)
    assert line.startswith(
        f"cosim excitation: {robot}: joint(s) 2: holding the start pose "
        "takes 99.96 N m, more than the torque limit (17.5 N m: 70 % of"
    )


def test_excitation_refuses_a_joint_whose_friction_is_above_its_torque_limit(tmp_path, capsys):
    """Joint 6's motor at 0.3 N m peak: 3.15 N m through its 15:1 gear at 70 %, less than its
    friction at 0.05 rad/s (Stribeck, 10 N m Coulomb and 13 N m breakaway at 0.1 rad/s: above
    10 N m), so no excitation inside the limits moves it."""
    robot = robot_file(tmp_path, PEAK, PEAK.replace("2.23", "0.3"))
    line = refused(
        ["excitation", "--robot", str(robot), "-o", str(tmp_path / "x.yaml")], tmp_path, capsys
    )
    assert line.startswith(
        f"cosim excitation: {robot}: joint(s) 6: friction at half the breakaway speed takes "
    )
    assert line.endswith(
        "more than the torque limit (3.15 N m): no excitation inside it moves "
        "the joint enough to identify it"
    )


def test_a_design_whose_joint_moves_too_little_is_refused():
    """The check after the design: a series whose joints' speeds span 1.94 rad/s passes; with
    joint 6's coefficients scaled to 1 % its speeds span 0.0194 rad/s (qd = 0.2 (cos 2wt +
    cos 3wt + cos 4wt + cos 5wt) - 0.8 cos wt, sampled finely here), below its 0.1 rad/s
    breakaway speed."""
    from dataclasses import replace

    from cosim.excitation import Design, ExcitationError, FourierSeries, _check_excited
    from cosim.robot import load_robot

    robot = load_robot()
    a = np.ones((6, 5)) * 0.2
    a[:, 0] = -a[:, 1:].sum(axis=1)
    series = FourierSeries(2 * np.pi * 0.1, np.zeros(6), a, np.zeros((6, 5)))
    usage = {"speed": np.full(6, 0.5), "torque": np.full(6, 0.9)}
    wt = np.linspace(0.0, 2 * np.pi, 100_001)
    qd = 0.2 * sum(np.cos(l * wt) for l in range(2, 6)) - 0.8 * np.cos(wt)
    assert abs(np.ptp(qd) - 1.94) < 0.005
    _check_excited(Design(series, 20.0, usage), robot)
    scale = np.ones((6, 1))
    scale[5] = 0.01
    weak = replace(series, a=series.a * scale)
    with pytest.raises(
        ExcitationError,
        match=r"inside the limits joint\(s\) 6 \(speeds "
        r"spanning 0.0194 rad/s, below its breakaway speed 0.1 rad/s; its "
        r"torque limit 90.0 % used\)",
    ):
        _check_excited(Design(weak, 20.0, usage), robot)


@pytest.mark.parametrize("frequency", ["inf", "nan", "0", "-1"])
def test_excitation_refuses_a_frequency_that_is_not_a_positive_number(frequency, tmp_path, capsys):
    line = refused(["excitation", "--frequency", frequency], tmp_path, capsys)
    assert line.startswith("cosim excitation: --frequency must be a finite number > 0 Hz")


@pytest.mark.parametrize(
    "frequency, joints",
    [("1e-9", "1, 2, 3, 4, 5, 6"), ("0.003", "2, 3, 5"), ("1000", "1, 2, 3, 4, 5, 6")],
)
def test_excitation_refuses_a_frequency_no_joint_motion_fits(frequency, joints, tmp_path, capsys):
    """The bounds w_brk / (2 h) .. 2 a / w_brk of cosim.excitation._check_frequency: joint 2's
    range less the margin, -180 .. 35 degrees, has the half range h = 1.876 rad: 0.05 rad/s /
    1.876 rad = 0.0267 rad/s = 0.00424 Hz; joints 1 and 2 (a = 4 rad/s^2): 4 / 0.05 = 80 rad/s
    = 12.7 Hz."""
    line = refused(["excitation", "--frequency", frequency], tmp_path, capsys)
    assert line.startswith("cosim excitation: ") and f"Hz joint(s) {joints} cannot reach" in line
    assert "0.00424 .. 12.7 Hz" in line


def test_excitation_refuses_a_negative_seed(tmp_path, capsys):
    with pytest.raises(SystemExit) as done:
        main(["excitation", "--seed", "-5"])
    err = capsys.readouterr().err
    assert done.value.code == EXIT_USAGE and "Traceback" not in err
    assert err.splitlines()[-1] == (
        "cosim excitation: error: argument --seed: expected an integer >= 0, got -5"
    )


# ---- cosim identify ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def not_excitations(tmp_path_factory):
    """Recordings that are no excitation: the twin's computed-torque move (its wrist sticks),
    the model's (one point-to-point move per joint), and 0.2 s of the twin."""
    folder = tmp_path_factory.mktemp("runs")
    return {
        name: record_scenario(scenario, folder / f"{name}.mcap", stop)
        for name, scenario, stop in (
            ("twin", "paper_ctc_twin", None),
            ("model", "paper_ctc_model", None),
            ("short", "paper_ctc_twin", 0.2),
        )
    }


@pytest.mark.parametrize(
    "run, expected",
    [
        (
            "twin",
            "the data do not excite every joint: joint 6's usable speeds span 0.02017 .. "
            "0.02037 rad/s, less than its breakaway speed 0.1 rad/s",
        ),
        (
            "model",  # figures of the run: checked below for what they must satisfy
            "the data do not determine the parameters: the weighted regressor's condition "
            "number {condition} times the relative torque misfit {misfit} (joint {joint}) is "
            "{product}, not below 1",
        ),
        (
            "short",
            "0.2 s of data leave 0 samples after dropping 0.25 s at each end (the filter's "
            "edges); identification has 54 unknowns and needs as many samples, 0.27 s at 200 "
            "samples/s: record at least 0.77 s",
        ),
    ],
)
def test_identify_refuses_data_that_cannot_identify_and_writes_nothing(
    not_excitations, run, expected, tmp_path, capsys
):
    """paper_ctc_twin's wrist creeps at 0.0202 rad/s (stuck in its friction), which gave NaN
    standard deviations and T_brk -184 N m; paper_ctc_model's estimate was written as a robot
    file that does not load; 0.2 s left no samples. 54 unknowns: 36 base parameters and 3
    friction parameters for each of the 6 joints; 200 samples/s: twice the 100 Hz cut-off."""
    path = not_excitations[run]
    line = refused(
        [
            "identify",
            str(path),
            "-o",
            str(tmp_path / "robot.yaml"),
            "--json",
            str(tmp_path / "id.json"),
        ],
        tmp_path,
        capsys,
    )
    if "{condition}" not in expected:
        assert line.startswith(f"cosim identify: {path}: {expected}"), line
        return
    number = r"([0-9.e+-]+)"
    pattern = re.escape(f"cosim identify: {path}: {expected}")
    for key in ("condition", "misfit", "joint", "product"):
        pattern = pattern.replace(re.escape(f"{{{key}}}"), number)
    found = re.match(pattern, line)
    assert found, line
    condition, misfit, joint, product = (float(v) for v in found.groups())
    # the product as printed is the factors as printed, to their rounding (2 significant
    # figures each: at most 3 % apart; 8 % allowed), and it is at least 1
    assert product == pytest.approx(condition * misfit, rel=0.08) and product >= 1, line
    assert joint in range(1, 7) and condition > 1 and 0 < misfit < 1, line
