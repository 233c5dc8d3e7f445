"""The master on the robot's units: the native stepping loop writes the Python loop's
recording byte for byte with the viewer's channels, the C drivetrain swapped for its Python
reference, the CLI's exit codes with the controller's law run, and outputs no one reads left
uncomputed by the mechanics. (The master's generic behaviour, on small FMUs that are not the
robot's, is in tests/test_master.py.)"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fmu_sources import drivetrain
from fmu_sources.build import build_fmu
from master.cli import EXIT_FAILED, EXIT_OK, EXIT_USAGE
from master.mcap_info import read_summary, read_unit_channel
from master.observer import Observer
from master.run import run_scenario
from master.scenario import load_scenario

from tests.test_master import _faulty_scenario, _file_messages, _run_fields, write


@pytest.fixture(scope="module")
def fmu_dir(fmu_dir, tmp_path_factory):
    """The session's shipped FMUs (linked, not built again) beside a Python drivetrain."""
    out = tmp_path_factory.mktemp("fmus")
    for shipped in fmu_dir.glob("*.fmu"):
        (out / shipped.name).symlink_to(shipped)
    build_fmu(drivetrain.python_unit_specs()[0], out)
    return out


CHAIN = """\
name: chain
stop_time: 0.05
units:
  controller: {fmu: controller.fmu, step: 1.0e-3, parameters: {mode: computed_torque}}
  drives: {fmu: ideal_drives.fmu, step: 1.0e-3}
  drivetrain: {fmu: drivetrain.fmu, step: 1.0e-3}
  mechanics:
    fmu: mechanics.fmu
    step: 1.0e-3
    inputs: {f_ext: [0, 0, 0, 0, 0, 0]}
connections:
  - mechanics.q -> controller.q_meas
  - mechanics.qd -> controller.qd_meas
"""


# ---- the native stepping loop against the Python one ---------------------------------------

VIEWER = """\
viewer:
  unit: mechanics
  frames: [link1, link2, link3, link4, link5, link6]
  tf_rate_hz: 300
"""


MULTIRATE = (
    CHAIN.replace(
        """  mechanics:
    fmu: mechanics.fmu
    step: 1.0e-3""",
        """  mechanics:
    fmu: mechanics.fmu
    step: 5.0e-4""",
    ).replace(
        "drives: {fmu: ideal_drives.fmu, step: 1.0e-3}",
        "drives: {fmu: ideal_drives.fmu, step: 2.0e-3, decimation: 3}",
    )
    + """\
events:
  - {time: 0.0125, set: "mechanics.f_ext[3]", value: -200.0}
"""
    + VIEWER
)


VIEWED = (
    CHAIN
    + """\
events:
  - {time: 0.013, set: "mechanics.f_ext[3]", value: -200.0}
"""
    + VIEWER
)


@pytest.mark.parametrize(
    "text, counts",
    [
        (MULTIRATE, {"/mechanics": 101, "/drives": 9}),  # t = 0 and 100 steps; every 3rd of 26
        (VIEWED, {"/mechanics": 51, "/drives": 51, "/tf": 13}),
    ],
)  # 1 ms; /tf >= 3.33 ms apart
def test_native_loop_records_what_the_python_loop_records(
    tmp_path, fmu_dir, monkeypatch, text, counts
):
    """Multi-rate (0.5, 1, 2 ms) with decimation, or one rate; a refreshed feedthrough unit,
    an event and the viewer channels: the C loop with batches of any size writes the Python
    loop's messages, byte for byte and in the same order, and the same summary."""
    from master.schedule import Simulation

    path = write(tmp_path, text)
    runs = {}
    for label, engine, batch_wall in (
        ("python", "python", None),
        ("native", "native", None),
        ("native, 1-step batches", "native", 1e-12),
    ):
        if batch_wall is not None:
            monkeypatch.setattr(Simulation, "BATCH_WALL_S", batch_wall)
        out = tmp_path / f"{label}.mcap"
        summary = run_scenario(path, out, fmu_search=[fmu_dir], progress=False, engine=engine)
        runs[label] = (summary, _file_messages(out), _run_fields(out))
    reference, messages, fields = runs["python"]
    assert {"/tf", "/joint_states", "/controller", "/drivetrain"} <= {m[0] for m in messages}
    for topic, count in counts.items():
        assert sum(m[0] == topic for m in messages) == count, topic
    for label in ("native", "native, 1-step batches"):
        summary, other, other_fields = runs[label]
        assert other == messages, label
        assert other_fields == fields and summary.steps == reference.steps
        assert summary.fmi_calls == reference.fmi_calls and summary.max_abs == reference.max_abs


