"""The mechanics unit's compiled step (fmu_sources/mechanics/mechanics.cpp, Pinocchio's
C++ library) against the numpy reference path (cosim.mechanics + MechanicsSlave in Python):
two implementations of the same step, held to rounding-level agreement in the state and in
every output, over single steps and 2000-step trajectories."""

from __future__ import annotations


import numpy as np
import pinocchio as pin
import pytest

from cosim.mechanics import FrictionLaw, Interface
from cosim.robot import load_robot, pinocchio_model
from fmu_sources.mechanics import kernel as mechanics_kernel
from fmu_helpers import initialized_slave, kernel_resources
from fmu_sources.build import HERE
from fmu_sources.mechanics import KERNEL, MechanicsSlave
from fmu_sources.slave import FmuError

Q0 = np.array([0.1, -0.5, 0.4, 0.2, -0.6, 0.3])
QD0 = np.array([0.3, -0.2, 0.5, 0.4, 0.1, -0.7])
STATE = ("q", "qd")
NOT_COMPARED = STATE + ("qdd",)  # qdd: see _qdd_error


@pytest.fixture(scope="module")
def resources(tmp_path_factory):
    """Two resources/ directories: "python" without the kernel (numpy path), "compiled" with."""
    return kernel_resources(tmp_path_factory.mktemp("mechanics"),
                            [HERE / s for s in mechanics_kernel.SOURCES], KERNEL)


def _pair(resources, parameters, inputs):
    plain = initialized_slave(MechanicsSlave, "mech", resources["python"], parameters, inputs)
    compiled = initialized_slave(MechanicsSlave, "mech", resources["compiled"], parameters,
                                 inputs)
    assert plain.kernel is None and compiled.kernel is not None
    return plain, compiled


def _state_and_outputs(slave: MechanicsSlave) -> tuple[np.ndarray, np.ndarray]:
    """(q, qd) and the outputs but qdd (flange pose, link poses, energies, work)."""
    names = [v.name for v in slave.table.variables if v.causality == "output"]
    refs = [slave._refs[n] for n in names]
    state = [r for n, r in zip(names, refs) if n.split("[")[0] in STATE]
    outputs = [r for n, r in zip(names, refs) if n.split("[")[0] not in NOT_COMPARED]
    return slave.reals[state].copy(), slave.reals[outputs].copy()


def _qdd_error(compiled: MechanicsSlave, plain: MechanicsSlave, q_s, qd_s) -> float:
    """The compiled qdd output against the numpy acceleration at the compiled state (with the
    interface linearised about the compiled step's start q_s, qd_s). Not against the numpy
    path's qdd: with the stiff slopes (1000 N*m*s/rad on a wrist of 1e-4 kg*m^2 without
    armature) d qdd / d qd ~ 1e7 s^-1, which turns the 1e-16 rounding differences of the two
    stage solvers in qd into 1e-10 in qdd; that is conditioning, not disagreement."""
    view = compiled.view
    law = FrictionLaw(*(view(f"friction_{name}") for name in ("T_brk", "w_brk", "T_C", "f_v")))
    u = Interface(view("tau_j"), view("dtau_dq"), view("dtau_dqd"), view("f_ext"), q_s, qd_s,
                  law)
    reference = plain.mech.acceleration(view("q"), view("qd"), u)
    return _relative_difference(reference, view("qdd"))


