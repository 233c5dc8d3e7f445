"""Viewer channels next to the per-unit channels (docs/architecture.md, MCAP contract): ``/tf``,
``/robot_description`` and ``/joint_states``, so a run opens in Foxglove with the robot moving.

Generic over FMUs: the viewer unit (``viewer.unit`` in the scenario) is any unit with outputs
``<frame>_pos[1..3]`` (m, in the base frame) and ``<frame>_quat[1..4]`` (x y z w) per frame,
and optionally a URDF in its FMU's ``resources/`` folder. Nothing here knows robots.

- ``/tf``: ``tf2_msgs/msg/TFMessage`` (ROS 2 CDR, which Foxglove's 3D panel and the ROS 2 tools
  read), one message per published step with one ``TransformStamped`` per frame (header stamp
  the simulated time, header frame_id the parent). Each transform goes from the frame's
  parent *in the URDF's joint tree* to the frame (what Foxglove's URDF layer needs to place its
  links: ``parent_T_child = (base_T_parent)^-1 base_T_child``); frames the URDF does not relate
  hang off ``viewer.parent``. Decimated: consecutive messages are at least ``1/tf_rate_hz``
  apart (the first at t = 0).
- ``/robot_description``: the URDF text as ``std_msgs/msg/String`` (CDR), once at t = 0: the
  topic and type Foxglove's 3D panel loads a URDF from.
- ``/joint_states``: ``sensor_msgs/msg/JointState`` (CDR, header frame_id ``viewer.parent``) at
  the ``/tf`` times: joint names (the
  URDF's movable joints of the frames, else ``joint1..n``), positions, velocities, efforts from
  the arrays named in ``viewer.joint_*``. An effort array may be an *input* of the viewer unit
  (``tau_j`` of the mechanics): its values are then taken from the connected source outputs
  (or the constant input values), read when the viewer unit's step is reported, i.e. after every
  unit due at that time has stepped.
"""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from master.scenario import NS, Problem, ScenarioError, ViewerConfig
from master.viewer_messages import (
    JOINT_STATE_SCHEMA,
    STRING_SCHEMA,
    TF_SCHEMA,
    JointStateEncoder,
    TfMessageEncoder,
    encode_string,
    relative_poses,
)

TF_TOPIC = "/tf"
ROBOT_DESCRIPTION_TOPIC = "/robot_description"
JOINT_STATES_TOPIC = "/joint_states"

MOVABLE_JOINTS = ("revolute", "continuous", "prismatic")


# ---- URDF ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str


