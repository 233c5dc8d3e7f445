"""The signals of a drives unit: six PMSM servo drives (docs/architecture.md, Units).

Shared by the C drives FMU (``drives``: ideal, averaged or switching) and the C
``ideal_drives`` FMU, so either can stand in for the other in a scenario. Motor and drive data
are parameters with the packaged robot file's values as start values, and with their
physically meaningful ranges (min, max: the C front end refuses a value outside them on set;
what a range cannot say, dead_time below half the PWM period, drives.c checks).
"""

from __future__ import annotations

from cosim.robot import load_robot
from fmu_sources.build import default_robot_file
from fmu_sources.signal_ranges import ANGLE_RAD, MOTOR_SPEED_RAD_S, MOTOR_TORQUE_N_M, symmetric
from fmu_sources.variables import Var, vector

N = 6
FIDELITIES = ("ideal", "averaged", "switching")
# physically meaningful ranges of the motor and drive data (their FMI min/max)
POLE_PAIRS = (1.0, 100.0)
RESISTANCE_OHM = (1e-6, 1e3)
INDUCTANCE_H = (1e-9, 10.0)
FLUX_WB = (1e-6, 10.0)
TORQUE_CONSTANT_N_M_PER_A = (1e-6, 1e3)
PEAK_TORQUE_N_M = (1e-6, MOTOR_TORQUE_N_M)
DC_BUS_V = (1.0, 1e5)
PWM_HZ = (1.0, 1e6)
DEAD_TIME_S = (0.0, 1e-3)
BANDWIDTH_HZ = (1e-3, 1e6)
ENCODER_BITS = (1, 30)  # counts per revolution 2**bits in an int


def signals() -> list[Var]:
    """Inputs and outputs (no direct feedthrough: outputs change in doStep only)."""
    tau_ref = ("tau_m_ref[{i}]",)
    return [
        *vector(
            "tau_m_ref",
            N,
            "input",
            unit="N.m",
            **symmetric(MOTOR_TORQUE_N_M),
            description="motor torque command",
        ),
        *vector(
            "theta_m",
            N,
            "input",
            unit="rad",
            **symmetric(ANGLE_RAD),
            description="motor shaft angle",
        ),
        *vector(
            "omega_m",
            N,
            "input",
            unit="rad/s",
            **symmetric(MOTOR_SPEED_RAD_S),
            description="motor shaft speed",
        ),
        *vector(
            "tau_m", N, "output", unit="N.m", initial_depends=tau_ref, description="air-gap torque"
        ),
        *vector("i_d", N, "output", unit="A", description="d-axis current"),
        *vector(
            "i_q", N, "output", unit="A", initial_depends=tau_ref, description="q-axis current"
        ),
        *vector("v_d", N, "output", unit="V", description="d-axis voltage (period mean)"),
        *vector("v_q", N, "output", unit="V", description="q-axis voltage (period mean)"),
        *vector("i_a", N, "output", unit="A", description="phase a current"),
        *vector("i_b", N, "output", unit="A", description="phase b current"),
        *vector("i_c", N, "output", unit="A", description="phase c current"),
        *vector("duty_a", N, "output", unit="1", description="phase a duty cycle"),
        *vector("duty_b", N, "output", unit="1", description="phase b duty cycle"),
        *vector("duty_c", N, "output", unit="1", description="phase c duty cycle"),
        *vector("p_elec", N, "output", unit="W", description="electrical input power"),
        *vector("p_copper", N, "output", unit="W", description="copper loss"),
        Var("p_dc", "output", unit="W", description="power drawn from the DC bus"),
        Var("e_dc", "output", unit="J", description="energy drawn from the DC bus since t=0"),
        Var("e_copper", "output", unit="J", description="copper loss energy since t=0"),
        Var("e_mech", "output", unit="J", description="work of tau_m on the rotors since t=0"),
    ]


