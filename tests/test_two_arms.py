"""Several instances of one FMU: two complete twins in one cell (twin_two_arms), each arm
its own four units with its own parameters. Each arm's recorded motion equals a one-arm run
of the same parameters, and the viewer channels show both robots: /tf frames, a
robot_description and joint states per arm, each arm on its own base pose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from helpers_mcap import decoded
from cosim.app.locations import SCENARIO_DIR, build_stale_fmus, fmu_dir
from master.run import run_scenario
from master.viewer import urdf_joints

STOP_S = 0.2


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    build_stale_fmus()
    out = tmp_path_factory.mktemp("arms")
    runs = {
        "two": ("twin_two_arms", []),
        "left": ("paper_ctc_twin", []),
        "right": ("paper_ctc_twin", ["mechanics.payload_mass=5.0"]),
    }
    for label, (name, overrides) in runs.items():
        run_scenario(
            SCENARIO_DIR / f"{name}.yaml",
            out / f"{label}.mcap",
            overrides,
            stop_time=STOP_S,
            fmu_search=[fmu_dir()],
            progress=False,
        )
    return {label: decoded(out / f"{label}.mcap") for label in runs}


@pytest.mark.parametrize("arm", ["left", "right"])
def test_each_arm_moves_as_its_one_arm_run(recordings, arm):
    two, one = recordings["two"], recordings[arm]
    for signal in ("q", "qd"):
        both = np.array([list(getattr(m, signal)) for _, m in two[f"/{arm}_mechanics"]])
        alone = np.array([list(getattr(m, signal)) for _, m in one["/mechanics"]])
        assert both.shape == alone.shape == (round(STOP_S / 1e-3) + 1, 6)
        assert np.abs(both - alone).max() <= 1e-12, signal
    # the payload the right controller does not know makes a difference: a real check
    left = np.array([list(m.q) for _, m in two["/left_mechanics"]])
    right = np.array([list(m.q) for _, m in two["/right_mechanics"]])
    assert np.abs(left - right).max() > 1e-5


def test_both_robots_are_in_the_viewer(recordings):
    two = recordings["two"]
    frames = {}
    for _, message in two["/tf"]:
        for transform in message.transforms:
            frames[transform.child_frame_id] = transform
    for arm, y, yaw in (("left", 0.8, 0.0), ("right", -0.8, math.pi)):
        urdf = two[f"/{arm}/robot_description"][0][1].data
        joints = [j for j in urdf_joints(urdf) if j.type == "revolute"]
        # every moving URDF joint's child has a transform from the same parent on /tf
        assert all(frames[j.child].header.frame_id == j.parent for j in joints)
        assert {j.child for j in joints} == {f"{arm}/link{k}" for k in range(1, 7)}
        base = frames[f"{arm}/base_link"]  # a geometry_msgs/TransformStamped
        assert base.header.frame_id == "world"
        shift, turn = base.transform.translation, base.transform.rotation
        assert (shift.x, shift.y, shift.z) == (0.0, y, 0.0)
        rotation = [turn.x, turn.y, turn.z, turn.w]
        assert np.allclose(rotation, [0, 0, math.sin(yaw / 2), math.cos(yaw / 2)], atol=1e-15)
        states = two[f"/{arm}/joint_states"]
        assert list(states[0][1].name) == [j.name for j in joints]
        q = {t: list(m.q) for t, m in two[f"/{arm}_mechanics"]}
        assert all(list(m.position) == q[t] for t, m in states)
