# The Figure 16 experiment with elastic gears (the paper's future work): spring + damper
# between each rotor and its link (harmonic-drive class stiffness), the rotors integrated in
# the drivetrain unit, the mechanics without armature. The controller keeps its rigid model.
# The wrist link (0.0004 kg*m^2) on its 3000 N*m/rad gear rings at ~440 Hz, so the mechanics
# and the drivetrain step at 0.1 ms (the coupling must resolve that mode; at 1 ms it diverges).
# The drivetrain steps first and expects the link's state at the start of each of its steps:
# keep the mechanics at the drivetrain's step (max |q - q_ref| 2.3e-4 rad over the run,
# `cosim verify --scenario twin_ctc_elastic`).
name: twin_ctc_elastic
description: computed torque on the full twin with elastic gears
stop_time: 2.5
units:
  controller:
    fmu: controller.fmu
    step: 1.0e-3
    parameters: {mode: computed_torque, trajectory: joint, sample_time: 1.0e-3,
                 model_friction: coulomb_viscous, friction_feedforward: measured}
  drives:
    fmu: drives.fmu
    step: 1.0e-4
    parameters: {fidelity: averaged}
  drivetrain:
    fmu: drivetrain_elastic.fmu
    step: 1.0e-4
    parameters: {friction_model: stribeck, substeps: 1}
  mechanics:
    fmu: mechanics.fmu
    step: 1.0e-4
    parameters: {armature: false}
    inputs: {f_ext: [0, 0, 0, 0, 0, 0]}
connections:
  - mechanics.q -> controller.q_meas
  - mechanics.qd -> controller.qd_meas
viewer:
  unit: mechanics
  frames: [link1, link2, link3, link4, link5, link6]
