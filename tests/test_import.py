"""`cosim import`: a CSV table and a ROS 2 MCAP bag (written here by mcap's ROS 2 writer)
become recordings that `cosim compare` reads against a twin run; the imported angles equal the
twin's recorded ones (a second path to the same numbers: export to a log, import back); bad
logs are refused naming the row or message."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from helpers_ros import FLOAT64_MULTI_ARRAY, INT32_MULTI_ARRAY, JOINT_STATE
from helpers_runs import record_scenario
from cosim.app.cli import main
from master.compare import compare_runs, read_run
from master.mcap_info import read_unit_channel


@pytest.fixture(scope="module")
def twin(tmp_path_factory):
    out = record_scenario("paper_ctc_twin", tmp_path_factory.mktemp("import") / "twin.mcap", 0.2)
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


def _imported(out):
    t, mech = read_unit_channel(out, "/mechanics")
    return t, mech, read_unit_channel(out, "/drivetrain")[1], read_unit_channel(out, "/drives")[1]


def test_a_bag_with_other_names_order_stamps_and_a_current_array(tmp_path):
    """Another robot's bag: seven joints (a gripper among them) in another order than the six
    named with --joints, zero header stamps (the log times count: 5 s on, every 10 ms),
    positions, velocities and efforts in the joint states, and the currents as
    std_msgs/msg/Float64MultiArray every 5 ms from 4.99 s. Joint k's values are k + t,
    -k rad/s, 10 k N m; its current k (t - 5 s) A, linear, so the interpolation onto the
    joint states' times is exact."""
    from mcap_ros2.writer import Writer

    order = ["gripper", "j6", "j2", "j4", "j1", "j5", "j3"]
    k_of = {name: (int(name[1]) if name != "gripper" else 0) for name in order}
    bag = tmp_path / "other.mcap"
    with open(bag, "wb") as handle:
        writer = Writer(handle)
        states = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        array = writer.register_msgdef("std_msgs/msg/Float64MultiArray", FLOAT64_MULTI_ARRAY)
        for n in range(130):  # currents 4.99 .. 5.635 s
            ns = 4_990_000_000 + 5_000_000 * n
            current = [k * (ns * 1e-9 - 5.0) for k in range(1, 7)]
            layout = {"dim": [], "data_offset": 0}
            writer.write_message("/currents", array, {"layout": layout, "data": current}, ns, ns)
        for n in range(50):  # joint states 5.0 .. 5.49 s
            ns = 5_000_000_000 + 10_000_000 * n
            t_s = ns * 1e-9
            message = {
                "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
                "name": order,
                "position": [k_of[j] + t_s for j in order],
                "velocity": [-k_of[j] for j in order],
                "effort": [10.0 * k_of[j] for j in order],
            }
            writer.write_message("/joint_states", states, message, ns, ns)
        writer.finish()
    out = tmp_path / "other_import.mcap"
    joints = "j1,j2,j3,j4,j5,j6"
    argv = ["import", str(bag), "-o", str(out), "--joints", joints, "--current-topic", "/currents"]
    assert main(argv) == 0
    t, mech, drivetrain, drives = _imported(out)
    t_abs = 5.0 + np.arange(50) * 0.01
    k = np.arange(1, 7)
    assert np.array_equal(t, np.round((t_abs - 5.0) * 1e9) / 1e9)
    assert np.max(np.abs(mech["q"] - (k + t_abs[:, None]))) < 1e-12
    assert np.array_equal(mech["qd"], np.broadcast_to(-k * 1.0, (50, 6)))
    assert np.array_equal(drivetrain["tau_j"], np.broadcast_to(10.0 * k, (50, 6)))
    assert np.max(np.abs(drives["i_q"] - k * (t_abs[:, None] - 5.0))) < 1e-12


