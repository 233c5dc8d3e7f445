"""The commands as a careless or unlucky user runs them (issue 29): each ends as the house rules
say - exit 2 with one line naming what is wrong before any work, exit 1 with a finished,
truthful recording for a failed run, no traceback, nothing left behind and nothing written
outside the output asked for.

Covered here: `run --port` out of range, `recover` on a finished recording and what it writes
for the ROS 2 tools, `export --format rosbag2` into a folder that is not its own, two sweeps into
one folder, SIGTERM on `run` and `sweep`."""

from __future__ import annotations

from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from helpers_runs import record_scenario

from cosim.app.cli import EXIT_OK, EXIT_USAGE, main
from master.mcap_info import read_summary


def _files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """paper_ctc_twin over 1 s: about 1.7 MB, so more than one 1 MB chunk."""
    return record_scenario("paper_ctc_twin", tmp_path_factory.mktemp("misuse") / "twin.mcap", 1.0)


@pytest.mark.parametrize("port", ["70000", "-1", "65536", "http"])
def test_a_port_out_of_range_is_refused_at_the_command_line(port, tmp_path, capsys):
    with pytest.raises(SystemExit) as done:
        main(["run", "paper_ctc_twin", "--live", "--port", port, "-o", str(tmp_path / "x.mcap")])
    assert done.value.code == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.splitlines()[-1].startswith(
        "cosim run: error: argument --port: expected a port number 0..65535"
    )
    assert "Traceback" not in err and not list(tmp_path.iterdir())


def test_recover_refuses_a_finished_recording_and_leaves_it_as_it_was(recording, tmp_path, capsys):
    copy = tmp_path / "done.mcap"
    copy.write_bytes(recording.read_bytes())
    for argv in (["recover", str(copy)], ["recover", str(copy), "-o", str(tmp_path / "r.mcap")]):
        assert main(argv) == EXIT_USAGE
        err = capsys.readouterr().err
        assert err.strip() == (
            f"cosim recover: {copy}: a finished recording (status ok), not "
            "the partial file of a killed run: nothing to recover"
        )
    assert copy.read_bytes() == recording.read_bytes()
    assert _files(tmp_path) == ["done.mcap"]


def test_a_recovered_recording_exports_as_a_bag_that_rosbags_reads(recording, tmp_path, capsys):
    """What a killed run leaves (the file cut inside its second chunk) is recovered, exported
    with --format rosbag2, and read back by rosbags: every recovered message, decoded."""
    partial = tmp_path / "killed.mcap.part"
    partial.write_bytes(recording.read_bytes()[:1_300_000])
    assert main(["recover", str(partial)]) == EXIT_OK
    out = tmp_path / "killed.mcap"
    _, metadata, _, _ = read_summary(out)
    assert metadata["run"]["status"] == "failed" and "killed" in metadata["run"]["reason"]
    recovered = int(metadata["run"]["messages"])
    assert recovered > 1000
    capsys.readouterr()
    assert (
        main(["export", str(out), "--format", "rosbag2", "-o", str(tmp_path / "bag")]) == EXIT_OK
    ), capsys.readouterr().err
    with AnyReader([tmp_path / "bag"]) as reader:
        decoded = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
        topics = {c.topic for c in reader.connections}
    assert len(decoded) == recovered
    assert {"/mechanics", "/controller", "/tf", "/joint_states"} <= topics


def test_export_refuses_a_folder_that_is_not_its_own_bag(recording, tmp_path, capsys):
    other = tmp_path / "other_bag"
    other.mkdir()
    (other / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 5}\n")
    (other / "notes.txt").write_text("mine\n")
    before = {p: p.read_bytes() for p in other.iterdir()}
    assert main(["export", str(recording), "--format", "rosbag2", "-o", str(other)]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.strip() == (
        f"cosim export: {other}: not empty (metadata.yaml, notes.txt) and "
        f"not an earlier export of {recording.name}; nothing was changed: "
        "name a new or empty folder with -o"
    )
    assert {p: p.read_bytes() for p in other.iterdir()} == before
    # a bag of this recording may be written again (its own earlier output), and is the same
    bag = tmp_path / "bag"
    assert main(["export", str(recording), "--format", "rosbag2", "-o", str(bag)]) == EXIT_OK
    first = (bag / "metadata.yaml").read_text()
    assert main(["export", str(recording), "--format", "rosbag2", "-o", str(bag)]) == EXIT_OK
    assert (bag / "metadata.yaml").read_text() == first
    assert _files(bag) == ["metadata.yaml", recording.name]


def test_sigterm_outside_a_run_ends_a_command_as_ctrl_c_does(tmp_path):
    """SIGTERM while `cosim excitation` designs (seconds of optimisation, no run and no
    recording): KeyboardInterrupt as for Ctrl-C, so one line, exit 1, and no output file."""
    import os
    import signal
    import subprocess
    import sys
    import time

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "excitation.yaml"
    script = (
        "import sys; from cosim.app.cli import build_parser, main; "
        "parser = build_parser(); print('ready', flush=True); "
        "sys.exit(main(sys.argv[1:], parser))"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script, "excitation", "-o", str(out)],
        cwd=tmp_path,
        env=dict(os.environ, PYTHONPATH=str(root)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout.readline() == "ready\n"
    time.sleep(1.0)  # inside the design (it takes several seconds after the parser)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 1 and stderr == "cosim: interrupted\n", (stdout, stderr)
    assert list(tmp_path.iterdir()) == []


def test_two_builds_of_one_fmu_into_one_folder_at_once_both_succeed(tmp_path, monkeypatch):
    """Two commands that find an FMU stale build it at once (two `cosim sweep` started
    together after a source changed): both wrote `<name>.fmu.part`, the first renamed the
    second's half-written file and the second failed with "writing .../mechanics.fmu.part: No
    such file or directory", exit 1. Here the second build runs inside the first, between its
    write and its rename: each writes its own partial file, both end with the whole FMU."""
    from fmpy.validation import validate_fmu

    import fmu_sources.build as build
    from fmu_sources import ideal_drives

    spec = ideal_drives.unit_spec()
    write_archive = build.write_archive
    inner = []

    def write_then_let_the_other_build(path, members):
        write_archive(path, members)
        if not inner:
            inner.append(None)
            inner[0] = build.build_fmu(spec, tmp_path)

    monkeypatch.setattr(build, "write_archive", write_then_let_the_other_build)
    outer = build.build_fmu(spec, tmp_path)
    assert outer == inner[0] == tmp_path / "ideal_drives.fmu"
    assert _files(tmp_path) == ["ideal_drives.fmu"]
    assert validate_fmu(str(outer)) == []
