"""The C drivetrain FMUs (fmu_sources/drivetrain) through fmpy: against the numpy reference
cosim.drivetrain + cosim.friction (an independent implementation of the same physics), against
the Python slaves of fmu_sources/drivetrain/reference.py packaged as FMUs (same calling
sequence, same answers, the same ranges from the same table), physics without a reference (gear
power balance, the friction slope as a difference quotient, static balance), and the FMI
contract (validation, error paths, call sequence, FMU state, instances side by side).

Gear and friction data are drawn per joint (seeded), with efficiencies below 1 (one joint at 1)
so both power directions of the gear are exercised."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
from fmpy import extract
from fmpy.validation import validate_fmu

from cosim.drivetrain import ElasticGear, RigidGear, RotorState
from cosim.friction import MODELS
from cosim.robot import Friction
from fmu_helpers import Driven, assert_same_records, built_unzipped, expect_step_rules
from fmu_helpers import expect_error as expect_last_error
from fmu_sources import drivetrain

N = 6
OUTPUTS = ("tau_j", "dtau_dq", "dtau_dqd", "theta_m", "omega_m", "tau_friction")
SCALARS = ("p_friction", "e_rotor", "e_spring")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """{name: (fmu path, model description, unzipped directory)} of the C units and the
    Python reference units."""
    out = tmp_path_factory.mktemp("drivetrain_fmus")
    return built_unzipped(drivetrain.unit_specs() + drivetrain.python_unit_specs(), out)


def expect_error(unit: Driven, call, *fragments: str) -> None:
    """``call()`` fails with fmi2Error and the lines it logged hold every fragment."""
    expect_last_error(unit, call, *fragments, any_line=True)


class Unit(Driven):
    """One instance of a drivetrain FMU on its shared unzipped copy: the friction model,
    ``reals`` and ``integers`` set before Initialization Mode, ``inputs`` in it; ``messages``
    holds every logged line (the C units log errors even with logging off)."""

    def __init__(
        self,
        built,
        name,
        instance="unit",
        friction_model=None,
        reals=None,
        integers=None,
        inputs=None,
        init=True,
    ):
        _, md, directory = built[name]
        model = {} if friction_model is None else {"friction_model": friction_model}
        super().__init__(
            None,
            instance,
            parameters={**model, **(reals or {}), **(integers or {})},
            inputs=inputs,
            init=init,
            unzipped=(md, directory),
        )

    def outputs(self) -> dict[str, np.ndarray]:
        """All outputs in one fmi2GetReal (arrays (6,), scalars as floats)."""
        names = OUTPUTS + SCALARS
        refs = [r for base in names for r in self.refs(base)]
        values = np.array(self.fmu.getReal(refs))
        out, i = {}, 0
        for base in OUTPUTS:
            out[base], i = values[i : i + N], i + N
        for base in SCALARS:
            out[base], i = float(values[i]), i + 1
        return out


def relative_error(got, ref) -> float:
    """max |got - ref| over the samples over max |ref| over the samples, per joint; the worst
    joint. got, ref: (n_samples, 6), or (n_samples,) for a scalar signal."""
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    if ref.ndim == 1:
        got, ref = got[:, None], ref[:, None]
    scale = np.abs(ref).max(axis=0)
    return float((np.abs(got - ref).max(axis=0) / np.where(scale > 0, scale, 1.0)).max())


def random_gear(rng, elastic: bool) -> dict[str, np.ndarray]:
    """Per-joint gear and friction data; eta < 1 except on joint 6 (the ideal gear)."""
    T_C = rng.uniform(0.5, 15.0, N)
    data = {
        "n": rng.uniform(10.0, 120.0, N),
        "eta": np.append(rng.uniform(0.6, 0.98, N - 1), 1.0),
        "T_C": T_C,
        "T_brk": T_C * rng.uniform(1.0, 1.5, N),
        "w_brk": rng.uniform(0.02, 0.3, N),
        "f_v": rng.uniform(1e-3, 0.5, N),
    }
    if elastic:
        data.update(
            J_m=rng.uniform(2e-5, 4e-4, N), k=rng.uniform(3e3, 1e5, N), d=rng.uniform(1.0, 100.0, N)
        )
    return data


def friction_of(gear: dict, model: str) -> Friction:
    return Friction(model, gear["T_brk"], gear["w_brk"], gear["T_C"], gear["f_v"])


def random_inputs(rng, gear: dict, count: int):
    """(tau_m, q, qd), each (count, 6): torques of both signs (some exactly 0), speeds from
    standstill (some exactly 0) through the Stribeck range to 10 w_brk, both signs."""
    tau_m = rng.uniform(-3.0, 3.0, (count, N))
    tau_m[rng.uniform(size=(count, N)) < 0.05] = 0.0
    qd = (
        gear["w_brk"] * rng.choice([-1.0, 1.0], (count, N)) * 10.0 ** rng.uniform(-3, 1, (count, N))
    )
    qd[rng.uniform(size=(count, N)) < 0.05] = 0.0
    q = rng.uniform(-3.0, 3.0, (count, N))
    return tau_m, q, qd


# --------------------------------------------------------------------------------------------
# The FMI contract: valid, the Python slaves' tables
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["drivetrain", "drivetrain_elastic"])
def test_fmu_is_valid_and_has_the_python_table(built, name):
    """validate_fmu is clean; the variables (name, value reference, causality, variability,
    initial, unit, start) and the ModelStructure are those of the Python slave's FMU."""
    path, md, _ = built[name]
    assert validate_fmu(str(path)) == []
    cs = md.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canHandleVariableCommunicationStepSize
    assert float(md.defaultExperiment.stepSize) == 1e-3
    _, md_py, _ = built[f"{name}_py"]

    def describe(m):
        return [
            (
                v.name,
                v.type,
                v.valueReference,
                v.causality,
                v.variability,
                v.initial,
                v.unit,
                v.start,
            )
            for v in m.modelVariables
        ]

    def structure(m):
        return (
            [(u.variable.name, sorted(d.name for d in u.dependencies)) for u in m.outputs],
            [(u.variable.name, sorted(d.name for d in u.dependencies)) for u in m.initialUnknowns],
        )

    assert describe(md) == describe(md_py)
    assert structure(md) == structure(md_py)


