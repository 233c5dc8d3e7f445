"""The native mechanics FMU (fmu_sources/mechanics/*.cpp on the C front end, Pinocchio's headers
compiled in) against its Python reference (fmu_sources/mechanics/reference.py: MechanicsSlave
on cosim.mechanics, numpy and Pinocchio's Python bindings), driven alike on the same inputs:
two implementations of the same step, held together in the state and in every output over
single steps and 2000-step trajectories; and what only the native unit does: its FMU state,
its input bounds, a step that cannot meet its tolerance."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

from cosim.mechanics import FrictionLaw, Interface
from cosim.robot import load_robot, pinocchio_model
from fmu_helpers import Driven, initialized_slave
from fmu_sources.build import build_fmu
from fmu_sources.mechanics import SOLVERS, unit_spec
from fmu_sources.mechanics.reference import MechanicsSlave
from fmu_sources.slave import FmuError

Q0 = np.array([0.1, -0.5, 0.4, 0.2, -0.6, 0.3])
QD0 = np.array([0.3, -0.2, 0.5, 0.4, 0.1, -0.7])
STATE = ("q", "qd")
NOT_COMPARED = STATE + ("qdd",)  # qdd: see _qdd_error
# Measured worst relative differences (this machine, gcc 12, Pinocchio 4.1.0): one step 1.9e-14
# in the state, 1.1e-16 in the outputs, 1.5e-14 in qdd; over 2000 steps 1.8e-13 in the state
# ("no armature", whose M(q) is ill-conditioned), 7.3e-15 in the outputs, 1.3e-14 in qdd. The
# bounds: 10x the worst of each kind.
ONE_STEP = 2e-13
TRAJECTORY = 2e-12


@pytest.fixture(scope="module")
def unzipped(tmp_path_factory):
    """The mechanics FMU built and extracted once, for many instances."""
    path = build_fmu(unit_spec(), tmp_path_factory.mktemp("fmu"))
    folder = tmp_path_factory.mktemp("mechanics")
    extract(str(path), str(folder))
    return read_model_description(str(path)), str(folder)


def _pair(unzipped, folder, parameters, inputs):
    native = Driven(None, "mech", parameters=parameters, inputs=inputs, unzipped=unzipped)
    values = {k: SOLVERS.index(v) + 1 if k == "solver" else v for k, v in parameters.items()}
    return native, initialized_slave(MechanicsSlave, "mech", folder, values, inputs)


def _outputs(slave: MechanicsSlave) -> list[str]:
    return [v.name for v in slave.table.variables if v.causality == "output"]


def _state_and_outputs(native: Driven, slave: MechanicsSlave):
    """(q, qd) and the outputs but qdd (flange pose, link poses, energies, work) of both."""
    names = _outputs(slave)
    state = [n for n in names if n.split("[")[0] in STATE]
    outputs = [n for n in names if n.split("[")[0] not in NOT_COMPARED]
    values = dict(zip(names, native.fmu.getReal([native.vr[n] for n in names])))
    ours = [np.array([values[n] for n in group]) for group in (state, outputs)]
    theirs = [slave.reals[[slave._refs[n] for n in group]] for group in (state, outputs)]
    return ours, theirs


def _qdd_error(native: Driven, plain: MechanicsSlave, q_s, qd_s) -> float:
    """The native qdd output against the numpy acceleration at the native state (with the
    interface linearised about the native step's start q_s, qd_s). Not against the numpy
    path's qdd: with the stiff slopes (1000 N*m*s/rad on a wrist of 1e-4 kg*m^2 without
    armature) d qdd / d qd ~ 1e7 s^-1, which turns the 1e-16 rounding differences of the two
    stage solvers in qd into 1e-10 in qdd; that is conditioning, not disagreement."""
    law = FrictionLaw(
        *(native.get(f"friction_{name}") for name in ("T_brk", "w_brk", "T_C", "f_v"))
    )
    u = Interface(
        native.get("tau_j"),
        native.get("dtau_dq"),
        native.get("dtau_dqd"),
        native.get("f_ext"),
        q_s,
        qd_s,
        law,
    )
    reference = plain.mech.acceleration(native.get("q"), native.get("qd"), u)
    return _relative_difference(reference, native.get("qdd"))


def _relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| over the scale of a (outputs mix m, rad, J and rad/s^2)."""
    return float(np.abs(a - b).max() / max(1.0, np.abs(a).max()))


