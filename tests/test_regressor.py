import numpy as np
import pytest
from helpers import rpr_config

from rac.robot.regressor import PinocchioRegressor, base_parameters, standard_regressor
from rac.robot.rpr import THETA_PAPER, RPRRegressor, paper_transform


def _reference_torque(robot, q, qd, v, a):
    return robot.mass_matrix(q) @ a + robot.coriolis_matrix(q, qd) @ v + robot.gravity(q)


@pytest.mark.parametrize("name", ["rpr", "panda", "kinova", "ur5"])
def test_regressor_times_theta_is_dynamics(name, request, rng):
    robot = request.getfixturevalue(name)
    theta = robot.standard_parameters()
    for _ in range(10):
        q = robot.random_configuration(rng)
        qd, v, a = rng.standard_normal((3, robot.nq))
        Y = standard_regressor(robot, q, qd, v, a)
        ref = _reference_torque(robot, q, qd, v, a)
        np.testing.assert_allclose(Y @ theta, ref, atol=1e-10 * max(1, np.abs(ref).max()))
        # with v = q̇, a = q̈ it is plain inverse dynamics
        np.testing.assert_allclose(standard_regressor(robot, q, qd, qd, a) @ theta,
                                   robot.inverse_dynamics(q, qd, a), atol=1e-9)


def test_regressor_is_not_the_naive_one(panda, rng):
    """C(q, q̇) v differs from C(q, v) v: the split must use both slots."""
    q = panda.random_configuration(rng)
    qd, v, a = rng.standard_normal((3, 7))
    th = panda.standard_parameters()
    naive = panda.inverse_dynamics(q, v, a)
    assert np.abs(standard_regressor(panda, q, qd, v, a) @ th - naive).max() > 1e-3


@pytest.mark.parametrize("name", ["rpr", "panda"])
def test_mdot_minus_2c_is_skew(name, rpr, panda, rng):
    """Property P2 (eq. 14) for the C the regressor uses."""
    robot = rpr if name == "rpr" else panda
    eps = 1e-6
    for _ in range(5):
        q = robot.random_configuration(rng, margin=0.01)
        qd = rng.standard_normal(robot.nq)
        Mdot = (robot.mass_matrix(q + eps * qd) - robot.mass_matrix(q - eps * qd)) / (2 * eps)
        S = Mdot - 2 * robot.coriolis_matrix(q, qd)
        np.testing.assert_allclose(S, -S.T, atol=1e-6)
        rho = rng.standard_normal(robot.nq)
        assert abs(rho @ S @ rho) < 1e-6


def test_rpr_closed_form_equals_pinocchio(rpr, rng):
    """eq. (55) re-derived (ERRATA item 4): Y θ = D a + C v, equal to the Pinocchio path."""
    closed = RPRRegressor()
    for _ in range(20):
        q = rpr_config(rng)
        qd, v, a = rng.standard_normal((3, 3))
        ref = _reference_torque(rpr, q, qd, v, a)
        np.testing.assert_allclose(closed.compute(q, qd, v, a) @ THETA_PAPER, ref, atol=1e-12)


def test_base_parameters_rpr(rpr):
    """Five base parameters when the centres of mass lie on the link axes, mapped onto θ."""
    general = base_parameters(rpr)
    assert general.n_base == 7  # lateral first moments m c_y are identifiable in general
    bp = base_parameters(rpr, assume_zero="model")
    assert bp.n_base == 5
    T = paper_transform(rpr, bp)
    assert abs(np.linalg.det(T)) > 1e-6
    beta_true = bp.from_standard(rpr.standard_parameters())
    np.testing.assert_allclose(T @ THETA_PAPER, beta_true, atol=1e-12)
    # and the regressor built on the paper's parameterisation equals the closed form
    reg = PinocchioRegressor(rpr, base_params=bp, transform=T)
    rng = np.random.default_rng(3)
    q = rpr_config(rng)
    qd, v, a = rng.standard_normal((3, 3))
    np.testing.assert_allclose(reg.compute(q, qd, v, a), RPRRegressor().compute(q, qd, v, a), atol=1e-12)
    np.testing.assert_allclose(reg.parameters_of(rpr), THETA_PAPER, atol=1e-12)


@pytest.mark.parametrize("name", ["panda", "kinova"])
def test_base_regressor(name, request, rng):
    panda = request.getfixturevalue(name)
    n = panda.nq
    reg = PinocchioRegressor(panda)
    assert reg.n_params < 10 * n
    beta = reg.parameters_of(panda)
    for _ in range(5):
        q = panda.random_configuration(rng)
        qd, v, a = rng.standard_normal((3, n))
        np.testing.assert_allclose(reg.compute(q, qd, v, a) @ beta, _reference_torque(panda, q, qd, v, a),
                                   atol=1e-9)
    # the base columns are independent: the stacked base regressor has full column rank
    W = np.vstack([reg.compute(panda.random_configuration(rng), *rng.standard_normal((3, n))) for _ in range(30)])
    assert np.linalg.matrix_rank(W) == reg.n_params


def test_base_parameters_map_back(panda, rng):
    """to_standard(β) is a standard vector with the same torques as β."""
    reg = PinocchioRegressor(panda)
    bp = reg.base_params
    beta = reg.parameters_of(panda)
    th = bp.to_standard(beta)
    np.testing.assert_allclose(bp.from_standard(th), beta, atol=1e-12)
    q = panda.random_configuration(rng)
    qd, v, a = rng.standard_normal((3, 7))
    np.testing.assert_allclose(standard_regressor(panda, q, qd, v, a) @ th, reg.compute(q, qd, v, a) @ beta,
                               atol=1e-9)
