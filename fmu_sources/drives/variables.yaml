# The variables of the drives units (fmu_sources/variable_file.py): six PMSM servo drives
# (docs/architecture.md, Units). The signals are shared by the C drives FMU (drives: ideal,
# averaged or switching) and the C ideal_drives FMU, so either can stand in for the other in a
# scenario. Motor and drive data are parameters with the packaged robot file's values as start
# values ({robot: ...}), and with their physically meaningful ranges (min, max: the C front end
# refuses a value outside them on set; what a range cannot say, dead_time below half the PWM
# period, drives.c checks).
bounds:  # physically meaningful ranges of the motor and drive data (their FMI min/max)
  POLE_PAIRS: [1.0, 100.0]
  RESISTANCE_OHM: [1.0e-6, 1.0e3]
  INDUCTANCE_H: [1.0e-9, 10.0]
  FLUX_WB: [1.0e-6, 10.0]
  TORQUE_CONSTANT_N_M_PER_A: [1.0e-6, 1.0e3]
  PEAK_TORQUE_N_M: [1.0e-6, signal_ranges.MOTOR_TORQUE_N_M]
  DC_BUS_V: [1.0, 1.0e5]
  PWM_HZ: [1.0, 1.0e6]
  DEAD_TIME_S: [0.0, 1.0e-3]
  BANDWIDTH_HZ: [1.0e-3, 1.0e6]
  ENCODER_BITS: [1, 30]  # counts per revolution 2**bits in an int
drives:  # the drives unit: per-axis motor and drive data, then the signals
  - name: fidelity
    causality: parameter
    variability: fixed
    type: Enumeration
    items: [ideal, averaged, switching]  # cosim.pmsm.FIDELITIES
    declared_type: Fidelity
    start: averaged
    description: >-
      ideal (tau_m = tau_m_ref), averaged (mean inverter voltages) or switching (SVPWM gate
      signals, dead time)
  - name: pole_pairs
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: motors.pole_pairs}
    unit: "1"
    range: POLE_PAIRS
    description: pole pairs
  - name: R
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: motors.R}
    unit: Ohm
    range: RESISTANCE_OHM
    description: phase resistance
  - name: L_d
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: motors.L_d}
    unit: H
    range: INDUCTANCE_H
    description: d-axis inductance
  - name: L_q
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: motors.L_q}
    unit: H
    range: INDUCTANCE_H
    description: q-axis inductance
  - name: psi
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: motors.psi}
    unit: Wb
    range: FLUX_WB
    description: PM flux linkage (amplitude invariant)
  - section: peak_torque
  - name: v_dc
    causality: parameter
    variability: fixed
    start: {robot: drive.v_dc}
    unit: V
    range: DC_BUS_V
    description: DC bus voltage
  - name: f_pwm
    causality: parameter
    variability: fixed
    start: {robot: drive.f_pwm}
    unit: Hz
    range: PWM_HZ
    description: PWM frequency (= current sampling rate)
  - name: dead_time
    causality: parameter
    variability: fixed
    start: {robot: drive.dead_time}
    unit: s
    range: DEAD_TIME_S
    description: inverter dead time, below half the PWM period
  - name: bandwidth_hz
    causality: parameter
    variability: fixed
    start: {robot: drive.current_bandwidth_hz}
    unit: Hz
    range: BANDWIDTH_HZ
    description: current-loop bandwidth
  - name: encoder_bits
    causality: parameter
    variability: fixed
    type: Integer
    start: {robot: drive.encoder_bits}
    range: ENCODER_BITS
    description: motor encoder resolution (counts/rev = 2**bits)
  - section: signals
ideal_drives:  # the ideal drives unit: the torque constants k_t = 1.5 p psi, then as the drives
  - name: k_t
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: motors.k_t}
    unit: N.m/A
    range: TORQUE_CONSTANT_N_M_PER_A
    description: torque constant
  - section: peak_torque
  - section: signals
peak_torque:  # the peak torques (the current limit)
  - name: tau_peak
    size: 6
    causality: parameter
    variability: fixed
    start: {robot: motors.tau_peak}
    unit: N.m
    range: PEAK_TORQUE_N_M
    description: peak torque (current limit)
signals:  # inputs and outputs (no direct feedthrough: outputs change in doStep only)
  - name: tau_m_ref
    size: 6
    causality: input
    unit: N.m
    range: +-signal_ranges.MOTOR_TORQUE_N_M
    description: motor torque command
  - name: theta_m
    size: 6
    causality: input
    unit: rad
    range: +-signal_ranges.ANGLE_RAD
    description: motor shaft angle
  - name: omega_m
    size: 6
    causality: input
    unit: rad/s
    range: +-signal_ranges.MOTOR_SPEED_RAD_S
    description: motor shaft speed
  - {name: tau_m, size: 6, causality: output, unit: N.m, initial_depends: ["tau_m_ref[{i}]"],
     description: air-gap torque}
  - {name: i_d, size: 6, causality: output, unit: A, description: d-axis current}
  - {name: i_q, size: 6, causality: output, unit: A, initial_depends: ["tau_m_ref[{i}]"],
     description: q-axis current}
  - {name: v_d, size: 6, causality: output, unit: V, description: d-axis voltage (period mean)}
  - {name: v_q, size: 6, causality: output, unit: V, description: q-axis voltage (period mean)}
  - {name: i_a, size: 6, causality: output, unit: A, description: phase a current}
  - {name: i_b, size: 6, causality: output, unit: A, description: phase b current}
  - {name: i_c, size: 6, causality: output, unit: A, description: phase c current}
  - {name: duty_a, size: 6, causality: output, unit: "1", description: phase a duty cycle}
  - {name: duty_b, size: 6, causality: output, unit: "1", description: phase b duty cycle}
  - {name: duty_c, size: 6, causality: output, unit: "1", description: phase c duty cycle}
  - {name: p_elec, size: 6, causality: output, unit: W, description: electrical input power}
  - {name: p_copper, size: 6, causality: output, unit: W, description: copper loss}
  - {name: p_dc, causality: output, unit: W, description: power drawn from the DC bus}
  - {name: e_dc, causality: output, unit: J, description: energy drawn from the DC bus since t=0}
  - {name: e_copper, causality: output, unit: J, description: copper loss energy since t=0}
  - {name: e_mech, causality: output, unit: J, description: work of tau_m on the rotors since t=0}
