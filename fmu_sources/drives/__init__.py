"""The drives unit: six PMSM servo drives as a pure-C FMI 2.0 Co-Simulation FMU.

Sources in ``fmu_sources/drives/``: ``pmsm_core.c`` (the physics of :func:`cosim.pmsm.drive_step`
ported to C: FOC current loops with delay compensation, SVPWM, averaged or switching inverter
with dead time, exact integration of the dq model) and ``drives.c`` (its glue to the shared
C front end ``native/fmi2_cunit.c``). The variables are
:func:`fmu_sources.drives.table.motor_parameters` and :func:`fmu_sources.drives.table.signals`,
shared with the Python ``ideal_drives`` unit.

A communication step must be a whole number of PWM periods (1e-4 s with the robot's 10 kHz);
inside it the inputs are held (theta_m advances at omega_m).
"""

from __future__ import annotations

from fmu_sources.build import UnitSpec
from fmu_sources.drives.table import motor_parameters, signals
from fmu_sources.variables import Capabilities, Table

TABLE = Table(tuple(motor_parameters() + signals()))
C_SOURCES = ("drives/drives.c", "drives/pmsm_core.c")


def unit_spec() -> UnitSpec:
    return UnitSpec(
        name="drives", table=TABLE, c_sources=C_SOURCES,
        description="six PMSM servo drives: FOC current loops (delay-compensated PI, "
                    "pole-zero cancellation), SVPWM inverter ideal / averaged / switching with "
                    "dead time, exact dq integration; pure C",
        default_step=1e-3,
        capabilities=Capabilities(can_handle_variable_step=True, can_get_and_set_state=True))
