"""External units (docs/external.md): a unit of a scenario that is a process behind a UDP socket
- a controller in C++ or Python, a PLC runtime, a ROS 2 node - instead of an FMU.

- The scenario declares its signals (``interface:``), so connections, types and units of
  measure are checked as for an FMU (:class:`ExternalDescription`: the declared signals as FMI
  variables; no direct feedthrough, its outputs change at its steps; its initial outputs
  depend on every input).
- :class:`ExternalUnit` runs it, with the calls the scheduler makes on an FMU
  (master.fmu.FmuUnit), over the protocol of support/external_protocol.py: instantiation sends
  HELLO with the signal layout until the client answers WELCOME (up to ``connect_timeout``);
  leaving initialization sends INIT with the inputs at the start and takes the initial outputs
  from the reply; each step sends STEP with the step's start time and inputs and takes the
  outputs from the reply, waiting up to ``timeout`` for it (lock-step); terminate sends BYE.
- A reply that has not come within ``timeout`` is a miss: ``on_miss`` holds the last outputs,
  puts out the declared safe values, or stops the run. The unit's Boolean output ``missed`` is 1
  at each step whose outputs did not come from the client (recorded with its other outputs);
  :meth:`ExternalUnit.statistics` counts the misses and the round trips. A reply to a missed
  step that comes later is dropped (counted as a late reply).
- A client that is gone (its host refuses the datagrams: nothing listens there), says BYE,
  sends what is not the protocol, a reply of the wrong size, or a reply out of order stops the
  run with an error naming the unit, the step and the time.
- The compiled stepping loop (master/_stepper.c) steps it as it steps an FMU: its fmi2DoStep is
  a ctypes callback into :meth:`ExternalUnit.do_step`, and it has no inputs or outputs for the
  loop's fmi2SetReal/fmi2GetReal (the exchange moves every value), so the FMUs of the system
  still step in C.
"""

from __future__ import annotations

import ctypes
import json
import secrets
import socket
import sys
import threading
import time
from collections import deque

import numpy as np

from master.distribution import Distribution
from master.fmu import LogRecord, UnitDescription, Variable
from master.observer import Observer
from master.scenario import MISSED
from support.external_protocol import (
    BYE,
    HEADER,
    INIT,
    KIND_NAMES,
    MAGIC,
    MAX_DATAGRAM,
    OUTPUT,
    STEP,
    VERSION,
    WELCOME,
    ProtocolError,
    bye,
    hello,
    parse_address,
    read_bye,
    read_header,
    read_welcome,
    values_size,
)

NS = 1_000_000_000
LOCKSTEP_TIMEOUT_S = 10.0  # the default timeout of a run that is not paced
HELLO_EVERY_S = 0.1  # HELLO is sent again this often until the client answers
POLL_S = 0.05  # a wait looks at a stop request (Ctrl-C) this often
ANNOUNCE_AFTER_S = 1.0  # say that the master waits for the client after this long
MISSED_KEPT = 4096  # missed steps whose late replies are recognised as such


class ExternalUnitError(RuntimeError):
    """The external unit's client failed the protocol, or the policy stopped the run."""

    def __init__(self, message: str, unit: str, t: float | None):
        self.unit, self.t = unit, t
        super().__init__(message)


def _scalars(name: str, size: int) -> list[str]:
    return [name] if size == 1 else [f"{name}[{i}]" for i in range(1, size + 1)]


