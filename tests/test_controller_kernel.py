"""The controller unit's compiled sample (fmu_sources/controller/controller.cpp) against
its Python reference (cosim.control, cosim.trajectory, cosim.friction through
ControllerSlave._sample): two implementations of Eq. 34, the ID feed-forward, PD + gravity,
Eq. 22, the Eq. 23 / circle references, the friction models of Eqs. 24-26, encoder
quantisation and the differenced speed must give the same outputs to rounding, sample by
sample, on the same inputs.
"""

from __future__ import annotations

import ctypes
import itertools
import shutil

import numpy as np
import pytest

from fmu_helpers import initialized_slave, kernel_resources
from fmu_sources.build import HERE, default_robot_file
from fmu_sources.controller import KERNEL, KERNEL_SOURCE, ControllerSlave
from fmu_sources.slave import FmuError

TS = 1e-3
T_MOTION = 0.25  # s: short, so a run covers rest, the whole motion and rest again
STEPS = 300


@pytest.fixture(scope="module")
def resources(tmp_path_factory):
    """Two resource folders: "compiled" with the kernel, "python" without."""
    return kernel_resources(tmp_path_factory.mktemp("controller_kernel"),
                            [HERE / KERNEL_SOURCE], KERNEL)


def _slave(folder, parameters: dict, q_start) -> ControllerSlave:
    return initialized_slave(ControllerSlave, "ctl", folder, parameters, {"q_meas": q_start})


def _plant(k: int, q_ref, qd_ref):
    """A plant that lags the reference and wobbles: errors of ~1e-3 rad, speeds that cross
    zero (where the friction models bend hardest)."""
    phase = 0.37 * k + np.arange(6)
    return q_ref + 2e-3 * np.sin(phase), 0.9 * qd_ref + 0.02 * np.cos(1.3 * phase)


def _run_both(resources, parameters: dict, steps: int = STEPS, retune_at: int | None = None):
    """Drive the compiled and the Python slave with the same inputs; returns the two histories
    of every Real variable, (steps, n_reals) each."""
    params = {"T_motion": T_MOTION, "sample_time": TS, **parameters}
    probe = _slave(resources["python"], params, _slave(resources["python"], {}, 0.0).view("theta0"))
    start = probe.view("q_ref").copy()  # the plant starts on the reference (circle: its IK)
    histories = {}
    for kind in ("compiled", "python"):
        slave = _slave(resources[kind], params, start)
        assert (slave.kernel is not None) == (kind == "compiled")
        history = []
        for k in range(steps):
            if k == retune_at:  # tunable gains take effect at the next sample
                slave.view("kp")[:] *= 1.5
                slave.view("kd")[:] *= 0.5
            q_meas, qd_meas = _plant(k, slave.view("q_ref"), slave.view("qd_ref"))
            slave.view("q_meas")[:], slave.view("qd_meas")[:] = q_meas, qd_meas
            slave.do_step(k * TS, TS)
            history.append(slave.reals.copy())
        histories[kind] = np.array(history)
    return histories["compiled"], histories["python"]


OUTPUTS = ("tau_m_ref", "tau_ref", "q_ref", "qd_ref", "qdd_ref", "err", "qd_est")


def _assert_same(compiled, python):
    """Each output to 1e-12 of its own largest value over the run (and at least 1e-12 in its
    unit); everything else (inputs, parameters) identical."""
    probe = ControllerSlave("probe", str(default_robot_file().parent))
    outputs = np.zeros(compiled.shape[1], dtype=bool)
    for base in OUTPUTS:
        first = probe._refs[f"{base}[1]"]
        columns = slice(first, first + 6)
        outputs[columns] = True
        scale = max(1.0, float(np.abs(python[:, columns]).max()))
        gap = float(np.abs(compiled[:, columns] - python[:, columns]).max())
        assert gap <= 1e-12 * scale, f"{base}: compiled vs Python {gap:.3g} (scale {scale:.3g})"
    assert np.array_equal(compiled[:, ~outputs], python[:, ~outputs])


MODES = ("computed_torque", "id_feedforward", "pd_gravity", "open_loop_torque")
FEEDFORWARD = ("none", "measured", "reference")
PD_GAINS = {"kp": 800.0, "kd": 40.0}  # N*m/rad, N*m*s/rad for pd_gravity


