"""The units under a Jacobi master (libcosim's scheme, docs/ssp.md "Other tools"): every unit
steps from the outputs of the previous communication point, handed over once after all steps.

The rigid drivetrain's torque is then that of the previous point's joint speed; the mechanics
takes the drivetrain's friction law out and adds it back at the speed the drivetrain saw
(q_lin, qd_lin: docs/architecture.md, Coupling). Added back at its own speed instead, the
stiff friction slope (~1000 N*m*s/rad near zero speed) is left as an explicit term and the
coupling diverges within 31 ms of paper_ctc_model (the mechanics' step fails, fmi2Discard).
"""

from __future__ import annotations

import numpy as np

from cosim.app.locations import SCENARIO_DIR
from master.fmu import FmuUnit
from master.mcap_info import read_unit_channel
from master.run import run_scenario
from master.scenario import base_step_ns, load_scenario
from master.system import require_system

SCENARIO = SCENARIO_DIR / "paper_ctc_model.yaml"
STOP_S = 0.1
N = 6
# The Jacobi scheme delays each path of the loop by one 1 ms step; against the Gauss-Seidel
# run the joint angles differ by at most 1.4e-3 rad in these 0.1 s (measured: joint 2; 8e-4 on
# joint 3, below 2e-4 on the others). The bound is 3.5x the measured difference; a diverging
# coupling leaves it by orders of magnitude or fails the mechanics' step (at 31 ms, when the
# law is added back at the mechanics' own speed).
MAX_Q_DIFFERENCE_RAD = 5e-3


def jacobi_joint_angles(fmu_dir) -> np.ndarray:
    """mechanics.q (steps, 6) of paper_ctc_model stepped Jacobi-wise to STOP_S: all units from
    the previous point's outputs, then every output handed over once (as libcosim does)."""
    system = require_system(load_scenario(SCENARIO), [fmu_dir])
    units = {name: FmuUnit(system.descriptions[name], name) for name in system.scenario.model.units}
    for name, unit in units.items():
        unit.instantiate()
        unit.setup_experiment(0.0, STOP_S)
        for var, value in {**system.parameters[name], **system.input_values[name]}.items():
            unit.set_value(var, value)
        unit.enter_initialization_mode()
        unit.prepare_io([], [])
    for unit in units.values():
        unit.exit_initialization_mode()

    def transfer() -> None:
        values = [(link, units[link.src_unit].get_value(link.src_var)) for link in system.links]
        for link, value in values:
            units[link.dst_unit].set_value(link.dst_var, value)

    for _ in units:  # the initial values through the chain
        transfer()
    h = base_step_ns(system.scenario.model) / 1e9
    angles = []
    try:
        for k in range(round(STOP_S / h)):
            for unit in units.values():
                unit.do_step(k * h, h)  # fmi2Discard (a failed step) raises
            transfer()
            angles.append([units["mechanics"].get_value(f"q[{i}]") for i in range(1, N + 1)])
    finally:
        for unit in units.values():
            unit.free()
    return np.array(angles)


def test_jacobi_master_runs_paper_ctc_model_near_gauss_seidel(fmu_dir, tmp_path):
    jacobi = jacobi_joint_angles(fmu_dir)
    mcap = tmp_path / "gauss_seidel.mcap"
    summary = run_scenario(SCENARIO, mcap, stop_time=STOP_S, fmu_search=[fmu_dir], progress=False)
    assert summary.error is None
    t, mech = read_unit_channel(mcap, "/mechanics")
    gauss_seidel = mech["q"][1:]  # the points after each step (the first is t = 0)
    assert gauss_seidel.shape == jacobi.shape
    difference = np.abs(jacobi - gauss_seidel).max(axis=0)
    print("max |q Jacobi - q Gauss-Seidel| per joint [rad]:", difference)
    assert difference.max() < MAX_Q_DIFFERENCE_RAD
