"""The FMI variable types the master moves, FMI 2.0's and FMI 3.0's, in one table: how a value
of each is held in a unit's double buffer, which ROS 2 type records it, its range, and which
types connect.

A unit's numeric values sit in one double buffer (``numeric_order``): every type whose values
a double holds exactly is held as that number (Float32, all integers up to 32 bits, Booleans
as 0/1, Enumerations); Int64 and UInt64 values are held as their 64 bits (``BITS``: the
buffer's 8 bytes are the integer's, moved unchanged, never read as a double). Strings and
Binary values are Python objects (str, bytes) beside the buffer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FLOAT32_MAX = float(np.finfo(np.float32).max)


@dataclass(frozen=True)
class FmiType:
    name: str
    ros: str  # the ROS 2 field type of a recording
    rank: int  # position of its group in a unit's double buffer (numeric types)
    low: float | int | None = None  # the values the type holds (integers), None: any
    high: float | int | None = None
    bits: bool = False  # held as its 64 bits in the double buffer
    numeric: bool = True  # in the double buffer (False: Strings, Binary, Clocks)
    api: str = ""  # the FMI function suffix that moves it (fmi2GetInteger, fmi3GetInt64)


def _int(name: str, bits: int, signed: bool, rank: int, api: str | None = None) -> FmiType:
    low, high = (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if signed else (0, 2**bits - 1)
    return FmiType(name, name.lower(), rank, low, high, bits == 64, True, api or name)


FMI2_TYPES = {
    # ranks: Reals, then Integers and Enumerations together (both fmi2Integer), Booleans
    "Real": FmiType("Real", "float64", 0, api="Real"),
    "Integer": FmiType("Integer", "int32", 6, -(2**31), 2**31 - 1, api="Integer"),
    "Enumeration": FmiType("Enumeration", "int32", 6, -(2**31), 2**31 - 1, api="Integer"),
    "Boolean": FmiType("Boolean", "bool", 9, api="Boolean"),
    "String": FmiType("String", "string", 12, numeric=False, api="String"),
}
FMI3_TYPES = {
    # ranks: one group per FMI function that moves it, the 64-bit integers last
    "Float64": FmiType("Float64", "float64", 0, api="Float64"),
    "Float32": FmiType("Float32", "float32", 1, -FLOAT32_MAX, FLOAT32_MAX, api="Float32"),
    "Int8": _int("Int8", 8, True, 2),
    "UInt8": _int("UInt8", 8, False, 3),
    "Int16": _int("Int16", 16, True, 4),
    "UInt16": _int("UInt16", 16, False, 5),
    "Int32": _int("Int32", 32, True, 6),
    "UInt32": _int("UInt32", 32, False, 7),
    # an FMI 3.0 Enumeration moves through fmi3Get/SetInt64; its items' values are held as
    # numbers (master.fmi3 refuses an item beyond 2**53)
    "Enumeration": FmiType("Enumeration", "int64", 8, -(2**63), 2**63 - 1, api="Int64"),
    "Boolean": FmiType("Boolean", "bool", 9, api="Boolean"),
    "Int64": _int("Int64", 64, True, 10),
    "UInt64": _int("UInt64", 64, False, 11),
    "String": FmiType("String", "string", 12, numeric=False, api="String"),
    "Binary": FmiType("Binary", "uint8[]", 13, numeric=False, api="Binary"),
    "Clock": FmiType("Clock", "bool", 14, numeric=False, api="Clock"),
}
FLOATS = ("Real", "Float64", "Float32")
# the types whose values are integers, FMI 2.0's and 3.0's (Enumerations among them)
INTEGERS = ("Integer", "Enumeration", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32")
INTEGERS += ("Int64", "UInt64")
# FMI 2.0's types as FMI 3.0 names them: what a connection between the two compares
SAME_AS = {"Real": "Float64", "Integer": "Int32"}
# types an Enumeration connects to (besides another Enumeration): the integers whose
# functions move it (fmi2Integer, fmi3Int64) and, across the versions, FMI 3.0's Int32
_ENUMERATION_PEERS = {"Integer", "Int32"}


def fmi_type(version: int, name: str) -> FmiType | None:
    """The type ``name`` of an FMU of FMI ``version`` (2 or 3); None for one the master does
    not know."""
    return (FMI3_TYPES if version == 3 else FMI2_TYPES).get(name)


def fits_type(src_type: str, dst_type: str) -> bool:
    """Whether an output of ``src_type`` may drive an input of ``dst_type`` (FMI 2.0 or 3.0
    type names): the same type (FMI 2.0's Real is FMI 3.0's Float64, its Integer Int32), or an
    Enumeration and an Integer/Int32 (FMI 2.0 moves both through fmi2Integer)."""
    src, dst = SAME_AS.get(src_type, src_type), SAME_AS.get(dst_type, dst_type)
    if src == dst:
        return True
    pair = {src_type, dst_type}
    return "Enumeration" in pair and bool(pair & _ENUMERATION_PEERS)


def numeric_rank(version: int, name: str) -> int | None:
    """The group of the double buffer a type's values sit in (None: not numeric)."""
    info = fmi_type(version, name)
    return info.rank if info is not None and info.numeric else None


def to_buffer(info: FmiType, value) -> float:
    """A scenario's value as the double that stands for it in a buffer."""
    if info.bits:
        return float(
            np.array(int(value), dtype=np.int64 if info.low < 0 else np.uint64).view(np.float64)
        )
    if info.name == "Boolean":
        return 1.0 if value else 0.0
    if info.name == "Float32":
        return float(np.float32(value))
    return float(value)


def from_buffer(info: FmiType, value: float):
    """A buffer's double as the Python value of the type (int, bool, float)."""
    if info.bits:
        return int(np.array(value, dtype=np.float64).view(np.int64 if info.low < 0 else np.uint64))
    if info.name == "Boolean":
        return value != 0
    if info.name in FLOATS:
        return float(value)
    return int(value)
