"""The drivetrain units: gear + joint friction, rigid (the paper) or elastic (its future work).

Two FMUs with the same signals, so a scenario swaps one for the other:

- ``drivetrain`` (rigid): algebraic, ``tau_j = eta n tau_m - T_f(qd)``, theta_m = n q. The rotor
  inertia is the mechanics' armature. tau_j depends directly on tau_m and qd.
- ``drivetrain_elastic``: owns the rotors (J_m) and integrates them inside the step
  (:meth:`cosim.drivetrain.ElasticGear.communication_step`: it steps before the mechanics, and
  each step first gives the rotors the impulse they missed in the last one, so the gear's
  torque acts equally on rotor and link); ``tau_j = k (theta_m/n - q) + d (omega_m/n - qd)`` of
  the rotors' mean state over the step; run the mechanics with armature off, at the same step.
  tau_j depends directly on q and qd, not on tau_m.

Both hand the mechanics slopes ``dtau_dq``, ``dtau_dqd`` (docs/architecture.md, Coupling); the
rigid one also hands over the friction law inside ``tau_j`` (``friction_T_brk``,
``friction_w_brk``, ``friction_T_C``, ``friction_f_v``: Stribeck data, T_brk = T_C for Coulomb +
viscous, all 0 for none), so the mechanics can evaluate it within its step. The elastic gear's
friction acts on the rotors, not in tau_j: it hands over none (zeros). Gear and
friction data are parameters whose start values come from the packaged robot file.

The FMUs that :func:`unit_spec` and :func:`elastic_unit_spec` build are pure C
(``fmu_sources/drivetrain``: ``drivetrain_core.c`` ports cosim.drivetrain and cosim.friction,
``drivetrain_fmi.c`` is the glue to the shared C front end ``native/fmi2_cunit.c``,
``rigid.c`` / ``elastic.c`` pick the unit) on the tables of ``variables.yaml`` (:data:`TABLE`,
:data:`ELASTIC_TABLE`). The Python slaves of ``reference.py`` stay the readable reference on the
same tables (:func:`python_unit_specs` packages them as FMUs for comparison).

The tables hold the parameters' ranges (min, max): the C front end refuses a value outside them
on set, the Python reference checks them at the exit of initialization
(``Slave.check_bounds``), ``cosim validate`` reports one in a scenario at its line. What a
range cannot say is a rule, written once per language (drivetrain_fmi.c ``check_friction``,
reference.py ``_check_parameters``): the breakaway torque is not below the Coulomb torque.
"""

from __future__ import annotations

from pathlib import Path

from cosim.friction import MODELS
from cosim.robot import load_robot
from fmu_sources.build import UnitSpec, default_robot_file, native_unit, reference_unit
from fmu_sources.variable_file import variable_file
from fmu_sources.variables import Table

N = 6
# the tables (rigid, elastic) with the parameters' ranges (fmu_sources/variable_file.py)
FILE = variable_file(Path(__file__).resolve().parent / "variables.yaml")
FRICTION_TORQUE_N_M = FILE.bound("FRICTION_TORQUE_N_M")  # breakaway and Coulomb, joint side


def _table(variant: str) -> Table:
    sources = {"robot": load_robot(default_robot_file()), "code": {"MODELS": MODELS}}
    return Table(tuple(FILE.variables(sources=sources, variant=variant)))


TABLE = _table("rigid")  # the rigid drivetrain
ELASTIC_TABLE = _table("elastic")

C_SOURCES_RIGID = ("drivetrain/rigid.c", "drivetrain/drivetrain_core.c")
C_SOURCES_ELASTIC = ("drivetrain/elastic.c", "drivetrain/drivetrain_core.c")


def unit_spec() -> UnitSpec:
    """The rigid unit as a pure-C FMU (fmu_sources/drivetrain) on :data:`TABLE`."""
    description = (
        "rigid reduction gears with joint friction (none, Coulomb+viscous Eq. 24, "
        "Stribeck Eqs. 25-26), torque slopes for implicit coupling; pure C"
    )
    return native_unit("drivetrain", TABLE, C_SOURCES_RIGID, description)


def elastic_unit_spec() -> UnitSpec:
    """The elastic unit as a pure-C FMU (fmu_sources/drivetrain) on :data:`ELASTIC_TABLE`."""
    description = (
        "elastic gears (spring + damper) with rotor inertia integrated inside and "
        "joint friction, torque slopes for implicit coupling; pure C"
    )
    return native_unit("drivetrain_elastic", ELASTIC_TABLE, C_SOURCES_ELASTIC, description)


def python_unit_specs() -> list[UnitSpec]:
    """The Python slaves of reference.py as FMUs (the readable reference; tests and benchmarks
    compare the C units with them). Named ``drivetrain_py`` and ``drivetrain_elastic_py``."""
    slaves = "fmu_sources.drivetrain.reference"
    rigid = "rigid reduction gears with joint friction (Python reference)"
    elastic = "elastic gears with rotor inertia and joint friction (Python reference)"
    return [
        reference_unit("drivetrain_py", TABLE, f"{slaves}:RigidSlave", rigid),
        reference_unit("drivetrain_elastic_py", ELASTIC_TABLE, f"{slaves}:ElasticSlave", elastic),
    ]


def unit_specs() -> list[UnitSpec]:
    return [unit_spec(), elastic_unit_spec()]
