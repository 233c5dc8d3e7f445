"""Recordings are trustworthy: one run per file (a lock), a finished file with status failed when
the master itself errs, and no unreadable leftovers when the disk is full."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from cosim.app.cli import EXIT_OK, EXIT_USAGE
from master.mcap_info import read_summary, read_unit_channel
from master.recorder import McapRecorder, RecordingBusyError
from tests.test_master import write
from tests.test_master_robot import CHAIN

ROOT = Path(__file__).resolve().parents[1]


def _cosim_run(path, out, fmu_dir, *options: str, prelude: str = ""):
    """``cosim run`` in a child process (``prelude``: Python run first, e.g. a patch)."""
    script = prelude + (
        "import sys; from pathlib import Path; from cosim.app import cli, locations; "
        f"locations.fmu_search = lambda: [Path('{fmu_dir}')]; "
        "locations.build_stale_fmus = lambda *_: []; "
        f"sys.exit(cli.main(['run', '{path}', '-o', '{out}', *{list(options)!r}]))"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "tests")]))
    return subprocess.Popen(
        [sys.executable, "-c", script],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_a_second_recorder_on_the_same_file_is_refused(tmp_path):
    first = McapRecorder(tmp_path / "r.mcap")
    with pytest.raises(RecordingBusyError, match="another run is writing this recording"):
        McapRecorder(tmp_path / "r.mcap")
    first.discard()
    McapRecorder(tmp_path / "r.mcap").discard()  # free again once the first let go
    assert not list(tmp_path.iterdir())


def test_a_partial_file_left_by_a_killed_run_is_taken_over(tmp_path):
    (tmp_path / "r.mcap.part").write_bytes(b"half a recording")
    recorder = McapRecorder(tmp_path / "r.mcap")
    assert (tmp_path / "r.mcap.part").stat().st_size == 0
    recorder.discard()


def test_two_runs_to_one_output(tmp_path, fmu_dir):
    long_run = write(tmp_path, CHAIN.replace("stop_time: 0.05", "stop_time: 30.0"), "long.yaml")
    out = tmp_path / "shared.mcap"
    # paced, until stopped: it holds the file however long the second run takes to start (on
    # a loaded machine more than the 5 s a paced 30 s took: once in 20 runs it had finished)
    first = _cosim_run(long_run, out, fmu_dir, "--speed", "1", "--until-stopped")
    try:
        deadline = time.time() + 60
        while not out.with_name(out.name + ".part").exists():
            assert time.time() < deadline and first.poll() is None, first.communicate()
            time.sleep(0.02)
        second = _cosim_run(write(tmp_path, CHAIN, "short.yaml"), out, fmu_dir)
        _, err = second.communicate(timeout=60)
        assert second.returncode == EXIT_USAGE, err
        assert f"-o: {out}: another run is writing this recording now" in err
        assert "Traceback" not in err
    finally:
        first.send_signal(signal.SIGINT)  # the end of an --until-stopped run
    _, err = first.communicate(timeout=120)
    assert first.returncode == EXIT_OK, err
    _, metadata, _, _ = read_summary(out)  # whole, and the first run's
    assert metadata["run"]["status"] == "ok" and metadata["scenario"]["file"] == str(long_run)
    t, _ = read_unit_channel(out, "/mechanics")
    assert t[-1] == pytest.approx(float(metadata["stopped"]["t_s"])) and t[-1] > 0


class _BrokenChannels:
    """Extra channels whose writer fails at t = 20 ms: a bug in the master's own code."""

    def on_start(self, sim, writer):
        pass

    def on_output(self, unit, t_ns, outputs):
        if t_ns >= 20_000_000:
            raise ZeroDivisionError("division by zero")

    def on_finish(self, sim, error):
        pass


@pytest.mark.parametrize("engine", ["native", "python"])
def test_an_internal_error_ends_the_run_failed_with_a_finished_recording(tmp_path, fmu_dir, engine):
    from master.run import run_scenario
    from master.schedule import SimulationError

    out = tmp_path / "broken.mcap"
    with pytest.raises(
        SimulationError,
        match="internal error ZeroDivisionError: division by "
        r"zero \(at test_recording_safety.py:\d+\)",
    ):
        run_scenario(
            write(tmp_path, CHAIN),
            out,
            fmu_search=[fmu_dir],
            progress=False,
            extra_channels=_BrokenChannels(),
            engine=engine,
        )
    _, metadata, _, _ = read_summary(out)
    assert metadata["run"]["status"] == "failed"
    assert "ZeroDivisionError" in metadata["run"]["reason"]
    assert not out.with_name(out.name + ".part").exists()


