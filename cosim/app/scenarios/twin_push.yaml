# A 50 N push along base x on the flange from t = 1.0 s to 1.2 s during the Eq. 35 motion
# (full twin, friction sized to each joint): the disturbance an operator's hand would apply
# in a collaborative task.
name: twin_push
description: a 50 N push on the flange during the Eq. 35 motion
stop_time: 2.5
units:
  controller:
    fmu: controller.fmu  # computed torque (Eq. 34) on the Eq. 35 motion: its defaults
    step: 1.0e-3
    parameters: {model_T_C: [10.0, 10.0, 6.0, 1.2, 1.2, 0.3]}  # its model's Coulomb friction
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
events:
  - {time: 1.0, set: "mechanics.f_ext[1]", value: 50.0}
  - {time: 1.2, set: "mechanics.f_ext[1]", value: 0.0}
connections:
  - mechanics.q -> controller.q_meas
  - mechanics.qd -> controller.qd_meas
viewer:
  unit: mechanics
  frames: [link1, link2, link3, link4, link5, link6]
