"""Niemeyer and Slotine's scheme (section 6.5): q̈_r is the derivative of q̇_r, τ and â̇ as stated, V̇ = −sᵀK_D s."""

import numpy as np
import pytest
from helpers import rpr_config

from rac import GainError, NiemeyerSlotineController, PinocchioPlant, RPRRegressor, ShapeError
from rac.robot.regressor import PinocchioRegressor
from rac.task.tasks import PlanarPosition, Position
from rac.task.trajectories import Circle


def _rpr_ctrl(rpr, **kw):
    args = dict(K_D=50.0, P=5.0, Lambda=10.0, lambda_s=5.0)
    args.update(kw)
    return NiemeyerSlotineController(PlanarPosition(rpr, "ee"), Circle.through((0.83, 0.19), 0.2, 5.0),
                                     RPRRegressor(), **args)


def _panda_ctrl(panda):
    task = Position(panda, "panda_hand_tcp")
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    x0 = task.value(q0)
    traj = Circle(center=tuple(x0 - [0.1, 0, 0]), radius=0.1, period=4.0)
    return NiemeyerSlotineController(task, traj, PinocchioRegressor(panda), K_D=10.0, P=1.0,
                                     Lambda=np.diag([3.0, 4.0, 5.0]), lambda_s=2.0), q0


def _check_qr_ddot(ctrl, q0, qd0, qdd0):
    """q̈_r at (t, q(t), q̇(t)) equals a central difference of q̇_r along q(t) = q0 + q̇0 t + ½ q̈0 t²."""
    eps = 1e-6
    for t in (0.0, 0.6, 1.9):
        def qr_dot(s):
            q = q0 + qd0 * s + 0.5 * qdd0 * s**2
            return ctrl.reference(s, q, qd0 + qdd0 * s)[0]

        q, qd = q0 + qd0 * t + 0.5 * qdd0 * t**2, qd0 + qdd0 * t
        exact = ctrl.reference(t, q, qd)[1]
        fd = (qr_dot(t + eps) - qr_dot(t - eps)) / (2 * eps)
        np.testing.assert_allclose(exact, fd, atol=1e-6 * max(1.0, np.abs(fd).max()))


@pytest.mark.parametrize("sign", ["usual", "printed"])
def test_qr_ddot_is_the_derivative_of_qr_dot_rpr(rpr, rng, sign):
    ctrl = _rpr_ctrl(rpr, error_sign=sign)
    _check_qr_ddot(ctrl, np.array([0.7, 0.4, -0.7]), rng.standard_normal(3) * 0.3, rng.standard_normal(3) * 0.2)


def test_qr_ddot_is_the_derivative_of_qr_dot_panda(panda, rng):
    ctrl, q0 = _panda_ctrl(panda)
    _check_qr_ddot(ctrl, q0, rng.standard_normal(7) * 0.2, rng.standard_normal(7) * 0.1)


def test_qr_ddot_equals_the_printed_form(rpr, rng):
    """q̈_r = J⁺(ẍ_r − J̇q̇_r) + P_J(Ψ̇ + J̇ᵀ(J⁺)ᵀ(q̇_r − Ψ)) as section 6.5 prints it."""
    ctrl = _rpr_ctrl(rpr)
    for _ in range(5):
        q, qd = rpr_config(rng), rng.standard_normal(3)
        t = rng.uniform(0, 5)
        qr_dot, qr_ddot, xr_dot, xr_ddot, psi, st, _ = ctrl.reference(t, q, qd)
        J, Jd = st.J, st.Jdot
        Jp = J.T @ np.linalg.inv(J @ J.T)
        P = np.eye(3) - Jp @ J
        psi_dot = -5.0 * qd  # Ψ = −λ_s q
        printed = Jp @ (xr_ddot - Jd @ qr_dot) + P @ (psi_dot + Jd.T @ Jp.T @ (qr_dot - psi))
        np.testing.assert_allclose(qr_ddot, printed, atol=1e-10)
        np.testing.assert_allclose(psi, -5.0 * q)


