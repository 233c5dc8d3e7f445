"""One FMI 2.0 Co-Simulation unit: fmpy loads and instantiates it, the master calls its C
functions through ctypes (the FMU's description: master/fmu.py).

The FMI functions the master calls are bound from the FMU's shared library (fmpy's ``dll``
handle) with their C signatures (:data:`FMI2_SIGNATURES`, as in the standard's
fmi2FunctionTypes.h). The hot path (one batched fmi2SetReal, one fmi2DoStep, one batched
fmi2GetReal per unit per step) calls them with value-reference and value arrays allocated
once, so a call costs a few microseconds; the compiled stepping loop (master/stepper.py) gets
their addresses. Every status above fmi2Warning raises :class:`FmiCallError` with the unit, the
function, the time and the FMU's own log messages.
"""

from __future__ import annotations

import ctypes

import numpy as np
from fmpy.fmi2 import (
    FMU2Slave,
    defaultCallbacks,
    fmi2Boolean,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Component,
    fmi2Integer,
    fmi2Real,
    fmi2Status,
    fmi2String,
    fmi2ValueReference,
)

from master.fmu_base import STATUS_NAMES, FmiCallError, InstanceEnd, LogRecord, Variable

_VALUES = (fmi2Component, ctypes.POINTER(fmi2ValueReference), ctypes.c_size_t)  # c, vr[], nvr
FMI2_SIGNATURES = {  # name: (return type, argument types...)
    "fmi2SetupExperiment": (
        fmi2Status,
        fmi2Component,
        fmi2Boolean,
        fmi2Real,
        fmi2Real,
        fmi2Boolean,
        fmi2Real,
    ),
    "fmi2EnterInitializationMode": (fmi2Status, fmi2Component),
    "fmi2ExitInitializationMode": (fmi2Status, fmi2Component),
    "fmi2SetReal": (fmi2Status, *_VALUES, ctypes.POINTER(fmi2Real)),
    "fmi2SetInteger": (fmi2Status, *_VALUES, ctypes.POINTER(fmi2Integer)),
    "fmi2SetBoolean": (fmi2Status, *_VALUES, ctypes.POINTER(fmi2Boolean)),
    "fmi2SetString": (fmi2Status, *_VALUES, ctypes.POINTER(fmi2String)),
    "fmi2GetReal": (fmi2Status, *_VALUES, ctypes.POINTER(fmi2Real)),
    "fmi2GetInteger": (fmi2Status, *_VALUES, ctypes.POINTER(fmi2Integer)),
    "fmi2GetBoolean": (fmi2Status, *_VALUES, ctypes.POINTER(fmi2Boolean)),
    "fmi2GetString": (fmi2Status, *_VALUES, ctypes.POINTER(fmi2String)),
    "fmi2DoStep": (fmi2Status, fmi2Component, fmi2Real, fmi2Real, fmi2Boolean),
    "fmi2Terminate": (fmi2Status, fmi2Component),
    "fmi2FreeInstance": (None, fmi2Component),
}


FMI2_LAST_SUCCESSFUL_TIME, FMI2_TERMINATED = 2, 3  # fmi2StatusKind


def fmi2_functions(library: ctypes.CDLL) -> dict:
    """The FMI 2.0 functions of :data:`FMI2_SIGNATURES` exported by a loaded FMU binary, as
    ctypes functions by name (they release the GIL while they run)."""
    return {
        name: ctypes.CFUNCTYPE(*signature)((name, library))
        for name, signature in FMI2_SIGNATURES.items()
    }


class _IntegerIo:
    """The Integer/Enumeration and Boolean part of a unit's double buffer: moved through
    fmi2GetInteger/fmi2SetInteger and fmi2GetBoolean/fmi2SetBoolean (fmi2Integer and
    fmi2Boolean are C ints) and converted exactly to and from doubles."""

    def __init__(self, buffer: np.ndarray, variables: list[Variable]):
        self.buffer = buffer
        self.groups = []
        for kind, types in (("Integer", ("Integer", "Enumeration")), ("Boolean", ("Boolean",))):
            index = [k for k, v in enumerate(variables) if v.type in types]
            if index:
                vr = (ctypes.c_uint * len(index))(*[variables[k].vr for k in index])
                values = (ctypes.c_int * len(index))()
                self.groups.append(
                    (
                        kind,
                        np.array(index, dtype=np.intp),
                        vr,
                        values,
                        np.ctypeslib.as_array(values),
                    )
                )
        self.any = bool(self.groups)

    def get(self, unit: "Fmi2Unit") -> None:
        for kind, index, vr, values, view in self.groups:
            unit._call(f"fmi2Get{kind}", vr, len(index), values)
            self.buffer[index] = (view != 0) if kind == "Boolean" else view

    def set(self, unit: "Fmi2Unit") -> None:
        for kind, index, vr, values, view in self.groups:
            view[:] = self.buffer[index] != 0 if kind == "Boolean" else self.buffer[index]
            unit._call(f"fmi2Set{kind}", vr, len(index), values)


