"""The controller unit's computed-torque law as the client of an external unit
(docs/external.md): a controller outside the twin, in its own process, that closes the loop the
way controller.fmu does (Section 5, Eq. 34)::

    python -m cosim.ctc_client --address udp://127.0.0.1:47000 [--robot FILE] [--runs N]

It computes what controller.fmu computes with paper_ctc_twin's settings (mode computed_torque,
trajectory joint: the Eq. 23/35 motion, model_friction coulomb_viscous, friction_feedforward
measured, velocity_source encoder_difference, the robot file's gains, encoder and motion), in
the same order of operations (cosim.control.computed_torque_rnea) and at the same sample
instants (t0, then t0 + Ts, t0 + 2 Ts ... added up as the unit adds them, Ts the unit's step),
so a run with it in place of controller.fmu records the same numbers to the bit.

The layout must have the input ``q_meas`` (6; ``qd_meas`` may be there, unused) and any of the
unit's outputs ``tau_m_ref``, ``tau_ref``, ``q_ref``, ``qd_ref``, ``qdd_ref``, ``err``,
``qd_est`` (arrays of 6, or single elements).
"""

from __future__ import annotations

import argparse
import re
import sys

import numpy as np

from cosim.client import Layout, serve
from cosim.control import (
    KD_EQ36_1_S,
    KP_EQ36_1_S2,
    ControllerModel,
    DifferenceVelocity,
    Encoder,
    Gains,
    computed_torque_rnea,
)
from cosim.robot import Robot, RobotFileError, load_robot
from cosim.trajectory import eq23_profile

OUTPUTS = ("tau_m_ref", "tau_ref", "q_ref", "qd_ref", "qdd_ref", "err", "qd_est")
N = 6


class ComputedTorque:
    """One run's controller: Eq. 34 on the controller's model at each sample instant."""

    def __init__(self, robot: Robot, layout: Layout):
        ctc = robot.paper["ctc_motion"]
        self.theta0 = np.deg2rad(ctc["theta0_deg"])
        self.thetar = np.deg2rad(ctc["thetar_deg"])
        self.T = float(ctc["T"])
        self.gains = Gains(np.full(N, KP_EQ36_1_S2), np.full(N, KD_EQ36_1_S))  # Eq. 36
        self.model = ControllerModel(robot, armature=True, friction_model="coulomb_viscous")
        self.n = robot.gear_ratio.copy()
        self.encoder = Encoder(self.n, robot.drive.encoder_bits)
        self.Ts = layout.step_s
        self.q_meas = layout.input("q_meas")
        if not isinstance(self.q_meas, slice) or self.q_meas.stop - self.q_meas.start != N:
            raise ValueError(f"q_meas must be an input of {N} elements")
        self.picks = np.array([self._pick(name) for name, _, _ in layout.outputs], dtype=np.intp)
        self.held = np.zeros(len(OUTPUTS) * N)  # the outputs of the last sample, OUTPUTS order
        self.velocity = None
        self.next_sample = layout.t0_s

    @staticmethod
    def _pick(name: str) -> int:
        """Where a layout's output sits in ``held`` (an output of controller.fmu)."""
        match = re.fullmatch(r"(\w+)\[(\d)\]", name)
        base, index = (match.group(1), int(match.group(2))) if match else (name, 0)
        if base not in OUTPUTS or not 1 <= index <= N:
            raise ValueError(
                f"output {name!r} is not one of the controller's ("
                f"{', '.join(f'{o}[1..{N}]' for o in OUTPUTS)})"
            )
        return OUTPUTS.index(base) * N + index - 1

    def _sample(self, t: float, q_meas: np.ndarray) -> None:
        """controller.fmu's sample at t: encoder, differenced speed, reference, Eq. 34."""
        q = self.encoder.joint_angle(q_meas)
        if self.velocity is None:  # the first sample: at rest by the difference of one sample
            self.velocity = DifferenceVelocity(q, self.Ts)
        qd = self.velocity.update(q)
        q_d, qd_d, qdd_d = eq23_profile(t, self.theta0, self.thetar, self.T)
        tau = computed_torque_rnea(
            self.model, self.gains, q, qd, q_d, qd_d, qdd_d, friction_speed=qd
        )
        self.held[:] = np.concatenate([tau / self.n, tau, q_d, qd_d, qdd_d, q_d - q, qd])
        self.next_sample = t + self.Ts

    def step(self, t: float, inputs: np.ndarray) -> np.ndarray:
        """The INIT (the first call: a sample at the start) or a step from t: every sample
        instant before its end, as the unit's doStep takes them."""
        q_meas = inputs[self.q_meas]
        if self.velocity is None:
            self._sample(t, q_meas)
        else:
            end, tolerance = t + self.Ts, 1e-9 * self.Ts
            while self.next_sample < end - tolerance:
                if self.next_sample < t - tolerance:  # a step that skipped samples
                    self.next_sample = t
                self._sample(self.next_sample, q_meas)
        return self.held[self.picks]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m cosim.ctc_client",
        description="controller.fmu's computed-torque law as an "
        "external unit's client (docs/external.md)",
    )
    parser.add_argument(
        "--address",
        default="udp://127.0.0.1:47000",
        help="where to answer the master (default udp://127.0.0.1:47000)",
    )
    parser.add_argument("--robot", help="robot file (default: the packaged one)")
    parser.add_argument(
        "--runs",
        type=int,
        default=1,
        help="runs to serve before exiting (0: until stopped; default 1)",
    )
    args = parser.parse_args(argv)
    try:
        robot = load_robot(args.robot) if args.robot else load_robot()
    except RobotFileError as exc:
        print(f"cosim.ctc_client: {exc}", file=sys.stderr)
        return 2
    try:
        serve(
            args.address,
            lambda layout: ComputedTorque(robot, layout).step,
            runs=args.runs or None,
            name="cosim.ctc_client",
        )
    except ValueError as exc:  # the address
        print(f"cosim.ctc_client: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
