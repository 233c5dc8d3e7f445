"""Run a scenario: check it, instantiate the units, step them, record, summarise."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from master.external import ExternalNotes, ExternalUnit, ExternalUnitError
from master.fmu import FmiCallError, FmuUnit, status_name
from master.manipulator import Manipulator
from master.observer import Observer
from master.recorder import McapRecorder, RecordingBusyError
from master.scenario import MAX_TIME_S, NS, ScenarioError, load_scenario, to_ns
from support.yamlsource import Problem
from master.schedule import Simulation, SimulationError
from master.system import require_system, scenario_problems
from master.viewer import viewer_channels


@dataclass
class RunSummary:
    scenario: str
    output: Path
    simulated_s: float
    wall_loop_s: float
    wall_total_s: float
    per_unit_s: dict[str, float]
    steps: dict[str, int]
    fmi_calls: int
    do_step_s: dict[str, float] = field(default_factory=dict)  # the units' fmi2DoStep alone
    error: str | None = None
    max_abs: dict[str, dict[str, float]] = field(default_factory=dict)  # unit -> signal -> max
    log: list[str] = field(default_factory=list)  # the FMUs' log messages, one line each
    realtime: dict[str, float] | None = None  # pacing statistics (master.pacing) if paced
    external: dict[str, dict] = field(default_factory=dict)  # per external unit: misses, ...
    # Ctrl-C came too late to stop the run (in its last batch, or while the recording was
    # finished): the run is complete, and the press is the caller's to act on (a sweep stops)
    interrupt_pending: bool = False
    ended: str = ""  # a unit ended the simulation before the stop time: who, when (status ok)
    stopped_by: str | None = None  # --until-stopped: "by the user" (Ctrl-C) or "by SIGTERM"
    # after the loop, the wait for the recorder's writer thread to write the batches queued
    drain_s: float = 0.0

    @property
    def master_s(self) -> float:
        """The master's own share of the stepping loop: loop wall minus the units' doStep."""
        return self.wall_loop_s - sum(self.do_step_s.values())

    @property
    def wall_recorded_s(self) -> float:
        """The loop and the wait after it until every step was written: a recorded run's time."""
        return self.wall_loop_s + self.drain_s

    @property
    def real_time_factor(self) -> float:
        return self.simulated_s / self.wall_loop_s if self.wall_loop_s > 0 else float("inf")


class _Extremes(Observer):
    """Observer keeping max |value| of the outputs whose base names are ``signals``."""

    def __init__(self, signals: tuple[str, ...]):
        self.signals = tuple(signals)
        self.max: dict[str, np.ndarray] = {}
        self.names: dict[str, list[str]] = {}
        self._index: dict[str, np.ndarray] = {}

    def on_start(self, sim) -> None:
        for name, unit in sim.units.items():
            picked = [
                i for i, n in enumerate(unit.output_names) if n.split("[", 1)[0] in self.signals
            ]
            if picked:
                self._index[name] = np.array(picked, dtype=np.intp)
                self.max[name] = np.zeros(len(picked))
                self.names[name] = [unit.output_names[i] for i in picked]

    def reads(self, sim) -> dict[str, list[str]]:
        return self.names

    def on_output(self, unit, t_ns, outputs) -> None:
        index = self._index.get(unit)
        if index is not None:
            np.maximum(self.max[unit], np.abs(outputs[index]), out=self.max[unit])

    def on_batch(self, batch) -> None:
        for unit, index in self._index.items():
            rows = batch.rows_of(unit)
            if len(rows):
                largest = np.abs(batch.snapshots[:, batch.slices[unit].start + index][rows])
                np.maximum(self.max[unit], largest.max(axis=0), out=self.max[unit])

    def on_progress(self, t_ns) -> None:
        pass

    def on_finish(self, sim, error) -> None:
        pass


