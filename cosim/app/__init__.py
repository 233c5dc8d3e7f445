"""The application: every ``cosim`` command and what only they use (sweeps, verify, bench,
plots, export, the paper's tables, the monolithic reference), with the shipped scenarios,
sweeps and Foxglove layout as package data. It sits on top of the physics (``cosim``), the
units (``fmu_sources``) and the master (``master``); nothing below imports it."""

import signal as _signal
import threading as _threading

# a Ctrl-C while these (pydantic, numpy) load is held and noted, as cosim.app.entry holds one
# while the commands load: the console script imports this package before its handler is set
interrupted_while_loading = False


def _note_interrupt(signum, frame):
    global interrupted_while_loading
    interrupted_while_loading = True


_held = _threading.current_thread() is _threading.main_thread()
_previous = _signal.signal(_signal.SIGINT, _note_interrupt) if _held else None
try:
    from fmu_sources.robot_parameters import ROBOT_FILE, robot_file_values
    from master.system import PARAMETER_SOURCES

    # a scenario names a robot file for the mechanics' or the controller's robot parameters
    PARAMETER_SOURCES[ROBOT_FILE] = robot_file_values
finally:
    if _held:
        _signal.signal(_signal.SIGINT, _previous)
