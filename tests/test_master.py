"""The co-simulation master: scenario validation with file:line, failure paths that still
leave a readable MCAP, events, decimation, swapping a unit, and the CLI's exit codes."""

from __future__ import annotations

import ctypes
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fmu_sources import drivetrain
from fmu_sources.build import UnitSpec, build_fmu, fmi_headers
from master.fmi2 import FMI2_SIGNATURES
from master.cli import EXIT_FAILED, EXIT_OK, EXIT_USAGE
from master.mcap_info import read_summary, read_unit_channel
from master.observer import Observer
from master.run import run_scenario
from master.scenario import ScenarioError, load_scenario
from master.schedule import SimulationError
from master.system import build_system

import faulty_slave

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fmu_dir(fmu_dir, tmp_path_factory):
    """The session's shipped FMUs (linked, not built again) beside a Python drivetrain."""
    out = tmp_path_factory.mktemp("fmus")
    for shipped in fmu_dir.glob("*.fmu"):
        (out / shipped.name).symlink_to(shipped)
    build_fmu(drivetrain.python_unit_specs()[0], out)
    return out


@pytest.fixture(scope="module")
def faulty_dir(tmp_path_factory):
    """A unit that fails on purpose (tests/faulty_slave.py, a Python FMU), alone: none of the
    robot's FMUs."""
    out = tmp_path_factory.mktemp("faulty")
    spec = UnitSpec(
        "faulty",
        faulty_slave.FaultySlave.table,
        "fails on purpose",
        slave="faulty_slave:FaultySlave",
    )
    build_fmu(spec, out)
    return out


CHAIN = """\
name: chain
stop_time: 0.05
units:
  controller: {fmu: controller.fmu, step: 1.0e-3, parameters: {mode: computed_torque}}
  drives: {fmu: ideal_drives.fmu, step: 1.0e-3}
  drivetrain: {fmu: drivetrain.fmu, step: 1.0e-3}
  mechanics:
    fmu: mechanics.fmu
    step: 1.0e-3
    inputs: {f_ext: [0, 0, 0, 0, 0, 0]}
connections:
  - mechanics.q -> controller.q_meas
  - mechanics.qd -> controller.qd_meas
"""


# The same shape on the small FMUs of tests/c_fmus.py (none of the robot's): a PD regulator,
# a drive with direct feedthrough, a unit not connected to them (a counter) and a plant of two
# masses, whose Real vectors x[1], x[2] have units; regulator.cmd -> drive.cmd -> plant.force
# are connected by name (auto_connect).
SMALL_CHAIN = """\
name: chain
stop_time: 0.05
units:
  regulator: {fmu: regulator.fmu, step: 1.0e-3, parameters: {mode: pd}}
  drive: {fmu: drive.fmu, step: 1.0e-3}
  clock: {fmu: counter.fmu, step: 1.0e-3}
  plant:
    fmu: plant.fmu
    step: 1.0e-3
    inputs: {f_ext: [0, 0]}
connections:
  - plant.x -> regulator.x_meas
  - plant.v -> regulator.v_meas
"""


