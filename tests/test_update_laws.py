"""The update laws (rac.controllers.update_laws): the seam, the filtered torque equation, the stability
argument, the sampled step, the history stack.

Every concrete UpdateLaw must have an example below (``test_every_law_has_an_example``); each example
goes through the same checks: its continuous state rate against the finite difference of its sampled
advance, H symmetric PSD, and the controller's step/evaluate contract.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import concrete_subclasses

import rac
from rac.controllers.update_laws import (
    LAWS,
    CompositeLaw,
    ConcurrentLaw,
    ConsistentLaw,
    GradientLaw,
    UpdateLaw,
    make_law,
    momentum_parts,
)
from rac.controllers.weighting import Constant
from rac.errors import GainError
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.robot.rpr import RPRRegressor
from rac.sim import simulate, simulate_sampled

LAW_EXAMPLES = {
    GradientLaw: lambda: GradientLaw(),
    CompositeLaw: lambda: CompositeLaw(filter_rate=10.0, k_p=2.0),
    ConsistentLaw: None,  # needs the per-link parameterisation: tests below
    ConcurrentLaw: lambda: ConcurrentLaw(filter_rate=10.0, k_p=1.0, k_c=3.0, stack_size=5, record_every=0.01),
}


def test_every_law_has_an_example():
    missing = [c.__name__ for c in concrete_subclasses(UpdateLaw) if c not in LAW_EXAMPLES]
    assert not missing, f"update laws without an example in LAW_EXAMPLES: {missing}"


def test_law_names():
    assert LAWS[0] == "gradient"
    for name in ("gradient", "composite", "concurrent", "consistent"):
        assert make_law(name).name == name
    assert make_law("consistent").name == "consistent"
    with pytest.raises(GainError, match="law must be one of"):
        make_law("newton")
    with pytest.raises(GainError, match="filter_rate"):
        CompositeLaw(filter_rate=0.0)


# -- the filtered torque equation -------------------------------------------------------------------
@pytest.mark.parametrize("robot_name", ["rpr", "panda"])
def test_momentum_parts_are_D_qdot_and_g_minus_C_transpose_qdot(robot_name, request, rng):
    robot = request.getfixturevalue(robot_name)
    reg = RPRRegressor() if robot_name == "rpr" else rac.PinocchioRegressor(robot)
    theta = reg.parameters_of(robot) if robot_name == "panda" else None
    if theta is None:
        from rac.robot.rpr import THETA_PAPER
        theta = THETA_PAPER
    for _ in range(3):
        q = robot.random_configuration(rng)
        qd = rng.standard_normal(robot.nq)
        P, Yr = momentum_parts(reg.compute, q, qd)
        D, C, g = robot.mass_matrix(q), robot.coriolis_matrix(q, qd), robot.gravity(q)
        np.testing.assert_allclose(P @ theta, D @ qd, rtol=1e-10, atol=1e-10)
        # Ḋ = C + Cᵀ (eq. (14)): g - Cᵀq̇ independently of the finite difference inside momentum_parts
        np.testing.assert_allclose(Yr @ theta, g - C.T @ qd, rtol=1e-6, atol=1e-7 * (1 + np.abs(g).max()))


def _rpr_run(law, duration=0.6):
    ctrl, plant, q0 = build_adaptive(PaperConfig(duration=duration), law=law)
    res = simulate(ctrl, plant, q0, duration=duration, output_period=1e-2)
    return ctrl, plant, res


def test_momentum_parts_kept_for_the_last_state_only(rng):
    """The composite law keeps momentum_parts for the last (q, q̇) (one sampled step asks for them up to
    five times): at a new state, and at a state whose q̇ changed in place, it gives that state's parts."""
    law = CompositeLaw()
    build_adaptive(PaperConfig(), law=law)
    q, qd = rng.standard_normal(3), rng.standard_normal(3)
    q2, qd2 = rng.standard_normal(3), rng.standard_normal(3)
    for a, b in ((q, qd), (q2, qd2), (q, qd)):
        P, Yr = law._parts(a, b)
        P0, Yr0 = momentum_parts(law.compute, a, b)
        assert np.array_equal(P, P0) and np.array_equal(Yr, Yr0)
    qd[0] += 0.1  # the same array object, another state
    assert np.array_equal(law._parts(q, qd)[1], momentum_parts(law.compute, q, qd)[1])


