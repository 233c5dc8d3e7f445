"""cosim: the physics and the robot description of the co-simulated 6-DOF robot twin (no FMI).

``Robot``, ``RobotFileError`` and ``load_robot`` (of :mod:`cosim.robot`) are loaded on first
use, so that importing the package (the ``cosim`` command does first) costs nothing.
"""

__all__ = ["Robot", "RobotFileError", "load_robot"]
__version__ = "0.1.0"


def __getattr__(name: str):
    if name in __all__:
        from cosim import robot

        return getattr(robot, name)
    raise AttributeError(f"module 'cosim' has no attribute {name!r}")