def write(tmp_path, text, name="scenario.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def problems_of(path, fmu_dir, strict=False):
    try:
        scenario = load_scenario(path)
    except ScenarioError as exc:
        return [str(p) for p in exc.problems]
    return [str(p) for p in build_system(scenario, [fmu_dir], strict)[1]]


# ---- validation: every problem, each with file:line ---------------------------------------


def line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def test_valid_chain_has_no_problems(tmp_path, small_fmu_dir):
    assert problems_of(write(tmp_path, SMALL_CHAIN), small_fmu_dir) == []


@pytest.mark.parametrize(
    "edit, needle, expected",
    [
        (
            lambda t: t.replace("stop_time: 0.05", "stop_time: 0.05\nstop_tme: 1"),
            "stop_tme",
            "stop_tme: unknown key",
        ),
        (
            lambda t: t.replace("step: 1.0e-3, parameters: {mode", "step: fast, parameters: {mode"),
            "step: fast",
            "units.regulator.step: Input should be a valid number",
        ),
        (
            lambda t: t.replace("drive.fmu", "missing_drive.fmu"),
            "missing_drive",
            "units.drive.fmu: FMU 'missing_drive.fmu' not found",
        ),
        (
            lambda t: t.replace("plant.v -> regulator.v_meas", "plant.vdot -> regulator.v_meas"),
            "plant.vdot",
            "no variable 'vdot' in plant",
        ),
        (
            lambda t: t.replace("plant.v -> regulator.v_meas", "regulator.v_meas -> plant.v"),
            "regulator.v_meas ->",
            "regulator.v_meas[1] is an input; a connection goes from an output to an input",
        ),
        (
            lambda t: t.replace("plant.v -> regulator.v_meas", "plant.a -> regulator.v_meas"),
            "plant.a",
            "unit mismatch: plant.a[1] is in m/s2, regulator.v_meas[1] expects m/s",
        ),
        (
            lambda t: t.replace("  - plant.v -> regulator.v_meas\n", ""),
            "  regulator:",
            "input v_meas[1] is not connected",
        ),
        (
            lambda t: t.replace("parameters: {mode: pd}", "parameters: {mdoe: pd}"),
            "mdoe",
            "no variable 'mdoe' in regulator.fmu",
        ),
    ],
)
def test_each_validation_problem_names_file_line_key(
    tmp_path, small_fmu_dir, edit, needle, expected
):
    text = edit(SMALL_CHAIN)
    path = write(tmp_path, text)
    problems = problems_of(path, small_fmu_dir, strict=True)
    line = line_of(text, needle)
    assert any(p.startswith(f"{path}:{line}:") and expected in p for p in problems), problems


def test_step_not_multiple_of_explicit_base_step(tmp_path, small_fmu_dir):
    text = SMALL_CHAIN.replace("stop_time: 0.05", "stop_time: 0.05\nbase_step: 1.0e-3").replace(
        "drive: {fmu: drive.fmu, step: 1.0e-3}", "drive: {fmu: drive.fmu, step: 2.5e-3}"
    )
    path = write(tmp_path, text)
    line = line_of(text, "step: 2.5e-3")
    assert any(
        p.startswith(
            f"{path}:{line}: units.drive.step: step 0.0025 s is not an "
            "integer multiple of the base step 0.001 s"
        )
        for p in problems_of(path, small_fmu_dir)
    )


def test_all_problems_reported_at_once(tmp_path, small_fmu_dir):
    text = SMALL_CHAIN.replace(
        "plant.v -> regulator.v_meas", "plant.vdot -> regulator.v_meas"
    ).replace("drive.fmu", "nope.fmu")
    assert len(problems_of(write(tmp_path, text), small_fmu_dir)) >= 2


def test_algebraic_loop_names_units_and_variables(tmp_path, small_fmu_dir):
    """Two drives (force follows cmd at once: direct feedthrough) fed by each other."""
    text = """\
name: loop
stop_time: 0.01
auto_connect: false
units:
  a: {fmu: drive.fmu, step: 1.0e-3}
  b: {fmu: drive.fmu, step: 1.0e-3}
connections:
  - a.force -> b.cmd
  - b.force -> a.cmd
"""
    problems = problems_of(write(tmp_path, text), small_fmu_dir)
    loop = [p for p in problems if "algebraic loop" in p]
    assert loop and "a, b" in loop[0] and "a.force[1] -> b.cmd[1]" in loop[0]


# ---- running, recording, failures -------------------------------------------------------------


def test_run_records_every_output_and_metadata(tmp_path, small_fmu_dir):
    path = write(tmp_path, SMALL_CHAIN)
    out = tmp_path / "chain.mcap"
    summary = run_scenario(path, out, fmu_search=[small_fmu_dir], progress=False)
    assert summary.simulated_s == pytest.approx(0.05) and out.exists()
    channels, metadata, attachments, (t0, t1) = read_summary(out)
    topics = {c.topic: c for c in channels}
    assert set(topics) >= {"/regulator", "/drive", "/clock", "/plant"}
    assert topics["/plant"].count == 51  # t = 0 and 50 steps
    assert metadata["run"]["status"] == "ok" and "scenario" in metadata
    assert attachments[0][0] == "scenario.yaml"
    assert t0 == 0 and t1 == 50_000_000  # simulated time in ns
    t, fields = read_unit_channel(out, "/plant")
    assert fields["x"].shape == (51, 2) and np.all(np.diff(t) > 0)


def test_decimation(tmp_path, small_fmu_dir):
    """Decimation 5 keeps every 5th sample from t = 0: the full run's samples at 0, 5, ...,
    50 ms, value for value; the other units keep all theirs."""
    text = SMALL_CHAIN.replace(
        "    step: 1.0e-3\n    inputs", "    step: 1.0e-3\n    decimation: 5\n    inputs"
    )
    out, full = tmp_path / "decimated.mcap", tmp_path / "full.mcap"
    run_scenario(write(tmp_path, text), out, fmu_search=[small_fmu_dir], progress=False)
    run_scenario(
        write(tmp_path, SMALL_CHAIN, "full.yaml"), full, fmu_search=[small_fmu_dir], progress=False
    )
    counts = {c.topic: c.count for c in read_summary(out)[0]}
    assert counts["/plant"] == 11 and counts["/regulator"] == 51
    t, kept = read_unit_channel(out, "/plant")
    t_full, every = read_unit_channel(full, "/plant")
    assert np.ptp(every["x"][:, 0]) > 0  # it moves
    assert np.array_equal(t, t_full[::5]) and np.array_equal(kept["x"], every["x"][::5])


def test_event_changes_the_motion_only_after_its_time(tmp_path, small_fmu_dir):
    base = tmp_path / "base.mcap"
    search = [small_fmu_dir]
    run_scenario(write(tmp_path, SMALL_CHAIN, "a.yaml"), base, fmu_search=search, progress=False)
    pushed = tmp_path / "pushed.mcap"
    text = SMALL_CHAIN + 'events:\n  - {time: 0.02, set: "plant.f_ext[1]", value: -200.0}\n'
    run_scenario(write(tmp_path, text, "b.yaml"), pushed, fmu_search=search, progress=False)
    t, a = read_unit_channel(base, "/plant")
    _, b = read_unit_channel(pushed, "/plant")
    before = t <= 0.02 + 1e-12
    assert np.array_equal(a["x"][before], b["x"][before])
    # the step that starts at 0.02 s already feels the push: the acceleration at its end
    # differs (by the 200 N on 1 kg)
    first = np.argmin(before)
    assert t[first] == pytest.approx(0.021)
    assert np.abs(a["a"][first] - b["a"][first]).max() > 1.0


def _faulty_scenario(tmp_path, **params) -> Path:
    values = ", ".join(f"{k}: {v}" for k, v in params.items())
    return write(
        tmp_path,
        f"""\
name: faulty
stop_time: 0.1
units:
  f: {{fmu: faulty.fmu, step: 1.0e-3, parameters: {{{values}}}, inputs: {{u: 1.0}}}}
""",
    )


@pytest.mark.parametrize(
    "params, reason",
    [
        ({"error_time": 0.03}, "deliberate failure at t = 0.0300"),
        ({"nan_time": 0.04}, "y = nan at t = 0.041 s is not finite"),  # the unit refuses it
    ],
)
def test_failed_run_leaves_readable_mcap_with_reason(tmp_path, faulty_dir, params, reason):
    out = tmp_path / "failed.mcap"
    with pytest.raises(SimulationError) as info:
        run_scenario(
            _faulty_scenario(tmp_path, **params), out, fmu_search=[faulty_dir], progress=False
        )
    assert reason in str(info.value) and info.value.unit == "f"
    channels, metadata, _, (_, t_end) = read_summary(out)
    assert metadata["run"]["status"] == "failed" and reason in metadata["run"]["reason"]
    assert metadata["run"]["failed_unit"] == "f"
    t, fields = read_unit_channel(out, "/f")
    assert t[-1] <= 0.041 and np.allclose(fields["y"][1:10], 1.0 + t[1:10])  # what ran


def test_ctrl_c_leaves_readable_mcap_and_exits_1(tmp_path, small_fmu_dir):
    # 10^6 steps of 1 ms: far more than the small units run before the signal
    path = write(tmp_path, SMALL_CHAIN.replace("stop_time: 0.05", "stop_time: 1000.0"))
    out = tmp_path / "interrupted.mcap"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "tests")]))
    script = (
        "import sys; from pathlib import Path; from cosim.app import cli, locations; "
        f"locations.fmu_search = lambda: [Path('{small_fmu_dir}')]; "
        "locations.build_stale_fmus = lambda *_: []; "  # the test's FMUs, not the project's
        f"sys.exit(cli.main(['run', '{path}', '-o', '{out}']))"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script],
        cwd=small_fmu_dir.parent,
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )
    part = out.with_name(out.name + ".part")
    deadline = time.time() + 60
    while not part.exists() or part.stat().st_size < 100_000:  # steps are being recorded
        assert time.time() < deadline and proc.poll() is None, proc.stderr.read()
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == EXIT_FAILED, err
    metadata = read_summary(out)[1]
    assert metadata["run"]["status"] == "failed" and "interrupted" in metadata["run"]["reason"]
    assert 0 < float(metadata["run"]["simulated_s"]) < 1000


