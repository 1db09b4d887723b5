"""The self-motion manifold, the phase portrait v_s and the equilibria of the zero dynamics (sections 5, 6.3)."""

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from rac import GainError, ShapeError, paper_objective
from rac.redundancy import pseudo_inverse
from rac.rpr import R2, from_paper, to_paper
from rac.tasks import PlanarPosition, Position
from rac import zero_dynamics as zd

Q0 = from_paper(np.array([0.3, 0.7, -0.7]))


@pytest.fixture(scope="module")
def rpr_path(rpr):
    task = PlanarPosition(rpr, "ee")
    return task, zd.trace_self_motion(task, Q0, s_max=5.0, ds=0.02)


def test_path_stays_on_the_manifold(rpr_path):
    task, path = rpr_path
    assert path.s[0] == pytest.approx(-5.0) and path.s[-1] == pytest.approx(5.0)
    assert np.all(np.diff(path.s) > 0)
    np.testing.assert_allclose(path.interpolate(0.0), Q0, atol=1e-12)
    res = np.array([np.linalg.norm(task.value(q) - path.x0) for q in path.q])
    assert res.max() < 1e-8 and path.residual_max < 1e-8
    # the tangent is a unit vector of ker J, and s is arc length: chords ≈ ds
    for q, t in zip(path.q[::25], path.tangent[::25]):
        assert np.linalg.norm(t) == pytest.approx(1.0)
        np.testing.assert_allclose(task.evaluate(q, np.zeros(3)).J @ t, 0.0, atol=1e-12)
    chords = np.linalg.norm(np.diff(path.q, axis=0), axis=1)
    np.testing.assert_allclose(chords, np.diff(path.s), rtol=1e-3)


def test_path_is_the_rpr_circle_relation(rpr_path):
    """Independently of J: |x0|² = r1² + r2² + 2 r1 r2 cos φ2 at every point of the traced curve."""
    _, path = rpr_path
    qp = to_paper(path.q)
    d2 = path.x0 @ path.x0
    np.testing.assert_allclose(qp[:, 0] ** 2 + R2**2 + 2 * qp[:, 0] * R2 * np.cos(qp[:, 2]), d2, atol=1e-10)


def _h_on_manifold(x0, hc):
    """H as a function of φ2 on the r1 > 0 branch of the RPR manifold (closed form, no J)."""
    d = np.linalg.norm(x0)

    def q_of(phi2):
        r1 = -R2 * np.cos(phi2) + np.sqrt(d**2 - (R2 * np.sin(phi2)) ** 2)
        phi1 = np.arctan2(x0[1], x0[0]) - np.arctan2(R2 * np.sin(phi2), r1 + R2 * np.cos(phi2))
        return np.array([r1, phi1, phi2])

    return (lambda p: 0.5 * (100 * (q_of(p)[0] - hc) ** 2 + q_of(p)[1] ** 2 + p**2)), q_of


@pytest.mark.parametrize("hc", [0.6, 0.8])
def test_equilibria_are_the_stationary_points_of_h(rpr, rpr_path, hc):
    """Each zero of v_s is where P_J ∇H = 0; the attractive ones are the local minima of H on the manifold."""
    task, path = rpr_path
    H = paper_objective(hc)
    eqs = zd.find_equilibria(task, path, H, -1.0)
    assert len(eqs) >= 4 and any(e.stable for e in eqs) and any(not e.stable for e in eqs)
    h, q_of = _h_on_manifold(path.x0, hc)
    for e in eqs:
        assert e.v_s < 1e-9
        J = task.evaluate(e.q, np.zeros(3)).J
        Jp, _ = pseudo_inverse(J)
        g = H.gradient(e.q)
        np.testing.assert_allclose(g - Jp @ (J @ g), 0.0, atol=1e-8)  # P_J ∇H = 0
        phi2 = to_paper(e.q)[2]
        if e.stable:  # a local minimum of H(φ2), found without the tracer
            m = minimize_scalar(h, bracket=(phi2 - 0.2, phi2, phi2 + 0.2), tol=1e-12)
            np.testing.assert_allclose(q_of(m.x), to_paper(e.q), atol=1e-5)
    r1_att = [to_paper(e.q)[0] for e in eqs if e.stable]
    assert all(abs(r - hc) < 0.1 for r in r1_att)


@pytest.mark.parametrize("hc", [0.6, 0.8])
def test_class_agrees_with_simulating_eq51(rpr, rpr_path, hc):
    task, path = rpr_path
    H = paper_objective(hc)
    for e in zd.find_equilibria(task, path, H, -1.0):
        check = zd.check_equilibrium_by_simulation(task, path, e, H, -1.0)
        assert check["stable"] is e.stable
        assert check["task_drift"] < 1e-8


def test_flow_from_q0_settles_near_the_centre_of_h(rpr):
    """Section 6.3: from q(0) the zero dynamics end at the first attractive point, r1 ≈ 0.6 with H's 0.6."""
    task = PlanarPosition(rpr, "ee")
    x0 = task.value(Q0)
    for hc in (0.6, 0.8):
        _, q = zd.simulate_zero_dynamics(task, paper_objective(hc), -1.0, Q0, 20.0)
        qp = to_paper(q[-1])
        h, q_of = _h_on_manifold(x0, hc)  # the local minimum of H next to the end point, in closed form
        m = minimize_scalar(h, bracket=(qp[2] - 0.2, qp[2], qp[2] + 0.2), tol=1e-12)
        np.testing.assert_allclose(qp, q_of(m.x), atol=1e-4)
        assert abs(qp[0] - hc) < 0.05 and qp[2] < Q0[2]  # reached moving forward along N_J, r1 near the centre
        assert np.linalg.norm(task.value(q[-1]) - x0) < 1e-8


def test_as_dict_exposes_the_path(rpr_path):
    _, path = rpr_path
    d = path.as_dict()
    assert len(d["s"]) == len(d["q"]) == len(path) and len(d["q"][0]) == 3
    assert d["joint_names"] == ["phi1", "r1", "phi2"]


def test_redundancy_above_one_traces_a_chosen_direction(panda):
    task = Position(panda, "panda_hand_tcp")
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    for c in (None, [0.0, 1.0, 1.0, 0.0]):
        path = zd.trace_self_motion(task, q0, s_max=0.3, ds=0.02, direction=c)
        assert path.residual_max < 1e-8
        J = task.evaluate(path.q[5], np.zeros(7)).J
        np.testing.assert_allclose(J @ path.tangent[5], 0.0, atol=1e-10)
        assert np.all(np.linalg.norm(np.diff(path.tangent, axis=0), axis=1) < 0.1)  # continuous direction


def test_bad_arguments(rpr, panda):
    task = PlanarPosition(rpr, "ee")
    with pytest.raises(GainError, match="ds"):
        zd.trace_self_motion(task, Q0, ds=0.0)
    with pytest.raises(GainError, match="s_min"):
        zd.trace_self_motion(task, Q0, s_max=1.0, s_min=0.5)
    with pytest.raises(ShapeError, match="direction"):
        zd.trace_self_motion(Position(panda, "panda_hand_tcp"), panda.neutral() + 0.3, direction=[1.0, 0.0])
    with pytest.raises(GainError, match="duration"):
        zd.simulate_zero_dynamics(task, paper_objective(), -1.0, Q0, -1.0)