class _FullDisk:
    """A file that takes ``room`` bytes and then fails like a full disk (ENOSPC)."""

    def __init__(self, stream, room: int):
        self.stream, self.room = stream, room

    def write(self, data) -> int:
        if self.stream.tell() + len(data) > self.room:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return self.stream.write(data)

    def __getattr__(self, name):  # tell, flush, close, closed
        return getattr(self.stream, name)


@pytest.mark.parametrize("short_by", ["all but 10 kB", "the last 100 bytes"])
def test_a_full_disk_leaves_no_unreadable_file_and_says_so(
    tmp_path, fmu_dir, monkeypatch, short_by
):
    """Full during the run (room for 10 kB: the first chunks do not fit) and at its very end
    (room for all but the last 100 bytes of the whole file: the footer does not fit)."""
    import master.recorder
    from master.run import run_scenario
    from master.schedule import SimulationError

    text = CHAIN.replace("stop_time: 0.05", "stop_time: 0.5")
    whole = tmp_path / "whole.mcap"
    run_scenario(write(tmp_path, text, "whole.yaml"), whole, fmu_search=[fmu_dir], progress=False)
    room = 10_000 if short_by == "all but 10 kB" else whole.stat().st_size - 100
    claim = master.recorder.claim_partial
    monkeypatch.setattr(
        master.recorder, "claim_partial", lambda partial: _FullDisk(claim(partial), room)
    )
    out = tmp_path / "full.mcap"
    with pytest.raises(SimulationError, match="No space left on device"):
        run_scenario(write(tmp_path, text), out, fmu_search=[fmu_dir], progress=False)
    assert not out.exists() and not out.with_name(out.name + ".part").exists()


def _messages(path, topic):
    from mcap.reader import make_reader

    with path.open("rb") as stream:
        return [
            (m.log_time, m.data) for _, _, m in make_reader(stream).iter_messages(topics=[topic])
        ]


def test_a_killed_runs_partial_file_is_recovered_up_to_its_last_whole_chunk(tmp_path, fmu_dir):
    """SIGKILL leaves only the .part file. `cosim recover` turns it into a recording with
    status failed whose /mechanics messages are exactly those of a run that stops where the
    recovered data ends (the runs are deterministic)."""
    import signal

    from cosim.app.cli import main
    from master.run import run_scenario

    scenario = write(tmp_path, CHAIN.replace("stop_time: 0.05", "stop_time: 100.0"), "k.yaml")
    out = tmp_path / "killed.mcap"
    partial = out.with_name(out.name + ".part")
    run = _cosim_run(scenario, out, fmu_dir)
    deadline = time.time() + 60
    while not (partial.exists() and partial.stat().st_size > 3_000_000):  # a few 1 MB chunks
        assert time.time() < deadline and run.poll() is None, run.communicate()
        time.sleep(0.05)
    run.send_signal(signal.SIGKILL)
    run.communicate(timeout=60)
    assert partial.exists() and not out.exists()
    assert main(["recover", str(partial)]) == EXIT_OK
    _, metadata, _, (_, t_end) = read_summary(out)
    assert metadata["run"]["status"] == "failed" and "killed" in metadata["run"]["reason"]
    assert metadata["scenario"]["file"] == str(scenario)  # the start metadata came along
    recovered = _messages(out, "/mechanics")
    last_s = recovered[-1][0] / 1e9
    assert 0.1 < last_s < 100.0
    fresh = tmp_path / "fresh.mcap"
    run_scenario(scenario, fresh, stop_time=round(last_s, 3), fmu_search=[fmu_dir], progress=False)
    assert recovered == _messages(fresh, "/mechanics")


# In the child: the writer thread takes 0.3 s per batch (a slow disk), so the stepping thread
# fills the queue; each time it finds the queue full it prints the end of the batches handed over.
SLOW_WRITER = """
import sys, time
import master.recorder as recorder
write_batch, on_batch = recorder.McapRecorder._write_batch, recorder.McapRecorder.on_batch
def slow_write(self, batch):
    time.sleep(0.3)
    write_batch(self, batch)
def noting_on_batch(self, batch):
    on_batch(self, batch)
    if self._queue.full:
        print('full', int(batch.t_start_ns[-1]) + 1_000_000, flush=True)
recorder.McapRecorder._write_batch = slow_write
recorder.McapRecorder.on_batch = noting_on_batch
"""