# ---- the native stepping loop against the Python one ---------------------------------------

VIEWER = """\
viewer:
  unit: mechanics
  frames: [link1, link2, link3, link4, link5, link6]
  tf_rate_hz: 300
"""


MULTIRATE = (
    CHAIN.replace(
        """  mechanics:
    fmu: mechanics.fmu
    step: 1.0e-3""",
        """  mechanics:
    fmu: mechanics.fmu
    step: 5.0e-4""",
    ).replace(
        "drives: {fmu: ideal_drives.fmu, step: 1.0e-3}",
        "drives: {fmu: ideal_drives.fmu, step: 2.0e-3, decimation: 3}",
    )
    + """\
events:
  - {time: 0.0125, set: "mechanics.f_ext[3]", value: -200.0}
"""
    + VIEWER
)


class _OutputsOnly:
    """A recorder hook that knows only on_output (as older hooks do): it counts what it sees."""

    def __init__(self):
        self.seen = []

    def on_start(self, sim, writer) -> None:
        pass

    def on_output(self, unit, t_ns, outputs) -> None:
        self.seen.append((unit, t_ns, outputs.copy()))


def _file_messages(path: Path) -> list:
    """Every message in file order: (topic, log time, publish time, data)."""
    from mcap.reader import make_reader

    with path.open("rb") as handle:
        return [
            (c.topic, m.log_time, m.publish_time, m.data)
            for _, c, m in make_reader(handle).iter_messages(log_time_order=False)
        ]


