"""Gains for a real arm sampled at period T: K_r shaped by the inertia, Γ⁻¹ and T.

The rules come from the sampled loop's fast mode (see :mod:`rac.controllers.adaptation`
for the derivation). With τ held over a period, the velocity error s = q̇ - v obeys
M (s_{k+1} - s_k) ≈ -T K_r s_k + (torque error), so per eigen-direction of M⁻¹K_r it is
multiplied by 1 - T μ, μ an eigenvalue of M⁻¹K_r. Define the **velocity-loop number**

    κ = T λ_max(M⁻¹ K_r)        (dimensionless).

Rules (what :func:`shaped_gains` applies):

1. **K_r = k M(q0)**, k = κ / T (1/s): the velocity loop then has one time constant 1/k
   in every direction, however light a joint is (the wrist of Panda, M₇₇ ≈ 0.0067 kg m²
   at the docs' q0, would otherwise set the limit). Stability needs κ < 2; the
   default κ = 0.1 (k = 100 1/s at 1 kHz) leaves a factor 20 for the change of M(q) along
   the path, unmodelled actuator dynamics and delay, and it keeps c = 1 in the implicit
   adaptation update (which needs κ ≤ 1 for that). A diagonal or scalar K_r is limited by
   the lightest direction: K_r = 50 I on Panda at 1 ms has κ = 8.1 and diverges.
2. **Sample period**: given K_r, T ≤ κ / λ_max(M⁻¹ K_r) (:func:`max_dt`).
3. **Γ⁻¹ = g I** with g such that the continuous fast mode of the adaptation at the
   initial weight w₀ is critically damped: the pair (s, Y θ̃) obeys
   s̈ + k ṡ + ω_f² s = 0 with ω_f² = w₀² g λ_max(M⁻¹ Y Yᵀ), so g = (k / (2 w₀))² /
   λ_max(M⁻¹ Y Yᵀ) for a regressor Y at a representative state. It is a conservative
   start (on Panda at the docs' q0 it gives g ≈ 0.005, and the docs' 4× larger
   0.02 tracks better): a larger g adapts faster with an underdamped fast mode, and with
   the explicit update it needs the cap of :mod:`rac.controllers.weighting` sooner. The implicit
   update is stable for any g and any growth of w_t (measurement noise aside).

These are starting points computed from the model at q0, not guarantees along the path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _checks as chk
from ..errors import ArgumentError, GainError, ShapeError
from .adaptation import velocity_loop_number

#: default velocity-loop number κ = T λ_max(M⁻¹K_r)
KAPPA = 0.1


def _check_positive(x: float, name: str) -> float:
    x = chk.as_float(x, name)
    if not (np.isfinite(x) and x > 0):
        raise GainError(f"{name} must be a finite number > 0, got {x}")
    return float(x)


@chk.renamed_argument("period", "dt")
def velocity_gain(M: np.ndarray, dt: float, kappa: float = KAPPA) -> np.ndarray:
    """K_r = (κ / T) M (n, n), N m s/rad: rule 1 of the module docstring.

    Raises:
        GainError: κ not in (0, 2) (κ ≥ 2 is unstable when sampled) or T ≤ 0.
    """
    _check_positive(dt, "dt (the control period, s)")
    kappa = chk.as_float(kappa, "kappa")
    if not (np.isfinite(kappa) and 0 < kappa < 2):
        raise GainError(f"kappa must be in (0, 2) (a sampled velocity loop is unstable at κ >= 2), got {kappa}")
    M = chk.as_array(M, "M")
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise ShapeError(f"M must be a square matrix, got shape {M.shape}")
    M = chk.gain_matrix(M, M.shape[0], "M")
    return (kappa / dt) * 0.5 * (M + M.T)


def max_dt(K_r: np.ndarray, M: np.ndarray, kappa: float = KAPPA) -> float:
    """The largest control period T = dt (s) with T λ_max(M⁻¹ K_r) ≤ κ: rule 2."""
    kappa = _check_positive(kappa, "kappa")
    M = chk.as_array(M, "M")
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise ShapeError(f"M must be a square matrix, got shape {M.shape}")
    n = M.shape[0]
    return kappa / velocity_loop_number(chk.gain_matrix(K_r, n, "K_r"), chk.gain_matrix(M, n, "M"), 1.0)


def max_period(K_r: np.ndarray, M: np.ndarray, kappa: float = KAPPA) -> float:
    """Deprecated name of :func:`max_dt`."""
    import warnings

    warnings.warn("max_period is deprecated, use max_dt", DeprecationWarning, stacklevel=2)
    return max_dt(K_r, M, kappa)


def adaptation_gain(Y: np.ndarray, M: np.ndarray, k: float, w0: float = 1.0) -> float:
    """g of Γ⁻¹ = g I making the fast adaptation mode critically damped at w₀: rule 3.

    Args:
        Y: regressor (n, p) at a representative state.
        M: inertia (n, n) there.
        k: the velocity-loop rate of K_r = k M (1/s).
        w0: w_t at the start (8.33 for the paper's weighting).
    """
    _check_positive(k, "k")
    _check_positive(w0, "w0")
    M = chk.as_array(M, "M")
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise ShapeError(f"M must be a square matrix, got shape {M.shape}")
    Y = chk.check_finite(chk.as_array(Y, "Y"), "Y")
    if Y.ndim != 2 or Y.shape[0] != M.shape[0]:
        raise ShapeError(f"Y must have shape ({M.shape[0]}, p), got {Y.shape}")
    L = np.linalg.cholesky(chk.gain_matrix(M, M.shape[0], "M"))
    Z = np.linalg.solve(L, Y)  # L⁻¹ Y
    lam = float(np.linalg.eigvalsh(Z @ Z.T)[-1])  # λ_max(M⁻¹ Y Yᵀ)
    if not lam > 0:
        raise GainError("the probe regressor Y is zero: pick a state with motion or gravity")
    return (k / (2.0 * w0)) ** 2 / lam


def _probe(Y, q0: np.ndarray):
    """The regressor matrix of ``shaped_gains``'s ``Y`` argument (a matrix, a controller or a regressor)."""
    from .base import Controller

    if Y is None or isinstance(Y, np.ndarray):
        return Y
    z = np.zeros_like(q0)
    if isinstance(Y, Controller):
        out = Y.evaluate(0.0, q0, z, Y.theta_hat0)
        if getattr(out, "Y", None) is None:
            raise ArgumentError(f"Y = {type(Y).__name__}: this controller's output has no regressor Y; give the "
                                "regressor matrix (n, p) or a regressor object")
        return out.Y
    if callable(getattr(Y, "compute", None)):
        return np.asarray(Y.compute(q0, z, z, z), dtype=float)
    if isinstance(Y, (list, tuple)):
        return Y
    raise ArgumentError(f"Y must be a regressor matrix (n, p), a controller or a regressor object with "
                        f"compute(q, qd, v, a), got {type(Y).__name__}")


@dataclass(frozen=True)
class Gains:
    """Gains from :func:`shaped_gains`.

    Attributes:
        K_r: (n, n), N m s/rad.   k: its rate κ / T (1/s).   kappa: κ.   dt: the control period T (s).
        Gamma_inv: g of Γ⁻¹ = g I, or None when no probe regressor was given.
    """

    K_r: np.ndarray
    k: float
    kappa: float
    dt: float
    Gamma_inv: float | None

    @property
    def period(self) -> float:
        """Deprecated name of :attr:`dt`."""
        import warnings

        warnings.warn("Gains.period is deprecated, use Gains.dt", DeprecationWarning, stacklevel=2)
        return self.dt


@chk.renamed_argument("period", "dt")
def shaped_gains(robot, q0, dt: float, *, kappa: float = KAPPA, Y=None,
                 w0: float = 1.0) -> Gains:
    """K_r = (κ/T) M(q0) and, given a probe regressor ``Y``, the Γ⁻¹ of rule 3.

    Args:
        robot: the controller's model (:class:`rac.robot.Robot`).
        q0: the configuration the inertia is taken at (n,).
        dt: the control (sample) period T (s).
        kappa: κ in (0, 2).
        Y: the probe, one of: the regressor matrix (n, p) at a representative state, e.g.
            ``ctrl.evaluate(0, q0, 0, θ̂).Y``; a controller with a regressor (an
            :class:`~rac.controllers.AdaptiveController`): its Y at t = 0, q0, at rest (the same
            matrix); or a regressor object (``compute``, e.g. :class:`rac.PinocchioRegressor`): its
            Y(q0, 0, 0, 0) at rest (the gravity regressor; zero for a planar arm, which then needs
            the controller's probe).
        w0: w_t at t = 0.
    """
    q0 = robot.check_q(q0, "q0")
    Y = _probe(Y, q0)
    M = robot.mass_matrix(q0)
    K_r = velocity_gain(M, dt, kappa)
    k = kappa / dt
    g = None if Y is None else adaptation_gain(Y, M, k, w0)
    return Gains(K_r=K_r, k=k, kappa=float(kappa), dt=float(dt), Gamma_inv=g)
