# Section 3.4 of the paper: inverse-dynamics control. The controller feeds the torques of the
# Eq. 23 motion (10 deg on every joint in 2 s) forward, without feedback, to the ideal robot
# (no friction, no rotors, ideal torque sources, rigid gears).
name: paper_id
description: inverse-dynamics feed-forward of the Eq. 23 motion, ideal conditions (Section 3.4)
stop_time: 2.0
units:
  controller:
    fmu: controller.fmu
    step: 1.0e-3
    parameters: {mode: id_feedforward, trajectory: joint, sample_time: 1.0e-3,
                 thetar: [0.17453292519943295, 0.17453292519943295, 0.17453292519943295,
                          0.17453292519943295, 0.17453292519943295, 0.17453292519943295],
                 T_motion: 2.0, model_armature: false, model_friction: none,
                 friction_feedforward: none, encoder_bits: 0}
  drives:
    fmu: drives.fmu
    step: 1.0e-3
    parameters: {fidelity: ideal}
  drivetrain:
    fmu: drivetrain.fmu
    step: 1.0e-3
    parameters: {friction_model: none}
  mechanics:
    fmu: mechanics.fmu
    step: 1.0e-3
    parameters: {armature: false}
    inputs: {f_ext: [0, 0, 0, 0, 0, 0]}
connections:
  - mechanics.q -> controller.q_meas
  - mechanics.qd -> controller.qd_meas
viewer:
  unit: mechanics
  frames: [link1, link2, link3, link4, link5, link6]
