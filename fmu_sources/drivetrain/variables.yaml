# The drivetrain units' variables (fmu_sources/variable_file.py): the rigid gear and the
# elastic one, same signals. Start values of the gear and friction data come from the packaged
# robot file ({robot: ...}).
bounds:  # physically meaningful ranges of the parameters (their FMI min/max)
  EFFICIENCY: [0.01, 1.0]  # a gear that passes less than 1 % transmits nothing
  FRICTION_TORQUE_N_M: 1.0e5  # breakaway and Coulomb torques, joint side
  BREAKAWAY_SPEED_RAD_S: [1.0e-6, 1.0e3]
  VISCOUS_N_M_S: 1.0e5
  ROTOR_INERTIA_KG_M2: [1.0e-9, robot_parameters.ROTOR_INERTIA_KG_M2]  # integrated: J_m > 0
  STIFFNESS_N_M_PER_RAD: [1.0, 1.0e10]
  DAMPING_N_M_S: 1.0e7
  SUBSTEPS: [1, 10000]
variants: [rigid, elastic]
variables:
  - name: friction_model
    causality: parameter
    variability: fixed
    type: Enumeration
    items: {code: MODELS}
    declared_type: FrictionModel
    start: {robot: friction.model}
    description: one of {items}
  - name: n
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: gear_ratio}
    unit: "1"
    range: robot_parameters.GEAR_RATIO
    description: gear ratio theta_m/q (Eq. 27)
  - name: eta
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: gear_efficiency}
    unit: "1"
    range: EFFICIENCY
    description: gear efficiency
  - name: T_brk
    size: 6
    causality: parameter
    variability: tunable
    start: {robot: friction.T_brk}
    unit: N.m
    min: 0.0
    max: FRICTION_TORQUE_N_M
    description: breakaway friction torque (Eq. 25), >= T_C
  - name: w_brk
    size: 6
    causality: parameter
    variability: tunable
    start: {robot: friction.w_brk}
    unit: rad/s
    range: BREAKAWAY_SPEED_RAD_S
    description: breakaway friction velocity (Eq. 26)
  - name: T_C
    size: 6
    causality: parameter
    variability: tunable
    start: {robot: friction.T_C}
    unit: N.m
    min: 0.0
    max: FRICTION_TORQUE_N_M
    description: Coulomb friction torque (Eqs. 24-25)
  - name: f_v
    size: 6
    causality: parameter
    variability: tunable
    start: {robot: friction.f_v}
    unit: N.m.s/rad
    min: 0.0
    max: VISCOUS_N_M_S
    description: viscous friction coefficient
  - name: J_m
    only: elastic
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: motors.J_m}
    unit: kg.m2
    range: ROTOR_INERTIA_KG_M2
    description: rotor inertia
  - name: k
    only: elastic
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: k_gear}
    unit: N.m/rad
    range: STIFFNESS_N_M_PER_RAD
    description: gear stiffness, joint side
  - name: d
    only: elastic
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: d_gear}
    unit: N.m.s/rad
    min: 0.0
    max: DAMPING_N_M_S
    description: gear damping, joint side
  - name: substeps
    only: elastic
    causality: parameter
    variability: fixed
    type: Integer
    start: 10
    range: SUBSTEPS
    description: internal sub-steps of the rotor integration per step
  - name: tau_m
    size: 6
    causality: input
    unit: N.m
    range: +-signal_ranges.MOTOR_TORQUE_N_M
    description: motor air-gap torque
  - name: q
    size: 6
    causality: input
    unit: rad
    range: +-signal_ranges.ANGLE_RAD
    description: joint angle
  - name: qd
    size: 6
    causality: input
    unit: rad/s
    range: +-signal_ranges.JOINT_SPEED_RAD_S
    description: joint speed
  - name: tau_j
    size: 6
    causality: output
    unit: N.m
    depends: {rigid: ["tau_m[{i}]", "qd[{i}]"], elastic: ["q[{i}]", "qd[{i}]"]}
    description: torque on the joint
  - name: dtau_dq
    size: 6
    causality: output
    unit: N.m/rad
    description: d tau_j / d q
  - name: dtau_dqd
    size: 6
    causality: output
    unit: N.m.s/rad
    depends: {rigid: ["qd[{i}]"], elastic: []}
    description: d tau_j / d qd
  - name: theta_m
    size: 6
    causality: output
    unit: rad
    depends: {rigid: ["q[{i}]"], elastic: []}
    initial_depends: ["q[{i}]"]
    description: motor angle
  - name: omega_m
    size: 6
    causality: output
    unit: rad/s
    depends: {rigid: ["qd[{i}]"], elastic: []}
    initial_depends: ["qd[{i}]"]
    description: motor speed
  - name: tau_friction
    size: 6
    causality: output
    unit: N.m
    depends: {rigid: ["qd[{i}]"], elastic: []}
    initial_depends: ["qd[{i}]"]
    description: friction torque, joint side
  - name: p_friction
    causality: output
    unit: W
    description: friction power loss
    depends: {rigid: [qd], elastic: []}
    initial_depends: [qd]
  - name: e_rotor
    causality: output
    unit: J
    description: >-
      rotor kinetic energy (elastic only; with the rigid gear the mechanics' armature holds it)
  - name: e_spring
    causality: output
    unit: J
    description: energy stored in the gear spring
    initial_depends: {rigid: [], elastic: [q]}
  # the friction law inside tau_j, for the mechanics to evaluate within its step
  - name: friction_T_brk
    size: 6
    causality: output
    unit: N.m
    depends: []
    description: >-
      the friction law inside tau_j (for the mechanics): breakaway torque (T_C for
      coulomb_viscous)
  - name: friction_w_brk
    size: 6
    causality: output
    unit: rad/s
    depends: []
    description: "the friction law inside tau_j (for the mechanics): breakaway speed; 0: none"
  - name: friction_T_C
    size: 6
    causality: output
    unit: N.m
    depends: []
    description: "the friction law inside tau_j (for the mechanics): Coulomb torque"
  - name: friction_f_v
    size: 6
    causality: output
    unit: N.m.s/rad
    depends: []
    description: "the friction law inside tau_j (for the mechanics): viscous coefficient"
  # the joint state tau_j and its slopes were taken about (the q, qd inputs as they are), for
  # the mechanics to linearise about the same point (docs/architecture.md, Coupling): under a
  # Jacobi master it differs from the mechanics' state at its step's start
  - name: q_lin
    size: 6
    causality: output
    unit: rad
    depends: ["q[{i}]"]
    initial_depends: ["q[{i}]"]
    description: >-
      the joint state tau_j and its slopes were taken about (for the mechanics): angle
  - name: qd_lin
    size: 6
    causality: output
    unit: rad/s
    depends: ["qd[{i}]"]
    initial_depends: ["qd[{i}]"]
    description: >-
      the joint state tau_j and its slopes were taken about (for the mechanics): speed
  - name: lin_given
    causality: output
    unit: "1"
    depends: []
    initial_depends: []
    description: "1: q_lin, qd_lin are handed over (the mechanics linearises about them)"
