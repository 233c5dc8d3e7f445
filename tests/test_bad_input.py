"""Bad YAML and bad numbers get a clear error before anything runs (exit 2, file:line, no
traceback): alias bombs, deep nesting, bytes that are not UTF-8, --set values that are not
YAML, times the integer-nanosecond grid cannot hold."""

from __future__ import annotations

import re
import shutil
import time
import zipfile

import pytest

from cosim.app import locations
from cosim.app.cli import EXIT_USAGE, main
from cosim.app.locations import build_stale_fmus
from support.yamlsource import MAX_DEPTH, MAX_NODES

BOMB = "".join(
    f"{a}: &{a} [{', '.join([f'*{p}'] * 9) if p else ', '.join(['lol'] * 9)}]\n"
    for p, a in zip(["", *"abcdefgh"], "abcdefghi")
)  # 9^9 values once expanded


@pytest.fixture
def cosim(monkeypatch, capsys):
    """main(args) -> (exit code, stderr); no FMU is built (every case fails before that)."""
    monkeypatch.setattr(locations, "build_stale_fmus", lambda *_: [])

    def run(*args):
        code = main(list(args))
        err = capsys.readouterr().err
        assert "Traceback" not in err
        return code, err

    return run


@pytest.mark.parametrize("command", ["validate", "run"])
@pytest.mark.parametrize(
    "name, text, expected",
    [
        ("bomb", BOMB, f"bomb.yaml:6: <file>: more than {MAX_NODES} values once its aliases"),
        (
            "deep",
            "name: x\nstop_time: " + "[" * 5000 + "]" * 5000 + "\n",
            f"deep.yaml:2: <file>: nested more than {MAX_DEPTH} levels deep",
        ),
        (
            "latin1",
            "name: caf\xe9\n",
            "latin1.yaml: <file>: not UTF-8 text (byte 0xe9 at offset 9)",
        ),
    ],
)
def test_hostile_yaml_is_refused_quickly(tmp_path, cosim, command, name, text, expected):
    path = tmp_path / f"{name}.yaml"
    path.write_bytes(text.encode("latin-1"))
    start = time.perf_counter()
    code, err = cosim(command, str(path))
    assert code == EXIT_USAGE and f"{path.parent}/{expected}" in err, err
    assert time.perf_counter() - start < 5.0  # the bomb is never expanded (it would take GBs)


@pytest.mark.parametrize(
    "assignment, expected",
    [
        ("controller.kp=[1, 2", "--set: controller.kp: not valid YAML: expected ',' or ']'"),
        ("controller.step=1e-12", "units.controller.step: expected at least 1 ns, got 1e-12 s"),
        ("controller.step=.inf", "units.controller.step: expected a finite time in s, got inf"),
        (
            "controller.step=1.5e-9",
            "units.controller.step: 1.5e-09 s is not a whole number of nanoseconds",
        ),
        ("stop_time=1e300", "stop_time: expected at most 1e+06 s, got 1e+300 s"),
        (
            "mechanics.decimation=1000000000000000000000000000000",
            "units.mechanics.decimation: Input should be less than or equal to 1000000000",
        ),
    ],
)
@pytest.mark.parametrize("command", ["validate", "run"])
def test_bad_values_are_refused_before_the_run(tmp_path, cosim, command, assignment, expected):
    code, err = cosim(
        command,
        "paper_ctc_twin",
        "--set",
        assignment,
        *(["-o", str(tmp_path / "x.mcap")] if command == "run" else []),
    )
    assert code == EXIT_USAGE and expected in err, err
    assert not list(tmp_path.iterdir())  # no recording, no partial file


@pytest.mark.parametrize(
    "output, expected",
    [
        ("folder", "-o: {out}: is a folder; expected the name of an .mcap file"),
        ("a_file/run.mcap", "-o: {out}: its folder {tmp}/a_file is a file"),
    ],
)
def test_an_output_that_cannot_be_written_is_refused_before_the_run(
    tmp_path, cosim, output, expected
):
    build_stale_fmus()  # the FMUs the system checks read (as `cosim run` builds them)
    (tmp_path / "folder").mkdir()
    (tmp_path / "a_file").write_text("")
    out = tmp_path / output
    code, err = cosim("run", "paper_ctc_twin", "-o", str(out), "--set", "controller.kp=bad")
    assert code == EXIT_USAGE
    # all problems at once: the output's and the scenario's (kp once, not once per joint)
    assert expected.format(out=out, tmp=tmp_path) in err.splitlines()
    assert (
        sum("controller.parameters.kp: expected a Real value" in line for line in err.splitlines())
        == 1
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "folder"]
    assert not list((tmp_path / "folder").iterdir())


