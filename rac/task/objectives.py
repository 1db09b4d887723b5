"""Objective functions H(q) for the null-space term, with gradient and Hessian.

The reference velocity (eq. (28)) uses λ P_J ∇H; the reference acceleration (eq. (29))
also needs d(∇H)/dt = ∇²H q̇. An objective is anything with ``value``, ``gradient``
and ``hessian`` methods taking q (n,) (and, optionally, ``check(n)``).

With λ < 0 the null-space motion descends H (Proposition 5).

Provided:

* :class:`Quadratic`: ½ (q - q_C)ᵀ M (q - q_C) (eq. (52)); :func:`paper_objective`.
* :class:`JointLimits`: joint-limit avoidance, ½ k Σ dᵢ² with dᵢ the distance of qᵢ
  to the centre of its range, normalised to ±1 at the limits (Liégeois's criterion);
  joints without limits are left out.
* :class:`Manipulability`: H = -k √det(J Jᵀ) of a task (Yoshikawa's measure,
  negated so that λ < 0 *increases* manipulability); exact gradient, Hessian by a
  central difference of the exact gradient.
* :class:`FromFunctions`: any user H with a gradient, and a Hessian or the same
  finite-difference fallback.
* :class:`Zero`: no null-space motion.

Every objective goes through one finite-difference harness in
``tests/test_objectives.py`` (gradient against values, Hessian against gradients).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pinocchio as pin

from .. import _checks
from .._checks import as_vector
from ..errors import GainError, ShapeError

#: step of the central differences that stand in for a missing Hessian: h ≈ ε_mach^(1/3)
#: balances round-off (ε |∇H| / h) against truncation (h² |∇⁴H|), for q of order 1 rad or m.
HESSIAN_FD_STEP = 6e-6


def fd_hessian(gradient: Callable[[np.ndarray], np.ndarray], q: np.ndarray,
               step: float = HESSIAN_FD_STEP) -> np.ndarray:
    """∇²H (n, n) by central differences of an exact gradient, symmetrised.

    Column j is (∇H(q + h e_j) - ∇H(q - h e_j)) / 2h, error O(h²) + O(ε_mach / h)
    (about 1e-10 relative at h = 6e-6); the result is (A + Aᵀ)/2. Costs 2n gradients.
    """
    q = np.asarray(q, dtype=float)
    n = q.shape[0]
    A = np.empty((n, n))
    for j in range(n):
        dq = np.zeros(n)
        dq[j] = step
        A[:, j] = (np.asarray(gradient(q + dq)) - np.asarray(gradient(q - dq))) / (2 * step)
    return 0.5 * (A + A.T)


def _check_n(own: int, n: int) -> None:
    if own != n:
        raise ShapeError(f"objective is defined for {own} joints, the robot has {n}")


def _positive_weight(weight: float, name: str = "weight") -> float:
    weight = _checks.as_float(weight, name)
    if not (np.isfinite(weight) and weight > 0):
        raise GainError(f"{name} must be a finite number > 0, got {weight}")
    return float(weight)


@dataclass
class Quadratic:
    """H(q) = ½ (q - q_C)ᵀ M (q - q_C) (eq. (52)).

    Args:
        center: q_C (n,).
        weights: M as a scalar, a vector (diagonal) or a symmetric positive-definite (n, n) matrix.
    """

    center: np.ndarray
    weights: np.ndarray | float = 1.0
    M: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.center = _checks.check_finite(_checks.as_array(self.center, "center"), "center")
        if self.center.ndim != 1 or self.center.size == 0:
            raise ShapeError(f"center must be a non-empty vector, got shape {self.center.shape}")
        n = self.center.shape[0]
        w = _checks.as_array(self.weights, "weights")
        if not np.isfinite(w).all():
            raise GainError(f"weights (M of H, eq. (52)) must be finite, got {w}")
        if w.ndim == 0:
            M = float(w) * np.eye(n)
        elif w.shape == (n,):
            M = np.diag(w)
        elif w.shape == (n, n):
            M = w.copy()
        else:
            raise ShapeError(f"weights must be a scalar, ({n},) or ({n}, {n}), got {w.shape}")
        self.M = _checks.gain_matrix(M, n, "weights (M of H, eq. (52))")

    @property
    def n(self) -> int:
        return self.center.shape[0]

    def value(self, q: np.ndarray) -> float:
        d = q - self.center
        return 0.5 * float(d @ self.M @ d)

    def gradient(self, q: np.ndarray) -> np.ndarray:
        """∇H = M (q - q_C), shape (n,)."""
        return self.M @ (q - self.center)

    def hessian(self, q: np.ndarray) -> np.ndarray:
        """∇²H = M, shape (n, n)."""
        return self.M

    def native_spec(self) -> dict | None:
        """This objective as plain data for a native backend: ``{"kind": "quadratic", "M": (n, n),
        "center": (n,)}``; None in a subclass (its methods may differ)."""
        if type(self) is not Quadratic:
            return None
        return {"kind": "quadratic", "M": self.M.copy(), "center": np.asarray(self.center, dtype=float).copy()}

    def check(self, n: int) -> None:
        _check_n(self.n, n)


@dataclass
class Zero:
    """H(q) = 0: no null-space motion (v = J⁺(ẋ_d - γe) only)."""

    n: int

    def value(self, q):
        return 0.0

    def gradient(self, q):
        return np.zeros(self.n)

    def hessian(self, q):
        return np.zeros((self.n, self.n))

    def native_spec(self) -> dict | None:
        """``{"kind": "zero"}`` for a native backend; None in a subclass (its methods may differ)."""
        if type(self) is not Zero:
            return None
        return {"kind": "zero"}

    def check(self, n: int) -> None:
        _check_n(self.n, n)


@dataclass
class JointLimits:
    """Joint-limit avoidance: H(q) = ½ k Σᵢ dᵢ², dᵢ = 2 (qᵢ - cᵢ) / (uᵢ - lᵢ).

    cᵢ = (lᵢ + uᵢ)/2 is the centre of joint i's range [lᵢ, uᵢ], so dᵢ = ±1 at the
    limits and 0 at the centre (Liégeois's criterion, up to the constant factor).
    Joints with an infinite limit (URDF "continuous") are left out of the sum.

    ∇H = k 2 dᵢ / (uᵢ - lᵢ) per bounded joint (0 elsewhere); ∇²H = diag(4k / (uᵢ - lᵢ)²).

    Args:
        lower, upper: limits lᵢ < uᵢ (n,), ±inf for unbounded joints (rad or m).
        weight: k > 0.

    Build one from a robot's URDF limits with :meth:`of`.
    """

    lower: np.ndarray
    upper: np.ndarray
    weight: float = 1.0
    bounded: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        lo = _checks.as_array(self.lower, "lower")
        hi = _checks.as_array(self.upper, "upper")
        if np.isnan(lo).any() or np.isnan(hi).any():
            raise ShapeError(f"lower and upper must be numbers or ±inf, got NaN in {lo} / {hi}")
        if lo.ndim != 1 or lo.shape != hi.shape:
            raise ShapeError(f"lower and upper must be vectors of one length, got shapes {lo.shape} and {hi.shape}")
        self.weight = _positive_weight(self.weight)
        self.bounded = np.isfinite(lo) & np.isfinite(hi)
        bad = np.flatnonzero(self.bounded & ~(hi > lo))
        if bad.size:
            i = int(bad[0])
            raise ShapeError(f"joint {i}: upper limit {hi[i]} must exceed lower limit {lo[i]}")
        self.lower, self.upper = lo, hi
        b = self.bounded
        self._center = np.zeros(lo.shape)
        self._scale = np.zeros(lo.shape)  # d = scale (q - c); 0 for unbounded joints
        self._center[b] = 0.5 * (lo[b] + hi[b])
        self._scale[b] = 2.0 / (hi[b] - lo[b])

    @classmethod
    def of(cls, robot, weight: float = 1.0) -> "JointLimits":
        """The robot's URDF position limits (unbounded joints excluded)."""
        return cls(robot.lower_limits, robot.upper_limits, weight)

    @property
    def n(self) -> int:
        return self.lower.shape[0]

    def distances(self, q: np.ndarray) -> np.ndarray:
        """dᵢ (n,): -1 at the lower limit, +1 at the upper, 0 for unbounded joints."""
        return self._scale * (np.asarray(q, dtype=float) - self._center)

    def value(self, q: np.ndarray) -> float:
        d = self.distances(q)
        return 0.5 * self.weight * float(d @ d)

    def gradient(self, q: np.ndarray) -> np.ndarray:
        return self.weight * self._scale * self.distances(q)

    def hessian(self, q: np.ndarray) -> np.ndarray:
        return np.diag(self.weight * self._scale**2)

    def check(self, n: int) -> None:
        _check_n(self.n, n)


class Manipulability:
    """H(q) = -k w(q), w = √det(J Jᵀ): Yoshikawa's manipulability of a task, negated.

    With the project's convention λ < 0 (null-space motion descends H), this objective
    moves the arm away from singular configurations of the task. :meth:`manipulability`
    returns w itself.

    Gradient (exact): with A = J Jᵀ, ∂w/∂qᵢ = w tr(A⁻¹ J ∂Jᵀ/∂qᵢ) = w ⟨J⁺ᵀ, ∂J/∂qᵢ⟩_F,
    where ∂J/∂qᵢ is the task Jacobian's time variation along q̇ = eᵢ (Pinocchio's
    ``getFrameJacobianTimeVariation``, exact): n kinematic passes.
    Hessian: a central difference of that exact gradient (:func:`fd_hessian`, 2n
    gradients, error about 1e-10 relative); this feeds the ∇²H q̇ term of eq. (29).
    It is the slow part: about 2n² kinematic passes (≈ 100 on a 7-joint arm).

    The objective keeps its own Pinocchio ``Data``, so it never overwrites the buffers
    the controller's task kinematics use. Where J loses rank, w = 0 and its gradient is
    not defined: :meth:`gradient` then returns zeros (w is minimal there).

    Args:
        task: a :class:`rac.task.tasks.Task` (its frame and rows: planar, position or pose).
        weight: k > 0.
    """

    def __init__(self, task, weight: float = 1.0):
        self.task = task
        self.weight = _positive_weight(weight)
        self.model = task.robot.model
        self.data = self.model.createData()
        self._rows = task._rows
        self._n = task.robot.nq

    @property
    def n(self) -> int:
        return self._n

    def _jacobian(self, q: np.ndarray) -> np.ndarray:
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, self.task.frame_id, pin.LOCAL_WORLD_ALIGNED)[self._rows]

    def manipulability(self, q: np.ndarray) -> float:
        """w(q) = √det(J Jᵀ) ≥ 0."""
        J = self._jacobian(np.asarray(q, dtype=float))
        return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))

    def value(self, q: np.ndarray) -> float:
        return -self.weight * self.manipulability(q)

    def gradient(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        n = self._n
        J = self._jacobian(q)
        A = J @ J.T
        det = float(np.linalg.det(A))
        if not det > 1e-300:
            return np.zeros(n)
        w = np.sqrt(det)
        G = np.linalg.solve(A, J)  # (J⁺)ᵀ = A⁻¹ J, (m, n)
        g = np.empty(n)
        e = np.zeros(n)
        m, d, f = self.model, self.data, self.task.frame_id
        for i in range(n):
            e[i] = 1.0
            pin.computeJointJacobiansTimeVariation(m, d, q, e)
            dJ = pin.getFrameJacobianTimeVariation(m, d, f, pin.LOCAL_WORLD_ALIGNED)[self._rows]  # ∂J/∂qᵢ
            g[i] = float(np.sum(G * dJ))
            e[i] = 0.0
        return -self.weight * w * g

    def hessian(self, q: np.ndarray) -> np.ndarray:
        return fd_hessian(self.gradient, q)

    def check(self, n: int) -> None:
        _check_n(self._n, n)


class FromFunctions:
    """A user's H(q) from functions: ``value(q) -> float``, ``gradient(q) -> (n,)`` and
    optionally ``hessian(q) -> (n, n)``.

    Without ``hessian``, ∇²H is a central difference of the given gradient
    (:func:`fd_hessian`: step h = 6e-6, 2n gradient calls, error O(h²)), which is what the
    ∇²H q̇ term of eq. (29) then uses. Give an exact Hessian where you have one.

    Args:
        n: number of joints.
        value, gradient, hessian: the functions (``value`` may be None if only ∇H is known;
            :meth:`value` then raises).
    """

    def __init__(self, n: int, gradient: Callable, value: Callable | None = None, hessian: Callable | None = None):
        if int(n) != n or n < 1:
            raise ShapeError(f"n must be a positive integer, got {n}")
        if not callable(gradient):
            raise ShapeError(f"gradient must be callable, got {type(gradient).__name__}")
        self._n = int(n)
        self._value, self._gradient, self._hessian = value, gradient, hessian

    @property
    def n(self) -> int:
        return self._n

    def value(self, q: np.ndarray) -> float:
        if self._value is None:
            raise NotImplementedError("this objective was given without a value function")
        return float(self._value(q))

    def gradient(self, q: np.ndarray) -> np.ndarray:
        return as_vector(self._gradient(q), self._n, "objective gradient")

    def hessian(self, q: np.ndarray) -> np.ndarray:
        if self._hessian is None:
            return fd_hessian(self.gradient, q)
        h = np.asarray(self._hessian(q), dtype=float)
        if h.shape != (self._n, self._n):
            raise ShapeError(f"objective Hessian must have shape ({self._n}, {self._n}), got {h.shape}")
        return h

    def check(self, n: int) -> None:
        _check_n(self._n, n)


def paper_objective(r1_center: float = 0.6, r1_weight: float = 100.0, angle_weight: float = 1.0) -> Quadratic:
    """The RPR arm's H of section 6.1, in rac's URDF joint order (φ1, r1, φ2).

    H(q) = ½ [r1_weight (r1 - r1_center)² + angle_weight (φ1² + φ2²)], the paper's
    weights being 100 and 1.

    The paper prints r1_center = 0.8 in section 6.1 but uses 0.6 in the
    zero-dynamics equation of section 6.3 and says twice that r1 settles at 0.6
    (ERRATA item 6). rac's default is 0.6; pass 0.8 for the printed form.
    """
    return Quadratic(center=np.array([0.0, r1_center, 0.0]), weights=np.array([angle_weight, r1_weight, angle_weight]))


def check_objective(objective, n: int) -> None:
    """Raise ShapeError if an objective's gradient/Hessian do not have n entries."""
    if hasattr(objective, "check"):
        objective.check(n)
    q = np.zeros(n)
    g = np.asarray(objective.gradient(q))
    h = np.asarray(objective.hessian(q))
    as_vector(g, n, "objective gradient")
    if h.shape != (n, n):
        raise ShapeError(f"objective Hessian must have shape ({n}, {n}), got {h.shape}")
