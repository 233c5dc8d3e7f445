"""`cosim import`: a CSV table and a ROS 2 MCAP bag (written here by mcap's ROS 2 writer)
become recordings that `cosim compare` reads against a twin run; the imported angles equal the
twin's recorded ones (a second path to the same numbers: export to a log, import back); bad
logs are refused naming the row or message."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from cosim.app.cli import main
from cosim.app.locations import build_stale_fmus, fmu_search, SCENARIO_DIR
from master.compare import compare_runs, read_run
from master.mcap_info import read_unit_channel
from master.run import run_scenario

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


@pytest.fixture(scope="module")
def twin(tmp_path_factory):
    build_stale_fmus()
    out = tmp_path_factory.mktemp("import") / "twin.mcap"
    run_scenario(
        SCENARIO_DIR / "paper_ctc_twin.yaml",
        out,
        stop_time=0.2,
        fmu_search=fmu_search(),
        progress=False,
    )
    t, mech = read_unit_channel(out, "/mechanics")
    _, drives = read_unit_channel(out, "/drives")
    return out, t, mech["q"], drives["i_q"]


def _write_csv(path, t, q, i_q, rows=None):
    with open(path, "w", newline="") as handle:
        w = csv.writer(handle)
        w.writerow(["stamp_ms"] + [f"j{k}" for k in range(1, 7)] + [f"c{k}" for k in range(1, 7)])
        for k in range(len(t)) if rows is None else rows:
            w.writerow(
                [repr(float(t[k] * 1e3))]
                + [repr(float(v)) for v in np.rad2deg(q[k])]
                + [repr(float(v)) for v in i_q[k]]
            )


def _check_against_twin(imported, twin_run, t, q):
    _, q_imported = (
        read_unit_channel(imported, "/mechanics")[0],
        read_unit_channel(imported, "/mechanics")[1]["q"],
    )
    assert np.max(np.abs(q_imported - q)) < 1e-12  # deg -> rad and back: rounding only
    result = compare_runs(read_run(twin_run), read_run(imported), ["mechanics.q", "drives.i_q"])
    names = {d.name for d in result.diffs}
    assert {f"mechanics.q[{k}]" for k in range(1, 7)} <= names
    assert max(d.max_abs for d in result.diffs) < 1e-9


def test_csv_import_compares_against_the_twin(twin, tmp_path):
    run, t, q, i_q = twin
    log = tmp_path / "log.csv"
    _write_csv(log, t, q, i_q)
    out = tmp_path / "measured.mcap"
    assert (
        main(
            [
                "import",
                str(log),
                "-o",
                str(out),
                "--time",
                "stamp_ms",
                "--time-unit",
                "ms",
                "--position",
                "j1,j2,j3,j4,j5,j6",
                "--position-unit",
                "deg",
                "--current",
                "c1,c2,c3,c4,c5,c6",
            ]
        )
        == 0
    )
    _check_against_twin(out, run, t, q)
    assert main(["compare", str(run), str(out), "--signals", "mechanics.q"]) == 0


def test_ros2_bag_import_compares_against_the_twin(twin, tmp_path):
    from mcap_ros2.writer import Writer

    run, t, q, i_q = twin
    bag = tmp_path / "bag.mcap"
    names = [f"joint_{k}" for k in range(1, 7)]
    with open(bag, "wb") as handle:
        writer = Writer(handle)
        schema = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        for k in range(len(t)):
            ns = int(round(t[k] * 1e9)) + 1_000_000_000
            stamp = {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}
            writer.write_message(
                "/joint_states",
                schema,
                {
                    "header": {"stamp": stamp, "frame_id": ""},
                    "name": names,
                    "position": list(q[k]),
                    "velocity": [],
                    "effort": [],
                },
                log_time=ns,
                publish_time=ns,
            )
            writer.write_message(
                "/motor_currents",
                schema,
                {
                    "header": {"stamp": stamp, "frame_id": ""},
                    "name": names,
                    "position": [],
                    "velocity": [],
                    "effort": list(i_q[k]),
                },
                log_time=ns,
                publish_time=ns,
            )
        writer.finish()
    out = tmp_path / "bag_import.mcap"
    assert main(["import", str(bag), "-o", str(out), "--current-topic", "/motor_currents"]) == 0
    _check_against_twin(out, run, t, q)


@pytest.mark.parametrize(
    "defect, expected",
    [
        ("time", "row 4: time"),
        ("nan", "row 3: column j2"),
        ("column", "missing column(s) jX"),
        ("unit", "unit 'grad' unknown"),
    ],
)
def test_bad_csv_names_the_row(twin, tmp_path, capsys, defect, expected):
    run, t, q, i_q = twin
    t, q = t.copy(), q.copy()
    if defect == "time":
        t[3] = t[2]
    if defect == "nan":
        q[2, 1] = np.nan
    log = tmp_path / "bad.csv"
    _write_csv(log, t, q, i_q, rows=range(10))
    columns = "j1,j2,j3,j4,j5," + ("jX" if defect == "column" else "j6")
    code = main(
        [
            "import",
            str(log),
            "-o",
            str(tmp_path / "x.mcap"),
            "--time",
            "stamp_ms",
            "--time-unit",
            "ms",
            "--position",
            columns,
            "--position-unit",
            "grad" if defect == "unit" else "deg",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2, err
    assert expected in err, err
    assert "Traceback" not in err
