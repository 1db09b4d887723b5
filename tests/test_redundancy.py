import numpy as np
import pytest

from rac.errors import SingularJacobianError
from rac.redundancy import null_space_basis, redundancy
from rac.rpr import paper_null_vector
from rac.tasks import PlanarPosition, Position, Pose
from helpers import rpr_config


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