# --------------------------------------------------------------------------------------------
# Rigid: against cosim.drivetrain.RigidGear (+ cosim.friction), and physics
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("model", MODELS)
def test_rigid_matches_reference_over_random_inputs(built, model):
    """300 random input sets (speeds through the Stribeck range, torques of both signs, both
    power directions of the eta < 1 gears): each set, read right after it is set (direct
    feedthrough, no step) and again after a doStep, equals RigidGear.output to 1e-12 of each
    signal's scale; p_friction = tau_f . qd; e_rotor = e_spring = 0."""
    rng = np.random.default_rng(11)
    gear = random_gear(rng, elastic=False)
    reference = RigidGear(gear["n"], gear["eta"], friction_of(gear, model), model)
    tau_m, q, qd = random_inputs(rng, gear, 300)
    motoring = tau_m * qd > 0.0
    assert motoring[:, :5].sum() > 100 and (tau_m * qd < 0.0)[:, :5].sum() > 100
    unit = Unit(built, "drivetrain", friction_model=model, reals=gear)
    got, got_stepped, ref = [], [], []
    for k in range(len(tau_m)):
        unit.set("tau_m", tau_m[k])
        unit.set("q", q[k])
        unit.set("qd", qd[k])
        got.append(unit.outputs())
        unit.step(1e-3)
        got_stepped.append(unit.outputs())
        out = reference.output(tau_m[k], q[k], qd[k])
        ref.append(
            {
                "tau_j": out.tau_j,
                "dtau_dq": out.dtau_dq,
                "dtau_dqd": out.dtau_dqd,
                "theta_m": out.theta_m,
                "omega_m": out.omega_m,
                "tau_friction": out.tau_friction,
                "p_friction": out.tau_friction @ qd[k],
                "e_rotor": 0.0,
                "e_spring": 0.0,
            }
        )
    unit.close()
    for name in OUTPUTS + SCALARS:
        for run in (got, got_stepped):
            assert relative_error([g[name] for g in run], [r[name] for r in ref]) <= 1e-12, name
    if model != "none":
        assert np.abs([r["tau_friction"] for r in ref]).max() > 0.5