def urdf_joints(text: str) -> list[UrdfJoint]:
    """The joints of a URDF document, in file order (raises ValueError if not URDF XML)."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ValueError(f"not valid XML: {exc}") from None
    if root.tag != "robot":
        raise ValueError(f"expected a <robot> root element, got <{root.tag}>")
    joints = []
    for joint in root.iter("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None:
            raise ValueError(f"joint {joint.get('name')!r} lacks <parent> or <child>")
        joints.append(
            UrdfJoint(
                joint.get("name", ""),
                joint.get("type", ""),
                parent.get("link", ""),
                child.get("link", ""),
            )
        )
    return joints


def read_fmu_resource(fmu_path: str | Path, name: str) -> str | None:
    """Text of ``resources/<name>`` inside an FMU archive, None if it has no such file."""
    try:
        with zipfile.ZipFile(fmu_path) as archive:
            return archive.read(f"resources/{name}").decode("utf-8")
    except KeyError:
        return None


# ---- the plan: which outputs feed which channel -------------------------------------------------


@dataclass
class ViewerPlan:
    """Everything the viewer channels need, resolved from the system once."""

    unit: str
    frames: list[str]
    parents: list[str]  # parent frame of each frame (a frame name or viewer.parent)
    parent_index: np.ndarray  # (n,) row of the parent in ``frames``, -1 for viewer.parent
    pos_index: np.ndarray  # (n, 3) indices into the viewer unit's output vector
    quat_index: np.ndarray  # (n, 4)
    joint_names: list[str]
    position_index: np.ndarray  # indices into the viewer unit's outputs (may be empty)
    velocity_index: np.ndarray
    effort_sources: list[tuple[str, int] | float]  # (unit, output index) or a constant
    urdf: str | None
    period_ns: int
    sources: dict  # variable names behind each channel (for the channel metadata)
    prefix: str = ""  # one arm of several: "<prefix>/" before its frames, joints and topics
    base_xyz: tuple = (0.0, 0.0, 0.0)  # its base in the frame "world" (m), with a prefix
    base_quat: tuple = (0.0, 0.0, 0.0, 1.0)  # x y z w
    root: str = "base_link"  # viewer.parent (prefixed): its frames hang off it; the
    # frame of /joint_states' header

    def topic(self, name: str) -> str:
        return f"/{self.prefix}{name}" if self.prefix else name


WORLD_FRAME = "world"


def prefixed_urdf(text: str, prefix: str) -> str:
    """The URDF with ``<prefix>/`` before every link and joint name, so several copies of one
    robot are told apart in one scene."""
    root = ET.fromstring(text)
    for link in root.iter("link"):
        link.set("name", prefix + "/" + link.get("name", ""))
    for joint in root.iter("joint"):
        joint.set("name", prefix + "/" + joint.get("name", ""))
        for end in ("parent", "child"):
            element = joint.find(end)
            element.set("link", prefix + "/" + element.get("link", ""))
    return ET.tostring(root, encoding="unicode")


def _array(names: list[str], base: str) -> list[str]:
    """FMI names of array ``base`` ('q' -> q[1]..q[n] in index order), or [base] if scalar."""
    if base in names:
        return [base]
    start = base + "["  # base[<digits>], without a regular expression per name (cost per run)
    members = [
        n
        for n in names
        if n.startswith(start)
        and n.endswith("]")
        and n[len(start) : -1].isascii()
        and n[len(start) : -1].isdigit()
    ]
    return sorted(members, key=lambda n: int(n[len(base) + 1 : -1]))


def _frame_names(outputs: list[str]) -> list[str]:
    """Frames with both ``<frame>_pos[1..3]`` and ``<frame>_quat[1..4]`` among the outputs."""
    frames = []
    for name in outputs:
        match = re.fullmatch(r"(.+)_pos\[1\]", name)
        if (
            match
            and len(_array(outputs, f"{match.group(1)}_quat")) == 4
            and len(_array(outputs, f"{match.group(1)}_pos")) == 3
        ):
            frames.append(match.group(1))
    return frames


def _resolve_unit(system, viewer: ViewerConfig) -> str | None:
    if viewer.unit:
        return viewer.unit
    for name, desc in system.descriptions.items():
        outputs = [v.name for v in desc.of_causality("output")]
        if viewer.frames and all(f"{f}_pos[1]" in outputs for f in viewer.frames):
            return name
        if not viewer.frames and _frame_names(outputs):
            return name
    return None


def _tree(frames: list[str], joints: list[UrdfJoint], root: str) -> tuple[list[str], list[str]]:
    """Parent of each frame (nearest ancestor among the frames or the root) and joint names."""
    parent_of = {j.child: j.parent for j in joints}
    joint_of = {j.child: j for j in joints}
    known = set(frames) | {root}
    parents = []
    for frame in frames:
        link, seen = parent_of.get(frame), {frame}
        while link is not None and link not in known and link not in seen:
            seen.add(link)
            link = parent_of.get(link)
        parents.append(link if link in known and link != frame else root)
    names = [
        joint_of[f].name for f in frames if f in joint_of and joint_of[f].type in MOVABLE_JOINTS
    ]
    return parents, names


def plan_viewer(system) -> tuple[list[ViewerPlan], list[Problem]]:
    """Resolve the scenario's ``viewer:`` section (one, or a list with one per arm) against
    the FMUs. ([], []) without one."""
    scenario = system.scenario
    configs = scenario.model.viewers
    plans, problems = [], []
    single = not isinstance(scenario.model.viewer, list)
    prefixes = [c.prefix for c in configs]
    for i, viewer in enumerate(configs):
        loc = ("viewer",) if single else ("viewer", i)
        if not single and (not viewer.prefix or prefixes.count(viewer.prefix) > 1):
            problems.append(
                scenario.problem(
                    loc + ("prefix",),
                    f"several viewers need distinct prefixes (one per arm), got {viewer.prefix!r}",
                )
            )
            continue
        plan = _plan_one(system, viewer, loc, problems)
        if plan is not None:
            plans.append(plan)
    return (plans, []) if not problems else ([], problems)


def _plan_one(system, viewer: ViewerConfig, loc: tuple, problems: list) -> ViewerPlan | None:
    scenario = system.scenario
    found: list[Problem] = []

    def problem(key: str, message: str) -> None:
        found.append(scenario.problem(loc + (key,), message))

    unit = _resolve_unit(system, viewer)
    if unit is None or unit not in system.descriptions:
        problem(
            "unit",
            "no unit has the <frame>_pos[1..3] / <frame>_quat[1..4] outputs; name "
            "the unit that has them under viewer.unit",
        )
        problems += found
        return None
    desc = system.descriptions[unit]
    outputs = [v.name for v in desc.of_causality("output")]
    inputs = [v.name for v in desc.of_causality("input")]
    frames = list(viewer.frames) or _frame_names(outputs)
    pos_index, quat_index = [], []
    for frame in frames:
        pos, quat = _array(outputs, f"{frame}_pos"), _array(outputs, f"{frame}_quat")
        if len(pos) != 3 or len(quat) != 4:
            problem(
                "frames",
                f"frame {frame!r}: {unit} needs outputs {frame}_pos[1..3] and "
                f"{frame}_quat[1..4] (x y z w), got {len(pos)} and {len(quat)}",
            )
            continue
        pos_index.append([outputs.index(n) for n in pos])
        quat_index.append([outputs.index(n) for n in quat])

    urdf = read_fmu_resource(desc.path, viewer.urdf_resource)
    joints: list[UrdfJoint] = []
    if urdf is not None:
        try:
            joints = urdf_joints(urdf)
        except ValueError as exc:
            problem("urdf_resource", f"resources/{viewer.urdf_resource} of {desc.path.name}: {exc}")
    parents, urdf_joint_names = _tree(frames, joints, viewer.parent)

    def joint_array(key: str, base: str, allow_input: bool) -> list[str]:
        if not base:
            return []
        names = _array(outputs, base)
        if not names and allow_input:
            names = _array(inputs, base)
        if not names:
            problem(
                key,
                f"no {'output or input' if allow_input else 'output'} {base!r} in "
                f"{unit} ({desc.path.name})",
            )
        return names

    position = joint_array("joint_positions", viewer.joint_positions, False)
    velocity = joint_array("joint_velocities", viewer.joint_velocities, False)
    effort = joint_array("joint_efforts", viewer.joint_efforts, True)
    n_joints = len(position) or len(velocity) or len(effort)
    for key, names in (("joint_velocities", velocity), ("joint_efforts", effort)):
        if names and len(names) != n_joints:
            problem(key, f"expected {n_joints} elements like the joint positions, got {len(names)}")
    effort_sources: list = []
    effort_origin: list[str] = []
    for name in effort:
        if name in outputs:
            effort_sources.append((unit, outputs.index(name)))
            effort_origin.append(f"{unit}.{name}")
            continue
        link = next((l for l in system.links if l.dst_unit == unit and l.dst_var == name), None)
        if link is not None:
            src_outputs = [
                v.name for v in system.descriptions[link.src_unit].of_causality("output")
            ]
            effort_sources.append((link.src_unit, src_outputs.index(link.src_var)))
            effort_origin.append(f"{link.src_unit}.{link.src_var}")
        else:
            value = system.input_values.get(unit, {}).get(name, 0.0)
            effort_sources.append(float(value))
            effort_origin.append(f"{unit}.{name} = {value!r}")
    if found:
        problems += found
        return None
    joint_names = (
        urdf_joint_names
        if len(urdf_joint_names) == n_joints
        else [f"joint{i + 1}" for i in range(n_joints)]
    )
    parent_index = np.array(
        [frames.index(p) if p in frames else -1 for p in parents], dtype=np.intp
    )
    sources = {
        "tf": {
            f: {"parent": p, "pose": f"{unit}.{f}_pos, {unit}.{f}_quat"}
            for f, p in zip(frames, parents)
        },
        "joint_states": {
            "position": [f"{unit}.{n}" for n in position],
            "velocity": [f"{unit}.{n}" for n in velocity],
            "effort": effort_origin,
        },
    }
    if viewer.prefix:
        name = lambda n: f"{viewer.prefix}/{n}"  # noqa: E731
        sources["tf"] = {
            name(f): {**v, "parent": name(v["parent"])} for f, v in sources["tf"].items()
        }
        frames, parents = [name(f) for f in frames], [name(p) for p in parents]
        joint_names = [name(j) for j in joint_names]
        urdf = prefixed_urdf(urdf, viewer.prefix) if urdf is not None else None
    half = 0.5 * viewer.base_yaw
    return ViewerPlan(
        prefix=viewer.prefix,
        base_xyz=tuple(viewer.base_xyz),
        root=f"{viewer.prefix}/{viewer.parent}" if viewer.prefix else viewer.parent,
        base_quat=(0.0, 0.0, math.sin(half), math.cos(half)),
        unit=unit,
        frames=frames,
        parents=parents,
        parent_index=parent_index,
        pos_index=np.array(pos_index, dtype=np.intp).reshape(-1, 3),
        quat_index=np.array(quat_index, dtype=np.intp).reshape(-1, 4),
        joint_names=joint_names,
        position_index=np.array([outputs.index(n) for n in position], dtype=np.intp),
        velocity_index=np.array([outputs.index(n) for n in velocity], dtype=np.intp),
        effort_sources=effort_sources,
        urdf=urdf,
        period_ns=int(math.ceil(NS / viewer.tf_rate_hz)),
        sources=sources,
    )


# ---- the channels: an ``extra_channels`` hook of the recorder -----------------------------------


class ViewerChannels:
    """Writes /tf, /robot_description and /joint_states (hook: on_start, on_output)."""

    def __init__(self, plan: ViewerPlan):
        self.plan = plan
        self._writer = None
        self._next_ns = 0
        self._effort_arrays: list = []
        self.published = 0  # number of /tf messages written

    def on_start(self, sim, writer, tf_channel: int | None = None) -> None:
        """Register the channels (``tf_channel``: a /tf channel shared with other arms)."""
        plan = self.plan
        self._writer = writer
        self._stamp_offset_ns = getattr(writer, "time_offset_ns", 0)  # stamps = log times
        pairs = list(zip(plan.parents, plan.frames))
        if plan.prefix:  # the arm's base in the cell: a fixed transform from "world" first
            pairs.insert(0, (WORLD_FRAME, plan.root))
        self._tf_encoder = TfMessageEncoder(pairs)
        self._tf = (
            tf_channel
            if tf_channel is not None
            else register_tf(
                writer,
                {
                    "unit": plan.unit,
                    "frames": json.dumps(plan.sources["tf"]),
                    "rate_hz_max": repr(NS / plan.period_ns),
                },
            )
        )
        joint_schema = writer.register_schema(
            name="sensor_msgs/msg/JointState", encoding="ros2msg", data=JOINT_STATE_SCHEMA.encode()
        )
        self._joints = writer.register_channel(
            topic=plan.topic(JOINT_STATES_TOPIC),
            message_encoding="cdr",
            schema_id=joint_schema,
            metadata={"sources": json.dumps(plan.sources["joint_states"])},
        )
        if plan.urdf is not None:
            string_schema = writer.register_schema(
                name="std_msgs/msg/String", encoding="ros2msg", data=STRING_SCHEMA.encode()
            )
            description = writer.register_channel(
                topic=plan.topic(ROBOT_DESCRIPTION_TOPIC),
                message_encoding="cdr",
                schema_id=string_schema,
                metadata={"unit": plan.unit},
            )
            writer.add_message(
                description, log_time=0, publish_time=0, data=encode_string(plan.urdf)
            )
        self._effort_arrays = [
            (sim.units[src[0]], src[1]) if isinstance(src, tuple) else src
            for src in plan.effort_sources
        ]
        self._joint_encoder = JointStateEncoder(
            plan.joint_names,
            (len(plan.position_index), len(plan.velocity_index), len(plan.effort_sources)),
            frame_id=plan.root,
        )

    def on_output(self, unit: str, t_ns: int, outputs: np.ndarray) -> None:
        if unit != self.plan.unit or t_ns < self._next_ns or self._writer is None:
            return
        self._next_ns = t_ns + self.plan.period_ns
        plan = self.plan
        translation, rotation = relative_poses(
            outputs[plan.pos_index], outputs[plan.quat_index], plan.parent_index
        )
        effort = np.array(
            [
                src if isinstance(src, float) else src[0].outputs[src[1]]
                for src in self._effort_arrays
            ]
        )
        times = np.array([t_ns], dtype=np.int64)
        for channel_id, data in (
            (self._tf, self._tf_data(times, translation[None], rotation[None])[0]),
            (self._joints, self._joint_data(times, outputs[None], effort[None])[0]),
        ):
            self._writer.add_message(channel_id, log_time=t_ns, publish_time=t_ns, data=data)
        self.published += 1

    def on_batch(self, batch) -> list[tuple[int, str, int, int, bytes]]:
        """The messages of a :class:`master.schedule.Batch` as (row, unit, channel, t_ns,
        data), for the recorder to place before the viewer unit's own message of that row;
        the same messages ``on_output`` writes output by output."""
        plan = self.plan
        if self._writer is None or plan.unit not in batch.slices:
            return []
        published, stamps = [], []
        rows = batch.rows_of(plan.unit)
        for row, t_ns in zip(rows.tolist(), batch.times(plan.unit, rows).tolist()):
            if t_ns >= self._next_ns:
                self._next_ns = t_ns + plan.period_ns
                published.append(row)
                stamps.append(t_ns)
        if not published:
            return []
        outputs = batch.outputs(plan.unit, np.array(published))
        translation, rotation = relative_poses(
            outputs[:, plan.pos_index], outputs[:, plan.quat_index], plan.parent_index
        )
        effort = np.array(
            [[src if isinstance(src, float) else 0.0 for src in plan.effort_sources]]
            * len(published),
            dtype=float,
        )
        for j, src in enumerate(plan.effort_sources):
            if not isinstance(src, float):
                effort[:, j] = batch.snapshots[published, batch.slices[src[0]].start + src[1]]
        times = np.array(stamps, dtype=np.int64)
        tf = self._tf_data(times, translation, rotation)
        joints = self._joint_data(times, outputs, effort)
        messages = []
        for j, (row, t_ns) in enumerate(zip(published, stamps)):
            messages.append((row, plan.unit, self._tf, t_ns, tf[j]))
            messages.append((row, plan.unit, self._joints, t_ns, joints[j]))
        self.published += len(published)
        return messages

    def _tf_data(
        self, t_ns: np.ndarray, translation: np.ndarray, rotation: np.ndarray
    ) -> list[bytes]:
        """/tf messages at the instants t_ns (m,) of the poses (m, frames, 3 | 4)."""
        if self.plan.prefix:  # the arm's base in "world" first
            base = (len(t_ns), 1)
            translation = np.concatenate(
                [np.broadcast_to(np.array(self.plan.base_xyz), base + (3,)), translation], axis=1
            )
            rotation = np.concatenate(
                [np.broadcast_to(np.array(self.plan.base_quat), base + (4,)), rotation], axis=1
            )
        return self._tf_encoder.encode_many(t_ns + self._stamp_offset_ns, translation, rotation)

    def _joint_data(self, t_ns: np.ndarray, outputs: np.ndarray, effort: np.ndarray) -> list[bytes]:
        """/joint_states messages at the instants t_ns (m,) of the outputs (m, n), effort (m, j)."""
        plan = self.plan
        return self._joint_encoder.encode_many(
            t_ns + self._stamp_offset_ns,
            outputs[:, plan.position_index],
            outputs[:, plan.velocity_index],
            effort,
        )


def register_tf(writer, metadata: dict) -> int:
    """The /tf channel (tf2_msgs/msg/TFMessage, CDR)."""
    tf_schema = writer.register_schema(
        name="tf2_msgs/msg/TFMessage", encoding="ros2msg", data=TF_SCHEMA.encode()
    )
    return writer.register_channel(
        topic=TF_TOPIC, message_encoding="cdr", schema_id=tf_schema, metadata=metadata
    )


class ArmsChannels:
    """The viewer channels of several arms: one /tf channel that all of them publish on (each
    message: the arm's base in "world" and its links), and /<prefix>/robot_description and
    /<prefix>/joint_states per arm."""

    def __init__(self, arms: list[ViewerChannels]):
        self.arms = arms

    @property
    def published(self) -> int:
        return sum(arm.published for arm in self.arms)

    def on_start(self, sim, writer) -> None:
        tf = register_tf(
            writer,
            {
                "units": json.dumps([arm.plan.unit for arm in self.arms]),
                "frames": json.dumps(
                    {k: v for arm in self.arms for k, v in arm.plan.sources["tf"].items()}
                ),
                "rate_hz_max": repr(max(NS / arm.plan.period_ns for arm in self.arms)),
            },
        )
        for arm in self.arms:
            arm.on_start(sim, writer, tf)

    def on_output(self, unit: str, t_ns: int, outputs: np.ndarray) -> None:
        for arm in self.arms:
            arm.on_output(unit, t_ns, outputs)

    def on_batch(self, batch) -> list:
        return [m for arm in self.arms for m in arm.on_batch(batch)]


def viewer_channels(system) -> ViewerChannels | ArmsChannels | None:
    """The viewer channels of a system's scenario (None without a ``viewer:`` section);
    raises ScenarioError listing every problem of the section."""
    plans, problems = plan_viewer(system)
    if problems:
        raise ScenarioError(problems)
    if not plans:
        return None
    if len(plans) == 1 and not plans[0].prefix:
        return ViewerChannels(plans[0])
    return ArmsChannels([ViewerChannels(plan) for plan in plans])
