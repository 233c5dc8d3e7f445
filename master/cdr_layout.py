"""How a unit's outputs become one ROS 2 CDR message of its channel (docs/architecture.md,
MCAP contract): the ``ros2msg`` schema, which buffer value goes where, and the encoding, one
message at a time or a block of them in numpy.

Fields are grouped by base name (``q[1..6]`` -> ``float64[6] q``; an FMI 3.0 array's elements
``A[i,j]`` -> one field of its elements in row-major order) and sorted by their alignment, so
the fixed-size part has no padding: 8-byte fields (float64, int64, uint64) first, then 4-byte
(float32, int32, uint32), 2-byte (int16, uint16) and 1-byte (int8, uint8, bool) ones, then the
strings and the byte sequences (Binary: ``uint8[]``; an array of them: ``cosim/Bytes[n]``). A
unit with Real (float64) outputs only is the 4-byte header plus its doubles.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from master.fmi_types import FMI2_TYPES, FMI3_TYPES, FmiType
from master.mcap_writer import MESSAGE_HEAD_SIZE, message_record
from master.ros2msg import CDR_HEADER, SEPARATOR, field_name

# ROS 2 type -> (rank in the message, numpy dtype of the CDR value, its size)
ROS_FIXED = {
    "float64": (0, "<f8"),
    "int64": (1, "<i8"),
    "uint64": (2, "<u8"),
    "float32": (3, "<f4"),
    "int32": (4, "<i4"),
    "uint32": (5, "<u4"),
    "int16": (6, "<i2"),
    "uint16": (7, "<u2"),
    "int8": (8, "<i1"),
    "uint8": (9, "<u1"),
    "bool": (10, "<u1"),
}
RANK_STRING, RANK_BYTES = 11, 12
BYTES_TYPE = "cosim/Bytes"  # an element of an array of Binary values
BYTES_DEFINITION = SEPARATOR + f"MSG: {BYTES_TYPE}\nuint8[] data\n"
_INDEXED = re.compile(r"(.+)\[(\d+)\]")
_INDEXED_3 = re.compile(r"(.+)\[([\d,]+)\]")


@dataclass(frozen=True)
class Segment:
    """Consecutive fixed-size values of one ROS 2 type in a message (``start``, ``count`` in
    the field-ordered value vector); ``bits``: the buffer holds their 64 bits."""

    ros: str
    start: int
    count: int
    bits: bool = False

    @property
    def dtype(self) -> str:
        return ROS_FIXED[self.ros][1]

    @property
    def size(self) -> int:
        return np.dtype(self.dtype).itemsize * self.count

    def values(self, values: np.ndarray) -> np.ndarray:
        """Its values of ``values`` (..., n) (field order) as the CDR dtype."""
        part = values[..., self.start : self.start + self.count]
        if self.bits:
            return np.ascontiguousarray(part).view(self.dtype)
        if self.ros == "bool":
            return (part != 0).astype(self.dtype)
        return part.astype(self.dtype)


@dataclass
class ChannelLayout:
    """How a unit's outputs become one CDR message (see the module docstring)."""

    schema: str  # ros2msg text
    order: np.ndarray  # permutation of the numeric output vector into field order
    fields: dict[str, list[str]]  # field -> FMI variable names (for readers)
    segments: list[Segment] = field(default_factory=list)  # the fixed part, in order
    string_order: np.ndarray = None  # permutation of the String/Binary outputs into fields
    # per String/Binary field: (is Binary, number of values, whether a ROS array)
    object_fields: list[tuple[bool, int, bool]] = field(default_factory=list)

    @cached_property  # read per message: computed once (the layout does not change)
    def only_real(self) -> bool:
        return (
            len(self.segments) <= 1
            and all(s.ros == "float64" and not s.bits for s in self.segments)
            and not len(self.string_order)
        )

    @property
    def fixed_size(self) -> int:
        return sum(s.size for s in self.segments)

    def encode(self, outputs: np.ndarray, strings: list) -> bytes:
        """The CDR message of one step's outputs (``strings``: the String and Binary
        outputs, str and bytes)."""
        values = outputs[self.order]
        parts = [CDR_HEADER] + [s.values(values).tobytes() for s in self.segments]
        offset = self.fixed_size
        objects = [strings[k] for k in self.string_order.tolist()]
        at = 0
        for binary, count, _is_array in self.object_fields:
            for value in objects[at : at + count]:
                data = bytes(value) if binary else value.encode("utf-8") + b"\0"
                pad = -offset % 4
                parts += [b"\0" * pad, len(data).to_bytes(4, "little"), data]
                offset += pad + 4 + len(data)
            at += count
        return b"".join(parts)


def _info(type_, version: int) -> FmiType:
    if isinstance(type_, FmiType):
        return type_
    return (FMI2_TYPES if version == 2 else FMI3_TYPES).get(type_) or FMI3_TYPES[type_]


