"""Every shipped scenario runs (shortened) through the full stack: build, validate, run,
record; plus what each must show physically even over a short horizon."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoders
from mcap_ros2.decoder import DecoderFactory as Ros2Decoders

from master.mcap_info import read_summary, read_unit_channel
from master.run import run_scenario
from master.scenario import load_scenario
from master.system import build_system
from cosim.app.locations import SCENARIO_DIR

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted(SCENARIO_DIR.glob("*.yaml"))


@pytest.fixture(scope="module")
def runs(fmu_dir, tmp_path_factory):
    """Each scenario run for 30 ms (at least three controller samples)."""
    out = tmp_path_factory.mktemp("runs")
    results = {}
    for path in SCENARIOS:
        mcap = out / f"{path.stem}.mcap"
        results[path.stem] = (
            run_scenario(path, mcap, stop_time=0.03, fmu_search=[fmu_dir], progress=False),
            mcap,
        )
    return results


def test_there_are_the_issue_scenarios():
    names = {p.stem for p in SCENARIOS}
    assert names >= {
        "paper_fd",
        "paper_id",
        "paper_ctc_model",
        "paper_ctc_twin",
        "twin_ctc_switching",
        "twin_ctc_elastic",
        "twin_circle",
        "twin_push",
    }


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_scenario_validates(path, fmu_dir):
    assert build_system(load_scenario(path), [fmu_dir])[1] == []


@pytest.mark.parametrize("name", [p.stem for p in SCENARIOS])
def test_scenario_runs_and_records(runs, name):
    summary, mcap = runs[name]
    assert summary.error is None and summary.simulated_s == pytest.approx(0.03)
    channels, metadata, _, _ = read_summary(mcap)
    topics = {c.topic for c in channels}
    units = load_scenario(SCENARIO_DIR / f"{name}.yaml").model.units
    assert {f"/{unit}" for unit in units} <= topics  # one channel per unit instance
    fmus = {u.fmu for u in units.values()}
    assert "mechanics.fmu" in fmus  # and the commands: a controller or a recording
    assert fmus & {"controller.fmu", "playback.fmu"}
    assert metadata["run"]["status"] == "ok"
    # every channel decodes with the standard decoders (ROS 2 CDR and protobuf)
    decoded = {}
    with open(mcap, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[Ros2Decoders(), ProtobufDecoders()])
        for _, channel, _, _ in reader.iter_decoded_messages(log_time_order=False):
            decoded[channel.topic] = decoded.get(channel.topic, 0) + 1
    assert set(decoded) == topics


def test_paper_id_tracks_the_reference(runs):
    """Inverse-dynamics feed-forward on the ideal robot: the only error is the torque's
    zero-order hold (1 ms) - micro-radians, not the degrees of a wrong model."""
    _, mcap = runs["paper_id"]
    _, ctl = read_unit_channel(mcap, "/controller")
    assert np.abs(ctl["err"]).max() < 1e-6


def test_paper_fd_applies_eq22_torques(runs):
    """Ideal drives and gears pass the controller's Eq. 22 torque through unchanged: the
    drivetrain's joint torque equals 5 sin(2 pi t / 2) N*m on every joint."""
    _, mcap = runs["paper_fd"]
    t, gear = read_unit_channel(mcap, "/drivetrain")
    _, ctl = read_unit_channel(mcap, "/controller")
    assert np.allclose(gear["tau_j"], ctl["tau_ref"], atol=1e-12)
    assert np.allclose(ctl["tau_ref"][-1], 5 * np.sin(2 * np.pi * (t[-1] - 1e-4) / 2.0), atol=1e-9)


def test_twin_push_does_the_work_of_its_force_and_nothing_else(fmu_dir, tmp_path):
    """The 50 N push along base x acts from 1.0 s to 1.2 s: until 1.0 s twin_push is the same
    run as its scenario without events (twin_ctc_scaled_friction), it differs from the next
    step on, and the work its force does equals force times the flange's x displacement
    (W = F dx for a constant force), with no work once the push has ended."""
    channels = {}
    for name in ("twin_push", "twin_ctc_scaled_friction"):
        run_scenario(
            SCENARIO_DIR / f"{name}.yaml",
            tmp_path / f"{name}.mcap",
            stop_time=1.3,
            fmu_search=[fmu_dir],
            progress=False,
        )
        channels[name] = read_unit_channel(tmp_path / f"{name}.mcap", "/mechanics")
    t, pushed = channels["twin_push"]
    _, plain = channels["twin_ctc_scaled_friction"]
    start, end = np.searchsorted(t, 1.0 - 1e-9), np.searchsorted(t, 1.2 - 1e-9)
    assert t[start] == pytest.approx(1.0) and t[end] == pytest.approx(1.2)
    assert np.array_equal(pushed["q"][: start + 1], plain["q"][: start + 1])
    assert np.abs(pushed["qdd"][start + 1] - plain["qdd"][start + 1]).max() > 1e-3
    work = pushed["w_ext"][end] - pushed["w_ext"][start]
    force_times_path = 50.0 * (pushed["ee_pos"][end, 0] - pushed["ee_pos"][start, 0])
    assert abs(force_times_path) > 1.0  # the flange moves along the push: a real check
    # measured: 1.1e-5 J of 6.3 J (the integration of the power); bound 4.4x that
    assert work == pytest.approx(force_times_path, abs=5e-5)
    assert np.all(pushed["w_ext"][end:] == pushed["w_ext"][end])


def test_twin_circle_starts_on_the_circle(runs):
    _, mcap = runs["twin_circle"]
    _, mech = read_unit_channel(mcap, "/mechanics")
    assert np.allclose(mech["ee_pos"][0], [0.7, 0.0, 0.5], atol=1e-9)
