"""The robot as FMI parameters: what the mechanics and the controller units know of the arm.

A native unit reads no robot file: the arm's data are its parameters, whose start values come
from the packaged robot file, so any FMI host sees and sets them (and a parameter set, .ssv,
carries a calibrated robot). One table for both units, ``robot_parameters.yaml``
(fmu_sources/variable_file.py), the controller's with the prefix ``model_`` (its model of the
arm may be detuned):

- modified DH (Eq. 1, Table 1): ``dh_alpha[1..6]`` (alpha[i-1], rad), ``dh_a[1..6]``
  (a[i-1], m), ``dh_d[1..6]`` (d[i], m), ``dh_theta_offset[1..6]`` (rad);
- ``gravity[1..3]`` (base frame, m/s^2);
- per link k = 1..6 (DH frame k, Eqs. 6-7): ``link<k>_mass`` (kg), ``link<k>_com[1..3]``
  (m), ``link<k>_inertia[1..6]`` about the centre of mass, axes of frame k: xx, yy, zz, xy,
  xz, yz (kg m^2);
- the payload on the flange (frame 6): ``payload_mass``, ``payload_com[1..3]``,
  ``payload_inertia[1..6]`` (the same layout);
- the rotors (Eq. 28, armature J_m n^2): ``n[1..6]`` (gear ratio), ``J_m[1..6]`` (kg m^2);
- with ``limits``: ``q_lower[1..6]``, ``q_upper[1..6]`` (rad), the joint limits.

``cosim`` scenarios may still name a robot file (the parameter ``robot_file`` of such a
unit): :func:`robot_values` turns it into these parameters before the run (cosim.app).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Callable

import numpy as np

from cosim.robot import N_JOINTS, Inertial, Robot
from fmu_sources.variable_file import variable_file
from fmu_sources.variables import Var

N = N_JOINTS
ROBOT_FILE = "robot_file"  # the scenario-level name of a robot file for these parameters
# the inertia tensor's six entries, in the parameters' order: (row, column) of the 3x3
INERTIA_ENTRIES = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
# the table, its bounds among it (fmu_sources/variable_file.py)
FILE = variable_file(Path(__file__).resolve().parent / "robot_parameters.yaml")


def inertia_entries(tensor: np.ndarray) -> list[float]:
    """The six parameter values of a 3x3 inertia tensor."""
    return [float(tensor[r, c]) for r, c in INERTIA_ENTRIES]


def inertia_tensor(entries) -> np.ndarray:
    """The 3x3 tensor of six parameter values."""
    tensor = np.zeros((3, 3))
    for value, (r, c) in zip(entries, INERTIA_ENTRIES):
        tensor[r, c] = tensor[c, r] = value
    return tensor


def robot_variables(robot: Robot, prefix: str = "", limits: bool = False) -> list[Var]:
    """The robot's parameters (see the module docstring), start values from ``robot``."""
    table = dict(sources={"robot": robot}, prefix=prefix)
    v = FILE.variables("arm", **table)
    for what, inertial in [
        *((f"link{k}", b) for k, b in enumerate(robot.links, 1)),
        ("payload", robot.payload),
    ]:
        body = {
            "mass": inertial.mass,
            "com": inertial.com,
            "inertia": inertia_entries(inertial.inertia),
        }
        v += FILE.variables("body", sources={"body": body}, fill={"body": what}, prefix=prefix)
    v += FILE.variables("rotors", **table)
    if limits:
        v += FILE.variables("limits", **table)
    return v


def robot_values(robot: Robot, prefix: str = "", limits: bool = False) -> dict[str, float]:
    """The parameter values of ``robot`` (name -> value), e.g. for a robot file named in a
    scenario."""
    return {v.name: v.start for v in robot_variables(robot, prefix, limits)}


def robot_from_values(
    value: Callable[[str], np.ndarray], base: Robot, prefix: str = "", limits: bool = False
) -> Robot:
    """``base`` with the arm of the parameters (the Python reference units' path):
    ``value(name)`` gives an array variable's values (or a scalar's, as shape (1,))."""

    def body(what: str) -> Inertial:
        return Inertial(
            float(value(f"{prefix}{what}_mass")[0]),
            np.array(value(f"{prefix}{what}_com"), float),
            inertia_tensor(value(f"{prefix}{what}_inertia")),
        )

    arm = dict(
        alpha=np.array(value(f"{prefix}dh_alpha"), float),
        a=np.array(value(f"{prefix}dh_a"), float),
        d=np.array(value(f"{prefix}dh_d"), float),
        theta_offset=np.array(value(f"{prefix}dh_theta_offset"), float),
        gravity=np.array(value(f"{prefix}gravity"), float),
        links=tuple(body(f"link{k}") for k in range(1, N + 1)),
        payload=body("payload"),
        gear_ratio=np.array(value(f"{prefix}n"), float),
        motors=replace(base.motors, J_m=np.array(value(f"{prefix}J_m"), float)),
    )
    if limits:
        arm.update(
            q_lower=np.array(value(f"{prefix}q_lower"), float),
            q_upper=np.array(value(f"{prefix}q_upper"), float),
        )
    return replace(base, **arm)


def robot_file_values(variables, path) -> dict[str, float] | str:
    """A scenario's ``robot_file`` for a unit with the robot parameters (the FMU's
    ``variables``: name -> master.fmu.Variable): the values of the file's arm for them, or
    why not (the file's problems, or a unit without robot parameters)."""
    from cosim.robot import RobotFileError, load_robot

    prefix = next((p for p in ("", "model_") if f"{p}dh_alpha[1]" in variables), None)
    if prefix is None:
        return "this unit has no robot parameters (dh_alpha, link1_mass, ...) for a robot file"
    if not isinstance(path, str) or not path:
        return f"expected the path of a robot file, got {path!r}"
    try:
        robot = load_robot(path)
    except RobotFileError as exc:
        return str(exc)
    values = robot_values(robot, prefix, limits=f"{prefix}q_lower[1]" in variables)
    return {name: value for name, value in values.items() if name in variables}
