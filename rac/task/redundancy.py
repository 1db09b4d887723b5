"""Redundancy quantities of section 2.1 and their time derivatives (section 4.2).

For a full-rank task Jacobian J (m, n), m < n, r = n - m:

* right pseudo-inverse  J⁺ = Jᵀ (J Jᵀ)⁻¹                       (section 2.1)
* null-space projector  P_J = I_n - J⁺ J,  J P_J = 0             (eq. (3))
* orthonormal null-space basis N_J (n, r), J N_J = 0, N_Jᵀ N_J = I_r,
  N_J N_Jᵀ = P_J, and [J; N_Jᵀ]⁻¹ = [J⁺  N_J]                  (eq. (4), eq. (5))
* d(J⁺)/dt = -J⁺ J̇ J⁺ + P_J J̇ᵀ (J Jᵀ)⁻¹                         (section 4.2)
* Ṗ_J = -(d(J⁺)/dt) J - J⁺ J̇                                     (section 4.2)

Singularities: J⁺ does not exist where J loses rank. rac does **not**
regularise silently: :func:`pseudo_inverse` raises
:class:`~rac.errors.SingularJacobianError` when the smallest singular value of J
is (up to a factor √m) below ``min_singular_value``. The test used is
trace((J Jᵀ)⁻¹) > 1/σ², which costs nothing beyond the inverse itself and
bounds 1/σ_min² within a factor m.

**Damped mode** (opt-in, :class:`Damping`, :func:`damped_pseudo_inverse`): the damped
least-squares inverse (Nakamura & Hanafusa 1986, Wampler 1986)

    J# = Jᵀ (J Jᵀ + λ² I)⁻¹,

with λ² scheduled on the smallest singular value σ of J (threshold ε, largest
damping λ_max; Maciejewski & Klein's schedule, squared so it is C¹):

    λ² = 0                          for σ ≥ ε   (J# = J⁺ exactly: the paper's law)
    λ² = λ_max² (1 - σ²/ε²)²        for σ < ε   (λ² = λ_max² at σ = 0).

λ² is a polynomial in σ² = μ_min(J Jᵀ), continuous with its first derivative at
σ = ε, and J Jᵀ + λ² I ≥ λ_max² I > 0, so J# is finite everywhere (never NaN). Its
time derivative, needed by eq. (29), is

    d(J#)/dt = J̇ᵀ B - J# (J̇ Jᵀ + J J̇ᵀ + (dλ²/dt) I) B,   B = (J Jᵀ + λ² I)⁻¹,
    dλ²/dt = (dλ²/dμ) μ̇,  μ̇ = 2 uᵀ J̇ Jᵀ u   (u the unit eigenvector of μ_min),

exact where μ_min is a simple eigenvalue (rac.controllers.references uses it; the tests check
v̇ against a finite difference of v through the damped region). The price: inside
the region J J# = A (A + λ² I)⁻¹ ≠ I, so the task is tracked only approximately
there (the usual trade-off of damped least squares) and P = I - J# J is no longer an
exact projector.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import GainError, SingularJacobianError

#: default threshold on the smallest singular value of J
MIN_SINGULAR_VALUE = 1e-4


@dataclass
class Redundancy:
    """J⁺, P_J, (J Jᵀ)⁻¹ and their time derivatives at one state.

    Attributes:
        J_pinv: J⁺ (n, m).
        P: P_J (n, n).
        JJt_inv: (J Jᵀ)⁻¹ (m, m).
        J_pinv_dot: d(J⁺)/dt (n, m), or None if J̇ was not given.
        P_dot: Ṗ_J (n, n), or None.
    """

    J_pinv: np.ndarray
    P: np.ndarray
    JJt_inv: np.ndarray
    J_pinv_dot: np.ndarray | None = None
    P_dot: np.ndarray | None = None


def gram_inverse(J: np.ndarray, min_singular_value: float = MIN_SINGULAR_VALUE) -> np.ndarray:
    """(J Jᵀ)⁻¹ (m, m), the factor of J⁺ = Jᵀ (J Jᵀ)⁻¹ (section 2.1).

    Args:
        J: (m, n) with m < n.
        min_singular_value: raise below this (see the module docstring).

    Raises:
        SingularJacobianError: J is singular or nearly so; never returns NaN.
    """
    JJt = J.dot(J.T)
    m = JJt.shape[0]
    # m = 2, 3: closed-form inverse in Python floats (numpy's inv costs ~10 µs on tiny matrices)
    A = None
    tr = math.inf
    if m == 2:
        (a, b), (_, d) = JJt.tolist()
        det = a * d - b * b
        if det > 0:
            k = 1.0 / det
            A = np.array((d * k, -b * k, -b * k, a * k)).reshape(2, 2)  # flat, then reshaped: ~0.4 µs less
            tr = (a + d) * k
    elif m == 3:
        (a, b, c), (_, d, e), (_, _, f) = JJt.tolist()
        A00, A01, A02 = d * f - e * e, c * e - b * f, b * e - c * d
        A11, A12, A22 = a * f - c * c, b * c - a * e, a * d - b * b
        det = a * A00 + b * A01 + c * A02
        if det > 0:
            k = 1.0 / det
            A01, A02, A12 = A01 * k, A02 * k, A12 * k
            A = np.array((A00 * k, A01, A02, A01, A11 * k, A12, A02, A12, A22 * k)).reshape(3, 3)
            tr = (A00 + A11 + A22) * k
    else:
        try:
            A = np.linalg.inv(JJt)
            tr = float(np.trace(A))
        except np.linalg.LinAlgError:
            A = None
    if A is None or not math.isfinite(tr) or tr <= 0 or tr * min_singular_value**2 > 1.0:
        smin = np.sqrt(max(np.linalg.eigvalsh(JJt)[0], 0.0)) if np.isfinite(JJt).all() else float("nan")
        raise SingularJacobianError(
            f"task Jacobian is near-singular: smallest singular value {smin:.3g} < {min_singular_value:.3g}"
        )
    return A


def pseudo_inverse(J: np.ndarray, min_singular_value: float = MIN_SINGULAR_VALUE) -> tuple[np.ndarray, np.ndarray]:
    """J⁺ = Jᵀ (J Jᵀ)⁻¹ and (J Jᵀ)⁻¹ (section 2.1).

    Args:
        J: (m, n) with m < n.
        min_singular_value: raise below this (see the module docstring).

    Returns:
        (J⁺ (n, m), (J Jᵀ)⁻¹ (m, m)).

    Raises:
        SingularJacobianError: J is singular or nearly so; never returns NaN.
    """
    A = gram_inverse(J, min_singular_value)
    return J.T @ A, A


@dataclass(frozen=True)
class Damping:
    """The damping schedule of the damped mode (see the module docstring).

    Args:
        threshold: ε > 0, the smallest singular value of J below which damping starts
            (units of J: m/rad for position rows, 1 for rotation rows).
        max_damping: λ_max > 0, the damping factor at σ_min = 0 (same units).
    """

    threshold: float = 0.02
    max_damping: float = 0.02

    def __post_init__(self):
        from .._checks import as_float

        for name in ("threshold", "max_damping"):
            v = as_float(getattr(self, name), f"Damping {name}")
            object.__setattr__(self, name, v)
            if not (np.isfinite(v) and v > 0):
                raise GainError(f"Damping {name} must be a finite number > 0, got {v}")

    def schedule(self, mu: float) -> tuple[float, float]:
        """(λ², dλ²/dμ) at μ = σ_min² (m²/rad² for position rows)."""
        eps2 = self.threshold**2
        if mu >= eps2:
            return 0.0, 0.0
        c = 1.0 - max(mu, 0.0) / eps2
        l2 = self.max_damping**2
        return l2 * c * c, -2.0 * l2 * c / eps2


@dataclass
class DampedInverse:
    """Result of :func:`damped_pseudo_inverse`.

    Attributes:
        J_pinv: J# (n, m) (= J⁺ when undamped).
        B: (J Jᵀ + λ² I)⁻¹ (m, m).
        damping: λ² (0 outside the damped region).
        damping_rate: dλ²/dt along J̇ (0 outside).
        sigma_min: σ_min(J), or None where the cheap test showed σ_min ≥ ε without computing it.
    """

    J_pinv: np.ndarray
    B: np.ndarray
    damping: float
    damping_rate: float
    sigma_min: float | None


def damped_pseudo_inverse(J: np.ndarray, Jdot: np.ndarray | None, damping: Damping) -> DampedInverse:
    """J# = Jᵀ (J Jᵀ + λ² I)⁻¹ with λ² from ``damping`` and dλ²/dt (module docstring).

    Where σ_min ≥ ε (the common case, decided by the trace test of :func:`pseudo_inverse`
    at no extra cost) this is J⁺ exactly with λ² = dλ²/dt = 0. Otherwise J Jᵀ is
    eigen-decomposed (m × m). Never raises on rank loss and never returns NaN.

    Args:
        J: (m, n), m < n.   Jdot: J̇ (m, n) for dλ²/dt, or None (rate 0).
    """
    try:
        Jp, A = pseudo_inverse(J, damping.threshold)
        return DampedInverse(Jp, A, 0.0, 0.0, None)
    except SingularJacobianError:
        pass
    A = J @ J.T
    mu, U = np.linalg.eigh(A)
    mu0 = max(float(mu[0]), 0.0)
    l2, dl2 = damping.schedule(mu0)
    B = (U / (np.maximum(mu, 0.0) + l2)) @ U.T if l2 > 0 else (U / mu) @ U.T
    rate = 0.0
    if Jdot is not None and dl2 != 0.0:
        u = U[:, 0]
        rate = dl2 * 2.0 * float(u @ (Jdot @ (J.T @ u)))  # dλ²/dμ · μ̇
    return DampedInverse(J.T @ B, B, l2, rate, float(np.sqrt(mu0)))


def null_projector(J: np.ndarray, J_pinv: np.ndarray) -> np.ndarray:
    """P_J = I_n - J⁺ J (n, n) (eq. (3))."""
    P = -J_pinv @ J
    P[np.diag_indices_from(P)] += 1.0
    return P


def pseudo_inverse_derivative(J_pinv: np.ndarray, P: np.ndarray, JJt_inv: np.ndarray, Jdot: np.ndarray) -> np.ndarray:
    """d(J⁺)/dt = -J⁺ J̇ J⁺ + P_J J̇ᵀ (J Jᵀ)⁻¹ (n, m) (section 4.2)."""
    return -J_pinv @ (Jdot @ J_pinv) + P @ (Jdot.T @ JJt_inv)


def projector_derivative(J: np.ndarray, J_pinv: np.ndarray, J_pinv_dot: np.ndarray, Jdot: np.ndarray) -> np.ndarray:
    """Ṗ_J = -(d(J⁺)/dt) J - J⁺ J̇ (n, n) (section 4.2)."""
    return -J_pinv_dot @ J - J_pinv @ Jdot


def redundancy(J: np.ndarray, Jdot: np.ndarray | None = None,
               min_singular_value: float = MIN_SINGULAR_VALUE) -> Redundancy:
    """All of J⁺, P_J, (J Jᵀ)⁻¹ and, if J̇ is given, d(J⁺)/dt and Ṗ_J."""
    J_pinv, A = pseudo_inverse(J, min_singular_value)
    P = null_projector(J, J_pinv)
    if Jdot is None:
        return Redundancy(J_pinv, P, A)
    dJp = pseudo_inverse_derivative(J_pinv, P, A, Jdot)
    return Redundancy(J_pinv, P, A, dJp, projector_derivative(J, J_pinv, dJp, Jdot))


def _generalized_cross(J: np.ndarray) -> np.ndarray:
    """The vector of signed m×m minors of J (m, m+1): orthogonal to every row of J.

    For m = 2, n = 3 it is J₁ᵀ × J₂ᵀ (eq. (56)). It is a polynomial in the entries
    of J, hence continuous along any path, with norm √det(J Jᵀ).
    """
    m, n = J.shape
    out = np.empty(n)
    for i in range(n):
        out[i] = (-1) ** (i + m) * np.linalg.det(np.delete(J, i, axis=1))
    return out


def null_space_basis(J: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
    """Orthonormal basis N_J (n, r) of ker(J) (eq. (3), eq. (4)).

    For r = 1 the basis is the normalised generalised cross product of the rows of J
    (eq. (56) for the RPR arm), whose sign is continuous along any path where J keeps
    full rank. For r > 1 a basis from the SVD is returned; pass the basis of the
    previous sample as ``previous`` to get the one closest to it (orthogonal
    Procrustes), which makes a sequence of bases continuous.
    For r = 1 ``previous`` only flips the sign if that makes N_J closer to it.
    """
    m, n = J.shape
    r = n - m
    if r < 1:
        raise ValueError(f"J has shape {J.shape}: no null space (need m < n)")
    if r == 1:
        c = _generalized_cross(J)
        nrm = np.linalg.norm(c)
        if nrm < 1e-12:
            raise SingularJacobianError("J has lost rank: its null space is more than one-dimensional")
        N = (c / nrm)[:, None]
        if previous is not None and float(previous[:, 0] @ N[:, 0]) < 0.0:
            N = -N
        return N
    _, s, Vt = np.linalg.svd(J)
    if s[-1] < 1e-12:
        raise SingularJacobianError("J has lost rank: the null space has dimension > n - m")
    N = Vt[m:].T.copy()
    if previous is not None:
        U, _, Wt = np.linalg.svd(N.T @ previous)
        N = N @ (U @ Wt)
    return N
