"""The signals of a drives unit: six PMSM servo drives (docs/architecture.md, Units).

Shared by the C drives FMU (``drives``: ideal, averaged or switching) and the Python
``ideal_drives`` FMU, so either can stand in for the other in a scenario. Motor and drive data
are parameters with the packaged robot file's values as start values.
"""

from __future__ import annotations

from cosim.robot import load_robot
from fmu_sources.build import default_robot_file
from fmu_sources.variables import Var, vector

N = 6


def signals() -> list[Var]:
    """Inputs and outputs (no direct feedthrough: outputs change in doStep only)."""
    tau_ref = ("tau_m_ref[{i}]",)
    return [
        *vector("tau_m_ref", N, "input", unit="N.m", description="motor torque command"),
        *vector("theta_m", N, "input", unit="rad", description="motor shaft angle"),
        *vector("omega_m", N, "input", unit="rad/s", description="motor shaft speed"),
        *vector("tau_m", N, "output", unit="N.m", initial_depends=tau_ref,
                description="air-gap torque"),
        *vector("i_d", N, "output", unit="A", description="d-axis current"),
        *vector("i_q", N, "output", unit="A", initial_depends=tau_ref,
                description="q-axis current"),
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
        Var("fidelity", "parameter", "fixed", type="String", start="averaged",
            description="ideal (tau_m = tau_m_ref), averaged (mean inverter voltages) or "
                        "switching (SVPWM gate signals, dead time)"),
        *vector("pole_pairs", N, "parameter", variability="fixed",
                start=[float(p) for p in m.pole_pairs], unit="1", description="pole pairs"),
        *vector("R", N, "parameter", variability="fixed", start=list(m.R), unit="Ohm",
                description="phase resistance"),
        *vector("L_d", N, "parameter", variability="fixed", start=list(m.L_d), unit="H",
                description="d-axis inductance"),
        *vector("L_q", N, "parameter", variability="fixed", start=list(m.L_q), unit="H",
                description="q-axis inductance"),
        *vector("psi", N, "parameter", variability="fixed", start=list(m.psi), unit="Wb",
                description="PM flux linkage (amplitude invariant)"),
        *vector("tau_peak", N, "parameter", variability="fixed", start=list(m.tau_peak),
                unit="N.m", description="peak torque (current limit)"),
        Var("v_dc", "parameter", "fixed", start=d.v_dc, unit="V", description="DC bus voltage"),
        Var("f_pwm", "parameter", "fixed", start=d.f_pwm, unit="Hz",
            description="PWM frequency (= current sampling rate)"),
        Var("dead_time", "parameter", "fixed", start=d.dead_time, unit="s",
            description="inverter dead time"),
        Var("bandwidth_hz", "parameter", "fixed", start=d.current_bandwidth_hz, unit="Hz",
            description="current-loop bandwidth"),
        Var("encoder_bits", "parameter", "fixed", type="Integer", start=d.encoder_bits,
            description="motor encoder resolution (counts/rev = 2**bits)"),
    ]
