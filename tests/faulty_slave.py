"""A unit that fails on purpose (for the master's failure-path tests)."""

from fmu_sources.slave import FmuError, Slave
from fmu_sources.variables import Table, Var


class FaultySlave(Slave):
    """y = u + t; fmi2Error from t >= error_time, NaN output from t >= nan_time."""

    table = Table(
        (
            Var("error_time", "parameter", "fixed", start=1e9, unit="s"),
            Var("nan_time", "parameter", "fixed", start=1e9, unit="s"),
            Var("u", "input", start=0.0, unit="1"),
            Var("y", "output", unit="1", initial_depends=("u",)),
        )
    )

    def exit_initialization_mode(self, t):
        self.reals[self._refs["y"]] = self.real("u")

    def do_step(self, t, h):
        if t >= self.real("error_time") - 1e-12:
            raise FmuError(f"{self.instance_name}: deliberate failure at t = {t:.4f} s")
        value = float("nan") if t >= self.real("nan_time") - 1e-12 else self.real("u") + t + h
        self.reals[self._refs["y"]] = value
