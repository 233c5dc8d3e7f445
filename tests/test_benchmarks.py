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
    "bench_identify.py": ["--repeats", "1", "--stop-time", "2.0"],
    "bench_kinematics.py": ["--repeat", "1", "--samples", "5", "--circle-samples", "11"],
    "bench_peers.py": ["--repeats", "1", "--stop-time", "0.01", "--engines", "twin,twin-loop"],
    "bench_pmsm.py": ["--duration", "0.002", "--repeats", "1"],
    "bench_recording.py": ["--messages", "50", "--repeats", "1"],
    "bench_sweep.py": ["--variants", "2", "--stop-time", "0.002", "--repeats", "1",
                       "--workers", "1", "--setup-variants", "2"],
    "bench_twin.py": ["--duration", "0.002", "--repeats", "1"],
    # 2.6 s of steps: past the packaged playback table's 2.5 s, as the default arguments are
    "bench_units.py": ["--steps", "1300", "--repeats", "2"],
    "mutations.py": ["--list"],
}


def test_every_script_has_tiny_arguments():
    scripts = {p.name for p in BENCHMARKS.glob("*.py") if p.name != "machine.py"}
    assert scripts == set(TINY), "benchmarks without tiny arguments in TINY: " \
        f"{sorted(scripts - set(TINY))}; entries without a script: {sorted(set(TINY) - scripts)}"


@pytest.mark.parametrize("script", sorted(TINY))
def test_benchmark_runs_on_a_tiny_horizon(script, tmp_path):
    result = subprocess.run([sys.executable, str(BENCHMARKS / script), *TINY[script]],
                            cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, f"{script} failed:\n{result.stdout[-2000:]}\n" \
                                   f"{result.stderr[-4000:]}"
    assert result.stdout.strip(), f"{script} printed nothing"
    assert "Traceback" not in result.stderr, result.stderr[-4000:]