class _Progress(Observer):
    """rich progress bar over simulated time (only on a terminal, never under CI)."""

    def __init__(self, stop_ns: int, label: str):
        from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

        self.stop_ns = stop_ns
        self.bar = Progress(
            TextColumn(f"[bold]{label}"),
            BarColumn(),
            TextColumn("{task.fields[t]:.3f} s"),
            TimeRemainingColumn(),
            transient=True,
        )
        self.task = None

    def reads(self, sim) -> dict[str, list[str]]:
        return {}

    def on_start(self, sim) -> None:
        self.bar.start()
        self.task = self.bar.add_task("run", total=self.stop_ns, t=0.0)

    def on_output(self, unit, t_ns, outputs) -> None:
        pass

    def on_progress(self, t_ns) -> None:
        self.bar.update(self.task, completed=t_ns, t=t_ns / NS)

    def on_finish(self, sim, error) -> None:
        self.bar.stop()


def log_line(unit: str, record) -> str:
    """One FMU log message as the run prints it."""
    category = f" [{record.category}]" if record.category else ""
    return (
        f"t = {record.t:.9g} s {unit} {status_name(record.status, record.fmi)}"
        f"{category}: {record.message}"
    )


def show_progress() -> bool:
    return sys.stderr.isatty() and not os.environ.get("CI")


# The signals that stop a run as Ctrl-C does: SIGINT (Ctrl-C) and SIGTERM (kill, timeout, a
# service manager or container stopping it): a finished recording with status failed.
INTERRUPT_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_last_signal = [signal.SIGINT]


def interrupt_cause() -> str:
    """How the last interrupt came, for a run's reason: "by the user" (Ctrl-C) or "by
    SIGTERM"."""
    return "by SIGTERM" if _last_signal[0] == signal.SIGTERM else "by the user"


def _noted(handler):
    def on_signal(signum, frame):
        _last_signal[0] = signum
        return handler()

    return on_signal


