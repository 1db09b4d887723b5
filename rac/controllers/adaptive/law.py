"""The adaptive law of Luo, Ahmad & Zribi: eq. (18), eq. (20), eq. (22), eq. (23).

.. math::

    \\tau &= Y(q, \\dot q, v, a)\\, \\hat\\theta - K_r (\\dot q - v)                      && \\text{(eq. (18))} \\\\
    \\rho &= w_t (\\dot q - v)                                                            && \\text{(eq. (20))} \\\\
    \\dot{\\hat\\theta} &= -\\Gamma^{-1} Y^T \\rho\\, w_t - \\sigma(t) \\Gamma^{-1} \\hat\\theta
                                                                                          && \\text{(eq. (22))} \\\\
    \\sigma(t) &= 0 \\text{ if } \\|\\hat\\theta\\| \\le \\bar\\theta, \\; \\sigma_0 \\text{ otherwise}
                                                                                          && \\text{(eq. (23))}

with v from eq. (28) and a from eq. (27) and eq. (29) (:mod:`rac.controllers.references`).

Two ways to drive it:

* :meth:`AdaptiveController.evaluate` is a pure function of (t, q, q̇, θ̂) returning τ
  and θ̂̇: the right-hand side of the closed-loop ODE whose state is (q, q̇, θ̂)
  (used by :mod:`rac.sim`).
* :meth:`AdaptiveController.step` is for a user's own torque loop: it takes the
  measured t, q, q̇ and the period dt, returns τ and advances its own θ̂ by one
  explicit Euler step (zero-order hold). See :mod:`rac.controllers.weighting` for the w_max a
  sampled loop needs.

``adapt=False`` freezes θ̂: the non-adaptive variant of section 6.4.

**One law, three paths.** :meth:`AdaptiveController.evaluate` (here) is the readable
reference: it composes the task, :func:`rac.controllers.references.compute_references`, the
regressor's ``compute`` and eq. (18)/(22) and returns the full
:class:`~rac.controllers.adaptive.AdaptiveOutput` for analysis. :meth:`~AdaptiveController.step`,
:meth:`~AdaptiveController.rates` and :meth:`~AdaptiveController.output` go through the
controller's *path*, chosen by :meth:`~AdaptiveController.set_backend`: the lean Python hot path
(:class:`.hot_path.HotPath`), the native core (:class:`.native.NativeBackend`), or in the damped
mode, which neither implements, :class:`ReferencePath` (evaluate). The hot paths share the law's
last stage, :meth:`~AdaptiveController._torque` (eq. (18)) and :meth:`~AdaptiveController._rate`
(eq. (22)); ``tests/test_fast_path.py`` and ``tests/test_native.py`` pin them to evaluate.
"""

from __future__ import annotations

import os
import warnings
from typing import Callable

import numpy as np

from ..._checks import as_vector, gain_matrix
from ...errors import GainError, NativeFallbackWarning, NativeUnavailableError, NonFiniteError
from ...robot import Robot
from ...robot.dynamics import RigidBodyDynamics
from ...task.objectives import Zero, check_objective
from ...task.redundancy import MIN_SINGULAR_VALUE, Damping
from ...task.tasks import Pose, Task
from ..adaptation import check_update, implicit_step, inertia_at, inertia_scale_now
from ..base import Controller, check_parts, check_regressor_fits, numbers
from ..lyapunov import lyapunov, lyapunov_series
from ..references import compute_references
from ..update_laws import make_law
from ..weighting import Constant, Weighting
from . import native
from .hot_path import HotPath
from .output import AdaptiveOutput