def test_a_parquet_table_by_a_mapping_file_in_other_units(tmp_path):
    """A Parquet log whose columns come in another order than the joints, its time in us from
    1 s on, angles in deg, speeds in deg/s, efforts in mN.m, currents in mA, named by a
    mapping file: the recording holds SI values (rad, rad/s, N m, A) from t = 0."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    t_us = 1_000_000 + 2_000 * np.arange(40)
    k = np.arange(1, 7)
    deg = 10.0 * k + t_us[:, None] * 1e-6
    columns = {}
    for j in reversed(range(6)):  # joint 6 first
        columns[f"a{j + 1}"] = deg[:, j]
        columns[f"w{j + 1}"] = np.full(40, 90.0 * (j + 1))
        columns[f"m{j + 1}"] = np.full(40, 500.0 * (j + 1))
        columns[f"i{j + 1}"] = np.full(40, -250.0 * (j + 1))
    columns["stamp"] = t_us
    log = tmp_path / "log.parquet"
    pq.write_table(pa.table(columns), log)
    mapping = tmp_path / "map.yaml"
    names = lambda prefix: "[" + ", ".join(f"{prefix}{j}" for j in range(1, 7)) + "]"  # noqa: E731
    mapping.write_text(
        "time: {column: stamp, unit: us}\n"
        f"position: {{columns: {names('a')}, unit: deg}}\n"
        f"velocity: {{columns: {names('w')}, unit: deg/s}}\n"
        f"effort: {{columns: {names('m')}, unit: mN.m}}\n"
        f"current: {{columns: {names('i')}, unit: mA}}\n"
    )
    out = tmp_path / "table.mcap"
    assert main(["import", str(log), "--map", str(mapping), "-o", str(out)]) == 0
    t, mech, drivetrain, drives = _imported(out)
    assert np.max(np.abs(t - 0.002 * np.arange(40))) < 1e-12
    assert np.max(np.abs(mech["q"] - np.deg2rad(deg))) < 1e-15
    assert np.max(np.abs(mech["qd"] - k * np.pi / 2)) < 1e-15
    assert np.max(np.abs(drivetrain["tau_j"] - 0.5 * k)) < 1e-15
    assert np.max(np.abs(drives["i_q"] + 0.25 * k)) < 1e-15


def test_an_imported_log_exports_as_a_bag_that_rosbags_reads(tmp_path):
    """An import is a recording like a run's: `cosim export --format rosbag2` makes a bag of
    it, and rosbags' AnyReader decodes the joint angles the table held (in rad)."""
    from rosbags.highlevel import AnyReader

    log = tmp_path / "log.csv"
    k = np.arange(1, 7)
    with open(log, "w", newline="") as handle:
        w = csv.writer(handle)
        w.writerow(["t"] + [f"q{j}" for j in k])
        for n in range(5):
            w.writerow([repr(0.01 * n)] + [repr(float(0.1 * j + n)) for j in k])
    out = tmp_path / "log.mcap"
    assert (
        main(["import", str(log), "--position", ",".join(f"q{j}" for j in k), "-o", str(out)]) == 0
    )
    assert main(["export", str(out), "--format", "rosbag2", "-o", str(tmp_path / "bag")]) == 0
    with AnyReader([tmp_path / "bag"]) as reader:
        q = [reader.deserialize(raw, c.msgtype).q for c, _, raw in reader.messages()]
    assert np.max(np.abs(np.array(q) - (0.1 * k + np.arange(5)[:, None]))) < 1e-15


