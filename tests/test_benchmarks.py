"""Every benchmark script runs to its end on a tiny horizon (speed is measured by the scripts,
not asserted here): a script broken by a change elsewhere fails this test instead of rotting.
A new ``benchmarks/bench_*.py`` needs its tiny arguments in TINY."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
TINY = {
    "bench_coupling.py": ["--repeats", "1", "--stop-time", "0.01", "--scenario", "paper_ctc_model"],
    "bench_drives.py": ["--duration", "0.002", "--repeats", "1"],
    "bench_drivetrain.py": ["--steps", "5", "--repeats", "1"],
    "bench_dynamics.py": ["--calls", "5", "--repeats", "1"],
    "bench_external.py": ["--stop-time", "0.05", "--repeats", "1"],
    # 4 s of the excitation: shorter is refused (2 s: joint 2's speeds span 0.08 rad/s, below
    # its breakaway speed; 3 s: condition number x misfit 2.2; cosim.identification.excited)
    "bench_identify.py": ["--repeats", "1", "--stop-time", "4.0"],
    "bench_kinematics.py": ["--repeat", "1", "--samples", "5", "--circle-samples", "11"],
    "bench_live_stall.py": ["--seconds", "2"],
    "bench_peers.py": ["--repeats", "1", "--stop-time", "0.01", "--engines", "twin,twin-loop"],
    "bench_pmsm.py": ["--duration", "0.002", "--repeats", "1"],
    "bench_recording.py": ["--messages", "50", "--repeats", "1"],
    "bench_sweep.py": [
        "--variants",
        "2",
        "--stop-time",
        "0.002",
        "--repeats",
        "1",
        "--workers",
        "1",
        "--setup-variants",
        "2",
    ],
    "bench_twin.py": ["--duration", "0.002", "--repeats", "1"],
    # 2.6 s of steps: past the packaged playback table's 2.5 s, as the default arguments are
    "bench_units.py": ["--steps", "1300", "--repeats", "2"],
    "mutations.py": ["--list"],
    # cosmic-ray's runs take minutes per module: the modules and their tests (checked to exist)
    "mutate.py": ["--list"],
    # a wheel takes minutes to build: its plan only (the CI's .ci/test_install.py installs one)
    "bench_install.py": ["--plan"],
    # the Reference FMUs are not at hand in the suite: the project's own ideal drives as FMI 3.0
    "reference_fmus.py": ["--project-unit", "ideal_drives", "--stop-time", "0.01", "-o", "ref"],
    # the export, cosim run and the script's own Jacobi masters (not the other tools)
    "interop.py": [
        "--scenario",
        "paper_ctc_model",
        "--stop-time",
        "0.003",
        "--tools",
        "jacobi",
        "-o",
        "interop",
    ],
}


def test_every_script_has_tiny_arguments():
    scripts = {p.name for p in BENCHMARKS.glob("*.py") if p.name != "machine.py"}
    assert scripts == set(TINY), (
        "benchmarks without tiny arguments in TINY: "
        f"{sorted(scripts - set(TINY))}; entries without a script: {sorted(set(TINY) - scripts)}"
    )


@pytest.mark.parametrize("script", sorted(TINY))
def test_benchmark_runs_on_a_tiny_horizon(script, tmp_path):
    result = subprocess.run(
        [sys.executable, str(BENCHMARKS / script), *TINY[script]],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert result.returncode == 0, (
        f"{script} failed:\n{result.stdout[-2000:]}\n{result.stderr[-4000:]}"
    )
    assert result.stdout.strip(), f"{script} printed nothing"
    assert "Traceback" not in result.stderr, result.stderr[-4000:]


def test_a_scenario_that_does_not_exist_is_one_line_not_a_traceback(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            str(BENCHMARKS / "bench_twin.py"),
            "--scenario",
            "no_such_scenario",
            *TINY["bench_twin.py"],
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr, result.stderr[-4000:]
    assert "bench_twin.py: no_such_scenario: no such scenario file" in result.stderr


def test_ctrl_c_stops_a_benchmark_with_one_line(tmp_path):
    """bench_peers runs rounds for far longer than the wait; Ctrl-C after 1 s (in the twin's
    warm-up, or between runs) ends it with exit 1 and one line, no traceback."""
    import signal
    import time

    process = subprocess.Popen(
        [
            sys.executable,
            str(BENCHMARKS / "bench_peers.py"),
            "--repeats",
            "100",
            "--engines",
            "twin,twin-loop",
        ],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    time.sleep(1.0)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 1, stderr[-4000:]
    assert "Traceback" not in stderr, stderr[-4000:]
    assert stderr.strip().endswith("bench_peers.py: interrupted")