class AdaptiveController(Controller):
    """The adaptive law of eq. (18), eq. (20), eq. (21), eq. (22), eq. (23) on any redundant arm.

    Args:
        task: the end-effector task (its robot is the controller's model).
        trajectory: object with ``sample(t) -> (x_d, ẋ_d, ẍ_d)``.
        regressor: object with ``compute(q, q̇, v, a) -> Y (n, p)`` and ``n_params``
            (:class:`rac.robot.regressor.PinocchioRegressor` or :class:`rac.robot.rpr.RPRRegressor`).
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
        damping: a :class:`rac.task.redundancy.Damping` schedule selects the damped mode instead:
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
        backend: ``"python"``, ``"native"`` or ``"auto"`` for :meth:`step` and :meth:`rates`
            (default: the environment variable ``RAC_BACKEND``, else ``"auto"``). ``"auto"``
            takes the native step when it is built and implements this configuration;
            ``"native"`` raises NativeUnavailableError if it is not built and warns
            (NativeFallbackWarning) when a user-defined part keeps the controller in Python.
            :attr:`backend` says which one runs and :attr:`backend_reason` why not native.
        law: the update law of θ̂: ``"gradient"`` (default: the paper's eq. (22)), ``"composite"``,
            ``"concurrent"``, or an :class:`rac.controllers.update_laws.UpdateLaw` (its settings).
            A law with states (the composite filters) appends them to the adaptive state:
            :attr:`theta_hat` is then (θ̂, z), ``p`` = ``n_params`` + ``law.n_states``, and
            :attr:`estimate` is θ̂. Laws other than the gradient law run on the Python path
            (:attr:`backend_reason` says so; a NativeFallbackWarning once when the native step is built).

    The settings are read at construction (the hot path prepares them once); after changing
    one, call :meth:`prepare`.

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
        backend: str | None = None,
        law="gradient",
    ):
        check_parts(task, trajectory, regressor, objective, weighting)
        gamma, lam, theta_bar, sigma0, sigma_width, min_singular_value = numbers(
            gamma=gamma, lam=lam, theta_bar=theta_bar, sigma0=sigma0, sigma_width=sigma_width,
            min_singular_value=min_singular_value)
        self.task = task
        self.robot: Robot = task.robot
        n = self.robot.nq
        p = int(regressor.n_params)
        self.n, self.p, self.n_params = n, p, p
        self.trajectory = trajectory
        self.regressor = regressor
        self.K_r = gain_matrix(K_r, n, "K_r")
        self.Gamma_inv = gain_matrix(Gamma_inv, p, "Gamma_inv")
        self._neg_Gamma_inv = -self.Gamma_inv
        self._Gamma = np.linalg.inv(self.Gamma_inv)
        self.law = make_law(law)
        self.law.bind(self)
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
        if hasattr(self.law, "check_estimate"):
            self.law.check_estimate(self.theta_hat0)
        if self.law.n_states:  # the law's states follow θ̂ in the adaptive state (rac.controllers.update_laws)
            self.theta_hat0 = np.concatenate((self.theta_hat0, self.law.initial_state()))
            self.p = self.p + self.law.n_states
        self.theta_hat = self.theta_hat0.copy()
        self.last_output = None
        # the trajectory must match the task, the regressor the robot
        task.check_target(*trajectory.sample(0.0))
        check_regressor_fits(regressor, self.robot, p)
        self._last_rec = None
        self._effort_warned = False
        self._shape, self._pshape = (n,), (self.p,)
        self._effort_limits()  # cached: the lean step's effort pre-test reads _effort_min
        self._requested_backend = backend
        self.prepare()

    def prepare(self) -> None:
        """(Re)build the paths (the hot path, the native step) from the current settings."""
        # gains: a diagonal matrix multiplies elementwise (a scalar one by a float), else None
        self._kr = _diagonal(self.K_r)
        if type(self._kr) is float:  # array * array is ~2x cheaper than float * array in numpy 2
            self._kr = np.full(self.n, self._kr)
        self._neg_gi = _diagonal(self._neg_Gamma_inv)
        # the Python hot path implements the paper's (raising) mode; the damped mode runs through evaluate
        self._hot = HotPath.of(self) if self.damping is None and self.law.name == "gradient" else None
        self.set_backend(self._requested_backend)

    def set_backend(self, backend: str | None = None) -> str:
        """Choose the path of :meth:`step`, :meth:`rates` and :meth:`output` (see the class docstring); returns it.

        Raises:
            ValueError: unknown backend name.
            NativeUnavailableError: ``"native"`` requested and the extension is not built.
        """
        name = backend if backend is not None else os.environ.get("RAC_BACKEND", "auto")
        if name not in ("python", "native", "auto"):
            raise ValueError(f"backend must be 'python', 'native' or 'auto', got {name!r}")
        self._requested_backend = backend
        self._native, self.backend, self.backend_reason = None, "python", "the Python path was requested"
        self._path = self._hot if self._hot is not None else _REFERENCE
        if self.law.name != "gradient":  # the native step and the lean path implement the paper's law only
            self._path = _LAW_PATH
            self.backend_reason = (f"law={self.law.name!r} runs on the Python path (the native step implements "
                                   "the gradient law only)")
            if name != "python":
                _say_once(self.backend_reason)
            return self.backend
        if name == "python":
            return self.backend
        if name == "native" and not native.native_available():
            raise NativeUnavailableError(f"backend='native': {native.native_unavailable_reason()}")
        nat, reason = native.build(self)
        if nat is None:
            self.backend_reason = reason
            if name == "native":
                warnings.warn(f"native step not used: {reason}", NativeFallbackWarning, stacklevel=3)
            return self.backend
        self._native = self._path = nat
        self.backend, self.backend_reason = "native", ""
        return self.backend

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

    def evaluate(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray) -> AdaptiveOutput:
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
        law = self.law
        plain = law.name == "gradient"
        th = theta_hat if plain else theta_hat[:self.n_params]  # θ̂, then the law's states z
        tau = self._torque(Y @ th, s)
        rho = w * s  # eq. (20)
        sigma = 0.0
        signals = {"v": refs.v, "a": refs.a, "rho": rho, "w": w, "sigma": sigma, "damping": refs.damping}
        if self.adapt and law.replaces_gradient:  # the natural gradient of the consistent law (no σ)
            thd = law.estimate_rate(th, Y.T @ (w * rho))
        elif self.adapt:
            sigma = self.sigma(th)
            thd = self._rate(Y.T @ (w * rho), 1.0, sigma, th)
            signals["sigma"] = sigma
        else:
            thd = np.zeros(self.n_params)
        if not plain:  # the law's data term and states (rac.controllers.update_laws)
            z = theta_hat[self.n_params:]
            H, b, law_signals = law.data_term(t, q, qd, z, th)
            signals.update(law_signals)
            if self.adapt and H is not None:
                thd = thd + self._neg_Gamma_inv @ (H @ th - b)
            zd = law.state_rate(t, q, qd, tau, z) if self.adapt else np.zeros(law.n_states)
            thd = np.concatenate((thd, zd))
        x_pos = state.x
        xd_pos = np.asarray(x_d.translation) if state.rotation is not None else x_d
        return AdaptiveOutput(
            tau=tau, theta_hat_dot=thd, x=x_pos, x_d=xd_pos, e=e, signals=signals,
            refs=refs, state=state, Y=Y, w=w, w_ratio=w_ratio, rho=rho, sigma=sigma, target=x_d,
        )

    @property
    def estimate(self) -> np.ndarray:
        """θ̂ (n_params,): the parameter estimate part of :attr:`theta_hat` (which is (θ̂, z) for a law with
        states, :mod:`rac.controllers.update_laws`)."""
        return self.theta_hat[:self.n_params]

    def reset(self, theta_hat0=None) -> None:
        """θ̂ back to θ̂(0) (or a new one: (n_params,), or the whole adaptive state (p,)); the law forgets
        its history (its filters restart at the next sample)."""
        if theta_hat0 is not None and self.p != self.n_params:
            a = np.asarray(theta_hat0, dtype=float)
            if a.shape == (self.n_params,):
                theta_hat0 = np.concatenate((a, self.law.initial_state()))
        super().reset(theta_hat0)
        self.law.reset()

    # -- the law's last stage, shared by evaluate and the hot paths -------------------------------------
    def _torque(self, Y_theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """τ = Y θ̂ - K_r (q̇ - v) (eq. (18)), from Y θ̂ (n,) and s = q̇ - v (n,)."""
        kr = self._kr
        return Y_theta - (kr * s if kr is not None else self.K_r.dot(s))

    def _rate(self, g: np.ndarray, scale: float, sigma: float, theta_hat: np.ndarray) -> np.ndarray:
        """θ̂̇ = -Γ⁻¹ (scale g + σ θ̂) (eq. (22)) with g = Yᵀ(q̇ - v) and scale = w_t² (or g = Yᵀ ρ w_t
        and scale = 1), σ from eq. (23)."""
        if sigma:
            g = scale * g + sigma * theta_hat
            scale = 1.0
        gi = self._neg_gi
        if gi is None:
            return self._neg_Gamma_inv.dot(g if scale == 1.0 else scale * g)
        if type(gi) is float:
            return g * (gi * scale)
        return g * gi if scale == 1.0 else g * (scale * gi)

    # -- the paths -----------------------------------------------------------------------
    def rates(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(τ (n,), θ̂̇ (p,)) at one state: :meth:`evaluate`'s values by the controller's path (no output object).

        The simulators' right-hand side. Raises as :meth:`evaluate` does: the Python paths are
        checked as :class:`Controller` checks them, the native one makes the same checks in C++.
        """
        return self._path.rates(self, t, q, qd, theta_hat)

    rates._rac_checked = True  # checked on every path (see above); Controller must not wrap it again

    def output(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray) -> AdaptiveOutput:
        """The output recorded at a simulator's sample: :meth:`evaluate`'s values by the controller's path.

        On the native path τ, θ̂̇, x, x_d, e, v, a, ρ, w, σ come from the native step;
        ``refs``, ``state``, ``Y`` and ``target`` are computed by the Python path when first read.
        """
        return self._path.output(self, t, q, qd, theta_hat)

    output._rac_checked = True  # checked on every path, as rates

    def step(self, t: float, q, qd, dt: float) -> np.ndarray:
        """One sample of a torque loop by the controller's path: τ (n,), θ̂ ← θ̂ + dt θ̂̇ (explicit
        Euler; the implicit update with ``update="implicit"``).

        :attr:`last_output` is the full :class:`~rac.controllers.adaptive.AdaptiveOutput` of this
        evaluation, built when first read.

        The checks of :meth:`Controller.step` hold on every path (``_check_measurement`` and
        ``_finish_step`` on the Python path, the same tests in C++ with the same errors on the
        native one), including the effort-limit warning.

        Raises:
            ShapeError: q or qd not of shape (n,).
            ArgumentError: non-finite measurements or t, or dt not a finite number > 0.
            NonFiniteError: τ or the new θ̂ came out non-finite (θ̂ is then left unchanged).
            SingularJacobianError: J is near-singular at q.
        """
        return self._path.step(self, t, q, qd, dt)

    @property
    def last_output(self) -> AdaptiveOutput | None:
        """The full output of the last :meth:`step` (None before the first one)."""
        rec = self._last_rec
        if self._last_out is None and rec is not None:
            if rec is self._native:  # the native step kept its state and signals
                self._last_out = rec.last_output(self)
            else:  # a HotRecord of the Python hot path
                self._last_out = self._hot.materialize(self, rec)
        return self._last_out

    @last_output.setter
    def last_output(self, out) -> None:
        self._last_out, self._last_rec = out, None

    # -- the hooks of the simulators ----------------------------------------------------------
    def closed_loop_rhs(self, dynamics: RigidBodyDynamics) -> Callable[[float, np.ndarray, np.ndarray], int] | None:
        """The continuous closed loop's right-hand side in one native call, or None.

        ``f(t, y, ydot) -> code`` writes ẏ = (q̇, q̈, θ̂̇) for y = (q, q̇, θ̂) into ``ydot``: this
        controller's native rates (the same τ and θ̂̇, the same checks) and the q̈ of ``dynamics``
        (a :class:`rac.robot.dynamics.RigidBodyDynamics`: ABA on its model under τ − f q̇), and
        returns 0, or a non-zero code where the caller must recompute by the Python path (which
        raises the error). None unless the controller runs natively with AdaptiveController's own
        ``rates`` (not a subclass's or an instance's) and the core takes the plant's model.
        ``tests/test_native_rhs.py`` checks that f is the Python right-hand side bit for bit.
        """
        nat = self._native
        if nat is None or type(self).rates is not AdaptiveController.rates or "rates" in vars(self):
            return None
        return nat.closed_loop(dynamics)

    def closed_loop_step(self, plant) -> Callable | None:
        """A sample of the sampled loop, this controller's native step and the plant's RK4 sub-steps, in
        one native call, or None (:meth:`Controller.closed_loop_step`: the driver then calls
        :meth:`step` and ``plant.advance``).

        None unless the controller runs natively with the explicit update and AdaptiveController's own
        ``step`` (not a subclass's or an instance's), and the plant describes its sub-steps as plain
        data (:meth:`rac.sim.PinocchioPlant.native_spec`: no user-callable disturbance) and has no
        torque limiter. ``tests/test_native_plant.py`` checks that a run with it records what the
        run without it does.
        """
        nat = self._native
        if (nat is None or self.update != "explicit" or type(self).step is not AdaptiveController.step
                or "step" in vars(self)):
            return None
        return nat.closed_loop_step(self, plant)

    def desired_rotation(self, t: float, output=None) -> np.ndarray | None:
        """R_d(t) (3, 3), the desired rotation of a Pose task with a trajectory, else None.

        The rotation of ``output``'s ``target`` when the output already holds it (the Python
        paths: no cost; :attr:`AdaptiveOutput.target_if_computed` never forces a lazy output),
        else of ``trajectory.sample(t)`` (the native path computes ``target`` only on demand).
        """
        if not isinstance(self.task, Pose) or not hasattr(self.trajectory, "sample"):
            return None
        target = getattr(output, "target_if_computed", None)
        return Pose._split(target if target is not None else self.trajectory.sample(t)[0])[1]

    def lyapunov(self, output: AdaptiveOutput, D: np.ndarray, theta_hat: np.ndarray,
                 theta_true: np.ndarray) -> float:
        """V of Theorem 1 at a sample (see :mod:`rac.controllers.lyapunov`); None for a law whose Lyapunov
        function is another (the Bregman divergence of :class:`~rac.controllers.update_laws.ConsistentLaw`).

        For a law with filter states (composite, concurrent) V is Theorem 1's on θ̂ alone (the first
        ``n_params`` entries; ``theta_true`` (n_params,) or (p,)): the filters are measurements, not
        estimates, and the law's data term only adds -θ̃ᵀHθ̃ to V̇ (module docstring of
        :mod:`rac.controllers.update_laws`)."""
        if self.law.replaces_gradient:
            return None
        n_p = self.n_params
        return lyapunov(self, D, output, np.asarray(theta_hat)[:n_p], np.asarray(theta_true)[:n_p], self._Gamma)

    def lyapunov_series(self) -> Callable | None:
        """V of Theorem 1 at every recorded sample at once (:func:`rac.controllers.lyapunov.lyapunov_series`,
        from the recorded ρ), or None where :meth:`lyapunov` is another function (a subclass's, an instance's,
        or a law whose Lyapunov function is another)."""
        if (self.law.replaces_gradient or type(self).lyapunov is not AdaptiveController.lyapunov
                or "lyapunov" in vars(self)):
            return None
        Gamma, n_p = self._Gamma, self.n_params

        def series(signals, D, theta_hat, theta_true):  # θ̂ is the first n_params columns (a law's states follow)
            rho = signals.get("rho")
            return None if rho is None else lyapunov_series(rho, D, theta_hat[:, :n_p],
                                                            np.asarray(theta_true)[:n_p], Gamma)

        return series


