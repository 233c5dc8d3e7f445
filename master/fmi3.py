"""One FMI 3.0 Co-Simulation unit: fmpy's FMI 3 bindings load and instantiate it
(``fmpy.fmi3.FMU3Slave``), the master calls its C functions through ctypes with value arrays
allocated once (as master/fmi2.py does for FMI 2.0).

What differs from FMI 2.0, and how the master takes it:

- Arrays: one value reference moves all elements (``fmi3GetFloat64(vr, 1, values, n)``);
  the master's buffers hold the elements (master/fmu.py), a parameter or event that sets one
  element sets the whole array with the others at the values the master last set (their
  start values at first).
- Types: one get/set pair per type (master/fmi_types.py); Int64 and UInt64 are moved as their
  bits, Strings and Binary values as Python objects.
- Structural parameters are set in Configuration Mode, before the others.
- fmi3Get after fmi3Set without fmi3DoStep between is not allowed in Step Mode: a unit with
  direct feedthrough that the master reads again after a source stepped (a refresh) is
  instantiated with event mode, and refreshed in Event Mode; an FMU without Event Mode is
  not refreshed.
- ``earlyReturnAllowed`` is false (the master's communication points are a fixed grid): an
  FMU that returns early all the same fails the run saying so.
- ``terminateSimulation`` from fmi3DoStep (or fmi3UpdateDiscreteStates) ends the run cleanly.
- Clocks: an FMU with time-based periodic input clocks is instantiated with event mode; at
  each communication point where a clock ticks (on the unit's grid, checked), the master
  enters Event Mode, activates the clock, sets its clocked inputs, updates the discrete states
  and reads the outputs (clocked outputs only when their clock ticks: they hold between).
  Other clocks are refused by ``cosim validate`` (master/fmi3_variables.py).
"""

from __future__ import annotations

import ctypes as C

import numpy as np
from fmpy.fmi3 import FMU3Slave

from master.fmi_types import FMI3_TYPES
from master.fmu_base import FMI3_STATUS_NAMES, FmiCallError, InstanceEnd, LogRecord, start_value

NS = 1_000_000_000
MAX_EVENT_ITERATIONS = 1000  # fmi3UpdateDiscreteStates calls in one Event Mode
# every function fmpy's FMU3Slave binds when it loads an FMU (an FMI 3.0 binary exports them)
FMI3_FUNCTIONS = tuple(sorted(n for n in dir(FMU3Slave) if n.startswith("fmi3")))

_I, _VR, _N, _B, _F = C.c_void_p, C.POINTER(C.c_uint), C.c_size_t, C.c_bool, C.c_double
_P = C.POINTER
CTYPES = {
    "Float64": C.c_double,
    "Float32": C.c_float,
    "Int8": C.c_int8,
    "UInt8": C.c_uint8,
    "Int16": C.c_int16,
    "UInt16": C.c_uint16,
    "Int32": C.c_int32,
    "UInt32": C.c_uint32,
    "Int64": C.c_int64,
    "UInt64": C.c_uint64,
    "Boolean": C.c_bool,
}
SIGNATURES = {
    "fmi3EnterInitializationMode": (C.c_int, _I, _B, _F, _F, _B, _F),
    **{
        f"fmi3{name}": (C.c_int, _I)
        for name in (
            "ExitInitializationMode",
            "EnterEventMode",
            "EnterStepMode",
            "EnterConfigurationMode",
            "ExitConfigurationMode",
            "Terminate",
            "Reset",
        )
    },
    "fmi3FreeInstance": (None, _I),
    "fmi3DoStep": (C.c_int, _I, _F, _F, _B, _P(_B), _P(_B), _P(_B), _P(_F)),
    "fmi3UpdateDiscreteStates": (C.c_int, _I, *[_P(_B)] * 5, _P(_F)),
    "fmi3SetClock": (C.c_int, _I, _VR, _N, _P(_B)),
    "fmi3GetIntervalDecimal": (C.c_int, _I, _VR, _N, _P(_F), _P(C.c_int)),
    "fmi3GetShiftDecimal": (C.c_int, _I, _VR, _N, _P(_F)),
    "fmi3SetDebugLogging": (C.c_int, _I, _B, _N, _P(C.c_char_p)),
    "fmi3GetString": (C.c_int, _I, _VR, _N, _P(C.c_char_p), _N),
    "fmi3SetString": (C.c_int, _I, _VR, _N, _P(C.c_char_p), _N),
    "fmi3GetBinary": (C.c_int, _I, _VR, _N, _P(_N), _P(C.c_void_p), _N),
    "fmi3SetBinary": (C.c_int, _I, _VR, _N, _P(_N), _P(C.c_void_p), _N),
    **{
        f"fmi3{way}{api}": (C.c_int, _I, _VR, _N, _P(ctype), _N)
        for api, ctype in CTYPES.items()
        for way in ("Get", "Set")
    },
}


