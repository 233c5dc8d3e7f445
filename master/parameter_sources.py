"""Scenario parameters that are no variable of their unit's FMU but stand for several of its
variables, registered by the application (cosim's ``robot_file``: a robot file for the robot
parameters of the mechanics or the controller): name -> function(the FMU's variables, the
value) -> {variable: value}, or a problem (text). The unit's other parameters override them
(master.system applies them).

A module of its own that imports nothing, so that an application registers its sources at
its own import without loading the master (cosim's entry point holds Ctrl-C only while it
loads the commands, after its package's import)."""

from __future__ import annotations

from typing import Callable

PARAMETER_SOURCES: dict[str, Callable[[dict, object], dict | str]] = {}
