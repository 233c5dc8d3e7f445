# The controller unit's variables (fmu_sources/variable_file.py): the options, the
# controller's model of the arm (the robot parameters with the prefix model_, inserted), the
# gains and references, the signals. Start values from the packaged robot file ({robot: ...})
# and the code's constants ({code: ...}).
bounds:  # physically meaningful ranges (FMI min/max; the front end refuses a value outside them)
  DISPLACEMENT_RAD: 12.566370614359172  # 4 pi: Eq. 23's thetar, two turns either way
  MEASURED_RAD: 1.0e6  # q_meas: a free joint may turn many times (paper_fd's wrist: 1.6e4 rad)
  SPEED_RAD_S: 1.0e6
  TORQUE_N_M: 1.0e5
variables:
  - name: mode
    causality: parameter
    variability: fixed
    type: Enumeration
    items: {code: MODES}
    declared_type: ControlMode
    start: computed_torque
    description: "control law: {items}"
  - name: trajectory
    causality: parameter
    variability: fixed
    type: Enumeration
    items: [joint, circle, hold, fourier]
    declared_type: Trajectory
    start: joint
    description: >-
      reference: joint (Eq. 23), circle (Eqs. 3-4 via closed-form IK), hold (theta0), fourier
      (excitation series from theta0, at rest)
  - name: velocity_source
    causality: parameter
    variability: fixed
    type: Enumeration
    items: [encoder_difference, measured]
    declared_type: VelocitySource
    start: encoder_difference
    description: encoder_difference (the paper) or measured (the qd_meas input)
  - name: friction_feedforward
    causality: parameter
    variability: fixed
    type: Enumeration
    items: {code: FRICTION_FEEDFORWARD}
    declared_type: FrictionFeedforward
    start: measured
    description: friction term of f (Eq. 32) at the measured or the reference speed, or none
  - name: model_friction
    causality: parameter
    variability: fixed
    type: Enumeration
    items: {code: MODELS}
    declared_type: FrictionModel
    start: coulomb_viscous
    description: "friction model of the controller's model: {items}"
  - name: ik_branch
    causality: parameter
    variability: fixed
    type: Enumeration
    items: {code: IK_BRANCHES}
    declared_type: IkBranch
    start: {code: IK_NEAREST}
    description: >-
      closed-form IK branch 'shoulder,elbow,wrist' (e.g. front,up,noflip), or nearest: the
      solution nearest the previous sample's
  - name: sample_time
    causality: parameter
    variability: fixed
    start: 1.0e-3
    unit: s
    min: 1.0e-6
    max: 10.0
    description: controller sample period
  - name: encoder_bits
    causality: parameter
    variability: fixed
    type: Integer
    start: {robot: drive.encoder_bits}
    min: 0
    max: 48
    description: "motor encoder resolution, counts per revolution = 2**bits (0: ideal)"
  - name: model_T_C
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: friction.T_C}
    description: Coulomb friction of the controller's model
    unit: N.m
    min: 0.0
    max: TORQUE_N_M
  - name: model_T_brk
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: friction.T_brk}
    description: breakaway friction of the controller's model (stribeck)
    unit: N.m
    min: 0.0
    max: TORQUE_N_M
  - name: model_w_brk
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: friction.w_brk}
    unit: rad/s
    min: 0.0
    max: 1.0e3
    description: breakaway velocity of the controller's model (> 0)
  - name: model_f_v
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: friction.f_v}
    unit: N.m.s/rad
    min: 0.0
    max: TORQUE_N_M
    description: viscous friction of the controller's model
  - name: model_armature
    causality: parameter
    variability: fixed
    type: Boolean
    start: true
    description: the controller's model includes the rotor inertia J_m n^2
  - insert: robot_parameters
  - name: kp
    size: 6
    causality: parameter
    variability: tunable
    start: {code: KP_1_S2}
    unit: 1/s2
    min: 0.0
    max: 1.0e7
    description: "proportional gain (Eq. 34; in pd_gravity it is read as N*m/rad)"
  - name: kd
    size: 6
    causality: parameter
    variability: tunable
    start: {code: KD_1_S}
    unit: 1/s
    min: 0.0
    max: 1.0e5
    description: "derivative gain (Eq. 34; in pd_gravity it is read as N*m*s/rad)"
  - name: theta0
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: paper.ctc_motion.theta0_deg, from: deg}
    description: Eq. 23 initial angle
    unit: rad
    range: +-robot_parameters.ANGLE_RAD
  - name: thetar
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: paper.ctc_motion.thetar_deg, from: deg}
    unit: rad
    range: +-DISPLACEMENT_RAD
    description: Eq. 23 displacement (Eq. 35 defaults)
  - name: fourier_frequency
    causality: parameter
    variability: fixed
    start: 0.1
    unit: Hz
    min: 1.0e-4
    max: 1.0e3
    description: "fourier: base frequency w_f / (2 pi) of the excitation series"
  - name: fourier_a
    size: {code: FOURIER_COEFFICIENTS}
    causality: parameter
    variability: fixed
    start: 0.0
    unit: rad/s
    min: -1.0e3
    max: 1.0e3
    description: >-
      fourier: cosine coefficients of qd, joint-major (joint i harmonic l at (i-1)*5 + l)
  - name: fourier_b
    size: {code: FOURIER_COEFFICIENTS}
    causality: parameter
    variability: fixed
    start: 0.0
    unit: rad/s
    min: -1.0e3
    max: 1.0e3
    description: "fourier: sine coefficients of qd, joint-major"
  - name: T_motion
    causality: parameter
    variability: fixed
    start: {robot: paper.ctc_motion.T}
    unit: s
    min: 1.0e-3
    max: 1.0e5
    description: Eq. 23 / Eq. 3 motion time
  - name: circle_center
    size: 3
    causality: parameter
    variability: fixed
    start: {robot: paper.circle.center}
    unit: m
    range: +-robot_parameters.LENGTH_M
    description: Eq. 4 centre
  - name: circle_radius
    causality: parameter
    variability: fixed
    start: {robot: paper.circle.radius}
    unit: m
    min: 0.0
    max: robot_parameters.LENGTH_M
    description: Eq. 4 radius
  - name: circle_zyz
    size: 3
    causality: parameter
    variability: fixed
    start: {robot: paper.circle.zyz_deg, from: deg}
    description: Eq. 4 flange orientation
    unit: rad
    range: +-robot_parameters.ANGLE_RAD
  - name: tau_amplitude
    causality: parameter
    variability: fixed
    start: {robot: paper.fd_torque.amplitude}
    unit: N.m
    range: +-TORQUE_N_M
    description: Eq. 22 amplitude (open_loop_torque)
  - name: tau_period
    causality: parameter
    variability: fixed
    start: {robot: paper.fd_torque.period}
    unit: s
    min: 1.0e-6
    max: 1.0e6
    description: Eq. 22 period
  - name: q_meas
    size: 6
    causality: input
    unit: rad
    range: +-MEASURED_RAD
    description: measured joint angle
  - name: qd_meas
    size: 6
    causality: input
    unit: rad/s
    range: +-SPEED_RAD_S
    description: measured joint speed (used with velocity_source = measured)
  - name: tau_m_ref
    size: 6
    causality: output
    unit: N.m
    initial_depends: [q_meas, qd_meas]
    description: motor torque command (Eq. 34, after diag(1/n))
  - name: tau_ref
    size: 6
    causality: output
    unit: N.m
    initial_depends: [q_meas, qd_meas]
    description: joint torque command (before diag(1/n))
  - {name: q_ref, size: 6, causality: output, unit: rad, description: reference angle}
  - {name: qd_ref, size: 6, causality: output, unit: rad/s, description: reference speed}
  - {name: qdd_ref, size: 6, causality: output, unit: rad/s2, description: reference acceleration}
  - name: err
    size: 6
    causality: output
    unit: rad
    initial_depends: [q_meas]
    description: tracking error q_ref - q_meas at the last sample
  - name: qd_est
    size: 6
    causality: output
    unit: rad/s
    initial_depends: [q_meas, qd_meas]
    description: speed estimate used by the law
