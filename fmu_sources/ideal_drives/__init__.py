"""An ideal torque source with the drives unit's signals (a stand-in for the drives FMU).

``tau_m = clip(tau_m_ref, +-tau_peak)`` over each step, currents ``i_q = tau_m / k_t``, no
losses; swap it for ``drives.fmu`` by changing one line of a scenario.
"""

from __future__ import annotations

import numpy as np

from cosim.robot import load_robot
from fmu_sources.build import UnitSpec, default_robot_file
from fmu_sources.drives.table import N, signals
from fmu_sources.slave import FmuError, Slave
from fmu_sources.variables import Capabilities, Table, vector


def _parameters():
    m = load_robot(default_robot_file()).motors
    return [*vector("k_t", N, "parameter", variability="fixed", start=list(m.k_t), unit="N.m/A",
                    description="torque constant"),
            *vector("tau_peak", N, "parameter", variability="fixed", start=list(m.tau_peak),
                    unit="N.m", description="peak torque")]


class IdealDrivesSlave(Slave):
    table = Table(tuple(_parameters() + signals()))

    def exit_initialization_mode(self, t: float) -> None:
        for base in ("k_t", "tau_peak"):
            values = self.view(base)
            bad = np.flatnonzero(~(values > 0))
            if bad.size:
                raise FmuError(f"{self.instance_name}: {base}[{bad[0] + 1}] = "
                               f"{values[bad[0]]:g}: expected > 0")
        self.energy = 0.0
        self._publish(0.0)

    def _publish(self, h: float) -> None:
        peak = self.view("tau_peak")
        tau = np.clip(self.view("tau_m_ref"), -peak, peak)
        power = tau * self.view("omega_m")
        self.energy += float(power.sum()) * h
        self.view("tau_m")[:] = tau
        self.view("i_q")[:] = tau / self.view("k_t")
        self.view("p_elec")[:] = power
        self.reals[self._refs["p_dc"]] = float(power.sum())
        self.reals[self._refs["e_dc"]] = self.energy
        self.reals[self._refs["e_mech"]] = self.energy

    def do_step(self, t: float, h: float) -> None:
        self._publish(h)


def unit_spec() -> UnitSpec:
    return UnitSpec(name="ideal_drives", table=IdealDrivesSlave.table,
                    slave="fmu_sources.ideal_drives:IdealDrivesSlave",
                    description="ideal torque sources with the drives unit's signals",
                    default_step=1e-3, capabilities=Capabilities())
