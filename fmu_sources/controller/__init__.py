"""The controller unit: a discrete joint controller sampled every ``sample_time`` (Section 5).

At each sample instant it reads ``q_meas`` (as the motor encoders see it: quantised to
2**encoder_bits counts per motor revolution), estimates the speed by backward difference of the
samples (or takes ``qd_meas`` when ``velocity_source = measured``), evaluates the reference and
the control law of :mod:`cosim.control`, and holds ``tau_m_ref`` until the next sample. Its
outputs change only in doStep (no direct feedthrough).
"""

from __future__ import annotations

import ctypes
import functools
import weakref
from pathlib import Path

import numpy as np

from cosim.control import (FRICTION_FEEDFORWARD, MODES, ControllerModel, DifferenceVelocity,
                           Encoder, Gains, computed_torque, id_feedforward, pd_gravity)
from cosim.friction import MODELS
from cosim.robot import Friction, RobotFileError, load_robot
from cosim.excitation import HARMONICS, FourierSeries
from cosim.trajectory import Circle, CircleJointReference, eq22_torque, eq23_profile
from fmu_sources.build import UnitSpec, default_robot_file
from fmu_sources.pinocchio_common.model_arrays import model_arrays
from fmu_sources.slave import FmuError, Slave
from fmu_sources.variables import Capabilities, Table, Var, vector

N = 6
TRAJECTORIES = ("joint", "circle", "hold", "fourier")
VELOCITY_SOURCES = ("encoder_difference", "measured")
KERNEL = "controller_kernel.so"  # the compiled sample in resources/
KERNEL_SOURCE = "controller/controller.cpp"