class ExternalDescription(UnitDescription):
    """An external unit's declared signals as FMI variables (value references in the order its
    datagrams carry them: the inputs, then the outputs, then ``missed``)."""

    def __init__(self, instance: str, config):
        self.instance, self.config = instance, config
        self.address = config.external
        self.host, self.port = parse_address(config.external)
        self.label = config.external
        self.model_name = f"external_{instance}"
        self.guid = f"external:{config.external}"
        self.default_step = None
        self.variable_step, self.only_once, self.needs_tool = True, False, False
        self.log_categories: list[str] = []
        self.wire_inputs: list[tuple[str, str, str | None]] = []  # (name, type, unit)
        self.wire_outputs: list[tuple[str, str, str | None]] = []
        safe: list[float] = []
        self.variables: dict[str, Variable] = {}
        for causality, signals, wire in (
            ("input", config.interface.inputs, self.wire_inputs),
            ("output", config.interface.outputs, self.wire_outputs),
        ):
            for base, signal in signals.items():
                names = _scalars(base, signal.size)
                for name in names:
                    self._add(name, signal.type, causality, signal.unit)
                    wire.append((name, signal.type, signal.unit))
                if causality == "output":
                    value = signal.safe
                    safe += value if isinstance(value, list) else [value] * len(names)
        self._add(
            MISSED,
            "Boolean",
            "output",
            None,
            "1 at a step whose reply was missed (its outputs are on_miss's)",
        )
        self.safe = np.array(safe, dtype=float)
        inputs = {name for name, _, _ in self.wire_inputs}
        self.direct = {name: set() for name, v in self.variables.items() if v.causality == "output"}
        self.initial_deps = {name: set(inputs) for name, _, _ in self.wire_outputs}

    def _add(
        self, name: str, type_: str, causality: str, unit: str | None, description: str = ""
    ) -> None:
        start = "false" if type_ == "Boolean" else "0"
        self.variables[name] = Variable(
            name,
            len(self.variables),
            type_,
            causality,
            "discrete",
            unit,
            start,
            description or f"{causality} of the external unit {self.instance}",
        )

    def metadata(self) -> dict:
        config = self.config
        return {
            "external": self.address,
            "protocol_version": VERSION,
            "timeout_s": config.timeout,
            "connect_timeout_s": config.connect_timeout,
            "on_miss": config.on_miss,
            "inputs": [n for n, _, _ in self.wire_inputs],
            "outputs": [n for n, _, _ in self.wire_outputs],
        }


_DO_STEP = ctypes.CFUNCTYPE(
    ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int
)
_VALUES = ctypes.CFUNCTYPE(
    ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p
)