def _rewritten(source, target, edit_description=None, drop_prefix=None):
    """A copy of the FMU ``source`` with its modelDescription edited or members dropped."""
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as dst:
        for name in src.namelist():
            if drop_prefix and name.startswith(drop_prefix):
                continue
            data = src.read(name)
            if name == "modelDescription.xml" and edit_description:
                data = edit_description(data.decode()).encode()
            dst.writestr(name, data)
    return target


@pytest.mark.parametrize(
    "edit, drop, expected",
    [
        (
            lambda t: re.sub(r'guid="[^"]*"', 'guid=""', t),
            None,
            "its modelDescription.xml has no guid",
        ),
        (
            None,
            "binaries/",
            "no binary for this platform (binaries/linux64/drivetrain.so); it has no binaries",
        ),
        (
            lambda t: t.replace('modelIdentifier="drivetrain"', 'modelIdentifier="drive train"'),
            None,
            "modelIdentifier 'drive train' is not a C identifier",
        ),
    ],
)
def test_an_fmu_that_cannot_be_instantiated_is_a_validate_error(
    tmp_path, cosim, edit, drop, expected
):
    build_stale_fmus()
    fmu = _rewritten(locations.fmu_dir() / "drivetrain.fmu", tmp_path / "broken.fmu", edit, drop)
    text = (
        (locations.SCENARIO_DIR / "paper_ctc_twin.yaml")
        .read_text()
        .replace("fmu: drivetrain.fmu", f"fmu: {fmu}")
    )
    (tmp_path / "s.yaml").write_text(text)
    line = next(i for i, row in enumerate(text.splitlines(), 1) if str(fmu) in row)
    for command in ("validate", "run"):
        code, err = (
            cosim(command, str(tmp_path / "s.yaml"), "-o", str(tmp_path / "r.mcap"))
            if command == "run"
            else cosim(command, str(tmp_path / "s.yaml"))
        )
        assert code == EXIT_USAGE
        assert f"s.yaml:{line}: units.drivetrain.fmu: {fmu}: {expected}" in err, err
    assert not (tmp_path / "r.mcap").exists()
    code, err = cosim("inspect", str(fmu))  # still described, with why it cannot run here
    assert code == 0 and f"{fmu}: cannot run here: {expected}" in err


@pytest.mark.parametrize("command", ["validate", "run"])
def test_a_robot_file_named_by_a_parameter_is_checked_before_the_run(tmp_path, cosim, command):
    build_stale_fmus()
    (tmp_path / "robot.yaml").write_text("name: half a robot\n")
    code, err = cosim(
        command,
        "paper_ctc_twin",
        "--set",
        f"mechanics.robot_file={tmp_path / 'robot.yaml'}",
        "--set",
        f"controller.robot_file={tmp_path / 'missing.yaml'}",
        *(["-o", str(tmp_path / "r.mcap")] if command == "run" else []),
    )
    assert code == EXIT_USAGE
    missing = (
        f"paper_ctc_twin.yaml:12: units.controller.parameters.robot_file: "
        f"{tmp_path / 'missing.yaml'}: cannot read robot file"
    )
    # once: the twin's robot-file check and the controller's robot parameters both see it
    assert err.count(missing) == 1, err
    assert "units.mechanics.parameters.robot_file: invalid robot file" in err
    assert f"{tmp_path / 'robot.yaml'}: dh: missing key" in err
    assert not (tmp_path / "r.mcap").exists()


def test_a_binary_replaced_in_place_is_checked_again(tmp_path):
    """The master checks an FMU's binary once per content (a native unit's is megabytes to
    read): the same file with other bytes in its binary is checked again."""
    from master.fmu import FmuDescription

    build_stale_fmus()
    good = locations.fmu_dir() / "drivetrain.fmu"
    path = shutil.copy(good, tmp_path / "unit.fmu")
    assert FmuDescription(path, runnable=False).archive_problem() is None
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as dst:
        for name in src.namelist():
            data = src.read(name)
            dst.writestr(
                name,
                data.replace(b"fmi2DoStep", b"fmi2DoStop")
                if name.startswith("binaries/")
                else data,
            )
    problem = FmuDescription(path, runnable=False).archive_problem()
    assert problem is not None and "does not export fmi2DoStep" in problem, problem
