"""The Python units as FMUs, each driven on its own through fmpy (issue: the four units).

Physics against independent results (accurate integration, Eq. 25 written out, static
balance, a convergence rate) and FMI behaviour (validation, errors, sequences, instances).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from cosim.robot import load_robot, pinocchio_model
from cosim.trajectory import eq23_profile
from fmu_helpers import Driven
from fmu_sources import controller, drives, drivetrain, ideal_drives, mechanics
from fmu_sources.build import build_fmu

SPECS = [
    mechanics.unit_spec(),
    drivetrain.unit_spec(),
    drivetrain.elastic_unit_spec(),
    controller.unit_spec(),
    drives.unit_spec(),
    ideal_drives.unit_spec(),
    drivetrain.python_unit_specs()[0],
]  # drivetrain_py: a Python unit (the C one's reference)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    return {spec.name: build_fmu(spec, out) for spec in SPECS}


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.mark.parametrize("name", [s.name for s in SPECS])
def test_model_description_validates(fmus, name):
    assert validate_fmu(str(fmus[name])) == []


def test_model_structure_declares_true_dependencies(fmus):
    from master.fmu import FmuDescription

    mech = FmuDescription(fmus["mechanics"])
    assert not mech.has_feedthrough  # the state changes only in doStep
    rigid = FmuDescription(fmus["drivetrain"])
    assert rigid.direct["tau_j[2]"] == {"tau_m[2]", "qd[2]"}
    assert rigid.direct["theta_m[3]"] == {"q[3]"}
    elastic = FmuDescription(fmus["drivetrain_elastic"])
    assert elastic.direct["tau_j[2]"] == {"q[2]", "qd[2]"} and not elastic.direct["theta_m[2]"]
    assert not FmuDescription(fmus["controller"]).has_feedthrough


# ---- mechanics -------------------------------------------------------------------------------


def _held(model, data, x: np.ndarray, tau: np.ndarray, h: float, rtol: float) -> np.ndarray:
    """The state (q, qd) ``x`` after ``h`` s of the pinocchio model's forward dynamics (ABA)
    with ``tau`` held, by DOP853 (``rtol``, atol 1e-12)."""
    sol = solve_ivp(
        lambda _, s: np.concatenate([s[6:], pin.aba(model, data, s[:6], s[6:], tau)]),
        (0.0, h),
        x,
        method="DOP853",
        rtol=rtol,
        atol=1e-12,
    )
    return sol.y[:, -1]


def test_mechanics_matches_accurate_integration_of_held_torques(fmus, robot):
    """The paper_id torques (Eq. 23, 10 deg, 2 s, ideal robot) sampled every 1 ms and held:
    the FMU at its default step against DOP853 (rtol 1e-12) of the same held inputs."""
    model = pinocchio_model(robot)
    data = model.createData()
    theta0, thetar = np.zeros(6), np.deg2rad(np.full(6, 10.0))
    h, t_end = 1e-3, 2.0
    unit = Driven(fmus["mechanics"], parameters={"armature": False})
    x = np.zeros(12)
    worst = 0.0
    for k in range(int(round(t_end / h))):
        qr, qdr, qddr = eq23_profile(k * h, theta0, thetar, 2.0)
        tau = pin.rnea(model, data, qr, qdr, qddr).copy()
        unit.set("tau_j", tau)
        unit.step(h)
        x = _held(model, data, x, tau, h, rtol=1e-12)
        worst = max(worst, float(np.abs(unit.get("q") - x[:6]).max()))
    unit.close()
    assert worst <= 1e-6


def test_mechanics_free_fall_conserves_energy(fmus):
    """No torque, no friction: e_kin + e_rotor + e_pot is constant. The default integrator
    (ROS34PW2) is not symplectic, so the energy drifts as h^3: check the level and the rate."""
    drift = []
    for substeps in (1, 2):
        unit = Driven(
            fmus["mechanics"],
            parameters={
                "armature": True,
                "substeps": substeps,
                "q0": [0.3, -0.8, 0.6, 0.2, 0.5, 0.1],
            },
        )
        energy = lambda: unit.get("e_kin") + unit.get("e_rotor") + unit.get("e_pot")  # noqa
        e0 = energy()
        for _ in range(500):
            unit.step(1e-3)
        drift.append(abs(energy() - e0) / unit.get("e_kin"))
        unit.close()
    assert drift[0] < 1e-6
    assert 6.0 < drift[0] / drift[1] < 10.0  # third order: halving h divides by 8


def _stribeck(w, T_brk=13.0, w_brk=0.1, T_C=10.0, f=0.001):
    """Eq. 25 written out (with the Simscape square), independent of cosim.friction."""
    w_st, w_coul = w_brk * math.sqrt(2), w_brk / 10
    return (
        math.sqrt(2 * math.e) * (T_brk - T_C) * math.exp(-((w / w_st) ** 2)) * w / w_st
        + T_C * math.tanh(w / w_coul)
        + f * w
    )


def _stick_run(fmus, robot, h, t_end):
    """Mechanics + rigid drivetrain (paper's Stribeck friction) coupled through the torque
    slopes; every joint held by gravity compensation, joint 6 pushed with 5 N*m < T_C."""
    q0 = np.array([0.0, -0.6, 0.5, 0.0, 0.7, 0.0])
    model = pinocchio_model(robot, armature=True)
    g = pin.computeGeneralizedGravity(model, model.createData(), q0)
    tau_m = (g + np.array([0, 0, 0, 0, 0, 5.0])) / robot.gear_ratio
    mech = Driven(fmus["mechanics"], parameters={"armature": True, "q0": q0})
    gear = Driven(
        fmus["drivetrain"],
        parameters={"friction_model": "stribeck"},
        inputs={"tau_m": tau_m, "q": q0, "qd": np.zeros(6)},
    )
    speeds = []
    for _ in range(int(round(t_end / h))):
        gear.set("q", mech.get("q"))
        gear.set("qd", mech.get("qd"))
        gear.step(h)
        for name in ("tau_j", "dtau_dq", "dtau_dqd"):
            mech.set(name, gear.get(name))
        mech.step(h)
        speeds.append(mech.get("qd")[5])
    mech.close()
    gear.close()
    return np.array(speeds)


def test_mechanics_does_not_limit_cycle_in_stiff_friction(fmus, robot):
    """docs/architecture.md, Coupling: a friction torque held over 1 ms limit-cycles the wrist. With
    the slopes integrated implicitly the 1 ms run creeps like the fine run: at the stiction
    slope ~1000 N*m*s/rad, 5 N*m gives ~0.005 rad/s."""
    coarse = _stick_run(fmus, robot, 1e-3, 0.3)
    fine = _stick_run(fmus, robot, 5e-5, 0.3)
    tail_coarse, tail_fine = coarse[len(coarse) // 2 :], fine[len(fine) // 2 :]
    slope = (_stribeck(1e-6) - _stribeck(-1e-6)) / 2e-6
    assert abs(np.mean(tail_fine) - 5.0 / slope) < 0.2 * 5.0 / slope
    assert abs(np.mean(tail_coarse) - np.mean(tail_fine)) < 0.05 * abs(np.mean(tail_fine))
    assert np.abs(tail_coarse).max() < 2 * abs(np.mean(tail_fine))  # no spurious 3.5 rad/s


# ---- drivetrain ------------------------------------------------------------------------------


def test_rigid_drivetrain_is_eq27_minus_friction(fmus, robot):
    n = robot.gear_ratio
    tau_m = np.array([1.0, -2.0, 0.5, 0.3, -0.2, 0.1])
    qd = np.array([0.5, -0.2, 0.05, 1.0, -1e-3, 0.0])
    unit = Driven(
        fmus["drivetrain"],
        parameters={"friction_model": "stribeck"},
        inputs={"tau_m": tau_m, "q": np.zeros(6), "qd": qd},
    )
    expected = n * tau_m - np.array([_stribeck(w) for w in qd])
    assert np.allclose(unit.get("tau_j"), expected, rtol=1e-12, atol=1e-12)
    unit.set("tau_m", 2 * tau_m)  # direct feedthrough: the output follows without a step
    assert np.allclose(unit.get("tau_j"), expected + n * tau_m, rtol=1e-12, atol=1e-12)
    assert np.allclose(unit.get("theta_m"), 0.0) and np.allclose(unit.get("omega_m"), n * qd)
    unit.close()


def test_elastic_drivetrain_static_deflection(fmus, robot):
    """Joint clamped, motor torque constant: the rotor settles where the spring carries
    n*tau_m, i.e. windup theta_m/n - q = n*tau_m/k (friction off)."""
    tau_m = np.array([2.0, -3.0, 1.0, 0.5, -0.4, 0.2])
    q = np.linspace(-0.4, 0.4, 6)
    unit = Driven(
        fmus["drivetrain_elastic"],
        parameters={"friction_model": "none"},
        inputs={"tau_m": np.zeros(6), "q": q, "qd": np.zeros(6)},
    )
    unit.set("tau_m", tau_m)
    for _ in range(3000):
        unit.step(1e-3)
    n, k = robot.gear_ratio, robot.k_gear
    windup = unit.get("theta_m") / n - q
    assert np.allclose(windup, n * tau_m / k, rtol=1e-6)
    assert np.allclose(unit.get("tau_j"), n * tau_m, rtol=1e-6)
    unit.close()


# ---- controller ------------------------------------------------------------------------------


def _closed_loop(fmus, robot, Ts, payload=0.0, t_end=2.0):
    """Controller FMU (computed torque, measured speed, ideal encoder) on a perfect plant (its
    own model, integrated by DOP853 with the torque held over each sample). Returns the
    FMU's worst tracking error and the worst gap between its torque and Eq. 34 evaluated
    here by hand at the same sampled states."""
    model = pinocchio_model(robot, armature=True)
    data = model.createData()
    ctl = Driven(
        fmus["controller"],
        parameters={
            "sample_time": Ts,
            "encoder_bits": 0,
            "velocity_source": "measured",
            "model_friction": "none",
            "friction_feedforward": "none",
            "model_payload_mass": payload,
        },
        inputs={"q_meas": np.zeros(6), "qd_meas": np.zeros(6)},
    )
    theta0, thetar = np.zeros(6), np.deg2rad(robot.paper["ctc_motion"]["thetar_deg"])
    x, worst, torque_gap = np.zeros(12), 0.0, 0.0
    for k in range(int(round(t_end / Ts))):
        ctl.set("q_meas", x[:6])  # a master's order: inputs at t_k, doStep samples them
        ctl.set("qd_meas", x[6:])
        ctl.step(Ts)
        worst = max(worst, float(np.abs(ctl.get("err")).max()))
        tau = ctl.get("tau_ref")  # held over [t_k, t_k + Ts]
        if payload == 0.0:
            q_d, qd_d, qdd_d = eq23_profile(k * Ts, theta0, thetar, 2.0)
            M = pin.crba(model, data, x[:6])
            M = np.triu(M) + np.triu(M, 1).T
            v = qdd_d + 100.0 * (q_d - x[:6]) + 20.0 * (qd_d - x[6:])
            by_hand = M @ v + pin.nonLinearEffects(model, data, x[:6], x[6:])
            torque_gap = max(torque_gap, float(np.abs(tau - by_hand).max()))
        x = _held(model, data, x, tau, Ts, rtol=1e-11)
    ctl.close()
    return worst, torque_gap


def test_controller_on_perfect_plant(fmus, robot):
    """Perfect plant model: the FMU's torques are Eq. 34 to rounding, and the tracking error
    left is the zero-order hold alone. Holding the torque over a sample lags the feed-forward
    by Ts/2 on average (an acceleration error of jerk * Ts/2), so the error falls linearly
    with Ts; a model error would not fall: with a 5 kg payload the model does not know, the
    error is far larger."""
    e_2ms, gap_2ms = _closed_loop(fmus, robot, 2e-3)
    e_1ms, gap_1ms = _closed_loop(fmus, robot, 1e-3)
    assert max(gap_2ms, gap_1ms) < 1e-9  # N*m: the controller computes Eq. 34 exactly
    assert 1.7 < e_2ms / e_1ms < 2.3  # first order in Ts: only the sampling is left
    detuned, _ = _closed_loop(fmus, robot, 1e-3, payload=5.0)
    assert detuned > 10 * e_1ms


# ---- FMI behaviour -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, params, needle",
    [
        ("mechanics", {"link2_mass": 0.0}, "link2: mass must be > 0 kg"),
        (
            "mechanics",
            {"payload_mass": 1.0, "payload_inertia[1]": -1.0},
            "payload: inertia is not positive definite",
        ),
        ("drivetrain", {"n[2]": -50.0}, "n[2] = -50"),
        ("drivetrain", {"friction_model": 4}, "friction_model = 4: expected 1..3"),
        ("drivetrain_elastic", {"J_m[4]": 0.0}, "J_m[4] = 0"),
        ("controller", {"model_link2_mass": 0.0}, "model_link2: mass must be > 0 kg"),
        ("controller", {"model_w_brk[3]": 0.0}, "model_w_brk[3] = 0: expected > 0 rad/s"),
        ("ideal_drives", {"k_t[1]": -1.0}, "k_t[1] = -1"),
    ],
)
def test_bad_parameters_give_fmi2error_with_message(fmus, name, params, needle):
    """fmi2Error naming the parameter: from the set itself where the table's range says so
    (the C units' front end), else at the exit of initialization."""
    unit = Driven(fmus[name], init=False)
    with pytest.raises(FMICallException) as info:
        for key, value in params.items():
            unit.set(key, value)
        unit.fmu.enterInitializationMode()
        unit.fmu.exitInitializationMode()
    assert info.value.status == 3  # fmi2Error, not fmi2Fatal
    assert any(needle in m for m in unit.messages), unit.messages
    unit.fmu.freeInstance()


def test_non_finite_input_is_an_error_naming_the_variable(fmus):
    unit = Driven(fmus["mechanics"])
    with pytest.raises(FMICallException) as info:
        unit.set("tau_j[4]", float("nan"))
    assert info.value.status == 3 and any("tau_j[4] = nan" in m for m in unit.messages)
    with pytest.raises(FMICallException):
        unit.set("f_ext[1]", float("inf"))
    unit.step(1e-3)  # the rejected values were not stored
    assert np.all(np.isfinite(unit.get("q")))
    unit.close()


def test_an_input_below_its_minimum_is_refused_at_set(fmus):
    unit = Driven(fmus["mechanics"], init=False)
    with pytest.raises(FMICallException) as info:
        unit.set("payload_mass", -1.0)
    assert info.value.status == 3
    assert any("payload_mass = -1: expected >= 0 (its min)" in m for m in unit.messages)
    unit.fmu.freeInstance()


def test_calls_out_of_sequence_are_errors(fmus):
    unit = Driven(fmus["controller"], init=False)
    with pytest.raises(FMICallException) as info:
        unit.fmu.doStep(0.0, 1e-3)  # before initialization
    assert info.value.status == 3 and any("illegal call sequence" in m for m in unit.messages)
    unit.fmu.enterInitializationMode()
    unit.fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        unit.set("sample_time", 2e-3)  # a fixed parameter after initialization
    with pytest.raises(FMICallException):
        unit.fmu.doStep(0.5, 1e-3)  # does not continue from t = 0
    with pytest.raises(FMICallException):
        unit.set("tau_m_ref[1]", 1.0)  # an output
    unit.close()


@pytest.mark.parametrize("name", ["drivetrain_py", "drives"])  # a Python unit, a C unit
def test_non_finite_times_are_errors_in_both_front_ends(fmus, name):
    """A start time, a communication point and a step size are finite numbers (h > 0): any
    other is fmi2Error with a message, and leaves the instance as it was."""
    unit = Driven(fmus[name], init=False)

    def rejected(call, needle):
        unit.messages.clear()
        with pytest.raises(FMICallException) as info:
            call()
        assert info.value.status == 3 and any(needle in m for m in unit.messages), unit.messages

    rejected(lambda: unit.fmu.setupExperiment(startTime=math.nan), "expected a finite time")
    unit.fmu.enterInitializationMode()
    unit.fmu.exitInitializationMode()
    rejected(lambda: unit.fmu.doStep(0.0, math.inf), "step size must be finite and > 0")
    rejected(lambda: unit.fmu.doStep(math.nan, 1e-3), "does not continue from the last one")
    unit.step(1e-3)  # still at t = 0 and stepping
    assert unit.fmu.getRealStatus(2) == pytest.approx(1e-3)  # fmi2LastSuccessfulTime
    unit.close()


def test_two_instances_and_reinstantiation_are_independent(fmus):
    a = Driven(fmus["mechanics"], "a", parameters={"q0": [0.1] * 6})
    b = Driven(fmus["mechanics"], "b", parameters={"q0": [0.1] * 6})
    a.set("tau_j", np.ones(6))
    for _ in range(50):
        a.step(1e-3)
        b.step(1e-3)
    assert not np.allclose(a.get("q"), b.get("q"))  # a was driven, b fell freely
    a.close()
    c = Driven(fmus["mechanics"], "c", parameters={"q0": [0.1] * 6})
    for _ in range(50):
        c.step(1e-3)
    assert np.array_equal(c.get("q"), b.get("q"))  # same inputs, same result
    b.close()
    c.close()


def test_all_units_run_in_one_process(fmus):
    units = {name: Driven(path, name) for name, path in fmus.items()}
    for _ in range(10):
        for unit in units.values():
            unit.step(1e-3)
    assert all(np.all(np.isfinite(u.get(u.md.modelVariables[-1].name))) for u in units.values())
    for unit in units.values():
        unit.close()


@pytest.mark.parametrize("name", ["drivetrain_py", "drives"])  # a Python unit, a C unit
def test_a_step_past_the_stop_time_is_an_error(fmus, name):
    """FMI 2.0 (fmi2SetupExperiment): with a stop time defined, no step may end after it. A
    step that ends on it (to rounding of the summed steps) is allowed."""
    unit = Driven(fmus[name], init=False)
    unit.fmu.setupExperiment(startTime=0.0, stopTime=3e-3)
    unit.fmu.enterInitializationMode()
    unit.fmu.exitInitializationMode()
    for _ in range(3):
        unit.step(1e-3)  # 0.1 + 0.1 + 0.1 style sums end on the stop time within rounding
    unit.messages.clear()
    with pytest.raises(FMICallException) as info:
        unit.fmu.doStep(unit.t, 1e-3)
    assert info.value.status == 3
    assert any("goes past the stop time 0.003" in m for m in unit.messages), unit.messages
    unit.close()


@pytest.mark.parametrize("name", ["drivetrain_py", "drives"])  # a Python unit, a C unit
@pytest.mark.parametrize(
    "call", ["fmi2GetReal", "fmi2SetReal", "fmi2GetInteger", "fmi2SetBoolean", "fmi2GetString"]
)
def test_a_null_array_is_an_error_not_a_crash(fmus, name, call):
    """A host that passes NULL for the value (or value reference) array of a get/set call with
    nvr > 0 gets fmi2Error naming the call; the instance goes on (FMI 2.0 leaves this to the
    FMU; a crash would take the host down)."""
    import ctypes

    from fmpy.fmi2 import fmi2ValueReference

    unit = Driven(fmus[name])
    refs = (fmi2ValueReference * 1)(0)
    element = {
        "Real": ctypes.c_double,
        "Integer": ctypes.c_int,
        "Boolean": ctypes.c_int,
        "String": ctypes.c_char_p,
    }[call[7:]]
    for vr, values in ((refs, None), (None, (element * 1)())):
        unit.messages.clear()
        with pytest.raises(FMICallException) as info:
            getattr(unit.fmu, call)(unit.fmu.component, vr, 1, values)
        assert info.value.status == 3 and any(f"{call}: NULL" in m for m in unit.messages)
    unit.step(1e-3)  # still usable
    unit.close()


@pytest.mark.parametrize("name", ["drivetrain_py", "drives"])  # a Python unit, a C unit
def test_a_second_free_of_an_instance_is_ignored(fmus, name, tmp_path):
    """fmi2FreeInstance twice on one instance (a host's bug) must not free its memory twice:
    without the front ends' registry of live instances glibc aborts the process (SIGABRT). In
    a child process, so that a crash is seen as its exit status, not the test run's end."""
    import subprocess
    import sys
    import textwrap

    script = tmp_path / "free_twice.py"
    script.write_text(
        textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from fmu_helpers import Driven
        unit = Driven({str(fmus[name])!r})
        unit.step(1e-3)
        for _ in range(2):
            unit.fmu.fmi2FreeInstance(unit.fmu.component)
        other = Driven({str(fmus[name])!r}, "other")  # the FMU still works
        other.step(1e-3)
        other.fmu.fmi2FreeInstance(other.fmu.component)
        print("done")
        """)
    )
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0 and done.stdout.strip() == "done", done.stderr[-2000:]


def without_input_ranges(spec):
    """``spec`` with the min/max of its inputs taken out of its table."""
    from dataclasses import replace

    from fmu_sources.variables import Table

    return replace(
        spec,
        table=Table(
            tuple(
                replace(v, min=None, max=None) if v.causality == "input" else v
                for v in spec.table.variables
            )
        ),
    )


@pytest.mark.parametrize(
    "name, var, value, output",
    [
        ("drivetrain_py", "tau_m", 1e308, "tau_j[1]"),  # eta n tau_m overflows (Python unit)
        ("drivetrain", "tau_m", 1e308, "tau_j[1]"),  # and in the C unit
    ],
)
def test_a_non_finite_output_is_an_error_naming_it(fmus, tmp_path, name, var, value, output):
    """Finite inputs can still make a unit's outputs overflow (a diverging run): fmi2GetReal
    then returns fmi2Error naming the output, never a NaN or inf with fmi2OK. (The C
    drivetrain's inputs have ranges that keep its outputs finite: it is built here without
    them, so that 1e308 reaches its arithmetic.)"""
    path = (
        fmus[name]
        if name != "drivetrain"
        else build_fmu(without_input_ranges(drivetrain.unit_spec()), tmp_path)
    )
    unit = Driven(path)
    unit.set(f"{var}[1]", value)
    unit.messages.clear()
    with pytest.raises(FMICallException) as info, np.errstate(over="ignore"):  # numpy's too
        for _ in range(3):  # a few steps: an overflow may take more than one
            unit.step(1e-3)
            unit.get(output)
    assert info.value.status == 3
    assert any(f"{output} = " in m and "is not finite" in m for m in unit.messages), unit.messages


NATIVE = [s.name for s in SPECS if s.name != "drivetrain_py"]  # the C and C++ units


@pytest.mark.parametrize("name", NATIVE)
def test_an_unknown_value_reference_is_an_error_naming_it(fmus, name):
    """fmi2SetReal and fmi2GetReal of a value reference the modelDescription does not give a
    Real (one past the largest) return fmi2Error and say which, changing nothing, in
    Initialization Mode and while stepping (beside an input, settable in both)."""
    unit = Driven(fmus[name], init=False)
    reals = [v for v in unit.md.modelVariables if v.type == "Real"]
    unknown = max(v.valueReference for v in reals) + 1
    known = next(v.valueReference for v in reals if v.causality == "input")
    for enter in (unit.fmu.enterInitializationMode, unit.fmu.exitInitializationMode):
        enter()
        before = unit.fmu.getReal([known])
        for call in (
            lambda: unit.fmu.setReal([known, unknown], [before[0], 0.5]),
            lambda: unit.fmu.getReal([known, unknown]),
        ):
            unit.messages.clear()
            with pytest.raises(FMICallException) as info:
                call()
            assert info.value.status == 3
            assert any(f"unknown value reference {unknown}" in m for m in unit.messages), (
                unit.messages
            )
        assert unit.fmu.getReal([known]) == before


def test_a_non_finite_input_without_bounds_is_refused(tmp_path):
    """An input the table gives no min or max (here the C drivetrain's, taken out) still
    refuses inf and NaN, naming it, and keeps its value."""
    path = build_fmu(without_input_ranges(drivetrain.unit_spec()), tmp_path)
    unit = Driven(path)
    for value in (math.inf, -math.inf, math.nan):
        unit.messages.clear()
        with pytest.raises(FMICallException) as info:
            unit.set("tau_m[2]", value)
        assert info.value.status == 3
        assert any(
            f"tau_m[2] = {value:g}" in m and "expected a finite number" in m for m in unit.messages
        ), unit.messages
        assert unit.get("tau_m[2]") == 0.0
