"""The external-unit protocol, version 1 (docs/external.md): the datagrams a co-simulation
master and the client of an external unit exchange over UDP, as bytes. The master
(master/external.py) and the Python client (cosim/client.py) both use it; nothing here opens a
socket.

Every datagram is a 24-byte header, little-endian, then a payload that depends on its kind:

    offset  size  field
    0       4     magic    b"COSX"
    4       2     version  uint16, 1
    6       2     kind     uint16, one of the kinds below
    8       8     seq      uint64
    16      8     t_ns     int64, simulated time in ns

    kind       from     seq               t_ns             payload
    HELLO   1  master   session id (> 0)  start time       uint32 n_in, uint32 n_out, int64
                                                           step_ns, then the layout: one UTF-8
                                                           line per signal, "in|out NAME TYPE
                                                           UNIT" (UNIT "-" when none)
    WELCOME 2  client   the session id    the HELLO's      uint32 n_in, uint32 n_out (what the
                                                           client implements), optional UTF-8
                                                           name of the client
    INIT    3  master   0                 start time       n_in float64: the inputs at the start
    STEP    4  master   1, 2, 3, ...      the step's start n_in float64: the inputs at t_ns
    OUTPUT  5  client   the INIT's/STEP's the same         n_out float64: the outputs
    BYE     6  either   the session id    last time        UTF-8 reason
"""

from __future__ import annotations

import struct
import urllib.parse

MAGIC = b"COSX"
VERSION = 1
HELLO, WELCOME, INIT, STEP, OUTPUT, BYE = 1, 2, 3, 4, 5, 6
KIND_NAMES = {
    HELLO: "HELLO",
    WELCOME: "WELCOME",
    INIT: "INIT",
    STEP: "STEP",
    OUTPUT: "OUTPUT",
    BYE: "BYE",
}
HEADER = struct.Struct("<4sHHQq")  # magic, version, kind, seq, t_ns
COUNTS = struct.Struct("<II")  # n_in, n_out
STEP_NS = struct.Struct("<q")
MAX_DATAGRAM = 65507  # the largest UDP payload over IPv4
MAX_SIGNALS = (MAX_DATAGRAM - HEADER.size) // 8  # values in one datagram
TYPES = ("Real", "Integer", "Boolean")  # every value travels as a float64


class ProtocolError(ValueError):
    """A datagram that is not what the protocol says."""


def header(kind: int, seq: int, t_ns: int) -> bytes:
    return HEADER.pack(MAGIC, VERSION, kind, seq, t_ns)


def read_header(data) -> tuple[int, int, int]:
    """(kind, seq, t_ns) of a datagram; ProtocolError saying what is wrong with it."""
    if len(data) < HEADER.size:
        raise ProtocolError(
            f"a datagram of {len(data)} bytes, shorter than the {HEADER.size}-byte header"
        )
    magic, version, kind, seq, t_ns = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError(f"a datagram that does not start with {MAGIC!r} (got {magic!r})")
    if version != VERSION:
        raise ProtocolError(f"protocol version {version}; this side speaks version {VERSION}")
    if kind not in KIND_NAMES:
        raise ProtocolError(f"a datagram of unknown kind {kind}")
    return kind, seq, t_ns


def hello(session: int, t_ns: int, step_ns: int, inputs, outputs) -> bytes:
    """HELLO: ``inputs``, ``outputs``: (name, type, unit or None) in the order of the values."""
    lines = [f"in {n} {t} {u or '-'}" for n, t, u in inputs] + [
        f"out {n} {t} {u or '-'}" for n, t, u in outputs
    ]
    body = "".join(line + "\n" for line in lines).encode()
    data = (
        header(HELLO, session, t_ns)
        + COUNTS.pack(len(inputs), len(outputs))
        + STEP_NS.pack(step_ns)
        + body
    )
    if len(data) > MAX_DATAGRAM:
        raise ProtocolError(
            f"the layout needs a HELLO of {len(data)} bytes, more than a UDP "
            f"datagram holds ({MAX_DATAGRAM}); use shorter names or fewer "
            "signals"
        )
    return data


def read_hello(
    data,
) -> tuple[int, list[tuple[str, str, str | None]], list[tuple[str, str, str | None]]]:
    """(step_ns, inputs, outputs) of a HELLO datagram (its header already read)."""
    start = HEADER.size + COUNTS.size + STEP_NS.size
    if len(data) < start:
        raise ProtocolError(f"a HELLO of {len(data)} bytes; expected at least {start}")
    n_in, n_out = COUNTS.unpack_from(data, HEADER.size)
    (step_ns,) = STEP_NS.unpack_from(data, HEADER.size + COUNTS.size)
    try:
        lines = bytes(data[start:]).decode().splitlines()
    except UnicodeDecodeError:
        raise ProtocolError("a HELLO whose layout is not UTF-8 text") from None
    signals = {"in": [], "out": []}
    for line in lines:
        words = line.split(" ")
        if len(words) != 4 or words[0] not in signals or words[2] not in TYPES:
            raise ProtocolError(f"a HELLO layout line {line!r}; expected 'in|out NAME TYPE UNIT'")
        signals[words[0]].append((words[1], words[2], None if words[3] == "-" else words[3]))
    if (len(signals["in"]), len(signals["out"])) != (n_in, n_out):
        raise ProtocolError(
            f"a HELLO announcing {n_in} inputs and {n_out} outputs with "
            f"{len(signals['in'])} and {len(signals['out'])} layout lines"
        )
    return step_ns, signals["in"], signals["out"]


def welcome(session: int, t_ns: int, n_in: int, n_out: int, name: str = "") -> bytes:
    return header(WELCOME, session, t_ns) + COUNTS.pack(n_in, n_out) + name.encode()


def read_welcome(data) -> tuple[int, int, str]:
    """(n_in, n_out, client name) of a WELCOME datagram."""
    if len(data) < HEADER.size + COUNTS.size:
        raise ProtocolError(
            f"a WELCOME of {len(data)} bytes; expected at least {HEADER.size + COUNTS.size}"
        )
    n_in, n_out = COUNTS.unpack_from(data, HEADER.size)
    return n_in, n_out, bytes(data[HEADER.size + COUNTS.size :]).decode("utf-8", "replace")


def values_size(count: int) -> int:
    """Bytes of an INIT, STEP or OUTPUT datagram carrying ``count`` values."""
    return HEADER.size + 8 * count


def bye(session: int, t_ns: int, reason: str) -> bytes:
    return header(BYE, session, t_ns) + reason.encode()[: MAX_DATAGRAM - HEADER.size]


def read_bye(data) -> str:
    return bytes(data[HEADER.size :]).decode("utf-8", "replace")


def parse_address(text: str) -> tuple[str, int]:
    """(host, port) of ``udp://HOST:PORT`` (an IPv6 host in brackets); ValueError saying what
    was expected."""
    expected = "expected udp://HOST:PORT, e.g. udp://127.0.0.1:47000"
    parts = urllib.parse.urlsplit(text)
    if parts.scheme != "udp" or parts.path not in ("", "/") or parts.query or parts.fragment:
        raise ValueError(f"{text!r}: {expected}")
    try:
        port = parts.port
    except ValueError:
        raise ValueError(f"{text!r}: the port must be 1..65535; {expected}") from None
    if not parts.hostname or port is None or port == 0:
        raise ValueError(f"{text!r}: {expected}")
    return parts.hostname, port
