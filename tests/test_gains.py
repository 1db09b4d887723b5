"""rac.controllers.gains: the rules hold as stated, and on Panda K_r = 50 I is unstable at 1 ms while the
inertia-shaped K_r is not (the sampled velocity loop needs κ = T λ_max(M⁻¹K_r) < 2)."""

from __future__ import annotations

import numpy as np
import pytest

from rac import AdaptiveController, Circle, PinocchioPlant, PinocchioRegressor, Position, Quadratic, simulate_sampled
from rac.controllers.adaptation import velocity_loop_number
from rac.errors import GainError, SimulationDivergedError
from rac.controllers.gains import adaptation_gain, max_period, shaped_gains, velocity_gain

Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


def test_shaped_velocity_gain_has_the_stated_kappa(panda):
    g = shaped_gains(panda, Q0, 1e-3)
    M = panda.mass_matrix(Q0)
    np.testing.assert_allclose(g.K_r, 100.0 * M, rtol=1e-12)  # κ = 0.1 at 1 kHz: the README's 100 M(q0)
    assert velocity_loop_number(g.K_r, M, 1e-3) == pytest.approx(0.1, rel=1e-9)
    assert max_period(g.K_r, M) == pytest.approx(1e-3, rel=1e-9)
    assert M[6, 6] == pytest.approx(0.0067, abs=0.0002)  # the light wrist
    # a scalar K_r is limited by the lightest direction of M
    assert velocity_loop_number(50.0 * np.eye(7), M, 1e-3) == pytest.approx(1e-3 * 50 / np.linalg.eigvalsh(M)[0])
    assert velocity_loop_number(50.0 * np.eye(7), M, 1e-3) > 8
    with pytest.raises(GainError, match="kappa"):
        velocity_gain(M, 1e-3, kappa=2.0)
    with pytest.raises(GainError, match="period"):
        velocity_gain(M, 0.0)


def test_adaptation_gain_makes_the_fast_mode_critically_damped(panda, rng):
    """With g from rule 3, the continuous pair (s̄, ζ) at w₀ has a double eigenvalue -k/2."""
    M = panda.mass_matrix(Q0)
    Y = rng.standard_normal((7, 20))
    k, w0 = 100.0, 8.33
    g = adaptation_gain(Y, M, k, w0)
    L = np.linalg.cholesky(M)
    Li = np.linalg.inv(L)
    lam = np.linalg.eigvalsh(Li @ Y @ Y.T @ Li.T)[-1]
    A = np.array([[-k, 1.0], [-w0**2 * g * lam, 0.0]])  # s̄' = ζ - k s̄, ζ' = -w² g λ s̄
    ev = np.linalg.eigvals(A)
    np.testing.assert_allclose(ev, [-k / 2, -k / 2], atol=1e-3 * k)
    with pytest.raises(GainError, match="zero"):
        adaptation_gain(np.zeros((7, 3)), M, k, w0)


def _non_adaptive_run(panda, K_r, period, duration=0.5):
    task = Position(panda, "panda_hand_tcp")
    reg = PinocchioRegressor(panda)
    traj = Circle(center=tuple(task.value(Q0) - [0.1, 0.0, 0.0]), radius=0.1, period=4.0)
    ctrl = AdaptiveController(task, traj, reg, K_r=K_r, Gamma_inv=0.02, gamma=10.0, lam=-1.0,
                              objective=Quadratic(Q0, 1.0), theta_hat0=reg.parameters_of(panda), adapt=False)
    plant = PinocchioPlant(panda, payload_mass=0.5, payload_frame="panda_hand_tcp", substeps=4)
    return simulate_sampled(ctrl, plant, Q0, duration=duration, dt=period)


def test_scalar_gain_50_is_unstable_on_panda_at_1ms_and_the_shaped_gain_is_not(panda):
    """κ(50 I, 1 ms) = 8.1 > 2: diverges; κ(50 I, 0.1 ms) = 0.81: stable; shaped K_r at 1 ms: stable."""
    with pytest.raises(SimulationDivergedError):
        _non_adaptive_run(panda, 50.0, 1e-3)
    fine = _non_adaptive_run(panda, 50.0, 1e-4, duration=0.3)
    assert np.abs(fine.qd).max() < 2.0
    shaped = _non_adaptive_run(panda, shaped_gains(panda, Q0, 1e-3).K_r, 1e-3)
    assert np.abs(shaped.qd).max() < 2.0
    assert np.linalg.norm(shaped.e, axis=1)[-1] < 5e-3  # an unknown 0.5 kg payload, no adaptation


def test_readme_gain_figures(panda):
    from pathlib import Path

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    M = panda.mass_matrix(Q0)
    assert M[6, 6] == pytest.approx(0.0067, abs=0.00005)
    assert np.linalg.eigvalsh(M)[0] == pytest.approx(0.0062, abs=0.00005)
    assert velocity_loop_number(50.0 * np.eye(7), M, 1e-3) == pytest.approx(8.1, abs=0.05)
    assert velocity_loop_number(50.0 * np.eye(7), M, 1e-4) == pytest.approx(0.81, abs=0.005)
    text = ("(M₇₇ = 0.0067 kg m² at the q0 above, λ_min(M) = 0.0062), so a scalar K_r = 50 I has\n"
            "κ = 8.1 at 1 ms and diverges (it runs at 0.1 ms, κ = 0.81)")
    assert text in readme


def test_rule3_on_panda_is_the_stated_value(panda):
    """The docstring's g ≈ 0.005 for Panda at q0 (probe: the regressor at rest on the README's circle, w₀ = 8.33)."""
    from rac import PaperWeighting

    task = Position(panda, "panda_hand_tcp")
    reg = PinocchioRegressor(panda)
    traj = Circle(center=tuple(task.value(Q0) - [0.1, 0.0, 0.0]), radius=0.1, period=4.0)
    probe = AdaptiveController(task, traj, reg, K_r=100.0, Gamma_inv=1.0, gamma=10.0, lam=-1.0,
                               weighting=PaperWeighting())
    Y = probe.evaluate(0.0, Q0, np.zeros(7), reg.parameters_of(panda)).Y
    g = shaped_gains(panda, Q0, 1e-3, Y=Y, w0=PaperWeighting().value(0.0))
    assert g.Gamma_inv == pytest.approx(0.005, rel=0.05)
    assert g.k == pytest.approx(100.0)