class Fmi2Unit(InstanceEnd):
    """An instance of an FMI 2.0 FMU: lifecycle calls, and batched I/O on preallocated arrays."""

    fmi_version = 2
    API = "fmi2"

    def __init__(self, description, instance: str, log_capacity: int = 50):
        self._open(description, instance, log_capacity, FMU2Slave)
        self._logger = fmi2CallbackLoggerTYPE(self._on_log)  # keep a reference: C holds it
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self._callbacks.freeMemory = defaultCallbacks.freeMemory
        self._raw = fmi2_functions(self._fmu.dll)
        self._component = None
        self._out = self._in = None

    # ---- logging --------------------------------------------------------------------------

    def _on_log(self, env, instance_name, status, category, message):
        text = message.decode("utf-8", "replace") if message else ""
        kind = category.decode("utf-8", "replace") if category else ""
        self.messages.append(f"[{STATUS_NAMES.get(status, status)}] {text}")
        # the message is a printf format without arguments here: '%%' is one '%'
        self.log.append(LogRecord(self.time_source(), int(status), kind, text.replace("%%", "%")))

    def _check(self, function: str, status: int) -> None:
        if status > 1:
            raise FmiCallError(self.instance, function, status, self.t, list(self.messages))

    # ---- lifecycle --------------------------------------------------------------------------

    def instantiate(self, logging_on: bool = False, categories: list[str] = ()) -> None:
        """fmi2Instantiate; ``categories``: log categories to switch on (fmi2SetDebugLogging),
        ``logging_on`` without them: every category."""
        self._instantiate(
            "fmi2Instantiate", callbacks=self._callbacks, loggingOn=logging_on or bool(categories)
        )
        if categories:
            try:
                self._fmu.setDebugLogging(True, list(categories))
            except Exception:  # fmpy raises on a status above fmi2Warning
                raise FmiCallError(
                    self.instance, "fmi2SetDebugLogging", 3, None, list(self.messages)
                ) from None

    def reset(self) -> None:
        """fmi2Reset: the instance is again as fmi2Instantiate left it (FMI 2.0, 4.2.4), so it
        can run another experiment without loading or instantiating the FMU again."""
        self.messages.clear()
        if "fmi2Reset" not in self._raw:  # bound on first use: only pooled runs need it
            self._raw["fmi2Reset"] = ctypes.CFUNCTYPE(fmi2Status, fmi2Component)(
                ("fmi2Reset", self._fmu.dll)
            )
        self._call("fmi2Reset")
        self.t = 0.0

    def _call(self, function: str, *args) -> None:
        self._check(function, self._raw[function](self._component, *args))

    def setup_experiment(self, t_start: float, t_stop: float | None) -> None:
        self.t = t_start
        self._call(
            "fmi2SetupExperiment",
            0,
            0.0,
            t_start,
            t_stop is not None,
            t_stop if t_stop is not None else 0.0,
        )

    def enter_initialization_mode(self) -> None:
        self._call("fmi2EnterInitializationMode")

    def exit_initialization_mode(self) -> None:
        self._call("fmi2ExitInitializationMode")

    def set_parameters(self, values: dict) -> None:
        """Every parameter value (scalar name -> value) before Initialization Mode."""
        for name, value in values.items():
            self.set_value(name, value)

    def status_name(self, status: int) -> str:
        return STATUS_NAMES.get(status, str(status))

    def set_value(self, name: str, value) -> None:
        """Set one variable of any type (parameters, events; not the hot path); an Enumeration
        also by the name of one of its items."""
        var = self.desc.variables[name]
        vr = (ctypes.c_uint * 1)(var.vr)
        if var.type == "Enumeration" and isinstance(value, str):
            items = dict(var.items)
            if value not in items:
                raise ValueError(
                    f"{self.instance}.{name}: {value!r} is not one of its items "
                    f"({', '.join(items)})"
                )
            value = items[value]
        if var.type == "Real":
            self._call("fmi2SetReal", vr, 1, (ctypes.c_double * 1)(float(value)))
        elif var.type in ("Integer", "Enumeration"):
            self._call("fmi2SetInteger", vr, 1, (ctypes.c_int * 1)(int(value)))
        elif var.type == "Boolean":
            self._call("fmi2SetBoolean", vr, 1, (ctypes.c_int * 1)(1 if value else 0))
        elif var.type == "String":
            self._call("fmi2SetString", vr, 1, (ctypes.c_char_p * 1)(str(value).encode()))
        else:
            raise TypeError(f"{self.instance}.{name}: unsupported type {var.type}")

    def get_value(self, name: str):
        var = self.desc.variables[name]
        vr = (ctypes.c_uint * 1)(var.vr)
        if var.type == "Real":
            out = (ctypes.c_double * 1)()
            self._call("fmi2GetReal", vr, 1, out)
        elif var.type == "String":
            out = (ctypes.c_char_p * 1)()
            self._call("fmi2GetString", vr, 1, out)
            return out[0].decode()
        else:
            out = (ctypes.c_int * 1)()
            self._call("fmi2GetBoolean" if var.type == "Boolean" else "fmi2GetInteger", vr, 1, out)
            return bool(out[0]) if var.type == "Boolean" else int(out[0])
        return out[0]

    # ---- batched Real I/O -----------------------------------------------------------------

    def _prepare_io(self, outputs, inputs, string_outputs, string_inputs) -> None:
        """FMI 2.0's part of :meth:`prepare_io`: the value references, the calls, the Integer
        and Boolean values' moves (Reals, then Integers/Enumerations, then Booleans)."""
        types = self.desc.variables
        vr = lambda names: (ctypes.c_uint * len(names))(  # noqa: E731
            *[types[n].vr for n in names]
        )
        self._out_vr, self._in_vr = vr(outputs), vr(inputs)
        self._get_real, self._set_real = self._raw["fmi2GetReal"], self._raw["fmi2SetReal"]
        self._do_step = self._raw["fmi2DoStep"]
        self.n_real_out = sum(types[n].type == "Real" for n in outputs)
        self.n_real_in = sum(types[n].type == "Real" for n in inputs)
        self.n_float_out = self.n_real_out  # the outputs that must be finite
        self.read_outputs(None)
        self._other_out = _IntegerIo(self.outputs, [types[n] for n in outputs])
        self._other_in = _IntegerIo(self.inputs, [types[n] for n in inputs])
        self._str_out_vr, self._str_in_vr = vr(string_outputs), vr(string_inputs)

    @property
    def native_ok(self) -> bool:
        """Whether the compiled loop can step it (it moves no Strings)."""
        return not self.has_strings

    def integer_parts(self) -> list[tuple[str, str, tuple]]:
        """("in"/"out", "Integer"/"Boolean", (value references, C int array, count, first
        position in the double buffer)) of the non-Real numeric variables, for the native
        loop; each kind is contiguous in the buffer (:func:`numeric_order`)."""
        parts = []
        for side, io in (("in", self._other_in), ("out", self._other_out)):
            for kind, index, vr, values, _ in io.groups:
                assert np.array_equal(index, np.arange(index[0], index[0] + len(index)))
                parts.append((side, kind, (vr, values, len(index), int(index[0]))))
        return parts

    def read_outputs(self, real_positions) -> None:
        """Which Real outputs get_outputs fetches from now on: their positions in
        ``self.outputs`` (the others keep the value last fetched), or None for every one."""
        if real_positions is None or len(real_positions) == self.n_real_out:
            self.read_positions = None
            self._read_vr, self.n_read = self._out_vr, self.n_real_out
            return
        positions = np.array(sorted(set(int(k) for k in real_positions)), dtype=np.int64)
        if len(positions) and not 0 <= positions[0] <= positions[-1] < self.n_real_out:
            raise ValueError(
                f"{self.instance}: Real output positions outside 0..{self.n_real_out - 1}"
            )
        self.read_positions = positions
        self._read_vr = (ctypes.c_uint * len(positions))(*[self._out_vr[k] for k in positions])
        self.n_read = len(positions)
        self._read_values = (ctypes.c_double * max(len(positions), 1))()
        self._read_array = np.ctypeslib.as_array(self._read_values)[: len(positions)]

    def get_outputs(self) -> np.ndarray:
        """Fetch the prepared outputs into ``self.outputs`` (one fmi2GetReal of those
        :meth:`read_outputs` chose, and one fmi2GetInteger / fmi2GetBoolean / fmi2GetString
        for outputs of those types)."""
        if self.read_positions is None:
            if self.n_real_out:
                status = self._get_real(self._component, self._out_vr, self.n_real_out, self._out)
                if status > 1:
                    self._check("fmi2GetReal", status)
        elif self.n_read:
            status = self._get_real(self._component, self._read_vr, self.n_read, self._read_values)
            if status > 1:
                self._check("fmi2GetReal", status)
            self.outputs[self.read_positions] = self._read_array
        if self._other_out.any:
            self._other_out.get(self)
        if self.string_output_names:
            values = (ctypes.c_char_p * len(self.string_output_names))()
            self._call("fmi2GetString", self._str_out_vr, len(values), values)
            self.string_outputs[:] = [(v or b"").decode("utf-8", "replace") for v in values]
        return self.outputs

    def set_inputs(self) -> None:
        """Send ``self.inputs`` (filled by the caller) in one fmi2SetReal (and one set per
        other type)."""
        if self.n_real_in:
            status = self._set_real(self._component, self._in_vr, self.n_real_in, self._in)
            if status > 1:
                self._check("fmi2SetReal", status)
        if self._other_in.any:
            self._other_in.set(self)
        if self.string_input_names:
            values = (ctypes.c_char_p * len(self.string_inputs))(
                *[s.encode() for s in self.string_inputs]
            )
            self._call("fmi2SetString", self._str_in_vr, len(values), values)

    # ---- what the native stepping loop (master/stepper.py) is handed -----------------------

    def input_vrs(self):
        """The value references set_inputs sends (a ctypes unsigned int array)."""
        return self._in_vr

    def output_vrs(self):
        return self._out_vr

    def read_vrs(self):
        """The value references get_outputs fetches (:meth:`read_outputs`), their positions
        in ``self.outputs`` (None: all, in order, fetched in place), their number, and the
        scratch buffer they are fetched into (None with the positions)."""
        scratch = None if self.read_positions is None else self._read_values
        return self._read_vr, self.read_positions, self.n_read, scratch

    def raise_status(self, function: str, status: int) -> None:
        """Raise FmiCallError for a call made elsewhere that returned ``status``."""
        self._check(function, status)

    def do_step(self, t: float, h: float) -> float | None:
        """fmi2DoStep from t over h. None; or, when the FMU ended the simulation itself
        (fmi2Discard with fmi2GetBooleanStatus(fmi2Terminated) true), the time it reached."""
        self.t = t
        status = self._do_step(self._component, t, h, 1)
        if status > 1:
            ended = self.terminated_at(t) if status == 2 else None
            if ended is not None:
                self.t = ended
                return ended
            self._check("fmi2DoStep", status)
        self.t = t + h
        return None

    def refresh(self) -> bool:
        """Its outputs again from its inputs as they are now (a unit with direct feedthrough
        after one of its sources stepped). False (it does not end the simulation)."""
        self.set_inputs()
        self.get_outputs()
        return False

    # after every unit's initialization: its inputs set to their sources' initial values
    initial_refresh = refresh

    def status_functions(self) -> tuple:
        """fmi2GetBooleanStatus and fmi2GetRealStatus (bound on first use: only a step that
        returns fmi2Discard needs them)."""
        if "fmi2GetBooleanStatus" not in self._raw:
            for name, kind in (
                ("fmi2GetBooleanStatus", fmi2Boolean),
                ("fmi2GetRealStatus", fmi2Real),
            ):
                self._raw[name] = ctypes.CFUNCTYPE(
                    fmi2Status, fmi2Component, ctypes.c_int, ctypes.POINTER(kind)
                )((name, self._fmu.dll))
        return self._raw["fmi2GetBooleanStatus"], self._raw["fmi2GetRealStatus"]

    def terminated_at(self, t: float) -> float | None:
        """After fmi2DoStep from t returned fmi2Discard: the time the FMU reached if it asks
        to end the simulation (fmi2GetBooleanStatus(fmi2Terminated) true; the time from
        fmi2GetRealStatus(fmi2LastSuccessfulTime), else t), or None (a failed step)."""
        self.status_functions()
        ended = fmi2Boolean(0)
        if (
            self._raw["fmi2GetBooleanStatus"](self._component, FMI2_TERMINATED, ctypes.byref(ended))
            > 1
            or not ended.value
        ):
            return None
        reached = fmi2Real(t)
        if (
            self._raw["fmi2GetRealStatus"](
                self._component, FMI2_LAST_SUCCESSFUL_TIME, ctypes.byref(reached)
            )
            > 1
        ):
            reached = fmi2Real(t)
        return float(reached.value)

    # ---- teardown ---------------------------------------------------------------------------

    # terminate() and free(): master.fmu_base.InstanceEnd
