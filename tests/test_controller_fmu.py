"""The controller FMU (native C++: fmu_sources/controller/*.cpp on the C front end, no Python)
against its Python reference (fmu_sources/controller/reference.py: ControllerSlave on
cosim.control, cosim.trajectory, cosim.excitation, cosim.friction), driven in-process with the
same inputs sample by sample: two implementations of Eq. 34 with its friction feed-forward,
the ID feed-forward, PD + gravity, Eq. 22, the Eq. 23 / hold / circle (closed-form IK, nearest
or a fixed branch, qd and qdd through the flange Jacobian) / Fourier references, encoder
quantisation, the differenced or measured speed, a detuned model, retuned gains and the sample
timing must give the same numbers.

Tolerance: the references, err and qd_est of the joint and hold trajectories, and the Eq. 22
torques, are the same scalar arithmetic on the same libm: bit for bit. Everything else relative
to each output's largest magnitude over the run (at least 1 in its unit), measured over every
case here: the references and err within 8.9e-16 of it (the circle: Eigen's LU against
LAPACK's and the IK's 3x3 products; the Fourier series summed in order against numpy's BLAS:
4 ulp of its 5.6 rad), the torques within 3.3e-15 (computed torque: one RNEA pass against
M v + b, 7.5e-16; the Fourier case: those 4 ulp of the reference fed back through kp); the
tolerances RELATIVE = 4e-15 and TORQUE_RELATIVE = 1.5e-14 keep a margin of 4.5 over them.
"""

from __future__ import annotations

import itertools
import math
import shutil
import tempfile

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

from cosim.app.locations import SCENARIO_DIR
from cosim.robot import load_robot
from fmu_helpers import Driven, initialized_slave
from fmu_sources import controller
from fmu_sources.build import build_fmu, default_robot_file
from fmu_sources.controller.reference import ControllerSlave
from fmu_sources.slave import FmuError

TS = 1e-3
T_MOTION = 0.25  # s: short, so a run covers rest, the whole motion and rest again
STEPS = 300
RELATIVE = 4e-15  # of the references, err and qd_est
TORQUE_RELATIVE = 1.5e-14  # of tau_m_ref, tau_ref
TORQUES = ("tau_m_ref", "tau_ref")
OUTPUTS = ("tau_m_ref", "tau_ref", "q_ref", "qd_ref", "qdd_ref", "err", "qd_est")
REFERENCE_OUTPUTS = ("q_ref", "qd_ref", "qdd_ref", "err", "qd_est")


@pytest.fixture(scope="module")
def fmu_path(tmp_path_factory):
    return build_fmu(controller.unit_spec(), tmp_path_factory.mktemp("controller"))


@pytest.fixture(scope="module")
def unzipped(fmu_path):
    """The built controller.fmu, extracted once: (model description, folder)."""
    folder = tempfile.mkdtemp(prefix="controller_fmu_")
    extract(str(fmu_path), folder)
    yield read_model_description(str(fmu_path)), folder
    shutil.rmtree(folder, ignore_errors=True)


def _reference(parameters: dict, q_start, t0: float = 0.0) -> ControllerSlave:
    return initialized_slave(
        ControllerSlave, "ctl", default_robot_file().parent, parameters, {"q_meas": q_start}, t0=t0
    )


def _native(unzipped, parameters: dict, q_start, t0: float = 0.0) -> Driven:
    return Driven(
        None, "ctl", parameters=parameters, inputs={"q_meas": q_start}, t0=t0, unzipped=unzipped
    )


def _start(parameters: dict) -> np.ndarray:
    """Where the plant starts: on the reference at t = 0 (the circle: its IK from theta0)."""
    theta0 = _reference({}, np.zeros(6)).view("theta0").copy()
    return _reference(parameters, theta0).view("q_ref").copy()


def _plant(k: int, q_ref, qd_ref):
    """A plant that lags the reference and wobbles: errors of ~1e-3 rad, speeds that cross
    zero (where the friction models bend hardest)."""
    phase = 0.37 * k + np.arange(6)
    return q_ref + 2e-3 * np.sin(phase), 0.9 * qd_ref + 0.02 * np.cos(1.3 * phase)


