"""URDF export of a :class:`~cosim.robot.Robot` (for viewers and for other tools).

Links are named ``base_link``, ``link1`` .. ``link6`` and ``flange``; joints ``joint1`` ..
``joint6`` (revolute about their DH z axis) and ``flange_joint`` (fixed). Each link frame is
its DH frame, so a viewer's TF tree matches :func:`cosim.kinematics.frame_poses`. Visuals are
simple cylinders along the DH offsets plus one per joint axis. The rotor inertia (armature)
has no URDF element; it is applied by whoever builds the dynamics.
"""

from __future__ import annotations

from xml.sax.saxutils import escape

import numpy as np

from cosim.robot import N_JOINTS, Robot, dh_placement

LINK_RADIUS = 0.045  # m, visual only
COLORS = ["0.95 0.55 0.1 1", "0.85 0.85 0.85 1"]


def _num(x: float) -> str:
    return repr(float(x))


def _vec(v) -> str:
    return " ".join(_num(x) for x in v)


def rotation_to_rpy(R: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed X, Y, Z axes: R = Rz(y) Ry(p) Rx(r)) of a rotation matrix."""
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    if np.hypot(R[0, 0], R[1, 0]) < 1e-12:  # gimbal lock: put everything into yaw
        return np.array([0.0, pitch, np.arctan2(-R[0, 1], R[1, 1])])
    return np.array([np.arctan2(R[2, 1], R[2, 2]), pitch, np.arctan2(R[1, 0], R[0, 0])])


def _cylinder_along(vector: np.ndarray, start: np.ndarray, radius: float, color: str) -> str:
    length = float(np.linalg.norm(vector))
    z = vector / length
    # rotation taking local z to the vector (Rodrigues about z x vector)
    axis = np.cross([0.0, 0.0, 1.0], z)
    s, c = np.linalg.norm(axis), z[2]
    if s < 1e-12:
        R = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        k = axis / s
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        R = np.eye(3) + s * K + (1 - c) * K @ K
    middle = start + vector / 2
    return (
        f'    <visual><origin xyz="{_vec(middle)}" rpy="{_vec(rotation_to_rpy(R))}"/>'
        f'<geometry><cylinder radius="{_num(radius)}" length="{_num(length)}"/></geometry>'
        f'<material name="c{color.replace(" ", "_")}"><color rgba="{color}"/></material>'
        f"</visual>\n"
    )


def _link_visuals(robot: Robot, i: int) -> str:
    """Cylinders of link i (0-based): its joint axis, then the DH offsets to the next frame."""
    color = COLORS[i % 2]
    xml = _cylinder_along(
        np.array([0, 0, 0.12]), np.array([0, 0, -0.06]), LINK_RADIUS * 1.2, COLORS[0]
    )
    if i + 1 < N_JOINTS:
        T_next = dh_placement(robot, i + 1)
        # Eq. 1: a[i] along x_i first, then d[i+1] along z_{i+1}
        along_x = np.array([robot.a[i + 1], 0.0, 0.0])
        along_z = T_next[:3, 3] - along_x
        start = np.zeros(3)
        for segment in (along_x, along_z):
            if np.linalg.norm(segment) > 1e-9:
                xml += _cylinder_along(segment, start, LINK_RADIUS, color)
                start = start + segment
    else:
        xml += _cylinder_along(np.array([0, 0, 0.02]), np.array([0, 0, -0.02]), 0.04, color)
    return xml


def _inertial(mass: float, com, inertia) -> str:
    I = np.asarray(inertia)  # noqa: E741
    return (
        f'    <inertial><origin xyz="{_vec(com)}" rpy="0 0 0"/><mass value="{_num(mass)}"/>'
        f'<inertia ixx="{_num(I[0, 0])}" ixy="{_num(I[0, 1])}" ixz="{_num(I[0, 2])}" '
        f'iyy="{_num(I[1, 1])}" iyz="{_num(I[1, 2])}" izz="{_num(I[2, 2])}"/></inertial>\n'
    )


def to_urdf(robot: Robot, payload: bool = True) -> str:
    """URDF text of ``robot`` (payload merged into link 6 when ``payload``)."""
    links = robot.link_inertials(payload)
    base_visual = _cylinder_along(
        np.array([0, 0, robot.d[0] - 0.06]), np.zeros(3), 0.08, "0.3 0.3 0.3 1"
    )
    parts = [
        f'<?xml version="1.0"?>\n<robot name="{escape(robot.name)}">\n',
        f'  <link name="base_link">\n{base_visual}  </link>\n',
    ]
    parent = "base_link"
    for i, link in enumerate(links):
        T = dh_placement(robot, i)
        effort = robot.motors.tau_peak[i] * robot.gear_ratio[i]
        velocity = robot.motors.omega_max[i] / robot.gear_ratio[i]
        parts.append(
            f'  <link name="link{i + 1}">\n{_inertial(link.mass, link.com, link.inertia)}'
            f"{_link_visuals(robot, i)}  </link>\n"
            f'  <joint name="joint{i + 1}" type="revolute"><parent link="{parent}"/>'
            f'<child link="link{i + 1}"/>'
            f'<origin xyz="{_vec(T[:3, 3])}" rpy="{_vec(rotation_to_rpy(T[:3, :3]))}"/>'
            f'<axis xyz="0 0 1"/><limit lower="{_num(robot.q_lower[i])}" '
            f'upper="{_num(robot.q_upper[i])}" effort="{_num(effort)}" '
            f'velocity="{_num(velocity)}"/></joint>\n'
        )
        parent = f"link{i + 1}"
    parts.append(
        '  <link name="flange"/>\n'
        '  <joint name="flange_joint" type="fixed"><parent link="link6"/>'
        '<child link="flange"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>\n'
        "</robot>\n"
    )
    return "".join(parts)
