"""Reference joint velocity v and acceleration a (eq. (27), eq. (28), eq. (29)).

.. math::

    u &= \\dot x_d - \\gamma e, \\qquad \\dot u = \\ddot x_d - \\gamma \\dot e \\\\
    v &= J^+ u + \\lambda P_J \\nabla H                                          && \\text{(eq. (28))} \\\\
    \\dot v &= J^+ \\dot u + \\tfrac{d J^+}{dt} u + \\lambda P_J \\nabla^2 H \\dot q
              + \\lambda \\dot P_J \\nabla H                                    && \\text{(eq. (29))} \\\\
    a &= \\dot v - (\\dot q - v)\\, \\dot w_t / w_t                              && \\text{(eq. (27))}

Implementation note: with g = ∇H, h = ∇²H q̇, y = u - λ J g and
z = J̇ᵀ (J Jᵀ)⁻¹ y + λ h, the formulas of section 4.2 for d(J⁺)/dt and Ṗ_J give

    v = λ g + J⁺ y,
    v̇ = z + J⁺ (u̇ - J̇ v - J z),

which needs only matrix-vector products (no n×n matrix is formed). The test suite
checks v̇ against a finite difference of v along trajectories.

Damped mode (``damping=`` a :class:`rac.task.redundancy.Damping`): J⁺ becomes
J# = Jᵀ B, B = (J Jᵀ + λ² I)⁻¹, and (J Jᵀ)⁻¹ becomes B in the formulas above; the
derivative of λ² adds one term (with b = B y):

    v̇ = z + J# (u̇ - J̇ v - J z - (dλ²/dt) b).

Outside the damped region λ² = dλ²/dt = 0 and both modes agree exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..task.redundancy import MIN_SINGULAR_VALUE, Damping, damped_pseudo_inverse, pseudo_inverse
from ..task.tasks import TaskState


@dataclass
class References:
    """v, v̇, a and the intermediate quantities at one state.

    Attributes:
        v: reference velocity (n,) (eq. (28)).
        vdot: its exact time derivative (n,).
        a: reference acceleration (n,) (eq. (2)7/29).
        e: task error (m,) (eq. (8)).
        edot: its time derivative (m,).
        J_pinv: J⁺ (n, m).
        grad: ∇H (n,).
        damping: λ² of the damped mode (0 when undamped or in the raising mode).
    """

    v: np.ndarray
    vdot: np.ndarray
    a: np.ndarray
    e: np.ndarray
    edot: np.ndarray
    J_pinv: np.ndarray
    grad: np.ndarray
    damping: float = 0.0


def reference_velocity(
    J: np.ndarray, e: np.ndarray, xd_dot: np.ndarray, grad: np.ndarray, gamma: float, lam: float,
    min_singular_value: float = MIN_SINGULAR_VALUE, damping: Damping | None = None,
) -> np.ndarray:
    """v = J⁺(ẋ_d - γ e) + λ P_J ∇H (eq. (28)), shape (n,) (J# for J⁺ with ``damping``)."""
    Jp = pseudo_inverse(J, min_singular_value)[0] if damping is None else damped_pseudo_inverse(J, None, damping).J_pinv
    return Jp @ (xd_dot - gamma * e) + lam * (grad - Jp @ (J @ grad))


def compute_references(
    state: TaskState,
    e: np.ndarray,
    edot: np.ndarray,
    xd_dot: np.ndarray,
    xd_ddot: np.ndarray,
    qd: np.ndarray,
    grad: np.ndarray,
    hess: np.ndarray,
    gamma: float,
    lam: float,
    w_ratio: float,
    min_singular_value: float = MIN_SINGULAR_VALUE,
    damping: Damping | None = None,
) -> References:
    """v (eq. (28)), v̇ and a (eq. (27), eq. (29)) from the task kinematics at one state.

    Args:
        state: task kinematics (J (m, n), J̇ (m, n)).
        e, edot: task error and its derivative (m,).
        xd_dot, xd_ddot: desired task velocity and acceleration (m,).
        qd: measured joint velocity (n,).
        grad, hess: ∇H (n,) and ∇²H (n, n) at q.
        gamma: γ > 0 of eq. (9), 1/s.
        lam: λ ≠ 0 of eq. (9).
        w_ratio: ẇ_t / w_t (1/s) of the weighting function (0 for w_t = 1).
        min_singular_value: raise below this σ_min(J) (raising mode).
        damping: None (raising mode) or the schedule of the damped mode (module docstring).

    Raises:
        SingularJacobianError: J is near-singular (raising mode only; see rac.task.redundancy).
    """
    J, Jdot = state.J, state.Jdot
    if damping is None:
        Jp, A = pseudo_inverse(J, min_singular_value)
        lam2 = lam2_dot = 0.0
    else:  # damped mode: A is (J Jᵀ + λ² I)⁻¹
        d = damped_pseudo_inverse(J, Jdot, damping)
        Jp, A, lam2, lam2_dot = d.J_pinv, d.B, d.damping, d.damping_rate
    lg = lam * grad
    u = xd_dot - gamma * e
    y = u - J @ lg
    Jpy = Jp @ y
    v = lg + Jpy  # eq. (28): J⁺u + λ P_J ∇H = λ∇H + J⁺(u - λ J ∇H)
    b = A @ y
    z = Jdot.T @ b + hess @ (lam * qd)
    w = xd_ddot - gamma * edot - Jdot @ v - J @ z
    if lam2_dot:
        w -= lam2_dot * b  # damped mode: the derivative of λ²
    vdot = z + Jp @ w  # eq. (29), first four terms
    a = vdot - (qd - v) * w_ratio  # eq. (27): the last term of eq. (29)
    return References(v=v, vdot=vdot, a=a, e=e, edot=edot, J_pinv=Jp, grad=grad, damping=lam2)


def fused_references(J: np.ndarray, Jdot: np.ndarray, A: np.ndarray, u: np.ndarray, udot: np.ndarray,
                     lg, lhqd, qd: np.ndarray, w_ratio: float):
    """v (eq. (28)), v̇ and a (eq. (27), eq. (29)) in a few products: the controller's hot path.

    The algebra of the module docstring with b = (J Jᵀ)⁻¹ y and c = (J Jᵀ)⁻¹ (u̇ - J̇ v - J z):

        v = λ∇H + Jᵀ b,   z = J̇ᵀ b + λ ∇²H q̇,   v̇ = z + Jᵀ c,   a = v̇ - (q̇ - v) ẇ/w,

    with row-vector products (b.dot(J) = Jᵀ b), which numpy runs fastest on small arrays.

    Args:
        J, Jdot: task Jacobian and its derivative (m, n).
        A: (J Jᵀ)⁻¹ (m, m) (:func:`rac.task.redundancy.gram_inverse`).
        u, udot: ẋ_d - γ e and ẍ_d - γ ė (m,).
        lg: λ ∇H (n,), or None for H = 0.
        lhqd: λ ∇²H q̇ (n,), or None for H = 0.
        qd: joint velocity (n,).
        w_ratio: ẇ_t / w_t (1/s).

    Returns:
        (v, v̇, a, s = q̇ - v), each (n,).
    """
    if lg is None:
        b = A.dot(u)
        v = b.dot(J)  # eq. (28) with ∇H = 0
        z = b.dot(Jdot)
    else:
        b = A.dot(u - J.dot(lg))
        v = lg + b.dot(J)  # eq. (28)
        z = b.dot(Jdot) + lhqd
    vdot = z + A.dot(udot - Jdot.dot(v) - J.dot(z)).dot(J)  # eq. (29)
    s = qd - v
    a = vdot - s * w_ratio if w_ratio else vdot  # eq. (27)
    return v, vdot, a, s
