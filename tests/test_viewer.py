"""Viewer channels of a recorded run (/tf, /robot_description, /joint_states): every channel
decodes with the mcap reader and its decoders, the TF tree is complete and agrees with
cosim.kinematics at the recorded q, the URDF is the mechanics' model, the Foxglove layout refers
to recorded signals."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory as Ros2Decoders
from mcap_ros2.writer import Writer as Ros2Writer
from scipy.spatial.transform import Rotation

from cosim.kinematics import frame_poses, link_transforms
from cosim.robot import load_robot, pinocchio_model
from master.mcap_info import read_summary, read_unit_channel
from master.run import run_scenario
from master.scenario import ScenarioError
from master.viewer import urdf_joints
from cosim.app.locations import FOXGLOVE_LAYOUT

ROOT = Path(__file__).resolve().parents[1]
STOP = 0.1

SCENARIO = """\
name: viewer_test
stop_time: {stop}
units:
  controller:
    fmu: controller.fmu
    step: 1.0e-3
    parameters: {{mode: computed_torque, trajectory: joint, sample_time: 1.0e-3}}
  drives: {{fmu: ideal_drives.fmu, step: 1.0e-3}}
  drivetrain: {{fmu: drivetrain.fmu, step: 1.0e-3}}
  mechanics:
    fmu: mechanics.fmu
    step: 1.0e-3
    parameters: {{armature: true, q0: [0.3, -0.5, 0.4, 0.2, 0.7, -0.1]}}
    inputs: {{f_ext: [0, 0, 0, 0, 0, 0]}}
connections:
  - mechanics.q -> controller.q_meas
  - mechanics.qd -> controller.qd_meas
viewer:
{viewer}
"""
VIEWER = "  unit: mechanics\n  frames: [link1, link2, link3, link4, link5, link6]\n"


def run(tmp_path: Path, fmu_dir: Path, viewer: str = VIEWER, name: str = "run") -> Path:
    scenario = tmp_path / f"{name}.yaml"
    scenario.write_text(SCENARIO.format(stop=STOP, viewer=viewer))
    out = tmp_path / f"{name}.mcap"
    run_scenario(scenario, out, fmu_search=[fmu_dir], progress=False)
    return out


@pytest.fixture(scope="module")
def recording(tmp_path_factory, fmu_dir) -> Path:
    return run(tmp_path_factory.mktemp("viewer"), fmu_dir)


def decoded(path: Path, topic: str) -> list:
    """(log_time ns, decoded message) of one channel, by the mcap reader's decoders."""
    with path.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[Ros2Decoders()])
        return [(m.log_time, d) for _, _, m, d in reader.iter_decoded_messages(topics=[topic])]


def at_times(t: np.ndarray, values: np.ndarray, times_ns: list[int]) -> np.ndarray:
    index = np.searchsorted(np.round(t * 1e9).astype(np.int64), times_ns)
    return values[index]


def to_matrix(translation, rotation) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([rotation.x, rotation.y, rotation.z, rotation.w]).as_matrix()
    T[:3, 3] = [translation.x, translation.y, translation.z]
    return T


def test_every_channel_decodes_with_the_mcap_decoders(recording):
    channels, _, _, _ = read_summary(recording)
    topics = {c.topic: c for c in channels}
    assert {
        "/tf",
        "/robot_description",
        "/joint_states",
        "/controller",
        "/drives",
        "/drivetrain",
        "/mechanics",
    } <= set(topics)
    assert topics["/tf"].schema == "tf2_msgs/msg/TFMessage"  # Foxglove's 3D panel and ROS 2
    assert topics["/tf"].encoding == "cdr"
    assert topics["/joint_states"].schema == "sensor_msgs/msg/JointState"
    assert topics["/robot_description"].schema == "std_msgs/msg/String"
    for topic, info in topics.items():
        messages = decoded(recording, topic)
        assert len(messages) == info.count > 0, topic
    # the unit channels: the ROS 2 decoder reads the same numbers as the master's own reader
    for topic in ("/mechanics", "/drivetrain"):
        t, fields = read_unit_channel(recording, topic)
        messages = decoded(recording, topic)
        assert [m[0] for m in messages] == list(np.round(t * 1e9).astype(np.int64))
        for name, values in fields.items():
            ros = np.array([getattr(d, name) for _, d in messages], dtype=float)
            np.testing.assert_array_equal(ros.reshape(values.shape), values)


