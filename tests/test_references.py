import numpy as np

from rac.controllers.references import compute_references, reference_velocity
from rac.controllers.weighting import PaperWeighting
from rac.task.objectives import Quadratic, paper_objective
from rac.task.tasks import PlanarPosition, Position
from rac.task.trajectories import Circle


def _refs(task, traj, obj, wfun, t, q, qd, gamma=3.0, lam=-0.7):
    x_d, xd_dot, xd_ddot = traj.sample(t)
    st = task.evaluate(q, qd)
    e, edot = task.error(st, x_d), task.error_rate(st, x_d, xd_dot)
    return compute_references(st, e, edot, xd_dot, xd_ddot, qd, obj.gradient(q), obj.hessian(q),
                              gamma, lam, wfun.ratio(t))


def _check_vdot(task, traj, obj, q0, qd0, qdd0, rng):
    """v(t, q(t)) along a smooth joint path: v̇ matches a central difference, and a = v̇ - (q̇ - v) ẇ/w."""
    w = PaperWeighting()
    eps = 1e-6
    for t in (0.0, 0.7, 2.3):
        q = q0 + qd0 * t + 0.5 * qdd0 * t**2
        qd = qd0 + qdd0 * t

        def v_at(s):
            qs = q0 + qd0 * s + 0.5 * qdd0 * s**2
            return _refs(task, traj, obj, w, s, qs, qd0 + qdd0 * s).v

        r = _refs(task, traj, obj, w, t, q, qd)
        fd = (v_at(t + eps) - v_at(t - eps)) / (2 * eps)
        np.testing.assert_allclose(r.vdot, fd, atol=2e-6 * max(1.0, np.abs(fd).max()))
        np.testing.assert_allclose(r.a, r.vdot - (qd - r.v) * w.ratio(t), atol=1e-12)
        # eq. (28) in its plain form
        x_d, xd_dot, _ = traj.sample(t)
        st = task.evaluate(q, qd)
        v28 = reference_velocity(st.J, task.error(st, x_d), xd_dot, obj.gradient(q), 3.0, -0.7)
        np.testing.assert_allclose(r.v, v28, atol=1e-12)


def test_a_is_derivative_of_v_rpr(rpr, rng):
    task = PlanarPosition(rpr, "ee")
    traj = Circle.through((0.83, 0.19), 0.2, 5.0)
    _check_vdot(task, traj, paper_objective(), np.array([0.7, 0.4, -0.7]), rng.standard_normal(3) * 0.3,
                rng.standard_normal(3) * 0.1, rng)


def test_a_is_derivative_of_v_panda(panda, rng):
    task = Position(panda, "panda_hand_tcp")
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    x0 = task.value(q0)
    traj = Circle(center=tuple(x0 - [0.1, 0, 0]), radius=0.1, period=4.0)
    W = rng.standard_normal((7, 7))
    obj = Quadratic(q0 + 0.1, W @ W.T + np.eye(7))
    _check_vdot(task, traj, obj, q0, rng.standard_normal(7) * 0.2, rng.standard_normal(7) * 0.1, rng)


def test_null_space_term_does_not_move_end_effector(rpr):
    """J v = ẋ_d - γ e whatever H is (J P_J = 0)."""
    task = PlanarPosition(rpr, "ee")
    traj = Circle.through((0.83, 0.19), 0.2, 5.0)
    q = np.array([0.7, 0.3, -0.7])
    x_d, xd_dot, _ = traj.sample(0.3)
    st = task.evaluate(q, np.zeros(3))
    e = task.error(st, x_d)
    for lam in (-1.0, -10.0, 5.0):
        v = reference_velocity(st.J, e, xd_dot, paper_objective().gradient(q), 10.0, lam)
        np.testing.assert_allclose(st.J @ v, xd_dot - 10.0 * e, atol=1e-12)