class ExternalUnit:
    """A running external unit: the calls of master.fmu.FmuUnit the scheduler makes, over UDP.

    ``speed``: the run's pace (None: lock-step, not paced); it sets the default timeout, the
    unit's step of wall time at that speed. ``warn(text)``: where the first miss is said."""

    fmi_version = 2  # the loops step it as an FMI 2.0 unit (its fmi2DoStep is the exchange)
    native_ok = True  # the C loop can step it (through that callback)
    n_float_out = 0  # the C loop moves none of its values (the exchange checks them)
    string_input_names: tuple[str, ...] = ()  # numbers only cross the socket
    string_inputs: tuple[str, ...] = ()
    event_mode = False  # no FMI 3.0 Event Mode, no clocks
    next_event_s = None

    def __init__(
        self, description: ExternalDescription, instance: str, speed: float | None = None, warn=None
    ):
        self.desc, self.instance = description, instance
        config = description.config
        self.step_s = config.step
        self.paced = speed is not None
        self.timeout_s = float(
            config.timeout or (config.step / speed if self.paced else LOCKSTEP_TIMEOUT_S)
        )
        self.policy = config.on_miss
        self.messages: deque[str] = deque(maxlen=50)
        self.log: list[LogRecord] = []  # the recorder writes them on /log
        self.t = 0.0
        self.time_source = lambda: self.t
        self.warn = warn or (lambda text: print(text, file=sys.stderr, flush=True))
        self._sock: socket.socket | None = None
        self._session = 0
        self._seq = 0
        self._t0_ns = 0
        self._cancel = threading.Event()
        self._failure: BaseException | None = None
        self._missed_order: deque[int] = deque()
        self._missed_seqs: set[int] = set()
        self._callbacks = None
        self.misses = 0
        self.late_replies = 0
        self.miss_times_s: tuple[float, float] | None = None  # first and last
        self.round_trip = Distribution()
        self.string_output_names: list[str] = []
        self.string_input_names: list[str] = []
        self.string_outputs: list[str] = []
        self.string_inputs: list[str] = []
        self.has_strings = False
        # the compiled loop moves nothing through fmi2SetReal/GetReal of this unit
        self.n_real_in = self.n_real_out = 0

    # ---- errors -------------------------------------------------------------------------------

    def _error(self, what: str, t_ns: int | None) -> ExternalUnitError:
        when = f" at t = {t_ns / NS:.9g} s" if t_ns is not None else ""
        return ExternalUnitError(
            f"{self.instance} (external, {self.desc.address}){when}: {what}",
            self.instance,
            None if t_ns is None else t_ns / NS,
        )

    def raise_status(self, function: str, status: int) -> None:
        """The error of a call the compiled loop made (its callback kept it)."""
        failure, self._failure = self._failure, None
        if failure is not None:
            raise failure
        raise self._error(f"{function} failed with status {status}", None)

    # ---- lifecycle ----------------------------------------------------------------------------

    def instantiate(self, logging_on: bool = False, categories=()) -> None:
        """Open the socket and shake hands: HELLO until the client's WELCOME."""
        host, port = self.desc.host, self.desc.port
        try:
            family, kind, proto, _, address = socket.getaddrinfo(
                host, port, type=socket.SOCK_DGRAM
            )[0]
            self._sock = socket.socket(family, kind, proto)
            self._sock.connect(address)  # its replies only; ICMP errors are reported
        except OSError as exc:
            raise self._error(f"cannot reach {host}:{port}: {exc.strerror or exc}", None) from None
        self._session = secrets.randbits(63) | 1
        self._handshake()

    @property
    def instantiated(self) -> bool:
        return self._sock is not None

    def setup_experiment(self, t_start: float, t_stop: float | None) -> None:
        self.t = t_start
        self._t0_ns = round(t_start * NS)

    def enter_initialization_mode(self) -> None:
        pass

    def exit_initialization_mode(self) -> None:
        """INIT: the inputs at the start; the reply holds the initial outputs."""
        values = self._exchange(INIT, 0, self._t0_ns, self.desc.config.connect_timeout)
        if values is None:
            raise self._error(
                "no reply to INIT (the inputs at the start) within "
                f"connect_timeout = {self.desc.config.connect_timeout:g} s",
                self._t0_ns,
            )
        self.outputs[self._out_at] = values

    def set_value(self, name: str, value) -> None:
        """An input's value (the next STEP sends it); an external unit has no parameters."""
        self.inputs[self.input_names.index(name)] = float(value)

    def cancel(self) -> None:
        """Stop waiting (Ctrl-C): the wait in progress raises KeyboardInterrupt."""
        self._cancel.set()

    def terminate(self) -> None:
        if self._sock is not None:
            try:
                self._sock.send(
                    bye(self._session, round(self.t * NS), f"the run ended at t = {self.t:.9g} s")
                )
            except OSError:
                pass  # the client is gone already

    def free(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    # ---- values -------------------------------------------------------------------------------

    def prepare_io(self, outputs, inputs, string_outputs=(), string_inputs=()) -> None:
        """The scheduler's buffers (numeric order) and the datagrams' order of the values."""
        self.output_names, self.input_names = list(outputs), list(inputs)
        self.outputs = np.zeros(len(outputs))
        self.inputs = np.zeros(len(inputs))
        self._in_from = np.array(
            [self.input_names.index(n) for n, _, _ in self.desc.wire_inputs], dtype=np.intp
        )
        self._out_at = np.array(
            [self.output_names.index(n) for n, _, _ in self.desc.wire_outputs], dtype=np.intp
        )
        self._missed_at = self.output_names.index(MISSED)
        self._send = bytearray(values_size(len(self._in_from)))
        self._send_values = np.frombuffer(self._send, dtype="<f8", offset=HEADER.size)
        self._receive = bytearray(MAX_DATAGRAM + 1)
        self._reply_size = values_size(len(self._out_at))
        self._reply_values = np.frombuffer(
            self._receive, dtype="<f8", count=len(self._out_at), offset=HEADER.size
        )

    def read_outputs(self, real_positions) -> None:
        pass  # every output comes with each reply

    def set_inputs(self) -> None:
        pass  # the next datagram takes them from the buffer

    def get_outputs(self) -> np.ndarray:
        return self.outputs

    def do_step(self, t: float, h: float) -> None:
        """One STEP: the inputs at t out, the outputs of [t, t + h] back (or on_miss's)."""
        self.t = t
        t_ns = round(t * NS)
        self._seq += 1
        values = self._exchange(STEP, self._seq, t_ns, self.timeout_s)
        if values is None:
            self._on_miss(self._seq, t_ns)
        else:
            self.outputs[self._out_at] = values
            self.outputs[self._missed_at] = 0.0
        self.t = t + h

    # ---- the exchange -------------------------------------------------------------------------

    def _handshake(self) -> None:
        config = self.desc.config
        datagram = hello(
            self._session,
            self._t0_ns,
            round(config.step * NS),
            self.desc.wire_inputs,
            self.desc.wire_outputs,
        )
        start = time.monotonic()
        announced = False
        while True:
            waited = time.monotonic() - start
            if waited >= config.connect_timeout:
                raise self._error(
                    f"no client answered within connect_timeout = "
                    f"{config.connect_timeout:g} s; start it first "
                    "(docs/external.md)",
                    None,
                )
            if waited >= ANNOUNCE_AFTER_S and not announced:
                announced = True
                self.warn(
                    f"cosim run: waiting for the client of {self.instance} at "
                    f"{self.desc.address} (up to {config.connect_timeout:g} s)"
                )
            try:
                self._sock.send(datagram)
            except ConnectionRefusedError:
                pass  # nothing listens there yet
            answer = self._wait(
                min(HELLO_EVERY_S, config.connect_timeout - waited), refused_ok=True
            )
            if answer is None:
                continue
            data, kind, seq = answer
            if kind == BYE:
                raise self._error(f"the client refused the run: {read_bye(data)}", None)
            if kind != WELCOME or seq != self._session:
                continue  # not an answer to this run's HELLO
            self._check_welcome(data)
            return

    def _check_welcome(self, data) -> None:
        try:
            n_in, n_out, name = read_welcome(data)
        except ProtocolError as exc:
            raise self._error(f"the client sent {exc}", None) from None
        expected = (len(self.desc.wire_inputs), len(self.desc.wire_outputs))
        if (n_in, n_out) != expected:
            raise self._error(
                f"the client {name + ' ' if name else ''}takes {n_in} inputs "
                f"and gives {n_out} outputs; the scenario declares {expected[0]} "
                f"and {expected[1]}",
                None,
            )

    def _socket_error(self, exc: OSError, doing: str, t_ns: int | None):
        """The error of a failed ``doing`` (sending, receiving): a refused datagram says the
        client is gone."""
        if isinstance(exc, ConnectionRefusedError):
            return self._error(
                "the client is gone: its host refuses the datagrams "
                "(nothing listens at that port any more)",
                t_ns,
            )
        return self._error(f"{doing} failed: {exc.strerror or exc}", t_ns)

    def _wait(self, timeout_s: float, refused_ok: bool = False, t_ns: int | None = None):
        """The next datagram within ``timeout_s`` as (bytes, kind, seq), None without one."""
        deadline = time.perf_counter() + timeout_s
        while True:
            if self._cancel.is_set():
                raise KeyboardInterrupt
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                return None
            self._sock.settimeout(min(remaining, POLL_S))
            try:
                size = self._sock.recv_into(self._receive)
            except socket.timeout:
                continue
            except OSError as exc:
                if refused_ok and isinstance(exc, ConnectionRefusedError):
                    # nothing listens yet: wait out the slot
                    if self._cancel.wait(max(deadline - time.perf_counter(), 0.0)):
                        raise KeyboardInterrupt from None
                    return None
                raise self._socket_error(exc, "receiving", t_ns) from None
            data = memoryview(self._receive)[:size]
            try:
                kind, seq, _ = read_header(data)
            except ProtocolError as exc:
                raise self._error(f"the client sent {exc}", t_ns) from None
            return data, kind, seq

    def _exchange(self, kind: int, seq: int, t_ns: int, timeout_s: float):
        """Send INIT or STEP ``seq`` with the inputs; the reply's values, None when none came
        within ``timeout_s``."""
        HEADER.pack_into(self._send, 0, MAGIC, VERSION, kind, seq, t_ns)
        self._send_values[:] = self.inputs[self._in_from]
        sent = time.perf_counter()
        try:
            self._sock.send(self._send)
        except OSError as exc:
            raise self._socket_error(exc, "sending", t_ns) from None
        while True:
            answer = self._wait(timeout_s - (time.perf_counter() - sent), t_ns=t_ns)
            if answer is None:
                return None
            if self._is_reply(answer, seq, t_ns):
                self.round_trip.add_one(time.perf_counter() - sent)
                return self._reply_values

    def _is_reply(self, answer, seq: int, t_ns: int) -> bool:
        """Whether a datagram is the OUTPUT of ``seq``; False for a late reply to a missed
        step (dropped) or a repeated WELCOME; ExternalUnitError for anything else."""
        data, kind, got = answer
        what = "INIT" if seq == 0 else f"step {seq}"
        if kind == BYE:
            raise self._error(
                f"the client closed the session while {what} was due: {read_bye(data)!r}", t_ns
            )
        if kind == WELCOME and got == self._session:
            return False  # it answered a HELLO that was sent twice
        if kind != OUTPUT:
            raise self._error(
                f"the client sent {KIND_NAMES[kind]} where the OUTPUT of {what} was due", t_ns
            )
        if got != seq:
            if got in self._missed_seqs:
                self.late_replies += 1
                return False
            raise self._error(
                f"the client replied out of order: an OUTPUT for step {got} "
                f"where the OUTPUT of {what} was due",
                t_ns,
            )
        if len(data) != self._reply_size:
            raise self._error(
                f"the client's OUTPUT of {what} has {len(data)} bytes; expected "
                f"{self._reply_size} (the {HEADER.size}-byte header and "
                f"{len(self._out_at)} float64 outputs)",
                t_ns,
            )
        echoed = HEADER.unpack_from(data)[4]
        if echoed != t_ns:
            raise self._error(
                f"the client's OUTPUT of {what} says t_ns = {echoed}; expected {t_ns} (the step's)",
                t_ns,
            )
        return True

    def _on_miss(self, seq: int, t_ns: int) -> None:
        self.misses += 1
        t_s = t_ns / NS
        self.miss_times_s = (self.miss_times_s or (t_s, t_s))[0], t_s
        self._missed_order.append(seq)
        self._missed_seqs.add(seq)
        if len(self._missed_order) > MISSED_KEPT:
            self._missed_seqs.discard(self._missed_order.popleft())
        wait = f"no reply to step {seq} within the timeout of {self.timeout_s * 1e3:g} ms"
        if self.policy == "stop":
            raise self._error(f"{wait} (on_miss: stop)", t_ns)
        if self.policy == "safe":
            self.outputs[self._out_at] = self.desc.safe
        self.outputs[self._missed_at] = 1.0
        if self.misses == 1:
            action = (
                "its outputs held" if self.policy == "hold" else "its outputs at their safe values"
            )
            text = f"{wait}: {action} (on_miss: {self.policy}); each miss is counted"
            self.log.append(LogRecord(t_s, 1, "external", text))
            self.warn(f"cosim run: {self.instance} at t = {t_s:.9g} s: {text}")

    # ---- what the compiled loop (master/stepper.py) is handed -------------------------------

    def _do_step_c(self, component, t, h, no_prior) -> int:
        try:
            self.do_step(t, h)
            return 0
        except BaseException as exc:  # noqa: BLE001 - handed back through raise_status
            self._failure = exc
            return 3  # fmi2Error

    def set_parameters(self, values: dict) -> None:
        """Every parameter value (scalar name -> value) before the start."""
        for name, value in values.items():
            self.set_value(name, value)

    def initial_refresh(self) -> bool:
        """Nothing: without direct feedthrough its initial outputs are INIT's reply. False (it
        does not end the simulation)."""
        return False

    def status_functions(self) -> tuple:
        """No fmi2GetBooleanStatus/RealStatus: its step never returns fmi2Discard."""
        return None, None

    def raw_functions(self) -> dict:
        if self._callbacks is None:
            nothing = _VALUES(lambda *args: 0)
            self._callbacks = {
                "fmi2DoStep": _DO_STEP(self._do_step_c),
                "fmi2SetReal": nothing,
                "fmi2GetReal": nothing,
            }
        return self._callbacks

    def component_address(self) -> int:
        return id(self)  # handed back to the callbacks, which do not look at it

    def input_vrs(self):
        return (ctypes.c_uint * max(len(self.inputs), 1))()

    def output_vrs(self):
        return (ctypes.c_uint * max(len(self.outputs), 1))()

    def read_vrs(self):
        return (ctypes.c_uint * 1)(), None, 0, None

    def integer_parts(self) -> list:
        return []

    # ---- what the run reports -----------------------------------------------------------------

    def statistics(self) -> dict:
        """Steps exchanged, misses (and when), late replies, round trips (s)."""
        rt = self.round_trip
        first, last = self.miss_times_s or (None, None)
        return {
            "address": self.desc.address,
            "paced": self.paced,
            "steps": self._seq,
            "timeout_s": self.timeout_s,
            "on_miss": self.policy,
            "misses": self.misses,
            "first_miss_t_s": first,
            "last_miss_t_s": last,
            "late_replies": self.late_replies,
            "round_trips": rt.count,
            "round_trip_median_s": rt.median(),
            "round_trip_p99_s": rt.percentile(99),
            "round_trip_max_s": rt.max,
        }


class ExternalNotes(Observer):
    """Observer (before the recorder): the external units' statistics go into the recording's
    metadata as ``external`` (unit -> JSON)."""

    def __init__(self, units: dict):
        self.units = units

    def on_finish(self, sim, error) -> None:
        sim.notes["external"] = {
            name: json.dumps(unit.statistics()) for name, unit in self.units.items()
        }
