"""What the master's FMI 2.0 and FMI 3.0 units share (master/fmi2.py, master/fmi3.py) and
what the description of either FMU is made of (master/fmu.py): the status names, the errors,
one scalar variable, the start values, the order of a unit's double buffer, the log records.
"""

from __future__ import annotations

import ctypes
import shutil
import tempfile
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import fmpy
import numpy as np

from master.fmi_types import FLOATS, fmi_type, numeric_rank

STATUS_NAMES = {
    0: "fmi2OK",
    1: "fmi2Warning",
    2: "fmi2Discard",
    3: "fmi2Error",
    4: "fmi2Fatal",
    5: "fmi2Pending",
}
FMI3_STATUS_NAMES = {
    0: "fmi3OK",
    1: "fmi3Warning",
    2: "fmi3Discard",
    3: "fmi3Error",
    4: "fmi3Fatal",
}
NUMERIC_TYPES = ("Real", "Integer", "Enumeration", "Boolean")  # FMI 2.0's, held as doubles


def status_name(status: int, version: int = 2) -> str:
    return (FMI3_STATUS_NAMES if version == 3 else STATUS_NAMES).get(status, str(status))


class InstanceEnd:
    """The start and end of an FMU instance and its I/O buffers, alike in FMI 2.0 and 3.0 (the
    units' ``_raw`` functions by name, ``_component``, fmpy's ``_fmu`` and the unzipped
    ``_dir``; ``API``: the functions' prefix, "fmi2" or "fmi3")."""

    API = ""

    def _open(self, description, instance: str, log_capacity: int, slave_class) -> None:
        """What an instance starts with in both versions: its description, name, the last
        ``log_capacity`` messages (for errors) and the log, its time, then :meth:`_unpack`."""
        self.desc = description
        self.instance = instance
        self.messages: deque[str] = deque(maxlen=log_capacity)
        self.log: list[LogRecord] = []  # every message, until an observer takes them
        self.t = 0.0
        # the unit's time when it logs (the native loop points it at its own copy of t)
        self.time_source = lambda: self.t
        self._unpack(description, instance, slave_class)

    def _unpack(self, description, instance: str, slave_class) -> None:
        """Unzip the FMU into its own temporary folder (``_dir``) and load its binary as
        fmpy's ``slave_class`` (``_fmu``); nothing is left behind if that fails."""
        self._dir = Path(tempfile.mkdtemp(prefix=f"cosim_{instance}_"))
        try:
            fmpy.extract(str(description.path), str(self._dir))
            self._fmu = slave_class(
                guid=description.guid,
                unzipDirectory=str(self._dir),
                modelIdentifier=description.model_identifier,
                instanceName=instance,
            )
        except BaseException:  # also Ctrl-C: the caller never gets a unit to free
            shutil.rmtree(self._dir, ignore_errors=True)
            raise

    def _instantiate(self, function: str, **options) -> None:
        """fmpy's instantiate with ``options`` (``_component`` then set); FmiCallError naming
        ``function`` (fmi2Instantiate, fmi3InstantiateCoSimulation) when it fails."""
        try:
            self._fmu.instantiate(**options)
        except Exception:
            raise FmiCallError(self.instance, function, 3, None, list(self.messages)) from None
        self._component = self._fmu.component

    def prepare_io(
        self,
        outputs: list[str],
        inputs: list[str],
        string_outputs: list[str] = (),
        string_inputs: list[str] = (),
    ) -> None:
        """Fix which variables one get_outputs / set_inputs call moves (arrays allocated once).

        ``outputs``, ``inputs``: numeric names in the order of :func:`numeric_order`, held as
        doubles in ``self.outputs`` and ``self.inputs`` (an integer or Boolean value is exact
        in a double); String (FMI 3.0: and Binary) names are moved through
        ``self.string_outputs`` / ``self.string_inputs`` (lists). Then the version's own part,
        ``_prepare_io`` (same arguments)."""
        self.output_names, self.input_names = list(outputs), list(inputs)
        self._out = (ctypes.c_double * len(outputs))()
        self._in = (ctypes.c_double * len(inputs))()
        self.outputs = np.ctypeslib.as_array(self._out) if outputs else np.zeros(0)
        self.inputs = np.ctypeslib.as_array(self._in) if inputs else np.zeros(0)
        self.string_output_names = list(string_outputs)
        self.string_input_names = list(string_inputs)
        self.string_outputs = [""] * len(string_outputs)
        self.string_inputs = [""] * len(string_inputs)
        self._prepare_io(outputs, inputs, string_outputs, string_inputs)

    @property
    def has_strings(self) -> bool:
        """Whether it has String (FMI 3.0: or Binary) inputs or outputs (the native loop moves
        none)."""
        return bool(self.string_output_names or self.string_input_names)

    @property
    def instantiated(self) -> bool:
        return self._component is not None

    def raw_functions(self) -> dict:
        """The ctypes functions of the FMU's binary (``fmi2_functions``,
        ``fmi3_functions``), by FMI name: for the native stepping loop."""
        return self._raw

    def component_address(self) -> int:
        if self._component is None:
            raise RuntimeError(f"{self.instance}: not instantiated")
        return int(self._component)

    def terminate(self) -> None:
        if self._component is not None:
            self._raw[f"{self.API}Terminate"](self._component)

    def free(self) -> None:
        if self._component is not None:
            self._raw[f"{self.API}FreeInstance"](self._component)
            self._component = None
        try:
            self._fmu.freeLibrary()
        except Exception:  # already unloaded
            pass
        shutil.rmtree(self._dir, ignore_errors=True)