def _relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| over the scale of a (outputs mix m, rad, J and rad/s^2)."""
    return float(np.abs(a - b).max() / max(1.0, np.abs(a).max()))


def _held_torque_inputs(q, f_ext=np.zeros(6), slopes=(0.0, 0.0), law=None):
    """Gravity at q plus an offset on the main axes, held: the arm swings under gravity
    (the wrist, which gravity hardly loads, is carried along by the coupling); optional
    stiffness/damping slopes, wrench and friction law (T_brk, w_brk, T_C, f_v per joint)."""
    model = pinocchio_model(load_robot())
    g = pin.computeGeneralizedGravity(model, model.createData(), q)
    inputs = {"tau_j": g + np.array([20.0, 10.0, 5.0, 0.0, 0.0, 0.0]),
              "dtau_dq": np.full(6, slopes[0]), "dtau_dqd": np.full(6, slopes[1]),
              "f_ext": f_ext}
    for name, value in zip(("T_brk", "w_brk", "T_C", "f_v"), law or ()):
        inputs[f"friction_{name}"] = np.full(6, value)
    return inputs


def test_one_step_agrees_over_random_states_and_inputs(resources):
    """200 single steps from random states, torques, slopes (to the stiff 1000 N*m*s/rad of
    the paper's stiction) and wrenches: state and outputs to rounding (1e-13)."""
    rng = np.random.default_rng(0)
    worst_state = worst_outputs = worst_qdd = 0.0
    for k in range(200):
        inputs = {"tau_j": rng.normal(size=6) * 5, "dtau_dq": -rng.uniform(0, 100, 6),
                  "dtau_dqd": -rng.uniform(0, 1000, 6),
                  "f_ext": rng.normal(size=6) * 10 if k % 2 else np.zeros(6)}
        parameters = {"q0": rng.uniform(-1, 1, 6), "qd0": rng.uniform(-2, 2, 6),
                      "armature": bool(k % 2),
                      "solver": ("ros34pw2", "ros2", "linear_implicit_euler")[k % 3]}
        plain, compiled = _pair(resources, parameters, inputs)
        worst_qdd = max(worst_qdd, _relative_difference(plain.view("qdd"), compiled.view("qdd")))
        for slave in (plain, compiled):
            slave.do_step(0.0, 1e-3)
        (sa, oa), (sb, ob) = _state_and_outputs(plain), _state_and_outputs(compiled)
        worst_state = max(worst_state, _relative_difference(sa, sb))
        worst_outputs = max(worst_outputs, _relative_difference(oa, ob))
        worst_qdd = max(worst_qdd, _qdd_error(compiled, plain, parameters["q0"],
                                              parameters["qd0"]))
    print(f"one step: state {worst_state:.1e}, outputs {worst_outputs:.1e}, qdd {worst_qdd:.1e}")
    assert worst_state < 1e-13
    assert worst_outputs < 1e-13
    assert worst_qdd < 1e-13


CASES = {
    "held torques": ({}, {}),
    "no armature": ({"armature": False}, {}),
    "payload": ({"payload_mass": 4.0, "payload_com": [0.0, 0.0, 0.05]}, {}),
    "wrench": ({}, {"f_ext": np.array([20.0, -10.0, -30.0, 1.0, -0.5, 0.8])}),
    "substeps and slopes": ({"substeps": 3}, {"slopes": (-20.0, -50.0)}),
    "ros2": ({"solver": "ros2"}, {"slopes": (-5.0, -10.0)}),
    "linear implicit euler": ({"solver": "linear_implicit_euler", "substeps": 2}, {}),
    # the friction law inside the step: RODAS3 sub-steps under error control, the wrist stuck
    "friction law": ({}, {"law": (3.0, 0.1, 2.0, 0.05)}),
}


@pytest.mark.parametrize("case", CASES)
def test_2000_step_trajectory_agrees(resources, case):
    """2 s at 1 ms with the torques held (no controller): the arm swings under gravity; the
    two paths stay together to 1e-12 in the state and in every output at every step."""
    parameters, options = CASES[case]
    inputs = _held_torque_inputs(Q0, **options)
    plain, compiled = _pair(resources, {"q0": Q0, "qd0": QD0, **parameters}, inputs)
    worst_state = worst_outputs = worst_qdd = 0.0
    for k in range(2000):
        q_s, qd_s = compiled.view("q").copy(), compiled.view("qd").copy()
        for slave in (plain, compiled):
            slave.do_step(k * 1e-3, 1e-3)
        (sa, oa), (sb, ob) = _state_and_outputs(plain), _state_and_outputs(compiled)
        worst_state = max(worst_state, _relative_difference(sa, sb))
        worst_outputs = max(worst_outputs, _relative_difference(oa, ob))
        worst_qdd = max(worst_qdd, _qdd_error(compiled, plain, q_s, qd_s))
    print(f"{case}: state {worst_state:.1e}, outputs {worst_outputs:.1e}, qdd {worst_qdd:.1e}, "
          f"moved {np.abs(plain.view('q') - Q0).max():.2f} rad")
    assert np.abs(plain.view("q") - Q0).max() > 0.3  # it moved
    if "law" in options:  # both under error control, with the same sub-steps
        assert plain.mech.substep_count == compiled.kernel.substep_count() > 2000
    assert worst_state < 1e-12
    assert worst_outputs < 1e-12
    assert worst_qdd < 1e-12


def test_non_finite_state_gives_the_same_error_on_both_paths(resources):
    """A torque slope of 1e308 overflows the step: both paths raise the same FmuError and
    leave the outputs as they were."""
    inputs = {"tau_j": np.zeros(6), "dtau_dq": np.zeros(6), "dtau_dqd": np.full(6, 1e308),
              "f_ext": np.zeros(6)}
    messages = []
    for slave in _pair(resources, {"q0": Q0, "qd0": QD0}, inputs):
        before = slave.reals.copy()
        with pytest.raises(FmuError) as error, np.errstate(over="ignore", invalid="ignore"):
            slave.do_step(0.25, 1e-3)
        messages.append(str(error.value))
        assert np.array_equal(slave.reals, before)
    assert messages[0] == messages[1]
    assert "non-finite in the step from t = 0.25 s" in messages[0]


def _chain(joint_3, flange: bool = True):
    """The robot's model rebuilt with joint 3 of type ``joint_3`` (and the flange frame)."""
    model = pinocchio_model(load_robot(), armature=True)
    chain = pin.Model()
    parent = 0
    for j in range(1, model.njoints):
        joint = joint_3 if j == 3 else pin.JointModelRZ()
        parent = chain.addJoint(parent, joint, model.jointPlacements[j], f"joint{j}")
        chain.appendBodyToJoint(parent, model.inertias[j], pin.SE3.Identity())
    if flange:
        chain.addFrame(pin.Frame("flange", parent, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    return chain


def test_a_joint_that_is_not_revolute_z_is_refused(resources):
    with pytest.raises(ValueError, match=r"joint 3 \(joint3\) is JointModelRX; expected "
                                         r"JointModelRZ"):
        mechanics_kernel.MechanicsKernel(resources["compiled"] / KERNEL, _chain(pin.JointModelRX()))


def test_a_model_without_the_flange_frame_is_refused(resources):
    with pytest.raises(mechanics_kernel.KernelError, match="no frame 'flange'"):
        mechanics_kernel.MechanicsKernel(resources["compiled"] / KERNEL,
                                         _chain(pin.JointModelRZ(), flange=False))


def test_front_end_step_is_do_step(resources):
    """The compiled step the C front end calls without Python (slave.native_step()) and its
    outputs function do what MechanicsSlave.do_step does on the same kernel: the same bits in
    every output over 200 steps, also when the inputs of the next step are set before the
    outputs are computed (they are those of the step's end, with its held inputs); a failed
    step returns its status, and native_step_failed raises do_step's error."""
    import ctypes

    inputs = {"tau_j": np.array([5.0, -20.0, 8.0, 1.0, -0.5, 0.2]), "dtau_dq": np.zeros(6),
              "dtau_dqd": np.full(6, -1000.0), "f_ext": np.array([3.0, 0, -5.0, 0, 0.5, 0])}
    make = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double)
    runs = {}
    for kind in ("native", "python"):
        slave = initialized_slave(MechanicsSlave, "mech", resources["compiled"],
                                  {"q0": Q0, "qd0": QD0}, inputs)
        outputs = [slave._refs[v.name] for v in slave.table.variables
                   if v.causality == "output"]
        address, handle, _owner, outputs_address, lazy = slave.native_step()
        native, native_outputs = make(address), ctypes.CFUNCTYPE(
            ctypes.c_int, ctypes.c_void_p)(outputs_address)
        assert set(lazy) == set(outputs) - {slave._refs[n] for n in (
            *[f"{b}[{i}]" for b in ("q", "qd") for i in range(1, 7)], "w_joint", "w_ext")}
        history = []
        for k in range(200):
            slave.view("tau_j")[:] = inputs["tau_j"] * np.cos(0.05 * k)
            if kind == "native":
                assert native(handle, k * 1e-3, 1e-3) == mechanics_kernel.OK
                slave.view("tau_j")[:] = 0.0  # the next step's inputs, set before the get
                slave.view("f_ext")[:] = 0.0
                assert native_outputs(handle) == 0
                slave.view("f_ext")[:] = inputs["f_ext"]
            else:
                slave.do_step(k * 1e-3, 1e-3)
            history.append(slave.reals[outputs].copy())
        runs[kind] = np.array(history)
        slave.view("dtau_dqd")[:] = 1e308
        with np.errstate(over="ignore", invalid="ignore"):
            if kind == "native":
                status = native(handle, 0.2, 1e-3)
                assert status == mechanics_kernel.NONFINITE
                with pytest.raises(FmuError) as error:
                    slave.native_step_failed(status, 0.2, 1e-3)
            else:
                with pytest.raises(FmuError) as error:
                    slave.do_step(0.2, 1e-3)
        runs[kind + " error"] = str(error.value)
    assert np.array_equal(runs["native"], runs["python"])
    q1 = runs["native"][:, outputs.index(slave._refs["q[1]"])]
    assert np.ptp(q1) > 1e-3  # it moved
    assert runs["native error"] == runs["python error"]
    assert "non-finite in the step from t = 0.2 s" in runs["native error"]


def test_no_compiled_step_on_the_numpy_path(resources):
    plain = initialized_slave(MechanicsSlave, "mech", resources["python"], {}, {})
    assert plain.native_step() is None
