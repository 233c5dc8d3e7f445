"""Every shipped unit under hostile FMI calls: random, extreme, non-finite and out-of-range
parameters and inputs, tiny, huge, odd and invalid steps, in a child process with a deadline.
Every call must return a status (ok, warning, discard or error) within CALL_DEADLINE_S: never a
hang, a crash, or fmi2Fatal."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import pytest

from fmu_sources.build import build_fmu, project_units

HERE = Path(__file__).parent
UNITS = [spec.name for spec in project_units()]
SEED = 2412
CASES = 40  # per unit, each a fresh instance with up to 40 steps
CALL_DEADLINE_S = 10.0  # any single FMI call; the slowest seen is stated in the assertion text
ALLOWED = {"ok", "warning", "discard", "error"}


@pytest.fixture(scope="module")
def shipped(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("shipped")
    return {spec.name: build_fmu(spec, out) for spec in project_units()}


def _lines(process: subprocess.Popen, sink: list) -> None:
    for line in process.stdout:
        sink.append((time.monotonic(), json.loads(line)))


@pytest.mark.parametrize("unit", UNITS)
def test_hostile_calls_end_with_a_status(unit, shipped, tmp_path):
    folder = tmp_path / "unzipped"
    with zipfile.ZipFile(shipped[unit]) as archive:
        archive.extractall(folder)
    process = subprocess.Popen(
        [sys.executable, str(HERE / "unit_fuzz_worker.py"), str(folder), str(SEED), str(CASES)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    events: list = []
    reader = threading.Thread(target=_lines, args=(process, events), daemon=True)
    reader.start()
    started = time.monotonic()
    while reader.is_alive():
        reader.join(0.1)
        if (
            events
            and "call" in events[-1][1]
            and time.monotonic() - events[-1][0] > CALL_DEADLINE_S
        ):
            process.kill()
            pytest.fail(
                f"{unit}: case {events[-1][1]['case']}: {events[-1][1]['call']} did not "
                f"return within {CALL_DEADLINE_S} s"
            )
    process.wait(timeout=30)
    stderr = process.stderr.read()
    assert process.returncode == 0, f"{unit}: worker ended {process.returncode}: {stderr[-3000:]}"
    calls = [e for e in events if "call" in e[1]]
    statuses = [e for e in events if "status" in e[1]]
    assert len(calls) == len(statuses), f"{unit}: a call did not report its status"
    outcomes: dict[str, int] = {}
    slowest = 0.0
    for (t_call, call), (t_done, status) in zip(calls, statuses):
        slowest = max(slowest, t_done - t_call)
        assert status["status"] in ALLOWED, (unit, call, status)
        outcomes[status["status"]] = outcomes.get(status["status"], 0) + 1
    print(
        f"{unit}: {len(calls)} calls in {time.monotonic() - started:.1f} s, slowest "
        f"{slowest:.3f} s: {outcomes}"
    )
