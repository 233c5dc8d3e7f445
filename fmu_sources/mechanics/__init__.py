"""The mechanics unit: Pinocchio rigid-body dynamics of the arm (docs/architecture.md, Units).

Inputs ``tau_j``, ``dtau_dq``, ``dtau_dqd`` (the drivetrain's torque and its slopes, held over
the step and applied as a linearisation about the state at the step's start), optionally the
drivetrain's joint friction law ``friction_T_brk``, ``friction_w_brk``, ``friction_T_C``,
``friction_f_v`` (evaluated inside the step; 0 = none, the start values) and ``f_ext``
(flange wrench in base axes). Integrates with :class:`cosim.mechanics.Mechanics` (a Rosenbrock
method implicit in the slopes). No output depends directly on an input: the state changes only
in doStep, which is what lets a master order the units.

The FMU carries the whole step compiled (``mechanics/mechanics.cpp`` on Pinocchio's C++
library, one call per step); without it in resources/ the same step runs in numpy (the
reference path the tests compare it with).
"""

from __future__ import annotations

import math

import numpy as np

from cosim.kinematics import rotation_to_zyz
from cosim.mechanics import SOLVERS, FrictionLaw, Interface, Mechanics, StepUnderflow
from cosim.robot import Inertial, RobotFileError, load_robot, merge_inertials
from cosim.urdf import to_urdf
from fmu_sources.mechanics import kernel as mechanics_kernel
from fmu_sources.build import UnitSpec, default_robot_file
from fmu_sources.slave import FmuError, Slave
from fmu_sources.variables import Capabilities, Table, Var, vector

N = 6
DEFAULT_STEP = 1e-3
KERNEL = "mechanics_kernel.so"  # the compiled step in resources/


def _variables() -> list[Var]:
    v = [
        Var("robot_file", "parameter", "fixed", type="String", start="",
            description="robot file; empty: the robot.yaml in this FMU's resources"),
        Var("armature", "parameter", "fixed", type="Boolean", start=True,
            description="add the reflected rotor inertia J_m*n^2 (rigid gear); off for the "
                        "elastic drivetrain, which owns the rotor"),
        Var("payload_mass", "parameter", "fixed", start=0.0, unit="kg",
            description="point-mass payload at the flange (adds to the robot file's payload)"),
        *vector("payload_com", 3, "parameter", variability="fixed", start=0.0, unit="m",
                description="payload centre of mass in flange frame"),
        *vector("q0", N, "parameter", variability="fixed", unit="rad",
                description="initial joint angle"),
        *vector("qd0", N, "parameter", variability="fixed", unit="rad/s",
                description="initial joint speed"),
        Var("solver", "parameter", "fixed", type="String", start="ros34pw2",
            description="internal integrator: ros34pw2 (3rd order, L-stable), ros2 (2nd "
                        "order, L-stable) or linear_implicit_euler (1st order)"),
        Var("substeps", "parameter", "fixed", type="Integer", start=1,
            description="internal sub-steps per communication step (without a friction law)"),
        Var("tolerance", "parameter", "fixed", start=2e-3, unit="Hz",
            description="with a friction law handed over: error tolerance of the adaptive "
                        "RODAS3 sub-steps per second of communication step (x h: rad, "
                        "rad/s per sub-step relative to 1 + |x|); 0: fixed sub-steps"),
        *vector("tau_j", N, "input", unit="N.m", description="joint torque from the drivetrain"),
        *vector("dtau_dq", N, "input", unit="N.m/rad", description="d tau_j / d q"),
        *vector("dtau_dqd", N, "input", unit="N.m.s/rad", description="d tau_j / d qd"),
        *vector("friction_T_brk", N, "input", unit="N.m",
                description="the drivetrain's joint friction law in tau_j: breakaway torque"),
        *vector("friction_w_brk", N, "input", unit="rad/s",
                description="its breakaway speed (Eq. 26); 0: no friction law handed over"),
        *vector("friction_T_C", N, "input", unit="N.m", description="its Coulomb torque"),
        *vector("friction_f_v", N, "input", unit="N.m.s/rad",
                description="its viscous coefficient"),
        *[Var(f"f_ext[{i + 1}]", "input", start=0.0, unit=u,
              description=f"flange {kind} {axis} (base axes)")
          for i, (u, kind, axis) in enumerate([("N", "force", "x"), ("N", "force", "y"),
                                               ("N", "force", "z"), ("N.m", "moment", "x"),
                                               ("N.m", "moment", "y"), ("N.m", "moment", "z")])],
        *vector("q", N, "output", unit="rad", description="joint angle",
                initial_depends=("q0[{i}]",)),
        *vector("qd", N, "output", unit="rad/s", description="joint speed",
                initial_depends=("qd0[{i}]",)),
        *vector("qdd", N, "output", unit="rad/s2", description="joint acceleration",
                initial_depends=("q0", "qd0", "tau_j", "f_ext")),
        *vector("ee_pos", 3, "output", unit="m", description="flange position (base frame)",
                initial_depends=("q0",)),
        *vector("ee_zyz", 3, "output", unit="rad", description="flange ZYZ Euler angles",
                initial_depends=("q0",)),
    ]
    for link in range(1, N + 1):
        v += vector(f"link{link}_pos", 3, "output", unit="m", initial_depends=("q0",),
                    description=f"origin of DH frame {link} (base frame)")
        v += vector(f"link{link}_quat", 4, "output", unit="1", initial_depends=("q0",),
                    description=f"orientation of DH frame {link}, quaternion x y z w")
    v += [Var("e_kin", "output", unit="J", description="kinetic energy of the links",
              initial_depends=("q0", "qd0")),
          Var("e_rotor", "output", unit="J", description="kinetic energy of the rotors "
              "(armature)", initial_depends=("qd0",)),
          Var("e_pot", "output", unit="J", description="potential energy",
              initial_depends=("q0",)),
          Var("w_joint", "output", unit="J", description="work done by tau_j since t=0"),
          Var("w_ext", "output", unit="J", description="work done by f_ext since t=0")]
    return v