def test_rigid_gear_loses_power_in_both_directions(built):
    """No friction, eta < 1: when the motor drives the load the joint gets eta times the motor
    power (tau_j qd = eta tau_m omega_m); when the load drives the motor the motor gets eta
    times the joint power (tau_m omega_m = eta tau_j qd); eta = 1 is lossless. The gear ratio
    holds for angles and speeds (Eq. 27)."""
    rng = np.random.default_rng(5)
    gear = random_gear(rng, elastic=False)
    unit = Unit(built, "drivetrain", friction_model="none", reals=gear)
    eta = gear["eta"]
    for tau_m, q, qd in zip(*random_inputs(rng, gear, 50)):
        unit.set("tau_m", tau_m)
        unit.set("q", q)
        unit.set("qd", qd)
        out = unit.outputs()
        p_motor, p_joint = tau_m * out["omega_m"], out["tau_j"] * qd
        driving = p_motor > 0
        assert np.allclose(p_joint[driving], eta[driving] * p_motor[driving], rtol=1e-14, atol=0)
        assert np.allclose(
            p_motor[~driving], eta[~driving] * p_joint[~driving], rtol=1e-14, atol=1e-300
        )
        assert np.allclose(out["theta_m"], gear["n"] * q, rtol=1e-15, atol=0)
        assert np.allclose(out["omega_m"], gear["n"] * qd, rtol=1e-15, atol=0)
        assert np.all(out["dtau_dq"] == 0.0) and np.all(out["dtau_dqd"] == 0.0)
    unit.close()


@pytest.mark.parametrize("model", ["coulomb_viscous", "stribeck"])
def test_rigid_slope_is_the_derivative_of_the_torque(built, model):
    """dtau_dqd (handed to the mechanics for implicit coupling) is d tau_j / d qd: the central
    difference quotient of the FMU's own tau_j, to 1e-6 relative, at speeds through the
    stiction region and beyond (tau_m = 0, so the gear's power direction does not switch)."""
    rng = np.random.default_rng(3)
    gear = random_gear(rng, elastic=False)
    unit = Unit(built, "drivetrain", friction_model=model, reals=gear)
    for factor in (-5.0, -1.0, -0.3, -0.02, 0.0, 0.01, 0.2, 0.7, 1.3, 8.0):
        qd = factor * gear["w_brk"]
        dq = 1e-6 * gear["w_brk"]
        unit.set("qd", qd + dq)
        up = unit.get("tau_j")
        unit.set("qd", qd - dq)
        down = unit.get("tau_j")
        unit.set("qd", qd)
        slope = unit.get("dtau_dqd")
        quotient = (up - down) / (2 * dq)
        assert np.allclose(slope, quotient, rtol=1e-6, atol=1e-9 * np.abs(slope).max()), factor
    unit.close()


# --------------------------------------------------------------------------------------------
# Elastic: against cosim.drivetrain.ElasticGear, and physics
# --------------------------------------------------------------------------------------------


def joint_motion(t: float):
    """A joint trajectory (q, qd) of all six joints: offsets plus sines of different rates."""
    w = np.array([3.0, 5.0, 7.0, 11.0, 13.0, 17.0])
    amplitude = np.array([0.8, 0.5, 0.6, 1.0, 0.7, 1.2])
    offset = np.linspace(-0.5, 0.5, N)
    return offset + amplitude * np.sin(w * t), amplitude * w * np.cos(w * t)


def motor_torque(t: float) -> np.ndarray:
    """Sines plus a reversal at t = 0.4 s, both power directions."""
    tau = np.array([1.0, -1.5, 0.8, 0.3, -0.2, 0.1]) * (1.0 + 0.5 * np.sin(9.0 * t))
    return tau if t < 0.4 else -tau


def reference_outputs(gear: ElasticGear, state: RotorState, tau_m, q, qd) -> dict:
    """What the outputs must be at this rotor state and these inputs (cosim.drivetrain): the
    joint torque and friction from the rotors' mean state over the last step (theta_bar,
    omega_bar; the state itself before any step), the rest from the end state."""
    _, _, _, tau_j, tau_f = gear.rotor_accel(tau_m, state.theta_bar, state.omega_bar, q, qd)
    windup = state.theta_m / gear.n - q
    return {
        "tau_j": tau_j,
        "dtau_dq": -gear.k,
        "dtau_dqd": -gear.d,
        "theta_m": state.theta_m,
        "omega_m": state.omega_m,
        "tau_friction": tau_f,
        "p_friction": tau_f @ (state.omega_bar / gear.n),
        "e_rotor": 0.5 * gear.J_m @ state.omega_m**2,
        "e_spring": 0.5 * gear.k @ windup**2,
    }


