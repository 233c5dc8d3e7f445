# Section 3.3 of the paper: the Eq. 22 torques (5 N*m sine, period 2 s) on every joint of the
# ideal robot: no friction, no rotors (armature off), ideal torque sources, rigid gears (the
# ratio cancels: tau_j = n * tau_m_ref = tau). The light wrist spins up to thousands of rad/s,
# so everything steps at 0.1 ms, the mechanics in 5 sub-steps (its error over the first second
# 7e-4 rad with 4, 5e-3 with 2: cosim verify); after ~2 s the motion is chaotic (docs/paper.md,
# "Chaos"), and cosim verify checks the first second only.
name: paper_fd
description: forward dynamics under the Eq. 22 torques, ideal conditions (Section 3.3)
stop_time: 4.0
units:
  controller:
    fmu: controller.fmu
    step: 1.0e-4
    parameters: {mode: open_loop_torque, sample_time: 1.0e-4, encoder_bits: 0}
  drives:
    fmu: drives.fmu
    step: 1.0e-4
    parameters: {fidelity: ideal, tau_peak: [1.0e6, 1.0e6, 1.0e6, 1.0e6, 1.0e6, 1.0e6]}
  drivetrain:
    fmu: drivetrain.fmu
    step: 1.0e-4
    parameters: {friction_model: none}
  mechanics:
    fmu: mechanics.fmu
    step: 1.0e-4
    parameters: {armature: false, substeps: 5}
    inputs: {f_ext: [0, 0, 0, 0, 0, 0]}
connections:
  - mechanics.q -> controller.q_meas
  - mechanics.qd -> controller.qd_meas
viewer:
  unit: mechanics
  frames: [link1, link2, link3, link4, link5, link6]
