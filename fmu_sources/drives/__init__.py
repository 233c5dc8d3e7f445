"""The drives unit: six PMSM servo drives as a pure-C FMI 2.0 Co-Simulation FMU.

Sources in ``fmu_sources/drives/``: ``pmsm_core.c`` (the physics of :func:`cosim.pmsm.drive_step`
ported to C: FOC current loops with delay compensation, SVPWM, averaged or switching inverter
with dead time, exact integration of the dq model) and ``drives.c`` (its glue to the shared
C front end ``native/fmi2_cunit.c``). The variables are the section ``drives`` of
``variables.yaml`` (fmu_sources/variable_file.py), its signals shared with the ``ideal_drives``
unit; ``fidelity`` is an Enumeration (ideal, averaged, switching).

The drives are sampled at f_pwm on a PWM clock of their own that runs across the communication
steps (drives.c): a step of any size completes the PWM periods that end inside it, each with
the inputs of the step in which it began (theta_m advancing at omega_m from the step's start),
and a step that completes none (shorter than what is left of a period) leaves the outputs as
they are. Steps of whole periods (1e-4 s with the robot's 10 kHz) run exactly those periods.
"""

from __future__ import annotations

from pathlib import Path

from cosim.robot import load_robot
from fmu_sources.build import UnitSpec, default_robot_file, native_unit
from fmu_sources.variable_file import variable_file
from fmu_sources.variables import Table

# the variables of the drives and the ideal drives (sections drives, ideal_drives)
FILE = variable_file(Path(__file__).resolve().parent / "variables.yaml")


def table(section: str) -> Table:
    """The table of ``section``, start values from the packaged robot file."""
    robot = load_robot(default_robot_file())
    return Table(tuple(FILE.variables(section, sources={"robot": robot})))


TABLE = table("drives")
C_SOURCES = ("drives/drives.c", "drives/pmsm_core.c")
DESCRIPTION = (  # the FMU's
    "six PMSM servo drives: FOC current loops (delay-compensated PI, "
    "pole-zero cancellation), SVPWM inverter ideal / averaged / switching with "
    "dead time, exact dq integration; pure C"
)


def unit_spec() -> UnitSpec:
    return native_unit("drives", TABLE, C_SOURCES, DESCRIPTION)