def _held_torque_inputs(q, f_ext=None, slopes=(0.0, 0.0), law=None):
    """Gravity at q plus an offset on the main axes, held: the arm swings under gravity
    (the wrist, which gravity hardly loads, is carried along by the coupling); optional
    stiffness/damping slopes, wrench and friction law (T_brk, w_brk, T_C, f_v per joint)."""
    model = pinocchio_model(load_robot())
    g = pin.computeGeneralizedGravity(model, model.createData(), q)
    inputs = {
        "tau_j": g + np.array([20.0, 10.0, 5.0, 0.0, 0.0, 0.0]),
        "dtau_dq": np.full(6, slopes[0]),
        "dtau_dqd": np.full(6, slopes[1]),
        "f_ext": np.zeros(6) if f_ext is None else f_ext,
    }
    for name, value in zip(("T_brk", "w_brk", "T_C", "f_v"), law or ()):
        inputs[f"friction_{name}"] = np.full(6, value)
    return inputs


def test_one_step_agrees_over_random_states_and_inputs(unzipped, tmp_path):
    """200 single steps from random states, torques, slopes (to the stiff 1000 N*m*s/rad of
    the paper's stiction), wrenches, with and without armature, each solver: the state and
    the outputs to rounding."""
    rng = np.random.default_rng(0)
    worst_state = worst_outputs = worst_qdd = 0.0
    for k in range(200):
        inputs = {
            "tau_j": rng.normal(size=6) * 5,
            "dtau_dq": -rng.uniform(0, 100, 6),
            "dtau_dqd": -rng.uniform(0, 1000, 6),
            "f_ext": rng.normal(size=6) * 10 if k % 2 else np.zeros(6),
        }
        parameters = {
            "q0": rng.uniform(-1, 1, 6),
            "qd0": rng.uniform(-2, 2, 6),
            "armature": bool(k % 2),
            "solver": SOLVERS[k % 3],
        }
        native, plain = _pair(unzipped, tmp_path, parameters, inputs)
        worst_qdd = max(worst_qdd, _relative_difference(plain.view("qdd"), native.get("qdd")))
        native.step(1e-3)
        plain.do_step(0.0, 1e-3)
        (sa, oa), (sb, ob) = _state_and_outputs(native, plain)
        worst_state = max(worst_state, _relative_difference(sb, sa))
        worst_outputs = max(worst_outputs, _relative_difference(ob, oa))
        worst_qdd = max(worst_qdd, _qdd_error(native, plain, parameters["q0"], parameters["qd0"]))
        native.close()
    print(f"one step: state {worst_state:.1e}, outputs {worst_outputs:.1e}, qdd {worst_qdd:.1e}")
    assert worst_state < ONE_STEP
    assert worst_outputs < ONE_STEP
    assert worst_qdd < ONE_STEP


