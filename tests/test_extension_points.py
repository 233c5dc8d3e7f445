"""The master's extension points as types (master/observer.py, master/manipulator.py), on the
small hand-written feed-through FMU (y = gain x_in, gain 1.5 from its resources): a
manipulator's change reaches the unit at the next step and every observer hears of it; the
scheduler takes only objects of the declared types."""

from __future__ import annotations

import numpy as np
import pytest

from master.fmu import FmuUnit
from master.manipulator import Manipulator
from master.observer import Observer
from master.scenario import load_scenario
from master.schedule import Simulation
from master.system import require_system

NS = 1_000_000_000
GAIN = 1.5  # the feed-through's resources/gain.txt (conftest.small_fmus)
X_START = 0.25  # x_in's start value in its modelDescription


class _SetX(Manipulator):
    def __init__(self, t_ns: int, value: float):
        self.t_ns, self.value = t_ns, value

    def change_times(self):
        return [self.t_ns]

    def changes(self, t_ns):
        return [("feed", "x_in", self.value)] if t_ns == self.t_ns else []


class _Watch(Observer):
    def __init__(self):
        self.y: list[tuple[int, float]] = []
        self.changes: list[tuple] = []

    def on_start(self, sim):
        self.column = sim.units["feed"].output_names.index("y")

    def on_output(self, unit, t_ns, outputs):
        self.y.append((t_ns, float(outputs[self.column])))

    def on_change(self, t_ns, unit, var, value):
        self.changes.append((t_ns, unit, var, value))


def _simulate(tmp_path, small_fmus, observers, manipulators):
    path = tmp_path / "feed.yaml"
    path.write_text(
        f"name: feed\nstop_time: 0.5\nunits:\n"
        f"  feed: {{fmu: {small_fmus['feedthrough']}, step: 0.1}}\n"
    )
    scenario = load_scenario(path)
    system = require_system(scenario, [], [])
    units = {"feed": FmuUnit(system.descriptions["feed"], "feed")}
    sim = Simulation(system, units, observers, "python", manipulators)
    try:
        sim.initialize(0.5)
        sim.run(NS // 2)
    finally:
        sim.close()


def test_a_manipulators_change_acts_at_its_step_and_the_observers_hear_of_it(tmp_path, small_fmus):
    """(The Python loop: the compiled one does not move the unit's Strings; the live and
    replay tests run manipulators in the compiled loop.)"""
    watch, other = _Watch(), _Watch()
    _simulate(tmp_path, small_fmus, [watch, other], [_SetX(NS // 5, 2.0)])
    times = [t for t, _ in watch.y]
    y = np.array([v for _, v in watch.y])
    assert times == [k * NS // 10 for k in range(6)]
    # before the change the start value passes; the step from 0.2 s takes the new input
    assert np.array_equal(y, GAIN * np.array([X_START] * 3 + [2.0] * 3))
    assert watch.changes == other.changes == [(NS // 5, "feed", "x_in", 2.0)]


def test_only_the_declared_types_are_taken(tmp_path, small_fmus):
    class Duck:  # an observer's methods, but not an Observer
        def on_output(self, unit, t_ns, outputs):
            pass

    with pytest.raises(TypeError, match="Duck is not a master.observer.Observer"):
        _simulate(tmp_path, small_fmus, [Duck()], [])
    with pytest.raises(TypeError, match="_Watch is not a master.manipulator.Manipulator"):
        _simulate(tmp_path, small_fmus, [], [_Watch()])
