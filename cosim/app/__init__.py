"""The application: every ``cosim`` command and what only they use (sweeps, verify, bench,
plots, export, the paper's tables, the monolithic reference), with the shipped scenarios,
sweeps and Foxglove layout as package data. It sits on top of the physics (``cosim``), the
units (``fmu_sources``) and the master (``master``); nothing below imports it."""

from fmu_sources.robot_parameters import ROBOT_FILE, robot_file_values
from master.system import PARAMETER_SOURCES

# a scenario names a robot file for the mechanics' or the controller's robot parameters
PARAMETER_SOURCES[ROBOT_FILE] = robot_file_values
