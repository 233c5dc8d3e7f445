"""Loaded FMU instances kept between the runs of one process (sweeps run many variants of one
scenario: loading an FMU, instantiating it and its own set-up can cost more than a short run).

A run takes its units from the pool (:meth:`UnitPool.take`) and gives them back when it ends
(:meth:`UnitPool.give`). A unit given back has been terminated; the next run that takes it
calls fmi2Reset (FMI 2.0: the instance is as fmi2Instantiate left it, start values included)
and then sets the experiment and its parameters as for a fresh instance, so the run computes
what a fresh run computes. Units are matched by the FMU's bytes (sha256) and the instance
name; a unit whose run failed is freed, not kept (its state is not to be trusted).
"""

from __future__ import annotations

from master.fmu import FmuDescription, FmuUnit


class UnitPool:
    """Idle FmuUnits by (FMU sha256, instance name)."""

    def __init__(self):
        self._idle: dict[tuple[str, str], list[FmuUnit]] = {}

    def take(self, description: FmuDescription, instance: str) -> FmuUnit:
        """An idle unit of this FMU and instance name, else a new (not instantiated) one."""
        idle = self._idle.get((description.sha256, instance))
        if idle:
            return idle.pop()
        return FmuUnit(description, instance)

    def give(self, unit: FmuUnit) -> None:
        """Keep a terminated, still instantiated unit for a later run."""
        if unit.instantiated:
            self._idle.setdefault((unit.desc.sha256, unit.instance), []).append(unit)
        else:
            unit.free()

    def clear(self) -> None:
        """Free every idle unit."""
        for units in self._idle.values():
            for unit in units:
                unit.free()
        self._idle.clear()

    def __len__(self) -> int:
        return sum(len(units) for units in self._idle.values())
