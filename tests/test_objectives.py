"""One finite-difference harness that every objective H(q) goes through, and the
objectives' own claims (joint-limit avoidance keeps Panda inside its limits).

Each public class of rac.task.objectives with a ``gradient`` must have an example in
``OBJECTIVE_EXAMPLES``; a new objective without one fails
``test_every_objective_has_an_example``. At seeded random configurations the harness
checks ∇H against central differences of H, and ∇²H against central differences of ∇H.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import module_classes_with

import rac.task.objectives as objectives
from rac.errors import GainError, ShapeError
from rac.task.objectives import FromFunctions, JointLimits, Manipulability, Quadratic, Zero, fd_hessian, paper_objective
from rac.task.tasks import PlanarPosition, Pose, Position


def _rosen(q):
    return float(np.sum(100.0 * (q[1:] - q[:-1] ** 2) ** 2 + (1 - q[:-1]) ** 2))


def _rosen_grad(q):
    g = np.zeros_like(q)
    g[:-1] = -400.0 * q[:-1] * (q[1:] - q[:-1] ** 2) - 2 * (1 - q[:-1])
    g[1:] += 200.0 * (q[1:] - q[:-1] ** 2)
    return g


def _rosen_hess(q):
    n = q.shape[0]
    H = np.zeros((n, n))
    for i in range(n - 1):
        H[i, i] += 1200.0 * q[i] ** 2 - 400.0 * q[i + 1] + 2
        H[i, i + 1] = H[i + 1, i] = -400.0 * q[i]
        H[i + 1, i + 1] += 200.0
    return H


def objective_examples(rpr, panda, kinova) -> dict:
    """class -> list of (robot, objective)."""
    W = np.random.default_rng(3).standard_normal((7, 7))
    return {
        Quadratic: [(rpr, paper_objective()), (panda, Quadratic(np.linspace(-0.5, 0.5, 7), W @ W.T + np.eye(7)))],
        Zero: [(panda, Zero(7))],
        JointLimits: [(panda, JointLimits.of(panda, 2.0)), (kinova, JointLimits.of(kinova))],
        Manipulability: [(rpr, Manipulability(PlanarPosition(rpr, "ee"))),
                         (panda, Manipulability(Position(panda, "panda_hand_tcp"), 3.0)),
                         (panda, Manipulability(Pose(panda, "panda_hand_tcp")))],
        FromFunctions: [(panda, FromFunctions(7, _rosen_grad, _rosen, _rosen_hess)),
                        (panda, FromFunctions(7, _rosen_grad, _rosen))],  # Hessian by the fallback
    }


@pytest.fixture(scope="module")
def examples(rpr, panda, kinova):
    return objective_examples(rpr, panda, kinova)


def _cases():
    return [(cls.__name__, i) for cls, k in ((Quadratic, 2), (Zero, 1), (JointLimits, 2), (Manipulability, 3),
                                             (FromFunctions, 2)) for i in range(k)]


def test_every_objective_has_an_example(examples):
    missing = [c.__name__ for c in module_classes_with(objectives, "gradient") if c not in examples]
    assert not missing, f"add these objective classes to objective_examples(): {missing}"
    assert sum(len(v) for v in examples.values()) == len(_cases())


def _config(robot, rng):
    q = robot.random_configuration(rng, margin=0.1)
    if robot.name == "rpr":
        q[1] = rng.uniform(0.3, 0.9)  # away from r1 = 0 (singular)
    return q


@pytest.mark.parametrize("name,i", _cases(), ids=[f"{n}-{i}" for n, i in _cases()])
def test_gradient_and_hessian_against_finite_differences(name, i, examples, rng):
    cls = getattr(objectives, name)
    robot, obj = examples[cls][i]
    obj.check(robot.nq)
    n = robot.nq
    eps = 1e-6
    for _ in range(3):
        q = _config(robot, rng)
        g, H = obj.gradient(q), obj.hessian(q)
        assert g.shape == (n,) and H.shape == (n, n)
        g_fd = np.array([(obj.value(q + eps * e) - obj.value(q - eps * e)) / (2 * eps) for e in np.eye(n)])
        scale = max(1.0, np.abs(g_fd).max())
        np.testing.assert_allclose(g, g_fd, atol=1e-6 * scale, err_msg=f"{name}: gradient")
        H_fd = np.column_stack([(obj.gradient(q + eps * e) - obj.gradient(q - eps * e)) / (2 * eps) for e in np.eye(n)])
        np.testing.assert_allclose(H, H_fd, atol=1e-5 * max(1.0, np.abs(H_fd).max()), err_msg=f"{name}: Hessian")
        np.testing.assert_allclose(H, H.T, atol=1e-9 * max(1.0, np.abs(H).max()))


def test_fd_hessian_is_accurate_on_a_known_hessian(rng):
    for _ in range(3):
        q = rng.uniform(-1.5, 1.5, 7)
        np.testing.assert_allclose(fd_hessian(_rosen_grad, q), _rosen_hess(q), rtol=1e-8, atol=1e-6)


def test_joint_limits_form(panda, kinova):
    jl = JointLimits.of(panda)
    lo, hi = panda.lower_limits, panda.upper_limits
    np.testing.assert_allclose(jl.distances(lo), -1.0)
    np.testing.assert_allclose(jl.distances(hi), 1.0)
    assert jl.value(0.5 * (lo + hi)) == 0.0
    assert jl.value(hi) == pytest.approx(0.5 * 7)
    jk = JointLimits.of(kinova)
    free = ~kinova.bounded
    assert free.sum() == 3
    q = kinova.neutral()
    q2 = q.copy()
    q2[free] += 1.7  # moving an unbounded joint changes nothing
    assert jk.value(q2) == jk.value(q) and not jk.gradient(q2)[free].any()
    with pytest.raises(ShapeError, match="upper limit"):
        JointLimits([0.0, 1.0], [1.0, 0.5])
    with pytest.raises(GainError, match="weight"):
        JointLimits.of(panda, 0.0)


def test_manipulability_matches_its_definition(panda, rng):
    task = Position(panda, "panda_hand_tcp")
    obj = Manipulability(task, 2.0)
    for _ in range(3):
        q = panda.random_configuration(rng, margin=0.1)
        J = task.evaluate(q, np.zeros(7)).J
        w = np.sqrt(np.linalg.det(J @ J.T))
        assert obj.manipulability(q) == pytest.approx(w, rel=1e-12)
        assert obj.value(q) == pytest.approx(-2.0 * w, rel=1e-12)


def test_from_functions_checks(panda):
    with pytest.raises(ShapeError, match="gradient"):
        FromFunctions(7, None)
    bad = FromFunctions(7, lambda q: np.zeros(6))
    with pytest.raises(ShapeError, match="objective"):
        bad.gradient(np.zeros(7))
    with pytest.raises(ShapeError, match="7 joints"):
        FromFunctions(7, _rosen_grad).check(3)


def _limits_run(panda, objective):
    from rac import AdaptiveController, MinimumJerk, PinocchioPlant, PinocchioRegressor, simulate

    task = Position(panda, "panda_hand_tcp")
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 0.25, 0.8])  # joint 6 at 0.27 rad from its lower limit
    x0 = task.value(q0)
    reg = PinocchioRegressor(panda)
    ctrl = AdaptiveController(task, MinimumJerk(tuple(x0), tuple(x0 + [0.0, 0.0, 0.15]), 2.0), reg,
                              K_r=100 * panda.mass_matrix(q0), Gamma_inv=0.02, gamma=10.0, lam=-1.0,
                              objective=objective(q0), theta_hat0=reg.parameters_of(panda), adapt=False)
    return simulate(ctrl, PinocchioPlant(panda), q0, duration=3.0, output_period=1e-2)


def test_joint_limit_avoidance_keeps_panda_inside_its_limits(panda):
    """Raising the hand 0.15 m from a pose near joint 6's lower limit: the quadratic H centred
    at q0 lets joint 6 leave its range (it only pulls towards q0), JointLimits does not."""
    lo, hi = panda.lower_limits, panda.upper_limits
    quad = _limits_run(panda, lambda q0: Quadratic(q0, 1.0))
    jl = _limits_run(panda, lambda q0: JointLimits.of(panda, 5.0))
    for res in (quad, jl):
        assert np.linalg.norm(res.e, axis=1).max() < 1e-3  # both track the line
    assert quad.joint_limit_samples > 0.3 * len(quad.t)
    assert (quad.q[:, 5] < lo[5] - 0.1).any()
    assert jl.joint_limit_samples == 0
    assert np.minimum(jl.q - lo, hi - jl.q).min() > 0.2


def test_manipulability_objective_raises_manipulability_in_self_motion(panda):
    """With λ < 0 the null-space motion descends H = -w: at a fixed hand position the arm
    moves along its self-motion manifold, w = √det(J Jᵀ) grows monotonically to a local
    maximum there (P_J ∇H → 0), and the hand stays put."""
    from rac import AdaptiveController, Fixed, PinocchioPlant, PinocchioRegressor, simulate

    task = Position(panda, "panda_hand_tcp")
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    obj = Manipulability(task, 50.0)
    reg = PinocchioRegressor(panda)
    ctrl = AdaptiveController(task, Fixed(task.value(q0)), reg, K_r=100 * panda.mass_matrix(q0), Gamma_inv=0.02,
                              gamma=10.0, lam=-1.0, objective=obj, theta_hat0=reg.parameters_of(panda), adapt=False)
    res = simulate(ctrl, PinocchioPlant(panda), q0, duration=1.0, output_period=0.05)
    w = np.array([obj.manipulability(q) for q in res.q])
    assert w[-1] > 1.03 * w[0]
    assert np.diff(w).min() > -1e-6 * w[0]

    def projected_gradient(q):  # P_J ∇H: zero at a local optimum of w on the self-motion manifold
        J = task.evaluate(q, np.zeros(7)).J
        return (np.eye(7) - np.linalg.pinv(J) @ J) @ obj.gradient(q)

    # 16x smaller after 1 s
    assert np.linalg.norm(projected_gradient(res.q[-1])) < 0.1 * np.linalg.norm(projected_gradient(q0))
    assert np.linalg.norm(res.e, axis=1).max() < 1e-4
