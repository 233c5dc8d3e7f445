"""The application: every ``cosim`` command and what only they use (sweeps, verify, bench,
plots, export, the paper's tables, the monolithic reference), with the shipped scenarios,
sweeps and Foxglove layout as package data. It sits on top of the physics (``cosim``), the
units (``fmu_sources``) and the master (``master``); nothing below imports it."""

from master.parameter_sources import PARAMETER_SOURCES


def _robot_file(variables, path):
    """A scenario's robot_file as the robot parameters of the unit (loaded when used: the
    package's import stays cheap, the cosim command holds Ctrl-C only after it)."""
    from fmu_sources.robot_parameters import robot_file_values

    return robot_file_values(variables, path)


# fmu_sources.robot_parameters.ROBOT_FILE: a robot file for the mechanics' or the controller's
# robot parameters
PARAMETER_SOURCES["robot_file"] = _robot_file
