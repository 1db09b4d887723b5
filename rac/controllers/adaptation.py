"""Discrete-time updates of θ̂ for a sampled loop: the explicit Euler step of eq. (22) and an
implicit one that stays stable however large w_t grows.

The continuous law is θ̂̇ = -Γ⁻¹ Yᵀ w_t² s - σ Γ⁻¹ θ̂ with s = q̇ - v (eq. (20), eq. (22)),
and τ = Y θ̂ - K_r s (eq. (18)). A sampled loop measures (q, q̇) every T seconds and holds
τ over the period.

**Explicit update** (``update="explicit"``, :meth:`Controller.step`'s default):
τ_k = Y_k θ̂_k - K_r s_k, then θ̂_{k+1} = θ̂_k + T θ̂̇_k.

**Implicit update** (``update="implicit"``): θ̂ enters τ linearly, so the change of θ̂
over one period changes the torque by Y Δθ̂ and, through the arm's inertia D, the next
velocity error by T D⁻¹ Y Δθ̂. Treating this linear-in-θ̂ part implicitly (an implicit
Euler step of eq. (22) in which s_{k+1} is predicted as s_k + T D̂⁻¹ Y Δθ̂),

    Δθ̂_ρ = -T w² Γ⁻¹ Yᵀ (s_k + (T/c) D̂⁻¹ Y Δθ̂_ρ),

whose solution, by the push-through identity (I + A B)⁻¹ A = A (I + B A)⁻¹, needs one
n × n solve; the σ-term of eq. (23) stays explicit:

    Δθ̂ = -T w² Γ⁻¹ Yᵀ (c D̂ + T² w² Y Γ⁻¹ Yᵀ)⁻¹ c D̂ s_k - T σ Γ⁻¹ θ̂_k,     (I)

and the torque of the same sample uses the new estimate: τ_k = Y_k θ̂_{k+1} - K_r s_k.
D̂ is the controller model's inertia M(q) at the sample (``inertia`` may replace it by a
user function) and c ∈ (0, 1] (``inertia_scale``) shrinks it for margin. For T w → 0
(I) is T θ̂̇ of eq. (22) up to O(T³ w⁴): a consistent discretisation of the paper's law.
For w → ∞ the update tends to Y Δθ̂ → -c D̂ s_k / T: the torque correction that would
cancel a fraction c of the velocity error in one period, which is bounded whatever w.

**Why it is stable.** Freeze Y and D over a few periods (they change with q at the
arm's pace; the fast mode is the velocity error / parameter error pair), neglect the
Coriolis coupling, and let K_r = k D (the gain shape of :mod:`rac.controllers.gains`), κ = T k. With
z = Y θ̃ the torque error (θ̃ = θ̂ - θ) and τ held over the period, D(s_{k+1} - s_k) =
T (z_applied - K_r s_k). In the eigen-coordinates of D^(-1/2) Y Γ⁻¹ Yᵀ D^(-1/2) (eigenvalues
g_i) the loop splits into scalar modes with α_i = T² w² g_i ≥ 0 (α = (ω_f T)² of
:mod:`rac.controllers.weighting`). Per mode, with ζ = T D^(-1/2) z and s̄ = D^(1/2) s:

* explicit: ζ⁺ = ζ - α s̄, s̄⁺ = s̄ + ζ - κ s̄. The characteristic polynomial
  λ² - (2 - κ) λ + (1 - κ + α) is Schur-stable iff 0 < κ < 2 and α < κ: w_t must stay
  below √(k / (T g_max)), a cap that every growing w_t eventually crosses.
* implicit (D̂ = D): ζ⁺ = ζ - β s̄, s̄⁺ = s̄ + ζ⁺ - κ s̄ with β = α / (1 + α / c) ∈ [0, c)
  for **every** w. The polynomial λ² - (2 - β - κ) λ + (1 - κ) is Schur-stable iff
  0 < κ < 2 and β < 4 - 2κ (Jury), which holds at every w_t as soon as c ≤ 4 - 2κ.

So the implicit update needs no cap on w_t, only a sampled velocity loop (κ < 2) and
c ≤ 4 - 2κ. ``inertia_scale="auto"`` (the default) takes c = min(1, 2 - κ), half that bound,
from κ = T λ_max(D̂⁻¹ K_r), recomputed every :data:`AUTO_REFRESH` samples (floored at
:data:`C_MIN`): c = 1 for gains that follow the rule κ ≤ 1 of :mod:`rac.controllers.gains`,
c = 0.19 for the paper's RPR gains at q0 and 1 kHz (K_r = 50 I, λ_min(D) = 0.0276 kg m²,
κ = 1.81). A model inertia that is wrong by D̂ = D / r scales β by 1/r (β < c / r): the
update stays stable for a model up to (4 - 2κ)/c times heavier than the arm (2× at
κ = 1, c = 1); a model lighter than the arm is always on the safe side. The σ-term of
eq. (23) is applied explicitly; it is a contraction for T σ λ_max(Γ⁻¹) < 2.

Beyond this frozen-coefficient argument (time-varying Y, the Coriolis terms, the slow
adaptation mode) the claim is checked by simulation: the README table and
``tests/test_adaptation.py`` run the paper's unbounded w_t at 1 kHz on the RPR arm and on
Panda with a payload the model does not have. As w_t grows, Y Δθ̂ tends to the discrete
integral action -c D̂ s_k / T: the loop behaves like a stiff velocity-error integrator, so
measurement noise on q̇ passes into τ with that gain and makes θ̂ drift along the
directions Y excites only briefly. Stability with respect to sampling is not robustness
to noise: with noisy measurements keep θ̂ bounded (eq. (23)'s σ-modification with a σ0
that matters against w_t², or a cap on w_t as a noise/accuracy trade-off); the README
gives measured figures.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .. import _checks as chk
from ..errors import GainError, ShapeError

UPDATES = ("explicit", "implicit")

_DPOSV = []  # LAPACK's dposv, imported on first use (scipy takes ~0.3 s to import: only the implicit update pays)


def _posv():
    """scipy's ``dposv`` (the Cholesky solve of the implicit update), imported once, when first needed."""
    if not _DPOSV:
        from scipy.linalg.lapack import dposv

        _DPOSV.append(dposv)
    return _DPOSV[0]


