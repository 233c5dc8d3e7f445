"""The calibration commands (`import`, `identify`, `excitation`) under bad input (issue 29): each
refuses it with exit 2 and one line naming the file and the row, message, joint or option, no
traceback and no warning, and leaves no file behind (the input folder holds what it held)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from cosim.app.cli import EXIT_USAGE, main

POSITION = ["--position", "q1,q2,q3,q4,q5,q6"]
HEADER = "t,q1,q2,q3,q4,q5,q6\n"
JOINT_STATE = """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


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
            message = {"header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9},
                                  "frame_id": ""}, "name": [f"j{i}" for i in range(1, 7)],
                       "position": [0.1] * 6, "velocity": [], "effort": []}
            message.update(fields)
            writer.write_message("/joint_states", schema, message, log_time=ns,
                                 publish_time=ns)
        writer.finish()
    return path


@pytest.mark.parametrize("name, text, expected", [
    ("header_only", HEADER, "0 sample(s); a recording needs at least 2"),
    ("one_row", HEADER + "0,1,2,3,4,5,6\n", "1 sample(s); a recording needs at least 2"),
    ("duplicate", "t,q1,q2,q3,q4,q5,q6,q1\n0,1,2,3,4,5,6,7\n1,1,2,3,4,5,6,7\n",
     "column(s) 'q1' appear more than once in the header"),
    ("huge_time", HEADER + "0,1,2,3,4,5,6\n1e300,1,2,3,4,5,6\n",
     "the times span 1e+300 s; a recording holds at most 9.22337e+09 s"),
    ("sub_ns", HEADER + "0,1,2,3,4,5,6\n1e-10,1,2,3,4,5,6\n",
     "row 2: time 1e-10 s is within a nanosecond of the previous row's 0 s"),
])
def test_a_csv_that_cannot_be_a_recording_is_refused(name, text, expected, tmp_path, capsys):
    log = tmp_path / f"{name}.csv"
    log.write_text(text)
    line = refused(["import", str(log), *POSITION, "-o", str(tmp_path / "out.mcap")], tmp_path,
                   capsys)
    assert line.startswith(f"cosim import: {log}: {expected}"), line


@pytest.mark.parametrize("fields, expected", [
    ({"position": [0.1] * 4}, "message 1: 4 position value(s) for 6 joint names"),
    ({"velocity": [0.0] * 7}, "message 1: 7 velocity value(s) for 6 joint names"),
])
def test_a_joint_state_whose_arrays_do_not_match_its_names_is_refused(fields, expected,
                                                                      tmp_path, capsys):
    bag = write_bag(tmp_path / "bag.mcap", [{}, fields, {}])
    line = refused(["import", str(bag), "-o", str(tmp_path / "out.mcap")], tmp_path, capsys)
    assert line == f"cosim import: {bag}: {expected}"


def test_a_bag_of_one_message_is_refused(tmp_path, capsys):
    bag = write_bag(tmp_path / "bag.mcap", [{}])
    line = refused(["import", str(bag), "-o", str(tmp_path / "out.mcap")], tmp_path, capsys)
    assert line == (f"cosim import: {bag}: 1 sample(s); a recording needs at least 2 (it has "
                    "a step between samples)")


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
