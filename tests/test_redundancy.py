import numpy as np
import pytest
from helpers import rpr_config

from rac.errors import SingularJacobianError
from rac.robot.rpr import paper_null_vector
from rac.task.redundancy import null_space_basis, redundancy
from rac.task.tasks import PlanarPosition, Pose, Position


def _check_identities(J, N):
    n = J.shape[1]
    R = redundancy(J)
    np.testing.assert_allclose(J @ R.P, 0, atol=1e-12)                     # eq. (3)
    np.testing.assert_allclose(J @ R.J_pinv, np.eye(J.shape[0]), atol=1e-12)
    np.testing.assert_allclose(J @ N, 0, atol=1e-12)                       # eq. (4)
    np.testing.assert_allclose(N.T @ R.J_pinv, 0, atol=1e-12)
    np.testing.assert_allclose(N.T @ R.P, N.T, atol=1e-12)
    np.testing.assert_allclose(N.T @ N, np.eye(N.shape[1]), atol=1e-12)
    np.testing.assert_allclose(N @ N.T, R.P, atol=1e-12)
    np.testing.assert_allclose(R.P @ R.P, R.P, atol=1e-12)
    inv = np.linalg.inv(np.vstack([J, N.T]))                               # eq. (5)
    np.testing.assert_allclose(inv, np.hstack([R.J_pinv, N]), atol=1e-10)
    assert R.P.shape == (n, n)


def test_identities_rpr(rpr, rng):
    task = PlanarPosition(rpr, "ee")
    for _ in range(20):
        J = task.evaluate(rpr_config(rng), np.zeros(3)).J
        _check_identities(J, null_space_basis(J))


@pytest.mark.parametrize("task_cls", [Position, Pose])
def test_identities_panda(task_cls, panda, rng):
    task = task_cls(panda, "panda_hand_tcp")
    for _ in range(10):
        J = task.evaluate(panda.random_configuration(rng, margin=0.05), np.zeros(7)).J
        _check_identities(J, null_space_basis(J))


def test_rpr_null_vector_is_eq56(rpr, rng):
    """N_J is eq. (56) normalised, with a fixed sign."""
    task = PlanarPosition(rpr, "ee")
    signs = []
    for _ in range(20):
        q = rpr_config(rng)
        N = null_space_basis(task.evaluate(q, np.zeros(3)).J)[:, 0]
        n56 = paper_null_vector(q)
        np.testing.assert_allclose(abs(N @ n56), np.linalg.norm(n56), rtol=1e-12)
        signs.append(np.sign(N @ n56))
    assert len(set(signs)) == 1


def test_null_basis_continuous_along_path(panda, rng):
    """With `previous`, an r > 1 basis changes by O(step) between samples."""
    task = Position(panda, "panda_hand_tcp")
    q = panda.random_configuration(rng, margin=0.1)
    dq = rng.standard_normal(7) * 1e-3
    N = null_space_basis(task.evaluate(q, np.zeros(7)).J)
    for k in range(50):
        N_new = null_space_basis(task.evaluate(q + (k + 1) * dq, np.zeros(7)).J, previous=N)
        assert np.abs(N_new - N).max() < 0.05
        N = N_new


def test_derivatives_against_finite_differences(panda, rng):
    task = Position(panda, "panda_hand_tcp")
    eps = 1e-6
    for _ in range(5):
        q = panda.random_configuration(rng, margin=0.05)
        qd = rng.standard_normal(7)
        st = task.evaluate(q, qd)
        R = redundancy(st.J, st.Jdot)
        Rp = redundancy(task.evaluate(q + eps * qd, qd).J)
        Rm = redundancy(task.evaluate(q - eps * qd, qd).J)
        np.testing.assert_allclose(R.J_pinv_dot, (Rp.J_pinv - Rm.J_pinv) / (2 * eps), atol=1e-6)
        np.testing.assert_allclose(R.P_dot, (Rp.P - Rm.P) / (2 * eps), atol=1e-6)


