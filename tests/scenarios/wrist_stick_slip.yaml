# A stick-slip transition of one joint: only the wrist (joint 6) is commanded, 90 deg in 1 s
# (Eq. 23 profile), by computed torque on the mathematical model of paper_ctc_model (ideal
# drives, so the friction/mechanics coupling is the only co-simulation error; Coulomb +
# viscous friction, T_C = 10 N*m on every joint). The wrist sticks, creeps, and breaks away
# near t = 0.15 s to 1.8 rad/s by 0.26 s; joints 1-5 stay stuck.
# tests/test_stick_slip.py measures it against the monolithic reference.
name: wrist_stick_slip
description: one joint through stick-slip (the wrist)
stop_time: 0.3
units:
  controller:
    fmu: controller.fmu
    step: 1.0e-3
    parameters: {mode: computed_torque, trajectory: joint, sample_time: 1.0e-3, T_motion: 1.0,
                 thetar: [0.0, 0.0, 0.0, 0.0, 0.0, 1.5707963267948966],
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