def _schedule(steps: int, h: float = TS, t0: float = 0.0) -> list[tuple[float, float]]:
    return [(t0 + k * h, h) for k in range(steps)]


def _run_both(
    unzipped,
    parameters: dict,
    schedule=None,
    retune_at: int | None = None,
    t0: float = 0.0,
    start=None,
) -> tuple[dict, dict]:
    """The native FMU and the reference on the same inputs (the plant of the reference's
    outputs, from ``start``, by default on the reference) over the steps (t, h) of
    ``schedule``; per output the histories (steps, 6)."""
    params = {"T_motion": T_MOTION, "sample_time": TS, **parameters}
    schedule = schedule or _schedule(STEPS, t0=t0)
    start = _start(params) if start is None else start
    python, native = _reference(params, start, t0), _native(unzipped, params, start, t0)
    histories = {"native": {b: [] for b in OUTPUTS}, "python": {b: [] for b in OUTPUTS}}
    for k, (t, h) in enumerate(schedule):
        if k == retune_at:  # tunable gains take effect at the next sample
            for name, factor in (("kp", 1.5), ("kd", 0.5)):
                gains = python.view(name) * factor
                python.view(name)[:] = gains
                native.set(name, gains)
        q_meas, qd_meas = _plant(k, python.view("q_ref"), python.view("qd_ref"))
        python.view("q_meas")[:], python.view("qd_meas")[:] = q_meas, qd_meas
        native.set("q_meas", q_meas)
        native.set("qd_meas", qd_meas)
        python.do_step(t, h)
        native.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        for base in OUTPUTS:
            histories["python"][base].append(python.view(base).copy())
            histories["native"][base].append(native.get(base))
    native.close()
    return (
        {b: np.array(v) for b, v in histories["native"].items()},
        {b: np.array(v) for b, v in histories["python"].items()},
    )


def _gap(native: np.ndarray, python: np.ndarray) -> float:
    """The largest difference relative to the output's largest magnitude (at least 1)."""
    return float(np.abs(native - python).max()) / max(1.0, float(np.abs(python).max()))


def _assert_same(native: dict, python: dict, exact=()):
    for base in OUTPUTS:
        if base in exact:
            assert np.array_equal(native[base], python[base]), f"{base}: not bit for bit"
        gap = _gap(native[base], python[base])
        tolerance = TORQUE_RELATIVE if base in TORQUES else RELATIVE
        assert gap <= tolerance, f"{base}: native vs Python {gap:.3g} of its scale"


MODES = ("computed_torque", "id_feedforward", "pd_gravity", "open_loop_torque")
FEEDFORWARD = ("none", "measured", "reference")
PD_GAINS = {"kp": 800.0, "kd": 40.0}  # N*m/rad, N*m*s/rad for pd_gravity


