"""The viewer's ROS 2 messages (master.viewer): their schemas, the quaternion algebra that
makes a frame's pose relative to its parent, and their CDR encoding, one message at a time and
for a whole batch at once (the native loop's: numpy over the rows). Nothing here knows which
unit or output a value comes from."""

from __future__ import annotations

import struct

import numpy as np

from master.ros2msg import CDR_HEADER, HEADER_DEFINITION
from master.scenario import NS

STRING_SCHEMA = "string data\n"
JOINT_STATE_SCHEMA = (
    """\
std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
"""
    + HEADER_DEFINITION
)
TF_SCHEMA = (
    """\
geometry_msgs/TransformStamped[] transforms
================================================================================
MSG: geometry_msgs/TransformStamped
std_msgs/Header header
string child_frame_id
Transform transform
"""
    + HEADER_DEFINITION
    + """\
================================================================================
MSG: geometry_msgs/Transform
Vector3 translation
Quaternion rotation
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
"""
)


# ---- quaternions (x, y, z, w) -----------------------------------------------------------------
# Written out rather than scipy's Rotation: scipy normalises and rounds differently in the last
# bit, which would change the /tf bytes; tests/test_viewer.py checks them against scipy.


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """(..., 4) conjugate (= inverse of a unit quaternion), x y z w."""
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 4) Hamilton product a * b, x y z w (rotation b first, then a)."""
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 3) a x b, the products and differences np.cross forms (fewer numpy calls)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(..., 3) vector v rotated by unit quaternion q (x y z w)."""
    u, w = q[..., :3], q[..., 3:4]
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def relative_poses(
    pos: np.ndarray, quat: np.ndarray, parent_index: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """parent_T_child of each frame from base poses.

    pos (..., n, 3) m and quat (..., n, 4) x y z w: frame poses in the base frame (leading
    axes: e.g. several instants); parent_index (n,): row of each frame's parent, -1 for the
    base itself. Returns translations (..., n, 3), rotations (..., n, 4):
    ``p = R_parent^T (p_child - p_parent)``, ``q = q_parent^-1 q_child``.
    """
    base = parent_index < 0
    index = np.where(base, 0, parent_index)
    p_parent = np.where(base[:, None], 0.0, pos[..., index, :])
    q_parent = np.where(base[:, None], np.array([0.0, 0.0, 0.0, 1.0]), quat[..., index, :])
    inverse = quat_conjugate(q_parent)
    return quat_rotate(inverse, pos - p_parent), quat_multiply(inverse, quat)


# ---- CDR encoding of the two ROS 2 messages ---------------------------------------------------
# Written out rather than mcap-ros2-support's encoder: its only public use is its own Writer
# (a whole file), the encoder itself is private, and a JointState costs ~36 us with it against
# ~5 us with JointStateEncoder; tests/test_viewer.py checks the bytes against the library's.


class _Cdr:
    """Little-endian classic CDR (alignment counted after the 4-byte encapsulation header)."""

    def __init__(self):
        self.parts = [CDR_HEADER]
        self.offset = 0
        self.sequences: list[int] = []  # byte position (in the message) of each float64 data

    def _align(self, size: int) -> None:
        pad = -self.offset % size
        if pad:
            self.parts.append(b"\0" * pad)
            self.offset += pad

    def put(self, fmt: str, *values) -> None:
        size = struct.calcsize("<" + fmt[0])
        self._align(size)
        data = struct.pack("<" + fmt, *values)
        self.parts.append(data)
        self.offset += len(data)

    def string(self, text: str) -> None:
        data = text.encode("utf-8") + b"\0"
        self.put("I", len(data))
        self.parts.append(data)
        self.offset += len(data)

    def float64_sequence(self, values: np.ndarray) -> None:
        self.put("I", len(values))
        if len(values):
            self._align(8)
            self.sequences.append(len(CDR_HEADER) + self.offset)
            data = np.ascontiguousarray(values, dtype="<f8").tobytes()
            self.parts.append(data)
            self.offset += len(data)

    def bytes(self) -> bytes:
        return b"".join(self.parts)


def encode_string(text: str) -> bytes:
    """std_msgs/msg/String as CDR."""
    cdr = _Cdr()
    cdr.string(text)
    return cdr.bytes()


def _joint_state_cdr(t_ns: int, names: list[str], sequences, frame_id: str) -> _Cdr:
    """JointState with ``sequences``: its position, velocity and effort arrays."""
    cdr = _Cdr()
    cdr.put("iI", t_ns // NS, t_ns % NS)
    cdr.string(frame_id)
    cdr.put("I", len(names))
    for name in names:
        cdr.string(name)
    for values in sequences:
        cdr.float64_sequence(values)
    return cdr


def encode_joint_state(
    t_ns: int,
    names: list[str],
    position: np.ndarray,
    velocity: np.ndarray,
    effort: np.ndarray,
    frame_id: str = "",
) -> bytes:
    """sensor_msgs/msg/JointState as CDR; stamp = t_ns (simulated time)."""
    return _joint_state_cdr(t_ns, names, (position, velocity, effort), frame_id).bytes()


def _tf_message_cdr(
    t_ns: int, pairs: list[tuple[str, str]], translation: np.ndarray, rotation: np.ndarray
) -> _Cdr:
    cdr = _Cdr()
    cdr.put("I", len(pairs))
    cdr.stamps = []  # byte positions (in the message) of each transform's stamp
    for (parent, child), p, q in zip(pairs, translation, rotation):
        cdr._align(4)
        cdr.stamps.append(len(CDR_HEADER) + cdr.offset)
        cdr.put("iI", t_ns // NS, t_ns % NS)
        cdr.string(parent)
        cdr.string(child)
        cdr._align(8)
        cdr.sequences.append(len(CDR_HEADER) + cdr.offset)
        cdr.put("ddddddd", *np.concatenate([p, q]).tolist())
    return cdr


def encode_tf_message(
    t_ns: int, pairs: list[tuple[str, str]], translation: np.ndarray, rotation: np.ndarray
) -> bytes:
    """tf2_msgs/msg/TFMessage as CDR: one TransformStamped per (parent, child) pair, header
    stamp t_ns (simulated time), header frame_id the parent, translation (n, 3) m and rotation
    (n, 4) x y z w."""
    return _tf_message_cdr(t_ns, pairs, translation, rotation).bytes()


class TfMessageEncoder:
    """``encode_tf_message`` for fixed frame pairs: one template, stamps and doubles written
    into a copy."""

    def __init__(self, pairs: list[tuple[str, str]]):
        n = len(pairs)
        cdr = _tf_message_cdr(0, pairs, np.zeros((n, 3)), np.zeros((n, 4)))
        self.template, self.n = cdr.bytes(), n
        self.stamps, self.values = cdr.stamps, cdr.sequences

    def encode(self, t_ns: int, translation: np.ndarray, rotation: np.ndarray) -> bytes:
        """One message (several: ``encode_many``)."""
        out = bytearray(self.template)
        sec, nanos = divmod(t_ns, NS)
        poses = np.ascontiguousarray(np.concatenate([translation, rotation], axis=-1), dtype="<f8")
        for k, (stamp, at) in enumerate(zip(self.stamps, self.values)):
            struct.pack_into("<iI", out, stamp, sec, nanos)
            out[at : at + 56] = poses[k].tobytes()
        return bytes(out)

    def encode_many(
        self, t_ns: np.ndarray, translation: np.ndarray, rotation: np.ndarray
    ) -> list[bytes]:
        """The messages of several instants at once: t_ns (m,), translation (m, n, 3),
        rotation (m, n, 4) (one instant goes through ``encode``: numpy's set-up costs more
        than it saves for one message)."""
        if len(t_ns) == 1:
            return [self.encode(int(t_ns[0]), translation[0], rotation[0])]
        out = _copies(self.template, len(t_ns))
        stamps = _stamp_bytes(t_ns)
        poses = _float64_bytes(np.concatenate([translation, rotation], axis=-1))  # (m, n, 56)
        for k, (stamp, at) in enumerate(zip(self.stamps, self.values)):
            out[:, stamp : stamp + 8] = stamps
            out[:, at : at + 56] = poses[:, k]
        return [row.tobytes() for row in out]


def _copies(template: bytes, count: int) -> np.ndarray:
    """(count, len(template)) uint8: the template in every row."""
    return np.tile(np.frombuffer(template, dtype=np.uint8), (count, 1))


def _stamp_bytes(t_ns: np.ndarray) -> np.ndarray:
    """(m, 8) uint8: builtin_interfaces/Time (int32 sec, uint32 nanosec) of each t_ns."""
    sec, nanosec = np.divmod(np.asarray(t_ns, dtype=np.int64), NS)
    if len(sec) and not (0 <= sec.min() and sec.max() < 2**31):
        raise ValueError(f"a stamp of {sec.max()} s does not fit builtin_interfaces/Time")
    stamps = np.empty(len(t_ns), dtype=[("sec", "<i4"), ("nanosec", "<u4")])
    stamps["sec"], stamps["nanosec"] = sec, nanosec
    return stamps.view(np.uint8).reshape(len(t_ns), 8)


def _float64_bytes(values: np.ndarray) -> np.ndarray:
    """The little-endian bytes of float64 values (..., k) as uint8 (..., 8 k)."""
    data = np.ascontiguousarray(values, dtype="<f8")
    return data.view(np.uint8).reshape(*data.shape[:-1], 8 * data.shape[-1])


class JointStateEncoder:
    """``encode_joint_state`` for fixed joint names and array lengths: one template message,
    the stamp and the values written into a copy (a few us instead of ~30)."""

    STAMP_AT = len(CDR_HEADER)  # int32 sec, uint32 nanosec first, aligned

    def __init__(self, names: list[str], lengths: tuple[int, int, int], frame_id: str = ""):
        cdr = _joint_state_cdr(0, names, [np.zeros(n) for n in lengths], frame_id)
        self.template, self.lengths = cdr.bytes(), tuple(lengths)
        self.slots = [(at, n) for at, n in zip(cdr.sequences, [n for n in lengths if n])]

    def encode(
        self, t_ns: int, position: np.ndarray, velocity: np.ndarray, effort: np.ndarray
    ) -> bytes:
        """One message (several: ``encode_many``)."""
        arrays = (position, velocity, effort)
        if tuple(len(a) for a in arrays) != self.lengths:
            raise ValueError(
                f"joint state arrays of lengths {[len(a) for a in arrays]}, the "
                f"encoder was made for {list(self.lengths)}"
            )
        out = bytearray(self.template)
        struct.pack_into("<iI", out, self.STAMP_AT, t_ns // NS, t_ns % NS)
        for (at, n), values in zip(self.slots, [a for a in arrays if len(a)]):
            out[at : at + 8 * n] = np.ascontiguousarray(values, dtype="<f8").tobytes()
        return bytes(out)

    def encode_many(
        self, t_ns: np.ndarray, position: np.ndarray, velocity: np.ndarray, effort: np.ndarray
    ) -> list[bytes]:
        """The messages of several instants at once: t_ns (m,), the arrays (m, length) (one
        instant goes through ``encode``)."""
        if len(t_ns) == 1:
            return [self.encode(int(t_ns[0]), position[0], velocity[0], effort[0])]
        arrays = (position, velocity, effort)
        lengths = tuple(np.shape(a)[-1] for a in arrays)
        if lengths != self.lengths:
            raise ValueError(
                f"joint state arrays of lengths {list(lengths)}, the encoder was "
                f"made for {list(self.lengths)}"
            )
        out = _copies(self.template, len(t_ns))
        out[:, self.STAMP_AT : self.STAMP_AT + 8] = _stamp_bytes(t_ns)
        for (at, n), values in zip(self.slots, [a for a in arrays if np.shape(a)[-1]]):
            out[:, at : at + 8 * n] = _float64_bytes(values)
        return [row.tobytes() for row in out]
