"""The mechanics unit in Python: the numpy reference path of the native FMU.

:class:`MechanicsSlave` is the unit of :mod:`fmu_sources.mechanics` (its table) on
:class:`cosim.mechanics.Mechanics` (Pinocchio's Python bindings and numpy, no compiled kernel
of ours), the arm from the robot parameters (:func:`fmu_sources.robot_parameters.
robot_from_values`). The tests drive it in-process next to the native FMU on the same inputs
and hold the two together.
"""

from __future__ import annotations

import math

import numpy as np

from cosim.kinematics import rotation_to_zyz
from cosim.mechanics import FrictionLaw, Interface, Mechanics, StepFailed
from cosim.robot import load_robot
from fmu_sources.mechanics import TABLE, N
from fmu_sources.robot_parameters import robot_from_values
from fmu_sources.slave import FmuError, Slave

FRICTION_LAW = ("friction_T_brk", "friction_w_brk", "friction_T_C", "friction_f_v")


def _body_problem(body, may_be_empty: bool) -> str:
    """Why a body's inertia cannot be a real body's ("" when it can), as
    fmu_sources/native/robot_model.hpp body_problem says it."""
    if may_be_empty and not body.inertia.any():
        return "" if body.mass >= 0 else "mass must be >= 0 kg"
    if not body.mass > 0:
        return "mass must be > 0 kg"
    moments = np.linalg.eigvalsh(body.inertia)  # ascending
    if not moments[0] > 0:
        return "inertia is not positive definite"
    if moments[0] + moments[1] < moments[2] - 1e-12 * moments[2]:
        return "inertia breaks the triangle inequality"
    return ""


def robot_problem(robot) -> str:
    """The first problem of the robot parameters' bodies ("" when none), naming the body."""
    for k, link in enumerate(robot.links, start=1):
        if why := _body_problem(link, may_be_empty=False):
            return f"link{k}: {why}"
    why = _body_problem(robot.payload, may_be_empty=True)
    return f"payload: {why}" if why else ""


class MechanicsSlave(Slave):
    table = TABLE

    def exit_initialization_mode(self, t: float) -> None:
        robot = robot_from_values(self.view, load_robot())
        problem = robot_problem(robot)
        if problem:
            raise FmuError(f"{self.instance_name}: {problem}")
        self.solver = self.choice("solver")
        self.substeps = int(self.param("substeps"))
        if self.substeps < 1:
            raise FmuError(f"{self.instance_name}: substeps must be >= 1, got {self.substeps}")
        self.tolerance = self.real("tolerance")
        if not self.tolerance >= 0:
            raise FmuError(f"{self.instance_name}: tolerance must be >= 0, got {self.tolerance}")
        self.mech = Mechanics(robot, armature=bool(self.param("armature")))
        first, last = self._refs["link1_pos[1]"], self._refs[f"link{N}_quat[4]"]
        self._poses = self.reals[first : last + 1]  # link<k>_pos, link<k>_quat are contiguous
        if len(self._poses) != 7 * N:
            raise FmuError("internal: link pose outputs are not contiguous")
        self._energy_refs = [
            self._refs[n] for n in ("e_kin", "e_rotor", "e_pot", "w_joint", "w_ext")
        ]
        self.q = self.view("q0").copy()
        self.qd = self.view("qd0").copy()
        self.w_joint = self.w_ext = 0.0
        qdd = self.mech.begin(self.q, self.qd, self._inputs(), self.solver, self.tolerance)
        self._publish(self.q, self.qd, qdd)

    def _inputs(self) -> Interface:
        # views, not copies: the inputs cannot change while a step runs
        law = FrictionLaw(*(self.view(name) for name in FRICTION_LAW))
        # linearised about the drivetrain's point when it hands it over, else the state's
        given = self.real("lin_given") >= 0.5
        q_s, qd_s = (self.view("q_lin"), self.view("qd_lin")) if given else (self.q, self.qd)
        return Interface(
            self.view("tau_j"),
            self.view("dtau_dq"),
            self.view("dtau_dqd"),
            self.view("f_ext"),
            q_s,
            qd_s,
            law,
        )

    def do_step(self, t: float, h: float) -> None:
        u = self._inputs()
        try:
            q, qd, qdd = self.mech.step(
                self.q, self.qd, u, h, self.solver, self.substeps, self.tolerance
            )
        except StepFailed as exc:
            raise FmuError(
                f"{self.instance_name}: the step from t = {t:.9g} s (h = {h:g} s) "
                f"cannot meet its tolerance: {exc}"
            ) from None
        if not math.isfinite(q.sum() + qd.sum()):
            raise FmuError(
                f"{self.instance_name}: the state became non-finite in the step "
                f"from t = {t:.9g} s (h = {h:g} s)"
            )
        # work of the interface torque and of the wrench, trapezoidal over the step
        self.w_joint += 0.5 * h * (u.tau_j.dot(self.qd) + u.torque(q, qd).dot(qd))
        if u.has_wrench:
            p_start = self.mech.generalized_wrench(self.q, u.f_ext).dot(self.qd)
            p_end = self.mech.generalized_wrench(q, u.f_ext).dot(qd)
            self.w_ext += 0.5 * h * (p_start + p_end)
        self.q, self.qd = q, qd
        self._publish(q, qd, qdd)

    def _publish(self, q, qd, qdd) -> None:
        self.view("q")[:] = q
        self.view("qd")[:] = qd
        self.view("qdd")[:] = qdd
        self._poses[:] = self.mech.link_poses(q)
        T = self.mech.flange_pose()  # uses the kinematics just computed by link_poses
        self.view("ee_pos")[:] = T.translation
        self.view("ee_zyz")[:] = rotation_to_zyz(T.rotation, check=False)
        self.reals[self._energy_refs] = (*self.mech.energies(q, qd), self.w_joint, self.w_ext)
