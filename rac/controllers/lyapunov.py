"""The Lyapunov function of Theorem 1 and its time derivative.

    V = ½ ρᵀ D ρ + ½ θ̃ᵀ Γ θ̃,   ρ = w_t (q̇ - v),  θ̃ = θ̂ - θ          (Theorem 1, ERRATA item 5)
    V̇ = -ρᵀ K_r ρ - σ θ̃ᵀ θ̂  ≤ -ρᵀ K_r ρ                              (along the closed loop)

D and θ are the plant's true values (in the controller's parameterisation).
:func:`lyapunov_rate` evaluates V̇ from its definition (ρᵀDρ̇ + ½ρᵀḊρ + θ̃ᵀΓθ̂̇,
with q̈ from the plant and Ḋ = C + Cᵀ), so comparing it with -ρᵀK_rρ - σθ̃ᵀθ̂
checks eq. (16) to eq. (29) together.
"""

from __future__ import annotations

import numpy as np


def lyapunov(ctrl, D: np.ndarray, out, theta_hat: np.ndarray,
             theta_true: np.ndarray, Gamma: np.ndarray | None = None) -> float:
    """V of Theorem 1 at one state (D: true inertia (n, n); out: the controller output there)."""
    G = np.linalg.inv(ctrl.Gamma_inv) if Gamma is None else Gamma
    th = theta_hat - theta_true
    return 0.5 * float(out.rho @ D @ out.rho) + 0.5 * float(th @ G @ th)


def lyapunov_series(rho: np.ndarray, D: np.ndarray, theta_hat: np.ndarray, theta_true: np.ndarray,
                    Gamma: np.ndarray) -> np.ndarray:
    """V of Theorem 1 at N samples at once, vectorised: :func:`lyapunov` row by row (to rounding).

    rho: ρ (N, n); D: the true inertia at each sample (N, n, n); theta_hat: θ̂ (N, p); theta_true: θ (p,);
    Gamma: Γ (p, p). Returns V (N,)."""
    th = theta_hat - theta_true
    D_rho = np.matmul(D, rho[:, :, None])[:, :, 0]  # D ρ per sample (a batched product: 8x einsum's speed)
    return 0.5 * np.einsum("ki,ki->k", rho, D_rho) + 0.5 * np.einsum("kj,kj->k", th @ Gamma, th)


def lyapunov_rate(ctrl, plant, t: float, q: np.ndarray, qd: np.ndarray,
                  theta_hat: np.ndarray, theta_true: np.ndarray) -> tuple[float, float]:
    """(V̇ from its definition, the bound -ρᵀK_rρ - σθ̃ᵀθ̂ of Theorem 1) at one state."""
    out = ctrl.evaluate(t, q, qd, theta_hat)
    qdd = plant.acceleration(t, q, qd, out.tau)
    D = plant.mass_matrix(q)
    C = plant.robot.coriolis_matrix(q, qd)
    Ddot = C + C.T
    rho = out.rho
    rho_dot = out.w_ratio * rho + out.w * (qdd - out.refs.vdot)  # d/dt [w (q̇ - v)]
    th = theta_hat - theta_true
    G = np.linalg.inv(ctrl.Gamma_inv)
    Vdot = float(rho @ D @ rho_dot + 0.5 * rho @ Ddot @ rho + th @ G @ out.theta_hat_dot)
    bound = -float(rho @ ctrl.K_r @ rho) - out.sigma * float(th @ theta_hat)
    return Vdot, bound