def test_one_step_with_a_coulomb_viscous_law_agrees(unzipped, tmp_path):
    """The friction law without a Stribeck peak (T_brk = T_C: the rigid drivetrain's
    coulomb_viscous) in 50 error-controlled steps from random states, the speeds within a few
    w_brk of zero (the tanh's bend): the native law takes the Coulomb + viscous curve (no peak
    term, no exp), the numpy path the Stribeck curve with a zero peak; the state and the
    outputs agree to rounding."""
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(50):
        law = (rng.uniform(0.5, 5.0), rng.uniform(0.01, 0.2), 0.0, rng.uniform(0.0, 0.1))
        law = (law[0], law[1], law[0], law[3])  # T_C = T_brk
        inputs = _held_torque_inputs(Q0, law=law)
        parameters = {"q0": rng.uniform(-1, 1, 6), "qd0": rng.uniform(-3, 3, 6) * law[1]}
        native, plain = _pair(unzipped, tmp_path, parameters, inputs)
        native.step(1e-3)
        plain.do_step(0.0, 1e-3)
        (sa, oa), (sb, ob) = _state_and_outputs(native, plain)
        worst = max(worst, _relative_difference(sb, sa), _relative_difference(ob, oa))
        native.close()
    print(f"Coulomb + viscous law, one step: {worst:.1e}")
    assert worst < ONE_STEP


PAYLOAD = {
    "payload_mass": 4.0,
    "payload_com": [0.0, 0.0, 0.05],
    "payload_inertia": [0.03, 0.03, 0.02, 0.001, 0.0, -0.002],
}
CASES = {
    "held torques": ({}, {}),
    "no armature": ({"armature": False}, {}),
    "point payload": ({"payload_mass": 4.0, "payload_com": [0.0, 0.0, 0.05]}, {}),
    "payload": (PAYLOAD, {}),
    "wrench": ({}, {"f_ext": np.array([20.0, -10.0, -30.0, 1.0, -0.5, 0.8])}),
    "substeps and slopes": ({"substeps": 3}, {"slopes": (-20.0, -50.0)}),
    "ros2": ({"solver": "ros2"}, {"slopes": (-5.0, -10.0)}),
    "linear implicit euler": ({"solver": "linear_implicit_euler", "substeps": 2}, {}),
    # the friction law inside the step: RODAS3 sub-steps under error control, the wrist stuck
    # (with a payload too the paths part at step 1023 from 5e-15 to 5e-12 and grow apart,
    # chaotically, to 3e-6: a sub-step whose error estimate is within rounding of the
    # tolerance is accepted on one path and rejected on the other - the two stage solvers,
    # LAPACK's 12 x 12 and the 6 x 6 Schur complement, round differently)
    "friction law": ({}, {"law": (3.0, 0.1, 2.0, 0.05)}),
    "friction law and wrench": (
        {},
        {"law": (3.0, 0.1, 2.0, 0.05), "f_ext": np.array([2.0, -1.0, -3.0, 0.1, -0.05, 0.08])},
    ),
}


@pytest.mark.parametrize("case", CASES)
def test_2000_step_trajectory_agrees(unzipped, tmp_path, case):
    """2 s at 1 ms with the torques held (no controller): the arm swings under gravity; the
    two paths stay together in the state and in every output at every step."""
    parameters, options = CASES[case]
    inputs = _held_torque_inputs(Q0, **options)
    native, plain = _pair(unzipped, tmp_path, {"q0": Q0, "qd0": QD0, **parameters}, inputs)
    worst_state = worst_outputs = worst_qdd = 0.0
    for k in range(2000):
        q_s, qd_s = native.get("q"), native.get("qd")
        native.step(1e-3)
        plain.do_step(k * 1e-3, 1e-3)
        (sa, oa), (sb, ob) = _state_and_outputs(native, plain)
        worst_state = max(worst_state, _relative_difference(sb, sa))
        worst_outputs = max(worst_outputs, _relative_difference(ob, oa))
        if k % 50 == 0:
            worst_qdd = max(worst_qdd, _qdd_error(native, plain, q_s, qd_s))
    moved = np.abs(plain.view("q") - Q0).max()
    print(
        f"{case}: state {worst_state:.1e}, outputs {worst_outputs:.1e}, qdd {worst_qdd:.1e}, "
        f"moved {moved:.2f} rad, {plain.mech.substep_count} sub-steps, "
        f"{plain.mech.derivative_count} with the ABA derivatives"
    )
    native.close()
    assert moved > 0.3  # it moved
    if "law" in options:  # under error control, the arm's Jacobian kept over sub-steps
        assert plain.mech.substep_count > 2000
        assert plain.mech.derivative_count < plain.mech.substep_count / 2
    assert worst_state < TRAJECTORY
    assert worst_outputs < TRAJECTORY
    assert worst_qdd < TRAJECTORY