def _varied(index: int) -> dict:
    """The other options, cycled so every value meets several modes."""
    return {
        "encoder_bits": (0, 20)[index % 2],
        "velocity_source": ("encoder_difference", "measured")[index // 2 % 2],
        "model_friction": ("coulomb_viscous", "stribeck", "none")[index % 3],
        "model_armature": (True, False)[index // 3 % 2],
        "model_payload_mass": (0.0, 3.0)[index // 4 % 2],
    }


@pytest.mark.parametrize(
    "index, mode, feedforward",
    [(i, m, f) for i, (m, f) in enumerate(itertools.product(MODES, FEEDFORWARD))],
)
def test_every_law_equals_the_reference(unzipped, index, mode, feedforward):
    parameters = {"mode": mode, "friction_feedforward": feedforward, **_varied(index)}
    if mode == "pd_gravity":
        parameters.update(PD_GAINS)
    exact = REFERENCE_OUTPUTS + (("tau_ref", "tau_m_ref") if mode == "open_loop_torque" else ())
    _assert_same(*_run_both(unzipped, parameters, retune_at=STEPS // 3), exact=exact)


@pytest.mark.parametrize("model_friction", ["none", "coulomb_viscous", "stribeck"])
@pytest.mark.parametrize("bits", [0, 20])
def test_computed_torque_friction_and_encoder(unzipped, model_friction, bits):
    """Eq. 34 with every friction model at the measured speed, ideal and 20-bit encoders
    (the differenced speed of a quantised angle is the roughest input the friction sees)."""
    _assert_same(
        *_run_both(
            unzipped,
            {
                "mode": "computed_torque",
                "encoder_bits": bits,
                "model_friction": model_friction,
                "friction_feedforward": "measured",
            },
        ),
        exact=REFERENCE_OUTPUTS,
    )


DETUNED = {  # the controller's model of the arm, not the packaged robot's
    "model_link3_mass": 21.5,
    "model_link5_com": [0.002, -0.01, 0.03],
    "model_link2_inertia": [0.9, 1.3, 0.8, 0.01, -0.02, 0.03],
    "model_payload_mass": 4.0,
    "model_payload_com": [0.01, 0.0, 0.08],
    "model_payload_inertia": [0.02, 0.02, 0.01, 0, 0, 0],
    "model_J_m": 3e-4,
    "model_gravity": [0.2, -0.1, -9.78],
    "model_dh_d[4]": 0.55,
    "model_T_C": [9.0, 11.0, 5.0, 1.0, 1.4, 0.4],
    "model_f_v": 0.3,
}


@pytest.mark.parametrize("armature", [True, False])
@pytest.mark.parametrize("mode", ["computed_torque", "id_feedforward", "pd_gravity"])
def test_detuned_model(unzipped, armature, mode):
    """The model built in C++ from the model_ robot parameters (robot_model.hpp) is the one
    cosim.robot.pinocchio_model builds from robot_from_values: masses, centres, tensors, the
    payload merged into link 6, the rotors' armature, gravity and the DH table."""
    parameters = {
        "mode": mode,
        "model_armature": armature,
        "friction_feedforward": "reference",
        **DETUNED,
        **(PD_GAINS if mode == "pd_gravity" else {}),
    }
    _assert_same(*_run_both(unzipped, parameters), exact=REFERENCE_OUTPUTS)


def _excitation() -> dict:
    """twin_excitation's Fourier series (the shipped coefficients, theta0 = 0)."""
    from ruamel.yaml import YAML

    scenario = YAML(typ="safe").load((SCENARIO_DIR / "twin_excitation.yaml").read_text())
    p = scenario["units"]["controller"]["parameters"]
    return {k: p[k] for k in ("fourier_frequency", "fourier_a", "fourier_b", "theta0")}


@pytest.mark.parametrize(
    "trajectory, extra",
    [
        ("hold", {}),
        ("circle", {"ik_branch": "nearest"}),
        ("circle", {"ik_branch": "front,up,noflip"}),
        ("circle", {"ik_branch": "front,up,flip"}),
        ("fourier", _excitation()),
    ],
    ids=["hold", "circle-nearest", "circle-front,up,noflip", "circle-front,up,flip", "fourier"],
)
def test_references(unzipped, trajectory, extra):
    """theta0 held, the circle through the closed-form IK (nearest the last sample, or on a
    fixed branch, the arm starting on the nearest one: the flip branch is 6.2 rad away on the
    wrist), and the Fourier series (at 20 ms samples: 6 s of its 10 s period); each moves the
    arm by 0.1 rad or more."""
    parameters = {"mode": "computed_torque", "trajectory": trajectory, "encoder_bits": 20, **extra}
    schedule = start = None
    if trajectory == "circle":
        parameters["T_motion"] = 0.5
        start = _start({**parameters, "ik_branch": "nearest"})
    if trajectory == "fourier":
        parameters["sample_time"] = 0.02
        schedule = _schedule(STEPS, 0.02)
    native, python = _run_both(unzipped, parameters, schedule=schedule, start=start)
    _assert_same(native, python, exact=REFERENCE_OUTPUTS if trajectory == "hold" else ())
    if extra.get("ik_branch") == "front,up,flip":  # the wrist turned over to the branch
        assert np.abs(python["q_ref"][0] - start).max() > 3.0
    moved = np.ptp(python["q_ref"], axis=0).max()  # rad
    assert moved == 0.0 if trajectory == "hold" else moved > 0.1


def test_the_sample_timing_follows_the_reference(unzipped):
    """Steps of 5 ms (five samples each), 0.4 ms (a sample every 2-3 steps), 0.63 ms (samples
    0.04 ms before a step's end: in that step), 1 ms steps from between two samples, a 7 ms
    step, from a start time that is no multiple of Ts: the same samples at the same instants
    t0 + k Ts, bit for bit in the references."""
    t0 = 0.0131
    times = [(5e-3, 8), (4e-4, 20), (6.3e-4, 40), (1e-3, 5), (7e-3, 1), (1e-3, 3)]
    schedule, t = [], t0
    for h, n in times:
        for _ in range(n):
            schedule.append((t, h))
            t += h
    native, python = _run_both(unzipped, {"encoder_bits": 20}, schedule=schedule, t0=t0)
    _assert_same(native, python, exact=REFERENCE_OUTPUTS)
    changed = np.count_nonzero(np.any(np.diff(native["tau_ref"], axis=0) != 0, axis=1))
    assert 15 < changed < len(schedule) - 5  # steps with samples, and 0.4 ms ones without


def test_fmu_state_holds_the_controllers_state(unzipped):
    """fmi2GetFMUstate after 40 samples of the circle, 30 more, then fmi2SetFMUstate and the
    same 30 again: the same outputs bit for bit (the last encoder sample, the next sample
    instant and the IK's last solution are in the state, the model is made again)."""
    parameters = {"trajectory": "circle", "T_motion": 0.5, "encoder_bits": 20}
    unit = _native(unzipped, parameters, _start(parameters))
    inputs = [_plant(k, np.full(6, 0.1 * k), np.zeros(6)) for k in range(70)]

    def run(ks):
        out = []
        for k in ks:
            unit.set("q_meas", inputs[k][0])
            unit.set("qd_meas", inputs[k][1])
            unit.step(TS)
            out.append(np.concatenate([unit.get(b) for b in OUTPUTS]))
        return np.array(out)

    run(range(40))
    state = unit.fmu.getFMUstate()
    t_saved = unit.t
    first = run(range(40, 70))
    unit.fmu.setFMUstate(state)
    unit.t = t_saved
    again = run(range(40, 70))
    unit.fmu.freeFMUstate(state)
    assert np.array_equal(first, again)
    unit.close()


def test_circle_out_of_reach_at_the_start_is_an_error_at_initialization(unzipped):
    """A circle whose first pose the arm cannot reach: fmi2ExitInitializationMode is fmi2Error
    with the reference's reason, word for word."""
    parameters = {"trajectory": "circle", "circle_radius": 0.5}
    start = _reference({}, np.zeros(6)).view("theta0").copy()
    with pytest.raises(FmuError) as python:
        _reference(parameters, start)
    unit = Driven(None, "ctl", parameters=parameters, init=False, unzipped=unzipped)
    unit.set("q_meas", start)
    unit.fmu.enterInitializationMode()
    with pytest.raises(FMICallException) as info:
        unit.fmu.exitInitializationMode()
    assert info.value.status == 3  # fmi2Error
    assert str(python.value) in unit.messages, (str(python.value), unit.messages)
    assert "circle at t = 0 s unreachable: wrist centre 0.9552 m from the shoulder" in str(
        python.value
    )
    unit.fmu.freeInstance()


@pytest.mark.parametrize(
    "circle, branch, t_first, words",
    [
        (
            {"circle_center": [0.2, 0.0, 0.5], "circle_radius": 0.5},
            "nearest",
            0.98,
            "unreachable: all 8 solutions violate the joint limits (front/up/noflip: joint 1;",
        ),
        (
            {"circle_center": [0.3, 0.0, 0.5], "circle_radius": 0.4},
            "front,up,noflip",
            0.87,
            "unreachable: no solution with shoulder=front, elbow=up, wrist=noflip within the joint "
            "limits",
        ),
    ],
    ids=["limits", "branch"],
)
def test_circle_leaving_the_reach_fails_the_step_naming_the_time(
    unzipped, circle, branch, t_first, words
):
    """A circle that leaves the joint limits (every branch, or the fixed one) part way: the
    step that meets it is fmi2Error naming the sample's time and the reason as the reference
    words it; the outputs stay those of the last step (the samples before it in that step
    undone)."""
    parameters = {"trajectory": "circle", "T_motion": 2.0, "ik_branch": branch, **circle}
    start = _start(parameters)
    python, native = _reference(parameters, start), _native(unzipped, parameters, start)
    h = 10 * TS
    for k in range(200):
        try:
            python.do_step(k * h, h)
        except FmuError as exc:
            message = str(exc)
            break
        native.step(h)
        kept = native.get("tau_ref")
    else:
        pytest.fail("the circle stayed reachable")
    t_failed = float(message.split("circle at t = ")[1].split(" s")[0])
    assert t_first <= t_failed < k * h + h and words in message, message
    with pytest.raises(FMICallException) as info:
        native.step(h)
    assert info.value.status == 3
    assert message in native.messages, (message, native.messages)
    assert np.array_equal(native.get("tau_ref"), kept)
    native.fmu.freeInstance()


def test_a_step_over_too_many_samples_is_discarded(unzipped):
    """Every loop is bounded: a 2 s step at 1 us samples (2e6 samples, above the 1e6 a doStep
    takes) is fmi2Discard with a message saying so, and nothing changed; 0.5 s steps pass."""
    unit = _native(unzipped, {"sample_time": 1e-6}, np.zeros(6))
    before = unit.get("tau_ref")
    with pytest.raises(FMICallException) as info:
        unit.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=2.0)
    assert info.value.status == 2  # fmi2Discard
    assert any(
        "spans 2e+06 samples of 1e-06 s; at most 1000000 per doStep" in m for m in unit.messages
    ), unit.messages
    assert np.array_equal(unit.get("tau_ref"), before)
    unit.fmu.freeInstance()
    unit = _native(unzipped, {"sample_time": 1e-6}, np.zeros(6))
    unit.step(0.5)
    assert unit.get("q_ref") == pytest.approx(
        _reference({}, np.zeros(6)).view("theta0")
        + _reference({}, np.zeros(6)).view("thetar")
        * (0.5 / 2.0 - math.sin(math.pi * 0.5) / (2 * math.pi)),
        abs=1e-5,
    )
    unit.close()


@pytest.mark.parametrize(
    "name, value, needle",
    [
        ("kp[2]", -1.0, "kp[2] = -1: expected >= 0 (its min)"),
        ("kd", 2e5, "kd[1] = 200000: expected <= 100000 (its max)"),
        ("q_meas[6]", 2e6, "q_meas[6] = 2000000: expected <= 1000000 (its max)"),
        ("sample_time", 0.0, "sample_time = 0: expected >= 9.9999999999999995e-07 (its min)"),
        ("mode", 5, "mode = 5: expected 1..4"),
        ("ik_branch", 0, "ik_branch = 0: expected 1..9"),
    ],
)
def test_values_outside_the_table_ranges_are_refused(unzipped, name, value, needle):
    unit = Driven(None, "ctl", init=False, unzipped=unzipped)
    with pytest.raises(FMICallException) as info:
        unit.set(name, value)
    assert info.value.status == 3 and any(needle in m for m in unit.messages), unit.messages
    unit.fmu.freeInstance()


@pytest.mark.parametrize(
    "parameters, needle",
    [
        ({"model_link3_mass": 0.0}, "ctl: model_link3: mass must be > 0 kg"),
        ({"model_w_brk[2]": 0.0}, "ctl: model_w_brk[2] = 0: expected > 0 rad/s"),
        (
            {"trajectory": "fourier", "fourier_b[7]": 0.2},
            "ctl: fourier_b of joint 2 does not start at rest (sum l * b_l = 0.4, expected 0)",
        ),
        (
            {"trajectory": "circle", "model_dh_alpha[2]": 0.0},
            "ctl: closed-form IK expects the PUMA-type twists model_dh_alpha",
        ),
    ],
)
def test_bad_parameters_fail_the_initialization_naming_them(unzipped, parameters, needle):
    unit = Driven(None, "ctl", parameters=parameters, init=False, unzipped=unzipped)
    unit.fmu.enterInitializationMode()
    with pytest.raises(FMICallException) as info:
        unit.fmu.exitInitializationMode()
    assert info.value.status == 3 and any(needle in m for m in unit.messages), unit.messages
    unit.fmu.freeInstance()


def test_a_point_mass_payload_is_a_payload(unzipped):
    """A payload of mass without a tensor (a point mass, as the robot file allows and as the
    scenarios give model_payload_mass alone) is accepted and merged into link 6."""
    native, python = _run_both(unzipped, {"model_payload_mass": 5.0}, schedule=_schedule(20))
    _assert_same(native, python, exact=REFERENCE_OUTPUTS)
    plain, _ = _run_both(unzipped, {}, schedule=_schedule(20))
    assert np.abs(native["tau_ref"] - plain["tau_ref"]).max() > 1.0  # N*m: it weighs


def test_a_scenario_robot_file_is_the_controllers_model(fmu_path, unzipped, tmp_path):
    """A scenario's robot_file for the controller (master.parameter_sources) sets its
    model_ robot parameters to the file's arm, limits included: the FMU with them computes
    Eq. 34 on that file's robot (cosim.robot.load_robot and cosim.control, not through the
    parameters), with a 2.5 kg payload and a heavier link 3 the packaged robot has not."""
    from cosim.control import ControllerModel, Gains, computed_torque
    from cosim.trajectory import eq23_profile
    from master.scenario import load_scenario
    from master.system import build_system

    text = default_robot_file().read_text()
    edited = (
        text.replace("  - mass: 12.0\n", "  - mass: 14.25\n", 1)
        .replace("  mass: 0.0\n  com: [0.0, 0.0, 0.0]", "  mass: 2.5\n  com: [0.0, 0.01, 0.05]", 1)
        .replace("upper: [ 170,   45,", "upper: [ 165,   45,", 1)
    )
    assert edited.count("14.25") == 1 and "mass: 2.5" in edited and "[ 165," in edited
    robot_file = tmp_path / "robot.yaml"
    robot_file.write_text(edited)
    scenario_file = tmp_path / "controller.yaml"
    scenario_file.write_text(
        f"name: robot_file\nstop_time: 0.01\nunits:\n  controller:\n    fmu: {fmu_path}\n"
        f"    step: 1.0e-3\n    parameters: {{robot_file: {robot_file}, encoder_bits: 0,\n"
        f"                 velocity_source: measured, model_friction: none}}\n"
    )
    import cosim.app  # noqa: F401  (registers the robot_file source)
    from fmu_sources.robot_parameters import ROBOT_FILE
    from master.parameter_sources import PARAMETER_SOURCES

    assert ROBOT_FILE in PARAMETER_SOURCES  # the name the application registers
    system, problems = build_system(load_scenario(scenario_file), [fmu_path.parent])
    assert not problems, problems
    given = system.parameters["controller"]
    robot = load_robot(robot_file)
    assert given["model_link3_mass"] == 14.25 and given["model_payload_mass"] == 2.5
    assert given["model_q_upper[1]"] == robot.q_upper[0] != load_robot().q_upper[0]
    model = ControllerModel(robot, armature=True, friction_model="none")
    paper = load_robot().paper  # the FMU's start values: the paper's gains and motion
    gains = Gains(np.full(6, 100.0), np.full(6, 20.0))  # Eq. 36
    theta0 = np.deg2rad(paper["ctc_motion"]["theta0_deg"])
    thetar = np.deg2rad(paper["ctc_motion"]["thetar_deg"])
    unit = _native(unzipped, given, theta0)
    worst = 0.0
    for k in range(40):  # the step from t = k Ts samples the inputs set at t (t = 0: at start)
        t = unit.t
        q, qd = (theta0, np.zeros(6)) if k == 0 else _plant(k, theta0 + 0.01 * k, np.full(6, 0.3))
        unit.set("q_meas", q)
        unit.set("qd_meas", qd)
        unit.step(TS)
        q_d, qd_d, qdd_d = eq23_profile(t, theta0, thetar, paper["ctc_motion"]["T"])
        tau = computed_torque(model, gains, q, qd, q_d, qd_d, qdd_d)
        worst = max(worst, _gap(unit.get("tau_ref"), tau))
    unit.close()
    assert worst <= TORQUE_RELATIVE
