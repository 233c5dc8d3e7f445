# Two complete twins in one cell: the Figure 16 computed-torque experiment (as in
# paper_ctc_twin) on a left arm, and the same controller on a right arm that carries a 5 kg
# payload its controller does not know. Each arm is its own four units; `group` keeps
# auto_connect inside an arm. Each arm's base has its own pose in the cell (the viewer's
# base_xyz and base_yaw: a turn about the vertical, so gravity acts on both alike), and /tf,
# /<arm>/robot_description and /<arm>/joint_states show both robots in one 3D panel.
name: twin_two_arms
description: two full twins side by side, the right one with an unmodelled 5 kg payload
stop_time: 2.5
units:
  left_controller:
    fmu: controller.fmu
    step: 1.0e-3
    group: left
    parameters: {mode: computed_torque, trajectory: joint, sample_time: 1.0e-3,
                 model_friction: coulomb_viscous, friction_feedforward: measured}
  left_drives: {fmu: drives.fmu, step: 1.0e-3, group: left, parameters: {fidelity: averaged}}
  left_drivetrain:
    fmu: drivetrain.fmu
    step: 1.0e-3
    group: left
    parameters: {friction_model: stribeck}
  left_mechanics:
    fmu: mechanics.fmu
    step: 1.0e-3
    group: left
    parameters: {armature: true}
    inputs: {f_ext: [0, 0, 0, 0, 0, 0]}
  right_controller:
    fmu: controller.fmu
    step: 1.0e-3
    group: right
    parameters: {mode: computed_torque, trajectory: joint, sample_time: 1.0e-3,
                 model_friction: coulomb_viscous, friction_feedforward: measured}
  right_drives: {fmu: drives.fmu, step: 1.0e-3, group: right, parameters: {fidelity: averaged}}
  right_drivetrain:
    fmu: drivetrain.fmu
    step: 1.0e-3
    group: right
    parameters: {friction_model: stribeck}
  right_mechanics:
    fmu: mechanics.fmu
    step: 1.0e-3
    group: right
    parameters: {armature: true, payload_mass: 5.0}
    inputs: {f_ext: [0, 0, 0, 0, 0, 0]}
connections:
  - left_mechanics.q -> left_controller.q_meas
  - left_mechanics.qd -> left_controller.qd_meas
  - right_mechanics.q -> right_controller.q_meas
  - right_mechanics.qd -> right_controller.qd_meas
viewer:
  - {unit: left_mechanics, prefix: left, base_xyz: [0.0, 0.8, 0.0], base_yaw: 0.0,
     frames: [link1, link2, link3, link4, link5, link6]}
  - {unit: right_mechanics, prefix: right, base_xyz: [0.0, -0.8, 0.0], base_yaw: 3.141592653589793,
     frames: [link1, link2, link3, link4, link5, link6]}