#: floor of the automatic c where κ ≥ 1.95 (the velocity loop itself is then at its limit)
C_MIN = 0.05
#: the automatic c is recomputed every this many samples (κ needs an n × n eigenproblem)
AUTO_REFRESH = 20


def check_update(update: str, inertia_scale) -> None:
    """Validate the ``update`` and ``inertia_scale`` arguments of the controller."""
    if update not in UPDATES:
        raise GainError(f"update must be one of {', '.join(UPDATES)}, got {update!r}")
    if isinstance(inertia_scale, str):
        if inertia_scale != "auto":
            raise GainError(f"inertia_scale must be 'auto' or a number in (0, 1], got {inertia_scale!r}")
    elif not (np.isfinite(inertia_scale) and 0 < inertia_scale <= 1):
        raise GainError(f"inertia_scale (c of the implicit update) must be 'auto' or in (0, 1], got {inertia_scale}")


@chk.renamed_argument("period", "dt")
def velocity_loop_number(K_r: np.ndarray, D: np.ndarray, dt: float) -> float:
    """κ = T λ_max(D⁻¹ K_r): the sampled velocity loop needs κ < 2 (module docstring)."""
    L = np.linalg.cholesky(D)
    Li = np.linalg.inv(L)
    return float(dt * np.linalg.eigvalsh(Li @ K_r @ Li.T)[-1])


@chk.renamed_argument("period", "dt")
def auto_inertia_scale(K_r: np.ndarray, D_hat: np.ndarray, dt: float) -> float:
    """c = min(1, (4 - 2κ)/2), half the stability bound c < 4 - 2κ, floored at C_MIN."""
    kappa = velocity_loop_number(K_r, D_hat, dt)
    return float(min(1.0, max(2.0 - kappa, C_MIN)))


