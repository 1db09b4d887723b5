import numpy as np
import pinocchio as pin
import pytest
from helpers import rpr_config

from rac.errors import NotRedundantError, ShapeError, UnknownFrameError
from rac.task.tasks import PlanarPosition, Pose, Position, make_task

EPS = 1e-6


def _fd_jacobian(task, q):
    n = q.size
    cols = []
    for i in range(n):
        d = np.zeros(n)
        d[i] = EPS
        cols.append((task.value(q + d) - task.value(q - d)) / (2 * EPS))
    return np.array(cols).T


def _fd_jdot(task, q, qd):
    Jp = task.evaluate(q + EPS * qd, qd).J
    Jm = task.evaluate(q - EPS * qd, qd).J
    return (Jp - Jm) / (2 * EPS)


@pytest.mark.parametrize("kind", ["planar", "position"])
def test_position_jacobians_against_finite_differences(kind, panda, rng):
    task = make_task(kind, panda, "panda_hand_tcp")
    for _ in range(5):
        q = panda.random_configuration(rng, margin=0.05)
        qd = rng.standard_normal(7)
        st = task.evaluate(q, qd)
        np.testing.assert_allclose(st.J, _fd_jacobian(task, q), atol=1e-7)
        np.testing.assert_allclose(st.Jdot, _fd_jdot(task, q, qd), atol=1e-6)
        np.testing.assert_allclose(st.xdot, st.J @ qd, atol=1e-12)


def test_rpr_planar_jacobian_is_papers(rpr, rng):
    task = PlanarPosition(rpr, "ee")
    for _ in range(5):
        q = rpr_config(rng)
        phi1, r1, phi2 = q
        s1, c1, s12, c12 = np.sin(phi1), np.cos(phi1), np.sin(phi1 + phi2), np.cos(phi1 + phi2)
        r2 = 0.6
        # section 6.1, columns (r1, φ1, φ2) -> rac order (φ1, r1, φ2)
        Jp = np.array([[c1, -r1 * s1 - r2 * s12, -r2 * s12], [s1, r1 * c1 + r2 * c12, r2 * c12]])
        np.testing.assert_allclose(task.evaluate(q, np.zeros(3)).J, Jp[:, [1, 0, 2]], atol=1e-12)
        qd = rng.standard_normal(3)
        np.testing.assert_allclose(task.evaluate(q, qd).Jdot, _fd_jdot(task, q, qd), atol=1e-6)


def test_pose_jacobian_and_error_rate(panda, rng):
    task = Pose(panda, "panda_hand_tcp")
    q = panda.random_configuration(rng, margin=0.05)
    qd = rng.standard_normal(7)
    st = task.evaluate(q, qd)
    np.testing.assert_allclose(st.Jdot, _fd_jdot(task, q, qd), atol=1e-6)
    # a moving desired pose: R_d(t) = exp(ω_d t) R0, p_d(t) = p0 + ṗ_d t
    R0 = pin.exp3(rng.standard_normal(3) * 0.3) @ st.rotation
    p0 = st.x + 0.05
    wd, pd = rng.standard_normal(3), rng.standard_normal(3)

    def target(t):
        return pin.SE3(pin.exp3(wd * t) @ R0, p0 + pd * t)

    def err(t):
        s = task.evaluate(q + t * qd, qd)
        return task.error(s, target(t))

    fd = (err(EPS) - err(-EPS)) / (2 * EPS)
    edot = task.error_rate(st, target(0.0), np.concatenate([pd, wd]))
    np.testing.assert_allclose(edot, fd, atol=1e-6)
    # the world-frame rotation error: R = exp(e_R) R_d
    e = task.error(st, target(0.0))
    np.testing.assert_allclose(pin.exp3(e[3:]) @ R0, st.rotation, atol=1e-12)


def test_not_redundant(rpr, panda):
    with pytest.raises(NotRedundantError, match="m = 3 but rpr has n = 3"):
        Position(rpr, "ee")
    with pytest.raises(NotRedundantError):
        Pose(rpr, "ee")
    Pose(panda, "panda_hand_tcp")  # 6 < 7


def test_unknown_task_frame(rpr):
    with pytest.raises(UnknownFrameError):
        PlanarPosition(rpr, "tool0")


def test_bad_target_shape(rpr):
    task = PlanarPosition(rpr, "ee")
    with pytest.raises(ShapeError, match="x_d must have shape"):
        task.check_target(np.zeros(3), np.zeros(2), np.zeros(2))
