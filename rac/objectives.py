"""Objective functions H(q) for the null-space term, with gradient and Hessian.

The reference velocity (eq. (28)) uses λ P_J ∇H; the reference acceleration (eq. (29))
also needs d(∇H)/dt = ∇²H q̇. An objective is anything with ``value``, ``gradient``
and ``hessian`` methods taking q (n,).

With λ < 0 the null-space motion descends H (Proposition 5).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import _checks
from ._checks import as_vector
from .errors import GainError, ShapeError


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

    def check(self, n: int) -> None:
        if self.n != n:
            raise ShapeError(f"objective is defined for {self.n} joints, the robot has {n}")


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

    def check(self, n: int) -> None:
        if self.n != n:
            raise ShapeError(f"objective is defined for {self.n} joints, the robot has {n}")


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
