# An identification experiment on the full twin: the controller tracks a finite Fourier series
# per joint (base frequency 0.1 Hz, five harmonics, starting at rest at q = 0) under computed
# torque, for two periods. The wrist's gains are raised (its friction is large against its
# inertia), friction is fed forward at the reference speed (at the measured speed it pushes a
# moving wrist on), and the mechanics take five sub-steps per step through the wrist's
# stick-slip. The coefficients come from cosim.excitation.design_excitation on the
# shipped robot file (seed 0, 60 iterations): every joint stays inside its joint limits less 10 degrees, a
# quarter of its motor's top speed, the accelerations of cosim.excitation.QDD_MAX and 70 % of
# its peak torque; the condition number of the base regressor over a period is 23.3
# (`cosim excitation`, 150 iterations, reaches 14.6 and writes such a scenario). `cosim identify runs/twin_excitation.mcap` identifies
# the robot from the encoders and motor currents of this run (docs/calibration.md).
name: twin_excitation
description: Fourier-series excitation on the full twin, for identification
stop_time: 20.0
units:
  controller:
    fmu: controller.fmu
    step: 1.0e-3
    parameters:
      mode: computed_torque
      trajectory: fourier
      sample_time: 1.0e-3
      model_friction: coulomb_viscous
      friction_feedforward: reference
      kp: [100, 100, 100, 2500, 2500, 2500]
      kd: [20, 20, 20, 100, 100, 100]
      theta0: [0, 0, 0, 0, 0, 0]
      fourier_frequency: 0.1
      fourier_a: [-0.2683, 0.0332, -0.1991, 0.4074, 0.0268, 0.4064, -0.1995, -0.0749, -0.1421,
                  0.0101, -0.0722, -0.1611, -0.1120, 0.1038, 0.2415, 0.4875, 0.0759, -0.0924,
                  -0.2537, -0.2173, -0.1481, -0.0861, 0.1382, -0.1128, 0.2088, -0.4166,
                  -0.1689, 0.2533, 0.2043, 0.1279]
      fourier_b: [-0.4359, -0.3861, 0.0159, 0.7731, -0.3864, -0.2750, -0.2683, 0.2961, -0.2813,
                  0.2097, 0.0351, -0.0359, 0.2646, -0.3034, 0.0913, 0.8936, -0.0005, -0.0252,
                  -0.1610, -0.0346, -0.5441, -0.2364, 0.0408, -0.0955, 0.2553, -1.7973,
                  0.0251, -0.0823, 0.1600, 0.2708]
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
    parameters: {armature: true, substeps: 5}
    inputs: {f_ext: [0, 0, 0, 0, 0, 0]}
connections:
  - mechanics.q -> controller.q_meas
  - mechanics.qd -> controller.qd_meas