def test_singular_jacobian_raises(rpr):
    """r1 = 0 with φ2 = π/2 is singular (section 6.1): raise, never NaN."""
    task = PlanarPosition(rpr, "ee")
    J = task.evaluate(np.array([0.3, 0.0, np.pi / 2]), np.zeros(3)).J
    with pytest.raises(SingularJacobianError, match="singular"):
        redundancy(J)
    with pytest.raises(SingularJacobianError):
        redundancy(np.zeros((2, 3)))
    with pytest.raises(SingularJacobianError):
        redundancy(np.array([[1.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0]]))  # 3x3 path


# -- damped mode ------------------------------------------------------------------------------
from rac.controllers.references import compute_references  # noqa: E402
from rac.controllers.weighting import PaperWeighting  # noqa: E402
from rac.errors import GainError  # noqa: E402
from rac.task.objectives import Quadratic  # noqa: E402
from rac.task.redundancy import Damping, damped_pseudo_inverse, pseudo_inverse  # noqa: E402
from rac.task.trajectories import Line  # noqa: E402

DAMPING = Damping(threshold=0.1, max_damping=0.05)


def test_damping_schedule_is_c1_and_bounded():
    d = DAMPING
    eps2 = d.threshold**2
    assert d.schedule(eps2) == (0.0, 0.0) and d.schedule(2 * eps2) == (0.0, 0.0)
    assert d.schedule(0.0)[0] == pytest.approx(d.max_damping**2)
    for mu in (0.1 * eps2, 0.5 * eps2, 0.99 * eps2):  # dλ²/dμ is the derivative of λ²
        h = 1e-9
        fd = (d.schedule(mu + h)[0] - d.schedule(mu - h)[0]) / (2 * h)
        assert d.schedule(mu)[1] == pytest.approx(fd, rel=1e-6)
    assert abs(d.schedule(eps2 * (1 - 1e-9))[1]) < 1e-6  # slope → 0 at the threshold: C¹
    mus = np.linspace(0, eps2, 50)
    assert np.all(np.diff([d.schedule(m)[0] for m in mus]) <= 0)  # grows as σ drops
    with pytest.raises(GainError, match="threshold"):
        Damping(threshold=0.0)


def test_damped_inverse_is_the_pseudo_inverse_away_from_singularities(panda, rng):
    task = Position(panda, "panda_hand_tcp")
    for _ in range(5):
        J = task.evaluate(panda.random_configuration(rng, margin=0.1), np.zeros(7)).J
        if np.linalg.svd(J, compute_uv=False)[-1] < 0.11:
            continue
        d = damped_pseudo_inverse(J, None, DAMPING)
        np.testing.assert_array_equal(d.J_pinv, pseudo_inverse(J)[0])
        assert d.damping == 0.0 and d.damping_rate == 0.0


def test_damped_inverse_at_a_singularity_is_finite(rpr):
    task = PlanarPosition(rpr, "ee")
    J = task.evaluate(np.array([0.3, 0.0, np.pi / 2]), np.zeros(3)).J  # rank 1 (section 6.1)
    for Jx in (J, np.zeros((2, 3))):
        d = damped_pseudo_inverse(Jx, np.ones((2, 3)), DAMPING)
        assert np.isfinite(d.J_pinv).all() and d.damping == pytest.approx(DAMPING.max_damping**2)
        np.testing.assert_allclose(d.J_pinv, Jx.T @ np.linalg.inv(Jx @ Jx.T + d.damping * np.eye(2)), atol=1e-12)
    # near (not at) the singularity: the damped value from the schedule, σ_min reported
    J = task.evaluate(np.array([0.3, 0.05, np.pi / 2]), np.zeros(3)).J
    d = damped_pseudo_inverse(J, None, DAMPING)
    s = np.linalg.svd(J, compute_uv=False)[-1]
    assert d.sigma_min == pytest.approx(s, rel=1e-9)
    assert d.damping == pytest.approx(DAMPING.max_damping**2 * (1 - s**2 / 0.1**2) ** 2, rel=1e-9)


