"""The implicit adaptation update (rac.controllers.adaptation): its algebra, the stability
argument of its docstring, and the comparison with the explicit update at 1 kHz that
docs/sampled-loops.md publishes (each figure read from its table cell)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import load_script
from pages import si_values, table

from rac.controllers.adaptation import C_MIN, auto_inertia_scale, implicit_increment, velocity_loop_number
from rac.errors import GainError
from rac.experiments.paper import PaperConfig, build_adaptive


def _random_problem(rng, n=4, p=9):
    Y = rng.standard_normal((n, p))
    A = rng.standard_normal((p, p))
    P = A @ A.T + 0.1 * np.eye(p)
    B = rng.standard_normal((n, n))
    D = B @ B.T + 0.5 * np.eye(n)
    return Y, P, D, rng.standard_normal(n), rng.standard_normal(p)


def test_increment_solves_the_implicit_equation(rng):
    """Δθ̂_ρ = -T w² Γ⁻¹ Yᵀ (s + (T/c) D̂⁻¹ Y Δθ̂_ρ) (the p × p form), from the n × n solve,
    plus the explicit σ-term -T σ Γ⁻¹ θ̂."""
    for T, w, c, sigma in ((1e-3, 8.0, 1.0, 0.0), (1e-3, 700.0, 0.3, 2.0), (1e-2, 50.0, 0.7, 0.5)):
        Y, P, D, s, th = _random_problem(rng)
        d = implicit_increment(Y, s, w, P, D, T, sigma, th, c) + T * sigma * P @ th  # Δθ̂_ρ
        rhs = -T * w**2 * P @ Y.T @ (s + (T / c) * np.linalg.solve(D, Y @ d))
        np.testing.assert_allclose(d, rhs, rtol=1e-9, atol=1e-12 * np.abs(d).max())


def test_small_steps_give_eq22(rng):
    """For T w → 0 the increment is T θ̂̇ of eq. (22), with relative error O(T² w² |YΓ⁻¹Yᵀ D⁻¹|)."""
    Y, P, D, s, th = _random_problem(rng)
    T, w, sigma = 1e-7, 3.0, 0.4
    eq22 = -P @ (Y.T @ (w * w * s) + sigma * th)
    np.testing.assert_allclose(implicit_increment(Y, s, w, P, D, T, sigma, th) / T, eq22, rtol=1e-8)


def test_large_w_tends_to_a_bounded_correction(rng):
    """w → ∞: Y Δθ̂ → -c D̂ s / T, the torque change cancelling a fraction c of s in one period."""
    Y, P, D, s, th = _random_problem(rng)
    T, c = 1e-3, 0.5
    for w in (1e4, 1e6):
        d = implicit_increment(Y, s, w, P, D, T, 0.0, th, c)
        assert np.isfinite(d).all()
    np.testing.assert_allclose(Y @ d, -c * D @ s / T, rtol=1e-6)


def _spectral_radius(A):
    return float(np.abs(np.linalg.eigvals(A)).max())


def test_modal_stability_conditions_of_the_docstring():
    """The scalar modes of the docstring: explicit stable iff α < κ (< 2); implicit iff
    β = α / (1 + α/c) < 4 - 2κ (κ < 2), so with c = min(1, 2 - κ) at every α."""
    for kappa in (0.05, 0.1, 0.5, 1.0, 1.5, 1.79, 1.95):
        for alpha in np.geomspace(1e-4, 1e8, 60):
            explicit = np.array([[1.0, -alpha], [1.0, 1.0 - kappa]])
            rho = _spectral_radius(explicit)
            if abs(alpha - kappa) > 1e-6:
                assert (rho < 1) == (alpha < kappa), (kappa, alpha)
            for c in (1.0, 0.5, 0.2, min(1.0, max(2.0 - kappa, C_MIN))):
                beta = alpha / (1 + alpha / c)
                implicit = np.array([[1.0, -beta], [1.0, 1.0 - beta - kappa]])
                rho = _spectral_radius(implicit)
                if abs(beta - (4 - 2 * kappa)) > 1e-6:
                    assert (rho < 1) == (beta < 4 - 2 * kappa), (kappa, alpha, c)
            c = min(1.0, max(2.0 - kappa, C_MIN))  # "auto": stable for every α
            beta = alpha / (1 + alpha / c)
            assert _spectral_radius(np.array([[1.0, -beta], [1.0, 1.0 - beta - kappa]])) < 1


def test_auto_scale_from_the_velocity_loop_number(rpr):
    ctrl, plant, q0 = build_adaptive(PaperConfig())
    D = rpr.mass_matrix(q0)
    kappa = velocity_loop_number(ctrl.K_r, D, 1e-3)
    assert kappa == pytest.approx(1e-3 * 50.0 / np.linalg.eigvalsh(D)[0], rel=1e-12)  # K_r = 50 I
    assert kappa == pytest.approx(1.81, abs=0.005)  # the paper's K_r at 1 kHz: near the limit κ = 2
    assert auto_inertia_scale(ctrl.K_r, D, 1e-3) == pytest.approx(0.19, abs=0.005)  # c = 2 - κ (docstring)
    assert auto_inertia_scale(ctrl.K_r, D, 1e-4) == 1.0


def test_implicit_step_applies_the_updated_estimate(rpr, rng):
    ctrl, plant, q0 = build_adaptive(PaperConfig())
    ctrl.update = "implicit"
    q, qd, t, T = q0 + 0.01 * rng.standard_normal(3), rng.standard_normal(3), 0.4, 1e-3
    th0 = ctrl.theta_hat.copy()
    ref = ctrl.evaluate(t, q, qd, th0)
    tau = ctrl.step(t, q, qd, T)
    th1 = ctrl.theta_hat
    s = qd - ref.refs.v
    np.testing.assert_allclose(tau, ref.Y @ th1 - ctrl.K_r @ s, atol=1e-9)  # τ_k = Y θ̂_{k+1} - K_r s_k
    c = auto_inertia_scale(ctrl.K_r, rpr.mass_matrix(q), T)
    np.testing.assert_allclose(th1 - th0, implicit_increment(ref.Y, s, ref.w, ctrl.Gamma_inv, rpr.mass_matrix(q), T,
                                                             ref.sigma, th0, c), rtol=1e-12)
    assert not np.allclose(th1 - th0, T * ref.theta_hat_dot)  # w = 8.3 here: not the explicit step


def test_update_options_are_validated(rpr):
    from rac.controllers import AdaptiveController
    from rac.robot.rpr import RPRRegressor
    from rac.task.tasks import PlanarPosition
    from rac.task.trajectories import Circle

    def make(**kw):
        return AdaptiveController(PlanarPosition(rpr, "ee"), Circle.through((0.83, 0.19), 0.2, 5.0), RPRRegressor(),
                                  K_r=50.0, Gamma_inv=5.0, gamma=10.0, lam=-1.0, **kw)

    assert make().update == "explicit"  # today's update stays the default
    with pytest.raises(GainError, match="update must be one of explicit, implicit"):
        make(update="euler")
    for bad in (0.0, 1.5, "half"):
        with pytest.raises(GainError, match="inertia_scale"):
            make(update="implicit", inertia_scale=bad)


# -- docs/sampled-loops.md's tables (slow: 11 sampled runs of 10 s, then 6 noisy ones) ------------
def _script():
    return load_script("sampled_adaptation")


def _published(run: str, column: str) -> list[float]:
    """The numbers (SI) of a cell of the explicit/implicit table: RMS / max |e|, or a divergence time."""
    return si_values(table("sampled-loops", "run", "explicit, paper's w_t", "implicit").cell(run, column))


def _noise(level: str, column: str) -> float:
    return si_values(table("sampled-loops", "noise on q̇").cell(level, column))[-1]


@pytest.fixture(scope="module")
def rpr_table():
    return _script().rpr_cases()


@pytest.fixture(scope="module")
def panda_table():
    return _script().panda_cases()


def _rms_max(row):
    assert row["diverged_at"] is None
    return row["e_rms_late"], row["e_max_late"]


EXPLICIT, CAPPED, IMPLICIT, FIXED = ("explicit, paper's w_t", "explicit, w_t capped", "implicit, paper's w_t",
                                     "non-adaptive")


@pytest.mark.slow
def test_published_table_rpr(rpr_table):
    t, run = rpr_table, "RPR, the paper's run"
    assert t["explicit"]["diverged_at"] == pytest.approx(_published(run, EXPLICIT)[0], abs=0.01)
    w_max, rms, mx = _published(run, CAPPED)  # w_max = 2.1: 1.16 / 1.89 mm
    assert t["w_max"] == pytest.approx(w_max, abs=0.05)
    got = _rms_max(t["explicit, capped"])
    assert got == pytest.approx((rms, mx), rel=0.02)
    got = _rms_max(t["implicit"])
    assert got == pytest.approx(_published(run, IMPLICIT), rel=0.1)  # µm-level figures move more with round-off
    assert t["implicit"]["tau_max"] < 150.0  # the continuous run's 120 N m plus the sampled start
    assert t["implicit"]["theta_hat_norm_max"] < 7.5  # σ-modification still bounds θ̂ (θ̄ = 7)


@pytest.mark.slow
def test_published_table_panda(panda_table):
    t = panda_table
    for start, run in (("nominal", "Panda, 1 kg payload"), ("zero", "Panda, same")):
        assert t[f"{start}, explicit"]["diverged_at"] == pytest.approx(_published(run, EXPLICIT)[0], abs=0.02)
        capped = _published(run, CAPPED)  # "w_max = 6.8: 0.109 / 0.172 mm" or "1.35 / 1.98 mm"
        if len(capped) == 3:
            assert t["w_max"] == pytest.approx(capped[0], abs=0.05)
        for key, column, tol in ((CAPPED, "explicit, capped", 0.02), (IMPLICIT, "implicit", 0.1),
                                 (FIXED, "non-adaptive", 0.02)):  # µm-level figures move more with round-off
            got = _rms_max(t[f"{start}, {column}"])
            assert got == pytest.approx(_published(run, key)[-2:], rel=tol), (run, key)
        # the implicit update beats the cap by two orders of magnitude from either start
        assert t[f"{start}, implicit"]["e_rms_late"] < 0.01 * t[f"{start}, explicit, capped"]["e_rms_late"]


@pytest.mark.slow
def test_published_noise_figures():
    """Measurement noise: the implicit update beats the cap at 0.001 rad/s, drifts and diverges
    at 0.01 rad/s with the unbounded w_t, and the σ-modification of eq. (23) prevents that."""
    script = _script()
    sigma = "implicit, σ-modification"
    low = script.noisy_panda_cases(1e-3)
    assert low["implicit"]["e_rms_late"] == pytest.approx(_noise("0.001", IMPLICIT), rel=0.1)
    assert low["implicit, sigma"]["e_rms_late"] == pytest.approx(_noise("0.001", sigma), rel=0.1)
    assert low["explicit, capped"]["e_rms_late"] == pytest.approx(_noise("0.001", "explicit, w_t capped"), rel=0.03)
    high = script.noisy_panda_cases(1e-2)
    assert high["implicit"]["diverged_at"] == pytest.approx(_noise("0.01", IMPLICIT), abs=0.1)
    assert high["implicit, sigma"]["e_rms_late"] == pytest.approx(_noise("0.01", sigma), rel=0.05)
    assert high["explicit, capped"]["e_rms_late"] == pytest.approx(_noise("0.01", "explicit, w_t capped"), rel=0.05)


def _twins(make):
    """(hot, reference) controllers of one configuration; the reference steps by evaluate."""
    return make(), make()


def _reference_implicit_step(ctrl, t, q, qd, dt):
    from rac.controllers.adaptation import implicit_step

    out = implicit_step(ctrl, t, q, qd, dt, ctrl.inertia)
    ctrl._accept(t, out, dt)
    return out


@pytest.mark.parametrize("config", ["rpr-closed-form", "rpr-transform", "panda-base", "panda-fixed-c-user-inertia",
                                    "panda-frozen"])
def test_hot_path_implicit_step_equals_the_evaluate_version(config, rpr, panda, rng):
    """step with update="implicit" runs on the hot path's intermediates; τ, θ̂ and last_output
    equal the evaluate-based implicit_step to 1e-12 over 45 samples (the automatic c is refreshed
    every AUTO_REFRESH = 20 samples and after a reset, which happens at sample 30)."""
    from rac.controllers import AdaptiveController
    from rac.robot.regressor import PinocchioRegressor, base_parameters
    from rac.robot.rpr import paper_transform
    from rac.task.objectives import Quadratic
    from rac.task.tasks import Position
    from rac.task.trajectories import Circle

    if config.startswith("rpr"):
        def make():
            ctrl, _, _ = build_adaptive(PaperConfig())
            if config == "rpr-transform":
                bp = base_parameters(rpr)
                reg = PinocchioRegressor(rpr, base_params=bp, transform=paper_transform(rpr, bp))
                ctrl = AdaptiveController(ctrl.task, ctrl.trajectory, reg, K_r=ctrl.K_r, Gamma_inv=ctrl.Gamma_inv,
                                          gamma=ctrl.gamma, lam=ctrl.lam, objective=ctrl.objective,
                                          weighting=ctrl.weighting, theta_hat0=ctrl.theta_hat0, update="implicit",
                                          backend="python")
            ctrl.update = "implicit"
            ctrl.set_backend("python")
            return ctrl
        q0 = build_adaptive(PaperConfig())[2]
    else:
        q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])

        def make():
            task = Position(panda, "panda_hand_tcp")
            x0 = task.value(q0)
            reg = PinocchioRegressor(panda)
            extra = {}
            if config == "panda-fixed-c-user-inertia":
                extra = dict(inertia_scale=0.7, inertia=lambda q: 1.3 * panda.mass_matrix(q))
            return AdaptiveController(task, Circle(center=tuple(x0 - [0.1, 0, 0]), radius=0.1, period=4.0), reg,
                                      K_r=20.0, Gamma_inv=np.linspace(0.5, 2.0, reg.n_params), gamma=10.0, lam=-1.0,
                                      objective=Quadratic(q0, 1.0), theta_hat0=reg.parameters_of(panda),
                                      update="implicit", adapt=config != "panda-frozen", backend="python", **extra)
    hot, ref = _twins(make)
    assert hot.backend == "python"
    n, dt = hot.n, 1e-3
    for k in range(45):
        if k == 30:
            hot.reset()
            ref.reset()
        t = 0.05 + k * dt
        q = q0 + 0.05 * rng.standard_normal(n)
        if config.startswith("rpr"):
            q[1] = abs(q[1]) + 0.3
        qd = rng.standard_normal(n)
        tau = hot.step(t, q, qd, dt)
        out = _reference_implicit_step(ref, t, q, qd, dt)
        scale = max(1.0, np.abs(out.tau).max())
        np.testing.assert_allclose(tau, out.tau, rtol=1e-12, atol=1e-12 * scale, err_msg=f"tau at sample {k}")
        np.testing.assert_allclose(hot.theta_hat, ref.theta_hat, rtol=1e-12, atol=1e-12, err_msg=f"theta at {k}")
        if k % 7 == 0:
            hl = hot.last_output
            np.testing.assert_allclose(hl.tau, out.tau, rtol=1e-12, atol=1e-12 * scale)
            np.testing.assert_allclose(hl.theta_hat_dot, out.theta_hat_dot, rtol=1e-12,
                                       atol=1e-12 * max(1.0, np.abs(out.theta_hat_dot).max()))
        assert getattr(hot, "_auto_c", None) == getattr(ref, "_auto_c", None)  # same refresh schedule
    if config == "panda-frozen":
        np.testing.assert_array_equal(hot.theta_hat, hot.theta_hat0)


def test_increment_falls_back_to_lu_when_the_system_is_not_spd(rng):
    """A user inertia that is not SPD makes S indefinite: the Cholesky solve fails and the LU
    solve gives update (I) as the formula says (no error, no silent change of the result)."""
    Y, P, D, s, th = _random_problem(rng)
    D_bad = np.diag([1.0, -0.4, 2.0, 0.7])  # indefinite
    T, w, c = 1e-3, 3.0, 1.0
    d = implicit_increment(Y, s, w, P, D_bad, T, 0.0, th, c)
    S = c * D_bad + T * T * w * w * Y @ P @ Y.T
    assert np.linalg.eigvalsh(S)[0] < 0  # the case under test
    expected = -T * w * w * (P @ Y.T @ np.linalg.solve(S, c * D_bad @ s))
    np.testing.assert_allclose(d, expected, rtol=1e-12)


@pytest.mark.parametrize("backend", ["python", "native"])
def test_user_inertia_is_validated_and_warnings_point_at_the_caller(panda, backend):
    """inertia(q) of the wrong shape is a ShapeError, a non-symmetric one a GainError (the solves
    read one triangle), on both backends; the implicit step's effort warning names the caller's line."""
    import warnings

    from rac import _native
    from rac.controllers import AdaptiveController
    from rac.errors import EffortLimitWarning, ShapeError
    from rac.robot.regressor import PinocchioRegressor
    from rac.task.tasks import Position
    from rac.task.trajectories import Fixed

    if backend == "native" and not _native.available():
        pytest.skip("native step not built")
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    task = Position(panda, "panda_hand_tcp")
    reg = PinocchioRegressor(panda)

    def make(inertia):
        return AdaptiveController(task, Fixed(task.value(q0)), reg, K_r=20.0, Gamma_inv=0.5, gamma=5.0, lam=-1.0,
                                  theta_hat0=reg.parameters_of(panda), update="implicit", inertia=inertia,
                                  backend=backend)

    qd = np.full(7, 0.2)
    with pytest.raises(ShapeError, match=r"inertia\(q\) must return an \(7, 7\) matrix"):
        make(lambda q: np.eye(6)).step(0.1, q0, qd, 1e-3)
    skew = np.triu(np.ones((7, 7)), 1)
    with pytest.raises(GainError, match="symmetric"):
        make(lambda q: panda.mass_matrix(q) + 0.1 * skew).step(0.1, q0, qd, 1e-3)
    ctrl = make(None)
    ctrl.reset(50.0 * np.ones(ctrl.p))  # far above Panda's effort limits
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        ctrl.step(0.1, q0, qd, 1e-3)
    hits = [x for x in w if issubclass(x.category, EffortLimitWarning)]
    assert hits and hits[0].filename == __file__
