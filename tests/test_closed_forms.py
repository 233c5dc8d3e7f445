"""The units against closed forms written from the paper's equations and from libraries, not
from this project's code (a port shares its source's bugs; these do not).

Stribeck friction (Eqs. 25-26), T(w) = sqrt(2e) (T_brk - T_C) exp(-(w/w_St)^2) w/w_St
+ T_C tanh(w/w_Coul) + f w, w_St = sqrt(2) w_brk, w_Coul = w_brk/10, has closed forms:
- at w = w_brk the bump peaks: sqrt(2e) exp(-1/2) / sqrt(2) = 1, so
  T(w_brk) = (T_brk - T_C) + T_C tanh(10) + f w_brk and dT/dw(w_brk) = T_C (1 - tanh(10)^2) /
  w_Coul + f (the bump's slope is zero at its peak);
- at w = 0: T = 0 and dT/dw = sqrt(2e) (T_brk - T_C) / w_St + T_C / w_Coul + f;
- far out (w = 100 w_brk): the bump has decayed (e^-5000) and T = T_C + f w.
Both the Python law and the rigid drivetrain FMU (C) are checked; the FMU outputs tau_j = n tau_m - T_f(qd) and its slope dtau_dqd = -T_f'.

Rotor armature (Eq. 28): the mechanics with ``armature`` adds J_m n^2 to the diagonal of M(q).
From rest under tau = g(q) + tau_1 e_1, qdd = (M + diag(J_m n^2))^-1 e_1 tau_1; M and g come
from Pinocchio reading the unit's own URDF, J_m and n from the robot file's text.
"""

from __future__ import annotations

import math
import zipfile

import numpy as np
import pinocchio as pin
import pytest
from ruamel.yaml import YAML

from cosim.friction import stribeck
from cosim.robot import default_robot_path
from fmu_sources import drivetrain, mechanics
from tests.fmu_helpers import Driven, build_fmus

EPS = np.finfo(float).eps
ROBOT = YAML(typ="safe").load(default_robot_path().read_text())
FRICTION = ROBOT["friction"]
T_BRK, W_BRK = FRICTION["breakaway_torque"], FRICTION["breakaway_velocity"]
T_C, F_V = FRICTION["coulomb_torque"], FRICTION["viscous_coefficient"]
W_ST, W_COUL = math.sqrt(2.0) * W_BRK, W_BRK / 10.0  # Eq. 26
N = np.array(ROBOT["gear_ratios"], dtype=float)
J_M = np.array(ROBOT["motors"]["rotor_inertia"], dtype=float)

CASES = {  # joint speed -> (friction torque, its slope), from the closed forms above
    "breakaway": (
        W_BRK,
        T_BRK - T_C + T_C * math.tanh(10.0) + F_V * W_BRK,
        T_C * (1.0 - math.tanh(10.0) ** 2) / W_COUL + F_V,
    ),
    "rest": (0.0, 0.0, math.sqrt(2.0 * math.e) * (T_BRK - T_C) / W_ST + T_C / W_COUL + F_V),
    "sliding": (100 * W_BRK, T_C + F_V * 100 * W_BRK, F_V),
}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_fmus(
        tmp_path_factory.mktemp("fmus"), [drivetrain.unit_spec(), mechanics.unit_spec()]
    )


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_rigid_drivetrain_has_the_stribeck_closed_form(fmus, case, sign):
    w, friction, slope = CASES[case]
    unit = Driven(
        fmus / "drivetrain.fmu",
        parameters={"friction_model": "stribeck"},
        inputs={"tau_m": 0.0, "q": 0.0, "qd": sign * w},
    )
    try:
        unit.step(1e-3)
        # measured: torque exact, slope 6.7e-15 N m s/rad off (1 - tanh^2 cancels); bounds
        # a few ulp of the ~13 N m torque, and 7x the slope's measured error
        np.testing.assert_allclose(
            unit.get("tau_j"), np.full(6, -sign * friction), rtol=4 * EPS, atol=1e-14
        )
        np.testing.assert_allclose(
            unit.get("dtau_dqd"), np.full(6, -slope), rtol=4 * EPS, atol=5e-14
        )
    finally:
        unit.close()


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_python_stribeck_law_has_the_closed_form(case, sign):
    w, friction, slope = CASES[case]
    tau, dtau = stribeck(sign * w, T_BRK, W_BRK, T_C, F_V)
    assert tau == pytest.approx(sign * friction, rel=4 * EPS, abs=1e-14)  # as the FMU's
    assert dtau == pytest.approx(slope, rel=4 * EPS, abs=5e-14)


def _urdf_model(fmu):
    with zipfile.ZipFile(fmu) as archive:
        return pin.buildModelFromXML(archive.read("resources/robot.urdf").decode())


@pytest.mark.parametrize("joint", [0, 5])
def test_the_armature_adds_the_reflected_rotor_inertia(fmus, joint):
    model = _urdf_model(fmus / "mechanics.fmu")
    data = model.createData()
    q0 = np.array([0.3, -0.6, 0.9, 0.4, -0.7, 0.2])
    M = pin.crba(model, data, q0)
    M = np.triu(M) + np.triu(M, 1).T
    g = pin.computeGeneralizedGravity(model, data, q0)
    tau = g.copy()
    tau[joint] += 1.0
    h = 1e-7  # from rest: the speed-dependent terms stay ~h, so qdd(h) = qdd(0) + O(h)
    for armature, inertia in ((False, M), (True, M + np.diag(J_M * N**2))):
        unit = Driven(
            fmus / "mechanics.fmu",
            parameters={"armature": armature, "q0": q0},
            inputs={"tau_j": tau, "dtau_dq": 0.0, "dtau_dqd": 0.0, "f_ext": 0.0},
        )
        try:
            unit.step(h)
            expected = np.linalg.solve(inertia, np.eye(6)[joint])
            # measured: 6e-14 of the largest element at most; bound 1e-12 (16x), far below
            # the armature's effect (it raises M_jj by 26 % on joint 1 and 16x on joint 6)
            np.testing.assert_allclose(
                unit.get("qdd"), expected, rtol=0, atol=1e-12 * np.abs(expected).max()
            )
        finally:
            unit.close()