def _split(name: str, multi: bool) -> tuple[str, tuple[int, ...]]:
    """(base name, index) of an element name; (name, ()) for a scalar."""
    match = (_INDEXED_3 if multi else _INDEXED).fullmatch(name)
    if match is None:
        return name, ()
    return match.group(1), tuple(int(i) for i in match.group(2).split(","))


def channel_layout(
    output_names: list[str],
    types: list | None = None,
    string_names: list[str] = (),
    string_types: list | None = None,
    version: int = 2,
) -> ChannelLayout:
    """``output_names``: a unit's numeric outputs (buffer order), ``types`` their FMI types
    (names of FMI ``version``'s types, or :class:`master.fmi_types.FmiType`; all Real when
    None); ``string_names``: its String (and Binary, ``string_types``) outputs."""
    types = [_info(t, version) for t in (types or ["Real"] * len(output_names))]
    string_types = [_info(t, version) for t in (string_types or ["String"] * len(string_names))]
    multi = version == 3
    groups: dict[tuple[str, str], list] = {}
    entries = [(n, t, k) for k, (n, t) in enumerate(zip(output_names, types))] + [
        (n, t, k) for k, (n, t) in enumerate(zip(string_names, string_types))
    ]
    for name, info, position in entries:
        base, index = _split(name, multi)
        groups.setdefault((base, info.ros + ("#bits" if info.bits else "")), []).append(
            (index, position, name, info)
        )

    def rank(key):
        ros = key[1].split("#")[0]
        return (
            ROS_FIXED[ros][0]
            if ros in ROS_FIXED
            else (RANK_STRING if ros == "string" else RANK_BYTES)
        )

    lines, order, strings, fields, used = [], [], [], {}, set()
    segments: list[Segment] = []
    objects: list[tuple[bool, int, bool]] = []
    for key in sorted(groups, key=rank):
        base, ros_key = key
        members = sorted(groups[key])
        ros, bits = ros_key.split("#")[0], ros_key.endswith("#bits")
        fname = field_name(base)
        while fname in used:
            fname += "_"
        used.add(fname)
        fields[fname] = [m[2] for m in members]
        is_array = len(members) > 1 or bool(members[0][0])
        count = len(members)
        if ros in ROS_FIXED:
            start = len(order)
            order.extend(m[1] for m in members)
            last = segments[-1] if segments else None
            if last is not None and last.ros == ros and last.bits == bits:
                segments[-1] = Segment(ros, last.start, last.count + count, bits)
            else:
                segments.append(Segment(ros, start, count, bits))
            line_type = ros
        else:
            strings.extend(m[1] for m in members)
            binary = ros == "uint8[]"
            objects.append((binary, count, is_array))
            line_type = BYTES_TYPE if binary and is_array else ros
        if line_type == "uint8[]":
            lines.append(f"uint8[] {fname}")
        else:
            lines.append(f"{line_type}[{count}] {fname}" if is_array else f"{line_type} {fname}")
    schema = "\n".join(lines) + "\n"
    if any(binary and is_array for binary, _, is_array in objects):
        schema += BYTES_DEFINITION
    return ChannelLayout(
        schema,
        np.array(order, dtype=np.intp),
        fields,
        segments,
        np.array(strings, dtype=np.intp),
        objects,
    )


def cdr_records(
    channel_id: int,
    times: np.ndarray,
    values: np.ndarray,
    out: np.ndarray | None = None,
    segments: list[Segment] | None = None,
) -> np.ndarray:
    """Message records of CDR messages of fixed-size fields, one per row of ``values``
    (rows, n) in field order (``segments``: their types; all float64 when None), as the rows
    of a (rows, 35 + fixed size) uint8 array (``out`` if given, e.g. columns of a larger
    block): the bytes ``message_record`` makes."""
    rows, n = values.shape
    segments = segments if segments is not None else ([Segment("float64", 0, n)] if n else [])
    size = sum(s.size for s in segments)
    start = MESSAGE_HEAD_SIZE + len(CDR_HEADER)  # the values start here
    if out is None:
        out = np.empty((rows, start + size), dtype=np.uint8)
    head = message_record(channel_id, 0, CDR_HEADER + bytes(size))[:start]
    out[:, :start] = np.frombuffer(head, dtype=np.uint8)
    stamps = np.repeat(np.asarray(times, dtype="<u8")[:, None], 2, axis=1)  # log, publish
    out[:, 15:31] = stamps.view(np.uint8)
    at = start
    for segment in segments:
        width = segment.size
        if segment.ros == "float64" and not segment.bits:
            out[:, at : at + width].view("<f8")[...] = values[
                :, segment.start : segment.start + segment.count
            ]
        else:
            out[:, at : at + width].view(segment.dtype)[...] = segment.values(values)
        at += width
    return out