@pytest.mark.parametrize(
    "model, substeps", [("none", 10), ("coulomb_viscous", 10), ("stribeck", 10), ("stribeck", 3)]
)
def test_elastic_trajectory_matches_reference(built, model, substeps):
    """1000 steps of 1 ms with the joint moving (sines, through standstill) and the motor torque
    varying and reversing: at every step, read after the new inputs are set (direct
    feedthrough) and after the doStep, all outputs equal those of
    ElasticGear.communication_step / rotor_accel run alongside to 1e-10 of each signal's scale.
    The rotors start in static balance with the motor torque (windup eta n tau_m / k, speed
    n qd)."""
    rng = np.random.default_rng(21)
    data = random_gear(rng, elastic=True)
    gear = ElasticGear(
        data["n"], data["eta"], data["J_m"], data["k"], data["d"], friction_of(data, model), model
    )
    h = 1e-3
    q, qd = joint_motion(0.0)
    tau_m = motor_torque(0.0)
    unit = Unit(
        built,
        "drivetrain_elastic",
        friction_model=model,
        reals=data,
        integers={"substeps": substeps},
        inputs={"tau_m": tau_m, "q": q, "qd": qd},
    )
    state = gear.static_balance(tau_m, q, qd)
    got, ref = [unit.outputs()], [reference_outputs(gear, state, tau_m, q, qd)]
    for k in range(1000):
        q, qd = joint_motion(k * h)
        tau_m = motor_torque(k * h)
        unit.set("q", q)
        unit.set("qd", qd)
        unit.set("tau_m", tau_m)
        got.append(unit.outputs())
        ref.append(reference_outputs(gear, state, tau_m, q, qd))
        unit.step(h)
        state = gear.communication_step(state, tau_m, q, qd, h, substeps)
        got.append(unit.outputs())
        ref.append(reference_outputs(gear, state, tau_m, q, qd))
    unit.close()
    for name in OUTPUTS + SCALARS:
        assert relative_error([g[name] for g in got], [r[name] for r in ref]) <= 1e-10, name
    # the rotors really moved with the joint and the spring really worked
    theta = np.array([r["theta_m"] for r in ref])
    assert np.all(np.ptp(theta, axis=0) > 0.5 * data["n"])
    assert np.abs([r["tau_j"] for r in ref]).max() > 10.0


def test_elastic_starts_in_static_balance(built):
    """At the exit of initialization (and on a read in Initialization Mode, the InitialUnknowns)
    the gear carries the motor torque: tau_j = eta n tau_m with the joint at rest, the spring
    holds tau_j^2 / (2 k) per joint, the rotor turns at n qd; held at rest with friction off the
    balance stays (the step changes nothing)."""
    rng = np.random.default_rng(8)
    data = random_gear(rng, elastic=True)
    tau_m = np.array([2.0, -3.0, 1.0, 0.5, -0.4, 0.2])
    q = np.linspace(-0.4, 0.4, N)
    unit = Unit(built, "drivetrain_elastic", friction_model="none", reals=data, init=False)
    unit.fmu.enterInitializationMode()
    unit.set("tau_m", tau_m)
    unit.set("q", q)
    tau_static = data["eta"] * data["n"] * tau_m
    in_mode = unit.outputs()
    unit.fmu.exitInitializationMode()
    for out in (in_mode, unit.outputs()):
        assert np.allclose(out["tau_j"], tau_static, rtol=1e-9, atol=0)
        assert math.isclose(out["e_spring"], 0.5 * np.sum(tau_static**2 / data["k"]), rel_tol=1e-9)
        assert np.all(out["omega_m"] == 0.0) and out["e_rotor"] == 0.0
    for _ in range(20):
        unit.step(1e-3)
    assert np.allclose(unit.get("tau_j"), tau_static, rtol=1e-9, atol=0)
    assert np.allclose(unit.get("omega_m"), 0.0, atol=1e-9)
    unit.close()


