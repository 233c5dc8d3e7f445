"""What the master's schedule promises, checked on the physics at the exact step.

- Direct feedthrough: the rigid drivetrain's motor side is the link side times the gear ratio
  (Eq. 27: theta_m = n q, omega_m = n qd) on every recorded step, because the master refreshes
  the drivetrain after the mechanics steps. Without the refresh the recorded motor angle is the
  one of the step before (0.06 rad off in a Figure 16 run).
- Events: an event at t acts on the step that starts at t. The run is identical to one without
  the event up to and including the sample at t, and differs from the next sample on.
"""

from __future__ import annotations

import numpy as np

from cosim.app.locations import SCENARIO_DIR
from cosim.robot import load_robot
from master.mcap_info import read_unit_channel
from master.run import run_scenario

EPS = np.finfo(float).eps


def _run(path, out, fmu_dir, stop_time):
    run_scenario(path, out, stop_time=stop_time, fmu_search=[fmu_dir], progress=False)
    return read_unit_channel(out, "/mechanics"), read_unit_channel(out, "/drivetrain")


def test_the_rigid_motor_side_is_n_times_the_link_side_on_every_step(tmp_path, fmu_dir):
    (t_m, mech), (t_d, drive) = _run(
        SCENARIO_DIR / "paper_ctc_twin.yaml", tmp_path / "r.mcap", fmu_dir, 0.3
    )
    assert np.array_equal(t_m, t_d) and len(t_m) == 301
    n = load_robot().gear_ratio
    # one rounded product each side: a bound of 2 ulp of n q (measured: 0 exactly)
    for motor, link in (("theta_m", "q"), ("omega_m", "qd")):
        expected = n * mech[link]
        assert np.all(np.abs(drive[motor] - expected) <= 2 * EPS * np.abs(expected)), motor
    assert np.abs(mech["qd"][1:]).max() > 0.1  # the arm moves: the check is not of zeros


def test_an_event_acts_on_the_step_that_starts_at_its_time(tmp_path, fmu_dir):
    text = (SCENARIO_DIR / "paper_ctc_twin.yaml").read_text()
    (tmp_path / "free.yaml").write_text(text)
    (tmp_path / "pushed.yaml").write_text(
        text + 'events:\n  - {time: 0.1, set: "mechanics.f_ext[3]", value: -50.0}\n'
    )
    (t, free), _ = _run(tmp_path / "free.yaml", tmp_path / "free.mcap", fmu_dir, 0.105)
    (t_p, pushed), _ = _run(tmp_path / "pushed.yaml", tmp_path / "pushed.mcap", fmu_dir, 0.105)
    assert np.array_equal(t, t_p)
    before, after = t <= 0.1 + 1e-9, t > 0.1 + 1e-9
    assert np.array_equal(free["qdd"][before], pushed["qdd"][before])
    # 50 N down on the flange changes the joint accelerations at once (qdd is direct in f_ext)
    first = np.argmax(after)
    assert round(t[first], 6) == 0.101
    assert np.abs(pushed["qdd"][first] - free["qdd"][first]).max() > 1.0


def test_the_gauss_seidel_order_follows_the_signal_flow(fmu_dir):
    """paper_ctc_twin lists controller, drives, drivetrain, mechanics. Its unit graph: mechanics
    -> controller -> drives <-> drivetrain <-> mechanics. By the rule (fewest inputs from units
    not yet placed, ties in listed order): controller and mechanics wait on one unit each, so
    the controller (listed first) goes first; then the drives and the mechanics wait on the
    drivetrain only (1 each, the drivetrain on two) and the drives are listed first; then
    drivetrain and mechanics wait on each other (1 each) and the drivetrain is listed first. So the torque command flows down the chain in
    the step it is computed: controller, drives, drivetrain, mechanics."""
    from master.scenario import load_scenario
    from master.system import build_system

    system, problems = build_system(load_scenario(SCENARIO_DIR / "paper_ctc_twin.yaml"), [fmu_dir])
    assert problems == []
    assert system.order == ["controller", "drives", "drivetrain", "mechanics"]
