"""What the recorder, the viewer channels and the events channel share of ROS 2 messages: the
CDR encapsulation header, the dependency blocks that a ros2msg schema appends to the
message's own fields (the standard types std_msgs/Header and builtin_interfaces/Time), and the
rule that makes an FMI name a field name."""

import re

CDR_HEADER = b"\x00\x01\x00\x00"  # CDR, little endian
SEPARATOR = "=" * 80 + "\n"
TIME_DEFINITION = SEPARATOR + "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
HEADER_DEFINITION = (
    SEPARATOR + "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\n"
    "string frame_id\n" + TIME_DEFINITION
)


def field_name(name: str) -> str:
    """An FMI base name as a ROS 2 field name: ROS 2 requires ``[a-z][a-z0-9_]*``, so the name
    is lower-cased, every other character becomes ``_`` (runs of them one), and a name that
    does not start with a letter gets ``v_`` in front. Two names that differ only there (``Q``
    and ``q``, ``a.b`` and ``a_b``) would share a field: ``cosim validate`` refuses a unit whose
    outputs do (docs/replay.md)."""
    text = re.sub(r"[^a-z0-9_]", "_", name.lower())
    text = re.sub(r"_+", "_", text).strip("_") or "value"
    return text if text[0].isalpha() else f"v_{text}"


def base_name(name: str) -> str:
    """``q`` for the array element ``q[3]`` (FMI structured naming), else the name itself."""
    match = re.fullmatch(r"(.+)\[[\d,]+\]", name)
    return match.group(1) if match else name


def field_collisions(names) -> list[tuple[str, list[str]]]:
    """(field, the base names that share it) for every ROS 2 field name two or more of the
    given FMI variable names' base names would share."""
    fields: dict[str, list[str]] = {}
    for base in dict.fromkeys(base_name(n) for n in names):
        fields.setdefault(field_name(base), []).append(base)
    return [(field, bases) for field, bases in fields.items() if len(bases) > 1]