def _variables() -> list[Var]:
    robot = load_robot(default_robot_file())
    paper = robot.paper
    ctc = paper["ctc_motion"]
    circle = paper["circle"]
    gains = paper["ctc_gains"]
    return [
        Var("robot_file", "parameter", "fixed", type="String", start="",
            description="robot file of the controller's model; empty: the packaged one"),
        Var("mode", "parameter", "fixed", type="String", start="computed_torque",
            description=f"control law: {', '.join(MODES)}"),
        Var("trajectory", "parameter", "fixed", type="String", start="joint",
            description="reference: joint (Eq. 23), circle (Eqs. 3-4 via closed-form IK), "
                        "hold (theta0), fourier (excitation series from theta0, at rest)"),
        Var("sample_time", "parameter", "fixed", start=1e-3, unit="s",
            description="controller sample period"),
        Var("encoder_bits", "parameter", "fixed", type="Integer",
            start=robot.drive.encoder_bits,
            description="motor encoder resolution, counts per revolution = 2**bits (0: ideal)"),
        Var("velocity_source", "parameter", "fixed", type="String", start="encoder_difference",
            description="encoder_difference (the paper) or measured (the qd_meas input)"),
        Var("friction_feedforward", "parameter", "fixed", type="String", start="measured",
            description="friction term of f (Eq. 32) at the measured or the reference speed, or "
                        "none"),
        Var("model_friction", "parameter", "fixed", type="String", start="coulomb_viscous",
            description=f"friction model of the controller's model: {', '.join(MODELS)}"),
        *vector("model_T_C", N, "parameter", variability="fixed", start=list(robot.friction.T_C),
                unit="N.m", description="Coulomb friction of the controller's model"),
        *vector("model_T_brk", N, "parameter", variability="fixed",
                start=list(robot.friction.T_brk), unit="N.m",
                description="breakaway friction of the controller's model (stribeck)"),
        *vector("model_w_brk", N, "parameter", variability="fixed",
                start=list(robot.friction.w_brk), unit="rad/s",
                description="breakaway velocity of the controller's model"),
        *vector("model_f_v", N, "parameter", variability="fixed", start=list(robot.friction.f_v),
                unit="N.m.s/rad", description="viscous friction of the controller's model"),
        Var("model_armature", "parameter", "fixed", type="Boolean", start=True,
            description="the controller's model includes the rotor inertia J_m n^2"),
        Var("model_payload_mass", "parameter", "fixed", start=0.0, unit="kg",
            description="payload the controller's model assumes (point mass at the flange)"),
        *vector("kp", N, "parameter", variability="tunable", start=gains["kp"], unit="1",
                description="proportional gain (1/s^2 computed torque; N*m/rad pd_gravity)"),
        *vector("kd", N, "parameter", variability="tunable", start=gains["kd"], unit="1",
                description="derivative gain (1/s computed torque; N*m*s/rad pd_gravity)"),
        *vector("theta0", N, "parameter", variability="fixed",
                start=list(np.deg2rad(ctc["theta0_deg"])), unit="rad",
                description="Eq. 23 initial angle"),
        *vector("thetar", N, "parameter", variability="fixed",
                start=list(np.deg2rad(ctc["thetar_deg"])), unit="rad",
                description="Eq. 23 displacement (Eq. 35 defaults)"),
        Var("fourier_frequency", "parameter", "fixed", start=0.1, unit="Hz",
            description="fourier: base frequency w_f / (2 pi) of the excitation series"),
        *vector("fourier_a", N * HARMONICS, "parameter", variability="fixed", start=0.0,
                unit="rad/s", description="fourier: cosine coefficients of qd, joint-major "
                                          "(joint i harmonic l at (i-1)*5 + l)"),
        *vector("fourier_b", N * HARMONICS, "parameter", variability="fixed", start=0.0,
                unit="rad/s", description="fourier: sine coefficients of qd, joint-major"),
        Var("T_motion", "parameter", "fixed", start=float(ctc["T"]), unit="s",
            description="Eq. 23 / Eq. 3 motion time"),
        *vector("circle_center", 3, "parameter", variability="fixed",
                start=list(circle["center"]), unit="m", description="Eq. 4 centre"),
        Var("circle_radius", "parameter", "fixed", start=float(circle["radius"]), unit="m"),
        *vector("circle_zyz", 3, "parameter", variability="fixed",
                start=list(np.deg2rad(circle["zyz_deg"])), unit="rad",
                description="Eq. 4 flange orientation"),
        Var("ik_branch", "parameter", "fixed", type="String", start="",
            description="closed-form IK branch 'shoulder,elbow,wrist' (e.g. front,up,noflip); "
                        "empty: the one nearest the previous sample"),
        Var("tau_amplitude", "parameter", "fixed", start=float(paper["fd_torque"]["amplitude"]),
            unit="N.m", description="Eq. 22 amplitude (open_loop_torque)"),
        Var("tau_period", "parameter", "fixed", start=float(paper["fd_torque"]["period"]),
            unit="s", description="Eq. 22 period"),
        *vector("q_meas", N, "input", unit="rad", description="measured joint angle"),
        *vector("qd_meas", N, "input", unit="rad/s",
                description="measured joint speed (used with velocity_source = measured)"),
        *vector("tau_m_ref", N, "output", unit="N.m", initial_depends=("q_meas", "qd_meas"),
                description="motor torque command (Eq. 34, after diag(1/n))"),
        *vector("tau_ref", N, "output", unit="N.m", initial_depends=("q_meas", "qd_meas"),
                description="joint torque command (before diag(1/n))"),
        *vector("q_ref", N, "output", unit="rad", description="reference angle"),
        *vector("qd_ref", N, "output", unit="rad/s", description="reference speed"),
        *vector("qdd_ref", N, "output", unit="rad/s2", description="reference acceleration"),
        *vector("err", N, "output", unit="rad", initial_depends=("q_meas",),
                description="tracking error q_ref - q_meas at the last sample"),
        *vector("qd_est", N, "output", unit="rad/s", initial_depends=("q_meas", "qd_meas"),
                description="speed estimate used by the law"),
    ]


TABLE = Table(tuple(_variables()))


def _choice(instance: str, name: str, value: str, allowed) -> str:
    if value not in allowed:
        raise FmuError(f"{instance}: unknown {name} {value!r}; expected one of "
                       f"{', '.join(allowed)}")
    return value