SAVE_AT = 1287  # a step after which the error control proposes a sub-step of 0.38 ms (< h)


def test_fmu_state_round_trip_repeats_the_steps_bit_for_bit(unzipped):
    """fmi2GetFMUstate, 30 steps, fmi2SetFMUstate, the same 30 steps: the same bits in every
    output, under error control (saved where its sub-step proposal, state, is below the
    step: 0.38 ms, and 13 sub-steps follow) and with the lazy outputs of the step before the
    saved state read only after the restore."""
    inputs = _held_torque_inputs(Q0, law=(3.0, 0.1, 2.0, 0.05))
    native = Driven(
        None, "mech", parameters={"q0": Q0, "qd0": QD0}, inputs=inputs, unzipped=unzipped
    )
    names = [n for n in native.vars if native.vars[n].causality == "output"]
    for _ in range(SAVE_AT):
        native.step(1e-3)
    state = native.fmu.getFMUstate()  # the lazy outputs of the last step not yet computed
    runs = []
    for _ in range(2):
        history = []
        for k in range(30):
            native.set("tau_j[1]", inputs["tau_j"][0] + np.sin(k))
            native.step(1e-3)
            history.append(native.fmu.getReal([native.vr[n] for n in names]))
        runs.append(np.array(history))
        native.fmu.setFMUstate(state)
        native.t = SAVE_AT * 1e-3
        restored = native.fmu.getReal([native.vr[n] for n in names])
    assert np.array_equal(runs[0], runs[1])
    assert np.ptp(runs[0][:, names.index("q[1]")]) > 1e-3  # it moved
    native.fmu.freeFMUstate(state)
    # the restored state's lazy outputs are those of the saved step (its interface, not the
    # inputs set since): the same as a run that reads them right after that step
    fresh = Driven(
        None, "mech2", parameters={"q0": Q0, "qd0": QD0}, inputs=inputs, unzipped=unzipped
    )
    for _ in range(SAVE_AT):
        fresh.step(1e-3)
    assert np.array_equal(restored, fresh.fmu.getReal([fresh.vr[n] for n in names]))
    fresh.close()
    native.close()


@pytest.mark.parametrize(
    "name, value, bound",
    [
        ("f_ext[1]", 1e12, "expected <= 100000 (its max)"),
        ("f_ext[5]", -2e4, "expected >= -10000 (its min)"),
        ("tau_j[3]", 1e6, "expected <= 100000 (its max)"),
        ("friction_w_brk[2]", -0.1, "expected >= 0 (its min)"),
    ],
)
def test_an_input_beyond_its_physical_range_is_refused(unzipped, name, value, bound):
    """A value outside the table's min/max is fmi2Error naming the variable and the bound,
    and is not stored: the unit steps on as before (issue 29: f_ext[1] = 1e12 was taken and
    the next step never returned)."""
    native = Driven(None, "mech", parameters={"q0": Q0}, unzipped=unzipped)
    with pytest.raises(FMICallException) as info:
        native.set(name, value)
    assert info.value.status == 3
    assert any(f"{name} = {value:.17g}: {bound}" in m for m in native.messages), native.messages
    native.step(1e-3)
    assert native.get(name) == 0.0
    native.close()


