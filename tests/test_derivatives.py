"""One finite-difference harness that every Task, Trajectory and Weighting goes through.

Each class is discovered (Task and Weighting subclasses; public classes of
rac.task.trajectories with ``sample``) and must have an example below: a class added to
rac without one fails ``test_every_*_has_an_example``, so a new implementation is
checked the moment it exists, not when someone remembers to write its test.

Checked at seeded random states:
* Task: J = ∂K/∂q (for Pose, the angular rows against log(R(q+δ) R(q)ᵀ)), J̇ along q̇,
  ė = d/dt e(q(t), x_d(t)) along q(t) = q + t q̇ with a moving target.
* Trajectory: ẋ_d and ẍ_d (for SE3 targets: world angular velocity and acceleration).
* Weighting: ẇ_t = derivative(t) and ratio(t) = ẇ_t / w_t.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers import central_difference, concrete_subclasses, module_classes_with

import rac.task.trajectories as trajectories
from rac.controllers.weighting import Constant, Exponential, PaperWeighting, Power, Saturated, Weighting
from rac.task.tasks import PlanarPosition, Pose, Position, Task

# -- examples -----------------------------------------------------------------------------
TASK_EXAMPLES = {
    PlanarPosition: ("rpr", "ee"),
    Position: ("panda", "panda_hand_tcp"),
    Pose: ("panda", "panda_hand_tcp"),
}


def _se3(rpy, p):
    return pin.SE3(pin.rpy.rpyToMatrix(np.asarray(rpy, float)), np.asarray(p, float))


def trajectory_examples() -> dict:
    """class -> list of instances (planar, spatial and SE3 variants where they apply)."""
    T = trajectories
    ex = {
        T.Circle: [T.Circle((0.63, 0.19), 0.2, 5.0),
                   T.Circle.through((0.83, 0.19), 0.2, 5.0, start_angle=1.0, clockwise=True),
                   T.Circle((0.1, 0.2, 0.3), 0.1, 2.0, plane=((1, 0, 0), (0, 0, 1)))],
        T.Fixed: [T.Fixed((0.3, 0.2)), T.Fixed(_se3((0.1, -0.2, 0.3), (0.4, 0.0, 0.5)))],
        T.MinimumJerk: [T.MinimumJerk((0.0, 0.0, 0.0), (0.2, -0.1, 0.3), 2.0)],
        T.Line: [T.Line((0.1, 0.2), (0.4, -0.1), 2.5), T.Line((0.0, 0.1, 0.2), (0.3, 0.1, -0.2), 0.05)],
        T.PosePath: [T.PosePath(T.Circle((0.3, 0.0, 0.5), 0.1, 2.0), _se3((0.1, -0.2, 0.3), (0, 0, 0))),
                     T.PosePath(T.MinimumJerk((0.3, 0.0, 0.5), (0.5, 0.1, 0.3), 2.0), _se3((0.1, -0.2, 0.3), (0, 0, 0)),
                                goal_rotation=_se3((1.0, 0.5, -0.8), (0, 0, 0)), rotation_duration=2.0),
                     T.PosePath(T.Line((0.3, 0.0, 0.5), (0.5, 0.1, 0.3), 3.0), np.eye(3),
                                goal_rotation=pin.exp3(np.array([0.0, 0.0, 3.0])), rotation_duration=1.5)],
        T.FromCallable: [T.FromCallable(lambda t: (np.array([np.sin(t), t**2]), np.array([np.cos(t), 2 * t]),
                                                   np.array([-np.sin(t), 2.0])))],
    }
    return ex


WEIGHTING_EXAMPLES = {
    Constant: [Constant(2.0)],
    Power: [Power(0.3)],
    Exponential: [Exponential(0.5)],
    PaperWeighting: [PaperWeighting(), PaperWeighting(b=3.0, c=1.5)],
    Saturated: [Saturated(PaperWeighting(), 100.0)],
}


# -- completeness ---------------------------------------------------------------------------
def test_every_task_has_an_example():
    # rac's own tasks (other test files define user tasks to exercise the generic paths)
    missing = [c.__name__ for c in concrete_subclasses(Task)
               if c.__module__.startswith("rac.") and c not in TASK_EXAMPLES]
    assert not missing, f"add these Task classes to TASK_EXAMPLES: {missing}"


def test_every_trajectory_has_an_example():
    ex = trajectory_examples()
    missing = [c.__name__ for c in module_classes_with(trajectories, "sample") if c not in ex]
    assert not missing, f"add these trajectory classes to trajectory_examples(): {missing}"


def test_every_weighting_has_an_example():
    missing = [c.__name__ for c in concrete_subclasses(Weighting) if c not in WEIGHTING_EXAMPLES]
    assert not missing, f"add these Weighting classes to WEIGHTING_EXAMPLES: {missing}"


# -- tasks ------------------------------------------------------------------------------------
def _robot(name, request):
    return request.getfixturevalue(name)


def _task_value_vector(task, q, ref=None):
    """K(q) as a vector: the position, plus for Pose the rotation log relative to ``ref``."""
    x = task.value(q)
    if isinstance(task, Pose):
        R0 = x.rotation if ref is None else ref
        return np.concatenate([np.asarray(x.translation), pin.log3(x.rotation @ R0.T)]), x.rotation
    return np.asarray(x), None


@pytest.mark.parametrize("cls", list(TASK_EXAMPLES), ids=lambda c: c.__name__)
def test_task_jacobians(cls, request, rng):
    robot_name, frame = TASK_EXAMPLES[cls]
    robot = _robot(robot_name, request)
    task = cls(robot, frame)
    eps = 1e-6
    for _ in range(3):
        q = robot.random_configuration(rng, margin=0.1)
        if robot_name == "rpr":
            q[1] = rng.uniform(0.3, 0.9)
        qd = rng.standard_normal(robot.nq)
        st = task.evaluate(q, qd)
        _, R0 = _task_value_vector(task, q)
        J_fd = np.empty_like(st.J)
        for j in range(robot.nq):
            dq = np.zeros(robot.nq)
            dq[j] = eps
            xp, _ = _task_value_vector(task, q + dq, R0)
            xm, _ = _task_value_vector(task, q - dq, R0)
            J_fd[:, j] = (xp - xm) / (2 * eps)
        np.testing.assert_allclose(st.J, J_fd, atol=1e-7, err_msg=f"{cls.__name__}: J")
        Jdot_fd = (task.evaluate(q + eps * qd, qd).J - task.evaluate(q - eps * qd, qd).J) / (2 * eps)
        np.testing.assert_allclose(st.Jdot, Jdot_fd, atol=1e-6, err_msg=f"{cls.__name__}: J̇")
        np.testing.assert_allclose(st.xdot, st.J @ qd, atol=1e-12)


@pytest.mark.parametrize("cls", list(TASK_EXAMPLES), ids=lambda c: c.__name__)
def test_task_error_rate(cls, request, rng):
    """ė from error_rate equals d/dt e(q + t q̇, x_d(t)) with a moving target."""
    robot_name, frame = TASK_EXAMPLES[cls]
    robot = _robot(robot_name, request)
    task = cls(robot, frame)
    q0 = robot.random_configuration(rng, margin=0.1)
    if robot_name == "rpr":
        q0[1] = 0.6
    qd = rng.standard_normal(robot.nq)
    x0 = task.value(q0)
    if isinstance(task, Pose):
        w_d = np.array([0.3, -0.2, 0.5])
        v_d = np.array([0.1, 0.05, -0.02])
        R_off = pin.exp3(np.array([0.2, 0.1, -0.3]))

        def target(t):
            return pin.SE3(pin.exp3(w_d * t) @ R_off @ x0.rotation, x0.translation + 0.01 + v_d * t), \
                np.concatenate([v_d, w_d])
    else:
        v_d = 0.1 * rng.standard_normal(task.dim)

        def target(t):
            return x0 + 0.01 + v_d * t, v_d

    def e(t):
        x_d, _ = target(t)
        return task.error(task.evaluate(q0 + t * qd, qd), x_d)

    t = 0.3
    x_d, xd_dot = target(t)
    st = task.evaluate(q0 + t * qd, qd)
    np.testing.assert_allclose(task.error_rate(st, x_d, xd_dot), central_difference(e, t), atol=1e-6)


# -- trajectories -------------------------------------------------------------------------------
def _traj_cases():
    return [(type(tr).__name__, tr) for cls, trs in trajectory_examples().items() for tr in trs]


@pytest.mark.parametrize("name,traj", _traj_cases(), ids=[n for n, _ in _traj_cases()])
def test_trajectory_derivatives(name, traj):
    eps = 1e-6
    for t in (0.1, 0.9, 1.7):
        x, xd, xdd = traj.sample(t)
        if isinstance(x, pin.SE3):
            xp, xdp, _ = traj.sample(t + eps)
            xm, xdm, _ = traj.sample(t - eps)
            lin = (xp.translation - xm.translation) / (2 * eps)
            ang = pin.log3(xp.rotation @ xm.rotation.T) / (2 * eps)  # world angular velocity
            np.testing.assert_allclose(xd, np.concatenate([lin, ang]), atol=1e-7, err_msg=name)
        else:
            np.testing.assert_allclose(xd, central_difference(lambda s: traj.sample(s)[0], t), atol=1e-7,
                                       err_msg=name)
        np.testing.assert_allclose(xdd, central_difference(lambda s: traj.sample(s)[1], t), atol=1e-6,
                                   err_msg=name)


# -- weightings -----------------------------------------------------------------------------------
def _weighting_cases():
    return [w for ws in WEIGHTING_EXAMPLES.values() for w in ws]


@pytest.mark.parametrize("w", _weighting_cases(), ids=repr)
def test_weighting_derivatives(w):
    for t in (0.0, 0.5, 3.0, 9.0):
        if isinstance(w, Saturated) and abs(w.base.value(t) - w.w_max) < 1e-3 * w.w_max:
            continue  # the kink of the cap
        s = max(t, 1e-5)
        fd = central_difference(w.value, s, eps=1e-6 * max(1.0, s))
        assert w.derivative(s) == pytest.approx(fd, rel=1e-6, abs=1e-7)
        assert w.ratio(s) == pytest.approx(fd / w.value(s), rel=1e-6, abs=1e-7)
        assert w.value(s) > 0