class FmuLoadError(RuntimeError):
    """An FMU file that cannot be read or is not FMI 2.0 / 3.0 Co-Simulation."""


class FmiCallError(RuntimeError):
    """An FMI call returned a status above Warning (or instantiation failed)."""

    def __init__(
        self,
        unit: str,
        function: str,
        status: int,
        t: float | None,
        messages: list[str],
        detail: str = "",
    ):
        self.unit, self.function, self.status, self.t = unit, function, status, t
        self.messages = messages
        when = f" at t = {t:.9g} s" if t is not None else ""
        said = ("; the FMU said: " + " | ".join(messages[-3:])) if messages else ""
        returned = (
            detail or f"returned {status_name(status, 3 if function.startswith('fmi3') else 2)}"
        )
        super().__init__(f"{unit}: {function} {returned}{when}{said}")


@dataclass(frozen=True)
class Variable:
    """One scalar the master moves: an FMI 2.0 variable, or one element of an FMI 3.0
    variable (``base`` its name, ``index`` its row-major position among ``size`` elements,
    ``shape`` its dimensions; a scalar FMI 3.0 variable has base None, size 1)."""

    name: str
    vr: int
    type: str
    causality: str
    variability: str
    unit: str | None
    start: str | None
    description: str
    items: tuple[tuple[str, int], ...] = ()  # an Enumeration's (item name, value) pairs
    min: float | None = None  # the variable's range (FMI min/max), or of its declared type
    max: float | None = None
    fmi: int = 2  # the FMI version of its FMU
    base: str | None = None
    index: int = 0
    size: int = 1
    shape: tuple[int, ...] = ()
    clocks: tuple[int, ...] = ()  # value references of the clocks it belongs to (FMI 3.0)

    @property
    def info(self):
        """Its :class:`master.fmi_types.FmiType`."""
        return fmi_type(self.fmi, self.type)

    @property
    def fmi_name(self) -> str:
        """The name of the FMI variable (an array's, for one of its elements)."""
        return self.base or self.name


def start_value(var: Variable):
    """The start value of ``var`` as Python (float, int, bool, str, bytes); None without."""
    if var.start is None:
        return None
    if var.type in FLOATS:
        return float(var.start)
    if var.type == "Boolean":
        return var.start.strip().lower() in ("true", "1")
    if var.type == "String":
        return var.start
    if var.type == "Binary":
        return bytes.fromhex(var.start)
    return int(var.start)


def numeric_order(variables: list[Variable]) -> list[Variable]:
    """The variables held in a unit's double buffer, in its order: one group per type (FMI
    2.0: Reals, then Integers and Enumerations, then Booleans; FMI 3.0: master/fmi_types.py
    ranks), each group in modelDescription order, an array's elements together."""
    ranked = [(numeric_rank(v.fmi, v.type), k, v) for k, v in enumerate(variables)]
    return [
        v
        for rank, _, v in sorted(
            (r for r in ranked if r[0] is not None), key=lambda r: (r[0], r[1])
        )
    ]


LIBRARY_MAGIC = {
    ".so": (b"\x7fELF",),
    ".dylib": (b"\xcf\xfa\xed\xfe", b"\xca\xfe\xba\xbe"),
    ".dll": (b"MZ",),
}


def binary_problem(name: str, data: bytes, functions) -> str | None:
    """Why the FMU's binary ``name`` (its bytes ``data``) is not a loadable library for this
    platform: not a shared library of this platform's format, or one of ``functions`` (the
    FMI functions the master calls) missing from its symbols. None when it looks right."""
    magic = LIBRARY_MAGIC.get(fmpy.sharedLibraryExtension, ())
    if magic and not data.startswith(magic):
        return f"{name} is not a shared library for this platform (broken or another format)"
    missing = [f for f in functions if f.encode() not in data]
    if missing:
        return f"{name} does not export {', '.join(missing)}"
    return None


@dataclass(frozen=True)
class LogRecord:
    """One message an FMU sent through the FMI logger."""

    t: float  # the unit's time when it logged (the start of a doStep during one)
    status: int  # fmi2Status / fmi3Status of the message (the same numbers)
    category: str
    message: str
    fmi: int = 2  # the FMI version of the unit (the name of the status)