def motor_parameters() -> list[Var]:
    """Per-axis motor and drive data, start values from the packaged robot file."""
    robot = load_robot(default_robot_file())
    m, d = robot.motors, robot.drive
    return [
        Var(
            "fidelity",
            "parameter",
            "fixed",
            type="Enumeration",
            items=FIDELITIES,
            declared_type="Fidelity",
            start="averaged",
            description="ideal (tau_m = tau_m_ref), averaged (mean inverter voltages) or "
            "switching (SVPWM gate signals, dead time)",
        ),
        *vector(
            "pole_pairs",
            N,
            "parameter",
            variability="fixed",
            start=[float(p) for p in m.pole_pairs],
            unit="1",
            min=POLE_PAIRS[0],
            max=POLE_PAIRS[1],
            description="pole pairs",
        ),
        *vector(
            "R",
            N,
            "parameter",
            variability="fixed",
            start=list(m.R),
            unit="Ohm",
            min=RESISTANCE_OHM[0],
            max=RESISTANCE_OHM[1],
            description="phase resistance",
        ),
        *vector(
            "L_d",
            N,
            "parameter",
            variability="fixed",
            start=list(m.L_d),
            unit="H",
            min=INDUCTANCE_H[0],
            max=INDUCTANCE_H[1],
            description="d-axis inductance",
        ),
        *vector(
            "L_q",
            N,
            "parameter",
            variability="fixed",
            start=list(m.L_q),
            unit="H",
            min=INDUCTANCE_H[0],
            max=INDUCTANCE_H[1],
            description="q-axis inductance",
        ),
        *vector(
            "psi",
            N,
            "parameter",
            variability="fixed",
            start=list(m.psi),
            unit="Wb",
            min=FLUX_WB[0],
            max=FLUX_WB[1],
            description="PM flux linkage (amplitude invariant)",
        ),
        *peak_torque(),
        Var(
            "v_dc",
            "parameter",
            "fixed",
            start=d.v_dc,
            unit="V",
            min=DC_BUS_V[0],
            max=DC_BUS_V[1],
            description="DC bus voltage",
        ),
        Var(
            "f_pwm",
            "parameter",
            "fixed",
            start=d.f_pwm,
            unit="Hz",
            min=PWM_HZ[0],
            max=PWM_HZ[1],
            description="PWM frequency (= current sampling rate)",
        ),
        Var(
            "dead_time",
            "parameter",
            "fixed",
            start=d.dead_time,
            unit="s",
            min=DEAD_TIME_S[0],
            max=DEAD_TIME_S[1],
            description="inverter dead time, below half the PWM period",
        ),
        Var(
            "bandwidth_hz",
            "parameter",
            "fixed",
            start=d.current_bandwidth_hz,
            unit="Hz",
            min=BANDWIDTH_HZ[0],
            max=BANDWIDTH_HZ[1],
            description="current-loop bandwidth",
        ),
        Var(
            "encoder_bits",
            "parameter",
            "fixed",
            type="Integer",
            start=d.encoder_bits,
            min=ENCODER_BITS[0],
            max=ENCODER_BITS[1],
            description="motor encoder resolution (counts/rev = 2**bits)",
        ),
    ]


def peak_torque() -> list[Var]:
    """The peak torques (the current limit), start values from the packaged robot file."""
    m = load_robot(default_robot_file()).motors
    return vector(
        "tau_peak",
        N,
        "parameter",
        variability="fixed",
        start=list(m.tau_peak),
        unit="N.m",
        min=PEAK_TORQUE_N_M[0],
        max=PEAK_TORQUE_N_M[1],
        description="peak torque (current limit)",
    )


def torque_constant() -> list[Var]:
    """The torque constants k_t = 1.5 p psi of the robot file's motors (the ideal drives')."""
    m = load_robot(default_robot_file()).motors
    return vector(
        "k_t",
        N,
        "parameter",
        variability="fixed",
        start=list(m.k_t),
        unit="N.m/A",
        min=TORQUE_CONSTANT_N_M_PER_A[0],
        max=TORQUE_CONSTANT_N_M_PER_A[1],
        description="torque constant",
    )