def fmi3_functions(library) -> dict:
    """The FMI 3.0 functions of :data:`SIGNATURES` of a loaded binary, as ctypes functions by
    name (they release the GIL while they run)."""
    return {
        name: C.CFUNCTYPE(*signature)((name, library)) for name, signature in SIGNATURES.items()
    }


class _Group:
    """The values of one FMI type among some of a unit's variables: one fmi3Get/Set call moves
    them (value references ``vr``, ``n`` values into the C array ``values``), which sit at
    ``positions`` of the unit's double buffer."""

    def __init__(self, api: str, bits: bool, vrs: list[int], positions: list[int]):
        self.api, self.bits = api, bits
        self.vr = (C.c_uint * len(vrs))(*vrs)
        self.nvr, self.n = len(vrs), len(positions)
        self.values = (CTYPES[api] * max(self.n, 1))()
        self.view = np.ctypeslib.as_array(self.values)[: self.n]
        self.positions = np.array(positions, dtype=np.intp)
        self.contiguous = self.n > 0 and positions == list(
            range(positions[0], positions[0] + self.n)
        )

    def to_buffer(self, buffer: np.ndarray) -> None:
        if self.bits:
            buffer.view(self.view.dtype)[self.positions] = self.view
        else:
            buffer[self.positions] = self.view

    def from_buffer(self, buffer: np.ndarray) -> None:
        if self.bits:
            self.view[:] = buffer.view(self.view.dtype)[self.positions]
        elif self.api == "Boolean":
            self.view[:] = buffer[self.positions] != 0
        else:
            self.view[:] = buffer[self.positions]


def _groups(variables: list, names: list[str], positions: list[int]) -> list[_Group]:
    """One :class:`_Group` per FMI type of the named scalars (at those buffer positions), in
    buffer order; an array's elements share their value reference."""
    by_kind: dict[tuple[str, bool], tuple[list[int], list[int]]] = {}
    for name, position in zip(names, positions):
        var = variables[name]
        info = FMI3_TYPES[var.type]
        vrs, places = by_kind.setdefault((info.api, info.bits), ([], []))
        if var.index == 0:
            vrs.append(var.vr)
        places.append(position)
    return [
        _Group(api, bits, vrs, places) for (api, bits), (vrs, places) in by_kind.items() if places
    ]


class _Objects:
    """A unit's String and Binary variables (the named ones, by type), moved as Python str and
    bytes through ``values`` (a list the caller shares)."""

    def __init__(self, variables, names: list[str]):
        self.calls = []  # (type, value references, positions in ``values``)
        for type_ in ("String", "Binary"):
            index = [k for k, n in enumerate(names) if variables[n].type == type_]
            vrs = [variables[names[k]].vr for k in index if variables[names[k]].index == 0]
            if index:
                self.calls.append((type_, (C.c_uint * len(vrs))(*vrs), len(vrs), index))

    def get(self, unit: "Fmi3Unit", values: list) -> None:
        for type_, vr, nvr, index in self.calls:
            n = len(index)
            if type_ == "String":
                out = (C.c_char_p * n)()
                unit._call("fmi3GetString", vr, nvr, out, n)
                got = [(v or b"").decode("utf-8", "replace") for v in out]
            else:
                sizes, pointers = (C.c_size_t * n)(), (C.c_void_p * n)()
                unit._call("fmi3GetBinary", vr, nvr, sizes, pointers, n)
                got = [C.string_at(p, s) if p else b"" for p, s in zip(pointers, sizes)]
            for k, value in zip(index, got):
                values[k] = value

    def set(self, unit: "Fmi3Unit", values: list) -> None:
        for type_, vr, nvr, index in self.calls:
            n = len(index)
            if type_ == "String":
                unit._call(
                    "fmi3SetString",
                    vr,
                    nvr,
                    (C.c_char_p * n)(*[str(values[k]).encode() for k in index]),
                    n,
                )
            else:
                data = [bytes(values[k]) for k in index]
                buffers = [C.create_string_buffer(d, max(len(d), 1)) for d in data]
                unit._call(
                    "fmi3SetBinary",
                    vr,
                    nvr,
                    (C.c_size_t * n)(*map(len, data)),
                    (C.c_void_p * n)(*[C.addressof(b) for b in buffers]),
                    n,
                )