class ReferencePath:
    """The damped mode's path (``damping=``), which the hot paths do not implement: evaluate's
    values for ``rates`` and ``output``; ``step`` by :meth:`Controller.step` (explicit) or
    :func:`rac.controllers.adaptation.implicit_step`."""

    __slots__ = ()

    def rates(self, ctrl, t, q, qd, theta_hat):
        return Controller.rates(ctrl, t, q, qd, theta_hat)  # evaluate's values (checked there)

    def output(self, ctrl, t, q, qd, theta_hat):
        return ctrl.evaluate(t, q, qd, theta_hat)

    def step(self, ctrl, t, q, qd, dt):
        if ctrl.update == "explicit":
            return Controller.step(ctrl, t, q, qd, dt)
        q, qd = ctrl._check_measurement(t, q, qd, dt)
        out = implicit_step(ctrl, t, q, qd, dt, ctrl.inertia)
        ctrl._accept(t, out, dt)
        return out.tau


_REFERENCE = ReferencePath()


class LawPath:
    """The path of a law other than the paper's (``law=``, :mod:`rac.controllers.update_laws`):
    evaluate's values for ``rates`` and ``output`` (where the law records its history stack: the
    simulators call ``output`` once per accepted sample), and a sampled ``step`` with the law's
    data term treated implicitly (the module docstring of :mod:`rac.controllers.update_laws`)."""

    __slots__ = ()

    def rates(self, ctrl, t, q, qd, theta_hat):
        return Controller.rates(ctrl, t, q, qd, theta_hat)

    def output(self, ctrl, t, q, qd, theta_hat):
        out = ctrl.evaluate(t, q, qd, theta_hat)
        th = np.asarray(theta_hat, dtype=float)
        ctrl.law.observe(t, np.asarray(q, dtype=float), np.asarray(qd, dtype=float), th[ctrl.n_params:])
        return out

    def step(self, ctrl, t, q, qd, dt):
        q, qd = ctrl._check_measurement(t, q, qd, dt)
        restart = ctrl.last_output is None
        law, n_p = ctrl.law, ctrl.n_params
        th = ctrl.theta_hat[:n_p]
        z = law.advance(t, q, qd, ctrl.theta_hat[n_p:], dt)  # the filters from the last sample to this one
        if ctrl.adapt:
            law.observe(t, q, qd, z)
        out = ctrl.evaluate(t, q, qd, np.concatenate((th, z)))
        new = th
        if ctrl.adapt and law.replaces_gradient:  # the consistent law's own step (the update setting does not apply)
            new = law.estimate_step(th, out.Y.T @ (out.w * out.rho), dt)
            out.theta_hat_dot = (new - th) / dt
        elif ctrl.adapt:
            Y, w, sigma = out.Y, out.w, out.sigma
            s = qd - out.refs.v
            H, b, _ = law.data_term(t, q, qd, z, th)
            G = ctrl._Gamma.copy()
            r = (w * w) * (Y.T @ s) + sigma * th  # eq. (22) with eq. (23)
            if H is not None:
                G += dt * H
                r += H @ th - b
            if ctrl.update == "implicit":  # update (I) of rac.controllers.adaptation, as a p x p solve
                D_hat = inertia_at(ctrl.inertia, ctrl.robot, q)
                c = inertia_scale_now(ctrl, D_hat, dt, restart)
                G += (dt * dt * w * w / c) * (Y.T @ np.linalg.solve(D_hat, Y))
            d = -dt * np.linalg.solve(G, r)
            if ctrl.update == "implicit":
                out.tau = out.tau + Y @ d  # τ_k = Y θ̂_(k+1) - K_r s_k
            out.theta_hat_dot = np.concatenate((d / dt, out.theta_hat_dot[n_p:]))
            new = th + d
        ctrl._check_torque(t, out.tau)
        law.applied(out.tau)
        full = np.concatenate((new, z))
        if not np.isfinite(full).all():
            raise NonFiniteError(f"theta_hat would become non-finite at t = {t:g} (law {law.name!r}); "
                                 "theta_hat is left unchanged")
        ctrl.theta_hat = full
        ctrl.last_output = out
        return out.tau


_LAW_PATH = LawPath()

_SAID: set = set()


def _say_once(message: str) -> None:
    """A NativeFallbackWarning once per message and process (the native step is built but not used)."""
    if message in _SAID or not native.native_available():
        return
    _SAID.add(message)
    warnings.warn(message, NativeFallbackWarning, stacklevel=5)  # at the caller of AdaptiveController(...)


def _diagonal(G: np.ndarray):
    """A diagonal gain as a float (a multiple of the identity) or its diagonal (n,); None if not diagonal."""
    d = np.diag(G).copy()
    if np.count_nonzero(G - np.diag(d)):
        return None
    return float(d[0]) if (d == d[0]).all() else d