def test_a_run_killed_with_its_queue_full_is_recovered_up_to_what_was_written(tmp_path, fmu_dir):
    """SIGKILL while the writer thread is behind, its queue full: the batches in the queue (and
    the chunk being filled) are lost, everything written before is recovered, message for
    message as a run that stops there."""
    from cosim.app.cli import main
    from master.run import run_scenario

    scenario = write(tmp_path, CHAIN.replace("stop_time: 0.05", "stop_time: 1000.0"), "q.yaml")
    out = tmp_path / "killed.mcap"
    partial = out.with_name(out.name + ".part")
    run = _cosim_run(scenario, out, fmu_dir, prelude=SLOW_WRITER)
    lines: list[str] = []  # the child's stdout, read as it comes (it prints only "full" lines)

    def read() -> None:
        for line in run.stdout:
            lines.append(line)

    reader = threading.Thread(target=read)
    reader.start()
    deadline = time.time() + 120
    while not (lines and partial.exists() and partial.stat().st_size > 3_000_000):
        assert time.time() < deadline and run.poll() is None, (lines, run.communicate())
        time.sleep(0.05)
    handed_ns = int(lines[-1].split()[1])
    run.send_signal(signal.SIGKILL)
    run.communicate(timeout=60)
    reader.join(10)
    assert main(["recover", str(partial)]) == EXIT_OK
    recovered = _messages(out, "/mechanics")
    last_s = recovered[-1][0] / 1e9
    assert 0.1 < last_s and recovered[-1][0] < handed_ns  # the queue's batches were lost
    fresh = tmp_path / "fresh.mcap"
    run_scenario(scenario, fresh, stop_time=round(last_s, 3), fmu_search=[fmu_dir], progress=False)
    assert recovered == _messages(fresh, "/mechanics")


def test_recover_refuses_a_file_a_run_still_writes_and_one_with_nothing(tmp_path, capsys):
    from cosim.app.cli import main

    recorder = McapRecorder(tmp_path / "busy.mcap")  # holds the .part's lock
    assert main(["recover", str(tmp_path / "busy.mcap.part")]) == EXIT_USAGE
    assert "a run is still writing it" in capsys.readouterr().err
    recorder.discard()
    (tmp_path / "junk.mcap.part").write_bytes(b"\x89MCAP0\r\n" + bytes(40))
    assert main(["recover", str(tmp_path / "junk.mcap.part")]) == EXIT_USAGE
    assert "no MCAP records to recover" in capsys.readouterr().err


def _cpu_s(pid: int) -> float:
    """The CPU time a process has used (all its threads), s."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


SLOW_UNIT = """
import time

from fmu_sources.user_unit import Unit, Var


class Slow(Unit):
    name = "slow"
    description = "a step that takes ten minutes (busy)"
    default_step = 1e-3
    variables = [Var("steps", "output", type="Integer", initial_depends=())]

    def setup(self):
        self["steps"] = 0

    def step(self, t, h):
        end = time.monotonic() + 600.0
        while time.monotonic() < end:
            pass
        self["steps"] = self["steps"] + 1
