"""What may change a run while it goes: a :class:`Manipulator` (libcosim's name).

Before each base step the scheduler asks every manipulator for its changes at that time and
applies them as a scenario event is applied (an input, taken at the unit's next step, or a
tunable parameter, set at once); every observer then hears of each through
:meth:`master.observer.Observer.on_change`. A manipulator does not see outputs: an object that
needs both (the live server) is an observer too. docs/architecture.md, "Extension points".
"""

from __future__ import annotations

from abc import ABC, abstractmethod


class Manipulator(ABC):
    """Changes to a run, asked for from the thread that steps the units."""

    def change_times(self) -> list[int]:
        """Times (ns) known in advance at which :meth:`changes` has some: a native batch ends
        there, as at a scenario event. Changes at other times take effect at the next batch
        start (about every 0.1 s of wall time)."""
        return []

    @abstractmethod
    def changes(self, t_ns: int) -> list[tuple[str, str, object]]:
        """The changes ``(unit, variable, value)`` to apply before the base step at ``t_ns``
        (checked by whoever made them: the scheduler applies them as they are)."""
