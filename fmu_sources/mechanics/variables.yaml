# The mechanics unit's variables (fmu_sources/variable_file.py); the arm is the robot
# parameters (fmu_sources/robot_parameters.yaml), inserted after the armature switch.
bounds:  # the inputs' physical ranges (see the module docstring)
  TORQUE_N_M: 1.0e5
  SLOPE: 1.0e9  # N*m/rad and N*m*s/rad
  SPEED_RAD_S: 1.0e3
  VISCOUS_N_M_S: 1.0e5  # N*m*s/rad
  ANGLE_RAD: 1.0e3  # of the initial state (turns of a multi-turn joint)
  FORCE_N: 1.0e5
  MOMENT_N_M: 1.0e4
  SUBSTEPS: [1, 1000]  # fixed sub-steps per communication step
variables:
  - name: armature
    causality: parameter
    variability: fixed
    type: Boolean
    start: true
    description: >-
      add the reflected rotor inertia J_m*n^2 (rigid gear); off for the elastic drivetrain,
      which owns the rotor
  - insert: robot_parameters
  - name: q0
    size: 6
    causality: parameter
    variability: fixed
    unit: rad
    range: +-ANGLE_RAD
    description: initial joint angle
  - name: qd0
    size: 6
    causality: parameter
    variability: fixed
    unit: rad/s
    range: +-SPEED_RAD_S
    description: initial joint speed
  - name: solver
    causality: parameter
    variability: fixed
    type: Enumeration
    items: [ros34pw2, ros2, linear_implicit_euler]  # cosim.mechanics.SOLVERS
    declared_type: Solver
    start: ros34pw2
    description: >-
      internal integrator: ros34pw2 (3rd order, L-stable), ros2 (2nd order, L-stable) or
      linear_implicit_euler (1st order)
  - name: substeps
    causality: parameter
    variability: fixed
    type: Integer
    start: 1
    range: SUBSTEPS
    description: internal sub-steps per communication step (without a friction law)
  - name: tolerance
    causality: parameter
    variability: fixed
    start: 2.0e-3
    unit: Hz
    min: 0.0
    description: >-
      with a friction law handed over: error tolerance of the adaptive RODAS3 sub-steps per
      second of communication step (x h: rad, rad/s per sub-step relative to 1 + |x|); 0:
      fixed sub-steps
  - name: tau_j
    size: 6
    causality: input
    description: joint torque from the drivetrain
    unit: N.m
    range: +-TORQUE_N_M
  - name: dtau_dq
    size: 6
    causality: input
    unit: N.m/rad
    range: +-SLOPE
    description: d tau_j / d q
  - name: dtau_dqd
    size: 6
    causality: input
    unit: N.m.s/rad
    range: +-SLOPE
    description: d tau_j / d qd
  - name: friction_T_brk
    size: 6
    causality: input
    unit: N.m
    min: 0.0
    max: TORQUE_N_M
    description: "the drivetrain's joint friction law in tau_j: breakaway torque"
  - name: friction_w_brk
    size: 6
    causality: input
    unit: rad/s
    min: 0.0
    max: SPEED_RAD_S
    description: "its breakaway speed (Eq. 26); 0: no friction law handed over"
  - name: friction_T_C
    size: 6
    causality: input
    unit: N.m
    min: 0.0
    max: TORQUE_N_M
    description: its Coulomb torque
  - name: friction_f_v
    size: 6
    causality: input
    unit: N.m.s/rad
    min: 0.0
    max: VISCOUS_N_M_S
    description: its viscous coefficient
  - name: q_lin
    size: 6
    causality: input
    unit: rad
    range: +-signal_ranges.ANGLE_RAD
    description: the joint angle tau_j and its slopes were taken about (with lin_given = 1)
  - name: qd_lin
    size: 6
    causality: input
    unit: rad/s
    range: +-signal_ranges.JOINT_SPEED_RAD_S
    description: the joint speed tau_j and its slopes were taken about (with lin_given = 1)
  - name: lin_given
    causality: input
    start: 0.0
    unit: "1"
    min: 0.0
    max: 1.0
    description: >-
      1: linearise tau_j about q_lin, qd_lin (the drivetrain's); 0: about this unit's state at
      the step's start
  # the flange wrench, base axes: scalars, their units differ
  - {name: "f_ext[1]", causality: input, start: 0.0, unit: N, range: +-FORCE_N,
     description: flange force x (base axes)}
  - {name: "f_ext[2]", causality: input, start: 0.0, unit: N, range: +-FORCE_N,
     description: flange force y (base axes)}
  - {name: "f_ext[3]", causality: input, start: 0.0, unit: N, range: +-FORCE_N,
     description: flange force z (base axes)}
  - {name: "f_ext[4]", causality: input, start: 0.0, unit: N.m, range: +-MOMENT_N_M,
     description: flange moment x (base axes)}
  - {name: "f_ext[5]", causality: input, start: 0.0, unit: N.m, range: +-MOMENT_N_M,
     description: flange moment y (base axes)}
  - {name: "f_ext[6]", causality: input, start: 0.0, unit: N.m, range: +-MOMENT_N_M,
     description: flange moment z (base axes)}
  - name: q
    size: 6
    causality: output
    unit: rad
    description: joint angle
    initial_depends: ["q0[{i}]"]
  - name: qd
    size: 6
    causality: output
    unit: rad/s
    description: joint speed
    initial_depends: ["qd0[{i}]"]
  - name: qdd
    size: 6
    causality: output
    unit: rad/s2
    description: joint acceleration
    initial_depends: [q0, qd0, tau_j, f_ext]
  - name: ee_pos
    size: 3
    causality: output
    unit: m
    description: flange position (base frame)
    initial_depends: [q0]
  - name: ee_zyz
    size: 3
    causality: output
    unit: rad
    description: flange ZYZ Euler angles
    initial_depends: [q0]
  - insert: links
  - name: e_kin
    causality: output
    unit: J
    description: kinetic energy of the links
    initial_depends: [q0, qd0]
  - name: e_rotor
    causality: output
    unit: J
    description: kinetic energy of the rotors (armature)
    initial_depends: [qd0]
  - {name: e_pot, causality: output, unit: J, description: potential energy, initial_depends: [q0]}
  - {name: w_joint, causality: output, unit: J, description: work done by tau_j since t=0}
  - {name: w_ext, causality: output, unit: J, description: work done by f_ext since t=0}
link:  # per DH frame {link} = 1..6
  - name: "link{link}_pos"
    size: 3
    causality: output
    unit: m
    initial_depends: [q0]
    description: origin of DH frame {link} (base frame)
  - name: "link{link}_quat"
    size: 4
    causality: output
    unit: "1"
    initial_depends: [q0]
    description: orientation of DH frame {link}, quaternion x y z w
