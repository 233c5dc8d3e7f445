# The paper's circle (Eqs. 3-4: centre (600, 0, 500) mm, r = 100 mm, ZYZ (0, 180, 180) deg,
# 2 s) as a joint reference through closed-form IK (branch front/up/noflip), tracked by computed
# torque on the full twin (averaged drives, Stribeck friction sized to each joint).
name: twin_circle
description: the Eq. 3-4 circle through closed-form IK on the full twin
stop_time: 2.5
units:
  controller:
    fmu: controller.fmu
    step: 1.0e-3
    parameters: {mode: computed_torque, trajectory: circle, ik_branch: "front,up,noflip", T_motion: 2.0, sample_time: 1.0e-3,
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
    # start on the circle: the closed-form IK solution (front, up, noflip) at t = 0
    parameters: {armature: true,
                 q0: [0.0, -1.358534532938, 0.529356672931, 0.0, 0.829177860007, 0.0]}
    inputs: {f_ext: [0, 0, 0, 0, 0, 0]}
connections:
  - mechanics.q -> controller.q_meas
  - mechanics.qd -> controller.qd_meas
viewer:
  unit: mechanics
  frames: [link1, link2, link3, link4, link5, link6]