class Kernel:
    """ctypes binding of the compiled sample (controller/controller.cpp): the options,
    parameters and slots are laid out as the enums there (checked by count and version)."""

    ABI_VERSION = 2
    # circle and fourier: q_d, qd_d, qdd_d computed here and given to the kernel
    REFERENCES = {"joint": 0, "hold": 1, "circle": 2, "fourier": 2}
    SLOTS = ("q_meas", "qd_meas", "kp", "kd", "tau_m_ref", "tau_ref", "q_ref", "qd_ref",
             "qdd_ref", "err", "qd_est")

    def __init__(self, path: Path, slave: "ControllerSlave"):
        lib = ctypes.PyDLL(str(path))  # keeps the GIL: the kernel never waits nor calls back
        for name in ("ctl_abi_version", "ctl_option_count", "ctl_parameter_count",
                     "ctl_slot_count"):
            getattr(lib, name).restype = ctypes.c_int
        lib.ctl_new.restype = ctypes.c_void_p
        lib.ctl_new.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p,
                                ctypes.c_void_p, ctypes.c_void_p, ctypes.c_char_p,
                                ctypes.c_size_t]
        lib.ctl_start.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.ctl_sample.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double]
        lib.ctl_free.argtypes = [ctypes.c_void_p]
        lib.ctl_bind_step.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double]
        options = np.array([MODES.index(slave.mode), self.REFERENCES[slave.trajectory],
                            VELOCITY_SOURCES.index(slave.velocity_source),
                            FRICTION_FEEDFORWARD.index(slave.friction_ff),
                            MODELS.index(slave.model.friction_model)], dtype=np.intc)
        friction = slave.model.friction
        params = np.concatenate([
            [slave.Ts, slave.encoder.resolution, slave.real("T_motion"),
             slave.real("tau_amplitude"), slave.real("tau_period")],
            slave.n, slave.view("theta0"), slave.view("thetar"),
            friction.T_brk, friction.w_brk, friction.T_C, friction.f_v]).astype(float)
        slots = np.array([slave._refs[f"{base}[1]"] for base in self.SLOTS], dtype=np.intc)
        expected = (self.ABI_VERSION, len(options), len(params), len(slots))
        found = (lib.ctl_abi_version(), lib.ctl_option_count(), lib.ctl_parameter_count(),
                 lib.ctl_slot_count())
        if found != expected:
            raise FmuError(f"{path}: layout (version, options, parameters, slots) {found}, "
                           f"expected {expected}: rebuild the FMU")
        arrays = model_arrays(slave.model.model)
        error = ctypes.create_string_buffer(512)
        handle = lib.ctl_new(arrays.ctypes.data, arrays.size, options.ctypes.data,
                             params.ctypes.data, slots.ctypes.data, error, len(error))
        if not handle:
            raise FmuError(f"{slave.instance_name}: controller kernel: {error.value.decode()}")
        self._finalizer = weakref.finalize(self, lib.ctl_free, handle)
        reals = slave.reals.ctypes.data  # the slave's buffer is never reallocated
        self.start = functools.partial(lib.ctl_start, handle, reals)
        self.sample = functools.partial(lib.ctl_sample, handle, reals)  # sample(t)
        self._lib, self._handle, self._reals = lib, handle, reals

    def native_step(self, next_sample: float) -> tuple[int, int]:
        """(address of ``int ctl_do_step(void *, double t, double h)``, handle): the slave's
        do_step in C from the sample instant ``next_sample`` on, for the front end to call."""
        self._lib.ctl_bind_step(self._handle, self._reals, next_sample)
        return ctypes.cast(self._lib.ctl_do_step, ctypes.c_void_p).value, self._handle


