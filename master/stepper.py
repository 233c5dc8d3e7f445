"""The native stepping loop: master/_stepper.c built once with the system's C compiler and driven
through ctypes, one call per batch of base steps.

Integer/Enumeration and Boolean variables sit in a unit's double buffers after its Reals
(:func:`master.fmu.numeric_order`); the C loop moves them with fmi2Set/GetInteger and
fmi2Set/GetBoolean through int arrays (:class:`_IntPart`). Strings are not moved here.

:class:`NativeStepper` hands the C loop each unit's raw fmi2SetReal/fmi2DoStep/fmi2GetReal
pointers, component, value references and the unit's own input/output buffers (the numpy views
of :class:`master.fmu.FmuUnit`), the routes as pointer pairs, and the refresh lists of
:mod:`master.schedule`. A batch returns snapshot rows (every unit's outputs at the end of each
base step) and which units stepped; a failure comes back as fields that :meth:`raise_failure`
turns into the same errors the Python loop raises.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from support.toolchain import ToolchainError, shared_library

SOURCE = Path(__file__).with_name("_stepper.c")
RUN_OK, RUN_FAILED_CALL, RUN_NOT_FINITE, RUN_TERMINATED, RUN_EARLY_RETURN = 0, 1, 2, 3, 4
RUN_EVENT_ITERATIONS, RUN_EVENT_OFF_GRID = 5, 6
CALL_NAMES = (
    "fmi2SetReal",
    "fmi2DoStep",
    "fmi2GetReal",
    "fmi2SetInteger",
    "fmi2GetInteger",
    "fmi2SetBoolean",
    "fmi2GetBoolean",
    "fmi3Set",
    "fmi3Get",
)
CALL_NAMES_3 = {
    0: "fmi3SetFloat64",
    1: "fmi3DoStep",
    2: "fmi3GetFloat64",
    9: "fmi3EnterEventMode",
    10: "fmi3UpdateDiscreteStates",
    11: "fmi3EnterStepMode",
}
# the C type of a Part (master/_stepper.c P_*), by (FMI 3.0 function suffix, held as bits)
PART_TYPES = {
    ("Float32", False): 0,
    ("Int8", False): 1,
    ("UInt8", False): 2,
    ("Int16", False): 3,
    ("UInt16", False): 4,
    ("Int32", False): 5,
    ("UInt32", False): 6,
    ("Int64", False): 7,
    ("Boolean", False): 8,
    ("Int64", True): 9,
    ("UInt64", True): 10,
}


class _Part(ctypes.Structure):
    """FMI 3.0 values of one type (not Float64) of a unit (master/_stepper.c Part)."""

    _fields_ = [
        ("type", ctypes.c_int64),
        ("set", ctypes.c_void_p),
        ("get", ctypes.c_void_p),
        ("vr", ctypes.c_void_p),
        ("nvr", ctypes.c_int64),
        ("values", ctypes.c_void_p),
        ("n", ctypes.c_int64),
        ("positions", ctypes.c_void_p),
    ]


class _IntPart(ctypes.Structure):
    """Integer/Enumeration or Boolean variables at positions at.. of a unit's double buffer."""

    _fields_ = [
        ("set", ctypes.c_void_p),
        ("get", ctypes.c_void_p),
        ("vr", ctypes.c_void_p),
        ("values", ctypes.c_void_p),
        ("n", ctypes.c_int64),
        ("at", ctypes.c_int64),
    ]