# ---- swapping a unit ---------------------------------------------------------------------------


def test_swap_a_unit_by_one_line(tmp_path, fmu_dir):
    """The C drivetrain swapped for its Python reference (drivetrain_py, the same signals) by
    one line: the run records the other FMU, and the motion agrees to rounding (the same
    equations in two languages; measured over 50 steps: q 5e-20 rad, allowed 1e-15 rad, a
    few ulp of a 1 rad angle; tau_j 1.4e-14 N.m of 102 N.m, allowed 1e-15 of the peak)."""
    import json

    from master.fmu import FmuDescription

    first = tmp_path / "c.mcap"
    run_scenario(write(tmp_path, CHAIN, "one.yaml"), first, fmu_search=[fmu_dir], progress=False)
    swapped = tmp_path / "python.mcap"
    run_scenario(
        write(tmp_path, CHAIN.replace("fmu: drivetrain.fmu", "fmu: drivetrain_py.fmu"), "two.yaml"),
        swapped,
        fmu_search=[fmu_dir],
        progress=False,
    )

    guid = lambda path: json.loads(read_summary(path)[1]["fmus"]["drivetrain"])["guid"]  # noqa
    assert guid(swapped) == FmuDescription(fmu_dir / "drivetrain_py.fmu").guid != guid(first)
    q_c, q_py = (read_unit_channel(p, "/mechanics")[1]["q"] for p in (first, swapped))
    tau_c, tau_py = (read_unit_channel(p, "/drivetrain")[1]["tau_j"] for p in (first, swapped))
    assert np.abs(q_c - q_c[0]).max() > 1e-4  # the arm moves (1.4e-4 rad)
    assert np.abs(q_py - q_c).max() <= 1e-15
    assert np.abs(tau_py - tau_c).max() <= 1e-15 * np.abs(tau_c).max()


# ---- CLI ---------------------------------------------------------------------------------------


def test_cli_exit_codes(tmp_path, fmu_dir, faulty_dir, capsys, monkeypatch):
    from cosim.app import cli, locations

    monkeypatch.setattr(locations, "fmu_search", lambda: [fmu_dir, faulty_dir])
    good = write(tmp_path, CHAIN, "good.yaml")
    assert cli.main(["validate", str(good)]) == EXIT_OK
    bad = write(tmp_path, CHAIN.replace("stop_time: 0.05", "stop_time: -1"), "bad.yaml")
    assert cli.main(["validate", str(bad)]) == EXIT_USAGE
    assert f"{bad}:2: stop_time" in capsys.readouterr().err
    out = tmp_path / "cli.mcap"
    monkeypatch.setattr(locations, "build_stale_fmus", lambda *_: [])
    assert (
        cli.main(
            [
                "run",
                str(good),
                "-o",
                str(out),
                "--set",
                "controller.mode=pd_gravity",
                "--set",
                "controller.kp=3000",
                "--set",
                "controller.kd=70",
                "--stop-time",
                "0.01",
            ]
        )
        == EXIT_OK
    )
    printed = capsys.readouterr().out
    assert "real time" in printed
    assert_pd_gravity_ran(out, kp=3000.0, kd=70.0)
    assert_summary_matches_recording(printed, out)
    failing = _faulty_scenario(tmp_path, error_time=0.005)
    assert cli.main(["run", str(failing), "-o", str(tmp_path / "f.mcap")]) == EXIT_FAILED
    assert cli.main(["inspect", str(out)]) == EXIT_OK
    assert "/mechanics" in capsys.readouterr().out
    assert cli.main(["inspect", str(fmu_dir / "mechanics.fmu")]) == EXIT_OK
    assert_lists_variables(capsys.readouterr().out, fmu_dir / "mechanics.fmu")
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(out.read_bytes()[:200])
    assert cli.main(["inspect", str(truncated)]) == EXIT_USAGE
    assert f"{truncated}: not a readable MCAP file" in capsys.readouterr().err


