"""The adaptive controller of Luo, Ahmad & Zribi: eq. (18), eq. (20), eq. (22), eq. (23).

.. math::

    \\tau &= Y(q, \\dot q, v, a)\\, \\hat\\theta - K_r (\\dot q - v)                      && \\text{(eq. (18))} \\\\
    \\rho &= w_t (\\dot q - v)                                                            && \\text{(eq. (20))} \\\\
    \\dot{\\hat\\theta} &= -\\Gamma^{-1} Y^T \\rho\\, w_t - \\sigma(t) \\Gamma^{-1} \\hat\\theta  && \\text{(eq. (22))} \\\\
    \\sigma(t) &= 0 \\text{ if } \\|\\hat\\theta\\| \\le \\bar\\theta, \\; \\sigma_0 \\text{ otherwise} && \\text{(eq. (23))}

with v from eq. (28) and a from eq. (27) and eq. (29) (:mod:`rac.references`).

Two ways to drive it:

* :meth:`AdaptiveController.evaluate` is a pure function of (t, q, q̇, θ̂) returning τ
  and θ̂̇: the right-hand side of the closed-loop ODE whose state is (q, q̇, θ̂)
  (used by :mod:`rac.sim`).
* :meth:`AdaptiveController.step` is for a user's own torque loop: it takes the
  measured t, q, q̇ and the period dt, returns τ and advances its own θ̂ by one
  explicit Euler step (zero-order hold). See :mod:`rac.weighting` for the w_max a
  sampled loop needs.

``adapt=False`` freezes θ̂: the non-adaptive variant of section 6.4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._checks import as_vector, gain_matrix
from ..errors import GainError, ShapeError
from ..objectives import Zero, check_objective
from ..redundancy import MIN_SINGULAR_VALUE, Damping
from ..references import References, compute_references
from ..robot import Robot
from ..tasks import Task, TaskState
from ..weighting import Constant, Weighting
from .adaptation import check_update, implicit_step
from .base import Controller, ControllerOutput, check_parts, numbers
from .lyapunov import lyapunov


@dataclass(kw_only=True)
class ControlOutput(ControllerOutput):
    """Everything one evaluation of the adaptive law computed.

    Besides :class:`~rac.controllers.ControllerOutput`'s τ (eq. (18)), θ̂̇ (eq. (22); zeros
    when adaptation is off), x, x_d, e and ``signals`` (v, a, rho, w, sigma, damping):

    Attributes:
        refs: v, v̇, a, e, ė (:class:`rac.references.References`).
        state: the task kinematics (x, J, J̇).
        Y: regressor (n, p).
        w: w_t.
        w_ratio: ẇ_t / w_t (1/s).
        rho: ρ = w_t (q̇ - v) (n,) (eq. (20)).
        sigma: σ(t) of eq. (23).
        target: the desired task value as the path gives it (an SE3 for a Pose task).
    """

    refs: References
    state: TaskState
    Y: np.ndarray
    w: float
    w_ratio: float
    rho: np.ndarray
    sigma: float
    target: object


class AdaptiveController(Controller):
    """The adaptive law of eq. (18), eq. (20), eq. (21), eq. (22), eq. (23) on any redundant arm.

    Args:
        task: the end-effector task (its robot is the controller's model).
        trajectory: object with ``sample(t) -> (x_d, ẋ_d, ẍ_d)``.
        regressor: object with ``compute(q, q̇, v, a) -> Y (n, p)`` and ``n_params``
            (:class:`rac.regressor.PinocchioRegressor` or :class:`rac.rpr.RPRRegressor`).
        K_r: velocity-error gain, SPD (n, n) (scalar or diagonal accepted), N m s/rad.
        Gamma_inv: adaptation gain Γ⁻¹, SPD (p, p) (scalar or diagonal accepted).
        gamma: γ > 0 of eq. (9), 1/s.
        lam: λ ≠ 0 of eq. (9) (λ < 0 descends H).
        objective: H(q) with gradient/Hessian (default: none, H = 0).
        weighting: w_t (default constant 1).
        theta_bar: θ̄ of eq. (23) (default ∞: no σ-modification).
        sigma0: σ0 ≥ 0 of eq. (23).
        sigma_width: δ in [0, 1). 0 gives eq. (23) exactly (σ jumps from 0 to σ0 at ‖θ̂‖ = θ̄).
            δ > 0 lets σ rise linearly from 0 at ‖θ̂‖ = (1 - δ) θ̄ to σ0 at θ̄, and keeps
            σ = σ0 above θ̄ as eq. (23) does. An error-controlled integrator can follow
            this; the jump of eq. (23) makes θ̂ slide on the sphere ‖θ̂‖ = θ̄ (a Filippov
            sliding mode), where an integrator's step collapses. Theorem 1's
            V̇ ≤ -ρᵀK_rρ still holds provided (1 - δ) θ̄ > ‖θ‖, since σ > 0 only where
            ‖θ̂‖ > ‖θ‖.
        theta_hat0: initial estimate (p,) (default zeros).
        adapt: False freezes θ̂ (the non-adaptive variant, section 6.4).
        min_singular_value: below this σ_min(J) the controller raises SingularJacobianError
            (the default, raising mode: the paper's law, never regularised).
        damping: a :class:`rac.redundancy.Damping` schedule selects the damped mode instead:
            near singularities J⁺ becomes the damped inverse Jᵀ(J Jᵀ + λ² I)⁻¹ (with a
            consistent a, eq. (29)), never raising and never NaN. λ² is recorded as the signal
            ``damping`` (0 wherever the law is the paper's; always 0 in the raising mode).
        update: how :meth:`step` advances θ̂ in a sampled loop: ``"explicit"`` (θ̂ += T θ̂̇,
            the default) or ``"implicit"`` (:mod:`rac.controllers.adaptation`: stable at any
            w_t, no cap needed; τ of the sample uses the updated θ̂). :meth:`evaluate` and the
            continuous simulator are unaffected.
        inertia_scale: c in (0, 1] of the implicit update, or ``"auto"`` (default): c =
            min(1, 2 - κ) with κ = T λ_max(D̂⁻¹ K_r), half its stability bound (refreshed every 20 samples).
        inertia: function q -> D̂ (n, n) for the implicit update (default: the controller
            model's M(q)).

    Raises:
        GainError: a gain that is not SPD, γ ≤ 0, λ = 0, θ̄ ≤ 0 or σ0 < 0.
        ShapeError: gains or θ̂(0) of the wrong size.
    """

    def __init__(
        self,
        task: Task,
        trajectory,
        regressor,
        *,
        K_r,
        Gamma_inv,
        gamma: float,
        lam: float,
        objective=None,
        weighting: Weighting | None = None,
        theta_bar: float = np.inf,
        sigma0: float = 0.0,
        sigma_width: float = 0.0,
        theta_hat0=None,
        adapt: bool = True,
        min_singular_value: float = MIN_SINGULAR_VALUE,
        damping: Damping | None = None,
        update: str = "explicit",
        inertia_scale: float | str = "auto",
        inertia=None,
    ):
        check_parts(task, trajectory, regressor, objective, weighting)
        gamma, lam, theta_bar, sigma0, sigma_width, min_singular_value = numbers(
            gamma=gamma, lam=lam, theta_bar=theta_bar, sigma0=sigma0, sigma_width=sigma_width,
            min_singular_value=min_singular_value)
        self.task = task
        self.robot: Robot = task.robot
        n = self.robot.nq
        p = int(regressor.n_params)
        self.n, self.p = n, p
        self.trajectory = trajectory
        self.regressor = regressor
        self.K_r = gain_matrix(K_r, n, "K_r")
        self.Gamma_inv = gain_matrix(Gamma_inv, p, "Gamma_inv")
        self._neg_Gamma_inv = -self.Gamma_inv
        self._Gamma = np.linalg.inv(self.Gamma_inv)
        if not (np.isfinite(gamma) and gamma > 0):
            raise GainError(f"gamma must be > 0 (eq. (9)), got {gamma}")
        if not (np.isfinite(lam) and lam != 0):
            raise GainError(f"lam (λ of eq. (9)) must be finite and non-zero, got {lam}")
        if not theta_bar > 0:
            raise GainError(f"theta_bar must be > 0 (eq. (23)), got {theta_bar}")
        if not (np.isfinite(sigma0) and sigma0 >= 0):
            raise GainError(f"sigma0 must be >= 0 (eq. (23)), got {sigma0}")
        self.gamma = float(gamma)
        self.lam = float(lam)
        if not (np.isfinite(sigma_width) and 0 <= sigma_width < 1):
            raise GainError(f"sigma_width must be in [0, 1), got {sigma_width}")
        self.theta_bar = float(theta_bar)
        self.sigma_width = float(sigma_width)
        self.sigma0 = float(sigma0)
        self.objective = objective if objective is not None else Zero(n)
        check_objective(self.objective, n)
        self.weighting = weighting if weighting is not None else Constant()
        self.adapt = bool(adapt)
        if not (0 < min_singular_value < np.inf):
            raise GainError(f"min_singular_value must be a finite number > 0, got {min_singular_value}")
        self.min_singular_value = float(min_singular_value)
        if damping is not None and not isinstance(damping, Damping):
            raise GainError(f"damping must be None (raise at singularities) or a rac.Damping, got {damping!r}")
        self.damping = damping
        check_update(update, inertia_scale)
        self.update, self.inertia_scale, self.inertia = update, inertia_scale, inertia
        self.theta_hat0 = np.zeros(p) if theta_hat0 is None else as_vector(theta_hat0, p, "theta_hat0").copy()
        self.theta_hat = self.theta_hat0.copy()
        self.last_output = None
        # the trajectory must match the task, the regressor the robot
        task.check_target(*trajectory.sample(0.0))
        z = np.zeros(n)
        try:
            Y0 = np.asarray(regressor.compute(self.robot.neutral(), z, z, z))
        except (ValueError, TypeError, RuntimeError) as exc:
            raise ShapeError(f"the regressor does not fit {self.robot.name} (n = {n}): {exc}") from exc
        if Y0.shape != (n, p):
            raise ShapeError(f"regressor returns Y of shape {Y0.shape}, expected ({n}, {p}) for {self.robot.name}")

    # ------------------------------------------------------------------------------
    def sigma(self, theta_hat: np.ndarray) -> float:
        """σ of eq. (23) (with the optional lead-in ramp of width δ = ``sigma_width``)."""
        if self.sigma0 == 0.0:
            return 0.0
        nsq = float(theta_hat @ theta_hat)
        tb = self.theta_bar
        if self.sigma_width == 0.0:
            return self.sigma0 if nsq > tb * tb else 0.0  # eq. (23)
        lo = (1.0 - self.sigma_width) * tb
        if nsq <= lo * lo:
            return 0.0
        return self.sigma0 * min((np.sqrt(nsq) - lo) / (self.sigma_width * tb), 1.0)

    def evaluate(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray) -> ControlOutput:
        """τ (eq. (18)) and θ̂̇ (eq. (22)) at one state; no internal state changes.

        Args:
            t: time (s).
            q, qd: joint positions and velocities (n,), model order.
            theta_hat: parameter estimate (p,).

        Raises:
            SingularJacobianError: J is near-singular at q.
        """
        task = self.task
        x_d, xd_dot, xd_ddot = self.trajectory.sample(t)
        state = task.evaluate(q, qd)
        e = task.error(state, x_d)
        edot = task.error_rate(state, x_d, xd_dot)
        obj = self.objective
        w = self.weighting.value(t)
        w_ratio = self.weighting.ratio(t)
        refs = compute_references(
            state, e, edot, xd_dot, xd_ddot, qd, obj.gradient(q), obj.hessian(q),
            self.gamma, self.lam, w_ratio, self.min_singular_value, self.damping,
        )
        Y = self.regressor.compute(q, qd, refs.v, refs.a)
        s = qd - refs.v
        tau = Y @ theta_hat - self.K_r @ s  # eq. (18) with (17)
        rho = w * s  # eq. (20)
        sigma = 0.0
        if self.adapt:
            sigma = self.sigma(theta_hat)
            g = Y.T @ (w * rho)
            if sigma:
                g += sigma * theta_hat
            thd = self._neg_Gamma_inv @ g  # eq. (22)
        else:
            thd = np.zeros(self.p)
        x_pos = state.x
        xd_pos = np.asarray(x_d.translation) if state.rotation is not None else x_d
        return ControlOutput(
            tau=tau, theta_hat_dot=thd, x=x_pos, x_d=xd_pos, e=e,
            signals={"v": refs.v, "a": refs.a, "rho": rho, "w": w, "sigma": sigma, "damping": refs.damping},
            refs=refs, state=state, Y=Y, w=w, w_ratio=w_ratio, rho=rho, sigma=sigma, target=x_d,
        )

    def step(self, t: float, q, qd, dt: float) -> np.ndarray:
        """One sample: τ (n,) for the measured state, θ̂ advanced by the chosen ``update``
        (explicit: :meth:`Controller.step`; implicit: :func:`rac.controllers.adaptation.implicit_step`)."""
        if self.update == "explicit":
            return super().step(t, q, qd, dt)
        q, qd = self._check_measurement(t, q, qd, dt)
        out = implicit_step(self, t, q, qd, dt, self.inertia)
        self._accept(t, out, dt)
        return out.tau

    def lyapunov(self, output: ControlOutput, D: np.ndarray, theta_hat: np.ndarray,
                 theta_true: np.ndarray) -> float:
        """V of Theorem 1 at a sample (see :mod:`rac.controllers.lyapunov`)."""
        return lyapunov(self, D, output, theta_hat, theta_true, self._Gamma)
