"""The ideal drives unit: an ideal torque source with the drives unit's signals (a stand-in for
the drives FMU), in C.

``tau_m = clip(tau_m_ref, +-tau_peak)`` over each step, currents ``i_q = tau_m / k_t``, no
losses: ``p_elec = tau_m omega_m``, ``p_dc`` their sum, ``e_dc = e_mech`` its integral (the
rest of the drives' outputs stay 0); swap it for ``drives.fmu`` by changing one line of a
scenario. ``ideal_drives.c`` on the C units' front end (native/fmi2_cunit.c); the Python
reference ``reference.py`` (IdealDrivesSlave) on the same table gives the same bits.
"""

from __future__ import annotations

from fmu_sources.build import UnitSpec
from fmu_sources.drives import table
from fmu_sources.variables import Capabilities

TABLE = table("ideal_drives")  # fmu_sources/drives/variables.yaml, the drives' signals
C_SOURCES = ("ideal_drives/ideal_drives.c",)


def unit_spec() -> UnitSpec:
    return UnitSpec(
        name="ideal_drives",
        table=TABLE,
        c_sources=C_SOURCES,
        description="ideal torque sources with the drives unit's signals; pure C",
        default_step=1e-3,
        capabilities=Capabilities(can_handle_variable_step=True, can_get_and_set_state=True),
    )


def python_unit_spec() -> UnitSpec:
    """The Python reference (reference.py) as an FMU, ``ideal_drives_py``, for the tests."""
    return UnitSpec(
        name="ideal_drives_py",
        table=TABLE,
        slave="fmu_sources.ideal_drives.reference:IdealDrivesSlave",
        description="ideal torque sources with the drives unit's signals (Python reference)",
        default_step=1e-3,
    )