def _discarded_in_time(native: Driven, deadline: float, starts: str, holds: str) -> None:
    """The next step is fmi2Discard, within ``deadline`` seconds, leaving the outputs as they
    were and the instance in stepFailed, with a message that starts with ``starts`` and holds
    ``holds``; the instance closed after."""
    names = [n for n in native.vars if native.vars[n].causality == "output"]
    before = native.fmu.getReal([native.vr[n] for n in names])
    start = time.perf_counter()
    with pytest.raises(FMICallException) as info:
        native.step(1e-3)
    elapsed = time.perf_counter() - start
    assert info.value.status == 2  # fmi2Discard
    message = native.messages[-1]
    print(f"{elapsed * 1e3:.0f} ms: {message}")
    assert elapsed < deadline
    assert native.fmu.getReal([native.vr[n] for n in names]) == before
    with pytest.raises(FMICallException):
        native.fmu.doStep(native.t, 1e-3)  # step failed: only gets, terminate, reset
    assert message.startswith(starts), message
    assert holds in message, message
    native.close()


def test_a_step_that_cannot_meet_its_tolerance_is_discarded_in_time(unzipped, tmp_path):
    """A tolerance of 1e-300 per second of step with a stiff friction law: every sub-step is
    rejected until the error control asks for one below its floor; the step returns
    fmi2Discard at once with a message naming the time, the joint and the reason, and leaves
    the outputs as they were; the reference raises on the same step."""
    inputs = _held_torque_inputs(Q0, law=(30.0, 0.001, 20.0, 0.05))
    native, plain = _pair(unzipped, tmp_path, {"q0": Q0, "qd0": QD0, "tolerance": 1e-300}, inputs)
    _discarded_in_time(
        native,
        0.5,
        "fmi2DoStep: the step from t = 0 s (h = 0.001 s) failed: the error control asked for a "
        "sub-step of ",
        "below 1e-12 of the step, at 0 s into it (last rejected sub-step: joint ",
    )
    with pytest.raises(FmuError, match="below 1e-12 of the step, at 0 s into it"):
        plain.do_step(0.0, 1e-3)


def test_the_count_of_sub_steps_is_capped(unzipped):
    """The torques held with a wrench and the friction law: the held damping slope (-10
    N*m*s/rad) is not the law's at the step's start (-T_f'(qd_s), ~-216 near zero speed),
    so the torque over the step anti-damps by ~200 N*m*s/rad once a joint leaves zero
    speed; at t = 0.422 s (the wrist crossing zero) the sub-steps shrink to ~1e-8 s and after
    10000 of them the step returns fmi2Discard saying how far it got (before the cap it ran
    on for minutes)."""
    inputs = {
        "tau_j": np.array([20.0, 10.0, 5.0, 0.0, 0.0, 0.0]),
        "dtau_dq": np.zeros(6),
        "dtau_dqd": np.full(6, -10.0),
        "f_ext": np.array([20.0, -10.0, -30.0, 1.0, -0.5, 0.8]),
    }
    inputs.update(
        {
            f"friction_{name}": np.full(6, value)
            for name, value in zip(("T_brk", "w_brk", "T_C", "f_v"), (3.0, 0.1, 2.0, 0.05))
        }
    )
    native = Driven(
        None, "mech", parameters={"q0": Q0, "qd0": QD0}, inputs=inputs, unzipped=unzipped
    )
    for _ in range(422):
        native.step(1e-3)
    _discarded_in_time(
        native,
        1.0,
        "fmi2DoStep: the step from t = 0.422 s (h = 0.001 s) failed: 10000 sub-steps reached "
        "only 0.000",
        "of the 0.001 s step (last rejected sub-step: joint ",
    )


