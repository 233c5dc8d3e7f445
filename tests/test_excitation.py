"""The Fourier-series excitation: derivatives, start at rest, the shipped design inside the
robot's limits, and the controller unit's `trajectory: fourier` reference equal to it."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.app.locations import SCENARIO_DIR, build_stale_fmus, fmu_search
from cosim.excitation import HARMONICS, FourierSeries, default_limits
from cosim.robot import load_robot
from master.mcap_info import read_unit_channel
from master.run import run_scenario
from support.yamlsource import load_yaml

SCENARIO = SCENARIO_DIR / "twin_excitation.yaml"


def _shipped_series() -> FourierSeries:
    params = load_yaml(SCENARIO)[1]["units"]["controller"]["parameters"]
    a = np.array(params["fourier_a"], float).reshape(6, HARMONICS)
    b = np.array(params["fourier_b"], float).reshape(6, HARMONICS)
    return FourierSeries(
        2 * np.pi * params["fourier_frequency"], np.array(params["theta0"], float), a, b
    )


def test_derivatives_match_finite_differences_and_start_at_rest():
    rng = np.random.default_rng(0)
    series = FourierSeries.from_free(
        2 * np.pi * 0.2, rng.normal(size=6), rng.normal(0, 0.2, size=6 * 2 * (HARMONICS - 1))
    )
    t = np.linspace(0.0, 5.0, 2001)
    q, qd, qdd = series(t)
    h = 1e-5
    # central differences: error ~ h^2 q''' / 6, about 1e-10 here; 1e-7 leaves margin
    assert np.max(np.abs((series(t + h)[0] - series(t - h)[0]) / (2 * h) - qd)) < 1e-7
    assert np.max(np.abs((series(t + h)[1] - series(t - h)[1]) / (2 * h) - qdd)) < 1e-7
    q0, qd0, qdd0 = series(0.0)
    assert np.allclose(q0, series.q_start, atol=1e-14)
    assert np.allclose(qd0, 0, atol=1e-14) and np.allclose(qdd0, 0, atol=1e-14)
    assert np.allclose(series(series.period)[0], q0, atol=1e-12)  # periodic


def test_shipped_design_stays_inside_the_limits():
    """Sampled densely (10 kHz over a period) against the limits themselves."""
    robot = load_robot()
    limits = default_limits(robot)
    series = _shipped_series()
    q, qd, qdd = series(np.linspace(0.0, series.period, 100_001))
    assert np.all(q >= limits.q_lower) and np.all(q <= limits.q_upper)
    assert np.all(np.abs(qd) <= limits.qd_max)
    assert np.all(np.abs(qdd) <= limits.qdd_max)


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    build_stale_fmus()
    out = tmp_path_factory.mktemp("excitation") / "run.mcap"
    run_scenario(SCENARIO, out, stop_time=0.5, fmu_search=fmu_search(), progress=False)
    return out


def test_controller_reference_is_the_series(short_run):
    t, ctl = read_unit_channel(short_run, "/controller")
    # a sample taken at t_k is held and recorded at the end of its step, t_k+1
    q, qd, qdd = _shipped_series()(t[:-1])
    assert np.max(np.abs(ctl["q_ref"][1:] - q)) < 1e-12
    assert np.max(np.abs(ctl["qd_ref"][1:] - qd)) < 1e-12
    assert np.max(np.abs(ctl["qdd_ref"][1:] - qdd)) < 1e-12


def test_controller_refuses_a_series_that_does_not_start_at_rest(tmp_path):
    from master.schedule import SimulationError

    with pytest.raises(SimulationError, match="fourier_a of joint 1 does not start at rest"):
        run_scenario(
            SCENARIO,
            tmp_path / "bad.mcap",
            overrides=["controller.fourier_a[1]=0.5"],
            stop_time=0.01,
            fmu_search=fmu_search(),
            progress=False,
        )
