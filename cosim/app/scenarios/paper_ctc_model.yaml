# Figure 15 of the paper: computed-torque control of the Eq. 35 motion on the robot's
# mathematical model: gears with the rotors' inertia (Eq. 30), Coulomb + viscous friction
# (Eq. 24, the sign smoothed over w_Coul = w_brk/10), ideal torque sources for the motors.
name: paper_ctc_model
description: computed torque on the mathematical model (Figure 15)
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
    parameters: {fidelity: ideal}
  drivetrain:
    fmu: drivetrain.fmu
    step: 1.0e-3
    parameters: {friction_model: coulomb_viscous}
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