@chk.renamed_argument("period", "dt")
def implicit_increment(Y: np.ndarray, s: np.ndarray, w: float, Gamma_inv: np.ndarray, D_hat: np.ndarray,
                       dt: float, sigma: float, theta_hat: np.ndarray, inertia_scale: float = 1.0) -> np.ndarray:
    """Δθ̂ (p,) of the implicit update, update (I) of the module docstring.

    Args:
        Y: regressor (n, p) at the sample.
        s: q̇ - v (n,).
        w: w_t.
        Gamma_inv: Γ⁻¹ (p, p).
        D_hat: model inertia D̂ (n, n), SPD.
        dt: the control period T (s).
        sigma: σ of eq. (23) at θ̂_k.
        theta_hat: θ̂_k (p,).
        inertia_scale: c in (0, 1].
    """
    PYt = Gamma_inv @ Y.T  # (p, n)
    cD = inertia_scale * D_hat
    Tw2 = dt * w * w
    S = cD + (dt * Tw2) * (Y @ PYt)  # c D̂ + T² w² Y Γ⁻¹ Yᵀ, SPD
    r = cD @ s
    _, x, info = _posv()(S, r)  # Cholesky solve, ~1 µs (numpy's solve: ~4 µs of Python around LAPACK)
    if info != 0:  # S not numerically SPD (a user inertia function that is not): LU as before
        x = np.linalg.solve(S, r)
    d = -Tw2 * (PYt @ x)
    if sigma:
        d -= (dt * sigma) * (Gamma_inv @ theta_hat)
    return d


def implicit_step(ctrl, t: float, q: np.ndarray, qd: np.ndarray, dt: float,
                  inertia: Callable[[np.ndarray], np.ndarray] | None = None):
    """One sample with the implicit update: evaluate at θ̂_k, solve (I), apply τ with θ̂_{k+1}.

    The readable reference, and the damped mode's path; :meth:`AdaptiveController.step` runs the
    same update on its hot path's intermediates (``tests/test_adaptation.py`` pins the two, 1e-12).

    Returns the controller's output with ``tau`` = Y θ̂_{k+1} - K_r s and ``theta_hat_dot``
    = Δθ̂ / T (the rate actually applied over the period). The caller stores it and
    advances θ̂. (:func:`rac.simulate_sampled` records θ̂_k, the estimate before the step,
    next to this τ_k.)
    """
    out = ctrl.evaluate(t, q, qd, ctrl.theta_hat)
    if not ctrl.adapt:
        return out
    D_hat = inertia_at(inertia, ctrl.robot, q)
    s = qd - out.refs.v
    c = inertia_scale_now(ctrl, D_hat, dt, restart=ctrl.last_output is None)
    d = implicit_increment(out.Y, s, out.w, ctrl.Gamma_inv, D_hat, dt, out.sigma, ctrl.theta_hat, c)
    out.tau = out.tau + out.Y @ d
    out.theta_hat_dot = d / dt
    return out


def checked_inertia(D, n: int) -> np.ndarray:
    """A user's D̂ (``inertia(q)``) as an (n, n) float array, symmetric to round-off, or an error
    that says what is wrong (update (I) assumes D̂ symmetric positive definite; the solves read
    one triangle of it)."""
    try:
        D = np.asarray(D, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(f"inertia(q) must return an ({n}, {n}) matrix, got {type(D).__name__}") from None
    if D.shape != (n, n):
        raise ShapeError(f"inertia(q) must return an ({n}, {n}) matrix, got shape {D.shape}")
    scale = float(np.abs(D).max()) if D.size else 0.0
    if not np.isfinite(scale) or float(np.abs(D - D.T).max()) > 1e-12 * scale:
        raise GainError("inertia(q) must return a finite symmetric matrix (the implicit update's D̂ is SPD), "
                        f"got max |D - Dᵀ| = {float(np.abs(D - D.T).max()):.3g} with max |D| = {scale:.3g}")
    return D


def inertia_at(inertia, robot, q: np.ndarray) -> np.ndarray:
    """D̂(q) of the implicit update: a user's ``inertia(q)`` (checked), or None for the model's M(q)."""
    return checked_inertia(inertia(q), robot.nq) if inertia is not None else robot.mass_matrix(q)


def inertia_scale_now(ctrl, D_hat, dt: float, restart: bool) -> float:
    """c of this sample: the controller's ``inertia_scale``, or for ``"auto"`` c = min(1, 2 - κ)
    (:func:`auto_inertia_scale`) recomputed every :data:`AUTO_REFRESH` samples and when
    ``restart`` is true (the first sample, or the first after a reset): M(q) moves slowly.
    ``D_hat`` is D̂ (n, n), or a function of no arguments that gives it (called only to refresh)."""
    c = ctrl.inertia_scale
    if c != "auto":
        return c
    k, c_old = getattr(ctrl, "_auto_c", (0, None))
    if c_old is None or restart or k >= AUTO_REFRESH:
        k, c_old = 0, auto_inertia_scale(ctrl.K_r, D_hat() if callable(D_hat) else D_hat, dt)
    ctrl._auto_c = (k + 1, c_old)
    return c_old