@pytest.mark.parametrize("sign, s", [("usual", 1.0), ("printed", -1.0)])
def test_task_reference_velocity(rpr, rng, sign, s):
    """J q̇_r = ẋ_r = ẋ_d − sΛ(x − x_d): the null-space term does not move the end effector."""
    ctrl = _rpr_ctrl(rpr, error_sign=sign, Lambda=np.diag([3.0, 7.0]))
    q, qd = rpr_config(rng), rng.standard_normal(3)
    qr_dot, _, xr_dot, _, _, st, e = ctrl.reference(1.3, q, qd)
    xd_dot = ctrl.trajectory.sample(1.3)[1]
    np.testing.assert_allclose(xr_dot, xd_dot - s * np.diag([3.0, 7.0]) @ e, atol=1e-12)
    np.testing.assert_allclose(st.J @ qr_dot, xr_dot, atol=1e-10)


def test_torque_and_adaptation_law(rpr, rng):
    """With â = a: τ = D q̈_r + C q̇_r − K_D s (Pinocchio's D and C); â̇ = −P Yᵀ s."""
    ctrl = _rpr_ctrl(rpr, K_D=np.diag([40.0, 50.0, 60.0]), P=np.diag([1.0, 2.0, 3.0, 4.0, 5.0]))
    a = RPRRegressor().parameters_of()
    for _ in range(5):
        q, qd = rpr_config(rng), rng.standard_normal(3)
        out = ctrl.evaluate(0.8, q, qd, a)
        D, C = rpr.mass_matrix(q), rpr.coriolis_matrix(q, qd)
        s = qd - out.qr_dot
        np.testing.assert_allclose(out.tau, D @ out.qr_ddot + C @ out.qr_dot - ctrl.K_D @ s, atol=1e-9)
        np.testing.assert_allclose(out.theta_hat_dot, -ctrl.P @ out.Y.T @ s, atol=1e-12)
    assert not _rpr_ctrl(rpr, adapt=False).evaluate(0.8, q, qd, a).theta_hat_dot.any()


def test_lyapunov_derivative(rpr, rng):
    """V = ½sᵀDs + ½ãᵀP⁻¹ã has V̇ = −sᵀK_D s along the closed loop (V̇ from its definition)."""
    ctrl = _rpr_ctrl(rpr, P=np.diag([5.0, 4.0, 3.0, 2.0, 1.0]))
    plant = PinocchioPlant(rpr)
    a = RPRRegressor().parameters_of()
    for _ in range(5):
        q, qd, ah = rpr_config(rng), rng.standard_normal(3), a + rng.standard_normal(5)
        out = ctrl.evaluate(2.1, q, qd, ah)
        qdd = plant.acceleration(2.1, q, qd, out.tau)
        D, C = rpr.mass_matrix(q), rpr.coriolis_matrix(q, qd)
        s, sdot = out.s, qdd - out.qr_ddot
        Vdot = s @ D @ sdot + 0.5 * s @ (C + C.T) @ s + (ah - a) @ np.linalg.inv(ctrl.P) @ out.theta_hat_dot
        assert Vdot == pytest.approx(-s @ ctrl.K_D @ s, rel=1e-8, abs=1e-8)
        V = ctrl.lyapunov(out, D, ah, a)
        assert V == pytest.approx(0.5 * s @ D @ s + 0.5 * (ah - a) @ np.linalg.inv(ctrl.P) @ (ah - a))


@pytest.mark.parametrize("kw, word", [({"error_sign": "flipped"}, "error_sign"), ({"lambda_s": 0.0}, "lambda_s"),
                                      ({"K_D": -1.0}, "K_D"), ({"Lambda": np.eye(3)}, "Lambda")])
def test_bad_settings_are_refused(rpr, kw, word):
    with pytest.raises((GainError, ShapeError), match=word):
        _rpr_ctrl(rpr, **kw)


def test_pose_task_is_refused(panda):
    from rac.controllers.niemeyer_slotine import UnsupportedTaskError
    from rac.task.tasks import Pose

    with pytest.raises(UnsupportedTaskError, match="Pose"):
        NiemeyerSlotineController(Pose(panda, "panda_hand_tcp"), None, PinocchioRegressor(panda), K_D=1.0, P=1.0,
                                  Lambda=1.0, lambda_s=1.0)


def test_sampled_loop_tracks(rpr):
    """The scheme runs through the Controller interface's step() in a 1 kHz sampled loop too."""
    from rac import simulate_sampled
    from rac.robot.rpr import from_paper

    ctrl = _rpr_ctrl(rpr)
    res = simulate_sampled(ctrl, PinocchioPlant(rpr), from_paper(np.array([0.3, 0.7, -0.7])), duration=1.0,
                           dt=1e-3)
    assert np.linalg.norm(res.e, axis=1)[-100:].max() < 0.02 and ctrl.theta_hat.any()
