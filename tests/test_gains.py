"""rac.controllers.gains: the rules hold as stated, and on Panda K_r = 50 I is unstable at 1 ms while the
inertia-shaped K_r is not (the sampled velocity loop needs κ = T λ_max(M⁻¹K_r) < 2)."""

from __future__ import annotations

import numpy as np
import pytest
from pages import si_value, table

import rac
from rac import AdaptiveController, Circle, PinocchioPlant, PinocchioRegressor, Position, Quadratic, simulate_sampled
from rac.controllers.adaptation import velocity_loop_number
from rac.controllers.gains import adaptation_gain, max_dt, shaped_gains, velocity_gain
from rac.errors import GainError, SimulationDivergedError
from rac.robot import load_robot

Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


def test_shaped_velocity_gain_has_the_stated_kappa(panda):
    g = shaped_gains(panda, Q0, 1e-3)
    M = panda.mass_matrix(Q0)
    np.testing.assert_allclose(g.K_r, 100.0 * M, rtol=1e-12)  # κ = 0.1 at 1 kHz: the docs' 100 M(q0)
    assert velocity_loop_number(g.K_r, M, 1e-3) == pytest.approx(0.1, rel=1e-9)
    assert max_dt(g.K_r, M) == pytest.approx(1e-3, rel=1e-9)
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


def test_published_gain_figures(panda):
    """docs/sampled-loops.md's table of Panda's gains, each figure read from its cell and pinned
    to half a unit of its last digit."""
    def published(quantity):
        return si_value(table("sampled-loops", "quantity", "value").cell(quantity, "value"))

    M = panda.mass_matrix(Q0)
    assert M[6, 6] == pytest.approx(published("M₇₇"), abs=0.00005)
    assert np.linalg.eigvalsh(M)[0] == pytest.approx(published("λ_min(M)"), abs=0.00005)
    assert velocity_loop_number(50.0 * np.eye(7), M, 1e-3) == pytest.approx(published("κ of K_r = 50 I at T = 1 ms"),
                                                                          abs=0.05)
    assert velocity_loop_number(50.0 * np.eye(7), M, 1e-4) == pytest.approx(
        published("κ of K_r = 50 I at T = 0.1 ms"), abs=0.005)


def test_rule3_on_panda_is_the_stated_value(panda):
    """The docstring's g ≈ 0.005 for Panda at q0 (probe: the regressor at rest on the docs' circle, w₀ = 8.33)."""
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


def test_control_period_is_dt_and_old_names_warn():
    """One name for the control period: dt (s). The old keyword period= and max_period still work
    for one release, with a DeprecationWarning, and give the same values."""
    import warnings

    from rac.controllers import gains
    from rac.controllers.weighting import safe_w_max

    robot = load_robot("rpr")
    q0 = np.array([0.3, 0.8, 0.4])
    new = shaped_gains(robot, q0, dt=1e-3)
    assert new.dt == 1e-3
    with pytest.warns(DeprecationWarning, match="period"):
        old = shaped_gains(robot, q0, period=1e-3)
    np.testing.assert_array_equal(old.K_r, new.K_r)
    with pytest.warns(DeprecationWarning, match="Gains.dt"):
        assert old.period == 1e-3
    M = robot.mass_matrix(q0)
    with pytest.warns(DeprecationWarning, match="max_dt"):
        assert gains.max_period(new.K_r, M) == gains.max_dt(new.K_r, M)
    Y = np.ones((3, 2))
    with pytest.warns(DeprecationWarning):
        assert safe_w_max(period=1e-3, Y=Y, Gamma_inv=np.eye(2), D=M) == safe_w_max(1e-3, Y, np.eye(2), M)
    with pytest.raises(rac.errors.ArgumentError, match="both dt= and period="):
        shaped_gains(robot, q0, dt=1e-3, period=1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        shaped_gains(robot, q0, 1e-3)  # positional: no warning
