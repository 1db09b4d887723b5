"""The self-motion manifold, the phase portrait v_s and the equilibria of the zero dynamics (sections 5, 6.3)."""

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import minimize_scalar

from rac import GainError, ShapeError, SingularJacobianError, paper_objective
from rac.analysis import zero_dynamics as zd
from rac.robot.rpr import R2, from_paper, to_paper
from rac.task.redundancy import pseudo_inverse
from rac.task.tasks import PlanarPosition, Pose, Position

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
    for d in (None, np.eye(7)[6], np.eye(7)[0] + np.eye(7)[2]):
        path = zd.trace_self_motion(task, q0, s_max=0.3, ds=0.02, direction=d)
        assert path.residual_max < 1e-8
        J = task.evaluate(path.q[5], np.zeros(7)).J
        np.testing.assert_allclose(J @ path.tangent[5], 0.0, atol=1e-10)
        assert np.all(np.linalg.norm(np.diff(path.tangent, axis=0), axis=1) < 0.1)  # continuous direction


# -- the one tracer: end-effector fixed, motion along ker J, the direction convention, both callers -------------
def _fd_tangents(path):
    """Central differences dq/ds of the traced samples (interior points), independent of ``path.tangent``."""
    return (path.q[2:] - path.q[:-2]) / (path.s[2:] - path.s[:-2])[:, None]


@pytest.mark.parametrize("kind", ["planar", "position", "pose"])
def test_traced_path_holds_the_end_effector_and_moves_in_the_null_space(rpr, panda, kind):
    """On every sample K(q) = K(q0) within 1e-10 (m; rad for the rotation, as log3(R R0ᵀ)), and the
    finite-difference velocity dq/ds is a unit vector with J dq/ds = O(ds²)."""
    if kind == "planar":
        task, q0, ds = PlanarPosition(rpr, "ee"), Q0, 0.01
    else:
        task = Position(panda, "panda_hand_tcp") if kind == "position" else Pose(panda, "panda_hand_tcp")
        q0, ds = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]), 0.01
    path = zd.trace_self_motion(task, q0, s_max=0.8, ds=ds)
    x0 = task.value(q0)
    for q in path.q:
        x = task.value(q)
        if kind == "pose":
            assert np.linalg.norm(x.translation - x0.translation) < 1e-10
            assert np.linalg.norm(pin.log3(x.rotation @ x0.rotation.T)) < 1e-10
        else:
            assert np.linalg.norm(x - x0) < 1e-10
    assert np.ptp(path.q, axis=0).max() > 0.3  # it moved
    fd = _fd_tangents(path)
    np.testing.assert_allclose(np.linalg.norm(fd, axis=1), 1.0, atol=1e-3)  # s is joint-space arc length
    for q, v in zip(path.q[1:-1], fd):
        J = task.evaluate(q, np.zeros(task.n)).J
        assert np.linalg.norm(J @ v) < 1e-3 * np.linalg.norm(J)
    # the reported tangent is that velocity (to O(ds²)) and points towards increasing s
    np.testing.assert_allclose(path.tangent[1:-1], fd, atol=1e-3)


def test_direction_convention(panda):
    """direction d (n,): the forward branch (s > 0) leaves q0 along P_J d / ‖P_J d‖, P_J computed here
    by SVD; the default is ±N_J with the sign of null_space_basis; the backward branch is the same curve."""
    from rac.task.redundancy import null_space_basis

    task = Pose(panda, "panda_hand_tcp")
    q0 = np.array([0.1, -0.6, 0.2, -2.2, 0.1, 1.7, 0.6])
    J = task.evaluate(q0, np.zeros(7)).J
    n_svd = np.linalg.svd(J)[2][-1]  # ker J of the 6×7 Jacobian, independently of rac.task.redundancy
    for d in (np.eye(7)[0], -np.eye(7)[0], np.ones(7)):
        path = zd.trace_self_motion(task, q0, s_max=0.01, ds=0.002, direction=d)
        expect = n_svd * np.sign(n_svd @ d)
        np.testing.assert_allclose(path.direction, expect, atol=1e-12)
        k0 = int(np.flatnonzero(path.s == 0.0)[0])
        np.testing.assert_allclose((path.q[k0 + 1] - path.q[k0]) / path.s[k0 + 1], expect, atol=1e-3)
        np.testing.assert_allclose((path.q[k0] - path.q[k0 - 1]) / -path.s[k0 - 1], expect, atol=1e-3)
    default = zd.trace_self_motion(task, q0, s_max=0.05, ds=0.01)
    np.testing.assert_allclose(default.direction, null_space_basis(J)[:, 0], atol=1e-15)
    with pytest.raises(SingularJacobianError, match="orthogonal to the null space"):
        zd.trace_self_motion(task, q0, s_max=0.05, direction=J[0])  # a row of J is orthogonal to ker J


