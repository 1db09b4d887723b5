import numpy as np
import pinocchio as pin
import pytest

from rac.trajectories import Circle, Fixed, MinimumJerk


@pytest.mark.parametrize("traj", [
    Circle((0.63, 0.19), 0.2, 5.0),
    Circle.through((0.83, 0.19), 0.2, 5.0, start_angle=1.0, clockwise=True),
    Circle((0.1, 0.2, 0.3), 0.1, 2.0, plane=((1, 0, 0), (0, 0, 1))),
    MinimumJerk((0.0, 0.0, 0.0), (0.2, -0.1, 0.3), 2.0),
])
def test_derivatives_are_consistent(traj):
    eps = 1e-6
    for t in (0.1, 0.9, 1.7):
        x, xd, xdd = traj.sample(t)
        xp, xdp, _ = traj.sample(t + eps)
        xm, xdm, _ = traj.sample(t - eps)
        np.testing.assert_allclose(xd, (xp - xm) / (2 * eps), atol=1e-7)
        np.testing.assert_allclose(xdd, (xdp - xdm) / (2 * eps), atol=1e-6)


def test_circle_through_point():
    c = Circle.through((0.83, 0.19), 0.2, 5.0)
    np.testing.assert_allclose(c.sample(0.0)[0], (0.83, 0.19), atol=1e-15)
    np.testing.assert_allclose(c.center, (0.63, 0.19))
    np.testing.assert_allclose(c.sample(5.0)[0], (0.83, 0.19), atol=1e-12)  # one lap per period
    x = np.array([c.sample(t)[0] for t in np.linspace(0, 5, 50)])
    np.testing.assert_allclose(np.linalg.norm(x - c.center, axis=1), 0.2, atol=1e-12)
    assert c.sample(0.1)[1][1] > 0  # counter-clockwise from angle 0 moves +y


def test_minimum_jerk_endpoints():
    mj = MinimumJerk((0, 0), (1, 2), 2.0)
    np.testing.assert_allclose(mj.sample(0.0)[0], (0, 0))
    np.testing.assert_allclose(mj.sample(2.0)[0], (1, 2))
    np.testing.assert_allclose(mj.sample(3.0)[1], 0.0)


def test_fixed_pose_target():
    M = pin.SE3.Random()
    x, xd, xdd = Fixed(M).sample(1.0)
    assert x is M and xd.shape == (6,) and not xdd.any()


def test_invalid_circle():
    with pytest.raises(ValueError):
        Circle((0, 0), -0.1, 1.0)
    with pytest.raises(ValueError):
        Circle((0, 0, 0), 0.1, 1.0, plane=((1, 0, 0), (1, 0, 0)))
