# The physically meaningful ranges of the signals the drives and the drivetrain exchange
# (fmu_sources/variable_file.py: a unit's variables.yaml names them as signal_ranges.NAME).
#
# They become the FMI min/max of the inputs: the C units' front end refuses a value set
# outside them (naming the bound), and `cosim validate` reports a scenario, --set or event
# value outside them at its line. Each is far beyond any machine the units model, so no run of
# a real robot comes near it (the fastest shipped run, paper_fd's frictionless wrist, turns its
# motor at 1.2e5 rad/s over 2.4e5 rad): what it refuses is a typo or a diverged source (a
# torque command of 1e30 N m).
bounds:
  MOTOR_TORQUE_N_M: 1.0e6  # motor torque (command or air gap), N m: a large direct drive gives 1e4
  MOTOR_SPEED_RAD_S: 1.0e7  # motor speed, rad/s: 1e8 rpm
  JOINT_SPEED_RAD_S: 1.0e6  # joint speed, rad/s
  # motor and joint angle, rad: below it a double still resolves 1.2e-7 rad (a 20-bit encoder
  # count is 6e-6 rad)
  ANGLE_RAD: 1.0e9