def test_tf_tree_is_the_urdf_chain_and_matches_forward_kinematics(recording):
    robot = load_robot()
    urdf = decoded(recording, "/robot_description")[0][1].data
    movable = [j for j in urdf_joints(urdf) if j.type == "revolute"]
    t, fields = read_unit_channel(recording, "/mechanics")
    messages = decoded(recording, "/tf")
    q = at_times(t, fields["q"], [m[0] for m in messages])
    worst_pose = worst_link = 0.0
    for (t_ns, message), q_k in zip(messages, q):
        pairs = [(tr.header.frame_id, tr.child_frame_id) for tr in message.transforms]
        # one transform per link, parent -> child exactly as the URDF's movable joints
        assert pairs == [(j.parent, j.child) for j in movable]
        assert all(
            tr.header.stamp.sec * 10**9 + tr.header.stamp.nanosec == t_ns
            for tr in message.transforms
        )
        poses = frame_poses(robot, q_k)
        steps = link_transforms(robot, q_k)
        base_T = {"base_link": np.eye(4)}
        for i, tr in enumerate(message.transforms):  # every child reachable from base_link
            T_rel = to_matrix(tr.transform.translation, tr.transform.rotation)
            base_T[tr.child_frame_id] = base_T[tr.header.frame_id] @ T_rel
            worst_link = max(worst_link, np.abs(T_rel - steps[i]).max())
            worst_pose = max(worst_pose, np.abs(base_T[tr.child_frame_id] - poses[i + 1]).max())
    assert worst_link < 1e-9 and worst_pose < 1e-9
    assert np.ptp(q, axis=0).max() > 1e-3  # the robot moved during the recording


def test_tf_is_decimated_to_the_rate(recording, tmp_path, fmu_dir):
    times = np.array([m[0] for m in decoded(recording, "/tf")])
    assert times[0] == 0
    np.testing.assert_array_equal(np.diff(times), 10_000_000)  # 100 Hz from 1 kHz steps
    assert len(times) == round(STOP * 100) + 1
    fast = run(tmp_path, fmu_dir, VIEWER + "  tf_rate_hz: 300\n", "fast")
    times = np.array([m[0] for m in decoded(fast, "/tf")])
    assert np.diff(times).min() >= 1e9 / 300  # never above the rate ...
    assert np.diff(times).max() <= 1e9 / 300 + 1e6  # ... by more than one 1 ms step


def test_joint_states_are_the_recorded_signals(recording):
    urdf = decoded(recording, "/robot_description")[0][1].data
    messages = decoded(recording, "/joint_states")
    assert [m[0] for m in messages] == [m[0] for m in decoded(recording, "/tf")]
    t_mech, mech = read_unit_channel(recording, "/mechanics")
    t_dt, dt = read_unit_channel(recording, "/drivetrain")
    times = [m[0] for m in messages]
    names = [j.name for j in urdf_joints(urdf) if j.type == "revolute"]
    for (t_ns, state), q, qd, tau in zip(
        messages,
        at_times(t_mech, mech["q"], times),
        at_times(t_mech, mech["qd"], times),
        at_times(t_dt, dt["tau_j"], times),
    ):
        assert state.name == names == [f"joint{i}" for i in range(1, 7)]
        assert state.header.stamp.sec * 10**9 + state.header.stamp.nanosec == t_ns
        assert state.header.frame_id == "base_link"  # viewer.parent
        np.testing.assert_array_equal(state.position, q)
        np.testing.assert_array_equal(state.velocity, qd)
        # effort: the mechanics' input tau_j, taken from its source, the drivetrain's output
        np.testing.assert_array_equal(state.effort, tau)
    assert np.abs(np.array([s.effort for _, s in messages])).max() > 1.0


def test_joint_state_encoder_writes_what_the_cdr_writer_writes():
    from master.viewer_messages import JointStateEncoder, encode_joint_state

    rng = np.random.default_rng(3)
    for names, lengths in (
        (["a", "joint_22", "j3"], (3, 3, 3)),
        (["x"] * 6, (6, 6, 0)),
        ([], (0, 2, 5)),
    ):
        encoder = JointStateEncoder(names, lengths)
        for t_ns in (0, 1, 999_999_999, 2_500_000_001, 2**40):
            arrays = [rng.normal(size=n) for n in lengths]
            assert encoder.encode(t_ns, *arrays) == encode_joint_state(t_ns, names, *arrays)
    with pytest.raises(ValueError, match="lengths"):
        encoder.encode(0, np.zeros(1), np.zeros(2), np.zeros(5))


def _library_cdr(messages: list[tuple[str, str, dict]]) -> list[bytes]:
    """CDR bytes of (type name, ros2msg schema, message dict) by mcap-ros2-support's public
    writer: written to an MCAP file in memory and read back."""
    stream = io.BytesIO()
    writer = Ros2Writer(stream)
    schemas = {}
    for k, (name, schema, message) in enumerate(messages):
        if name not in schemas:
            schemas[name] = writer.register_msgdef(name, schema)
        writer.write_message(f"/m{k}", schemas[name], message, log_time=k)
    writer.finish()
    reader = make_reader(io.BytesIO(stream.getvalue()))
    return [m.data for _, _, m in reader.iter_messages(log_time_order=True)]


