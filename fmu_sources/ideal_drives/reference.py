"""The ideal drives in Python: the readable reference of ideal_drives.c, on the same table
(fmu_sources/ideal_drives TABLE); python_unit_spec() packages it for the tests."""

from __future__ import annotations

import numpy as np

from fmu_sources.ideal_drives import TABLE
from fmu_sources.slave import Slave


class IdealDrivesSlave(Slave):
    table = TABLE

    def exit_initialization_mode(self, t: float) -> None:
        self.check_bounds()  # k_t, tau_peak > 0: their table's min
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