@pytest.mark.parametrize(
    "parameters, needle",
    [
        ({"link3_mass": 0.0}, "link3: mass must be > 0 kg"),
        ({"link2_inertia[1]": -1.0}, "link2: inertia is not positive definite"),
        (
            {"payload_mass": 2.0, "payload_inertia": [1.0, 0.1, 0.1, 0, 0, 0]},
            "payload: inertia breaks the triangle inequality",
        ),
    ],
)
def test_bad_robot_parameters_are_refused_with_their_name(unzipped, tmp_path, parameters, needle):
    native = Driven(None, "mech", parameters=parameters, init=False, unzipped=unzipped)
    native.fmu.enterInitializationMode()
    with pytest.raises(FMICallException) as info:
        native.fmu.exitInitializationMode()
    assert info.value.status == 3
    assert any(needle in m for m in native.messages), native.messages
    native.fmu.freeInstance()
    with pytest.raises(FmuError, match=needle):
        initialized_slave(MechanicsSlave, "mech", tmp_path, parameters, {})


def test_lazy_outputs_are_those_of_the_step(unzipped, tmp_path):
    """qdd, the poses and the energies are computed when read, from the state and the inputs
    of the step that led there, also when the next step's inputs were set before the read:
    the same bits as a run that reads them at once."""
    inputs = {
        "tau_j": np.array([5.0, -20.0, 8.0, 1.0, -0.5, 0.2]),
        "dtau_dq": np.zeros(6),
        "dtau_dqd": np.full(6, -1000.0),
        "f_ext": np.array([3.0, 0, -5.0, 0, 0.5, 0]),
    }
    runs = {}
    for kind in ("read late", "read at once"):
        native = Driven(
            None,
            kind.replace(" ", "_"),
            parameters={"q0": Q0, "qd0": QD0},
            inputs=inputs,
            unzipped=unzipped,
        )
        names = [n for n in native.vars if native.vars[n].causality == "output"]
        history = []
        for k in range(200):
            native.set("tau_j", inputs["tau_j"] * np.cos(0.05 * k))
            native.set("f_ext", inputs["f_ext"])
            native.step(1e-3)
            if kind == "read late":
                native.set("tau_j", 0.0)  # the next step's inputs, set before the get
                native.set("f_ext", 0.0)
            history.append(native.fmu.getReal([native.vr[n] for n in names]))
        runs[kind] = np.array(history)
        native.close()
    assert np.array_equal(runs["read late"], runs["read at once"])
    assert np.ptp(runs["read late"][:, names.index("qdd[2]")]) > 1.0  # it moved


SWAY = np.array([10.0, 10.0, 5.0, 0.0, 0.0, 0.0])  # N m on the main axes


@pytest.mark.parametrize("case", ["wrench", "friction law and wrench"])
def test_reading_the_outputs_changes_no_bit_of_the_run(unzipped, tmp_path, case):
    """Each step's end is evaluated whether its outputs are read or not, and the next step
    starts from that evaluation (docs/architecture.md, Coupling): a run that reads every
    output after each step, as `cosim run` records them, and one that reads only q and qd,
    as the bare loop, take the same steps to the bit, with equal sub-steps ("wrench") and
    under error control, the torque changing every step; read at the end, every output is
    the same too."""
    parameters, options = CASES[case]
    inputs = _held_torque_inputs(Q0, **options)
    runs = {}
    for kind in ("every output", "q and qd"):
        native = Driven(
            None,
            kind.replace(" ", "_"),
            parameters={"q0": Q0, "qd0": QD0, **parameters},
            inputs=inputs,
            unzipped=unzipped,
        )
        outputs = [n for n in native.vars if native.vars[n].causality == "output"]
        read = outputs if kind == "every output" else native.names("q") + native.names("qd")
        states = []
        for k in range(300):
            native.set("tau_j", inputs["tau_j"] + SWAY * np.sin(0.02 * k))
            native.step(1e-3)
            states.append(native.fmu.getReal([native.vr[n] for n in read])[:12])
        runs[kind] = (np.array(states), native.fmu.getReal([native.vr[n] for n in outputs]))
        native.close()
    (states_a, end_a), (states_b, end_b) = runs["every output"], runs["q and qd"]
    assert np.array_equal(states_a, states_b)
    assert np.array_equal(end_a, end_b)
    assert np.ptp(states_a[:, 0]) > 0.05  # it moved
