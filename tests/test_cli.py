"""Command-line manners: --version, an example in every --help, quiet broken pipes, shipped
scenarios and sweeps by name with a clear error for an unknown one."""

from __future__ import annotations

import importlib.metadata
import subprocess
import sys

import pytest

from cosim.app.cli import EXIT_OK, EXIT_USAGE, main
from cosim.app.locations import SCENARIO_DIR, SWEEP_DIR, NotFoundError, resolve

COMMANDS = (
    "scenarios",
    "paper",
    "build",
    "run",
    "validate",
    "inspect",
    "recover",
    "export-ssp",
    "plot",
    "compare",
    "sweep",
    "export",
    "import",
    "excitation",
    "identify",
    "verify",
    "bench",
)


def _cosim(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from cosim.app.cli import main; sys.exit(main(sys.argv[1:]))",
            *args,
        ],
        **kwargs,
    )


def test_version_is_the_installed_distributions(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.split() == ["cosim", importlib.metadata.version("robot-cosim")]


def test_every_command_is_there_and_its_help_ends_with_an_example(capsys):
    with pytest.raises(SystemExit):
        main(["no-such-command"])
    choices = capsys.readouterr().err.split("choose from", 1)[1]
    assert {c.strip(" '\n)") for c in choices.split(",")} == set(COMMANDS)
    for name in COMMANDS:
        with pytest.raises(SystemExit):
            main([name, "--help"])
        last_paragraph = capsys.readouterr().out.strip().split("\n\n")[-1]
        assert (" ".join(last_paragraph.split()) + " ").startswith(f"example: cosim {name} "), name


@pytest.mark.parametrize("args", [("scenarios",), ("--help",), ("--version",)])
def test_a_reader_that_goes_away_gets_no_traceback(args):
    proc = _cosim(*args, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # like `| head` exiting before cosim writes
    stderr = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert "Traceback" not in stderr and "BrokenPipeError" not in stderr, stderr


def test_shipped_scenarios_and_sweeps_resolve_by_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for folder, what in ((SCENARIO_DIR, "scenario"), (SWEEP_DIR, "sweep")):
        files = sorted(folder.glob("*.yaml"))
        assert files
        for path in files:
            assert resolve(path.stem, folder, what=what) == path
            assert resolve(path.name, folder, what=what) == path
    own = tmp_path / "paper_ctc_twin.yaml"  # a file of the user's wins over a shipped name
    own.write_text("name: mine\n")
    assert resolve("paper_ctc_twin.yaml").resolve() == own


def test_an_unknown_scenario_is_a_clear_error(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(NotFoundError, match="no_such: no such scenario file.*paper_ctc_twin"):
        resolve("no_such")
    assert main(["validate", "no_such"]) == EXIT_USAGE
    assert main(["run", "sub/no_such.yaml"]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert "cosim validate: no_such: no such scenario file" in err
    assert "cosim run: sub/no_such.yaml: no such scenario file" in err


def test_scenarios_lists_every_shipped_file(capsys):
    assert main(["scenarios"]) == EXIT_OK
    out = capsys.readouterr().out
    for path in [*SCENARIO_DIR.glob("*.yaml"), *SWEEP_DIR.glob("*.yaml")]:
        assert f"  {path.stem} " in out


@pytest.mark.parametrize("delay_s", [0.2, 0.5, 0.8, 1.1])  # past the interpreter's own start
def test_ctrl_c_while_the_program_loads_ends_quietly(delay_s):
    import signal
    import time
    from pathlib import Path

    command = Path(sys.executable).with_name("cosim")  # the console script pip installed
    proc = subprocess.Popen(
        [str(command), "validate", "paper_ctc_twin"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    # done, interrupted, a clear problem (no FMUs yet), or ended by the signal itself while
    # the interpreter was already shutting down (Python's handler is gone by then)
    assert proc.returncode in (0, 1, 2, -signal.SIGINT)
