# A study of the Figure 16 experiment (computed torque on the full twin, scenarios/
# paper_ctc_twin.yaml): how much do friction uncertainty, an unmodelled payload, the gains and
# the drives' fidelity change the tracking error, the motors' peak current and torque and the
# energy drawn from the DC bus? 32 seeded random variants (Monte Carlo over the axes):
#
#   cosim sweep sweeps/friction_payload.yaml            # LocalCluster, one worker per core
#   cosim plot runs/sweeps/friction_payload             # each metric against each axis
#
# Every variant is `cosim run scenarios/paper_ctc_twin.yaml --set ...` (the table's
# `overrides` column holds the exact --set list, to rerun one variant alone).
name: friction_payload
description: friction +-20 %, payload 0-10 kg, gains, drives fidelity on the Figure 16 run
scenario: ../scenarios/paper_ctc_twin.yaml
stop_time: 2.5
combine: sample
samples: 32
seed: 2024
axes:
  # Coulomb and breakaway friction (Eqs. 25-26) scaled together by one factor in [0.8, 1.2];
  # the base values are the drivetrain FMU's (T_C = 10, T_brk = 13 N*m). The controller's
  # model keeps the nominal friction, so this is model error.
  friction:
    targets: [drivetrain.T_C, drivetrain.T_brk]
    random: uniform
    relative: 0.2
  # a payload on the flange that the plant carries and the controller does not know
  mechanics.payload_mass: {random: uniform, low: 0.0, high: 10.0}
  # PD gains of Eq. 34 (the paper: Kp = 100, Kd = 20), picked from these values
  controller.kp: [50.0, 100.0, 200.0]
  controller.kd: [10.0, 20.0, 30.0]
  # the inverter model of the drives unit
  drives.fidelity: [ideal, averaged]