class _Unit(ctypes.Structure):
    _fields_ = [
        ("component", ctypes.c_void_p),
        ("set_real", ctypes.c_void_p),
        ("do_step", ctypes.c_void_p),
        ("get_real", ctypes.c_void_p),
        ("in_vr", ctypes.c_void_p),
        ("inputs", ctypes.c_void_p),
        ("n_in", ctypes.c_int64),
        ("n_real_in", ctypes.c_int64),
        ("out_vr", ctypes.c_void_p),
        ("outputs", ctypes.c_void_p),
        ("n_out", ctypes.c_int64),
        ("n_real_out", ctypes.c_int64),
        ("read_vr", ctypes.c_void_p),
        ("read_pos", ctypes.c_void_p),
        ("read_values", ctypes.c_void_p),
        ("n_read", ctypes.c_int64),
        ("in_int", _IntPart),
        ("in_bool", _IntPart),
        ("out_int", _IntPart),
        ("out_bool", _IntPart),
        ("gather_src", ctypes.c_void_p),
        ("gather_dst", ctypes.c_void_p),
        ("n_gather", ctypes.c_int64),
        ("refresh", ctypes.c_void_p),
        ("n_refresh", ctypes.c_int64),
        ("step_ns", ctypes.c_int64),
        ("step_s", ctypes.c_double),
        ("column", ctypes.c_int64),
        ("t", ctypes.c_double),
        ("wall_s", ctypes.c_double),
        ("do_step_s", ctypes.c_double),
        ("n_float_out", ctypes.c_int64),
        ("boolean_status", ctypes.c_void_p),
        ("real_status", ctypes.c_void_p),
        ("fmi3", ctypes.c_int64),
        ("n_real_in_vr", ctypes.c_int64),
        ("n_read_values", ctypes.c_int64),
        ("in_parts", ctypes.POINTER(_Part)),
        ("out_parts", ctypes.POINTER(_Part)),
        ("n_in_parts", ctypes.c_int64),
        ("n_out_parts", ctypes.c_int64),
        ("ended_t", ctypes.c_double),
        ("event_mode", ctypes.c_int64),
        ("enter_event_mode", ctypes.c_void_p),
        ("enter_step_mode", ctypes.c_void_p),
        ("update_discrete_states", ctypes.c_void_p),
        ("next_event_ns", ctypes.c_int64),
    ]


class _Plan(ctypes.Structure):
    _fields_ = [
        ("units", ctypes.POINTER(_Unit)),
        ("n_units", ctypes.c_int64),
        ("base_ns", ctypes.c_int64),
        ("snapshots", ctypes.c_void_p),
        ("width", ctypes.c_int64),
        ("reported", ctypes.c_void_p),
        ("due", ctypes.c_void_p),
        ("calls", ctypes.c_int64),
        ("failure", ctypes.c_int32),
        ("failed_unit", ctypes.c_int32),
        ("failed_call", ctypes.c_int32),
        ("failed_status", ctypes.c_int32),
        ("failed_t_ns", ctypes.c_int64),
        ("failed_output", ctypes.c_int64),
        ("busy_unit", ctypes.c_int64),
        ("failed_part", ctypes.c_int64),
        ("ended_unit", ctypes.c_int64),
    ]


class StepperBuildError(ToolchainError):
    """The C stepping loop could not be compiled (no compiler, or it failed)."""


STEPPER_FLAGS = ("-O2", "-std=c11", "-D_POSIX_C_SOURCE=199309L", "-shared", "-fPIC")


def build_library() -> Path:
    """The compiled stepping loop: prebuilt in a wheel, else built on first use into the user's
    cache (keyed by the source, the command and the compiler, so an edited _stepper.c is
    rebuilt)."""
    if not SOURCE.is_file():
        raise StepperBuildError(f"{SOURCE} is missing (an install without the package's C source)")
    try:
        return shared_library("cosim_stepper", STEPPER_FLAGS, [SOURCE])
    except ToolchainError as exc:
        raise StepperBuildError(f"the compiled stepping loop: {exc}") from None


_library = None


def load_library():
    global _library
    if _library is None:
        lib = ctypes.CDLL(str(build_library()))  # CDLL: the GIL is released while it runs
        lib.cosim_run_steps.argtypes = [ctypes.POINTER(_Plan), ctypes.c_int64, ctypes.c_int64]
        lib.cosim_run_steps.restype = ctypes.c_int64
        _library = lib
    return _library


def _address(obj) -> int:
    return ctypes.cast(obj, ctypes.c_void_p).value or 0


