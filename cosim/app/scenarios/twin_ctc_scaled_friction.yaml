# The Figure 16 experiment with friction sized to each joint: the paper puts T_C = 10 N*m and
# T_brk = 13 N*m on every joint, which is ~1 % of joint 1's peak torque but ~30 % of joint 6's,
# and the wrist sticks (README). Here T_C is ~1 % of each joint's peak torque (n * tau_peak),
# T_brk = 1.3 T_C, and the wrist tracks.
name: twin_ctc_scaled_friction
description: computed torque on the full twin, friction scaled to each joint's size
stop_time: 2.5
units:
  controller:
    fmu: controller.fmu
    step: 1.0e-3
    parameters: {mode: computed_torque, trajectory: joint, sample_time: 1.0e-3,
                 model_friction: coulomb_viscous, friction_feedforward: measured,
                 model_T_C: [10.0, 10.0, 6.0, 1.2, 1.2, 0.3]}
  drives:
    fmu: drives.fmu
    step: 1.0e-3
    parameters: {fidelity: averaged}
  drivetrain:
    fmu: drivetrain.fmu
    step: 1.0e-3
    parameters: {friction_model: stribeck,
                 T_C: [10.0, 10.0, 6.0, 1.2, 1.2, 0.3],
                 T_brk: [13.0, 13.0, 7.8, 1.56, 1.56, 0.39]}
  mechanics:
    fmu: mechanics.fmu
    step: 1.0e-3
    parameters: {armature: true}
    inputs: {f_ext: [0, 0, 0, 0, 0, 0]}
connections:
  - mechanics.q -> controller.q_meas
  - mechanics.qd -> controller.qd_meas
viewer:
  unit: mechanics
  frames: [link1, link2, link3, link4, link5, link6]
