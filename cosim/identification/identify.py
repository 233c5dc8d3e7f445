"""From measurements to an identified robot: the estimate, a consistent set of link
inertials, and the robot file that holds them."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from cosim.identification.consistent import consistent_parameters, is_consistent
from cosim.identification.data import Measurements, prepare
from cosim.identification.estimate import Estimate, estimate
from cosim.identification.excited import check_conditioning, check_joints, check_length
from cosim.identification.regressor import BaseParameters, PARAMS_PER_LINK, inertial_parameters
from cosim.robot import Friction, Inertial, Robot

N = 6


@dataclass(frozen=True)
class Identified:
    robot: Robot  # the prior with the identified links and friction
    base: BaseParameters
    estimate: Estimate
    beta_true_prior: np.ndarray  # the prior's base parameters (for the report)
    phi: np.ndarray  # (60,) the consistent full parameters written
    beta_written: np.ndarray  # E phi: the written file's base parameters
    samples: object  # the prepared samples (t, q, qd, qdd, tau)


def identify(measurements: Measurements, prior: Robot, source: str = "") -> Identified:
    """Identify ``prior``'s links and friction from ``measurements`` (its kinematics, gears and
    motors, the rotor inertia among them, are kept). MeasurementError (prefixed ``source``)
    for data that cannot identify them: too short, a joint not excited, the parameters not
    determined (:mod:`cosim.identification.excited`)."""
    base = BaseParameters.of(prior)
    samples = prepare(measurements)
    check_length(samples, base.rank + 3 * N, measurements.t, source)
    check_joints(samples, prior.friction.w_brk, source)
    est = estimate(prior, base, samples)
    check_conditioning(est, source)
    phi_prior = inertial_parameters(prior)
    phi = consistent_parameters(base.E, est.beta, est.beta_std, phi_prior)
    if not is_consistent(phi):
        raise ValueError("no physically consistent set of link inertials found")
    links = tuple(_inertial(phi[k * PARAMS_PER_LINK : (k + 1) * PARAMS_PER_LINK]) for k in range(N))
    T_C = np.maximum(est.T_C, 0.0)
    friction = Friction(
        "stribeck", np.maximum(est.T_brk, T_C), est.w_brk, T_C, np.maximum(est.f_v, 0.0)
    )
    zero = Inertial(0.0, np.zeros(3), np.zeros((3, 3)))  # the payload is in link 6 now
    robot = replace(prior, links=links, payload=zero, friction=friction)
    return Identified(robot, base, est, base.E @ phi_prior, phi, base.E @ phi, samples)


def _inertial(p: np.ndarray) -> Inertial:
    """Pinocchio dynamic parameters (about the frame origin) -> mass, CoM, tensor about CoM."""
    m, c = p[0], p[1:4] / p[0]
    ixx, ixy, iyy, ixz, iyz, izz = p[4:]
    I_o = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    I_c = I_o - m * (c @ c * np.eye(3) - np.outer(c, c))
    return Inertial(float(m), c, 0.5 * (I_c + I_c.T))


def write_robot_file(identified: Identified, prior_path: Path, out: Path, note: str) -> None:
    """The prior robot file with its inertial, payload and friction sections replaced (the
    rest, comments included, kept): friction lists of six, the model stribeck."""
    from ruamel.yaml import YAML
    from ruamel.yaml.comments import CommentedMap, CommentedSeq

    yaml = YAML()
    yaml.width = 100
    with open(prior_path) as handle:
        doc = yaml.load(handle)
    robot = identified.robot

    def row(values, digits=7):
        seq = CommentedSeq([float(f"{v:.{digits}g}") for v in values])
        seq.fa.set_flow_style()
        return seq

    links = CommentedSeq()
    for link in robot.links:
        entry = CommentedMap()
        entry["mass"] = float(f"{link.mass:.7g}")
        entry["com"] = row(link.com)
        tensor = CommentedSeq([row(r) for r in link.inertia])
        tensor.fa.set_flow_style()
        entry["inertia"] = tensor
        links.append(entry)
    doc["name"] = f"{doc['name']}_identified"
    doc["inertial"] = links
    if "payload" in doc:
        zero = CommentedSeq([row([0, 0, 0]) for _ in range(3)])
        zero.fa.set_flow_style()
        doc["payload"] = {"mass": 0.0, "com": row([0, 0, 0]), "inertia": zero}
    fr = robot.friction
    friction = CommentedMap()
    friction["model"] = "stribeck"
    friction["breakaway_torque"] = row(fr.T_brk)
    friction["breakaway_velocity"] = row(fr.w_brk)
    friction["coulomb_torque"] = row(fr.T_C)
    friction["viscous_coefficient"] = row(fr.f_v)
    doc["friction"] = friction
    doc.yaml_set_start_comment(note)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w") as handle:
        yaml.dump(doc, handle)