@pytest.mark.parametrize("order", [1, 2])
def test_continuous_filters_satisfy_the_filtered_torque_equation(order):
    """τ_f = W θ along a run from rest (module docstring of update_laws), with the plant's θ; with
    filter_order 2, τ_f₂ = W₂ θ (the pair filtered once more)."""
    law = CompositeLaw(filter_rate=10.0, k_p=1.0, filter_order=order)
    ctrl, plant, res = _rpr_run(law)
    theta = plant.true_parameters(ctrl.regressor)
    assert res.theta_hat.shape[1] == ctrl.p == 5 + order * (3 * 5 + 3)
    worst = 0.0
    for k in range(5, len(res.t), 5):
        W, tf = law.filtered(res.q[k], res.qd[k], res.theta_hat[k, 5:])
        worst = max(worst, np.abs(W @ theta - tf).max() / max(np.abs(tf).max(), 1e-3))
    assert worst < 1e-4, worst  # integrator tolerance (rtol 1e-7) and the central difference


def test_composite_lyapunov_rate(rng):
    """V̇ = -ρᵀK_rρ - σθ̃ᵀθ̂ - θ̃ᵀHθ̃ where the filters hold τ_f = Wθ (Theorem 1 plus the data term)."""
    law = CompositeLaw(filter_rate=10.0, k_p=5.0)
    ctrl, plant, res = _rpr_run(law)
    theta = plant.true_parameters(ctrl.regressor)
    G = np.linalg.inv(ctrl.Gamma_inv)
    for k in (20, 40, 60):
        t, q, qd = res.t[k], res.q[k], res.qd[k]
        th = res.theta_hat[k].copy()
        th[:5] += 0.3 * rng.standard_normal(5)  # any θ̂; z from the run
        out = ctrl.evaluate(t, q, qd, th)
        qdd = plant.acceleration(t, q, qd, out.tau)
        D, C = plant.mass_matrix(q), plant.robot.coriolis_matrix(q, qd)
        rho = out.rho
        rho_dot = out.w_ratio * rho + out.w * (qdd - out.refs.vdot)
        tt = th[:5] - theta
        Vdot = rho @ D @ rho_dot + 0.5 * rho @ (C + C.T) @ rho + tt @ G @ out.theta_hat_dot[:5]
        H, b, _ = law.data_term(t, q, qd, th[5:], th[:5])
        bound = -rho @ ctrl.K_r @ rho - out.sigma * tt @ th[:5] - tt @ H @ tt
        assert Vdot == pytest.approx(bound, rel=1e-5, abs=1e-6)


# -- every law: continuous and sampled forms agree, H is PSD, the step contract ---------------------
DATA_LAWS = [c for c, f in LAW_EXAMPLES.items() if f is not None]
#: (class, factory): every example, and the composite and concurrent laws with the second filter
DATA_LAW_CASES = [(c, LAW_EXAMPLES[c]) for c in DATA_LAWS] + [
    (CompositeLaw, lambda: CompositeLaw(filter_rate=10.0, k_p=2.0, filter_order=2)),
    (ConcurrentLaw, lambda: ConcurrentLaw(filter_rate=10.0, k_p=1.0, k_c=3.0, stack_size=5, record_every=0.01,
                                          filter_order=2))]
_CASE_IDS = [c.__name__ + ("" if i < len(DATA_LAWS) else "-order2") for i, (c, _) in enumerate(DATA_LAW_CASES)]


@pytest.mark.parametrize("cls,factory", DATA_LAW_CASES, ids=_CASE_IDS)
def test_sampled_advance_is_the_continuous_filter(cls, factory, rpr, rng):
    law = factory()
    ctrl, _, q0 = build_adaptive(PaperConfig(), law=law)
    z0 = rng.standard_normal(law.n_states)
    q, qd = q0, rng.standard_normal(3)
    tau = rng.standard_normal(3)
    law.reset()
    law.advance(0.0, q, qd, z0, 1e-6)  # the first sample initialises
    law.applied(tau)
    dt = 1e-6
    q1, qd1 = q + dt * qd, qd  # straight-line motion over dt
    z1 = law.advance(0.0, q, qd, z0, dt) if law.n_states == 0 else None
    if law.n_states:
        law.reset()
        law.advance(0.0, q, qd, z0, dt)
        law.applied(tau)
        z1 = law.advance(dt, q1, qd1, z0, dt)
        rate = law.state_rate(0.0, q, qd, tau, z0)
        np.testing.assert_allclose((z1 - z0) / dt, rate, rtol=1e-4, atol=1e-4 * (1 + np.abs(rate).max()))
    H, b, sig = law.data_term(0.0, q, qd, z0 if law.n_states else z0[:0], np.zeros(5))
    assert set(sig) == set(law.signal_names)
    if H is not None:
        np.testing.assert_allclose(H, H.T, atol=1e-12)
        assert np.linalg.eigvalsh(H)[0] > -1e-9 * max(1.0, np.abs(H).max())


