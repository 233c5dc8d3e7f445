"""Cost of recording, per message: the libraries' public paths against the master's own.

    python benchmarks/bench_recording.py [--messages 10000] [--repeats 5]

- unit channels: ``mcap.writer.Writer.add_message`` per message against
  ``master.mcap_writer.McapWriter.add_records`` (the same file), 6 channels of float64 CDR
  messages of the twin's sizes, zstd chunks of 1 MiB, ``finish`` included;
- /joint_states: ``mcap_ros2.writer.Writer.write_message`` (its encoder and mcap's
  add_message) against ``master.viewer_messages.JointStateEncoder`` and ``McapWriter.add_message``;
- /tf poses: ``scipy.spatial.transform.Rotation`` against ``master.viewer_messages.relative_poses``,
  7 frames of a chain, one instant and a batch of 25.

Prints the machine first; medians of ``--repeats`` runs.
"""

from __future__ import annotations

import argparse
import io
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mcap  # noqa: E402
import scipy  # noqa: E402
from mcap.writer import Writer  # noqa: E402
from mcap_ros2.writer import Writer as Ros2Writer  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from machine import machine_info, run_main  # noqa: E402
from master.mcap_writer import McapWriter, message_record  # noqa: E402
from master.recorder import CDR_HEADER  # noqa: E402
from master.viewer_messages import (  # noqa: E402
    JOINT_STATE_SCHEMA,
    JointStateEncoder,
    relative_poses,
)


def median_s(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def unit_messages(count: int) -> list[tuple[int, int, bytes]]:
    """(channel, t_ns, CDR data) round robin over 6 channels of 4 to 120 doubles."""
    rng = np.random.default_rng(0)
    widths = [4, 12, 30, 60, 90, 120]
    return [
        (1 + k % 6, 1_000_000 * (k // 6), CDR_HEADER + rng.normal(size=widths[k % 6]).tobytes())
        for k in range(count)
    ]


def write_file(writer_class, messages, batched: bool) -> None:
    writer = writer_class(io.BytesIO(), chunk_size=1 << 20)
    writer.start(profile="", library="bench")
    schema = writer.register_schema("s", "ros2msg", b"float64[] x\n")
    for k in range(6):
        writer.register_channel(f"/c{k}", "cdr", schema)
    if batched:
        records = [message_record(c, t, d) for c, t, d in messages]
        writer.add_records(
            [c for c, _, _ in messages],
            [t for _, t, _ in messages],
            [len(r) for r in records],
            b"".join(records),
        )
    else:
        for c, t, d in messages:
            writer.add_message(c, log_time=t, data=d, publish_time=t)
    writer.finish()


def joint_states(count: int, library: bool) -> None:
    names = [f"joint_{k}" for k in range(1, 7)]
    rng = np.random.default_rng(1)
    values = rng.normal(size=(count, 3, 6))
    if library:
        writer = Ros2Writer(io.BytesIO())
        schema = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE_SCHEMA)
        for k, (p, v, e) in enumerate(values):
            writer.write_message(
                "/joint_states",
                schema,
                {
                    "header": {
                        "stamp": {"sec": k // 1000, "nanosec": k % 1000 * 10**6},
                        "frame_id": "",
                    },
                    "name": names,
                    "position": p.tolist(),
                    "velocity": v.tolist(),
                    "effort": e.tolist(),
                },
                log_time=k * 10**6,
            )
        writer.finish()
        return
    writer = McapWriter(io.BytesIO())
    writer.start()
    channel = writer.register_channel(
        "/joint_states",
        "cdr",
        writer.register_schema(
            "sensor_msgs/msg/JointState", "ros2msg", JOINT_STATE_SCHEMA.encode()
        ),
    )
    encoder = JointStateEncoder(names, (6, 6, 6))
    for k, (p, v, e) in enumerate(values):
        writer.add_message(
            channel,
            log_time=k * 10**6,
            publish_time=k * 10**6,
            data=encoder.encode(k * 10**6, p, v, e),
        )
    writer.finish()


def scipy_poses(pos, quat, parent_index):
    """relative_poses by scipy: q = q_parent^-1 q_child, p = R_parent^T (p_child - p_parent)."""
    rows, n = quat.shape[:2]
    parent = np.where(parent_index < 0, 0, parent_index)
    inverse = Rotation.from_quat(quat[:, parent].reshape(-1, 4)).inv()
    child = Rotation.from_quat(quat.reshape(-1, 4))
    p = inverse.apply((pos - pos[:, parent]).reshape(-1, 3)).reshape(rows, n, 3)
    q = (inverse * child).as_quat().reshape(rows, n, 4)
    base = parent_index < 0
    return np.where(base[:, None], pos, p), np.where(base[:, None], quat, q)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=10000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(
        machine_info(
            f"mcap {mcap.__version__ if hasattr(mcap, '__version__') else '?'}",
            f"scipy {scipy.__version__}",
        )
    )
    count, repeats = args.messages, args.repeats
    messages = unit_messages(count)
    print(f"\nmedian us per message ({count} messages, {repeats} runs)")
    rows = [
        (
            "unit channels: mcap Writer.add_message",
            median_s(lambda: write_file(Writer, messages, False), repeats) / count,
        ),
        (
            "unit channels: McapWriter.add_records",
            median_s(lambda: write_file(McapWriter, messages, True), repeats) / count,
        ),
        (
            "/joint_states: mcap_ros2 Writer.write_message",
            median_s(lambda: joint_states(count // 10, True), repeats) / (count // 10),
        ),
        (
            "/joint_states: JointStateEncoder + McapWriter",
            median_s(lambda: joint_states(count // 10, False), repeats) / (count // 10),
        ),
    ]
    rng = np.random.default_rng(2)
    parent_index = np.arange(-1, 6)
    for batch in (1, 25):
        quat = rng.normal(size=(batch, 7, 4))
        quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
        pos = rng.normal(size=(batch, 7, 3))
        calls = 2000 // batch
        for name, fn in (("scipy Rotation", scipy_poses), ("relative_poses", relative_poses)):
            total = median_s(lambda: [fn(pos, quat, parent_index) for _ in range(calls)], repeats)
            rows.append((f"/tf poses, batch of {batch}: {name}", total / calls / batch))
    for name, seconds in rows:
        print(f"  {name:<50}{seconds * 1e6:>8.2f}")


if __name__ == "__main__":
    run_main(main)