TABLE = Table(tuple(_variables()))


class MechanicsSlave(Slave):
    table = TABLE

    def exit_initialization_mode(self, t: float) -> None:
        path = self.param("robot_file") or str(self.resources / "robot.yaml")
        try:
            robot = load_robot(path)
        except RobotFileError as exc:
            raise FmuError(f"{self.instance_name}: robot_file: {exc}") from None
        mass = self.real("payload_mass")
        if mass < 0:
            raise FmuError(f"{self.instance_name}: payload_mass must be >= 0 kg, got {mass}")
        if mass > 0:
            base = robot.payload
            point = Inertial(mass, self.view("payload_com").copy(), np.zeros((3, 3)))
            robot = robot.with_payload(**_as_kwargs(merge_inertials(base, point)
                                                    if base.mass > 0 else point))
        self.solver = self.param("solver")
        if self.solver not in SOLVERS:
            raise FmuError(f"{self.instance_name}: unknown solver {self.solver!r}; expected "
                           f"one of {', '.join(SOLVERS)}")
        self.substeps = int(self.param("substeps"))
        if self.substeps < 1:
            raise FmuError(f"{self.instance_name}: substeps must be >= 1, got {self.substeps}")
        self.tolerance = self.real("tolerance")
        if not self.tolerance >= 0:
            raise FmuError(f"{self.instance_name}: tolerance must be >= 0, got "
                           f"{self.tolerance}")
        self.mech = Mechanics(robot, armature=bool(self.param("armature")))
        first, last = self._refs["link1_pos[1]"], self._refs[f"link{N}_quat[4]"]
        self._poses = self.reals[first:last + 1]  # link<k>_pos, link<k>_quat are contiguous
        if len(self._poses) != 7 * N:
            raise FmuError("internal: link pose outputs are not contiguous")
        self._energy_refs = [self._refs[n] for n in ("e_kin", "e_rotor", "e_pot", "w_joint",
                                                     "w_ext")]
        self.q = self.view("q0").copy()
        self.qd = self.view("qd0").copy()
        self.w_joint = self.w_ext = 0.0
        self.kernel = self._load_kernel(self.resources / KERNEL)
        if self.kernel:
            self.kernel.start(self.q, self.qd)
            return
        self._publish(self.q, self.qd, self.mech.acceleration(self.q, self.qd, self._inputs()))

    def _load_kernel(self, path):
        """The compiled step bound to this slave's Real array, or None without the library."""
        if not path.exists():
            return None
        try:
            kernel = mechanics_kernel.MechanicsKernel(path, self.mech.model)
        except (mechanics_kernel.KernelError, ValueError) as exc:
            raise FmuError(f"{self.instance_name}: {exc}") from None
        offsets = [self._refs[name if name in self._refs else f"{name}[1]"]
                   for name in mechanics_kernel.VARIABLES]
        kernel.bind(self.reals, offsets, self.solver, self.substeps)
        kernel.set_tolerance(self.tolerance)
        return kernel

    def _inputs(self) -> Interface:
        # views, not copies: the inputs cannot change while a step runs
        law = FrictionLaw(*(self.view(name) for name in mechanics_kernel.FRICTION_LAW))
        return Interface(self.view("tau_j"), self.view("dtau_dq"), self.view("dtau_dqd"),
                         self.view("f_ext"), self.q, self.qd, law)

    def native_step(self):
        """The compiled step for the front end to call without Python, with the outputs it
        computes when they are read (fmu_sources/slave.py), or None (the numpy path)."""
        if not self.kernel:
            return None
        step, handle, outputs = self.kernel.native_step()
        derived = [self._refs[v.name] for v in self.table.variables
                   if v.causality == "output" and v.base_name not in mechanics_kernel.STEP_OUTPUTS]
        return step, handle, self.kernel, outputs, derived

    def native_step_failed(self, status: int, t: float, h: float) -> None:
        self._step_failed(status, t, h)

    def do_step(self, t: float, h: float) -> None:
        if self.kernel:
            status = self.kernel.step(h)
            if status:
                self._step_failed(status, t, h)
            return
        u = self._inputs()
        try:
            q, qd, qdd = self.mech.step(self.q, self.qd, u, h, self.solver, self.substeps,
                                        self.tolerance)
        except StepUnderflow:
            self._step_failed(mechanics_kernel.STEP_UNDERFLOW, t, h)
        if not math.isfinite(q.sum() + qd.sum()):
            self._step_failed(mechanics_kernel.NONFINITE, t, h)
        # work of the interface torque and of the wrench, trapezoidal over the step
        self.w_joint += 0.5 * h * (u.tau_j.dot(self.qd) + u.torque(q, qd).dot(qd))
        if u.has_wrench:
            p_start = self.mech.generalized_wrench(self.q, u.f_ext).dot(self.qd)
            p_end = self.mech.generalized_wrench(q, u.f_ext).dot(qd)
            self.w_ext += 0.5 * h * (p_start + p_end)
        self.q, self.qd = q, qd
        self._publish(q, qd, qdd)

    def _step_failed(self, status: int, t: float, h: float):
        what = {mechanics_kernel.NONFINITE: "the state became non-finite",
                mechanics_kernel.SINGULAR: "singular Rosenbrock stage matrix",
                mechanics_kernel.STEP_UNDERFLOW: "the error control of the sub-steps asked "
                                                 "for a sub-step below 1e-12 of the step"}.get(
                    status, f"mechanics kernel status {status}")
        raise FmuError(f"{self.instance_name}: {what} in the step from t = {t:.9g} s "
                       f"(h = {h:g} s)")

    def _publish(self, q, qd, qdd) -> None:
        self.view("q")[:] = q
        self.view("qd")[:] = qd
        self.view("qdd")[:] = qdd
        self._poses[:] = self.mech.link_poses(q)
        T = self.mech.flange_pose()  # uses the kinematics just computed by link_poses
        self.view("ee_pos")[:] = T.translation
        self.view("ee_zyz")[:] = rotation_to_zyz(T.rotation, check=False)
        self.reals[self._energy_refs] = (*self.mech.energies(q, qd), self.w_joint, self.w_ext)


def _as_kwargs(inertial) -> dict:
    return {"mass": inertial.mass, "com": inertial.com, "inertia": inertial.inertia}


def unit_spec() -> UnitSpec:
    robot_file = default_robot_file()
    return UnitSpec(
        name="mechanics", table=TABLE, slave="fmu_sources.mechanics:MechanicsSlave",
        description="6-DOF arm rigid-body dynamics (Pinocchio), implicit in the drivetrain's "
                    "torque slopes",
        default_step=DEFAULT_STEP,
        capabilities=Capabilities(can_handle_variable_step=True),
        resource_files={"robot.yaml": robot_file},
        resource_texts={"robot.urdf": to_urdf(load_robot(robot_file))},
        resource_libraries={KERNEL: mechanics_kernel.SOURCES})
