"""The application: every ``cosim`` command and what only they use (sweeps, verify, bench,
plots, export, the paper's tables, the monolithic reference), with the shipped scenarios,
sweeps and Foxglove layout as package data. It sits on top of the physics (``cosim``), the
units (``fmu_sources``) and the master (``master``); nothing below imports it."""

from master.parameter_sources import PARAMETER_SOURCES

ROBOT_FILE = "robot_file"  # fmu_sources.robot_parameters.ROBOT_FILE


def _robot_file_values(variables, path):
    """fmu_sources.robot_parameters.robot_file_values, imported at its first use: importing this
    package stays cheap (cosim's entry point holds Ctrl-C only once it loads the commands)."""
    from fmu_sources.robot_parameters import robot_file_values

    return robot_file_values(variables, path)


# a scenario names a robot file for the mechanics' or the controller's robot parameters
PARAMETER_SOURCES[ROBOT_FILE] = _robot_file_values
