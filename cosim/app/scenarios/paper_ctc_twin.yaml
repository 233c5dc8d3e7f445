# Figure 16 of the paper: computed-torque control (Eq. 34, Kp = 100, Kd = 20) of the Eq. 35
# motion on the full twin: Stribeck friction (Eqs. 25-26), gears (Eq. 33) with the rotors'
# inertia, averaged PMSM drives with FOC current loops. The controller's model knows
# Coulomb + viscous friction only (Eq. 32, at the measured speed), as the paper's does.
name: paper_ctc_twin
description: computed torque on the full twin (Figure 16)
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
    parameters: {fidelity: averaged}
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