@contextlib.contextmanager
def on_interrupt(handler):
    """Inside the block Ctrl-C (SIGINT) and SIGTERM call ``handler()`` instead of raising
    KeyboardInterrupt or ending the process (main thread only; elsewhere signals do not
    arrive); :func:`interrupt_cause` says which came."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _noted(handler)) for s in INTERRUPT_SIGNALS}
    try:
        yield
    finally:
        for number, old in previous.items():
            signal.signal(number, old)


def _raise_interrupt():
    raise KeyboardInterrupt


@contextlib.contextmanager
def terminate_as_interrupt():
    """Inside the block SIGTERM raises KeyboardInterrupt, as Ctrl-C does (main thread only): a
    command that takes Ctrl-C - a run, a sweep, an archive's temporary folders - ends the same
    way when it is terminated. (:func:`on_interrupt` blocks inside take both themselves.)"""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _noted(_raise_interrupt))
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


# After Ctrl-C, how long a unit's step may go on before the run abandons it: the interrupt is
# honoured within about this (plus closing the recording) even inside one long doStep.
ABANDON_AFTER_S = 0.3


class _Gate:
    """Lets the stepping thread's observer calls through until the run is abandoned; then
    none, so that the recording can be closed while a unit still holds that thread."""

    def __init__(self):
        self.lock = threading.Lock()
        self.closed = False

    def call(self, method, *args):
        """``method(*args)``, or None once the gate is closed."""
        with self.lock:
            if not self.closed:
                return method(*args)
        return None

    def close(self) -> None:
        with self.lock:  # waits for an observer call in progress
            self.closed = True


class _GatedObserver(Observer):
    """An observer whose calls pass the gate."""

    def __init__(self, observer: Observer, gate: _Gate):
        self._observer, self._gate = observer, gate
        self.works_behind = observer.works_behind

    def reads(self, sim):
        return self._gate.call(self._observer.reads, sim)

    def on_start(self, sim):
        self._gate.call(self._observer.on_start, sim)

    def on_loop_start(self, sim):
        self._gate.call(self._observer.on_loop_start, sim)

    def on_output(self, unit, t_ns, outputs):  # per step and unit: the gate's call inlined
        gate = self._gate
        with gate.lock:
            if not gate.closed:
                self._observer.on_output(unit, t_ns, outputs)

    def on_batch(self, batch):
        self._gate.call(self._observer.on_batch, batch)

    def on_progress(self, t_ns):
        self._gate.call(self._observer.on_progress, t_ns)

    def on_change(self, t_ns, unit, var, value):
        self._gate.call(self._observer.on_change, t_ns, unit, var, value)

    def on_finish(self, sim, error):
        self._gate.call(self._observer.on_finish, sim, error)


class _GatedManipulator(Manipulator):
    """A manipulator whose calls pass the gate (no changes once it is closed)."""

    def __init__(self, manipulator: Manipulator, gate: _Gate):
        self._manipulator, self._gate = manipulator, gate

    def change_times(self):
        return self._gate.call(self._manipulator.change_times)

    def changes(self, t_ns):
        return self._gate.call(self._manipulator.changes, t_ns)


def _initialize_and_run(
    sim: Simulation, stop_time: float, stop_ns: int, progress_every_ns: int | None = None
) -> None:
    try:
        sim.initialize(stop_time)
    except (FmiCallError, ExternalUnitError) as exc:
        raise SimulationError(f"initialization failed: {exc}", exc.unit, 0.0) from exc
    sim.run(stop_ns, progress_every_ns)


def _step_guarded(
    sim: Simulation,
    gate: _Gate,
    stop_time: float,
    stop_ns: int,
    progress_every_ns: int | None = None,
) -> bool:
    """Initialize and run in a stepping thread while this one waits for it and takes Ctrl-C:
    the run stops after the current step or batch, or, if a unit's step does not return within
    ABANDON_AFTER_S, the run is abandoned (its observers see no more; SimulationError with
    ``abandoned`` set: the units cannot be freed while that thread is inside one). True when
    Ctrl-C was pressed but the run completed all the same (it was in its last batch)."""
    if threading.current_thread() is not threading.main_thread():  # no signals here
        _initialize_and_run(sim, stop_time, stop_ns, progress_every_ns)
        return False
    outcome: list[BaseException] = []

    def work() -> None:
        try:
            _initialize_and_run(sim, stop_time, stop_ns, progress_every_ns)
        except BaseException as exc:  # noqa: BLE001 - handed to the waiting thread
            outcome.append(exc)

    pressed: list[float] = []

    def interrupt() -> None:
        sim.request_stop(interrupt_cause())
        pressed.append(time.monotonic())

    worker = threading.Thread(target=work, name="cosim-stepping", daemon=True)
    with on_interrupt(interrupt):
        worker.start()
        while worker.is_alive():
            worker.join(0.02)
            if pressed and worker.is_alive() and time.monotonic() - pressed[0] > ABANDON_AFTER_S:
                _abandon(sim, gate)
    if outcome:
        raise outcome[0]
    return bool(pressed)


def _abandon(sim: Simulation, gate: _Gate) -> None:
    gate.close()
    busy = sim.busy_unit()
    what = f"unit {busy} did not return from its call" if busy else "the run did not stop"
    error = SimulationError(
        f"interrupted {sim.stop_cause} at t = {sim.t_ns / NS:.9g} s; {what} within "
        f"{ABANDON_AFTER_S} s and was abandoned (the recording holds the steps completed "
        "before)",
        busy,
        sim.t_ns / NS,
        interrupted=True,
    )
    error.abandoned = True
    raise error


def _unexpected(exc: Exception) -> SimulationError:
    """An error of the master's own code during a run, as a failure with where it happened
    (the recording still closes, with status failed and this reason)."""
    if isinstance(exc, OSError) and exc.strerror:
        return SimulationError(f"writing failed: {exc.strerror}")
    frame = traceback.extract_tb(exc.__traceback__)[-1]
    return SimulationError(
        f"internal error {type(exc).__name__}: {exc} (at "
        f"{Path(frame.filename).name}:{frame.lineno})"
    )


def output_problems(output: Path) -> list[str]:
    """Why a recording cannot be written to ``output`` (checked before the run starts)."""
    if output.is_dir():
        return ["is a folder; expected the name of an .mcap file"]
    folder = output.parent
    if folder.exists() and not folder.is_dir():
        return [f"its folder {folder} is a file"]
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return [f"cannot create its folder {folder}: {exc.strerror}"]
    if not os.access(folder, os.W_OK | os.X_OK):
        return [f"its folder {folder} is not writable"]
    return []


def _external(system) -> list[str]:
    """The external units of a system (docs/external.md)."""
    return [name for name, unit in system.scenario.model.units.items() if unit.is_external]


def _run_hooks(system, speed, live, events_from):
    """Observers and manipulators before the recorder (the live server, pacing, replayed
    changes) and the pacer; a recording whose /events cannot be replayed is a ScenarioError."""
    from master.pacing import Pacer
    from master.steering import EventsFileError, replay_from

    hooks, pacer = [live] if live is not None else [], None  # listens before the pacing starts
    if speed is not None:  # checked at every step of the slowest unit
        external = _external(system)  # its client gets each step on the wall clock
        window = min(system.steps_ns[n] for n in external) if external else None
        pacer = Pacer(speed, max(system.steps_ns.values()), window_ns=window)
        hooks.append(pacer)
    if events_from is not None:
        try:
            hooks.append(replay_from(events_from, system))
        except EventsFileError as exc:
            raise ScenarioError(
                [Problem("--events-from", None, str(events_from), str(exc).split(": ", 1)[1])]
            ) from None
    return hooks, pacer


def _finish(sim, recorder, observers, units, error, pool=None):
    """Close the recording (with the run's status) and free the units (not those of an
    abandoned run: its stepping thread is still inside one), or give them back to ``pool``
    after a run without error. A recording that cannot be written (a full disk) is removed,
    not left unreadable: SimulationError. Returns the run's error: ``error``, or the one
    writing its last batches raised (the recorder's writer thread)."""
    if sim is None:
        recorder.discard()
        for unit in units.values():
            unit.free()
        return error
    try:
        if not recorder.started:  # failed before the first record: still write a file
            recorder.on_start(sim)
        try:  # the batches still queued, before any observer ends (the live server sends them)
            recorder.drain()
        except OSError:
            raise
        except Exception as exc:  # noqa: BLE001 - as if raised in the stepping thread
            error = error or _unexpected(exc)
        for obs in observers:
            obs.on_finish(sim, error)
    except OSError as exc:
        recorder.discard()
        raise SimulationError(
            f"the recording {recorder.path} could not be written "
            f"({exc.strerror or exc}); it was not kept"
            + (f"; the run had failed before: {error}" if error else ""),
            None,
            sim.t_ns / NS,
        ) from None
    finally:
        if not getattr(error, "abandoned", False):
            keep = pool is not None and error is None
            sim.close(free=not keep)
            for unit in units.values() if keep else ():
                if isinstance(unit, ExternalUnit):
                    unit.free()  # its client's session ended: nothing to keep
                else:
                    pool.give(unit)
    return error


def run_scenario(
    path: str | Path,
    output: str | Path | None = None,
    overrides=(),
    stop_time: float | None = None,
    fmu_search: list[Path] = (),
    progress: bool | None = None,
    extra_channels=None,
    engine: str = "auto",
    summary_signals: tuple[str, ...] = (),
    check=None,
    speed: float | None = None,
    live=None,
    events_from: str | Path | None = None,
    log_epoch_ns: int = 0,
    pool=None,
    until_stopped: bool = False,
) -> RunSummary:
    """Run a scenario file; raises ScenarioError (bad scenario) or SimulationError (the run
    failed: the MCAP is still written, with the reason in its metadata). ``engine``: the
    stepping loop (:class:`master.schedule.Simulation`), ``native`` C or ``python``;
    ``summary_signals``: output base names whose max |value| the summary keeps (max_abs);
    ``check(scenario)``: more problems of the scenario, reported with the master's.
    ``speed``: pace the run to that many times real time (:mod:`master.pacing`); ``live``: a
    started :class:`master.live.LiveServer` that streams the recording; ``events_from``: a
    recording whose ``/events`` are applied again (:mod:`master.steering`); ``log_epoch_ns``:
    log times start there instead of 0; ``pool``: a :class:`master.pool.UnitPool` the units
    are taken from and given back to; ``until_stopped``: run on past the stop time (to
    MAX_TIME_S) until Ctrl-C or SIGTERM, which then end the run normally (status ok, the
    summary's ``stopped_by`` says who)."""
    wall_start = time.perf_counter()
    overrides = list(overrides) + ([f"stop_time={stop_time!r}"] if stop_time is not None else [])
    try:
        scenario = load_scenario(path, overrides)
    except ScenarioError as exc:
        raise ScenarioError(scenario_problems(exc, list(fmu_search))) from None
    output = Path(output) if output else Path("runs") / f"{scenario.model.name}.mcap"
    problems = [Problem("-o", None, str(output), p) for p in output_problems(output)]
    problems += check(scenario) if check is not None else []
    system = require_system(scenario, list(fmu_search), problems)
    decimation = {name: u.decimation for name, u in scenario.model.units.items()}
    if extra_channels is None:  # /tf, /robot_description, /joint_states (scenario `viewer:`)
        extra_channels = viewer_channels(system)
    hooks, pacer = _run_hooks(system, speed, live, events_from)
    try:
        recorder = McapRecorder(
            output,
            decimation,
            extra_channels,
            mirror=live.mirror if live is not None else None,
            log_epoch_ns=log_epoch_ns,
        )
    except RecordingBusyError as exc:
        raise ScenarioError(
            [Problem("-o", None, str(output), str(exc).split(": ", 1)[1])]
        ) from None
    extremes = _Extremes(summary_signals)
    manipulators = [hook for hook in hooks if isinstance(hook, Manipulator)]
    observers = [*(hook for hook in hooks if isinstance(hook, Observer)), recorder, extremes]
    stop_ns = to_ns(MAX_TIME_S if until_stopped else scenario.model.stop_time)
    if (progress if progress is not None else show_progress()) and not until_stopped:
        observers.append(_Progress(stop_ns, scenario.model.name))
    units = {}
    error: BaseException | None = None
    sim = None
    gate = _Gate()
    late: list[bool] = []  # Ctrl-C after the run had done its steps
    try:
        for name in scenario.model.units:
            desc = system.descriptions[name]
            if scenario.model.units[name].is_external:
                units[name] = ExternalUnit(desc, name, speed)
            else:
                units[name] = pool.take(desc, name) if pool is not None else FmuUnit(desc, name)
        external = {name: units[name] for name in _external(system)}
        if external:  # their statistics go into the recording's metadata
            observers.insert(observers.index(recorder), ExternalNotes(external))
        sim = Simulation(
            system,
            units,
            [_GatedObserver(obs, gate) for obs in observers],
            engine,
            [_GatedManipulator(m, gate) for m in manipulators],
        )
        if _step_guarded(
            sim,
            gate,
            None if until_stopped else scenario.model.stop_time,
            stop_ns,
            pacer.window_ns if pacer is not None else None,
        ):
            late.append(True)
    except SimulationError as exc:
        error = exc
    except KeyboardInterrupt:
        error = SimulationError(
            f"interrupted {interrupt_cause()} during initialization", interrupted=True
        )
    except Exception as exc:  # noqa: BLE001 - a bug must not leave the recording unfinished
        error = _unexpected(exc)
    finally:
        stopped_by = None
        if (
            until_stopped
            and getattr(error, "interrupted", False)
            and not getattr(error, "abandoned", False)
        ):  # the way such a run ends
            stopped_by, error = interrupt_cause(), None
            if sim is not None:
                sim.notes["stopped"] = {"by": stopped_by, "t_s": repr(sim.t_ns / NS)}
        # Ctrl-C now would leave only a .part: finish first, and say it came
        with on_interrupt(lambda: late.append(True)):
            error = _finish(sim, recorder, observers, units, error, pool)
    timing = sim.timing if sim is not None else None
    summary = RunSummary(
        scenario=scenario.model.name,
        output=output,
        simulated_s=(sim.t_ns / NS) if sim else 0.0,
        wall_loop_s=timing.wall_loop_s if timing else 0.0,
        wall_total_s=time.perf_counter() - wall_start,
        per_unit_s=dict(timing.per_unit_s) if timing else {},
        steps=dict(timing.steps) if timing else {},
        fmi_calls=timing.calls if timing else 0,
        do_step_s=dict(timing.do_step_s) if timing else {},
        error=str(error) if error else None,
        max_abs={
            u: dict(zip(extremes.names.get(u, []), map(float, m))) for u, m in extremes.max.items()
        },
        log=[log_line(unit, record) for unit, record in recorder.logged],
        realtime=pacer.statistics() if pacer is not None else None,
        external={
            name: unit.statistics()
            for name, unit in units.items()
            if isinstance(unit, ExternalUnit)
        },
        interrupt_pending=bool(late) and error is None,
        stopped_by=stopped_by,
        drain_s=recorder.drain_s,
        ended=sim.end_reason if sim is not None and error is None else "",
    )
    if error is not None:
        error.summary = summary
        raise error
    return summary