def _states_bag(path, states, extra=()):
    """A bag of sensor_msgs/msg/JointState: ``states`` on /joint_states and ``extra`` on
    /extra, each (log time ns, header stamp ns, names, values: positions or efforts)."""
    from mcap_ros2.writer import Writer

    with open(path, "wb") as handle:
        writer = Writer(handle)
        schema = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        for topic, rows, key in (
            ("/joint_states", states, "position"),
            ("/extra", extra, "effort"),
        ):
            for log_ns, stamp_ns, names, values in rows:
                message = {
                    "header": {
                        "stamp": {"sec": stamp_ns // 10**9, "nanosec": stamp_ns % 10**9},
                        "frame_id": "",
                    },
                    "name": names,
                    "position": [],
                    "velocity": [],
                    "effort": [],
                }
                message[key] = list(values)
                writer.write_message(topic, schema, message, log_ns, log_ns)
        writer.finish()
    return path


JOINTS = [f"j{k}" for k in range(1, 7)]


def _refused(argv, capsys) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err.strip()


def test_bag_problems_name_the_message(tmp_path, capsys):
    """Seven joints without --joints; a joint state at the time of the one before; efforts
    on /extra that end before the joint states do: refused, naming the message (its number
    among the bag's messages read) and the times."""
    ms = 10**6
    seven = ["gripper", *JOINTS]
    bag = _states_bag(
        tmp_path / "seven.mcap", [(k * ms + ms, 0, seven, [0.0] * 7) for k in range(3)]
    )
    err = _refused(["import", str(bag), "-o", str(tmp_path / "x.mcap")], capsys)
    assert err == (
        f"cosim import: {bag}: message 0: expected 6 joints, got 7 "
        "(gripper, j1, j2, j3, j4, j5, j6); name them with --joints"
    )
    times = [1, 2, 3, 3, 4]  # ms: message 3 repeats message 2's time
    bag = _states_bag(tmp_path / "same.mcap", [(t * ms, 0, JOINTS, [0.0] * 6) for t in times])
    err = _refused(["import", str(bag), "-o", str(tmp_path / "x.mcap")], capsys)
    assert err == (
        f"cosim import: {bag}: message 3: time 0.003 s does not increase (previous message 0.003 s)"
    )
    states = [(t * ms, 0, JOINTS, [0.0] * 6) for t in range(1, 6)]
    extra = [(t * ms, 0, JOINTS, [1.0] * 6) for t in range(0, 4)]
    bag = _states_bag(tmp_path / "short.mcap", states, extra)
    argv = ["import", str(bag), "-o", str(tmp_path / "x.mcap"), "--current-topic", "/extra"]
    err = _refused(argv, capsys)
    assert err == (
        f"cosim import: {bag}: /extra covers 0 .. 0.003 s, the joint states 0.001 .. 0.005 s"
    )
    extra = [(t * ms, 0, JOINTS, [1.0] * 6) for t in range(2, 7)]  # starts late
    bag = _states_bag(tmp_path / "late.mcap", states, extra)
    argv[1] = str(bag)
    err = _refused(argv, capsys)
    assert err == (
        f"cosim import: {bag}: /extra covers 0.002 .. 0.006 s, the joint states 0.001 .. 0.005 s"
    )


def test_efforts_on_a_second_topic_are_placed_by_their_header_stamps(tmp_path):
    """Efforts logged 0.5 s late (their log times), stamped when measured: the stamps place
    them (effort k ms at the joint state stamped k ms, k = 1..5)."""
    ms = 10**6
    states = [(k * ms, k * ms, JOINTS, [0.0] * 6) for k in range(1, 6)]
    extra = [(k * ms + 500 * ms, k * ms, JOINTS, [float(k)] * 6) for k in range(1, 6)]
    bag = _states_bag(tmp_path / "late_log.mcap", states, extra)
    out = tmp_path / "x.mcap"
    assert main(["import", str(bag), "-o", str(out), "--effort-topic", "/extra"]) == 0
    drivetrain = read_unit_channel(out, "/drivetrain")[1]
    assert drivetrain["tau_j"][:, 0].tolist() == [1.0, 2.0, 3.0, 4.0, 5.0]


def test_joint_states_logged_with_a_growing_delay_are_placed_by_their_header_stamps(tmp_path):
    """Joint states stamped every 10 ms from 1.5 s (header sec 1, nanosec 5e8 + 1e7 k),
    logged k**2 ms after their stamps: the stamps give the times, 0, 10, .., 40 ms."""
    ms = 10**6
    states = [
        (1500 * ms + 10 * k * ms + k * k * ms, 1500 * ms + 10 * k * ms, JOINTS, [0.0] * 6)
        for k in range(5)
    ]
    bag = _states_bag(tmp_path / "delayed.mcap", states)
    out = tmp_path / "x.mcap"
    assert main(["import", str(bag), "-o", str(out)]) == 0
    t = read_unit_channel(out, "/mechanics")[0]
    assert np.array_equal(t, [0.0, 0.01, 0.02, 0.03, 0.04])


def test_a_bag_of_more_joint_states_than_small_integers_is_read_whole(tmp_path):
    """300 joint states (more than CPython's cached small ints, 256), joint j's angle j + n
    mrad in message n: every message is read."""
    ms = 10**6
    states = [(n * ms + ms, 0, JOINTS, [j + 1e-3 * n for j in range(6)]) for n in range(300)]
    bag = _states_bag(tmp_path / "long.mcap", states)
    out = tmp_path / "x.mcap"
    assert main(["import", str(bag), "-o", str(out)]) == 0
    q = read_unit_channel(out, "/mechanics")[1]["q"]
    expected = np.arange(6)[None, :] + 1e-3 * np.arange(300)[:, None]
    assert q.shape == (300, 6) and np.max(np.abs(q - expected)) < 1e-12


def test_a_current_topic_of_another_array_type_is_refused(tmp_path, capsys):
    """Currents as std_msgs/msg/Int32MultiArray (whole numbers, not the Float64MultiArray
    read): refused, naming the message and the two types read."""
    from mcap_ros2.writer import Writer

    ms = 10**6
    bag = _states_bag(tmp_path / "ints.mcap", [(k * ms, 0, JOINTS, [0.0] * 6) for k in (1, 2)])
    with open(bag, "wb") as handle:
        writer = Writer(handle)
        states = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        ints = writer.register_msgdef("std_msgs/msg/Int32MultiArray", INT32_MULTI_ARRAY)
        for k in (1, 2):
            header = {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
            state = {
                "header": header,
                "name": JOINTS,
                "position": [0.0] * 6,
                "velocity": [],
                "effort": [],
            }
            writer.write_message("/joint_states", states, state, k * ms, k * ms)
            array = {"layout": {"dim": [], "data_offset": 0}, "data": [k] * 6}
            writer.write_message("/currents", ints, array, k * ms, k * ms)
        writer.finish()
    argv = ["import", str(bag), "-o", str(tmp_path / "x.mcap"), "--current-topic", "/currents"]
    err = _refused(argv, capsys)
    assert err == (
        f"cosim import: {bag}: message 1: type std_msgs/msg/Int32MultiArray, expected "
        "sensor_msgs/msg/JointState or std_msgs/msg/Float64MultiArray"
    )


def test_a_file_named_mcap_that_is_not_one_is_refused(tmp_path, capsys):
    """A CSV table saved as .mcap: mcap finds no magic bytes; refused in one line."""
    bag = tmp_path / "table.mcap"
    bag.write_text("stamp_ms,j1\n0,0.0\n")
    err = _refused(["import", str(bag), "-o", str(tmp_path / "x.mcap")], capsys)
    assert err.startswith(f"cosim import: {bag}: not a readable ROS 2 MCAP bag ("), err


def _csv(path, times, first=None):
    with open(path, "w", newline="") as handle:
        w = csv.writer(handle)
        w.writerow(["t", *JOINTS])
        for k, t in enumerate(times):
            w.writerow([repr(t)] + [repr(first[k] if first and k < len(first) else 0.0)] * 6)
    return path


def test_table_problems_name_the_row(tmp_path, capsys):
    """Rows count from 1 after the header: a value that is not a number in row 2, a time
    within a nanosecond of the row before, a time going back in the last row; an unreadable
    Parquet file names the reader's reason."""
    flags = ["--position", ",".join(JOINTS), "-o", str(tmp_path / "x.mcap")]
    log = _csv(tmp_path / "nan.csv", [0.0, 0.1, 0.2], first=[0.0, float("nan")])
    err = _refused(["import", str(log), *flags], capsys)
    assert err == f"cosim import: {log}: row 2: column j1: value is not a finite number"
    log = _csv(tmp_path / "close.csv", [0.0, 0.5, 0.5 + 4e-10, 1.0])
    err = _refused(["import", str(log), *flags], capsys)
    assert err == (
        f"cosim import: {log}: row 3: time 0.5000000004 s is within a nanosecond of "
        "the previous row's 0.5 s (a recording's times are whole nanoseconds)"
    )
    log = _csv(tmp_path / "back.csv", [0.0, 0.1, 0.2, 0.3, 0.25])  # an odd number of rows
    err = _refused(["import", str(log), *flags], capsys)
    assert err == f"cosim import: {log}: row 5: time 0.25 s does not increase (previous row 0.3 s)"
    broken = tmp_path / "broken.parquet"
    broken.write_bytes(b"not a parquet file")
    err = _refused(["import", str(broken), *flags], capsys)
    assert err == (
        f"cosim import: {broken}: cannot read the table: Parquet magic bytes not found in "
        "footer. Either the file is corrupted or this is not a parquet file."
    )


def test_without_o_the_recording_goes_to_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    log = _csv(tmp_path / "shift.csv", [0.0, 0.1, 0.2])
    assert main(["import", str(log), "--position", ",".join(JOINTS)]) == 0
    assert (tmp_path / "runs" / "shift.mcap").is_file()


def test_efforts_in_n_m_are_imported_unchanged(tmp_path):
    """N.m (the default, and as --effort-unit N.m, N*m or Nm) is the recording's own unit of
    drivetrain.tau_j: the efforts are the table's numbers; mN.m divides them by 1000."""
    efforts = [f"e{k}" for k in range(1, 7)]
    log = tmp_path / "efforts.csv"
    with open(log, "w", newline="") as handle:
        w = csv.writer(handle)
        w.writerow(["t", *JOINTS, *efforts])
        for k in range(3):
            w.writerow([0.1 * k, *[0.0] * 6, *[1.5 * k - 2.0 + j for j in range(6)]])
    expected = np.array([[1.5 * k - 2.0 + j for j in range(6)] for k in range(3)])
    for unit, factor in ((None, 1.0), ("N.m", 1.0), ("N*m", 1.0), ("Nm", 1.0), ("mN.m", 1e-3)):
        out = tmp_path / f"{unit or 'default'}.mcap".replace("*", "x")
        flags = ["--position", ",".join(JOINTS), "--effort", ",".join(efforts), "-o", str(out)]
        assert main(["import", str(log), *flags, *(["--effort-unit", unit] if unit else [])]) == 0
        tau_j = read_unit_channel(out, "/drivetrain")[1]["tau_j"]
        assert np.array_equal(tau_j, expected * factor), unit


def _log_times_ns(path) -> list[int]:
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        return [
            m.log_time for _, c, m in make_reader(stream).iter_messages() if c.topic == "/mechanics"
        ]


def test_times_are_whole_nanoseconds_counted_from_the_first_sample(tmp_path, capsys):
    """A recording's times are the samples' times from the first one, rounded to whole
    nanoseconds: 0, 1.4, 1.6 and 10.2 ns are written 0, 1, 2 and 10 ns; 0, 0.6, 1.4 and 10.3 ns
    are refused at the third sample, which rounds to the second's 1 ns (counted from the last
    sample, 0.6 and 1.4 would round apart, to -10 and -9 ns)."""
    flags = ["--position", ",".join(JOINTS), "--time-unit", "ns"]
    log = _csv(tmp_path / "apart.csv", [0.0, 1.4, 1.6, 10.2])
    assert main(["import", str(log), *flags, "-o", str(tmp_path / "apart.mcap")]) == 0
    assert _log_times_ns(tmp_path / "apart.mcap") == [0, 1, 2, 10]
    log = _csv(tmp_path / "close.csv", [0.0, 0.6, 1.4, 10.3])
    err = _refused(["import", str(log), *flags, "-o", str(tmp_path / "close.mcap")], capsys)
    assert f"{log}: row 3: time 1.4e-09 s is within a nanosecond of the previous row's" in err


def test_a_span_past_64_bit_nanoseconds_is_refused(tmp_path, capsys):
    """2**63 - 1 ns is the longest span an int64 log time holds. 9223372036.854776 s, the
    double nearest 2**63 ns, is 2**63 ns once multiplied by 1e9 (in double arithmetic, as the
    writer does): refused in one line (it used to pass the check and fail in the writer with a
    traceback). The double below it, 9223372036.854774 s, is 2**63 - 1024 ns: imported, its
    last time within a microsecond of the table's exact value."""
    from fractions import Fraction

    flags = ["--position", ",".join(JOINTS)]
    longest = float(np.nextafter(9223372036.854776, 0.0))
    assert 9223372036.854776 * 1e9 == 2**63 and longest * 1e9 == 2**63 - 1024
    log = _csv(tmp_path / "long.csv", [0.0, 9223372036.854776])
    err = _refused(["import", str(log), *flags, "-o", str(tmp_path / "long.mcap")], capsys)
    # both numbers to the digit that tells them apart: the span as it was read, the limit exact
    assert (
        f"{log}: the times span 9223372036.854776 s; a recording holds at most "
        "9223372036.854775807 s" in err
    )
    log = _csv(tmp_path / "longest.csv", [0.0, longest])
    assert main(["import", str(log), *flags, "-o", str(tmp_path / "longest.mcap")]) == 0
    last = _log_times_ns(tmp_path / "longest.mcap")[-1]
    assert abs(last - Fraction(longest) * 10**9) < 1000 and last < 2**63
