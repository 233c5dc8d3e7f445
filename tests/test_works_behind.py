"""An observer that works behind the compiled loop (``Observer.works_behind``: the recorder,
whose writer thread encodes a batch after ``on_batch`` returns). The loop ends such a run in
short batches, so that the work left after the last step is a short batch's and not the
half of the run a growing batch can hold, and runs with a short thread switch interval,
restored when the loop ends, failed or not. On the hand-written counter FMU (one Integer
step, far shorter than the loop's BATCH_WALL_S per batch: its batches grow to the largest).
"""

from __future__ import annotations

import math
import sys
import threading

import pytest

from master.fmu import FmuUnit
from master.observer import Observer
from master.run import run_scenario
from master.scenario import load_scenario
from master.schedule import Simulation, SimulationError
from master.system import require_system

NS = 1_000_000_000
STEPS = 3000  # 3 s at 1 ms


def _us(seconds: float) -> int:
    """Python keeps its switch interval in whole microseconds."""
    return round(seconds * 1e6)


class _Batches(Observer):
    """Keeps each batch's rows and the switch interval the loop runs with."""

    def __init__(self, behind: bool):
        self.works_behind = behind
        self.rows: list[int] = []
        self.switch_us: set[int] = set()

    def on_batch(self, batch):
        self.rows.append(len(batch.t_start_ns))
        self.switch_us.add(_us(sys.getswitchinterval()))


def _scenario(tmp_path, small_fmus, fmu: str = "counter"):
    path = tmp_path / "count.yaml"
    path.write_text(
        f"name: count\nstop_time: {STEPS / 1000}\nunits:\n"
        f"  count: {{fmu: {small_fmus[fmu]}, step: 1.0e-3, parameters: {{limit: 1000000}}}}\n"
    )
    return path


def _run(tmp_path, small_fmus, observer, fmu: str = "counter") -> None:
    system = require_system(load_scenario(_scenario(tmp_path, small_fmus, fmu)), [], [])
    _simulate(system, observer)


def _simulate(system, observer) -> None:
    units = {"count": FmuUnit(system.descriptions["count"], "count")}
    sim = Simulation(system, units, [observer], "native")
    try:
        sim.initialize(STEPS / 1000)
        sim.run(STEPS * NS // 1000)
    finally:
        sim.close()


def _each_at_most_half_of_what_is_left(rows: list[int]) -> bool:
    left = sum(rows)
    for n in rows:
        if n > max(Simulation.TAPER_ROWS, math.ceil(left / 2)):
            return False
        left -= n
    return True


def test_a_run_watched_from_behind_ends_in_short_batches(tmp_path, small_fmus):
    behind, plain = _Batches(behind=True), _Batches(behind=False)
    _run(tmp_path, small_fmus, behind)
    _run(tmp_path, small_fmus, plain)
    assert sum(behind.rows) == sum(plain.rows) == STEPS
    # the plain loop's batches grow 4x per batch to BATCH_WALL_S: its last holds over a
    # tenth of the run, what a writer behind it would still have to do after the last step
    assert plain.rows[-1] > STEPS / 10 and not _each_at_most_half_of_what_is_left(plain.rows)
    assert behind.rows[-1] <= Simulation.TAPER_ROWS
    assert _each_at_most_half_of_what_is_left(behind.rows)


def test_the_switch_interval_is_short_while_watched_from_behind_and_restored(tmp_path, small_fmus):
    before = sys.getswitchinterval()
    behind, plain = _Batches(behind=True), _Batches(behind=False)
    _run(tmp_path, small_fmus, behind)
    assert sys.getswitchinterval() == before
    _run(tmp_path, small_fmus, plain)
    assert behind.switch_us == {_us(min(before, Simulation.SWITCH_S))}
    assert plain.switch_us == {_us(before)}
    failed = _Batches(behind=True)  # this counter returns fmi2Discard from a step past 0.35 s
    with pytest.raises(SimulationError):
        _run(tmp_path, small_fmus, failed, fmu="discard")
    assert failed.rows and failed.switch_us == {_us(min(before, Simulation.SWITCH_S))}
    assert sys.getswitchinterval() == before


class _Hook:
    """A recorder hook (extra channels) that sees the batches the writer thread encodes."""

    def __init__(self):
        self.rows: list[int] = []

    def on_start(self, sim, writer) -> None:
        pass

    def on_output(self, unit, t_ns, outputs) -> None:  # the outputs at t = 0
        pass

    def on_batch(self, batch) -> list:
        self.rows.append(len(batch.t_start_ns))
        return []


def test_the_recorder_works_behind_the_loop(tmp_path, small_fmus):
    """Through ``cosim run``'s path: the recorder's batches, past the gate that guards the
    observers, end short."""
    hook = _Hook()
    run_scenario(
        _scenario(tmp_path, small_fmus),
        tmp_path / "count.mcap",
        progress=False,
        engine="native",
        extra_channels=hook,
    )
    assert sum(hook.rows) == STEPS
    assert hook.rows[-1] <= Simulation.TAPER_ROWS and _each_at_most_half_of_what_is_left(hook.rows)


class _Paced(_Batches):
    """Waits at its ``at``-th batch for ``event`` (after setting ``started`` at its first)."""

    def __init__(self, at: int, event: threading.Event):
        super().__init__(behind=True)
        self.at, self.event, self.started = at, event, threading.Event()

    def on_batch(self, batch):
        super().on_batch(batch)
        self.started.set()
        if len(self.rows) == self.at:
            assert self.event.wait(30), "the other run did not get there"


def test_two_runs_in_one_process_put_the_switch_interval_back(tmp_path, small_fmus):
    """The interval is the process's: of two runs in threads, overlapping, the first to
    start keeps the interval it found and the last to end puts it back (here the second: it
    waits at its second batch until the first has ended)."""
    before = sys.getswitchinterval()
    system = require_system(load_scenario(_scenario(tmp_path, small_fmus)), [], [])
    first_done = threading.Event()
    second = _Paced(2, first_done)
    first = _Paced(2, second.started)  # goes on once the second runs

    def run_first():
        _simulate(system, first)
        first_done.set()

    threads = [threading.Thread(target=run_first)]
    threads.append(
        threading.Thread(target=lambda: first.started.wait(30) and _simulate(system, second))
    )
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(60)
    assert sum(first.rows) == sum(second.rows) == STEPS
    assert first.switch_us == second.switch_us == {_us(min(before, Simulation.SWITCH_S))}
    assert sys.getswitchinterval() == before