def test_cdr_encoders_write_what_the_ros2_library_writes():
    """The hand-written CDR of /joint_states and /robot_description (kept: mcap-ros2-support's
    encoder is private, and ~7x slower per JointState) is byte for byte the library's."""
    from master.viewer_messages import (
        JOINT_STATE_SCHEMA,
        STRING_SCHEMA,
        JointStateEncoder,
        encode_joint_state,
        encode_string,
    )

    rng = np.random.default_rng(4)
    cases = []
    for names, lengths in (
        (["a", "joint_22", "j3"], (3, 3, 3)),
        (["x", "äxis"] * 3, (6, 6, 0)),
        ([], (0, 2, 5)),
        (["j"], (0, 0, 0)),
    ):
        for t_ns in (0, 999_999_999, 2_500_000_001, 2**40):
            arrays = [rng.normal(size=n) for n in lengths]
            cases.append((names, t_ns, arrays))
    texts = ["", "<robot name='r'/>", "Grüße\n" * 100]
    library = _library_cdr(
        [
            (
                "sensor_msgs/msg/JointState",
                JOINT_STATE_SCHEMA,
                {
                    "header": {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": ""},
                    "name": names,
                    "position": a[0].tolist(),
                    "velocity": a[1].tolist(),
                    "effort": a[2].tolist(),
                },
            )
            for names, t, a in cases
        ]
        + [("std_msgs/msg/String", STRING_SCHEMA, {"data": text}) for text in texts]
    )
    for (names, t_ns, arrays), expected in zip(cases, library):
        assert encode_joint_state(t_ns, names, *arrays) == expected
        encoder = JointStateEncoder(names, tuple(len(a) for a in arrays))
        assert encoder.encode(t_ns, *arrays) == expected
    for start in range(0, len(cases), 4):  # the 4 instants of each joint list at once
        group = cases[start : start + 4]
        names, lengths = group[0][0], tuple(len(a) for a in group[0][2])
        many = JointStateEncoder(names, lengths).encode_many(
            np.array([t_ns for _, t_ns, _ in group]),
            *(
                np.array([arrays[i] for _, _, arrays in group]).reshape(4, lengths[i])
                for i in range(3)
            ),
        )
        assert many == library[start : start + 4]
    for text, expected in zip(texts, library[len(cases) :]):
        assert encode_string(text) == expected


def test_tf_message_encoder_writes_what_the_ros2_library_writes():
    """The hand-written CDR of /tf (tf2_msgs/msg/TFMessage) is byte for byte what
    mcap-ros2-support's writer makes of the same message."""
    from master.viewer_messages import TF_SCHEMA, TfMessageEncoder, encode_tf_message

    rng = np.random.default_rng(6)
    cases = []
    for pairs in (
        [("base_link", "link1"), ("link1", "link2"), ("link2", "l3")],
        [("w", "äx")],
        [("a" * k, "b" * (7 - k)) for k in range(7)],
    ):
        for t_ns in (0, 999_999_999, 2_500_000_001, 2**40):
            cases.append(
                (pairs, t_ns, rng.normal(size=(len(pairs), 3)), rng.normal(size=(len(pairs), 4)))
            )
    library = _library_cdr(
        [
            (
                "tf2_msgs/msg/TFMessage",
                TF_SCHEMA,
                {
                    "transforms": [
                        {
                            "header": {
                                "stamp": {"sec": t // 10**9, "nanosec": t % 10**9},
                                "frame_id": parent,
                            },
                            "child_frame_id": child,
                            "transform": {
                                "translation": dict(zip("xyz", p.tolist())),
                                "rotation": dict(zip("xyzw", q.tolist())),
                            },
                        }
                        for (parent, child), p, q in zip(pairs, translation, rotation)
                    ]
                },
            )
            for pairs, t, translation, rotation in cases
        ]
    )
    for (pairs, t_ns, translation, rotation), expected in zip(cases, library):
        assert encode_tf_message(t_ns, pairs, translation, rotation) == expected
        assert TfMessageEncoder(pairs).encode(t_ns, translation, rotation) == expected
    for start in range(0, len(cases), 4):  # the 4 instants of each frame list at once
        group = cases[start : start + 4]
        many = TfMessageEncoder(group[0][0]).encode_many(
            np.array([c[1] for c in group]),
            np.array([c[2] for c in group]),
            np.array([c[3] for c in group]),
        )
        assert many == library[start : start + 4]


def test_relative_poses_are_scipys_rotation_algebra():
    """parent_T_child by the hand-written quaternion algebra (kept: scipy's rounds differently
    in the last bit, which would change the /tf bytes) agrees with scipy's Rotation to a few
    ulps: q = q_parent^-1 q_child, p = R_parent^T (p_child - p_parent)."""
    from master.viewer_messages import relative_poses

    rng = np.random.default_rng(5)
    rows, n = 20, 5
    quat = rng.normal(size=(rows, n, 4))
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    pos = rng.normal(size=(rows, n, 3))
    parent_index = np.array([-1, 0, 1, 1, 3])
    translation, rotation = relative_poses(pos, quat, parent_index)
    eps = np.finfo(float).eps
    for j, parent in enumerate(parent_index):
        child = Rotation.from_quat(quat[:, j])
        if parent < 0:
            expected_q, expected_p = child.as_quat(), pos[:, j]
        else:
            inverse = Rotation.from_quat(quat[:, parent]).inv()
            expected_q = (inverse * child).as_quat()
            expected_p = inverse.apply(pos[:, j] - pos[:, parent])
        np.testing.assert_allclose(rotation[:, j], expected_q, rtol=0, atol=8 * eps)
        np.testing.assert_allclose(translation[:, j], expected_p, rtol=0, atol=32 * eps)


def test_robot_description_is_the_mechanics_model(recording):
    robot = load_robot()
    urdf = decoded(recording, "/robot_description")[0][1].data
    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    reference = pinocchio_model(robot, armature=False, payload=True)
    ref_data = reference.createData()
    rotor = pinocchio_model(robot, armature=True, payload=True)
    rotor_data = rotor.createData()
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        M = pin.crba(model, data, q)
        np.testing.assert_allclose(M, pin.crba(reference, ref_data, q), rtol=0, atol=1e-12)
        # the FMU's mechanics adds the rotors' reflected inertia (armature) on the diagonal
        np.testing.assert_allclose(
            M + np.diag(robot.armature), pin.crba(rotor, rotor_data, q), rtol=0, atol=1e-12
        )
        pin.framesForwardKinematics(model, data, q)
        poses = frame_poses(robot, q)
        for i in range(6):
            frame = model.getFrameId(f"link{i + 1}")
            np.testing.assert_allclose(data.oMf[frame].homogeneous, poses[i + 1], atol=1e-12)


def test_viewer_section_problems_are_reported_with_their_line(tmp_path, fmu_dir):
    bad = "  unit: mechanics\n  frames: [link1, elbow]\n  joint_efforts: torque\n"
    with pytest.raises(ScenarioError) as info:
        run(tmp_path, fmu_dir, bad, "bad")
    text = str(info.value)
    assert "viewer.frames" in text and "elbow" in text and "elbow_pos[1..3]" in text
    assert "viewer.joint_efforts" in text and "'torque'" in text
    assert all(p.line is not None for p in info.value.problems)


def test_foxglove_layout_plots_recorded_signals(recording):
    layout = json.loads((FOXGLOVE_LAYOUT).read_text())
    panels = layout["configById"]
    three_d = panels["3D!robot"]
    assert three_d["followTf"] == "base_link"
    assert three_d["topics"]["/robot_description"]["visible"] is True
    assert three_d["scene"]["transforms"]["enablePreloading"] is True  # /tf preloaded
    for config in panels.values():  # titled for Foxglove and for Lichtblick
        assert config["foxglovePanelTitle"] == config["lichtblickPanelTitle"] != ""
    channels = {
        c.topic: json.loads(c.metadata["fields"])
        for c in read_summary(recording)[0]
        if "fields" in c.metadata
    }
    plotted = set()
    for panel_id, config in panels.items():
        if not panel_id.startswith("Plot!"):
            continue
        for path in config["paths"]:
            topic, _, rest = path["value"].partition(".")
            field, _, index = rest.partition("[")
            assert field in channels[topic], path["value"]
            assert int(index.rstrip("]")) < len(channels[topic][field]), path["value"]
            plotted.add(f"{topic}.{field}")
    assert {"/controller.err", "/drives.i_q", "/drives.tau_m"} <= plotted

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)


def test_validate_reports_the_viewer_section_problems(tmp_path, fmu_dir):
    """What the run would refuse, `cosim validate` says first."""
    from master.scenario import load_scenario
    from master.system import build_system

    path = tmp_path / "bad.yaml"
    path.write_text(
        SCENARIO.format(stop=STOP, viewer="  unit: mechanics\n  frames: [link1, elbow]")
    )
    system, problems = build_system(load_scenario(path), [fmu_dir])
    assert system is None
    assert any(p.key == "viewer.frames" and "elbow" in p.message for p in problems), problems