def _run_fields(path: Path) -> dict:
    run = read_summary(path)[1]["run"]
    return {k: v for k, v in run.items() if not k.startswith(("wall_", "fmi_calls"))}


VIEWED = (
    CHAIN
    + """\
events:
  - {time: 0.013, set: "mechanics.f_ext[3]", value: -200.0}
"""
    + VIEWER
)


@pytest.mark.parametrize(
    "text, counts",
    [
        (MULTIRATE, {"/mechanics": 101, "/drives": 9}),  # t = 0 and 100 steps; every 3rd of 26
        (VIEWED, {"/mechanics": 51, "/drives": 51, "/tf": 13}),
    ],
)  # 1 ms; /tf >= 3.33 ms apart
def test_native_loop_records_what_the_python_loop_records(
    tmp_path, fmu_dir, monkeypatch, text, counts
):
    """Multi-rate (0.5, 1, 2 ms) with decimation, or one rate; a refreshed feedthrough unit,
    an event and the viewer channels: the C loop with batches of any size writes the Python
    loop's messages, byte for byte and in the same order, and the same summary."""
    from master.schedule import Simulation

    path = write(tmp_path, text)
    runs = {}
    for label, engine, batch_wall in (
        ("python", "python", None),
        ("native", "native", None),
        ("native, 1-step batches", "native", 1e-12),
    ):
        if batch_wall is not None:
            monkeypatch.setattr(Simulation, "BATCH_WALL_S", batch_wall)
        out = tmp_path / f"{label}.mcap"
        summary = run_scenario(path, out, fmu_search=[fmu_dir], progress=False, engine=engine)
        runs[label] = (summary, _file_messages(out), _run_fields(out))
    reference, messages, fields = runs["python"]
    assert {"/tf", "/joint_states", "/controller", "/drivetrain"} <= {m[0] for m in messages}
    for topic, count in counts.items():
        assert sum(m[0] == topic for m in messages) == count, topic
    for label in ("native", "native, 1-step batches"):
        summary, other, other_fields = runs[label]
        assert other == messages, label
        assert other_fields == fields and summary.steps == reference.steps
        assert summary.fmi_calls == reference.fmi_calls and summary.max_abs == reference.max_abs


