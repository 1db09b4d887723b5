"""The extra regressor columns (rac.robot.extra_columns): Y θ = rnea + B q̈ + F_v q̇ + F_c tanh(q̇/ε).

Pinocchio's ``rnea`` adds ``model.armature`` (B q̈) while ``computeJointTorqueRegressor`` does not: the
extended regressor must reproduce rnea on a model with armature, from its own armature column.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rac.robot.extra_columns import COULOMB_EPS, ExtendedRegressor, rnea_with_extras


@pytest.fixture(scope="module")
def panda_regressor(panda):
    return ExtendedRegressor(panda)


def test_extended_regressor_reproduces_rnea_with_armature_and_friction(panda, panda_regressor, rng):
    reg = panda_regressor
    model = panda.model.copy()
    n = panda.nq
    arm, visc, coul = rng.uniform(0.05, 0.2, n), rng.uniform(0.1, 1.0, n), rng.uniform(0.01, 0.1, n)
    model.armature = arm
    data = model.createData()
    theta = reg.from_full(reg.full_parameters(panda, arm, visc, coul))
    for _ in range(4):
        q = panda.random_configuration(rng)
        qd, qdd = rng.standard_normal((2, n))
        expected = rnea_with_extras(model, data, q, qd, qdd, visc, coul, COULOMB_EPS)
        np.testing.assert_allclose(reg.compute(q, qd, qd, qdd) @ theta, expected, rtol=1e-9, atol=1e-9)
    # the reason for the column: Pinocchio's regressor alone misses B q̈
    Y = pin.computeJointTorqueRegressor(model, data, q, qd, qdd)
    assert np.abs(Y @ panda.standard_parameters() - pin.rnea(model, data, q, qd, qdd)).max() > 1e-3


def test_base_reduction_over_the_whole(panda, panda_regressor, rng):
    reg = panda_regressor
    n = panda.nq
    # the first joint's armature and its link's Izz multiply the same column (τ_1 = (Izz + b_1) q̈_1 + ...)
    assert reg.n_params < reg.n_full
    assert reg.n_params > ExtendedRegressor(panda, extras=()).n_params + 2 * n  # friction always identifiable
    # a base set: full rank over random states, and the dependent columns reproduced by K
    blocks = [reg.compute_full(panda.random_configuration(rng), *rng.standard_normal((3, n))) for _ in range(30)]
    A = np.vstack(blocks)
    assert np.linalg.matrix_rank(A[:, reg.indices]) == reg.n_params
    np.testing.assert_allclose(A[:, reg.dependent], A[:, reg.indices] @ reg.K, atol=1e-8)


def test_bad_extras():
    import rac
    robot = rac.load_robot("rpr")
    with pytest.raises(ValueError, match="extras"):
        ExtendedRegressor(robot, extras=("stiction",))
    with pytest.raises(ValueError, match="coulomb_eps"):
        ExtendedRegressor(robot, coulomb_eps=0.0)