@pytest.mark.parametrize("mode", ["raise", "damped"])
def test_a_is_the_derivative_of_v_in_both_modes(rpr, mode):
    """a = v̇ - (q̇ - v) ẇ/w with v̇ checked against a central difference of v along a joint
    path. In the damped mode the path runs r1 from 0.15 down to 0.005 at φ2 ≈ π/2, through
    the damped region (σ_min < 0.1) towards the singularity; the raising mode stays outside."""
    task = PlanarPosition(rpr, "ee")
    traj = Line((0.6, 0.2), (0.4, 0.5), 4.0)
    obj = Quadratic([0.0, 0.6, 0.0], [1.0, 100.0, 1.0])
    w = PaperWeighting()
    damping = DAMPING if mode == "damped" else None
    q0 = np.array([0.3, 0.15, np.pi / 2 - 0.02]) if mode == "damped" else np.array([0.3, 0.6, 1.0])
    qd0, qdd0 = np.array([0.2, -0.05, 0.02]), np.array([-0.1, 0.0, 0.01])

    def refs(t):
        q, qd = q0 + qd0 * t + 0.5 * qdd0 * t**2, qd0 + qdd0 * t
        x_d, xd_dot, xd_ddot = traj.sample(t)
        st = task.evaluate(q, qd)
        return compute_references(st, task.error(st, x_d), task.error_rate(st, x_d, xd_dot), xd_dot, xd_ddot, qd,
                                  obj.gradient(q), obj.hessian(q), 10.0, -1.0, w.ratio(t), damping=damping), q, qd

    eps = 1e-6
    damped = 0
    for t in (0.5, 1.5, 2.5, 2.9):
        r, q, qd = refs(t)
        fd = (refs(t + eps)[0].v - refs(t - eps)[0].v) / (2 * eps)
        np.testing.assert_allclose(r.vdot, fd, atol=1e-6 * max(1.0, np.abs(fd).max()), err_msg=f"t = {t}")
        np.testing.assert_allclose(r.a, r.vdot - (qd - r.v) * w.ratio(t), atol=1e-12)
        assert np.isfinite(r.a).all()
        damped += r.damping > 0
    assert damped == (3 if mode == "damped" else 0)


def test_damped_mode_runs_through_a_singularity_and_records_the_switch(rpr):
    """The run of test_simulate that stops at the singular r1 = 0, φ2 = π/2 (H pulls the arm
    there along the self-motion of a fixed target): in the damped mode it completes, the
    signal ``damping`` (λ²) records where the law left the paper's, and nothing is NaN."""
    from rac.controllers import AdaptiveController
    from rac.errors import SimulationDivergedError
    from rac.robot.rpr import THETA_PAPER, RPRRegressor
    from rac.sim import PinocchioPlant, simulate
    from rac.task.trajectories import Fixed

    def ctrl(**kw):
        return AdaptiveController(task, Fixed((0.0, 0.6)), RPRRegressor(), K_r=50.0, Gamma_inv=1.0, gamma=5.0,
                                  lam=-5.0, objective=Quadratic([0, 0, np.pi / 2], [1, 100, 1]),
                                  theta_hat0=THETA_PAPER, adapt=False, **kw)

    task = PlanarPosition(rpr, "ee")
    q0 = np.array([0.3, 0.4, 1.2])
    with pytest.raises(SimulationDivergedError, match="singular"):
        simulate(ctrl(), PinocchioPlant(rpr), q0, duration=6.0)
    res = simulate(ctrl(damping=DAMPING), PinocchioPlant(rpr), q0, duration=6.0, output_period=1e-2)
    assert res.info["complete"] and np.isfinite(res.q).all() and np.isfinite(res.tau).all()
    lam2 = res.signals["damping"]
    assert lam2[0] == 0.0 and lam2.max() > 0.5 * DAMPING.max_damping**2  # the switch is in the result
    assert lam2.max() <= DAMPING.max_damping**2
    smin = np.array([np.linalg.svd(task.evaluate(q, np.zeros(3)).J, compute_uv=False)[-1] for q in res.q])
    np.testing.assert_array_equal(lam2 > 0, smin < DAMPING.threshold)  # damped exactly where σ_min < ε
    assert smin.min() < 0.3 * DAMPING.threshold
    # the end-effector still converges onto its target (0.44 m away at t = 0)
    en = np.linalg.norm(res.e, axis=1)
    assert en[0] > 0.4 and en[-1] < 1e-6