# SMALL_CHAIN multi-rate: the plant at 0.5 ms, the drive (direct feedthrough) at 2 ms recorded
# every 3rd step, the others at 1 ms, and an event.
SMALL_MULTIRATE = (
    SMALL_CHAIN.replace(
        "    fmu: plant.fmu\n    step: 1.0e-3", "    fmu: plant.fmu\n    step: 5.0e-4"
    ).replace(
        "drive: {fmu: drive.fmu, step: 1.0e-3}",
        "drive: {fmu: drive.fmu, step: 2.0e-3, decimation: 3}",
    )
    + 'events:\n  - {time: 0.0125, set: "plant.f_ext[1]", value: -200.0}\n'
)


def test_native_loop_feeds_outputs_only_hooks_in_step_order(tmp_path, small_fmu_dir):
    path = write(tmp_path, SMALL_MULTIRATE)
    seen, messages = {}, {}
    for engine in ("python", "native"):
        hook = _OutputsOnly()
        out = tmp_path / f"{engine}.mcap"
        run_scenario(
            path,
            out,
            fmu_search=[small_fmu_dir],
            progress=False,
            engine=engine,
            extra_channels=hook,
        )
        seen[engine], messages[engine] = hook.seen, _file_messages(out)
    # every step of every unit, decimated or not, and t = 0: regulator 1 ms, drive 2 ms, clock
    # 1 ms, plant 0.5 ms over 50 ms
    assert len(seen["python"]) == 1 + 50 + 1 + 25 + 1 + 50 + 1 + 100
    assert [(u, t) for u, t, _ in seen["native"]] == [(u, t) for u, t, _ in seen["python"]]
    assert all(np.array_equal(a, b) for (_, _, a), (_, _, b) in zip(seen["native"], seen["python"]))
    assert messages["native"] == messages["python"]


@pytest.mark.parametrize("params", [{"error_time": 0.03}, {"nan_time": 0.04}])
def test_native_loop_fails_where_the_python_loop_fails(tmp_path, faulty_dir, params):
    path = _faulty_scenario(tmp_path, **params)
    results = {}
    for engine in ("python", "native"):
        out = tmp_path / f"{engine}.mcap"
        with pytest.raises(SimulationError) as info:
            run_scenario(path, out, fmu_search=[faulty_dir], progress=False, engine=engine)
        error = info.value
        results[engine] = (
            str(error),
            error.unit,
            error.t,
            error.variable,
            _file_messages(out),
            _run_fields(out),
        )
    assert results["native"] == results["python"]


# ---- swapping a unit ---------------------------------------------------------------------------


def test_swap_a_unit_by_one_line(tmp_path, fmu_dir):
    """The C drivetrain swapped for its Python reference (drivetrain_py, the same signals) by
    one line: the run records the other FMU, and the motion agrees to rounding (the same
    equations in two languages; measured over 50 steps: q 5e-20 rad, allowed 1e-15 rad, a
    few ulp of a 1 rad angle; tau_j 1.4e-14 N.m of 102 N.m, allowed 1e-15 of the peak)."""
    import json

    from master.fmu import FmuDescription

    first = tmp_path / "c.mcap"
    run_scenario(write(tmp_path, CHAIN, "one.yaml"), first, fmu_search=[fmu_dir], progress=False)
    swapped = tmp_path / "python.mcap"
    run_scenario(
        write(tmp_path, CHAIN.replace("fmu: drivetrain.fmu", "fmu: drivetrain_py.fmu"), "two.yaml"),
        swapped,
        fmu_search=[fmu_dir],
        progress=False,
    )

    guid = lambda path: json.loads(read_summary(path)[1]["fmus"]["drivetrain"])["guid"]  # noqa
    assert guid(swapped) == FmuDescription(fmu_dir / "drivetrain_py.fmu").guid != guid(first)
    q_c, q_py = (read_unit_channel(p, "/mechanics")[1]["q"] for p in (first, swapped))
    tau_c, tau_py = (read_unit_channel(p, "/drivetrain")[1]["tau_j"] for p in (first, swapped))
    assert np.abs(q_c - q_c[0]).max() > 1e-4  # the arm moves (1.4e-4 rad)
    assert np.abs(q_py - q_c).max() <= 1e-15
    assert np.abs(tau_py - tau_c).max() <= 1e-15 * np.abs(tau_c).max()


