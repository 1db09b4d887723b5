"""Self-motion: joint paths q(s) along which the end-effector task value stays fixed.

The self-motion manifold through q0 is {q : K(q) = K(q0)}; its tangent space is
ker J(q) (eq. (3)). :func:`trace_self_motion` follows the unit direction field

    q'(s) = P_J(q) v / ‖P_J(q) v‖,   P_J = N_J N_Jᵀ (eq. (4)),

where v is the previous direction (so the path keeps going the same way; for r = 1
this is ± the null-space basis vector N_J of eq. (56), for r > 1 the null-space
direction closest to the one chosen at q0). Each step is a midpoint (RK2) step of
length h in joint space, then a drift correction: Gauss-Newton iterations
q ← q - J⁺ e(q) (section 2.1) until the task error e (eq. (8)) is below ``tol``. s is
the joint-space arc length (rad and m mixed, as in q).

The path stops where it closes on itself, at a joint limit, at a singular J, or
after ``max_length``; if it did not close, it is continued the other way from q0,
so that it runs from one end of the manifold piece to the other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SingularJacobianError
from ..redundancy import null_space_basis, pseudo_inverse


@dataclass
class SelfMotionPath:
    """A traced self-motion path.

    Attributes:
        s: (K,) joint-space arc length from the first point.
        q: (K, n) configurations.
        q0: (n,) the start (one of the q[k]).
        closed: the path returned to q0 (a loop).
        stops: why each end stopped (``"closed"``, ``"joint limit"``, ``"singular"``, ``"length"``).
        task_error_max: largest ‖e‖ along the path after correction.
    """

    s: np.ndarray
    q: np.ndarray
    q0: np.ndarray
    closed: bool
    stops: tuple
    task_error_max: float


def _task_error(task, q: np.ndarray, target) -> tuple[np.ndarray, np.ndarray]:
    st = task.evaluate(q, np.zeros_like(q))
    return task.error(st, target), st.J


def _direction(task, q: np.ndarray, v_prev: np.ndarray, N_prev):
    J = task.evaluate(q, np.zeros_like(q)).J
    N = null_space_basis(J, previous=N_prev)
    v = N @ (N.T @ v_prev)
    nv = np.linalg.norm(v)
    if nv < 1e-9:
        raise SingularJacobianError("the chosen direction left the null space")
    return v / nv, N


def _correct(task, q: np.ndarray, target, tol: float, iters: int = 10) -> tuple[np.ndarray, float]:
    for _ in range(iters):
        e, J = _task_error(task, q, target)
        ne = float(np.linalg.norm(e))
        if ne < tol:
            return q, ne
        Jp, _ = pseudo_inverse(J)
        q = q - Jp @ e
    e, _ = _task_error(task, q, target)
    return q, float(np.linalg.norm(e))


def _branch(task, q0, v0, target, h, max_length, tol, lo, hi):
    qs, errs = [q0.copy()], [0.0]
    q, v, N = q0.copy(), v0.copy(), None
    s = 0.0
    while True:
        if s >= max_length:
            return qs, errs, "length"
        try:
            v1, N = _direction(task, q, v, N)
            v2, _ = _direction(task, q + 0.5 * h * v1, v1, N)
            qn, err = _correct(task, q + h * v2, target, tol)
        except SingularJacobianError:
            return qs, errs, "singular"
        if err > 1e3 * tol or np.any(qn < lo) or np.any(qn > hi):
            return qs, errs, "joint limit" if err <= 1e3 * tol else "singular"
        s += float(np.linalg.norm(qn - q))
        q, v = qn, v2
        qs.append(q.copy())
        errs.append(err)
        if s > 4 * h and np.linalg.norm(q - q0) < 1.5 * h:
            qs.append(q0.copy())
            errs.append(0.0)
            return qs, errs, "closed"


def trace_self_motion(task, q0, *, step: float = 0.01, max_length: float = 30.0, direction=None,
                      tol: float = 1e-10) -> SelfMotionPath:
    """Trace the self-motion through q0 of a task (the task value K(q0) held fixed).

    Args:
        task: a :class:`rac.tasks.Task` (PlanarPosition, Position or Pose).
        q0: (n,) start configuration (inside the joint limits, J of full rank).
        step: joint-space step h.
        max_length: longest path each way (joint-space length).
        direction: (n,) initial direction, projected on ker J(q0) (default: the
            null-space basis vector for r = 1; the first basis vector of the SVD's
            for r > 1).
        tol: the drift correction's bound on ‖e‖ (m, rad).

    Raises:
        ValueError: bad step or q0 outside the joint limits.
        SingularJacobianError: J(q0) has lost rank, or ``direction`` is orthogonal to ker J(q0).
    """
    robot = task.robot
    q0 = robot.check_q(q0, "q0").astype(float)
    if not (np.isfinite(step) and step > 0):
        raise ValueError(f"step must be a finite number > 0, got {step}")
    lo = np.where(robot.bounded, robot.lower_limits, -np.inf)
    hi = np.where(robot.bounded, robot.upper_limits, np.inf)
    if np.any(q0 < lo) or np.any(q0 > hi):
        raise ValueError(f"q0 = {q0} is outside the joint limits")
    target = task.value(q0)
    N = null_space_basis(task.evaluate(q0, np.zeros_like(q0)).J)
    v0 = N[:, 0].copy() if direction is None else np.asarray(direction, dtype=float)
    if v0.shape != (robot.nq,):
        raise ValueError(f"direction must have shape ({robot.nq},), got {v0.shape}")
    v0, _ = _direction(task, q0, v0, N)
    fwd, e1, stop1 = _branch(task, q0, v0, target, step, max_length, tol, lo, hi)
    if stop1 == "closed":
        qs, errs, stops = fwd, e1, ("closed", "closed")
    else:
        back, e2, stop2 = _branch(task, q0, -v0, target, step, max_length, tol, lo, hi)
        qs, errs, stops = back[::-1] + fwd[1:], e2[::-1] + e1[1:], (stop2, stop1)
    Q = np.asarray(qs)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Q, axis=0), axis=1))])
    return SelfMotionPath(s=s, q=Q, q0=q0, closed=stops[0] == "closed", stops=stops,
                          task_error_max=float(max(errs)))
