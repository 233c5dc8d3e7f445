"""Multi-rate Gauss-Seidel stepping of a checked :class:`~master.system.System`.

Time is integer nanoseconds. Each base step, the units due at that time step in the system's
Gauss-Seidel order; each reads the latest outputs of its sources (held between their steps).
After a unit steps, units with direct feedthrough fed by it get their inputs again and their
outputs re-read, so an algebraic unit (a rigid drivetrain) always reflects its sources' newest
values. Observers (:class:`master.observer.Observer`: the recorder, the progress bar) see every
completed communication point; manipulators (:class:`master.manipulator.Manipulator`: the live
server, a replay of recorded changes) change inputs and parameters before a base step; the
scheduler itself knows nothing of files (libcosim's algorithm/observer/manipulator split).

Two engines run the same steps: ``native`` (default) executes batches of base steps in C
(:mod:`master.stepper`, no Python between FMI calls) and hands observers each batch at once
(:class:`Batch`; by default an observer gets it output by output); ``python`` is the
step-by-step loop in Python, the reference the native engine is tested against. A batch ends at
the stop time and at every event, so events, failures and Ctrl-C act at the same steps in both.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from contextlib import nullcontext
import numpy as np

from master.external import ExternalUnitError
from master.fmi_types import to_buffer
from master.fmu import FmiCallError, FmuUnit, start_value
from master.manipulator import Manipulator
from master.observer import Observer
from master.switch_interval import short_switch_interval
from master.system import System

NS = 1_000_000_000


class SimulationError(RuntimeError):
    """The run stopped: a unit failed, produced a non-finite output, or was interrupted."""

    def __init__(
        self,
        message: str,
        unit: str | None = None,
        t: float | None = None,
        variable: str | None = None,
        interrupted: bool = False,
    ):
        self.unit, self.t, self.variable = unit, t, variable
        self.interrupted = interrupted  # by the user (Ctrl-C), not by the units
        super().__init__(message)


# ``sim.notes`` (name -> {key: text}) is what observers report for the recording's metadata.


@dataclass
class Timing:
    wall_loop_s: float = 0.0
    per_unit_s: dict[str, float] = field(default_factory=dict)  # its set, doStep, get, refreshes
    calls: int = 0  # FMI calls in the stepping loop
    steps: dict[str, int] = field(default_factory=dict)
    do_step_s: dict[str, float] = field(default_factory=dict)  # its fmi2DoStep calls alone

    @property
    def master_s(self) -> float:
        """The master's own share of the loop: loop wall minus the units' doStep time."""
        return self.wall_loop_s - sum(self.do_step_s.values())


@dataclass
class Batch:
    """Consecutive base steps as observers see them. Row k is the base step from
    ``t_start_ns[k]``: ``snapshots[k]`` holds every unit's outputs after it (unit ``name`` in
    columns ``slices[name]``; of the outputs that are read, see the ``reads`` hook: the others
    hold their initial values), ``reported[k, i]`` says unit ``order[i]`` stepped in it, to
    ``t_start_ns[k] + steps_ns[name]``. The arrays are reused by the next batch: copy what you
    keep."""

    t_start_ns: np.ndarray  # (rows,) int64
    reported: np.ndarray  # (rows, units) bool
    snapshots: np.ndarray  # (rows, width)
    order: list[str]
    slices: dict[str, slice]
    steps_ns: dict[str, int]

    def rows_of(self, unit: str) -> np.ndarray:
        """Rows in which ``unit`` stepped, in time order."""
        return np.flatnonzero(self.reported[:, self.order.index(unit)])

    def times(self, unit: str, rows: np.ndarray) -> np.ndarray:
        """Ends of the steps ``unit`` made in those rows (ns): the times of its outputs."""
        return self.t_start_ns[rows] + self.steps_ns[unit]

    def outputs(self, unit: str, rows: np.ndarray) -> np.ndarray:
        """(len(rows), outputs) of ``unit`` after those rows."""
        return self.snapshots[rows, self.slices[unit]]

    def records(self):
        """(unit, t_ns, outputs) of every reported step, in the order the steps completed
        (base step, then Gauss-Seidel order): what ``on_output`` receives."""
        rows, positions = np.nonzero(self.reported)
        for k, i in zip(rows.tolist(), positions.tolist()):
            name = self.order[i]
            yield (
                name,
                int(self.t_start_ns[k]) + self.steps_ns[name],
                self.snapshots[k, self.slices[name]],
            )


@dataclass
class _Route:
    """Copy outputs of one source unit into inputs of one destination unit."""

    src: FmuUnit
    src_index: np.ndarray
    dst_index: np.ndarray
    feeds_direct: bool  # some of these inputs reach an output directly


def _ended_ns(ended_s: float, t_ns: int, h_ns: int) -> int:
    """The time (ns) of the outputs of a unit that ended the simulation in its step from t_ns
    over h_ns, having reached ``ended_s`` (within the step)."""
    return min(max(int(round(ended_s * NS)), t_ns), t_ns + h_ns)


class Simulation:
    ENGINES = ("auto", "native", "python")
    BATCH_WALL_S = 0.1  # a native batch aims at this much wall time (progress, Ctrl-C)
    BATCH_BYTES = 1 << 25  # at most this much snapshot memory per batch
    # with an observer that works behind (Observer.works_behind): a batch holds at most half
    # of the rows left to the stop time, down to TAPER_ROWS, and the loop runs with Python's
    # thread switch interval at SWITCH_S, so that the stepping thread waits at most about
    # that long for the GIL held by the observer's thread (Python's default: 5 ms)
    TAPER_ROWS = 64
    SWITCH_S = 2e-4

    def __init__(
        self,
        system: System,
        units: dict[str, FmuUnit],
        observers: list[Observer] = (),
        engine: str = "auto",
        manipulators: list[Manipulator] = (),
    ):
        if engine not in self.ENGINES:
            raise ValueError(f"engine {engine!r}: expected one of {', '.join(self.ENGINES)}")
        for hook, kind in [
            *((o, Observer) for o in observers),
            *((m, Manipulator) for m in manipulators),
        ]:
            if not isinstance(hook, kind):
                raise TypeError(f"{type(hook).__name__} is not a {kind.__module__}.{kind.__name__}")
        self.system = system
        self.units = units
        self.observers = list(observers)
        self.engine = engine
        self.timing = Timing(
            per_unit_s={u: 0.0 for u in units},
            steps={u: 0 for u in units},
            do_step_s={u: 0.0 for u in units},
        )
        self.t_ns = 0
        # set by a signal handler (Ctrl-C): stop after the current step (Python loop) or batch
        # (native loop, about BATCH_WALL_S of wall time)
        self.stop_requested = False
        self.stop_cause = "by the user"  # for the reason: master.run.interrupt_cause
        self._busy: str | None = None  # the unit in a call (initialization, Python loop)
        self._routes: dict[str, list[_Route]] = {}
        self._stepper = None
        # (unit, its time) once a unit ended the simulation itself (FMI 3.0
        # terminateSimulation, FMI 2.0 fmi2Discard with fmi2Terminated): the run ends there, ok
        self.ended: tuple[str, float] | None = None
        self.notes: dict[str, dict[str, str]] = {}
        self.manipulators = list(manipulators)
        self._prepare()

    # ---- wiring ---------------------------------------------------------------------------

    def _prepare(self) -> None:
        sys = self.system
        for name, unit in self.units.items():
            desc = sys.descriptions[name]
            (outputs, string_outputs), (inputs, string_inputs) = (
                desc.io_names("output"),
                desc.io_names("input"),
            )
            unit.step_ns = sys.steps_ns[name]  # an FMI 3.0 unit's clocks tick on its grid
            unit.prepare_io(outputs, inputs, string_outputs, string_inputs)
            for var in inputs + string_inputs:  # unconnected inputs keep their start values
                value = sys.input_values[name].get(var, start_value(desc.variables[var]))
                if value is not None:
                    self._set_input(unit, var, value)
        self._string_routes: dict[str, list[tuple[FmuUnit, int, int]]] = {}
        for name, unit in self.units.items():
            desc = sys.descriptions[name]
            direct = {i for ins in desc.direct.values() for i in ins}
            by_source: dict[str, list] = {}
            self._string_routes[name] = [
                (
                    self.units[l.src_unit],
                    self.units[l.src_unit].string_output_names.index(l.src_var),
                    unit.string_input_names.index(l.dst_var),
                )
                for l in sys.links_into(name)
                if l.dst_var in unit.string_input_names
            ]
            for link in sys.links_into(name):
                if link.dst_var in unit.string_input_names:
                    continue
                src = self.units[link.src_unit]
                by_source.setdefault(link.src_unit, []).append(
                    (
                        src.output_names.index(link.src_var),
                        unit.input_names.index(link.dst_var),
                        link.dst_var in direct,
                    )
                )
            self._routes[name] = [
                _Route(
                    self.units[src],
                    np.array([a for a, _, _ in rows], dtype=np.intp),
                    np.array([b for _, b, _ in rows], dtype=np.intp),
                    any(c for _, _, c in rows),
                )
                for src, rows in by_source.items()
            ]
        # feedthrough units to refresh after each unit steps, in Gauss-Seidel order
        # (those with an input of any type connected from it that reaches an output directly;
        # an FMI 3.0 unit in its Event Mode, where a get may follow a set: not one without)
        direct = {
            name: {i for ins in sys.descriptions[name].direct.values() for i in ins}
            for name in self.units
        }
        refreshable = {
            name
            for name, unit in self.units.items()
            if unit.fmi_version == 2 or sys.descriptions[name].has_event_mode
        }
        self._refresh: dict[str, list[str]] = {}
        for name in self.units:
            self._refresh[name] = [
                other
                for other in sys.order
                if other != name
                and other in refreshable
                and any(
                    l.src_unit == name and l.dst_var in direct[other] for l in sys.links_into(other)
                )
            ]
        for other in {o for targets in self._refresh.values() for o in targets}:
            if self.units[other].fmi_version == 3:
                self.units[other].event_mode = True  # eventModeUsed: refreshed in Event Mode

    @staticmethod
    def _set_input(unit: FmuUnit, var: str, value) -> None:
        """Put a constant or an event's value into the unit's input buffers."""
        if var in unit.string_input_names:  # a String (str) or a Binary (bytes)
            unit.string_inputs[unit.string_input_names.index(var)] = (
                value if isinstance(value, bytes) else str(value)
            )
        else:
            position = unit.input_names.index(var)
            unit.inputs[position] = to_buffer(unit.desc.variables[var].info, value)

    def _gather(self, name: str) -> None:
        unit = self.units[name]
        for route in self._routes[name]:
            unit.inputs[route.dst_index] = route.src.outputs[route.src_index]
        for src, k, j in self._string_routes[name]:
            unit.string_inputs[j] = src.string_outputs[k]

    def _check_finite(self, name: str, t_ns: int) -> None:
        unit = self.units[name]
        outputs = unit.outputs[: unit.n_float_out]  # the floating-point ones (Reals first)
        if not np.isfinite(outputs).all():
            bad = int(np.flatnonzero(~np.isfinite(outputs))[0])
            var = self.units[name].output_names[bad]
            raise SimulationError(
                f"{name}: output {var} = {outputs[bad]} at t = {t_ns / NS:.9g} s is not finite",
                name,
                t_ns / NS,
                var,
            )

    # ---- initialization ---------------------------------------------------------------------

    def initialize(self, t_stop: float) -> None:
        sys = self.system
        for name, unit in self.units.items():
            self._busy = name
            log = sys.scenario.model.units[name].log
            if unit.instantiated:  # kept from an earlier run (master.pool): start it afresh
                unit.reset()
            else:
                unit.instantiate(log is True, log if isinstance(log, list) else ())
            unit.setup_experiment(0.0, t_stop)
            unit.set_parameters(sys.parameters[name])
            unit.enter_initialization_mode()
        ready: set[tuple[str, str]] = set()
        for name in self._init_order(ready):
            unit = self.units[name]
            self._busy = name
            self._gather(name)
            unit.set_inputs()
            if unit.exit_initialization_mode():  # an FMI 3.0 unit asked to end there
                self.ended = (name, 0.0)
            unit.get_outputs()
            self._check_finite(name, 0)
        for name in sys.order:  # one pass so every input holds its source's initial value
            self._gather(name)
            if self.units[name].initial_refresh():
                self.ended = (name, 0.0)
        self._busy = None
        for obs in self.observers:
            obs.on_start(self)
        for name in sys.order:
            for obs in self.observers:
                obs.on_output(name, 0, self.units[name].outputs)

    def _init_order(self, ready: set) -> list[str]:
        """Exit initialization in dependency order: next is the unit with the fewest initial
        unknowns' inputs whose sources have not initialized yet (ties: scenario order)."""
        sys = self.system
        source_of = {(l.dst_unit, l.dst_var): l.src_unit for l in sys.links}
        remaining, order, done = list(sys.scenario.model.units), [], set()

        def unready(name: str) -> int:
            deps = {i for ins in sys.descriptions[name].initial_deps.values() for i in ins}
            return sum(1 for i in deps if source_of.get((name, i), name) not in done | {name})

        while remaining:
            pick = min(remaining, key=lambda n: (unready(n), remaining.index(n)))
            order.append(pick)
            done.add(pick)
            remaining.remove(pick)
        return order

    # ---- stepping -----------------------------------------------------------------------------

    def apply_events(self, t_ns: int) -> None:
        for when, unit_name, var, value in self.system.events:
            if when == t_ns:
                self._set(unit_name, var, value)

    def _set(self, unit_name: str, var: str, value) -> None:
        """An input (taken at the unit's next step) or a tunable parameter (set now)."""
        unit = self.units[unit_name]
        if var in unit.input_names or var in unit.string_input_names:
            self._set_input(unit, var, value)
        else:
            unit.set_value(var, value)

    def _event_times(self) -> list[int]:
        """Times at which a batch must end: the scenario's events, the changes known ahead."""
        times = {e[0] for e in self.system.events}
        for manipulator in self.manipulators:
            times.update(manipulator.change_times() or ())
        return sorted(times)

    def _apply_changes(self, t_ns: int) -> None:
        """The manipulators' changes due before the base step at t_ns, announced to the
        observers."""
        for manipulator in self.manipulators:
            for unit_name, var, value in manipulator.changes(t_ns) or ():  # None: gated off
                self._set(unit_name, var, value)
                for obs in self.observers:
                    obs.on_change(t_ns, unit_name, var, value)

    def _begin_step(self, t_ns: int, event_times) -> None:
        """Before the base step at t_ns: stop if asked to (Ctrl-C), apply its events."""
        if self.stop_requested:
            raise KeyboardInterrupt
        if t_ns in event_times:
            self.apply_events(t_ns)
        if self.manipulators:
            self._apply_changes(t_ns)

    def run(self, t_stop_ns: int, progress_every_ns: int | None = None) -> Timing:
        """Step from ``self.t_ns`` to ``t_stop_ns``. Raises SimulationError when a unit fails,
        an output is not finite, or the run is interrupted; observers have seen every step
        completed before that."""
        if self.ended is not None:  # a unit ended the simulation in its initialization
            return self.timing
        if self._stepper is None:
            self._choose_reads()
        if self.engine != "python" and self._stepper is None:
            # False: no compiler, or variables the C loop does not move: use Python
            self._stepper = self._make_stepper() or False
        loop = self._run_native if self._stepper else self._run_python
        start = time.perf_counter()
        try:
            for obs in self.observers:  # (one may wait: a live server for its first viewer)
                obs.on_loop_start(self)
            start = time.perf_counter()
            loop(t_stop_ns, progress_every_ns)  # each keeps self.t_ns at the last completed step
        except (FmiCallError, ExternalUnitError) as exc:
            raise SimulationError(str(exc), exc.unit, exc.t) from exc
        except KeyboardInterrupt:
            raise SimulationError(
                f"interrupted {self.stop_cause} at t = {self.t_ns / NS:.9g} s",
                None,
                self.t_ns / NS,
                interrupted=True,
            ) from None
        finally:
            self.timing.wall_loop_s += time.perf_counter() - start
        return self.timing

    def _choose_reads(self) -> None:
        """Fetch in the loop only the Real outputs that are routed to a unit or that the
        observers read (all of them when an observer does not say what it reads)."""
        wanted = [obs.reads(self) for obs in self.observers]
        if any(reads is None for reads in wanted):
            return
        name_of = {id(unit): name for name, unit in self.units.items()}
        positions: dict[str, set[int]] = {name: set() for name in self.units}
        for routes in self._routes.values():
            for route in routes:
                positions[name_of[id(route.src)]].update(int(k) for k in route.src_index)
        for reads in wanted:
            for name, outputs in reads.items():
                index = {n: k for k, n in enumerate(self.units[name].output_names)}
                unknown = [n for n in outputs if n not in index]
                if unknown:
                    raise ValueError(
                        f"an observer reads {name}.{unknown[0]}, which is not an output of {name}"
                    )
                positions[name].update(index[n] for n in outputs)
        for name, unit in self.units.items():
            unit.read_outputs(sorted(k for k in positions[name] if k < unit.n_real_out))

    def _make_stepper(self):
        from master.stepper import NativeStepper, StepperBuildError

        strings = [name for name, unit in self.units.items() if unit.has_strings]
        events = [
            name for name, unit in self.units.items() if not unit.native_ok and name not in strings
        ]
        if strings or events:
            if self.engine == "native":
                what = (
                    f"{', '.join(strings)} has String or Binary inputs or outputs"
                    if strings
                    else f"{', '.join(events)} uses FMI 3.0 Event Mode (clocks)"
                )
                raise StepperBuildError(f"the compiled loop does not step this system: {what}")
            return None
        width = sum(len(u.outputs) for u in self.units.values())
        max_rows = int(np.clip(self.BATCH_BYTES // (8 * max(width, 1)), 16, 4096))
        routes = {
            name: [(r.src, r.src_index, r.dst_index) for r in self._routes[name]]
            for name in self.units
        }
        try:
            return NativeStepper(
                self.units,
                self.system.order,
                self.system.steps_ns,
                self.system.base_ns,
                routes,
                self._refresh,
                max_rows,
            )
        except StepperBuildError as exc:
            if self.engine == "native":
                raise
            warnings.warn(f"stepping in Python (slower): {exc}", RuntimeWarning, stacklevel=3)
            return None

    def _run_native(self, t_stop_ns: int, progress_every_ns: int | None) -> None:
        """Batches of base steps in the compiled loop; observers get one Batch each."""
        stepper, base = self._stepper, self.system.base_ns
        event_times = self._event_times()
        batch_rows = min(16, stepper.max_rows)
        taper = any(obs.works_behind for obs in self.observers)
        next_progress = self.t_ns + progress_every_ns if progress_every_ns else None
        clock = time.perf_counter
        t_ns = self.t_ns
        with short_switch_interval(self.SWITCH_S) if taper else nullcontext():
            try:
                while t_ns < t_stop_ns:
                    self._begin_step(t_ns, event_times)
                    limit = min(
                        [t_stop_ns]
                        + [e for e in event_times if e > t_ns][:1]
                        + ([next_progress] if next_progress else [])
                    )
                    n = min(batch_rows, -(-(limit - t_ns) // base))
                    if taper:
                        n = min(n, max(self.TAPER_ROWS, -(-(t_stop_ns - t_ns) // (2 * base))))
                    t0 = clock()
                    rows = stepper.run(t_ns, n)
                    batch_rows = self._next_batch_rows(n, clock() - t0, stepper.max_rows)
                    self._account(stepper, rows)
                    if rows:
                        self._deliver(
                            Batch(
                                t_ns + base * np.arange(rows, dtype=np.int64),
                                stepper.reported[:rows].view(bool),
                                stepper.snapshots[:rows],
                                stepper.order,
                                stepper.slices,
                                self.system.steps_ns,
                            )
                        )
                    t_ns += rows * base
                    self.t_ns = t_ns
                    if stepper.failure == stepper.TERMINATED:
                        self._deliver_ended(stepper)
                        break
                    if stepper.failure:
                        self._raise_failure(stepper)
                    if next_progress is None or t_ns >= next_progress:
                        if next_progress is not None:
                            next_progress += progress_every_ns
                        for obs in self.observers:
                            obs.on_progress(t_ns)
            finally:
                self.t_ns = t_ns

    def _next_batch_rows(self, rows: int, wall_s: float, max_rows: int) -> int:
        """Rows for the next batch: about BATCH_WALL_S of wall time, growing at most 4x."""
        per_row = wall_s / rows
        wanted = self.BATCH_WALL_S / per_row if per_row > 0 else max_rows
        return int(np.clip(wanted, 1, min(4 * rows, max_rows)))

    def _account(self, stepper, rows: int) -> None:
        timing = self.timing
        timing.calls += stepper.take_calls()
        for name, (wall_s, do_step_s) in stepper.wall().items():
            timing.per_unit_s[name] += wall_s
            timing.do_step_s[name] += do_step_s
        for name, count in zip(stepper.order, stepper.reported[:rows].sum(axis=0).tolist()):
            timing.steps[name] += count

    def _deliver(self, batch: Batch) -> None:
        for obs in self.observers:
            obs.on_batch(batch)

    def _deliver_ended(self, stepper) -> None:
        """A unit ended the simulation in the batch's last base step: its outputs (read, not
        in the batch) go to the observers at the time it reached, and the run ends there."""
        name, reached, t_ns = stepper.ended()
        t_end = _ended_ns(reached, t_ns, self.system.steps_ns[name])
        self._check_finite(name, t_end)
        self.timing.steps[name] += 1
        for obs in self.observers:
            obs.on_output(name, t_end, self.units[name].outputs)
        self.ended = (name, t_end / NS)

    def _raise_failure(self, stepper) -> None:
        from master.stepper import (
            RUN_EARLY_RETURN,
            RUN_EVENT_ITERATIONS,
            RUN_EVENT_OFF_GRID,
            RUN_FAILED_CALL,
        )

        if stepper.failure in (RUN_EVENT_ITERATIONS, RUN_EVENT_OFF_GRID):
            name, next_s, t_ns = stepper.ended()
            self.units[name].raise_event_failure(
                "iterations" if stepper.failure == RUN_EVENT_ITERATIONS else "grid",
                self.units[name].t,
                next_s,
            )
        if stepper.failure == RUN_EARLY_RETURN:
            name, reached, t_ns = stepper.ended()
            unit = self.units[name]
            unit.t = t_ns / NS
            unit.after_step(
                t_ns / NS, self.system.steps_ns[name] / NS, False, False, True, reached
            )  # raises, saying so
        if stepper.failure == RUN_FAILED_CALL:
            name, function, status, _ = stepper.failed_call()
            self.units[name].raise_status(function, status)
        name, _, t_end_ns = stepper.failed_output()
        self._check_finite(name, t_end_ns)  # raises: the output is still in the unit's buffer

    def _run_python(self, t_stop_ns: int, progress_every_ns: int | None) -> None:
        """The reference loop: one base step at a time, observers called per output."""
        sys = self.system
        base = sys.base_ns
        # per unit, in Gauss-Seidel order: everything the hot loop needs, looked up once
        plan = [
            (
                name,
                self.units[name],
                sys.steps_ns[name],
                sys.steps_ns[name] / NS,
                [(self.units[o], o) for o in self._refresh[name]],
            )
            for name in sys.order
        ]
        outputs_seen = [obs.on_output for obs in self.observers]
        # the floating-point outputs (Reals first), as views: checked finite after each step
        floats = {name: unit.outputs[: unit.n_float_out] for name, unit in self.units.items()}
        add_reduce, isfinite = np.add.reduce, math.isfinite  # (a large sum re-checks each)
        event_times = set(self._event_times())
        progress_every = progress_every_ns or max(base, t_stop_ns // 200)
        next_progress = 0
        per_unit, do_step_s, calls = self.timing.per_unit_s, self.timing.do_step_s, 0
        clock = time.perf_counter
        t_ns = self.t_ns
        try:
            while t_ns < t_stop_ns:
                self._begin_step(t_ns, event_times)
                stepped, finished = [], None
                due_later = {name for name, _, h_ns, _, _ in plan if not t_ns % h_ns}
                for name, unit, h_ns, h_s, refresh in plan:
                    if t_ns % h_ns:
                        continue
                    due_later.discard(name)
                    t0 = clock()
                    self._gather(name)
                    unit.set_inputs()
                    t1 = clock()
                    self._busy = name
                    ended = unit.do_step(t_ns / NS, h_s)
                    self._busy = None
                    do_step_s[name] += clock() - t1
                    unit.get_outputs()
                    for other, other_name in refresh:
                        if other_name in due_later:  # it gathers fresh inputs when it steps
                            continue
                        self._gather(other_name)
                        if other.refresh():  # an FMI 3.0 unit asked to end the simulation
                            finished = (other_name, other, int(round(other.t * NS)))
                            stepped = [s for s in stepped if s[0] != other_name]
                        calls += 2
                    per_unit[name] += clock() - t0
                    calls += 3
                    if ended is None:
                        stepped.append((name, unit, t_ns + h_ns))
                    else:  # delivered after the others of this base step
                        finished = (name, unit, _ended_ns(ended, t_ns, h_ns))
                t_ns += base
                if finished:
                    stepped.append(finished)
                for name, unit, t_end in stepped:
                    if not isfinite(add_reduce(floats[name])):  # any NaN or inf makes it so
                        self._check_finite(name, t_end)
                    self.timing.steps[name] += 1
                    for seen in outputs_seen:
                        seen(name, t_end, unit.outputs)
                if finished:
                    self.ended = (finished[0], finished[2] / NS)
                    self.t_ns = t_ns
                    break
                if t_ns >= next_progress:
                    next_progress += progress_every
                    for obs in self.observers:
                        obs.on_progress(t_ns)
                self.t_ns = t_ns
        finally:
            self.t_ns = t_ns
            self.timing.calls += calls

    @property
    def end_reason(self) -> str:
        """Why the run ended before its stop time without an error ("" when it did not)."""
        if self.ended is None:
            return ""
        unit, t = self.ended
        kind = (
            "terminateSimulation"
            if self.units[unit].fmi_version == 3
            else "fmi2Discard with fmi2Terminated"
        )
        return f"{unit} ended the simulation at t = {t:.9g} s ({kind})"

    def request_stop(self, cause: str) -> None:
        """Stop after the current step or batch (a signal handler calls it: Ctrl-C); a unit
        that waits on something outside (an external unit's client) stops waiting."""
        self.stop_cause = cause
        self.stop_requested = True
        for unit in self.units.values():
            cancel = getattr(unit, "cancel", None)
            if cancel is not None:
                cancel()

    def busy_unit(self) -> str | None:
        """The unit whose call (initialization) or step is running now, read from another
        thread; None between calls."""
        if self._stepper:
            return self._stepper.busy_unit()
        return self._busy

    def close(self, free: bool = True) -> None:
        """Terminate the units and free them (``free=False``: keep them instantiated, for
        :class:`master.pool.UnitPool`)."""
        for unit in self.units.values():
            try:
                unit.terminate()
            finally:
                if free:
                    unit.free()
