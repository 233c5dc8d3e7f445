"""The playback unit: recorded signals played back as outputs, for driving the twin by
measured commands (docs/calibration.md, Playback).

It reads a CSV table named by the parameter ``file`` - a ``time`` column (s, strictly
increasing) and the six columns ``<signal>[1]`` .. ``<signal>[6]`` (``signal`` a parameter,
default ``tau_m_ref``), as ``cosim export RUN.mcap --format csv`` writes a unit's table - and
outputs them as ``tau_m_ref[1..6]`` (the controller's command, so it takes the
controller's place in a scenario) at every communication point: held from the last sample at or
before the time (``interpolation = hold``) or linearly interpolated between samples
(``linear``); ``interpolation`` is an Enumeration. A step that ends past the table's last time
is an error naming both times. With ``file`` empty it plays the packaged table: the
controller's ``tau_m_ref`` of a ``paper_ctc_twin`` run (``cosim export runs/paper_ctc_twin.mcap
--format csv --signals controller.tau_m_ref``), which the ``twin_replay`` scenario uses.

``playback.c`` on the C units' front end reads and checks the table (the format, the limits
that bound a huge or hostile file's memory and time, the messages: its top comment); the Python
reference ``reference.py`` (PlaybackSlave, read_table) makes the same checks in the same order
with the same messages and gives the same numbers.
"""

from __future__ import annotations

from pathlib import Path

from fmu_sources.build import UnitSpec, native_unit, reference_unit
from fmu_sources.variable_file import variable_file
from fmu_sources.variables import Table

N = 6
DEFAULT_TABLE = "table.csv"  # in resources/: the paper_ctc_twin run's controller.tau_m_ref
DEFAULT_TABLE_SOURCE = Path(__file__).resolve().parent / "paper_ctc_twin_tau_m_ref.csv"
# the bounds of a table (playback.c PLAYBACK_MAX_*): a file's bytes, its data rows, a field
MAX_BYTES = 1 << 30
MAX_ROWS = 1 << 22
MAX_FIELD = 131072  # Python's csv.field_size_limit()
# the variables (fmu_sources/variable_file.py)
TABLE = Table(tuple(variable_file(Path(__file__).resolve().parent / "variables.yaml").variables()))
INTERPOLATIONS = TABLE.by_name("interpolation").items
C_SOURCES = ("playback/playback.c",)
TABLES = {DEFAULT_TABLE: DEFAULT_TABLE_SOURCE}  # resources/ of both FMUs


def unit_spec() -> UnitSpec:
    description = "recorded signals played back from a CSV table, held or linearly interpolated"
    return native_unit(
        "playback", TABLE, C_SOURCES, f"{description}; pure C", resource_files=TABLES
    )


def python_unit_spec() -> UnitSpec:
    """The Python reference (reference.py) as an FMU, ``playback_py``, for the tests."""
    slave = "fmu_sources.playback.reference:PlaybackSlave"
    description = "recorded signals played back from a CSV table (Python reference)"
    return reference_unit("playback_py", TABLE, slave, description, resource_files=TABLES)
