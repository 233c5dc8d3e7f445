"""The physically meaningful ranges of the signals the drives and the drivetrain exchange.

They become the FMI ``min``/``max`` of the inputs (``Var(min=..., max=...)``): the C units'
front end refuses a value set outside them (naming the bound), and ``cosim validate`` reports a
scenario, ``--set`` or event value outside them at its line. Each is far beyond any machine the
units model, so no run of a real robot comes near it (the fastest shipped run, paper_fd's
frictionless wrist, turns its motor at 1.2e5 rad/s over 2.4e5 rad): what it refuses is a typo
or a diverged source (a torque command of 1e30 N m).
"""

from __future__ import annotations

#: motor torque (command or air gap), N m: a large direct drive gives 1e4
MOTOR_TORQUE_N_M = 1e6
#: motor speed, rad/s: 1e8 rpm
MOTOR_SPEED_RAD_S = 1e7
#: joint speed, rad/s
JOINT_SPEED_RAD_S = 1e6
#: motor and joint angle, rad: below it a double still resolves 1.2e-7 rad (a 20-bit encoder
#: count is 6e-6 rad)
ANGLE_RAD = 1e9


def symmetric(bound: float) -> dict[str, float]:
    """``min=-bound, max=bound`` for :class:`fmu_sources.variables.Var`."""
    return {"min": -bound, "max": bound}
