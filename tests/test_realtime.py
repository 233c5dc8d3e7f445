"""Real-time pacing (``cosim run --realtime``/``--speed``, master/pacing.py): the lateness of
every sample against a scripted clock, and a paced run of paper_ctc_twin on the wall clock."""

from __future__ import annotations

import json
import time

import numpy as np
from mcap.reader import make_reader

from cosim.app.cli import twin_application

APP = twin_application()
from master.pacing import NS, Pacer
from master.run import run_scenario

SAMPLE_NS = 1_000_000


class FakeClock:
    """A wall clock that moves only when the 'units' compute or the pacer sleeps."""

    def __init__(self):
        self.now = 100.0
        self.slept: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        assert seconds > 0
        self.slept.append(seconds)
        self.now += seconds


class _Sim:
    t_ns = 0
    notes: dict = {}


def drive(pacer: Pacer, clock: FakeClock, compute_s) -> list[float]:
    """Run windows whose samples cost ``compute_s[k]`` each; the wall time at which each
    sample's outputs exist (the end of its window)."""
    pacer.on_loop_start(_Sim())
    per_window = pacer.window_ns // SAMPLE_NS
    done_at, t_ns = [], 0
    for start in range(0, len(compute_s), per_window):
        costs = compute_s[start : start + per_window]
        clock.now += sum(costs)
        t_ns += len(costs) * SAMPLE_NS
        done_at += [clock.now] * len(costs)
        pacer.on_progress(t_ns)
    return done_at


def test_lateness_of_every_sample_against_its_deadline():
    clock, warnings = FakeClock(), []
    pacer = Pacer(1.0, SAMPLE_NS, warn=warnings.append, clock=clock, sleep=clock.sleep)
    assert pacer.window_ns == 10 * SAMPLE_NS  # 10 ms of wall time at 1x
    rng = np.random.default_rng(7)
    compute = rng.uniform(0.2e-3, 0.6e-3, 600)  # keeps up: 0.6 ms < 1 ms a sample
    compute[150:160] = 12e-3  # a stall of 120 ms in all: late, then caught up
    origin = clock.now + pacer.window_ns / NS  # t = 0 is due one window after the start
    done_at = drive(pacer, clock, compute.tolist())
    deadlines = origin + (np.arange(600) + 1) * SAMPLE_NS / NS
    expected = np.maximum(np.array(done_at) - deadlines, 0.0)
    np.testing.assert_allclose(pacer.lateness_s, expected, rtol=0, atol=1e-12)
    stats = pacer.statistics()
    assert stats["samples"] == 600
    assert stats["late_samples"] == int((expected > 0).sum()) > 0
    assert stats["lateness_max_s"] == expected.max() > pacer.WARN_LATE_S
    assert stats["lateness_p99_s"] == np.percentile(expected, 99)
    assert len(warnings) == 1 and "does not keep up" in warnings[0]  # once, not per sample
    assert expected[:150].max() == 0 and expected[-100:].max() == 0  # on time; caught up


def test_a_machine_that_keeps_up_sleeps_and_is_never_late():
    clock = FakeClock()
    pacer = Pacer(0.5, SAMPLE_NS, clock=clock, sleep=clock.sleep)
    start = clock.now
    done_at = np.array(drive(pacer, clock, [0.1e-3] * 1000))  # 1 s simulated
    deadlines = start + pacer.window_ns / NS / 0.5 + (np.arange(1000) + 1) * SAMPLE_NS / NS / 0.5
    window_s = pacer.window_ns / NS / 0.5
    assert (done_at - deadlines).min() >= -2 * window_s - 1e-12  # never more than 2 windows ahead
    pacer.on_finish(type("S", (), {"t_ns": 1000 * SAMPLE_NS, "notes": {}})(), None)
    assert pacer.statistics()["late_samples"] == 0
    lead = pacer.window_ns / NS / 0.5  # the first window's head start
    assert abs(clock.now - start - (2.0 + lead)) < 1e-9  # ends at the stop time's deadline
    assert abs(clock.now - start - 0.1 - sum(clock.slept)) < 1e-9  # the rest was sleep


def test_speed_half_makes_a_one_second_run_take_two_seconds(tmp_path):
    """paper_ctc_twin, 1 s at --speed 0.5: 2 s +- 5 % of wall time (the issue's bound), and
    the lateness statistics in the summary and in the recording's metadata."""
    output = tmp_path / "paced.mcap"
    APP.prepare_run(APP.resolve_scenario("paper_ctc_twin"))
    started = time.monotonic()
    summary = run_scenario(
        APP.resolve_scenario("paper_ctc_twin"),
        output,
        stop_time=1.0,
        fmu_search=APP.fmu_search(),
        speed=0.5,
        progress=False,
    )
    elapsed = time.monotonic() - started
    assert abs(summary.wall_loop_s - 2.0) <= 0.05 * 2.0
    assert elapsed >= 0.95 * 2.0  # measured outside the master too
    stats = summary.realtime
    assert stats["samples"] == 1000 and 0 <= stats["late_samples"] <= 1000
    assert 0 <= stats["lateness_p99_s"] <= stats["lateness_max_s"]
    with open(output, "rb") as stream:
        metadata = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
    assert {k: float(v) for k, v in metadata["realtime"].items()} == {
        k: float(v) for k, v in stats.items()
    }
    assert json.loads(metadata["run"]["simulated_s"]) == 1.0