"""


def test_ctrl_c_inside_one_long_unit_step_is_honoured_at_once(tmp_path, fmu_dir):
    """A unit whose step takes ten minutes (a user's Python unit, busy; the project's units
    bound their steps); Ctrl-C during it ends the run within the master's grace of 0.3 s
    (measured: 0.37 s from the signal to the exit on an idle machine; asserted below 1.5 s
    for a loaded one, far under the step's own length) with exit 1 and a finished recording
    that says which unit was abandoned."""
    from fmu_sources.user_fmu import build_user_fmu

    (tmp_path / "slow.py").write_text(SLOW_UNIT)
    slow = build_user_fmu(tmp_path / "slow.py", tmp_path / "fmus")
    text = CHAIN.replace("connections:", f"  slow: {{fmu: {slow}, step: 1.0e-3}}\nconnections:")
    out = tmp_path / "stuck.mcap"
    proc = _cosim_run(write(tmp_path, text), out, fmu_dir)
    part = out.with_name(out.name + ".part")
    deadline = time.time() + 60
    while not part.exists():  # the run has started: the recording is open
        assert time.time() < deadline and proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    cpu_at_start = _cpu_s(proc.pid)
    while _cpu_s(proc.pid) < cpu_at_start + 4.0:  # more than loading and initializing take:
        assert proc.poll() is None, proc.communicate()  # inside the first slow step
        time.sleep(0.1)
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    took = time.monotonic() - sent
    assert proc.returncode == 1 and "Traceback" not in err, err
    assert took < 1.5, f"the run took {took:.2f} s to end after Ctrl-C"
    run = read_summary(out)[1]["run"]
    assert run["status"] == "failed" and run["failed_unit"] == "slow"
    assert "interrupted by the user" in run["reason"] and "abandoned" in run["reason"]


@pytest.fixture(scope="module")
def small_run(tmp_path_factory, fmu_dir):
    from master.run import run_scenario

    folder = tmp_path_factory.mktemp("small_run")
    out = folder / "run.mcap"
    run_scenario(write(folder, CHAIN), out, fmu_search=[fmu_dir], progress=False)
    return out


def _limited_files(limit_bytes: int):
    """In the child: files may not grow past ``limit_bytes`` (writes then fail with EFBIG, as
    on a full disk they fail with ENOSPC; SIGXFSZ ignored so the write reports it)."""
    import resource

    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return apply


@pytest.mark.parametrize(
    "command",
    [
        ["export", "{run}", "--format", "csv", "-o", "{out}"],
        ["export", "{run}", "--format", "parquet", "-o", "{out}"],
        ["compare", "{run}", "{run}", "--json", "{out}/diff.json"],
        ["compare", "{run}", "{run}", "-o", "{out}"],
        ["plot", "{run}", "-o", "{out}"],
    ],
)
def test_outputs_that_cannot_be_written_leave_no_partial_file(tmp_path, small_run, command):
    """export, compare and plot into a file system that refuses more bytes (the output tables,
    JSON and figures are 8 kB to 100 kB; each may grow to 4 kB): exit 1 naming the file and
    why, no traceback, and no partial or temporary file left in the output folder."""
    out = tmp_path / "out"
    out.mkdir()
    args = [a.format(run=small_run, out=out) for a in command]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "tests")]))
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from cosim.app.cli import main; sys.exit(main(sys.argv[1:]))",
            *args,
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=_limited_files(4096),
    )
    assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
    assert "File too large (nothing partial was kept)" in done.stderr, done.stderr
    assert str(out) in done.stderr  # the file it could not write
    assert [p.name for p in out.rglob("*") if p.is_file()] == []


@pytest.mark.parametrize("form", ["scenario", "archive"])
def test_sigterm_ends_a_run_as_ctrl_c_does(tmp_path, fmu_dir, form):
    """SIGTERM (kill, timeout, a service manager) during a run: exit 1, the failure and where
    the recording went said on stderr, no traceback, a finished recording with status failed
    and the reason "interrupted by SIGTERM", no partial file; also for an SSP archive (the
    same path: master.run.on_interrupt takes SIGTERM as it takes Ctrl-C)."""
    from cosim.app import locations
    from cosim.app.cli import main

    scenario = write(tmp_path, CHAIN.replace("stop_time: 0.05", "stop_time: 100.0"), "t.yaml")
    if form == "archive":
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(locations, "fmu_search", lambda: [fmu_dir])
            patch.setattr(locations, "build_stale_fmus", lambda *_: [])
            assert main(["export-ssp", str(scenario), "-o", str(tmp_path / "t.ssp")]) == 0
        scenario = tmp_path / "t.ssp"
    out = tmp_path / "terminated.mcap"
    unpacked = set(Path(tempfile.gettempdir()).glob("cosim_ssp_t_*"))
    proc = _cosim_run(scenario, out, fmu_dir)
    partial = out.with_name(out.name + ".part")
    deadline = time.time() + 60
    while not (partial.exists() and partial.stat().st_size > 1_200_000):  # past a chunk
        assert time.time() < deadline and proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1 and "Traceback" not in err, err
    assert err.splitlines()[0].startswith(
        "cosim run: the simulation failed: interrupted by SIGTERM at t = "
    ), err
    run = read_summary(out)[1]["run"]
    assert run["status"] == "failed" and run["reason"].startswith("interrupted by SIGTERM")
    assert float(run["simulated_s"]) > 0.1
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted({scenario.name, "t.yaml", out.name})
    assert set(Path(tempfile.gettempdir()).glob("cosim_ssp_t_*")) == unpacked  # removed