class NativeStepper:
    """The C loop bound to one simulation's units, routes and refresh lists.

    ``order``: unit names in Gauss-Seidel order; ``routes[name]``: (source unit, source
    indices, destination indices) per source; ``refresh[name]``: names of the units refreshed
    after ``name`` steps; ``max_rows``: the largest batch.
    """

    TERMINATED = RUN_TERMINATED

    def __init__(
        self,
        units: dict,
        order: list[str],
        steps_ns: dict[str, int],
        base_ns: int,
        routes: dict[str, list],
        refresh: dict[str, list[str]],
        max_rows: int,
    ):
        self._lib = load_library()
        self.order = list(order)
        self.units = [units[name] for name in order]
        position = {name: i for i, name in enumerate(order)}
        widths = [len(u.outputs) for u in self.units]
        self.columns = np.concatenate([[0], np.cumsum(widths)]).astype(np.int64)
        self.slices = {
            name: slice(int(self.columns[i]), int(self.columns[i + 1]))
            for i, name in enumerate(order)
        }
        self.width = int(self.columns[-1])
        self.max_rows = max_rows
        self.snapshots = np.zeros((max_rows, max(self.width, 1)))
        self.reported = np.zeros((max_rows, len(order)), dtype=np.uint8)
        self._due = np.zeros(len(order), dtype=np.uint8)
        self._keep = []  # arrays the C side points into
        self._c_units = (_Unit * len(order))()
        double_size = ctypes.sizeof(ctypes.c_double)
        for i, (name, unit) in enumerate(zip(order, self.units)):
            src_ptr, dst_idx = [], []
            for src, src_index, dst_index in routes[name]:
                base = src.outputs.ctypes.data
                src_ptr.extend(base + double_size * int(k) for k in src_index)
                dst_idx.extend(int(k) for k in dst_index)
            gather_src = np.array(src_ptr, dtype=np.uintp)
            gather_dst = np.array(dst_idx, dtype=np.int64)
            refresh_idx = np.array([position[o] for o in refresh[name]], dtype=np.int64)
            self._keep += [gather_src, gather_dst, refresh_idx]
            c = self._c_units[i]
            c.component = unit.component_address()
            c.inputs = unit.inputs.ctypes.data if len(unit.inputs) else 0
            c.outputs = unit.outputs.ctypes.data if len(unit.outputs) else 0
            c.n_in, c.n_out = len(unit.inputs), len(unit.outputs)
            c.n_real_in, c.n_real_out = unit.n_real_in, unit.n_real_out
            c.n_float_out = unit.n_float_out
            if unit.fmi_version == 3:
                self._bind_fmi3(c, unit)
            else:
                self._bind_fmi2(c, unit)
            c.gather_src, c.gather_dst = gather_src.ctypes.data, gather_dst.ctypes.data
            c.n_gather = len(gather_dst)
            c.refresh, c.n_refresh = refresh_idx.ctypes.data, len(refresh_idx)
            c.step_ns = steps_ns[name]
            c.step_s = steps_ns[name] / 1e9
            c.column = int(self.columns[i])
            c.t = unit.t
            unit.time_source = lambda c=c: c.t  # what it logs during a batch is stamped so
        self._plan = _Plan(
            units=self._c_units,
            n_units=len(order),
            base_ns=base_ns,
            snapshots=self.snapshots.ctypes.data,
            width=self.width,
            reported=self.reported.ctypes.data,
            due=self._due.ctypes.data,
        )
        self._plan_ref = ctypes.byref(self._plan)

    def _bind_fmi2(self, c: _Unit, unit) -> None:
        raw = unit.raw_functions()
        c.set_real, c.do_step, c.get_real = (_address(raw[f]) for f in CALL_NAMES[:3])
        c.in_vr, c.out_vr = _address(unit.input_vrs()), _address(unit.output_vrs())
        read_vr, read_pos, c.n_read, scratch = unit.read_vrs()
        c.read_vr = _address(read_vr)
        if read_pos is not None:
            self._keep.append(read_pos)
            c.read_pos, c.read_values = read_pos.ctypes.data, _address(scratch)
        for side, kind, (vr, values, n, at) in unit.integer_parts():
            part = getattr(c, f"{side}_{'int' if kind == 'Integer' else 'bool'}")
            part.set, part.get = _address(raw[f"fmi2Set{kind}"]), _address(raw[f"fmi2Get{kind}"])
            part.vr, part.values, part.n, part.at = _address(vr), _address(values), n, at
        status = unit.status_functions()  # fmi2GetBooleanStatus, fmi2GetRealStatus
        c.boolean_status, c.real_status = (_address(f) for f in status)

    def _bind_fmi3(self, c: _Unit, unit) -> None:
        """An FMI 3.0 unit: Float64 through fmi3Set/GetFloat64, every other type as a Part
        (its groups, master/fmi3.py: contiguous Float64 values first in the buffer)."""
        raw = unit.raw_functions()
        c.fmi3 = 1
        c.set_real, c.do_step, c.get_real = (_address(raw[CALL_NAMES_3[k]]) for k in range(3))
        c.next_event_ns = -1 if unit.next_event_s is None else round(unit.next_event_s * 1e9)
        if unit.event_mode:
            c.event_mode = 1
            enter, update, step = unit.native_event_functions()
            c.enter_event_mode, c.update_discrete_states, c.enter_step_mode = (
                _address(enter),
                _address(update),
                _address(step),
            )
        groups_in, groups_out = unit.native_groups()
        floats_in = [g for g in groups_in if g.api == "Float64"]
        floats_out = [g for g in groups_out if g.api == "Float64"]
        if floats_in:
            g = floats_in[0]
            assert g.contiguous and g.positions[0] == 0 and g.n == unit.n_real_in
            c.in_vr, c.n_real_in_vr = _address(g.vr), g.nvr
        if floats_out:
            g = floats_out[0]
            c.read_vr, c.n_read, c.n_read_values = _address(g.vr), g.nvr, g.n
            if not (g.contiguous and g.positions[0] == 0):
                positions = g.positions.astype(np.int64)
                self._keep.append(positions)
                c.read_pos, c.read_values = positions.ctypes.data, _address(g.values)
        for side, groups in (("in", groups_in), ("out", groups_out)):
            parts = [g for g in groups if g.api != "Float64"]
            array = (_Part * max(len(parts), 1))()
            for part, g in zip(array, parts):
                positions = g.positions.astype(np.int64)
                self._keep.append(positions)
                part.type = PART_TYPES[(g.api, g.bits)]
                part.set, part.get = (_address(raw[f"fmi3{way}{g.api}"]) for way in ("Set", "Get"))
                part.vr, part.nvr = _address(g.vr), g.nvr
                part.values, part.n = _address(g.values), g.n
                part.positions = positions.ctypes.data
            self._keep.append(array)
            setattr(c, f"{side}_parts", array)
            setattr(c, f"n_{side}_parts", len(parts))

    def run(self, t_ns: int, n_steps: int) -> int:
        """Run ``n_steps`` base steps from ``t_ns``; the number of snapshot rows written."""
        if not 0 < n_steps <= self.max_rows:
            raise ValueError(f"a batch holds 1 to {self.max_rows} base steps, got {n_steps}")
        for c, unit in zip(self._c_units, self.units):
            c.t = unit.t
        self._plan.busy_unit = -1
        rows = self._lib.cosim_run_steps(self._plan_ref, t_ns, n_steps)
        self._plan.busy_unit = -1
        for c, unit in zip(self._c_units, self.units):
            unit.t = c.t
        return rows

    def busy_unit(self) -> str | None:
        """The unit being stepped by a batch running in another thread, or None."""
        index = self._plan.busy_unit
        return self.order[index] if 0 <= index < len(self.order) else None

    @property
    def failure(self) -> int:
        return self._plan.failure

    def take_calls(self) -> int:
        """FMI calls made since the last call."""
        calls, self._plan.calls = self._plan.calls, 0
        return calls

    def wall(self) -> dict[str, tuple[float, float]]:
        """name -> (wall of its steps with refreshes, wall of its fmi2DoStep calls), since
        the last call (the counters restart)."""
        out = {}
        for name, c in zip(self.order, self._c_units):
            out[name] = (c.wall_s, c.do_step_s)
            c.wall_s = c.do_step_s = 0.0
        return out

    def failed_call(self) -> tuple[str, str, int, int]:
        """(unit, FMI function, status, base-step time in ns) of the failed call."""
        p = self._plan
        unit = self.units[p.failed_unit]
        if unit.fmi_version == 3:
            if p.failed_call >= 7:  # a Part: its type's function
                groups_in, groups_out = unit.native_groups()
                parts = [
                    g
                    for g in (groups_in if p.failed_call == 7 else groups_out)
                    if g.api != "Float64"
                ]
                name = f"{CALL_NAMES[p.failed_call]}{parts[p.failed_part].api}"
            else:
                name = CALL_NAMES_3[p.failed_call]
        else:
            name = CALL_NAMES[p.failed_call]
        return self.order[p.failed_unit], name, p.failed_status, p.failed_t_ns

    def ended(self) -> tuple[str, float, int]:
        """(unit, the time it reached, base-step time in ns) of the unit that ended the
        simulation (RUN_TERMINATED) or returned early (RUN_EARLY_RETURN)."""
        p = self._plan
        index = p.ended_unit if self.failure == RUN_TERMINATED else p.failed_unit
        return self.order[index], self._c_units[index].ended_t, p.failed_t_ns

    def failed_output(self) -> tuple[str, int, int]:
        """(unit, output index, end of its step in ns) of the first non-finite output."""
        p = self._plan
        return self.order[p.failed_unit], int(p.failed_output), int(p.failed_t_ns)