def test_viewer_and_zero_dynamics_trace_the_same_points(rpr):
    """rac view --self-motion's path (rac.viz.selfmotion.animation_path) and section 6's manifold
    (rac.experiments.self_motion_path) through the paper's q(0) are the same points where both exist;
    the viewer's ends where r1 reaches its upper limit 1 m."""
    from rac.cli.view import SELF_MOTION_Q0
    from rac.experiments import self_motion_path
    from rac.viz.selfmotion import animation_path

    paper = self_motion_path()
    task = PlanarPosition(rpr, "ee")
    view = animation_path(task, np.asarray(SELF_MOTION_Q0["rpr"]))
    np.testing.assert_array_equal(view.q0, paper.q0)
    assert paper.s[0] < view.s[0] and view.s[-1] < paper.s[-1]
    idx = np.searchsorted(paper.s, view.s)
    np.testing.assert_allclose(paper.s[idx], view.s, atol=1e-12)
    np.testing.assert_allclose(paper.q[idx], view.q, atol=1e-12)
    assert view.q[[0, -1], 1].max() <= 1.0 and paper.q[idx[-1] + 1, 1] > 1.0 and paper.q[idx[0] - 1, 1] > 1.0


THREE_R = """<robot name="three_r"><link name="base"/>{links}</robot>"""
LINK = """<link name="l{i}"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
<joint name="j{i}" type="continuous"><parent link="{parent}"/><child link="l{i}"/>
<origin xyz="{x} 0 0"/><axis xyz="0 0 1"/></joint>"""


def test_a_closed_self_motion_is_one_loop(tmp_path):
    """A planar 3R arm (unit links) holding its tip at distance 2.54: the wrist's circle (radius 1
    around the tip) is partly beyond the two first links' reach of 2, so the self-motion is one
    loop (elbow up, stretched, elbow down, back), with no winding joint. With stop_when_closed
    the path runs q0 → q0 once."""
    from rac.robot import load_robot

    links = "".join(LINK.format(i=i, parent="base" if i == 1 else f"l{i - 1}", x=0 if i == 1 else 1)
                    for i in (1, 2, 3))
    links += '<link name="tip"/><joint name="jt" type="fixed"><parent link="l3"/><child link="tip"/>' \
             '<origin xyz="1 0 0"/></joint>'
    f = tmp_path / "three_r.urdf"
    f.write_text(THREE_R.format(links=links))
    task = PlanarPosition(load_robot(f), "tip")
    q0 = np.array([0.3, 1.2, 0.0])  # tip at distance 2.54 from the base
    x0 = task.value(q0)
    path = zd.trace_self_motion(task, q0, s_max=40.0, ds=0.01, stop_when_closed=True)
    assert path.closed and all(r.startswith("closed") for r in path.stop_reasons.values())
    np.testing.assert_array_equal(path.q[0], q0)
    np.testing.assert_array_equal(path.q[-1], q0)
    assert path.s[0] == 0.0 and 1.0 < path.length < 40.0
    assert max(np.linalg.norm(task.value(q) - x0) for q in path.q) < 1e-10
    assert path.q[:, 1].min() < 0 < path.q[:, 1].max()  # elbow up and elbow down
    assert np.ptp(path.q, axis=0).max() < 2 * np.pi  # nothing wound
    open_path = zd.trace_self_motion(task, q0, s_max=0.5, ds=0.01)  # without the option: to s_max both ways
    assert not open_path.closed and open_path.s[0] == pytest.approx(-0.5)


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
