"""The friction/mechanics coupling through a stick-slip transition, against the monolithic
reference (cosim.app.reference, Radau at rtol 1e-10).

tests/scenarios/wrist_stick_slip.yaml: the wrist alone commanded, breaking away from sticking
(creep at ~1e-3 rad/s) to 1.8 rad/s in ~0.1 s under Coulomb + viscous friction, ideal drives
(the coupling of friction and mechanics is the only co-simulation error), all units at 1 ms.

- With the friction law handed over (the drivetrain's friction_* outputs, evaluated inside the
  mechanics' error-controlled RODAS3 sub-steps): max |q - q_ref| 1.07e-6 rad at 1 ms
  (measured; 9.8e-7 with a fresh Jacobian at every sub-step), held to 1e-4 rad (the issue's
  bound) and to 4x the fresh-Jacobian value; with the
  error control switched off (a tolerance of 1e9: one sub-step per step) 1.3e-3 rad.
- A master that ignores the friction-law variables (they stay at their start values, 0, so
  the mechanics integrates the drivetrain's linearisation alone: the coupling before): 1.96e-3
  rad at 1 ms, first order across the breakaway; with 10x smaller steps 2.4e-6 rad (it still
  runs correctly, it needs small steps).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from cosim.app.reference import config_from_scenario, simulate
from cosim.app.verify import joint_error, run_cosim, without_friction_law

SCENARIO = Path(__file__).resolve().parent / "scenarios" / "wrist_stick_slip.yaml"
BOUND_RAD = 1e-4  # the bound at 1 ms through the transition
MEASURED_LAW_RAD = 9.8e-7  # joint 6, with the friction law, at 1 ms, a fresh Jacobian each sub-step
MEASURED_LEGACY_RAD = 1.96e-3  # joint 6, without it, at 1 ms
MEASURED_LEGACY_FINE_RAD = 2.4e-6  # joint 6, without it, at 0.1 ms


@pytest.fixture(scope="module")
def reference():
    return simulate(config_from_scenario(SCENARIO))


def _error(reference, path, factor, tmp_path, fmu_dir):
    run = run_cosim(path, factor, None, tmp_path, [fmu_dir])
    return joint_error(reference, run.t, run.q)


def test_wrist_breakaway_is_resolved_at_1ms(reference, tmp_path, fmu_dir):
    """The wrist breaks away inside the run (it creeps first, then slides at > 1 rad/s), and
    the co-simulation at 1 ms follows the reference through it within 1e-4 rad."""
    qd6 = reference.qd[:, 5]
    assert abs(qd6[reference.t < 0.1]).max() < 0.01 and qd6.max() > 1.0
    err = _error(reference, SCENARIO, 1, tmp_path, fmu_dir)
    assert err.max() < BOUND_RAD
    assert err.max() < 4 * MEASURED_LAW_RAD


def test_without_the_friction_law_1ms_fails_and_small_steps_converge(reference, tmp_path, fmu_dir):
    """The same units run by a master that ignores the friction-law variables: at 1 ms the
    linearised friction overshoots the breakaway (more than 1e-4 rad off: the coupling before
    the law was handed over); with 10x smaller steps it converges (>= 100x smaller error)."""
    legacy = without_friction_law(SCENARIO, tmp_path / "legacy.yaml")
    coarse = _error(reference, legacy, 1, tmp_path, fmu_dir).max()
    fine = _error(reference, legacy, 10, tmp_path, fmu_dir).max()
    assert coarse > BOUND_RAD and coarse > MEASURED_LEGACY_RAD / 4
    assert fine < 4 * MEASURED_LEGACY_FINE_RAD and coarse / fine > 100