# ---- CLI ---------------------------------------------------------------------------------------


def test_cli_exit_codes(tmp_path, fmu_dir, faulty_dir, capsys, monkeypatch):
    from cosim.app import cli, locations

    monkeypatch.setattr(locations, "fmu_search", lambda: [fmu_dir, faulty_dir])
    good = write(tmp_path, CHAIN, "good.yaml")
    assert cli.main(["validate", str(good)]) == EXIT_OK
    bad = write(tmp_path, CHAIN.replace("stop_time: 0.05", "stop_time: -1"), "bad.yaml")
    assert cli.main(["validate", str(bad)]) == EXIT_USAGE
    assert f"{bad}:2: stop_time" in capsys.readouterr().err
    out = tmp_path / "cli.mcap"
    monkeypatch.setattr(locations, "build_stale_fmus", lambda *_: [])
    assert (
        cli.main(
            [
                "run",
                str(good),
                "-o",
                str(out),
                "--set",
                "controller.mode=pd_gravity",
                "--set",
                "controller.kp=3000",
                "--set",
                "controller.kd=70",
                "--stop-time",
                "0.01",
            ]
        )
        == EXIT_OK
    )
    printed = capsys.readouterr().out
    assert "real time" in printed
    assert_pd_gravity_ran(out, kp=3000.0, kd=70.0)
    assert_summary_matches_recording(printed, out)
    failing = _faulty_scenario(tmp_path, error_time=0.005)
    assert cli.main(["run", str(failing), "-o", str(tmp_path / "f.mcap")]) == EXIT_FAILED
    assert cli.main(["inspect", str(out)]) == EXIT_OK
    assert "/mechanics" in capsys.readouterr().out
    assert cli.main(["inspect", str(fmu_dir / "mechanics.fmu")]) == EXIT_OK
    assert_lists_variables(capsys.readouterr().out, fmu_dir / "mechanics.fmu")
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(out.read_bytes()[:200])
    assert cli.main(["inspect", str(truncated)]) == EXIT_USAGE
    assert f"{truncated}: not a readable MCAP file" in capsys.readouterr().err


def test_fmi_functions_are_bound_with_the_standard_signatures():
    """The C signatures the master calls the FMI functions with are those of the FMI 2.0
    headers (fmi2FunctionTypes.h and fmi2TypesPlatform.h, as fmpy ships them)."""
    c_types = {
        "void*": ctypes.c_void_p,
        "unsigned int": ctypes.c_uint,
        "double": ctypes.c_double,
        "int": ctypes.c_int,
        "const fmi2Char*": ctypes.c_char_p,
    }
    platform = (fmi_headers() / "fmi2TypesPlatform.h").read_text()
    types = {
        name: c_types[base]
        for base, name in re.findall(r"typedef\s+(.+?)\s+(fmi2\w+)\s*;", platform)
        if base in c_types
    }
    types.update(fmi2Status=ctypes.c_int, size_t=ctypes.c_size_t, void=None)  # an enum; C's
    functions = (fmi_headers() / "fmi2FunctionTypes.h").read_text()
    for name, signature in FMI2_SIGNATURES.items():
        match = re.search(rf"typedef\s+(\w+)\s+{name}TYPE\s*\(([^)]*)\)", functions)
        assert match, name
        returns, arguments = match.groups()
        expected = [types[returns]]
        for argument in arguments.split(","):
            words = argument.replace("const ", "").split()
            expected.append(
                ctypes.POINTER(types[words[0]]) if words[-1].endswith("[]") else types[words[0]]
            )
        assert list(signature) == expected, name


def assert_pd_gravity_ran(path: Path, kp: float, kd: float) -> None:
    """Every recorded controller sample is tau = Kp e + Kd de + g(q): q = q_ref - err is the
    angle it read, de = qd_ref - qd_est, g from Pinocchio on the robot model. The PD terms
    reach 2.5e-2 N.m; the law holds to 6.6e-15 N.m measured, 5e-14 N.m allowed (a few ulp
    of the 100 N.m gravity torque)."""
    import pinocchio as pin

    from cosim.robot import load_robot, pinocchio_model

    model = pinocchio_model(load_robot())
    data = model.createData()
    _, c = read_unit_channel(path, "/controller")
    q = c["q_ref"] - c["err"]
    gravity = np.array([pin.computeGeneralizedGravity(model, data, qk) for qk in q])
    pd = kp * c["err"] + kd * (c["qd_ref"] - c["qd_est"])
    assert np.abs(pd).max() > 1e-2  # 2.5e-2 N.m: the PD terms count
    assert np.abs(c["tau_ref"] - gravity - pd).max() <= 5e-14