def _varied(index: int) -> dict:
    """The other options, cycled so every value meets several modes."""
    return {"encoder_bits": (0, 20)[index % 2],
            "velocity_source": ("encoder_difference", "measured")[index // 2 % 2],
            "model_friction": ("coulomb_viscous", "stribeck", "none")[index % 3],
            "model_armature": (True, False)[index // 3 % 2],
            "model_payload_mass": (0.0, 3.0)[index // 4 % 2]}


@pytest.mark.parametrize("index, mode, feedforward",
                         [(i, m, f) for i, (m, f) in
                          enumerate(itertools.product(MODES, FEEDFORWARD))])
def test_compiled_sample_equals_python(resources, index, mode, feedforward):
    parameters = {"mode": mode, "friction_feedforward": feedforward, **_varied(index)}
    if mode == "pd_gravity":
        parameters.update(PD_GAINS)
    _assert_same(*_run_both(resources, parameters, retune_at=STEPS // 3))


@pytest.mark.parametrize("model_friction", ["none", "coulomb_viscous", "stribeck"])
@pytest.mark.parametrize("bits", [0, 20])
def test_computed_torque_friction_and_encoder(resources, model_friction, bits):
    """Eq. 34 with every friction model at the measured speed, ideal and 20-bit encoders
    (the differenced speed of a quantised angle is the roughest input the friction sees)."""
    _assert_same(*_run_both(resources, {"mode": "computed_torque", "encoder_bits": bits,
                                        "model_friction": model_friction,
                                        "friction_feedforward": "measured"}))


@pytest.mark.parametrize("armature, payload", [(True, 0.0), (False, 0.0), (True, 5.0),
                                               (False, 5.0)])
def test_model_detuning(resources, armature, payload):
    """The controller's own model (payload merged into link 6, armature on/off) rebuilt in C++
    from model_arrays gives the Python model's M(q), c, g."""
    _assert_same(*_run_both(resources, {"mode": "computed_torque", "model_armature": armature,
                                        "model_payload_mass": payload,
                                        "friction_feedforward": "reference"}))


@pytest.mark.parametrize("trajectory", ["hold", "circle"])
def test_references(resources, trajectory):
    """theta0 held, and the circle (closed-form IK in Python, handed to the kernel)."""
    steps = 60 if trajectory == "circle" else STEPS
    compiled, python = _run_both(resources, {"mode": "computed_torque", "trajectory": trajectory,
                                             "encoder_bits": 20}, steps=steps)
    _assert_same(compiled, python)


def test_several_samples_per_step(resources):
    """A 5 ms communication step over a 1 ms controller: five samples inside one doStep."""
    outputs = {}
    for kind in ("compiled", "python"):
        slave = _slave(resources[kind], {"T_motion": T_MOTION, "encoder_bits": 20},
                       _slave(resources["python"], {}, 0.0).view("theta0"))
        history = []
        for k in range(40):
            slave.view("q_meas")[:] = slave.view("q_ref") + 1e-3 * np.sin(k + np.arange(6))
            slave.do_step(k * 5e-3, 5e-3)
            history.append(slave.reals.copy())
        outputs[kind] = np.array(history)
    _assert_same(outputs["compiled"], outputs["python"])


def test_bad_model_arrays_are_reported(resources):
    """ctl_new refuses a model array whose length does not match its joint count."""
    lib = ctypes.CDLL(str(resources["compiled"] / KERNEL))
    lib.ctl_new.restype = ctypes.c_void_p
    lib.ctl_new.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_void_p,
                            ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t]
    arrays = np.zeros(10)
    arrays[0] = 6.0
    options = np.zeros(lib.ctl_option_count(), dtype=np.intc)
    params = np.ones(lib.ctl_parameter_count())
    slots = np.zeros(lib.ctl_slot_count(), dtype=np.intc)
    error = ctypes.create_string_buffer(512)
    handle = lib.ctl_new(arrays.ctypes.data, arrays.size, options.ctypes.data,
                         params.ctypes.data, slots.ctypes.data, error, len(error))
    assert not handle
    assert "6 joints in 10 doubles" in error.value.decode()


def test_stale_kernel_layout_is_an_error(resources, tmp_path, monkeypatch):
    """A kernel built from other sources (layout version differs) is refused by name."""
    folder = tmp_path / "res"
    shutil.copytree(resources["compiled"], folder)
    monkeypatch.setattr("fmu_sources.controller.Kernel.ABI_VERSION", 99)
    with pytest.raises(FmuError, match="rebuild the FMU"):
        _slave(folder, {}, np.zeros(6))


def _native_do_step(slave: ControllerSlave):
    """The compiled do_step the C front end calls (slave.native_step()), as a Python callable."""
    address, handle, _owner = slave.native_step()
    step = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double)(
        address)
    return lambda t, h: step(handle, t, h)


def test_front_end_step_takes_the_samples_do_step_takes(resources):
    """The compiled do_step (no Python per step) against ControllerSlave.do_step on the same
    kernel: steps of 5 ms (five samples each), 0.4 ms (a sample every 2-3 steps), 1 ms from a
    start between samples, and a master that skips 7 ms (the catch-up); the same bits."""
    schedule = ([(k * 5e-3, 5e-3) for k in range(8)] + [(0.04 + k * 4e-4, 4e-4) for k in range(20)]
                + [(0.0483 + k * 1e-3, 1e-3) for k in range(5)] + [(0.0603, 1e-3), (0.0613, 2e-3)])
    histories = {}
    for kind in ("native", "python"):
        slave = _slave(resources["compiled"], {"T_motion": T_MOTION, "encoder_bits": 20},
                       _slave(resources["python"], {}, 0.0).view("theta0"))
        step = _native_do_step(slave) if kind == "native" else slave.do_step
        history = []
        for k, (t, h) in enumerate(schedule):
            slave.view("q_meas")[:] = slave.view("q_ref") + 1e-3 * np.sin(k + np.arange(6))
            assert not step(t, h)
            history.append(slave.reals.copy())
        histories[kind] = np.array(history)
    assert np.array_equal(histories["native"], histories["python"])
    probe = _slave(resources["python"], {}, 0.0)
    tau = histories["native"][:, probe._refs["tau_ref[1]"]]
    changed = np.count_nonzero(np.diff(tau))
    assert 10 < changed < len(schedule) - 5  # steps with samples, and 0.4 ms ones without


def test_no_compiled_step_without_the_kernel_or_for_the_circle(resources):
    """The Python path (no kernel) and the circle (its IK runs in Python per sample) keep
    do_step: native_step() is None."""
    start = _slave(resources["python"], {}, 0.0).view("theta0")
    assert _slave(resources["python"], {}, start).native_step() is None
    circle = _slave(resources["python"], {"trajectory": "circle"}, start).view("q_ref").copy()
    assert _slave(resources["compiled"], {"trajectory": "circle"}, circle).native_step() is None
    assert _slave(resources["compiled"], {}, start).native_step() is not None
