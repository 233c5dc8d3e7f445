"""Clients of the external-unit protocol (support/external_protocol.py, docs/external.md) for the
tests, each in a thread of the test process: one that answers as the protocol says (the echo
law below) and ones that fail in the ways the master must handle.

The echo law, for inputs u and an output layout [y..., k]: y[i] = 2 u[i] + t (t the step's start
in s), k = the datagram's sequence number (0 for INIT).
"""

from __future__ import annotations

import socket
import threading
import time

import numpy as np

from support.external_protocol import (
    BYE,
    HEADER,
    HELLO,
    INIT,
    MAGIC,
    OUTPUT,
    STEP,
    VERSION,
    bye,
    read_header,
    read_hello,
    welcome,
)

NS = 1_000_000_000
BEHAVIOURS = (
    "echo",
    "silent",
    "late",
    "garbage",
    "short",
    "disorder",
    "close",
    "bye",
    "wrong_layout",
    "refuse",
)


def echo(seq: int, t_ns: int, inputs: np.ndarray, n_out: int) -> np.ndarray:
    """The echo law: y = 2 u + t for the first n_out - 1 outputs, then seq."""
    y = 2.0 * inputs[: n_out - 1] + t_ns / NS
    return np.concatenate([y, [float(seq)]])


class Client(threading.Thread):
    """Answers one run on 127.0.0.1 (``port``). ``behaviour`` (BEHAVIOURS) happens at step
    ``at`` (and, for "silent", every step after; for "late", every ``every``-th step from
    ``at`` on, whose reply comes ``delay_s`` late)."""

    def __init__(
        self,
        behaviour: str = "echo",
        at: int = 1,
        every: int = 1,
        delay_s: float = 0.0,
        idle_s: float = 60.0,
    ):
        super().__init__(daemon=True)
        assert behaviour in BEHAVIOURS
        self.behaviour, self.at, self.every, self.delay_s = behaviour, at, every, delay_s
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(idle_s)
        self.port = self.sock.getsockname()[1]
        self.address = f"udp://127.0.0.1:{self.port}"
        self.layout = None
        self.late_steps: list[int] = []  # the steps whose reply was sent late
        self.byes: list[str] = []  # the master's BYE reasons
        self.steps = 0

    def run(self) -> None:
        try:
            self._serve()
        except (OSError, socket.timeout):
            pass
        finally:
            self.sock.close()

    def _serve(self) -> None:
        while True:
            data, peer = self.sock.recvfrom(65536)
            kind, seq, t_ns = read_header(data)
            if kind == HELLO:
                if self.behaviour == "refuse":
                    self.sock.sendto(bye(seq, t_ns, "not this layout"), peer)
                    return
                _, inputs, outputs = read_hello(data)
                self.layout = (inputs, outputs)
                n_out = len(outputs) + (self.behaviour == "wrong_layout")
                self.sock.sendto(welcome(seq, t_ns, len(inputs), n_out, "test client"), peer)
            elif kind == BYE:
                self.byes.append(data[HEADER.size :].decode())
                return
            elif kind in (INIT, STEP):
                self.steps += 1
                if self._answer(kind, seq, t_ns, data, peer) is False:
                    return

    def _reply(self, seq: int, t_ns: int, values) -> bytes:
        return (
            HEADER.pack(MAGIC, VERSION, OUTPUT, seq, t_ns)
            + np.asarray(values, dtype="<f8").tobytes()
        )

    def _answer(self, kind, seq, t_ns, data, peer):
        inputs = np.frombuffer(data, dtype="<f8", offset=HEADER.size)
        reply = self._reply(seq, t_ns, echo(seq, t_ns, inputs, len(self.layout[1])))
        due = kind == STEP and seq >= self.at
        if self.behaviour == "close" and kind == STEP and seq == self.at:
            return False  # it leaves without a reply: the port is shut from now on
        if not due or self.behaviour == "echo":
            self.sock.sendto(reply, peer)
        elif self.behaviour == "silent":
            pass
        elif self.behaviour == "late":
            if (seq - self.at) % self.every:
                self.sock.sendto(reply, peer)
            else:
                self.late_steps.append(seq)
                threading.Timer(self.delay_s, self._send_late, (reply, peer)).start()
        elif seq > self.at:  # after the one fault the master stops the run
            self.sock.sendto(reply, peer)
        elif self.behaviour == "garbage":
            self.sock.sendto(b"not a datagram of the protocol at all", peer)
        elif self.behaviour == "short":
            self.sock.sendto(reply[:-8], peer)
        elif self.behaviour == "disorder":
            self.sock.sendto(
                self._reply(seq + 1, t_ns, np.frombuffer(reply, dtype="<f8", offset=HEADER.size)),
                peer,
            )
        elif self.behaviour == "bye":
            self.sock.sendto(bye(0, t_ns, "the client was told to stop"), peer)
        return True

    def _send_late(self, reply: bytes, peer) -> None:
        try:
            self.sock.sendto(reply, peer)
        except OSError:  # the run has ended and the socket is closed
            pass


def started(behaviour: str = "echo", **kwargs) -> Client:
    client = Client(behaviour, **kwargs)
    client.start()
    time.sleep(0.01)
    return client
