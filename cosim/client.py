"""The client side of the master's external units (docs/external.md): a controller - or any unit
- in Python closes the loop of a scenario in a few lines::

    from cosim.client import serve

    def controller(layout):                       # at the start of each run
        q, qd = layout.input("q_meas"), layout.input("qd_meas")

        def step(t, u):                           # the inputs at t -> the outputs
            return -100.0 * u[q] - 20.0 * u[qd]   # one value per declared output
        return step

    serve("udp://127.0.0.1:47000", controller)    # answers one run, until its BYE

``controller(layout)`` is called when a run's HELLO comes and returns ``step(t, inputs)``;
``step`` is called first with the inputs at the start (the INIT: the unit's initial outputs),
then once per step of the unit with the step's start time and the inputs at it, and returns
the outputs over that step (anything numpy flattens to one float per output). ``inputs`` is a
float64 array in the layout's order (Integers and Booleans as exact doubles). A controller that
cannot serve a layout raises ValueError: the master is told why (a BYE) and refuses the run.
"""

from __future__ import annotations

import socket
import sys
from dataclasses import dataclass

import numpy as np

from support.external_protocol import (
    BYE,
    HEADER,
    HELLO,
    INIT,
    MAGIC,
    MAX_DATAGRAM,
    OUTPUT,
    STEP,
    VERSION,
    ProtocolError,
    bye,
    parse_address,
    read_header,
    read_hello,
    values_size,
    welcome,
)

NS = 1_000_000_000


@dataclass(frozen=True)
class Layout:
    """What a run's HELLO announced: the unit's step, the start time and its signals in the
    order of the values, (name, type, unit of measure or None) each."""

    step_s: float
    t0_s: float
    inputs: tuple[tuple[str, str, str | None], ...]
    outputs: tuple[tuple[str, str, str | None], ...]

    def input(self, name: str):
        """Where ``name`` (a scalar, or an array's base name) sits in the inputs: an int or a
        slice; KeyError when the layout has no such input."""
        return _position([n for n, _, _ in self.inputs], name, "input")

    def output(self, name: str):
        return _position([n for n, _, _ in self.outputs], name, "output")

    def has(self, name: str) -> bool:
        names = [n for n, _, _ in self.inputs + self.outputs]
        return name in names or f"{name}[1]" in names


def _position(names: list[str], name: str, what: str):
    if name in names:
        return names.index(name)
    members = [i for i, n in enumerate(names) if n.startswith(name + "[")]
    if not members or members != list(range(members[0], members[0] + len(members))):
        raise KeyError(f"the layout has no {what} {name!r} (it has {', '.join(names)})")
    return slice(members[0], members[-1] + 1)


class _Session:
    def __init__(self, session: int, peer, layout: Layout, step):
        self.id, self.peer, self.layout, self.step = session, peer, layout, step
        self.reply = bytearray(values_size(len(layout.outputs)))
        self.values = np.frombuffer(self.reply, dtype="<f8", offset=HEADER.size)


def serve(address, controller, runs: int | None = 1, name: str = "cosim.client", log=None) -> int:
    """Answer the master at ``address`` (``udp://HOST:PORT`` or a port on 127.0.0.1) for
    ``runs`` runs (None: until stopped); returns the runs served to their end. ``log(text)``:
    where notes go (stderr)."""
    log = log or (lambda text: print(f"{name}: {text}", file=sys.stderr, flush=True))
    host, port = (
        ("127.0.0.1", int(address))
        if isinstance(address, int) or str(address).isdigit()
        else parse_address(address)
    )
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    served, session = 0, None
    with socket.socket(family, socket.SOCK_DGRAM) as sock:
        sock.bind((host, port))
        buffer = bytearray(MAX_DATAGRAM + 1)
        while runs is None or served < runs:
            size, peer = sock.recvfrom_into(buffer)
            data = memoryview(buffer)[:size]
            try:
                kind, seq, t_ns = read_header(data)
            except ProtocolError as exc:
                log(f"ignored from {peer}: {exc}")
                continue
            if kind == HELLO:
                session = _hello(sock, data, seq, t_ns, peer, session, controller, name, log)
            elif session is None or peer != session.peer:
                log(f"ignored a datagram of kind {kind} from {peer}: no run is open with it")
            elif kind in (INIT, STEP):
                _answer(sock, session, data, kind, seq, t_ns)
            elif kind == BYE:
                served += 1
                session = None
    return served


def _hello(sock, data, seq, t_ns, peer, session, controller, name, log):
    """A run starts (or its HELLO came again): the controller's step function, WELCOME."""
    if session is not None and session.id == seq and session.peer == peer:
        sock.sendto(
            welcome(seq, t_ns, len(session.layout.inputs), len(session.layout.outputs), name), peer
        )
        return session
    try:
        step_ns, inputs, outputs = read_hello(data)
        layout = Layout(step_ns / NS, t_ns / NS, tuple(inputs), tuple(outputs))
        step = controller(layout)
    except (ProtocolError, ValueError, KeyError) as exc:
        reason = str(exc.args[0]) if isinstance(exc, KeyError) else str(exc)
        log(f"refused the run of {peer}: {reason}")
        sock.sendto(bye(seq, t_ns, f"{name} cannot serve this layout: {reason}"), peer)
        return None
    log(f"a run from {peer}: {len(inputs)} inputs, {len(outputs)} outputs, step {step_ns / NS:g} s")
    sock.sendto(welcome(seq, t_ns, len(inputs), len(outputs), name), peer)
    return _Session(seq, peer, layout, step)


def _answer(sock, session: _Session, data, kind: int, seq: int, t_ns: int) -> None:
    """The OUTPUT of an INIT or STEP: the controller's outputs at the datagram's time."""
    layout = session.layout
    if len(data) != values_size(len(layout.inputs)):
        reason = (
            f"a datagram of {len(data)} bytes for {len(layout.inputs)} inputs; expected "
            f"{values_size(len(layout.inputs))}"
        )
        sock.sendto(bye(session.id, t_ns, reason), session.peer)
        raise ProtocolError(reason)
    inputs = np.frombuffer(data, dtype="<f8", offset=HEADER.size)
    try:
        outputs = np.asarray(session.step(t_ns / NS, inputs), dtype=float).ravel()
        if outputs.size != len(layout.outputs):
            raise ValueError(
                f"the controller gave {outputs.size} outputs; the layout has {len(layout.outputs)}"
            )
    except Exception as exc:
        sock.sendto(
            bye(
                session.id,
                t_ns,
                f"the controller failed at t = {t_ns / NS:.9g} s: {type(exc).__name__}: {exc}",
            ),
            session.peer,
        )
        raise
    HEADER.pack_into(session.reply, 0, MAGIC, VERSION, OUTPUT, seq, t_ns)
    session.values[:] = outputs
    sock.sendto(session.reply, session.peer)
