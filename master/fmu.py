"""One FMI 2.0 Co-Simulation unit: fmpy loads and instantiates it, the master calls its C
functions through ctypes.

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
import hashlib
import shutil
import tempfile
import zipfile
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import fmpy
from fmpy import extract, read_model_description
from fmpy.fmi2 import (FMU2Slave, defaultCallbacks, fmi2Boolean, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE, fmi2Component, fmi2Integer, fmi2Real, fmi2Status,
                       fmi2String, fmi2ValueReference)

STATUS_NAMES = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal",
                5: "fmi2Pending"}


_VALUES = (fmi2Component, ctypes.POINTER(fmi2ValueReference), ctypes.c_size_t)  # c, vr[], nvr
FMI2_SIGNATURES = {  # name: (return type, argument types...)
    "fmi2SetupExperiment": (fmi2Status, fmi2Component, fmi2Boolean, fmi2Real, fmi2Real,
                            fmi2Boolean, fmi2Real),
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


def fmi2_functions(library: ctypes.CDLL) -> dict:
    """The FMI 2.0 functions of :data:`FMI2_SIGNATURES` exported by a loaded FMU binary, as
    ctypes functions by name (they release the GIL while they run)."""
    return {name: ctypes.CFUNCTYPE(*signature)((name, library))
            for name, signature in FMI2_SIGNATURES.items()}


class FmuLoadError(RuntimeError):
    """An FMU file that cannot be read or is not FMI 2.0 Co-Simulation."""


class FmiCallError(RuntimeError):
    """An FMI call returned fmi2Discard, fmi2Error or fmi2Fatal (or instantiation failed)."""

    def __init__(self, unit: str, function: str, status: int, t: float | None,
                 messages: list[str]):
        self.unit, self.function, self.status, self.t = unit, function, status, t
        self.messages = messages
        when = f" at t = {t:.9g} s" if t is not None else ""
        detail = ("; the FMU said: " + " | ".join(messages[-3:])) if messages else ""
        super().__init__(f"{unit}: {function} returned {STATUS_NAMES.get(status, status)}"
                         f"{when}{detail}")


@dataclass(frozen=True)
class Variable:
    name: str
    vr: int
    type: str
    causality: str
    variability: str
    unit: str | None
    start: str | None
    description: str


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class FmuDescription:
    """What the master knows of an FMU without instantiating it."""

    def __init__(self, path: str | Path, runnable: bool = True):
        """``runnable``: also require what instantiating needs (FmuLoadError otherwise, see
        :meth:`archive_problem`); without it, an FMU for another platform can be described."""
        self.path = Path(path)
        if not self.path.is_file():
            raise FmuLoadError(f"{self.path}: no such FMU file")
        try:
            md = read_model_description(str(self.path), validate=False)
        except Exception as exc:  # fmpy raises several types for broken archives
            raise FmuLoadError(f"{self.path}: not a readable FMU: {exc}") from exc
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            raise FmuLoadError(f"{self.path}: expected an FMI 2.0 Co-Simulation FMU, got FMI "
                               f"{md.fmiVersion} without Co-Simulation" if md.coSimulation is None
                               else f"{self.path}: expected FMI 2.0, got {md.fmiVersion}")
        self.md = md
        self.guid = md.guid
        self.model_name = md.modelName
        self.model_identifier = md.coSimulation.modelIdentifier
        if runnable and (problem := self.archive_problem()) is not None:
            raise FmuLoadError(f"{self.path}: {problem}")
        step = md.defaultExperiment.stepSize if md.defaultExperiment else None
        self.default_step = float(step) if step else None
        self.sha256 = _sha256(self.path)
        self.variables: dict[str, Variable] = {
            v.name: Variable(v.name, v.valueReference, v.type, v.causality, v.variability,
                             v.unit or (v.declaredType.unit if v.declaredType else None),
                             v.start, v.description or "")
            for v in md.modelVariables}
        inputs = [v for v in md.modelVariables if v.causality == "input"]
        self.direct: dict[str, set[str]] = {}
        for unknown in md.outputs:
            deps = unknown.dependencies
            self.direct[unknown.variable.name] = ({v.name for v in inputs} if deps is None
                                                  else {d.name for d in deps
                                                        if d.causality == "input"})
        self.initial_deps: dict[str, set[str]] = {
            u.variable.name: ({v.name for v in inputs} if u.dependencies is None
                              else {d.name for d in u.dependencies if d.causality == "input"})
            for u in md.initialUnknowns}

    def archive_problem(self) -> str | None:
        """Why this FMU cannot be instantiated here, of what the modelDescription alone does
        not show: no GUID, a model identifier that is no C symbol prefix, no binary for this
        platform. None when it can."""
        if not (self.guid or "").strip():
            return "its modelDescription.xml has no guid"
        identifier = self.model_identifier or ""
        if not identifier.isidentifier():
            return f"modelIdentifier {identifier!r} is not a C identifier"
        binary = f"binaries/{fmpy.platform}/{identifier}{fmpy.sharedLibraryExtension}"
        with zipfile.ZipFile(self.path) as archive:
            names = archive.namelist()
        if binary not in names:
            platforms = sorted({n.split("/")[1] for n in names
                                if n.startswith("binaries/") and n.count("/") >= 2})
            return (f"no binary for this platform ({binary}); it has "
                    f"{', '.join(platforms) or 'no binaries'}")
        return None

    def of_causality(self, causality: str, type_: str | None = "Real") -> list[Variable]:
        return [v for v in self.variables.values()
                if v.causality == causality and (type_ is None or v.type == type_)]

    @property
    def has_feedthrough(self) -> bool:
        return any(self.direct.values())


class FmuUnit:
    """An instance of an FMU: lifecycle calls, and batched Real I/O on preallocated arrays."""

    def __init__(self, description: FmuDescription, instance: str, log_capacity: int = 50):
        self.desc = description
        self.instance = instance
        self.messages: deque[str] = deque(maxlen=log_capacity)
        self.t = 0.0
        self._dir = Path(tempfile.mkdtemp(prefix=f"cosim_{instance}_"))
        extract(str(description.path), str(self._dir))
        self._fmu = FMU2Slave(guid=description.guid, unzipDirectory=str(self._dir),
                              modelIdentifier=description.model_identifier,
                              instanceName=instance)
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
        self.messages.append(f"[{STATUS_NAMES.get(status, status)}] {text}")

    def _check(self, function: str, status: int) -> None:
        if status > 1:
            raise FmiCallError(self.instance, function, status, self.t, list(self.messages))

    # ---- lifecycle --------------------------------------------------------------------------

    def instantiate(self, logging_on: bool = False) -> None:
        try:
            self._fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except Exception:
            raise FmiCallError(self.instance, "fmi2Instantiate", 3, None,
                               list(self.messages)) from None
        self._component = self._fmu.component

    @property
    def instantiated(self) -> bool:
        return self._component is not None

    def reset(self) -> None:
        """fmi2Reset: the instance is again as fmi2Instantiate left it (FMI 2.0, 4.2.4), so it
        can run another experiment without loading or instantiating the FMU again."""
        self.messages.clear()
        if "fmi2Reset" not in self._raw:  # bound on first use: only pooled runs need it
            self._raw["fmi2Reset"] = ctypes.CFUNCTYPE(fmi2Status, fmi2Component)(
                ("fmi2Reset", self._fmu.dll))
        self._call("fmi2Reset")
        self.t = 0.0

    def _call(self, function: str, *args) -> None:
        self._check(function, self._raw[function](self._component, *args))

    def setup_experiment(self, t_start: float, t_stop: float | None) -> None:
        self.t = t_start
        self._call("fmi2SetupExperiment", 0, 0.0, t_start, t_stop is not None,
                   t_stop if t_stop is not None else 0.0)

    def enter_initialization_mode(self) -> None:
        self._call("fmi2EnterInitializationMode")

    def exit_initialization_mode(self) -> None:
        self._call("fmi2ExitInitializationMode")

    def set_value(self, name: str, value) -> None:
        """Set one variable of any type (parameters, events; not the hot path)."""
        var = self.desc.variables[name]
        vr = (ctypes.c_uint * 1)(var.vr)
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
            self._call("fmi2GetBoolean" if var.type == "Boolean" else "fmi2GetInteger", vr, 1,
                       out)
            return bool(out[0]) if var.type == "Boolean" else int(out[0])
        return out[0]

    # ---- batched Real I/O -----------------------------------------------------------------

    def prepare_io(self, outputs: list[str], inputs: list[str]) -> None:
        """Fix which Reals one get_outputs / set_inputs call moves (arrays allocated once)."""
        vr = lambda names: (ctypes.c_uint * len(names))(  # noqa: E731
            *[self.desc.variables[n].vr for n in names])
        self.output_names, self.input_names = list(outputs), list(inputs)
        self._out_vr, self._in_vr = vr(outputs), vr(inputs)
        self._out = (ctypes.c_double * len(outputs))()
        self._in = (ctypes.c_double * len(inputs))()
        self.outputs = np.ctypeslib.as_array(self._out) if outputs else np.zeros(0)
        self.inputs = np.ctypeslib.as_array(self._in) if inputs else np.zeros(0)
        self._get_real, self._set_real = self._raw["fmi2GetReal"], self._raw["fmi2SetReal"]
        self._do_step = self._raw["fmi2DoStep"]

    def get_outputs(self) -> np.ndarray:
        """Fetch every prepared output into ``self.outputs`` (one fmi2GetReal)."""
        if self._out_vr._length_:
            status = self._get_real(self._component, self._out_vr, len(self._out_vr), self._out)
            if status > 1:
                self._check("fmi2GetReal", status)
        return self.outputs

    def set_inputs(self) -> None:
        """Send ``self.inputs`` (filled by the caller) in one fmi2SetReal."""
        if self._in_vr._length_:
            status = self._set_real(self._component, self._in_vr, len(self._in_vr), self._in)
            if status > 1:
                self._check("fmi2SetReal", status)

    # ---- what the native stepping loop (master/stepper.py) is handed -----------------------

    def raw_functions(self) -> dict:
        """The ctypes functions of the FMU's binary (:func:`fmi2_functions`), by FMI name."""
        return self._raw

    def component_address(self) -> int:
        if self._component is None:
            raise RuntimeError(f"{self.instance}: not instantiated")
        return int(self._component)

    def input_vrs(self):
        """The value references set_inputs sends (a ctypes unsigned int array)."""
        return self._in_vr

    def output_vrs(self):
        return self._out_vr

    def raise_status(self, function: str, status: int) -> None:
        """Raise FmiCallError for a call made elsewhere that returned ``status``."""
        self._check(function, status)

    def do_step(self, t: float, h: float) -> None:
        self.t = t
        status = self._do_step(self._component, t, h, 1)
        if status > 1:
            self._check("fmi2DoStep", status)
        self.t = t + h

    # ---- teardown ---------------------------------------------------------------------------

    def terminate(self) -> None:
        if self._component is not None:
            self._raw["fmi2Terminate"](self._component)

    def free(self) -> None:
        if self._component is not None:
            self._raw["fmi2FreeInstance"](self._component)
            self._component = None
        try:
            self._fmu.freeLibrary()
        except Exception:  # already unloaded
            pass
        shutil.rmtree(self._dir, ignore_errors=True)


_DESCRIBED: dict[tuple, FmuDescription] = {}


def describe(path: str | Path) -> FmuDescription:
    """:class:`FmuDescription` of a runnable FMU, read once per file version (path, inode, size,
    modification time) in this process: runs of many variants do not parse the XML again."""
    path = Path(path)
    try:
        stat = path.stat()
    except OSError:
        return FmuDescription(path)  # which reports it
    key = (str(path.resolve()), stat.st_ino, stat.st_size, stat.st_mtime_ns)
    if key not in _DESCRIBED:
        _DESCRIBED[key] = FmuDescription(path)
    return _DESCRIBED[key]