@pytest.mark.parametrize("cls,factory", DATA_LAW_CASES, ids=_CASE_IDS)
def test_step_contract(cls, factory, rng):
    """step: τ of evaluate at (θ̂_k, z_k) (explicit update), θ̂ advanced by the implicit data-term step
    (Γ + T H) Δθ̂ = -T (w² Yᵀs + σθ̂ + Hθ̂ - b), z by the law; evaluate changes no state."""
    law = factory()
    ctrl, _, q0 = build_adaptive(PaperConfig(), law=law)
    if cls is not GradientLaw:
        assert ctrl.backend == "python" and "law=" in ctrl.backend_reason
    n_p = ctrl.n_params
    G = np.linalg.inv(ctrl.Gamma_inv)
    for k in range(3):
        q = q0 + 0.05 * rng.standard_normal(3)
        qd = rng.standard_normal(3)
        t, dt = 0.3 + 0.001 * k, 1e-3
        before = ctrl.theta_hat.copy()
        tau = ctrl.step(t, q, qd, dt)
        out = ctrl.last_output
        z = ctrl.theta_hat[n_p:]
        ref = ctrl.evaluate(t, q, qd, np.concatenate((before[:n_p], z)))
        np.testing.assert_allclose(tau, ref.tau, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(out.tau, tau, atol=0)
        if cls is GradientLaw:
            np.testing.assert_allclose(ctrl.theta_hat, before + dt * ref.theta_hat_dot, rtol=1e-12, atol=1e-12)
            continue
        H, b, _ = law.data_term(t, q, qd, z, before[:n_p])
        s = qd - ref.refs.v
        r = ref.w ** 2 * ref.Y.T @ s + ref.sigma * before[:n_p] + H @ before[:n_p] - b
        d = np.linalg.solve(G + dt * H, -dt * r)
        np.testing.assert_allclose(ctrl.theta_hat[:n_p], before[:n_p] + d, rtol=1e-10, atol=1e-12)
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.theta_hat, ctrl.theta_hat0)
    assert ctrl.estimate.shape == (n_p,)


@pytest.mark.parametrize("order", [1, 2])
def test_sampled_filters_satisfy_the_filtered_torque_equation(order):
    """The sampled filters (first-order hold of the input, τ held) keep τ_f = W θ to O(T²)."""
    law = CompositeLaw(filter_rate=10.0, k_p=1.0, filter_order=order)
    ctrl, plant, q0 = build_adaptive(PaperConfig(), law=law, weighting=Constant())  # the explicit step needs w bounded
    res = simulate_sampled(ctrl, plant, q0, duration=0.5, dt=1e-3)
    theta = plant.true_parameters(ctrl.regressor)
    worst = 0.0
    for k in range(50, len(res.t) - 1, 50):
        W, tf = law.filtered(res.q[k], res.qd[k], res.theta_hat[k + 1, 5:])  # z of sample k (recorded at k+1)
        worst = max(worst, np.abs(W @ theta - tf).max() / np.abs(tf).max())
    assert worst < 2e-3, worst


def test_implicit_data_term_is_stable_at_any_gain():
    """k_p = 1e6 at 1 kHz: T λ_max(Γ⁻¹ H) is far above 2 (an explicit step would diverge); the backward
    Euler step stays bounded and θ̂ stays finite."""
    ctrl, plant, q0 = build_adaptive(PaperConfig(), law=CompositeLaw(filter_rate=10.0, k_p=1e6), weighting=Constant())
    res = simulate_sampled(ctrl, plant, q0, duration=0.3, dt=1e-3)
    assert res.info["complete"]
    assert np.isfinite(res.theta_hat).all() and np.abs(res.theta_hat[:, :5]).max() < 100


def test_history_stack_lambda_min_never_decreases_once_full():
    law = ConcurrentLaw(filter_rate=10.0, k_p=1.0, k_c=1.0, stack_size=6, record_every=0.02)
    _, _, res = _rpr_run(law, duration=1.0)
    lam, size = res.signals["stack_lambda_min"], res.signals["stack_size"]
    assert size.max() == 6 and size.min() >= 0
    full = np.flatnonzero(size == 6)
    assert full.size > 10
    assert (np.diff(lam[full]) >= -1e-12).all()  # the replacement rule only accepts an increase
    # λ_min is that of the stack's information matrix, recomputed here
    Hs = sum(W.T @ W for W, _ in law.stack)
    assert lam[-1] == pytest.approx(np.linalg.eigvalsh(Hs)[0], rel=1e-9, abs=1e-12)