def assert_pd_gravity_ran(path: Path, kp: float, kd: float) -> None:
    """Every recorded controller sample is tau = Kp e + Kd de + g(q): q = q_ref - err is the
    angle it read, de = qd_ref - qd_est, g from Pinocchio on the robot model. The PD terms
    reach 2.5e-2 N.m; the law holds to 6.6e-15 N.m measured, 5e-14 N.m allowed (a few ulp
    of the 100 N.m gravity torque)."""
    import pinocchio as pin

    from cosim.robot import load_robot, pinocchio_model

    model = pinocchio_model(load_robot())
    data = model.createData()
    _, c = read_unit_channel(path, "/controller")
    q = c["q_ref"] - c["err"]
    gravity = np.array([pin.computeGeneralizedGravity(model, data, qk) for qk in q])
    pd = kp * c["err"] + kd * (c["qd_ref"] - c["qd_est"])
    assert np.abs(pd).max() > 1e-2  # 2.5e-2 N.m: the PD terms count
    assert np.abs(c["tau_ref"] - gravity - pd).max() <= 5e-14


def assert_summary_matches_recording(printed: str, path: Path) -> None:
    """The run summary's max |err| per joint is the max of |err| in the MCAP (as printed,
    4 significant digits)."""
    shown = printed.split("max |err| per joint [rad]:", 1)[1].split()[:6]  # rich may wrap
    err = read_unit_channel(path, "/controller")[1]["err"]
    assert shown == [f"{e:.3e}" for e in np.abs(err).max(axis=0)]


def assert_lists_variables(printed: str, fmu: Path) -> None:
    """`cosim inspect X.fmu` has one row per model variable, as fmpy reads the model
    description: name, causality, variability, type, unit and start value, in order."""
    from fmpy import read_model_description

    variables = read_model_description(str(fmu)).modelVariables
    rows = {line.split()[0]: line.split() for line in printed.splitlines()[5:] if line.strip()}
    assert len(rows) == len(variables)
    for v in variables:
        expected = [v.name, v.causality, v.variability, v.type] + [
            x for x in (v.unit, v.start) if x
        ]
        assert rows[v.name][: len(expected)] == expected, v.name


class _Keep(Observer):
    """Observer keeping every output row it sees; ``wanted``: what its ``reads`` hook asks for
    (None: no hook, so every output is read)."""

    def __init__(self, wanted=None):
        self.rows: dict[str, list[np.ndarray]] = {}
        if wanted is not None:
            self.reads = lambda sim: wanted

    def on_start(self, sim):
        pass

    def on_output(self, unit, t_ns, outputs):
        self.rows.setdefault(unit, []).append(outputs.copy())

    def on_progress(self, t_ns):
        pass

    def on_finish(self, sim, error):
        pass


def _simulate(path, fmu_dir, observer, engine):
    from master.fmu import FmuUnit
    from master.schedule import Simulation
    from master.system import require_system

    scenario = load_scenario(path)
    system = require_system(scenario, [fmu_dir], [])
    units = {name: FmuUnit(system.descriptions[name], name) for name in scenario.model.units}
    sim = Simulation(system, units, [observer], engine=engine)
    try:
        sim.initialize(scenario.model.stop_time)
        sim.run(int(round(scenario.model.stop_time * 1e9)))
        names = {name: unit.output_names for name, unit in units.items()}
    finally:
        sim.close()
    return {unit: np.array(rows) for unit, rows in observer.rows.items()}, names


@pytest.mark.parametrize("engine", ["python", "native"])
def test_outputs_no_one_reads_are_not_fetched(tmp_path, fmu_dir, engine):
    """An observer that reads only the mechanics' q: the loop fetches q and what is routed, and
    nothing else (the mechanics' qdd, poses and energies keep their initial values, so the unit
    never computes them); q and the controller's routed inputs come out bit for bit as in a run
    where every output is read."""
    path = write(tmp_path, CHAIN)
    full, names = _simulate(path, fmu_dir, _Keep(), engine)
    wanted = {"mechanics": [f"q[{i}]" for i in range(1, 7)]}
    few, _ = _simulate(path, fmu_dir, _Keep(wanted), engine)
    mech = names["mechanics"]
    q = [mech.index(n) for n in wanted["mechanics"]]
    assert len(few["mechanics"]) == len(full["mechanics"]) == 51
    assert np.array_equal(few["mechanics"][:, q], full["mechanics"][:, q])
    assert np.ptp(full["mechanics"][:, q[1]]) > 1e-4  # it moved
    tau = [names["drivetrain"].index(f"tau_j[{i}]") for i in range(1, 7)]  # routed: fetched
    assert np.array_equal(few["drivetrain"][:, tau], full["drivetrain"][:, tau])
    for name in ("qdd[2]", "ee_pos[1]", "link3_quat[1]", "e_kin"):
        column = mech.index(name)
        assert np.all(few["mechanics"][:, column] == few["mechanics"][0, column]), name
        assert np.ptp(full["mechanics"][:, column]) > 0, name
