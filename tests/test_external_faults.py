"""What a late, dead or wrong client of an external unit gets (docs/external.md): each miss
goes to the unit's policy (on_miss: hold, safe, stop) after its timeout, flagged on the unit's
channel at its step and counted; a client that garbles a datagram, replies with the wrong size
or out of order, says BYE or is gone stops the run naming the unit, the step and the time,
and the recording is finished and holds every step before; Ctrl-C ends a run that waits for a
reply at once. The clients (tests/external_clients.py) run in threads of this process, against
the echo scenario of test_external (0.2 s at 1 ms: 200 steps).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from master.run import run_scenario
from master.schedule import SimulationError

sys.path.insert(0, str(Path(__file__).parent))
from external_clients import started  # noqa: E402
from test_external import (
    COSIM,
    STEP_NS,
    decoded,
    echo_scenario,
    expected_echo,  # noqa: E402
    metadata,
)

TIMEOUT_S = 0.02  # the misses' timeout: answers in lock-step take about 0.1 ms


def run(tmp_path, behaviour, policy="stop", timeout=TIMEOUT_S, **client):
    """The echo scenario against a client that does ``behaviour``: (summary or the
    SimulationError, the recording, the client)."""
    peer = started(behaviour, **client)
    out = tmp_path / f"{behaviour}.mcap"
    scenario = echo_scenario(tmp_path, peer.address, timeout=timeout, policy=policy)
    try:
        outcome = run_scenario(scenario, out, progress=False)
    except SimulationError as exc:
        outcome = exc
    peer.join(5)
    return outcome, out, peer


def assert_finished_and_failed_at(out: Path, error, step: int) -> None:
    """A finished recording, failed at the start of ``step`` in unit ext, with the outputs of
    every step before it (and the INIT's) as the client answered them."""
    assert isinstance(error, SimulationError), error
    assert out.is_file() and not out.with_name(out.name + ".part").exists()
    run_meta = metadata(out)["run"]
    t_fail = (step - 1) * STEP_NS / 1e9
    assert (run_meta["status"], run_meta["failed_unit"]) == ("failed", "ext")
    assert float(run_meta["failed_time_s"]) == t_fail
    assert "ext (external, udp://127.0.0.1:" in str(error) and f"at t = {t_fail:.9g} s" in str(
        error
    )
    records = decoded(out, "/ext")
    assert [t for t, _ in records] == [k * STEP_NS for k in range(step)]
    for t_ns, message in records:
        assert (list(message.y), message.k, message.missed) == (*expected_echo(t_ns), False)


# ---- misses and the policies ----------------------------------------------------------------


def test_a_client_that_stops_answering_stops_the_run_with_on_miss_stop(tmp_path):
    error, out, _ = run(tmp_path, "silent", at=50)
    assert_finished_and_failed_at(out, error, 50)
    assert "no reply to step 50 within the timeout of 20 ms (on_miss: stop)" in str(error)


@pytest.mark.parametrize("policy", ["hold", "safe"])
def test_a_client_that_stops_answering_gets_its_policy_at_every_step(tmp_path, policy):
    """From step 150 on every reply is missed: each step's outputs are the last answered
    ones (hold) or the declared safe values y = [-1, -2], k = 0 (safe), flagged missed, the
    run goes to its end and counts 51 misses from t = 0.149 s to 0.199 s."""
    summary, out, _ = run(tmp_path, "silent", policy=policy, at=150)
    assert not isinstance(summary, Exception), summary
    records = decoded(out, "/ext")
    assert len(records) == 201
    last_answer = expected_echo(149 * STEP_NS)
    for t_ns, message in records:
        got = (list(message.y), message.k, message.missed)
        if t_ns < 150 * STEP_NS:
            assert got == (*expected_echo(t_ns), False), t_ns
        else:
            assert got == ((*last_answer, True) if policy == "hold" else ([-1.0, -2.0], 0, True)), (
                t_ns
            )
    stats = summary.external["ext"]
    assert (stats["misses"], stats["first_miss_t_s"], stats["last_miss_t_s"]) == (51, 0.149, 0.199)
    assert stats["steps"] == 200 and stats["on_miss"] == policy
    assert metadata(out)["run"]["status"] == "ok"


def test_late_replies_are_misses_and_are_dropped_when_they_come(tmp_path):
    """Every 30th step from step 20 the client replies 50 ms late (the timeout is 20 ms):
    exactly those steps are missed and flagged (hold), the late replies that come while the
    run goes are dropped and counted, every other step is the client's answer."""
    summary, out, peer = run(tmp_path, "late", policy="hold", at=20, every=30, delay_s=0.05)
    assert not isinstance(summary, Exception), summary
    late = set(peer.late_steps)
    assert late == set(range(20, 201, 30))
    held = None
    for t_ns, message in decoded(out, "/ext"):
        seq = t_ns // STEP_NS
        got = (list(message.y), message.k, message.missed)
        if seq in late:
            assert got == (*held, True), t_ns
        else:
            held = expected_echo(t_ns)
            assert got == (*held, False), t_ns
    stats = summary.external["ext"]
    assert stats["misses"] == len(late)
    assert 1 <= stats["late_replies"] <= stats["misses"]  # the last may come after the end


# ---- clients that break the protocol --------------------------------------------------------


@pytest.mark.parametrize(
    "behaviour, says",
    [
        ("garbage", "the client sent a datagram that does not start with b'COSX'"),
        (
            "short",
            "the client's OUTPUT of step 30 has 40 bytes; expected 48 (the 24-byte header "
            "and 3 float64 outputs)",
        ),
        (
            "disorder",
            "the client replied out of order: an OUTPUT for step 31 where the OUTPUT of "
            "step 30 was due",
        ),
        (
            "bye",
            "the client closed the session while step 30 was due: 'the client was told to stop'",
        ),
    ],
)
def test_a_client_that_breaks_the_protocol_stops_the_run_naming_it(tmp_path, behaviour, says):
    error, out, _ = run(tmp_path, behaviour, policy="hold", at=30)
    assert_finished_and_failed_at(out, error, 30)
    assert says in str(error), str(error)


def test_a_client_that_is_gone_stops_the_run_at_the_next_step(tmp_path):
    """The client leaves at step 30 without replying: that step is missed (hold), and the
    next datagram finds nothing at the port (refused): the run stops at step 31."""
    error, out, _ = run(tmp_path, "close", policy="hold", at=30)
    assert "the client is gone: its host refuses the datagrams" in str(error), error
    records = decoded(out, "/ext")
    assert [t for t, _ in records] == [k * STEP_NS for k in range(31)]  # to step 30's end
    last, missed = records[29][1], records[30][1]
    assert missed.missed and (list(missed.y), missed.k) == (list(last.y), last.k)
    assert not any(m.missed for _, m in records[:30])
    assert float(metadata(out)["run"]["failed_time_s"]) == 0.030


@pytest.mark.parametrize(
    "behaviour, says",
    [
        (
            "wrong_layout",
            "the client test client takes 2 inputs and gives 4 outputs; the scenario "
            "declares 2 and 3",
        ),
        ("refuse", "the client refused the run: not this layout"),
    ],
)
def test_a_client_that_cannot_serve_the_layout_fails_the_run_at_its_start(
    tmp_path, behaviour, says
):
    error, out, _ = run(tmp_path, behaviour)
    assert isinstance(error, SimulationError) and says in str(error), error
    assert str(error).startswith("initialization failed: ext (external, udp://127.0.0.1:")
    assert metadata(out)["run"]["status"] == "failed"


@pytest.mark.parametrize(
    "behaviour, policy, client, code, says",
    [
        (
            "silent",
            "stop",
            {"at": 50},
            1,
            "no reply to step 50 within the timeout of 20 ms (on_miss: stop)",
        ),
        (
            "silent",
            "hold",
            {"at": 150},
            0,
            "on_miss hold): 51 of 200 replies missed (t = 0.149 .. 0.199 s)",
        ),
        (
            "late",
            "safe",
            {"at": 20, "every": 30, "delay_s": 0.05},
            0,
            "on_miss safe): 7 of 200 replies missed (t = 0.019 .. 0.199 s)",
        ),
        (
            "garbage",
            "hold",
            {"at": 30},
            1,
            "the client sent a datagram that does not start with b'COSX'",
        ),
        ("close", "hold", {"at": 30}, 1, "the client is gone: its host refuses the datagrams"),
    ],
)
def test_the_command_ends_each_fault_with_its_exit_code_and_no_traceback(
    tmp_path, behaviour, policy, client, code, says
):
    """`cosim run` against each fault: a run its policy carries to the end exits 0 and its
    summary counts the misses with their times; a stopped one exits 1 with the unit, the
    time and the reason in one line and says what it wrote."""
    peer = started(behaviour, **client)
    out = tmp_path / f"{behaviour}.mcap"
    scenario = echo_scenario(tmp_path, peer.address, timeout=TIMEOUT_S, policy=policy)
    done = subprocess.run(
        [*COSIM, "run", str(scenario), "-o", str(out)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == code and "Traceback" not in done.stderr, done.stderr
    assert says in " ".join((done.stdout + done.stderr).split())  # the summary is wrapped
    assert out.is_file() and not out.with_name(out.name + ".part").exists()
    if code:
        failed = [line for line in done.stderr.splitlines() if "the simulation failed" in line]
        assert len(failed) == 1 and says in failed[0], done.stderr
        assert failed[0].startswith(
            "cosim run: the simulation failed: ext (external, udp://127.0.0.1:"
        )
        assert f"wrote what ran until then to {out}" in done.stderr
    else:
        assert metadata(out)["run"]["status"] == "ok"


def test_ctrl_c_while_waiting_for_a_reply_ends_the_run_at_once(tmp_path):
    """A silent client and a 30 s timeout (hold): Ctrl-C during the wait ends the run
    within 0.3 s (the wait looks every 0.05 s), not abandoned, the recording finished."""
    peer = started("silent", at=10)
    out = tmp_path / "wait.mcap"
    scenario = echo_scenario(tmp_path, peer.address, timeout=30.0, policy="hold")
    pressed = []

    def press() -> None:
        pressed.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Timer(2.0, press)
    timer.start()
    with pytest.raises(SimulationError) as info:
        run_scenario(scenario, out, progress=False)
    took = time.monotonic() - pressed[0]
    assert info.value.interrupted and not getattr(info.value, "abandoned", False)
    assert took < 0.3, took
    assert metadata(out)["run"]["status"] == "failed"
    assert np.all([not m.missed for _, m in decoded(out, "/ext")])
