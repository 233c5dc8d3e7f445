"""The ideal drives unit: an ideal torque source with the drives unit's signals (a stand-in for
the drives FMU), in C.

``tau_m = clip(tau_m_ref, +-tau_peak)`` over each step, currents ``i_q = tau_m / k_t``, no
losses: ``p_elec = tau_m omega_m``, ``p_dc`` their sum, ``e_dc = e_mech`` its integral (the
rest of the drives' outputs stay 0); swap it for ``drives.fmu`` by changing one line of a
scenario. ``ideal_drives.c`` on the C units' front end (native/fmi2_cunit.c); the Python
reference ``reference.py`` (IdealDrivesSlave) on the same table gives the same bits.
"""

from __future__ import annotations

from fmu_sources.build import UnitSpec, native_unit, reference_unit
from fmu_sources.drives import table

TABLE = table("ideal_drives")  # fmu_sources/drives/variables.yaml, the drives' signals
C_SOURCES = ("ideal_drives/ideal_drives.c",)


def unit_spec() -> UnitSpec:
    description = "ideal torque sources with the drives unit's signals; pure C"
    return native_unit("ideal_drives", TABLE, C_SOURCES, description)


def python_unit_spec() -> UnitSpec:
    """The Python reference (reference.py) as an FMU, ``ideal_drives_py``, for the tests."""
    slave = "fmu_sources.ideal_drives.reference:IdealDrivesSlave"
    description = "ideal torque sources with the drives unit's signals (Python reference)"
    return reference_unit("ideal_drives_py", TABLE, slave, description)
