"""Scenario parameters that are no variable of their unit's FMU but stand for several of its
variables, registered by the application that embeds the master (cosim's ``robot_file``: a
robot file for the robot parameters of the mechanics or the controller): name ->
function(the FMU's variables, the value) -> {variable: value}, or a problem (text). The
system's checks (master.system) expand them; the unit's other parameters override what they
give. A module of its own, importing nothing, so that registering costs no start-up time."""

from __future__ import annotations

from typing import Callable

PARAMETER_SOURCES: dict[str, Callable[[dict, object], "dict | str"]] = {}
