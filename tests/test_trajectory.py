"""Reference signals: analytic derivatives agree with finite differences; end conditions."""

import numpy as np

from cosim.robot import load_robot
from cosim.trajectory import Circle, eq22_torque, eq23_profile, sine_blend


def _central(fn, t, h=1e-6):
    return (fn(t + h) - fn(t - h)) / (2 * h)


def test_sine_blend_rest_to_rest():
    b, db, ddb = sine_blend(np.array([-1.0, 0.0, 2.0, 3.0]), 2.0)
    assert np.allclose(b, [0, 0, 1, 1]) and not db.any() and np.allclose(ddb, 0, atol=1e-15)
    t = np.linspace(0.05, 1.95, 40)
    b, db, ddb = sine_blend(t, 2.0)
    assert np.allclose(db, _central(lambda x: sine_blend(x, 2.0)[0], t), atol=1e-8)
    assert np.allclose(ddb, _central(lambda x: sine_blend(x, 2.0)[1], t), atol=1e-7)


def test_eq23_reaches_thetar_with_zero_velocity():
    thetar = np.deg2rad([90, -90, 30, -90, 90, 90])  # Eq. 35
    q, qd, qdd = eq23_profile(2.0, np.zeros(6), thetar, 2.0)
    assert np.allclose(q, thetar) and not qd.any()
    q1, qd1, _ = eq23_profile(1.0, np.zeros(6), thetar, 2.0)
    assert np.allclose(q1, thetar / 2)  # symmetric profile: half way at T/2
    assert np.allclose(qd1, 2 * thetar / 2.0)  # peak speed 2 theta_r / T


def test_eq22_torque():
    assert np.allclose(eq22_torque(0.5), 5.0) and np.allclose(eq22_torque(1.5), -5.0)


def test_circle_eq4():
    circle = Circle.from_paper(load_robot().paper)
    for t in np.linspace(0.0, 2.0, 21):
        p, v, a = circle.position(t)
        assert np.isclose(np.linalg.norm(p[:2] - circle.center[:2]), 0.1) and p[2] == 0.5
    assert np.allclose(circle.position(2.0)[0], circle.position(0.0)[0])  # closed
    t = np.linspace(0.1, 1.9, 7)
    for ti in t:
        assert np.allclose(
            circle.position(ti)[1], _central(lambda x: circle.position(x)[0], ti), atol=1e-7
        )
        assert np.allclose(
            circle.position(ti)[2], _central(lambda x: circle.position(x)[1], ti), atol=1e-6
        )
