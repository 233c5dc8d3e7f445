# The Figure 16 experiment with the inverters switching: centre-aligned SVPWM at 10 kHz, six
# gate signals per axis, 1 us dead time, 325 V DC bus; switching instants exact.
name: twin_ctc_switching
description: computed torque on the full twin with switching inverters
stop_time: 2.5
units:
  controller:
    fmu: controller.fmu
    step: 1.0e-3
    parameters: {mode: computed_torque, trajectory: joint, sample_time: 1.0e-3,
                 model_friction: coulomb_viscous, friction_feedforward: measured}
  drives:
    fmu: drives.fmu
    step: 1.0e-3
    parameters: {fidelity: switching}
  drivetrain:
    fmu: drivetrain.fmu
    step: 1.0e-3
    parameters: {friction_model: stribeck}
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