# --------------------------------------------------------------------------------------------
# The same calling sequence through the C units and the Python slaves
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["drivetrain", "drivetrain_elastic"])
def test_same_answers_as_the_python_slave_in_a_master_like_sequence(built, name):
    """A master's order of calls, interleaved on both FMUs: inputs set one group at a time
    with a read in between (direct feedthrough), doStep, a read before the next inputs, steps
    of varying size. Every read agrees to 1e-12 of each signal's scale."""
    rng = np.random.default_rng(31)
    elastic = name == "drivetrain_elastic"
    data = random_gear(rng, elastic)
    start = {"tau_m": np.full(N, 0.5), "q": np.full(N, 0.1), "qd": np.zeros(N)}
    units = [
        Unit(built, n, n, friction_model="stribeck", reals=data, inputs=start)
        for n in (name, f"{name}_py")
    ]
    reads = [[], []]
    tau_m, q, qd = random_inputs(rng, data, 60)
    for k in range(60):
        h = (5e-4, 1e-3, 2e-3)[k % 3]
        for unit, record in zip(units, reads):
            record.append(unit.outputs())
            unit.set("q", q[k])
            unit.set("qd", qd[k])
            record.append(unit.outputs())
            unit.set("tau_m", tau_m[k])
            record.append(unit.outputs())
            unit.step(h)
            record.append(unit.outputs())
    for unit in units:
        unit.close()
    for base in OUTPUTS + SCALARS:
        assert relative_error([r[base] for r in reads[0]], [r[base] for r in reads[1]]) <= 1e-12, (
            base
        )


# --------------------------------------------------------------------------------------------
# Error paths: fmi2Error (FMICallException status 3) and a logged message naming the variable
# --------------------------------------------------------------------------------------------


OUT_OF_RANGE = [  # (unit, variable, value, what the C front end and the reference say)
    ("drivetrain", "n[2]", -50.0, "n[2] = -50: expected >= 0.001 (its min)"),
    ("drivetrain", "eta[3]", 1.5, "eta[3] = 1.5: expected <= 1 (its max)"),
    ("drivetrain", "eta[1]", 0.0, "eta[1] = 0: expected >= 0.01 (its min)"),
    ("drivetrain", "T_C[6]", -1.0, "T_C[6] = -1: expected >= 0 (its min)"),
    ("drivetrain", "w_brk[5]", 0.0, "w_brk[5] = 0: expected >= 9.9999999999999995e-07 (its min)"),
    ("drivetrain", "f_v[2]", -0.5, "f_v[2] = -0.5: expected >= 0 (its min)"),
    ("drivetrain", "T_brk[2]", 1e9, "T_brk[2] = 1000000000: expected <= 100000 (its max)"),
    (
        "drivetrain_elastic",
        "J_m[4]",
        0.0,
        "J_m[4] = 0: expected >= 1.0000000000000001e-09 (its min)",
    ),
    ("drivetrain_elastic", "k[1]", -1.0, "k[1] = -1: expected >= 1 (its min)"),
    ("drivetrain_elastic", "d[2]", -2.0, "d[2] = -2: expected >= 0 (its min)"),
    ("drivetrain_elastic", "T_brk[1]", -1.0, "T_brk[1] = -1: expected >= 0 (its min)"),
    ("drivetrain_elastic", "substeps", 0, "substeps = 0: expected 1..10000"),
]


@pytest.mark.parametrize("name, variable, value, message", OUT_OF_RANGE)
def test_a_value_outside_the_tables_range_is_refused(built, name, variable, value, message):
    """The table's min/max: the C unit refuses the set itself (fmi2Error naming the bound,
    the value not stored); the Python reference, whose front end stores any finite value,
    refuses it at the exit of initialization in the same words."""
    unit = Unit(built, name, "bad", init=False)
    start = unit.get(variable) if unit.vars[variable].type == "Real" else None
    expect_error(unit, lambda: unit.set(variable, value), message)
    if start is not None:
        assert unit.get(variable) == start
    unit.fmu.freeInstance()
    reference = Unit(built, f"{name}_py", "bad", init=False)
    reference.set(variable, value)
    reference.fmu.enterInitializationMode()
    expect_error(reference, reference.fmu.exitInitializationMode, message)
    reference.fmu.freeInstance()


@pytest.mark.parametrize("name", ["drivetrain", "drivetrain_elastic"])
def test_breakaway_below_coulomb_is_rejected_at_exit_of_initialization(built, name):
    """What a range cannot say stays a rule: T_brk >= T_C, in the C unit and the reference."""
    for unit_name in (name, f"{name}_py"):
        unit = Unit(built, unit_name, "bad", init=False)
        unit.fmu.setReal([unit.vr["T_brk[4]"]], [9.0])
        unit.fmu.enterInitializationMode()
        expect_error(unit, unit.fmu.exitInitializationMode, "T_brk[4] = 9 is below T_C[4] = 10")
        if unit_name == name:
            expect_error(
                unit, lambda: unit.fmu.doStep(0.0, 1e-3), "fmi2DoStep: illegal call sequence"
            )
        unit.fmu.terminate()
        unit.fmu.freeInstance()


