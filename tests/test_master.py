"""The co-simulation master's generic behaviour, on the small FMUs of tests/c_fmus.py (none
of the robot's): scenario validation with file:line, failure paths that still leave a readable
MCAP, events, decimation, Ctrl-C, the native loop feeding hooks as the Python loop does, and
the FMI functions' signatures. (What needs the robot's units: tests/test_master_robot.py.)"""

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

from fmu_sources.build import fmi_headers
from master.fmi2 import FMI2_SIGNATURES
from master.cli import EXIT_FAILED
from master.mcap_info import read_summary, read_unit_channel
from master.run import run_scenario
from master.scenario import ScenarioError, load_scenario
from master.schedule import SimulationError
from master.system import build_system

ROOT = Path(__file__).resolve().parents[1]


# A scenario of the small FMUs of tests/c_fmus.py, of the shape of the robot's chain
# (tests/test_master_robot.py's CHAIN): a PD regulator, a drive with direct feedthrough, a
# unit not connected to them (a counter) and a plant of two masses, whose Real vectors x[1],
# x[2] have units; regulator.cmd -> drive.cmd -> plant.force are connected by name
# (auto_connect).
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
