import numpy as np
import pinocchio as pin
import pytest

from rac.errors import ArgumentError, ShapeError, TrajectoryError
from rac.task.trajectories import Circle, Fixed, Line, MinimumJerk, PosePath, minimum_jerk_law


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


def test_invalid_paths():
    with pytest.raises(ArgumentError, match="radius"):
        Circle((0, 0), -0.1, 1.0)
    with pytest.raises(ArgumentError, match="plane"):
        Circle((0, 0, 0), 0.1, 1.0, plane=((1, 0, 0), (1, 0, 0)))
    with pytest.raises(ArgumentError, match="Line duration must be a finite number > 0"):
        Line((0, 0), (1, 1), 0.0)
    with pytest.raises(ShapeError, match="shapes"):
        MinimumJerk((0, 0), (1, 1, 1), 1.0)
    with pytest.raises(ShapeError, match="3-D samples"):
        PosePath(Circle((0, 0), 0.1, 1.0), np.eye(3))
    with pytest.raises(TrajectoryError, match="rotation matrix"):
        PosePath(Line((0, 0, 0), (1, 0, 0), 1.0), 2 * np.eye(3))
    with pytest.raises(TrajectoryError, match="rotation_duration"):
        PosePath(Line((0, 0, 0), (1, 0, 0), 1.0), np.eye(3), goal_rotation=pin.exp3(np.array([0, 0, 1.0])))
    with pytest.raises(TrajectoryError, match="half turn"):
        PosePath(Line((0, 0, 0), (1, 0, 0), 1.0), np.eye(3), pin.exp3(np.array([0, 0, np.pi])), 1.0)


def test_line_endpoints_and_speed():
    ln = Line((0.0, 1.0, 0.0), (0.3, 1.4, 0.0), 2.0)
    np.testing.assert_allclose(ln.sample(0.0)[0], (0.0, 1.0, 0.0))
    np.testing.assert_allclose(ln.sample(1.0)[0], (0.15, 1.2, 0.0))
    np.testing.assert_allclose(ln.sample(2.5)[0], (0.3, 1.4, 0.0))
    assert np.linalg.norm(ln.sample(0.5)[1]) == pytest.approx(0.25)  # 0.5 m in 2 s
    assert not ln.sample(2.5)[1].any()


def test_minimum_jerk_law_rests_at_both_ends():
    for t in (0.0, 2.0, 3.0):
        s, sd, sdd = minimum_jerk_law(t, 2.0)
        assert s == (0.0 if t == 0.0 else 1.0) and sd == 0.0 and sdd == 0.0
    assert minimum_jerk_law(1.0, 2.0) == pytest.approx((0.5, 30 * 0.0625 / 2.0, 0.0))  # peak speed 15/8 / T


def test_pose_path_orientation():
    R0 = pin.rpy.rpyToMatrix(0.1, -0.2, 0.3)
    R1 = pin.rpy.rpyToMatrix(1.0, 0.5, -0.8)
    pos = MinimumJerk((0.3, 0.0, 0.5), (0.5, 0.1, 0.3), 2.0)
    fixed = PosePath.hold(pos, pin.SE3(R0, np.zeros(3)))
    M, twist, _ = fixed.sample(1.3)
    np.testing.assert_allclose(M.rotation, R0, atol=1e-15)
    np.testing.assert_allclose(M.translation, pos.sample(1.3)[0])
    assert not twist[3:].any()
    slerp = PosePath(pos, R0, goal_rotation=R1, rotation_duration=1.5)
    np.testing.assert_allclose(slerp.sample(0.0)[0].rotation, R0, atol=1e-12)
    np.testing.assert_allclose(slerp.sample(1.5)[0].rotation, R1, atol=1e-12)
    np.testing.assert_allclose(slerp.sample(4.0)[0].rotation, R1, atol=1e-12)
    # one fixed world axis: every ω_d is parallel to log(R1 R0ᵀ)
    axis = pin.log3(R1 @ R0.T)
    for t in (0.2, 0.7, 1.1):
        w = slerp.sample(t)[1][3:]
        np.testing.assert_allclose(np.cross(w, axis), 0.0, atol=1e-12)
        assert w @ axis > 0


def test_panda_tracks_a_slerped_pose_path(panda):
    """The 6-D pose task (r = 1) on Panda, 20% off in θ̂(0) and with a 0.5 kg payload it does
    not know, follows a 0.1 m minimum-jerk line from 5 mm off while the hand turns by 0.62 rad:
    after 1 s both the position and the orientation errors stay below 0.05 mm / 0.1 mrad."""
    from rac import AdaptiveController, PaperWeighting, PinocchioPlant, PinocchioRegressor, Pose, Quadratic, simulate

    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    task = Pose(panda, "panda_hand_tcp")
    M0 = task.value(q0)
    R1 = pin.exp3(np.array([0.3, -0.4, 0.35])) @ M0.rotation
    p0 = M0.translation + [0.0, 0.0, 0.005]  # start 5 mm off the target
    path = PosePath(MinimumJerk(tuple(p0), tuple(p0 + [0.05, 0.08, -0.03]), 2.0), M0, goal_rotation=R1,
                    rotation_duration=2.0)
    reg = PinocchioRegressor(panda)
    ctrl = AdaptiveController(task, path, reg, K_r=100 * panda.mass_matrix(q0), Gamma_inv=0.02, gamma=10.0,
                              lam=-1.0, objective=Quadratic(q0, 1.0), weighting=PaperWeighting(),
                              theta_hat0=0.8 * reg.parameters_of(panda))
    res = simulate(ctrl, PinocchioPlant(panda, payload_mass=0.5, payload_frame="panda_hand_tcp"), q0,
                   duration=3.0, output_period=5e-3)
    e_pos, e_rot = np.linalg.norm(res.e[:, :3], axis=1), np.linalg.norm(res.e[:, 3:], axis=1)
    assert e_pos[0] == pytest.approx(0.005, rel=1e-6)
    late = res.t >= 1.0
    assert e_pos[late].max() < 5e-5 and e_rot[late].max() < 1e-4  # m, rad
    assert e_pos[-1] < 1e-6 and e_rot[-1] < 1e-6
    # the hand really turned by the requested 0.6 rad: x_d's orientation was reached
    R_end = task.value(res.q[-1]).rotation
    assert np.linalg.norm(pin.log3(R_end @ R1.T)) < 1e-3
    assert np.linalg.norm(pin.log3(R_end @ M0.rotation.T)) == pytest.approx(np.linalg.norm([0.3, -0.4, 0.35]), abs=2e-3)