def test_gradient_law_is_the_default_and_unchanged():
    ctrl, _, _ = build_adaptive(PaperConfig())
    assert ctrl.law.name == "gradient" and ctrl.p == ctrl.n_params == 5


# -- the physically consistent law ----------------------------------------------------------------
def _consistent_controller(rpr, theta0):
    cfg = PaperConfig()
    from rac.task.objectives import paper_objective
    return rac.AdaptiveController(rac.PlanarPosition(rpr, "ee"), cfg.circle(), rac.PinocchioRegressor(rpr, base=False),
                                  K_r=cfg.K_r, Gamma_inv=2.0, gamma=cfg.gamma, lam=cfg.lam,
                                  objective=paper_objective(cfg.h_r1_center, cfg.h_r1_weight, cfg.h_angle_weight),
                                  weighting=Constant(), theta_hat0=theta0, law="consistent")


def _random_realisable(rng, n_bodies):
    from rac.controllers.update_laws import _L_PINV
    return np.concatenate([_L_PINV @ (A @ A.T).ravel() for A in 0.5 * rng.standard_normal((n_bodies, 4, 4))])


def test_pseudo_inertia_is_pinocchios(rng):
    import pinocchio as pin

    from rac.controllers.update_laws import pseudo_inertias, realisability_margin
    for _ in range(3):
        pi = pin.Inertia.Random().toDynamicParameters()
        np.testing.assert_allclose(pseudo_inertias(pi)[0], pin.PseudoInertia.FromDynamicParameters(pi).toMatrix(),
                                   atol=1e-14)
    bad = pin.Inertia.Random().toDynamicParameters()
    bad[0] = -1.0  # negative mass
    assert realisability_margin(bad)[0] < 0


def test_consistent_law_needs_per_link_parameters(rpr):
    cfg = PaperConfig()
    with pytest.raises(GainError, match="per-link"):
        rac.AdaptiveController(rac.PlanarPosition(rpr, "ee"), cfg.circle(), RPRRegressor(), K_r=50.0, Gamma_inv=5.0,
                               gamma=10.0, lam=-1.0, law="consistent")


def test_consistent_law_lyapunov_rate(rpr, rng):
    """V = ½ρᵀDρ + γ⁻¹ Σ d(J_i‖Ĵ_i) (Bregman divergence of -log det): V̇ = -ρᵀK_rρ, checked against a central
    difference of V along the closed loop (q̈ from the plant, θ̂̇ from the law)."""
    from rac.controllers.update_laws import pseudo_inertias
    plant = rac.PinocchioPlant(rpr)
    theta = rpr.standard_parameters()
    th0 = _random_realisable(rng, 3)
    ctrl = _consistent_controller(rpr, th0)
    J = pseudo_inertias(theta)

    def V(t, q, qd, th):
        out = ctrl.evaluate(t, q, qd, th)
        Jh = pseudo_inertias(th)
        d = 0.0
        for Ji, Jhi in zip(J, Jh):
            # J of a planar arm's link may be singular (flat links): the divergence's J-only terms are constant
            d += np.linalg.slogdet(Jhi)[1] + np.trace(np.linalg.solve(Jhi, Ji))
        return 0.5 * out.rho @ plant.mass_matrix(q) @ out.rho + d / 2.0

    for _ in range(3):
        q = from_paper_q(rng)
        qd = rng.standard_normal(3)
        t = 0.7
        out = ctrl.evaluate(t, q, qd, th0)
        qdd = plant.acceleration(t, q, qd, out.tau)
        h = 1e-6
        Vp = V(t + h, q + h * qd, qd + h * qdd, th0 + h * out.theta_hat_dot)
        Vm = V(t - h, q - h * qd, qd - h * qdd, th0 - h * out.theta_hat_dot)
        assert (Vp - Vm) / (2 * h) == pytest.approx(-out.rho @ ctrl.K_r @ out.rho, rel=1e-4, abs=1e-6)


def from_paper_q(rng):
    from rac.robot.rpr import Q0_PAPER, from_paper
    return from_paper(Q0_PAPER + 0.05 * rng.standard_normal(3))