class Fmi3Unit(InstanceEnd):
    """An instance of an FMI 3.0 Co-Simulation FMU (the interface of
    :class:`master.fmi2.Fmi2Unit`)."""

    fmi_version = 3
    API = "fmi3"

    def __init__(self, description, instance: str, log_capacity: int = 50):
        self._open(description, instance, log_capacity, FMU3Slave)
        self.step_ns = 0  # the unit's communication step (master.schedule sets it)
        self.event_mode = bool(description.clocks)  # eventModeUsed
        self._raw = fmi3_functions(self._fmu.dll)
        self._component = None
        self._flags = [C.c_bool() for _ in range(5)]
        self._last = C.c_double()
        self._start, self._stop = 0.0, None
        self._values: dict[str, list] = {}  # FMI variable -> the values the master set
        self.ticks: dict[int, tuple[int, int]] = {}  # clock vr -> (shift, interval) in ns
        self.next_event_s: float | None = None

    # ---- logging --------------------------------------------------------------------------

    def _on_log(self, env, status, category, message):
        text = message.decode("utf-8", "replace") if message else ""
        kind = category.decode("utf-8", "replace") if category else ""
        self.messages.append(f"[{FMI3_STATUS_NAMES.get(status, status)}] {text}")
        self.log.append(LogRecord(self.time_source(), int(status), kind, text, fmi=3))

    def status_name(self, status: int) -> str:
        return FMI3_STATUS_NAMES.get(status, str(status))

    def _check(self, function: str, status: int) -> None:
        if status > 1:
            raise FmiCallError(self.instance, function, status, self.t, list(self.messages))

    def _call(self, function: str, *args) -> None:
        self._check(function, self._raw[function](self._component, *args))

    def raise_status(self, function: str, status: int) -> None:
        self._check(function, status)

    # ---- lifecycle ------------------------------------------------------------------------

    def instantiate(self, logging_on: bool = False, categories: list[str] = ()) -> None:
        """fmi3InstantiateCoSimulation (event mode when the FMU has input clocks, no early
        return); ``categories``: log categories to switch on (fmi3SetDebugLogging)."""
        self._instantiate(
            "fmi3InstantiateCoSimulation",
            loggingOn=logging_on or bool(categories),
            eventModeUsed=self.event_mode,
            earlyReturnAllowed=False,
            logMessage=self._on_log,
        )
        if categories:
            names = (C.c_char_p * len(categories))(*[c.encode() for c in categories])
            self._call("fmi3SetDebugLogging", True, len(categories), names)

    def reset(self) -> None:
        """fmi3Reset: the instance as fmi3InstantiateCoSimulation left it."""
        self.messages.clear()
        self._call("fmi3Reset")
        self.t, self._values, self.next_event_s = 0.0, {}, None

    def setup_experiment(self, t_start: float, t_stop: float | None) -> None:
        """FMI 3.0 gives start and stop with fmi3EnterInitializationMode: kept until then."""
        self.t, self._start, self._stop = t_start, t_start, t_stop

    def enter_initialization_mode(self) -> None:
        self._call(
            "fmi3EnterInitializationMode",
            False,
            0.0,
            self._start,
            self._stop is not None,
            self._stop if self._stop is not None else 0.0,
        )

    def exit_initialization_mode(self) -> bool:
        """fmi3ExitInitializationMode; with event mode, the clocks' schedule and the Event
        Mode the FMU is then in (the clocks that tick at the start activated). True when the
        FMU asks to end the simulation there."""
        if self.event_mode:
            self._schedule_clocks()
        self._call("fmi3ExitInitializationMode")
        return self._event(self.t, entered=True) if self.event_mode else False

    # terminate() and free(): master.fmu_base.InstanceEnd

    # ---- parameters and single values -----------------------------------------------------

    def _array_values(self, fmi_name: str) -> list:
        """The values the master last set of the FMI variable (its start values at first)."""
        if fmi_name not in self._values:
            names = self.desc.arrays[fmi_name]
            self._values[fmi_name] = [start_value(self.desc.variables[n]) for n in names]
        return self._values[fmi_name]

    def _set_variable(self, fmi_name: str, values: list) -> None:
        names = self.desc.arrays[fmi_name]
        var = self.desc.variables[names[0]]
        missing = [n for n, v in zip(names, values) if v is None]
        if missing:
            raise ValueError(
                f"{self.instance}.{missing[0]}: no value (the FMU gives no start "
                f"value for it); give every element of {fmi_name}"
            )
        vr, n = (C.c_uint * 1)(var.vr), len(values)
        if var.type in ("String", "Binary"):
            holder = _Objects(self.desc.variables, names)
            holder.set(self, list(values))
        else:
            info = FMI3_TYPES[var.type]
            buffer = np.array([_buffer_value(info, v) for v in values], dtype=np.float64)
            group = _Group(info.api, info.bits, [var.vr], list(range(n)))
            group.from_buffer(buffer)
            self._call(f"fmi3Set{info.api}", vr, 1, group.values, n)
        self._values[fmi_name] = list(values)

    def set_parameters(self, values: dict) -> None:
        """Every parameter value (scalar name -> value) before Initialization Mode: the
        structural ones in Configuration Mode, then each array whole."""
        variables = self.desc.variables
        structural = {
            n: v for n, v in values.items() if variables[n].causality == "structuralParameter"
        }
        if structural:
            self._call("fmi3EnterConfigurationMode")
            self._set_values(structural)
            self._call("fmi3ExitConfigurationMode")
        self._set_values({n: v for n, v in values.items() if n not in structural})

    def _set_values(self, values: dict) -> None:
        grouped: dict[str, list] = {}
        for name, value in values.items():
            var = self.desc.variables[name]
            if var.fmi_name not in grouped:
                grouped[var.fmi_name] = list(self._array_values(var.fmi_name))
            grouped[var.fmi_name][var.index] = _enumeration_value(var, value)
        for fmi_name, group in grouped.items():
            self._set_variable(fmi_name, group)

    def set_value(self, name: str, value) -> None:
        """Set one scalar (a tunable parameter, an event; not the hot path): its whole FMI
        variable; an Enumeration also by an item's name."""
        self._set_values({name: value})

    def get_value(self, name: str):
        var = self.desc.variables[name]
        names = self.desc.arrays[var.fmi_name]
        if var.type in ("String", "Binary"):
            values = [None] * len(names)
            _Objects(self.desc.variables, names).get(self, values)
            return values[var.index]
        info = FMI3_TYPES[var.type]
        group = _Group(info.api, info.bits, [var.vr], list(range(len(names))))
        self._call(f"fmi3Get{info.api}", group.vr, 1, group.values, group.n)
        buffer = np.zeros(group.n)
        group.to_buffer(buffer)
        from master.fmi_types import from_buffer

        return from_buffer(info, buffer[var.index])

    # ---- batched I/O ----------------------------------------------------------------------

    def _prepare_io(self, outputs, inputs, string_outputs, string_inputs) -> None:
        """FMI 3.0's part of :meth:`prepare_io`: the groups of value references each call
        moves, Binary values as bytes, the clocked variables (moved in Event Mode)."""
        variables = self.desc.variables
        floats = ("Float64",)
        self.n_real_out = sum(variables[n].type in floats for n in outputs)
        self.n_real_in = sum(variables[n].type in floats for n in inputs)
        self.n_float_out = sum(variables[n].type in ("Float64", "Float32") for n in outputs)
        for values, names in (
            (self.string_outputs, string_outputs),
            (self.string_inputs, string_inputs),
        ):
            for k, name in enumerate(names):
                values[k] = b"" if variables[name].type == "Binary" else ""
        clocked = lambda names: [n for n in names if variables[n].clocks]  # noqa: E731
        self._clocked_out, self._clocked_in = set(clocked(outputs)), set(clocked(inputs))
        self._in_groups = self._io(inputs, lambda n: not variables[n].clocks)
        self._out_groups = self._io(outputs, lambda n: not variables[n].clocks)
        self._objects_out = _Objects(
            variables, [n for n in string_outputs if not variables[n].clocks]
        )
        self._objects_in = _Objects(
            variables, [n for n in string_inputs if not variables[n].clocks]
        )
        self._do_step = self._raw["fmi3DoStep"]
        self.read_outputs(None)

    def _io(self, names: list[str], keep) -> list[_Group]:
        kept = [(n, k) for k, n in enumerate(names) if keep(n)]
        return _groups(self.desc.variables, [n for n, _ in kept], [k for _, k in kept])

    @property
    def native_ok(self) -> bool:
        """Whether the compiled loop can step it: no Strings or Binary values, no clocks (it
        does the Event Modes of refreshes and of the FMU's own events)."""
        return not self.has_strings and not self.desc.clocks

    def read_outputs(self, real_positions) -> None:
        """Which Float64 outputs get_outputs fetches: those whose arrays hold one of these
        positions of ``self.outputs`` (an FMI 3.0 array moves whole), or all for None."""
        groups = list(self._out_groups)
        floats = next((g for g in groups if g.api == "Float64"), None)
        if real_positions is not None and floats is not None:
            wanted = {int(k) for k in real_positions}
            names = [self.output_names[k] for k in floats.positions]
            keep_vr = {
                self.desc.variables[n].vr for n, k in zip(names, floats.positions) if k in wanted
            }
            kept = [
                (n, int(k))
                for n, k in zip(names, floats.positions)
                if self.desc.variables[n].vr in keep_vr
            ]
            groups.remove(floats)
            reduced = _groups(self.desc.variables, [n for n, _ in kept], [k for _, k in kept])
            groups = reduced + groups
        self._read_groups = groups

    def get_outputs(self) -> np.ndarray:
        """Fetch the outputs (those :meth:`read_outputs` chose; clocked ones only in Event
        Mode) into ``self.outputs`` and ``self.string_outputs``."""
        for group in self._read_groups:
            status = self._raw[f"fmi3Get{group.api}"](
                self._component, group.vr, group.nvr, group.values, group.n
            )
            if status > 1:
                self._check(f"fmi3Get{group.api}", status)
            group.to_buffer(self.outputs)
        if self._objects_out.calls:
            self._objects_out.get(self, self.string_outputs)
        return self.outputs

    def set_inputs(self) -> None:
        """Send ``self.inputs`` and ``self.string_inputs`` (the non-clocked ones)."""
        for group in self._in_groups:
            group.from_buffer(self.inputs)
            status = self._raw[f"fmi3Set{group.api}"](
                self._component, group.vr, group.nvr, group.values, group.n
            )
            if status > 1:
                self._check(f"fmi3Set{group.api}", status)
        if self._objects_in.calls:
            self._objects_in.set(self, self.string_inputs)

    # ---- stepping -------------------------------------------------------------------------

    def do_step(self, t: float, h: float) -> float | None:
        """fmi3DoStep from t over h, and the Event Mode that follows when a clock ticks at its
        end or the FMU asks for one. None; or, when the FMU ends the simulation
        (terminateSimulation), the time it reached."""
        self.t = t
        event, terminate, early = self._flags[:3]
        status = self._do_step(
            self._component,
            t,
            h,
            True,
            C.byref(event),
            C.byref(terminate),
            C.byref(early),
            C.byref(self._last),
        )
        if status > 1:
            self._check("fmi3DoStep", status)
        return self.after_step(t, h, event.value, terminate.value, early.value, self._last.value)

    def after_step(
        self, t: float, h: float, event: bool, terminate: bool, early: bool, last: float
    ) -> float | None:
        """What the flags of a fmi3DoStep from t over h call for (the native loop hands them
        over too)."""
        end = t + h
        if early:
            raise FmiCallError(
                self.instance,
                "fmi3DoStep",
                0,
                t,
                list(self.messages),
                detail=f"returned early (earlyReturn, at t = {last:.9g} s), "
                "which this master does not allow "
                "(earlyReturnAllowed = false)",
            )
        if terminate:
            self.t = min(max(last, t), end)
            return self.t
        self.t = end
        if self.event_mode:
            ticking = self._ticking(end)
            due = self.next_event_s is not None and self.next_event_s <= end + 1e-9 * h
            if event or ticking or due:
                if self._event(end):
                    return end
        return None

    # ---- clocks and Event Mode ------------------------------------------------------------

    def _schedule_clocks(self) -> None:
        """Each input clock's first tick and interval in ns (from the modelDescription, or
        fmi3GetIntervalDecimal/fmi3GetShiftDecimal now, in Initialization Mode), checked to
        lie on the unit's communication grid."""
        self.ticks = {}
        for clock in self.desc.clocks.values():
            interval, shift = clock.interval, clock.shift
            if interval is None:
                vr = (C.c_uint * 1)(clock.vr)
                got, qualifier, moved = C.c_double(), C.c_int(), C.c_double()
                self._call("fmi3GetIntervalDecimal", vr, 1, C.byref(got), C.byref(qualifier))
                self._call("fmi3GetShiftDecimal", vr, 1, C.byref(moved))
                interval, shift = got.value, moved.value
            problem = clock_grid_problem(clock.name, interval, shift, self.step_ns)
            if problem:
                raise FmiCallError(
                    self.instance,
                    "fmi3GetIntervalDecimal",
                    0,
                    self.t,
                    list(self.messages),
                    detail=f"says {problem}",
                )
            self.ticks[clock.vr] = (round(shift * NS), round(interval * NS))

    def _ticking(self, t: float) -> list[int]:
        """The value references of the clocks that tick at t."""
        t_ns = round(t * NS)
        return [
            vr
            for vr, (shift, interval) in self.ticks.items()
            if t_ns >= shift and (t_ns - shift) % interval == 0
        ]

    def _event(self, t: float, entered: bool = False) -> bool:
        """Event Mode at t: the clocks that tick activated, their clocked inputs set, the
        discrete states updated, the outputs read, back to Step Mode. True when the FMU asks
        to end the simulation."""
        if not entered:
            self._call("fmi3EnterEventMode")
        active = self._ticking(t)
        if active:
            self._call(
                "fmi3SetClock",
                (C.c_uint * len(active))(*active),
                len(active),
                (C.c_bool * len(active))(*[True] * len(active)),
            )
        names_in = [n for n in self.input_names if self._active(n, active)]
        groups = _groups(
            self.desc.variables, names_in, [self.input_names.index(n) for n in names_in]
        )
        for group in groups:
            group.from_buffer(self.inputs)
            self._call(f"fmi3Set{group.api}", group.vr, group.nvr, group.values, group.n)
        terminate = self._update_discrete_states(t)
        names_out = [n for n in self.output_names if self._active(n, active)]
        for group in self._read_groups + _groups(
            self.desc.variables, names_out, [self.output_names.index(n) for n in names_out]
        ):
            self._call(f"fmi3Get{group.api}", group.vr, group.nvr, group.values, group.n)
            group.to_buffer(self.outputs)
        if self._objects_out.calls:
            self._objects_out.get(self, self.string_outputs)
        if not terminate:
            self._call("fmi3EnterStepMode")
        return terminate

    def _update_discrete_states(self, t: float) -> bool:
        """fmi3UpdateDiscreteStates until the discrete states settle (at most
        MAX_EVENT_ITERATIONS calls); the FMU's next time event kept (it must be a
        communication point). True when the FMU asks to end the simulation."""
        flags = self._flags
        for _ in range(MAX_EVENT_ITERATIONS):
            self._call(
                "fmi3UpdateDiscreteStates", *[C.byref(f) for f in flags], C.byref(self._last)
            )
            need, terminate = flags[0].value, flags[1].value
            if terminate or not need:
                break
        else:
            self.raise_event_failure("iterations", t)
        self.next_event_s = self._last.value if flags[4].value else None
        if self.next_event_s is not None:
            self._check_next_event(t)
        return terminate

    def refresh(self) -> bool:
        """Its outputs again from its inputs as they are now, between its steps (a unit with
        direct feedthrough after one of its sources stepped): in Event Mode, where FMI 3.0
        allows a get after a set (the master refreshes only an FMU with an Event Mode). True
        when the FMU asks to end the simulation."""
        self._call("fmi3EnterEventMode")
        self.set_inputs()
        terminate = self._update_discrete_states(self.t)
        self.get_outputs()
        if not terminate:
            self._call("fmi3EnterStepMode")
        return terminate

    def initial_refresh(self) -> bool:
        """After every unit's initialization: its inputs set to their sources' initial values
        and, in Event Mode when it uses it, its outputs read again (in Step Mode a get may
        not follow a set: an FMI 3.0 unit without Event Mode keeps the outputs it had, which
        only a unit with direct feedthrough from those inputs would change, and the master
        uses Event Mode for every such unit that has one)."""
        if self.event_mode:
            return self.refresh()
        self.set_inputs()
        return False

    def raise_event_failure(self, kind: str, t: float, next_s: float | None = None) -> None:
        """FmiCallError for an Event Mode that did not settle ("iterations") or a time event
        off the unit's grid ("grid", at ``next_s``)."""
        if kind == "iterations":
            raise FmiCallError(
                self.instance,
                "fmi3UpdateDiscreteStates",
                0,
                t,
                list(self.messages),
                detail=f"asked for more than {MAX_EVENT_ITERATIONS} iterations in one Event Mode",
            )
        raise FmiCallError(
            self.instance,
            "fmi3UpdateDiscreteStates",
            0,
            t,
            list(self.messages),
            detail=f"asks for an event at t = {next_s:.9g} s, which is not a "
            f"communication point of the unit (step "
            f"{self.step_ns / NS:g} s); this master enters Event Mode at "
            "communication points only",
        )

    def _active(self, name: str, active: list[int]) -> bool:
        clocks = self.desc.variables[name].clocks
        return bool(clocks) and any(c in active for c in clocks)

    def _check_next_event(self, t: float) -> None:
        """The FMU's next time event must be a communication point of the unit."""
        t_ns = self.next_event_s * NS
        if self.step_ns and (abs(t_ns - round(t_ns)) > 1e-3 or round(t_ns) % self.step_ns):
            self.raise_event_failure("grid", t, self.next_event_s)

    # ---- what the native stepping loop (master/stepper.py) is handed -----------------------

    def native_event_functions(self) -> tuple:
        """fmi3EnterEventMode, fmi3UpdateDiscreteStates, fmi3EnterStepMode."""
        return tuple(
            self._raw[f"fmi3{n}"]
            for n in ("EnterEventMode", "UpdateDiscreteStates", "EnterStepMode")
        )

    def native_groups(self):
        """(input groups, output groups as read) for the native loop: :class:`_Group`
        objects, each of one FMI type."""
        return self._in_groups, self._read_groups


def clock_grid_problem(name: str, interval: float, shift: float, step_ns: int) -> str | None:
    """Why clock ``name`` (interval and shift in s) does not tick on a communication grid of
    ``step_ns``; None when every tick is a communication point."""
    if not interval or interval <= 0:
        return f"clock {name} has no positive interval ({interval!r} s)"
    for what, seconds in (("interval", interval), ("shift", shift)):
        ns = seconds * NS
        if abs(ns - round(ns)) > 1e-6 or (step_ns and round(ns) % step_ns):
            return (
                f"clock {name} ticks with {what} {seconds:.9g} s, which is not a multiple "
                f"of the unit's step {step_ns / NS:g} s: its ticks must be communication "
                "points"
            )
    return None


def _enumeration_value(var, value):
    """An Enumeration's item name as its value; any other value as it is."""
    if var.type == "Enumeration" and isinstance(value, str):
        return dict(var.items)[value]
    return value


def _buffer_value(info, value) -> float:
    from master.fmi_types import to_buffer

    return to_buffer(info, value)
