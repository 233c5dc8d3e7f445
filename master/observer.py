"""What may watch a run: an :class:`Observer` reads, it never writes into the run.

The scheduler (:class:`master.schedule.Simulation`) calls an observer at fixed points of a
run; every method has a default that does nothing, so an observer defines only what it uses.
What may change a run is a :class:`master.manipulator.Manipulator`, a type of its own (an
object that does both, the live server, is both). docs/architecture.md, "Extension points".
"""

from __future__ import annotations

import numpy as np


class Observer:
    """A base class: the scheduler takes only its instances. Called in the order the
    observers were given, all from the thread that steps the units; ``sim`` is the
    :class:`master.schedule.Simulation`, ``batch`` a :class:`master.schedule.Batch`."""

    # it does a batch's work on a thread of its own after on_batch returns (the recorder's
    # writer thread): the native loop then ends a run in ever shorter batches, so that what
    # is left to do after the last step is a short batch's work, not a long one's
    works_behind = False

    def reads(self, sim) -> dict[str, list[str]] | None:
        """The outputs it looks at in the stepping loop, ``{unit: [output names]}`` (units
        left out: none of theirs); None: every output of every unit. The loop fetches only
        the outputs that are routed to a unit or read by an observer."""
        return None

    def on_start(self, sim) -> None:
        """The units are initialized; the outputs at t = 0 follow through ``on_output``."""

    def on_loop_start(self, sim) -> None:
        """The stepping loop starts (after the native stepper is built)."""

    def on_output(self, unit: str, t_ns: int, outputs: np.ndarray) -> None:
        """``unit`` completed a step at ``t_ns``: its Real outputs (a buffer reused after the
        call: copy what is kept)."""

    def on_batch(self, batch) -> None:
        """A native batch of steps completed; by default each of its outputs goes to
        :meth:`on_output` in the order the steps completed."""
        for unit, t_ns, outputs in batch.records():
            self.on_output(unit, t_ns, outputs)

    def on_progress(self, t_ns: int) -> None:
        """Simulated time reached ``t_ns`` (at the progress interval)."""

    def on_change(self, t_ns: int, unit: str, var: str, value) -> None:
        """A manipulator's change was applied before the base step at ``t_ns``."""

    def on_finish(self, sim, error: BaseException | None) -> None:
        """The run ended, completed (``error`` None) or not."""