def assert_summary_matches_recording(printed: str, path: Path) -> None:
    """The run summary's max |err| per joint is the max of |err| in the MCAP (as printed,
    4 significant digits)."""
    shown = printed.split("max |err| per joint [rad]:", 1)[1].split()[:6]  # rich may wrap
    err = read_unit_channel(path, "/controller")[1]["err"]
    assert shown == [f"{e:.3e}" for e in np.abs(err).max(axis=0)]


def assert_lists_variables(printed: str, fmu: Path) -> None:
    """`cosim inspect X.fmu` has one row per model variable, as fmpy reads the model
    description: name, causality, variability, type, unit and start value, in order."""
    from fmpy import read_model_description

    variables = read_model_description(str(fmu)).modelVariables
    rows = {line.split()[0]: line.split() for line in printed.splitlines()[5:] if line.strip()}
    assert len(rows) == len(variables)
    for v in variables:
        expected = [v.name, v.causality, v.variability, v.type] + [
            x for x in (v.unit, v.start) if x
        ]
        assert rows[v.name][: len(expected)] == expected, v.name


class _Keep(Observer):
    """Observer keeping every output row it sees; ``wanted``: what its ``reads`` hook asks for
    (None: no hook, so every output is read)."""

    def __init__(self, wanted=None):
        self.rows: dict[str, list[np.ndarray]] = {}
        if wanted is not None:
            self.reads = lambda sim: wanted

    def on_start(self, sim):
        pass

    def on_output(self, unit, t_ns, outputs):
        self.rows.setdefault(unit, []).append(outputs.copy())

    def on_progress(self, t_ns):
        pass

    def on_finish(self, sim, error):
        pass


def _simulate(path, fmu_dir, observer, engine):
    from master.fmu import FmuUnit
    from master.schedule import Simulation
    from master.system import require_system

    scenario = load_scenario(path)
    system = require_system(scenario, [fmu_dir], [])
    units = {name: FmuUnit(system.descriptions[name], name) for name in scenario.model.units}
    sim = Simulation(system, units, [observer], engine=engine)
    try:
        sim.initialize(scenario.model.stop_time)
        sim.run(int(round(scenario.model.stop_time * 1e9)))
        names = {name: unit.output_names for name, unit in units.items()}
    finally:
        sim.close()
    return {unit: np.array(rows) for unit, rows in observer.rows.items()}, names


@pytest.mark.parametrize("engine", ["python", "native"])
def test_outputs_no_one_reads_are_not_fetched(tmp_path, fmu_dir, engine):
    """An observer that reads only the mechanics' q: the loop fetches q and what is routed, and
    nothing else (the mechanics' qdd, poses and energies keep their initial values, so the unit
    never computes them); q and the controller's routed inputs come out bit for bit as in a run
    where every output is read."""
    path = write(tmp_path, CHAIN)
    full, names = _simulate(path, fmu_dir, _Keep(), engine)
    wanted = {"mechanics": [f"q[{i}]" for i in range(1, 7)]}
    few, _ = _simulate(path, fmu_dir, _Keep(wanted), engine)
    mech = names["mechanics"]
    q = [mech.index(n) for n in wanted["mechanics"]]
    assert len(few["mechanics"]) == len(full["mechanics"]) == 51
    assert np.array_equal(few["mechanics"][:, q], full["mechanics"][:, q])
    assert np.ptp(full["mechanics"][:, q[1]]) > 1e-4  # it moved
    tau = [names["drivetrain"].index(f"tau_j[{i}]") for i in range(1, 7)]  # routed: fetched
    assert np.array_equal(few["drivetrain"][:, tau], full["drivetrain"][:, tau])
    for name in ("qdd[2]", "ee_pos[1]", "link3_quat[1]", "e_kin"):
        column = mech.index(name)
        assert np.all(few["mechanics"][:, column] == few["mechanics"][0, column]), name
        assert np.ptp(full["mechanics"][:, column]) > 0, name
