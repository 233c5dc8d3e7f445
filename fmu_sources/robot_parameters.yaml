# The robot parameters (fmu_sources/robot_parameters.py, fmu_sources/variable_file.py): the
# arm as FMI parameters of the mechanics and the controller (with the prefix model_), start
# values from a robot ({robot: ...}; a body's from {body: ...}).
bounds:  # physically meaningful ranges (the FMI min/max of the parameters)
  ANGLE_RAD: 6.283185307179586  # 2 pi
  LENGTH_M: 10.0
  MASS_KG: 1.0e4
  INERTIA_KG_M2: 1.0e4
  GRAVITY_M_S2: 100.0
  GEAR_RATIO: [1.0e-3, 1.0e5]
  ROTOR_INERTIA_KG_M2: 10.0
arm:  # modified DH (Eq. 1, Table 1) and gravity
  - name: dh_alpha
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: alpha}
    description: DH alpha[i-1]
    unit: rad
    range: +-ANGLE_RAD
  - name: dh_a
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: a}
    description: DH a[i-1]
    unit: m
    range: +-LENGTH_M
  - name: dh_d
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: d}
    description: DH d[i]
    unit: m
    range: +-LENGTH_M
  - name: dh_theta_offset
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: theta_offset}
    description: DH joint angle offset
    unit: rad
    range: +-ANGLE_RAD
  - name: gravity
    size: 3
    causality: parameter
    variability: fixed
    start: {robot: gravity}
    unit: m/s2
    range: +-GRAVITY_M_S2
    description: gravity in the base frame (x, y, z)
body:  # one per link k (link<k>, DH frame k, Eqs. 6-7) and the payload
  - name: "{body}_mass"
    causality: parameter
    variability: fixed
    start: {body: mass}
    unit: kg
    min: 0.0
    max: MASS_KG
    description: "{body} mass"
  - name: "{body}_com"
    size: 3
    causality: parameter
    variability: fixed
    start: {body: com}
    unit: m
    range: +-LENGTH_M
    description: "{body} centre of mass (x, y, z)"
  - name: "{body}_inertia"
    size: 6
    causality: parameter
    variability: fixed
    start: {body: inertia}
    unit: kg.m2
    range: +-INERTIA_KG_M2
    description: "{body} inertia about its centre of mass (xx, yy, zz, xy, xz, yz)"
rotors:  # Eq. 28, armature J_m n^2
  - name: n
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: gear_ratio}
    unit: "1"
    range: GEAR_RATIO
    description: gear ratio theta_m / q (Eq. 27)
  - name: J_m
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: motors.J_m}
    unit: kg.m2
    min: 0.0
    max: ROTOR_INERTIA_KG_M2
    description: rotor inertia (armature J_m n^2)
limits:  # the joint limits (the controller's, for its IK)
  - name: q_lower
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: q_lower}
    description: lower joint limit
    unit: rad
    range: +-ANGLE_RAD
  - name: q_upper
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: q_upper}
    description: upper joint limit
    unit: rad
    range: +-ANGLE_RAD