@pytest.mark.parametrize("name", ["drivetrain", "drivetrain_elastic"])
def test_friction_model_is_an_enumeration(built, name):
    """friction_model is an FMI Enumeration (items none, coulomb_viscous, stribeck): the
    modelDescription names them, a value that is no item is refused on set; by its word
    (tests/fmu_helpers.py maps it, as the master does) each item sets its law (the default
    robot's friction: T_C = 10 N m, T_brk = 13 N m, w_brk = 0.1 rad/s)."""
    _, md, _ = built[name]
    variable = next(v for v in md.modelVariables if v.name == "friction_model")
    assert variable.type == "Enumeration"
    assert [(i.name, int(i.value)) for i in variable.declaredType.items] == [
        ("none", 1),
        ("coulomb_viscous", 2),
        ("stribeck", 3),
    ]
    unit = Unit(built, name, "bad", init=False)
    expect_error(
        unit,
        lambda: unit.fmu.setInteger([unit.vr["friction_model"]], [4]),
        "fmi2SetInteger: friction_model = 4: expected 1..3",
    )
    unit.fmu.freeInstance()
    friction = {}
    for model in MODELS:
        unit = Unit(built, name, model, friction_model=model, inputs={"qd": np.full(N, 0.05)})
        friction[model] = unit.get("tau_friction")[0]
        unit.close()
    # at qd = w_brk / 2: none, Eq. 24 (about T_C), Eq. 25 (above it, towards T_brk)
    assert friction["none"] == 0.0
    assert 9.0 < friction["coulomb_viscous"] < 10.0 < friction["stribeck"] < 13.0


@pytest.mark.parametrize("name", ["drivetrain", "drivetrain_elastic"])
def test_tunable_friction_is_checked_when_set_while_stepping(built, name):
    """The friction data are tunable: a valid change takes effect at the next read; an invalid
    one is rejected naming the variable, and nothing of its batch is applied."""
    unit = Unit(
        built, name, "tune", friction_model="coulomb_viscous", inputs={"qd": np.full(N, 0.05)}
    )
    before = unit.get("tau_friction")
    expect_error(
        unit,
        lambda: unit.fmu.setReal([unit.vr["T_C[1]"], unit.vr["w_brk[2]"]], [5.0, 0.0]),
        "fmi2SetReal: w_brk[2] = 0: expected >= 9.9999999999999995e-07 (its min)",
    )
    expect_error(
        unit, lambda: unit.set("T_C", 20.0), "fmi2SetReal: T_brk[1] = 13 is below T_C[1] = 20"
    )
    assert np.array_equal(unit.get("tau_friction"), before)
    unit.set("T_C", 5.0)  # half the Coulomb torque: the friction follows without a step
    assert np.allclose(unit.get("tau_friction"), before / 2, rtol=0.01)
    unit.close()


@pytest.mark.parametrize("name", ["drivetrain", "drivetrain_elastic"])
def test_non_finite_values_are_rejected(built, name):
    unit = Unit(built, name, "nan", init=False)
    expect_error(
        unit,
        lambda: unit.fmu.setReal([unit.vr["n[1]"]], [math.inf]),
        "fmi2SetReal: n[1] = inf",
        "expected a finite number",
    )
    unit.fmu.enterInitializationMode()
    unit.fmu.exitInitializationMode()
    expect_error(
        unit,
        lambda: unit.fmu.setReal([unit.vr["qd[3]"]], [math.nan]),
        "fmi2SetReal: qd[3] = nan",
        "expected a finite number",
    )
    # nothing of a rejected batch is applied
    expect_error(
        unit,
        lambda: unit.fmu.setReal([unit.vr["tau_m[1]"], unit.vr["q[2]"]], [5.0, -math.inf]),
        "q[2] = -inf",
    )
    assert unit.get("tau_m")[0] == 0.0
    unit.step(1e-3)
    assert np.all(np.isfinite(unit.get("tau_j")))
    unit.close()