def test_consistent_sampled_step_keeps_every_link_realisable(rpr, rng):
    """The geodesic step Ĵ⁺ = Ĵ^½ exp(-Tγ Ĵ^½ G Ĵ^½) Ĵ^½: with Ĵ = 1 and G = diag(c) ≻ 0 it is exp(-Tγ c),
    positive at any T, where the Euclidean step 1 - Tγ c turns negative for Tγ c > 1; and the step is
    first-order consistent with the continuous rate."""
    from rac.controllers.update_laws import _L, _L_PINV, pseudo_inertias, realisability_margin
    th0 = _random_realisable(rng, 3)
    ctrl = _consistent_controller(rpr, th0)
    law = ctrl.law
    c = np.array([1.0, 2.0, 3.0, 4.0])
    one = np.tile(_L_PINV @ np.eye(4).ravel(), 3)
    g = np.tile(_L.T @ np.diag(c).ravel(), 3)
    for dt in (0.1, 1.0, 5.0):
        J1 = pseudo_inertias(law.estimate_step(one, g, dt))
        np.testing.assert_allclose(J1[0], np.diag(np.exp(-dt * law.gain * c)), atol=1e-12)
        euclid = one + dt * law.estimate_rate(one, g)
        np.testing.assert_allclose(pseudo_inertias(euclid)[0], np.diag(1 - dt * law.gain * c), atol=1e-12)
    assert (realisability_margin(law.estimate_step(one, g, 5.0)) > 0).all()
    q, qd = from_paper_q(rng), 3.0 * rng.standard_normal(3)
    out = ctrl.evaluate(0.5, q, qd, th0)
    ctrl.step(0.5, q, qd, 1e-7)
    np.testing.assert_allclose((ctrl.theta_hat - th0) / 1e-7, out.theta_hat_dot, rtol=1e-4,
                               atol=1e-6 * np.abs(out.theta_hat_dot).max())


def test_theta_metrics_keys():
    from rac.experiments.arm import theta_metrics
    th, theta = np.array([1.1, 2.0, 0.0, -3.3]), np.array([1.0, 2.0, 0.0, -3.0])
    m = theta_metrics(th, theta)
    assert m["theta_true"] == theta.tolist() and m["theta_hat_final"] == th.tolist()
    assert m["theta_rel_error_final"] == pytest.approx(np.sqrt(0.01 + 0.09) / np.sqrt(1 + 4 + 9))
    assert m["theta_rel_error_max_component_final"] == pytest.approx(0.1)  # θ_3 = 0 is left out
    assert m["physically_consistent"] is None
    m = theta_metrics(th, None, consistent=False)
    assert m["theta_true"] is None and m["theta_rel_error_final"] is None and m["physically_consistent"] is False


@pytest.mark.parametrize("sampled", [False, True])
def test_laws_with_filter_states_record_theorem_1s_V(sampled):
    """V = ½ρᵀDρ + ½θ̃ᵀΓθ̃ on θ̂ (the filter states are measurements) is recorded for the concurrent law;
    along the continuous loop it does not increase (V̇ = -ρᵀK_rρ - σθ̃ᵀθ̂ - θ̃ᵀHθ̃ ≤ 0, σ = 0 here), and
    the stack term makes it fall further than the gradient law's."""
    runs = {}
    for name, law in (("gradient", "gradient"),
                      ("concurrent", ConcurrentLaw(filter_rate=10.0, k_p=1.0, k_c=1.0, stack_size=20))):
        ctrl, plant, q0 = build_adaptive(PaperConfig(duration=1.0, sigma0=0.0), law=law, weighting=Constant())
        res = (simulate_sampled(ctrl, plant, q0, duration=1.0, dt=1e-3) if sampled
               else simulate(ctrl, plant, q0, duration=1.0, output_period=1e-2))
        assert "V" in res.signals and "not_recorded" not in res.info, res.info.get("not_recorded")
        theta = plant.true_parameters(ctrl.regressor)
        th = res.theta_hat[-1, :ctrl.n_params]
        G = np.linalg.inv(ctrl.Gamma_inv)
        rho = res.signals["rho"][-1]
        V_end = 0.5 * rho @ plant.mass_matrix(res.q[-1]) @ rho + 0.5 * (th - theta) @ G @ (th - theta)
        assert res.V[-1] == pytest.approx(V_end, rel=1e-9)
        runs[name] = res
    V = runs["concurrent"].V
    assert np.diff(V).max() <= 1e-6 * V[0]
    assert V[-1] < 0.5 * runs["gradient"].V[-1]
