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
    ConcurrentLaw: lambda: ConcurrentLaw(filter_rate=10.0, k_p=1.0, k_c=3.0, stack_size=5, record_every=0.01),
}


def test_every_law_has_an_example():
    missing = [c.__name__ for c in concrete_subclasses(UpdateLaw) if c not in LAW_EXAMPLES]
    assert not missing, f"update laws without an example in LAW_EXAMPLES: {missing}"


def test_law_names():
    assert LAWS[0] == "gradient"
    for name in ("gradient", "composite", "concurrent"):
        assert make_law(name).name == name
    with pytest.raises(GainError, match="not implemented"):
        make_law("consistent")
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


def test_continuous_filters_satisfy_the_filtered_torque_equation():
    """τ_f = W θ along a run from rest (module docstring of update_laws), with the plant's θ."""
    law = CompositeLaw(filter_rate=10.0, k_p=1.0)
    ctrl, plant, res = _rpr_run(law)
    theta = plant.true_parameters(ctrl.regressor)
    assert res.theta_hat.shape[1] == ctrl.p == 5 + 3 * 5 + 3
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
@pytest.mark.parametrize("cls", list(LAW_EXAMPLES), ids=lambda c: c.__name__)
def test_sampled_advance_is_the_continuous_filter(cls, rpr, rng):
    law = LAW_EXAMPLES[cls]()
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


@pytest.mark.parametrize("cls", list(LAW_EXAMPLES), ids=lambda c: c.__name__)
def test_step_contract(cls, rng):
    """step: τ of evaluate at (θ̂_k, z_k) (explicit update), θ̂ advanced by the implicit data-term step
    (Γ + T H) Δθ̂ = -T (w² Yᵀs + σθ̂ + Hθ̂ - b), z by the law; evaluate changes no state."""
    law = LAW_EXAMPLES[cls]()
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


def test_sampled_filters_satisfy_the_filtered_torque_equation():
    """The sampled filters (first-order hold of the input, τ held) keep τ_f = W θ to O(T²)."""
    law = CompositeLaw(filter_rate=10.0, k_p=1.0)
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