@pytest.mark.parametrize("name", ["drivetrain_elastic", "drivetrain_elastic_py"])
def test_elastic_rejects_joint_inputs_held_by_a_slower_mechanics(built, name):
    """The rotors' missed impulse needs the link's state at every step: a joint angle that stays
    bit-identical over a step its speed says it moved in is a mechanics stepping slower
    (inputs held). A creeping joint whose motion is below rounding is not."""
    h = 1e-4
    creeping = Unit(built, name, "creep", inputs={"qd": np.full(N, 1e-14)})
    for _ in range(3):
        creeping.step(h)  # q unchanged, but qd h = 1e-18 rad is below rounding: fresh
    creeping.close()
    unit = Unit(built, name, "held", inputs={"qd": np.full(N, 0.5)})
    unit.step(h)
    unit.set("q", 0.5 * h)  # the mechanics stepped with it: fresh
    unit.step(h)
    expect_error(
        unit,
        lambda: unit.step(h),
        "q[1] did not change over the last step",
        "qd[1] = 0.5 rad/s",
        "step the mechanics at this unit's rate",
    )
    unit.fmu.freeInstance()


@pytest.mark.parametrize("name", ["drivetrain", "drivetrain_elastic"])
def test_calls_out_of_sequence_and_what_cannot_be_set(built, name):
    unit = Unit(built, name, "sequence", init=False)
    expect_error(unit, lambda: unit.fmu.doStep(0.0, 1e-3), "fmi2DoStep: illegal call sequence")
    unit.fmu.enterInitializationMode()
    expect_error(unit, lambda: unit.fmu.doStep(0.0, 1e-3), "fmi2DoStep: illegal call sequence")
    expect_error(
        unit,
        lambda: unit.fmu.setReal([unit.vr["tau_j[2]"]], [1.0]),
        "tau_j[2] is an output: it cannot be set",
    )
    unit.fmu.exitInitializationMode()
    expect_error(
        unit, unit.fmu.exitInitializationMode, "fmi2ExitInitializationMode: illegal call sequence"
    )
    expect_error(
        unit,
        lambda: unit.fmu.setReal([unit.vr["n[1]"]], [50.0]),
        "n[1] is a fixed parameter",
        "before fmi2ExitInitializationMode",
    )
    expect_error(
        unit, lambda: unit.set("friction_model", "none"), "friction_model is a fixed parameter"
    )
    expect_error(
        unit, lambda: unit.fmu.setReal([unit.vr["p_friction"]], [1.0]), "p_friction is an output"
    )
    expect_step_rules(unit, 1e-3)
    unit.fmu.terminate()
    expect_error(unit, lambda: unit.fmu.doStep(2e-3, 1e-3), "fmi2DoStep: illegal call sequence")
    unit.fmu.freeInstance()


# --------------------------------------------------------------------------------------------
# Instances side by side, FMU state
# --------------------------------------------------------------------------------------------


def run_elastic(units, steps: int, start: int = 0):
    """Step the instances through the same moving-joint sequence; all outputs per step."""
    records = [[] for _ in units]
    for k in range(start, start + steps):
        q, qd = joint_motion(k * 1e-3)
        for unit, record in zip(units, records):
            unit.set("q", q)
            unit.set("qd", qd)
            unit.set("tau_m", motor_torque(k * 1e-3))
            unit.step(1e-3)
            record.append(unit.outputs())
    return records


def test_instances_fmu_state_and_reset(built, tmp_path):
    """Two elastic instances of one library and a third from a second copy of the FMU (another
    shared library in the process), interleaved: the two alike agree exactly, the third (other
    friction) differs; rewinding to a saved FMU state repeats the run exactly; fmi2Reset gives
    a fresh instance again."""
    path, md, _ = built["drivetrain_elastic"]
    other = tmp_path / "second_copy"
    extract(str(path), str(other))
    a = Unit(built, "drivetrain_elastic", "a", friction_model="stribeck")
    b = Unit(built, "drivetrain_elastic", "b", friction_model="stribeck")
    c = Unit({"copy": (path, md, str(other))}, "copy", "c", friction_model="none")
    ra, rb, rc = run_elastic([a, b, c], 30)
    assert_same_records(ra, rb)
    assert not np.allclose(ra[-1]["tau_friction"], rc[-1]["tau_friction"])
    c.close()
    c.fmu.freeLibrary()
    shutil.rmtree(other, ignore_errors=True)

    assert_same_records(*a.rewound(lambda: run_elastic([a], 20, start=30)[0]))

    a.restart()
    a.set("friction_model", "stribeck")
    a.fmu.enterInitializationMode()
    a.fmu.exitInitializationMode()
    assert_same_records(run_elastic([a], 30)[0], ra)
    a.close()
    b.close()