class ControllerSlave(Slave):
    table = TABLE

    def exit_initialization_mode(self, t: float) -> None:
        name = self.instance_name
        path = self.param("robot_file") or str(self.resources / "robot.yaml")
        try:
            robot = load_robot(path)
        except RobotFileError as exc:
            raise FmuError(f"{name}: robot_file: {exc}") from None
        self.mode = _choice(name, "mode", self.param("mode"), MODES)
        self.trajectory = _choice(name, "trajectory", self.param("trajectory"), TRAJECTORIES)
        self.velocity_source = _choice(name, "velocity_source", self.param("velocity_source"),
                                       VELOCITY_SOURCES)
        self.friction_ff = _choice(name, "friction_feedforward",
                                   self.param("friction_feedforward"), FRICTION_FEEDFORWARD)
        model_friction = _choice(name, "model_friction", self.param("model_friction"), MODELS)
        self.Ts = self.real("sample_time")
        if not self.Ts > 0:
            raise FmuError(f"{name}: sample_time must be > 0 s, got {self.Ts}")
        if self.real("T_motion") <= 0:
            raise FmuError(f"{name}: T_motion must be > 0 s, got {self.real('T_motion')}")
        mass = self.real("model_payload_mass")
        if mass < 0:
            raise FmuError(f"{name}: model_payload_mass must be >= 0 kg, got {mass}")
        if mass > 0:
            robot = robot.with_payload(mass)
        self.n = robot.gear_ratio.copy()
        self.gains = Gains(self.view("kp"), self.view("kd"))
        friction = Friction(model_friction, self.view("model_T_brk").copy(),
                            self.view("model_w_brk").copy(), self.view("model_T_C").copy(),
                            self.view("model_f_v").copy())
        if np.any(friction.w_brk <= 0) or np.any(friction.T_C < 0) or np.any(friction.f_v < 0):
            raise FmuError(f"{name}: model friction needs model_w_brk > 0, model_T_C >= 0 and "
                           "model_f_v >= 0")
        self.model = ControllerModel(robot, armature=bool(self.param("model_armature")),
                                     friction_model=model_friction, friction=friction)
        bits = int(self.param("encoder_bits"))
        if not 0 <= bits <= 48:
            raise FmuError(f"{name}: encoder_bits must be in 0..48, got {bits}")
        self.encoder = Encoder(self.n, bits)
        self.reference = self._make_reference(robot)
        kernel = self.resources / KERNEL
        self.kernel = Kernel(kernel, self) if kernel.exists() else None
        if self.kernel:
            self.kernel.start()  # its own DifferenceVelocity, from q_meas now
            self._sample = self._sample_compiled
        else:
            q_enc = self.encoder.joint_angle(self.view("q_meas"))
            self.velocity = DifferenceVelocity(q_enc, self.Ts)
        self.next_sample = t
        self._sample(t)

    def _make_reference(self, robot):
        theta0, thetar = self.view("theta0").copy(), self.view("thetar").copy()
        T = self.real("T_motion")
        if self.trajectory == "joint":
            return lambda t: eq23_profile(t, theta0, thetar, T)
        if self.trajectory == "hold":
            zero = np.zeros(N)
            return lambda t: (theta0, zero, zero)
        if self.trajectory == "fourier":
            return self._fourier_series(theta0)
        circle = Circle(self.view("circle_center").copy(), self.real("circle_radius"),
                        self.view("circle_zyz").copy(), T)
        branch = self.param("ik_branch")
        branch = tuple(s.strip() for s in branch.split(",")) if branch else None
        reference = CircleJointReference(robot, circle, q_seed=self.view("q_meas").copy(),
                                         branch=branch)
        try:
            reference(0.0)
        except ValueError as exc:
            raise FmuError(f"{self.instance_name}: {exc}") from None
        return reference

    def _fourier_series(self, theta0: np.ndarray) -> FourierSeries:
        """The excitation series of the parameters, written so that it starts at rest at theta0
        (cosim.excitation: the first harmonic is the one the coefficients' sums fix)."""
        f = self.real("fourier_frequency")
        if not f > 0:
            raise FmuError(f"{self.instance_name}: fourier_frequency must be > 0 Hz, got {f}")
        a = self.view("fourier_a").reshape(N, HARMONICS).copy()
        b = self.view("fourier_b").reshape(N, HARMONICS).copy()
        l = np.arange(1, HARMONICS + 1)
        for name, residue in (("fourier_a", a.sum(axis=1)), ("fourier_b", (l * b).sum(axis=1))):
            bad = np.flatnonzero(np.abs(residue) > 1e-9)
            if bad.size:
                raise FmuError(f"{self.instance_name}: {name} of joint {bad[0] + 1} does not "
                               f"start at rest (sum {'' if name == 'fourier_a' else 'l * '}"
                               f"{name[-1]}_l = {residue[bad[0]]:.3g}, expected 0)")
        return FourierSeries(2.0 * np.pi * f, theta0, a, b)

    def _sample_compiled(self, t: float) -> None:
        """:meth:`_sample` in one call of the compiled kernel (the circle's IK stays here)."""
        if self.trajectory in ("circle", "fourier"):
            try:
                self.view("q_ref")[:], self.view("qd_ref")[:], self.view("qdd_ref")[:] = \
                    self.reference(t)
            except ValueError as exc:
                raise FmuError(f"{self.instance_name}: {exc}") from None
        self.kernel.sample(t)
        self.next_sample = t + self.Ts

    def _sample(self, t: float) -> None:
        """One controller period starting at t: read the inputs, compute, hold the outputs."""
        q = self.encoder.joint_angle(self.view("q_meas"))
        qd_diff = self.velocity.update(q)
        qd = self.view("qd_meas").copy() if self.velocity_source == "measured" else qd_diff
        try:
            q_d, qd_d, qdd_d = self.reference(t)
        except ValueError as exc:
            raise FmuError(f"{self.instance_name}: {exc}") from None
        tau = self._law(t, q, qd, q_d, qd_d, qdd_d)
        self.view("tau_ref")[:] = tau
        self.view("tau_m_ref")[:] = tau / self.n  # Eq. 34's diag(1/n)
        self.view("q_ref")[:] = q_d
        self.view("qd_ref")[:] = qd_d
        self.view("qdd_ref")[:] = qdd_d
        self.view("err")[:] = q_d - q
        self.view("qd_est")[:] = qd
        self.next_sample = t + self.Ts

    def _law(self, t, q, qd, q_d, qd_d, qdd_d) -> np.ndarray:
        gains = self.gains  # views: tunable gains take effect at the next sample
        if self.mode == "open_loop_torque":
            return eq22_torque(t, self.real("tau_amplitude"), self.real("tau_period"))
        if self.mode == "id_feedforward":
            return id_feedforward(self.model, q_d, qd_d, qdd_d,
                                  friction=self.friction_ff != "none")
        if self.mode == "pd_gravity":
            return pd_gravity(self.model, gains, q, qd, q_d, qd_d)
        speed = {"none": None, "measured": qd, "reference": qd_d}[self.friction_ff]
        return computed_torque(self.model, gains, q, qd, q_d, qd_d, qdd_d, speed)

    def native_step(self):
        """The compiled do_step for the front end (fmu_sources/slave.py), or None: without the
        kernel, and for the circle and the Fourier series, whose references are computed here
        at each sample (the circle's closed-form IK; cosim.excitation.FourierSeries)."""
        if not self.kernel or self.trajectory in ("circle", "fourier"):
            return None
        return (*self.kernel.native_step(self.next_sample), self.kernel)

    def do_step(self, t: float, h: float) -> None:
        # samples fall at t0 + k*Ts; a step may cover several (or none) of them
        end = t + h
        tolerance = 1e-9 * self.Ts
        while self.next_sample < end - tolerance:
            if self.next_sample < t - tolerance:  # a master stepping past samples: catch up
                self.next_sample = t
            self._sample(self.next_sample)


def unit_spec() -> UnitSpec:
    return UnitSpec(
        name="controller", table=TABLE, slave="fmu_sources.controller:ControllerSlave",
        description="discrete joint controller: computed torque (Eq. 34), inverse-dynamics "
                    "feed-forward, PD+gravity or the Eq. 22 open-loop torques; Eq. 23 or "
                    "circle references; encoder quantisation and differenced speed",
        default_step=1e-3, capabilities=Capabilities(can_handle_variable_step=True),
        resource_files={"robot.yaml": default_robot_file()},
        resource_libraries={KERNEL: (KERNEL_SOURCE,)})
