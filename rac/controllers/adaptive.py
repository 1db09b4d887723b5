"""The adaptive controller of Luo, Ahmad & Zribi: eq. (18), eq. (20), eq. (22), eq. (23).

.. math::

    \\tau &= Y(q, \\dot q, v, a)\\, \\hat\\theta - K_r (\\dot q - v)                      && \\text{(eq. (18))} \\\\
    \\rho &= w_t (\\dot q - v)                                                            && \\text{(eq. (20))} \\\\
    \\dot{\\hat\\theta} &= -\\Gamma^{-1} Y^T \\rho\\, w_t - \\sigma(t) \\Gamma^{-1} \\hat\\theta  && \\text{(eq. (22))} \\\\
    \\sigma(t) &= 0 \\text{ if } \\|\\hat\\theta\\| \\le \\bar\\theta, \\; \\sigma_0 \\text{ otherwise} && \\text{(eq. (23))}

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

**Two paths, one law.** :meth:`AdaptiveController.evaluate` is the readable reference:
it composes the task, :func:`rac.controllers.references.compute_references`, the regressor's
``compute`` and eq. (18)/(22) and returns the full :class:`ControlOutput` for analysis.
:meth:`AdaptiveController.step` and :meth:`AdaptiveController.rates` (the simulators'
right-hand side) take the hot path :meth:`AdaptiveController._fast`: the same
equations with the constants, bound methods and special cases (built-in tasks,
objectives, weightings, base-parameter regressors) prepared once in the constructor,
θ̂ laid out in the regressor's standard columns (no column copy of Y), the reference
algebra fused (:func:`rac.controllers.references.fused_references`) and no dataclass built.
``step`` keeps the hot path's intermediates and builds :attr:`last_output` from them
only when it is read. ``tests/test_fast_path.py`` pins the two paths together (1e-12);
a change to the law goes into both, through the shared :meth:`_torque` (eq. (18)) and
:meth:`_rate` (eq. (22)) where possible.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass

import numpy as np

import pinocchio as pin

from .._checks import as_vector, gain_matrix
from ..errors import (GainError, NativeFallbackWarning, NativeUnavailableError, NonFiniteError,
                      SingularJacobianError)
from ..task.objectives import Quadratic, Zero, check_objective
from ..task.redundancy import MIN_SINGULAR_VALUE, Damping, gram_inverse
from .references import References, compute_references, fused_references
from ..robot import Robot
from ..task.tasks import Pose, Task, TaskState
from .weighting import Constant, Weighting
from .adaptation import check_update, implicit_increment, implicit_step, inertia_at, inertia_scale_now
from .base import Controller, ControllerOutput, _checked, check_parts, check_regressor_fits, numbers
from .lyapunov import lyapunov


@dataclass(kw_only=True)
class ControlOutput(ControllerOutput):
    """Everything one evaluation of the adaptive law computed.

    Besides :class:`~rac.controllers.ControllerOutput`'s τ (eq. (18)), θ̂̇ (eq. (22); zeros
    when adaptation is off), x, x_d, e and ``signals`` (v, a, rho, w, sigma, damping):

    Attributes:
        refs: v, v̇, a, e, ė (:class:`rac.controllers.references.References`).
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


_F8 = np.dtype(float)
_NO_MATRIX = np.zeros((0, 0))  # the native implicit step then forms D̂ = M(q) itself
_empty = np.empty  # bound once: the native step's output buffers are allocated per call


class _LazyOutput(ControlOutput):
    """A ControlOutput whose analysis-only fields (refs, state, Y, target) are computed when first read."""

    _LAZY = ("refs", "state", "Y", "target")

    def __init__(self, fill, **fields):
        self.__dict__.update(fields)
        self._fill = fill

    def __getattr__(self, name):
        if name in _LazyOutput._LAZY:
            full = self._fill()
            for k in _LazyOutput._LAZY:
                self.__dict__[k] = getattr(full, k)
            return self.__dict__[name]
        raise AttributeError(name)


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
        check_regressor_fits(regressor, self.robot, p)
        self._last_rec = None
        self._effort_warned = False
        self._shape, self._pshape = (n,), (p,)
        self._effort_limits()  # cached: the lean step's effort pre-test reads _effort_min
        self._requested_backend = backend
        self.prepare()

    def prepare(self) -> None:
        """(Re)build the hot path and the native step from the current settings."""
        self._prepare_fast()
        self.set_backend(self._requested_backend)

    def set_backend(self, backend: str | None = None) -> str:
        """Choose the path of :meth:`step` and :meth:`rates` (see the class docstring); returns it.

        Raises:
            ValueError: unknown backend name.
            NativeUnavailableError: ``"native"`` requested and the extension is not built.
        """
        from .. import _native

        name = backend if backend is not None else os.environ.get("RAC_BACKEND", "auto")
        if name not in ("python", "native", "auto"):
            raise ValueError(f"backend must be 'python', 'native' or 'auto', got {name!r}")
        self._requested_backend = backend
        self._native, self.backend, self.backend_reason = None, "python", "the Python path was requested"
        if name == "python":
            return self.backend
        if name == "native" and not _native.available():
            raise NativeUnavailableError(f"backend='native': {_native.unavailable_reason()}")
        core, reason = _native.native_core(self)
        if core is None:
            self.backend_reason = reason
            if name == "native":
                warnings.warn(f"native step not used: {reason}", NativeFallbackWarning, stacklevel=3)
            return self.backend
        self._native, self.backend, self.backend_reason = core, "native", ""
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
        tau = self._torque(Y @ theta_hat, s)
        rho = w * s  # eq. (20)
        sigma = 0.0
        if self.adapt:
            sigma = self.sigma(theta_hat)
            thd = self._rate(Y.T @ (w * rho), 1.0, sigma, theta_hat)
        else:
            thd = np.zeros(self.p)
        x_pos = state.x
        xd_pos = np.asarray(x_d.translation) if state.rotation is not None else x_d
        return ControlOutput(
            tau=tau, theta_hat_dot=thd, x=x_pos, x_d=xd_pos, e=e,
            signals={"v": refs.v, "a": refs.a, "rho": rho, "w": w, "sigma": sigma, "damping": refs.damping},
            refs=refs, state=state, Y=Y, w=w, w_ratio=w_ratio, rho=rho, sigma=sigma, target=x_d,
        )

    # -- the law's last stage, shared by both paths -------------------------------------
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

    # -- the hot path -------------------------------------------------------------------
    def _prepare_fast(self) -> None:
        """Constants, bound methods and special cases for :meth:`_fast` (see the module docstring)."""
        self._lean = self.damping is None  # the damped mode runs through evaluate
        task, model, data = self.task, self.robot.model, self.robot.data
        lam = self.lam
        # gains: a diagonal matrix multiplies elementwise (a scalar one by a float), else None
        self._kr = _diagonal(self.K_r)
        if type(self._kr) is float:  # array * array is ~2x cheaper than float * array in numpy 2
            self._kr = np.full(self.n, self._kr)
        self._neg_gi = _diagonal(self._neg_Gamma_inv)
        # task kinematics: built-in position rows, the built-in Pose, or the task's own methods
        cls = type(task)
        same = lambda base, names: all(getattr(cls, k) is getattr(base, k) for k in names)  # noqa: E731
        kin = ("evaluate", "error", "error_rate", "_frame_kinematics")
        if isinstance(task, Pose):
            kind = "pose" if same(Pose, kin + ("_split",)) else "generic"
        else:
            kind = "rows" if same(Task, kin) else "generic"
        # objective: H = 0, the built-in quadratic, or the objective's own gradient/Hessian
        obj = self.objective
        lamM = center = None
        if type(obj) is Zero:
            obj_kind = "zero"
        elif type(obj) is Quadratic:
            obj_kind = "quadratic"
            lamM, center = lam * obj.M, obj.center.copy()
        else:
            obj_kind = "generic"
        # weighting: a constant is two constants
        wt = self.weighting
        w_const = (wt.value(0.0), 0.0) if type(wt) is Constant else None
        # regressor: θ̂ embedded in the standard layout, Y θ̂ = Y_std (E θ̂), no column copy
        reg = self.regressor
        idx = embed = theta_std = wide = None
        if hasattr(reg, "compute_standard") and hasattr(reg, "standard_embedding"):
            E = np.asarray(reg.standard_embedding(), dtype=float)
            wide = reg.compute_standard
            selection = (np.count_nonzero(E) == E.shape[1] and ((E == 1.0).sum(axis=0) == 1).all()
                         and (np.count_nonzero(E, axis=1) <= 1).all())
            if selection:
                idx = np.argmax(E, axis=0)  # scatter θ̂ into these columns, gather Yᵀ s from them
                theta_std = np.zeros(E.shape[0])  # zeros off the base columns, kept so
            else:
                embed = E
        self._embed_idx, self._embed = idx, embed
        self._k = (self.trajectory.sample, kind, model, data, task.frame_id, pin.LOCAL_WORLD_ALIGNED, task._rows,
                   obj_kind, lamM, center, obj.gradient, obj.hessian, lam, w_const, wt.value, wt.ratio,
                   np.full(task.dim, self.gamma), self.min_singular_value, idx, embed, theta_std, wide, reg.compute)

    def rates(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(τ (n,), θ̂̇ (p,)) at one state: :meth:`evaluate`'s values by the hot path (no output object).

        The simulators' right-hand side. Raises as :meth:`evaluate` does: the Python path is
        wrapped with :class:`Controller`'s checks, the native one makes them in C++.
        """
        if self._native is not None:
            return self._native_rates(t, q, qd, theta_hat)
        if not self._lean:  # the damped mode: evaluate's values (checked there)
            return Controller.rates(self, t, q, qd, theta_hat)
        return self._rates_python(t, q, qd, theta_hat)

    rates._rac_checked = True  # checked on both paths (see above); Controller must not wrap it again

    def _native_rates(self, t, q, qd, theta_hat):
        """τ, θ̂̇ by the native step, with Controller's input and output checks made in C++."""
        nat = self._native
        tau, thd = _empty(self.n), _empty(self.p)
        try:
            code = nat.rates(t, q, qd, theta_hat, tau, thd)
        except TypeError:  # not contiguous float64 vectors: convert (and check) in Python first
            q, qd, theta_hat = self._check_inputs(t, q, qd, theta_hat)
            code = nat.rates(t, q, qd, theta_hat, tau, thd)
        if code:
            self._native_raise(code, t, q, qd, None, theta_hat)
        return tau, thd

    def _rates_python_unchecked(self, t, q, qd, theta_hat):
        tau, thd, _ = self._fast(t, q, qd, theta_hat)
        return tau, thd

    _rates_python_checked = _checked(_rates_python_unchecked, "rates")

    def _rates_python(self, t, q, qd, theta_hat):
        """:meth:`_rates_python_checked`'s values and errors, with its checks made cheaply on the
        simulators' usual arguments (float64 vectors of the right shapes, finite sums); anything
        else, and any failure, goes through the checked version, which names the fault."""
        try:
            ok = (q.dtype is _F8 and qd.dtype is _F8 and theta_hat.dtype is _F8 and q.shape == self._shape
                  and qd.shape == self._shape and theta_hat.shape == self._pshape
                  and math.isfinite(t + sum(q.tolist()) + sum(qd.tolist()) + sum(theta_hat.tolist())))
        except (AttributeError, TypeError, ValueError):
            ok = False
        if ok:
            try:
                tau, thd, _ = self._fast(t, q, qd, theta_hat)
            except (OverflowError, ZeroDivisionError, FloatingPointError, ValueError):
                ok = False
            else:
                ok = math.isfinite(sum(tau.tolist()) + sum(thd.tolist()))
        if not ok:
            return self._rates_python_checked(t, q, qd, theta_hat)
        return tau, thd

    def step(self, t: float, q, qd, dt: float) -> np.ndarray:
        """One sample of a torque loop by the hot path: τ (n,), θ̂ ← θ̂ + dt θ̂̇ (explicit Euler).

        :attr:`last_output` is the full :class:`ControlOutput` of this evaluation, built
        when first read.

        The checks of :meth:`Controller.step` hold on both paths (``_check_measurement`` and
        ``_finish_step`` on the Python path, the same tests in C++ with the same errors on the
        native one), including the effort-limit warning.

        Raises:
            ShapeError: q or qd not of shape (n,).
            ArgumentError: non-finite measurements or t, or dt not a finite number > 0.
            NonFiniteError: τ or the new θ̂ came out non-finite (θ̂ is then left unchanged).
            SingularJacobianError: J is near-singular at q.
        """
        if not self._lean or self.update != "explicit":
            return self._step_reference(t, q, qd, dt)
        nat = self._native
        if nat is not None:
            tau, th_new = _empty(self.n), _empty(self.p)
            try:
                code = nat.step(t, q, qd, dt, self.theta_hat, tau, th_new)
            except TypeError:  # not contiguous float64 vectors: convert (and check) in Python first
                q, qd = self._check_measurement(t, q, qd, dt)
                self.theta_hat = np.ascontiguousarray(self.theta_hat, dtype=float)
                code = nat.step(t, q, qd, dt, self.theta_hat, tau, th_new)
            return self._native_accept(code, t, q, qd, dt, self.theta_hat, tau, th_new, stacklevel=4)
        q, qd = self._measured(t, q, qd, dt)
        th = self.theta_hat
        tau, thd, rec = self._fast(t, q, qd, th)
        new = th + dt * thd if self.p else th
        tl = tau.tolist()
        if not math.isfinite(sum(tl) + sum(new.tolist())):  # name the fault: a bad θ̂, τ or new θ̂
            self._check_inputs(t, q, qd, th)
            self._finish_step(t, tau, thd, dt)
        if not self._effort_warned and self._over_effort(tl):
            self._check_effort(t, tau, stacklevel=3)  # the warning, once (never a clamp)
        self.theta_hat = new
        self._last_out, self._last_rec = None, rec
        return tau

    def _native_accept(self, code: int, t, q, qd, dt, th, tau, th_new, stacklevel: int) -> np.ndarray:
        """After a native step (explicit or implicit): raise for a failure code, warn once for code 9
        (τ beyond an effort limit, computed and returned), keep θ̂_{k+1}; returns τ. ``stacklevel``
        is the warning's, counted from :meth:`_check_effort` to the caller of :meth:`step`."""
        if code:
            if code != 9:
                self._native_raise(code, t, q, qd, dt, th)
            self._check_effort(t, tau, stacklevel=stacklevel)
        self._last_out, self._last_rec = None, self._native
        self.theta_hat = th_new
        return tau

    def _measured(self, t, q, qd, dt):
        """(q, q̇) after the checks of Controller.step, made cheaply: float64 (n,) arrays with a
        finite sum pass at once; anything else goes through _check_measurement (which converts
        or names the fault). θ̂ (the controller's own) must be a float64 (p,) array too; its
        finiteness is left to the output test (a non-finite θ̂ gives a non-finite τ, then named)."""
        th = self.theta_hat
        try:
            ok = (q.dtype is _F8 and qd.dtype is _F8 and th.dtype is _F8 and q.shape == self._shape
                  and qd.shape == self._shape and th.shape == self._pshape
                  and dt > 0 and math.isfinite(t + dt + sum(q.tolist()) + sum(qd.tolist())))
        except (AttributeError, TypeError, ValueError):
            ok = False
        return (q, qd) if ok else self._check_measurement(t, q, qd, dt)

    def _step_reference(self, t, q, qd, dt) -> np.ndarray:
        """step by evaluate in the damped mode, which the hot path does not implement (explicit
        update, or the implicit one of :func:`rac.controllers.adaptation.implicit_step`); the
        implicit update of the paper's raising mode takes :meth:`_step_implicit`."""
        if self._lean and self.update == "implicit":
            return self._step_implicit(t, q, qd, dt)
        if self.update == "explicit":
            return Controller.step(self, t, q, qd, dt)
        q, qd = self._check_measurement(t, q, qd, dt)
        out = implicit_step(self, t, q, qd, dt, self.inertia)
        self._accept(t, out, dt)
        return out.tau

    def _step_implicit(self, t, q, qd, dt) -> np.ndarray:
        """The implicit update (:func:`rac.controllers.adaptation.implicit_step`, update (I) of
        :mod:`rac.controllers.adaptation`) on the hot path's intermediates: the same τ_k = Y θ̂_{k+1}
        - K_r s_k (eq. (18)) and θ̂_{k+1}, with the checks of :meth:`step`."""
        q, qd = self._measured(t, q, qd, dt)
        th = self.theta_hat
        restart = self._last_out is None and self._last_rec is None  # first sample, or after reset()
        nat = self._native
        if nat is not None:  # the same update in C++ (Y and, by default, D̂ = M(q) formed there); c from here
            if self.inertia is not None:
                D_hat = np.ascontiguousarray(inertia_at(self.inertia, self.robot, q), dtype=float)
                c = inertia_scale_now(self, D_hat, dt, restart) if self.adapt else 1.0
            else:
                D_hat = _NO_MATRIX
                c = inertia_scale_now(self, lambda: self.robot.mass_matrix(q), dt, restart) if self.adapt else 1.0
            if not (q.flags.c_contiguous and qd.flags.c_contiguous):
                q, qd = np.ascontiguousarray(q), np.ascontiguousarray(qd)
            th = np.ascontiguousarray(th, dtype=float)
            tau, th_new = _empty(self.n), _empty(self.p)
            code = nat.step_implicit(t, q, qd, dt, th, D_hat, float(c), tau, th_new)
            return self._native_accept(code, t, q, qd, dt, th, tau, th_new, stacklevel=6)
        tau, thd, rec = self._fast(t, q, qd, th)
        if self.adapt:
            Y, s, w, sigma = rec[14], rec[13], rec[15], rec[17]
            if self._embed_idx is not None:  # the regressor's own columns, as evaluate's Y
                Y = Y[:, self._embed_idx]
            elif self._embed is not None:
                Y = Y.dot(self._embed)
            D_hat = inertia_at(self.inertia, self.robot, q)
            c = inertia_scale_now(self, D_hat, dt, restart)
            d = implicit_increment(Y, s, w, self.Gamma_inv, D_hat, dt, sigma, th, c)
            tau = tau + Y @ d
            thd = d / dt
            rec = rec[:-2] + (tau, thd)  # last_output: the applied τ and rate
        if not math.isfinite(sum(tau.tolist()) + sum(thd.tolist())):
            self._check_inputs(t, q, qd, th)  # a non-finite θ̂ is named as an input
        self._check_torque(t, tau, stacklevel=6)  # finite τ; the effort warning, at the caller of step
        self.theta_hat = self._advanced(t, thd, dt)  # θ̂ + dt θ̂̇, refused if non-finite
        self._last_out, self._last_rec = None, rec
        return tau

    @property
    def last_output(self) -> ControlOutput | None:
        """The full output of the last :meth:`step` (None before the first one)."""
        rec = self._last_rec
        if self._last_out is None and rec is not None:
            if rec is self._native:  # the native step kept its state and signals
                sig = rec.signals(True)
                self._last_out = self._native_output(sig["tau"], sig["theta_hat_dot"], sig, rec.last_step())
            else:
                self._last_out = self._materialize(rec)
        return self._last_out

    def output(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray) -> ControlOutput:
        """The output recorded at a simulator's sample: :meth:`evaluate`'s values by the hot path.

        On the native path τ, θ̂̇, x, x_d, e, v, a, ρ, w, σ come from the native step;
        ``refs``, ``state``, ``Y`` and ``target`` are computed by the Python path when first read.
        """
        nat = self._native
        if nat is None:
            if not self._lean:  # the damped mode: evaluate (checked)
                return self.evaluate(t, q, qd, theta_hat)
            return self._output_python(t, q, qd, theta_hat)
        tau, thd = self._native_rates(t, q, qd, theta_hat)  # with the checks, in C++
        state = (t, np.array(q, dtype=float), np.array(qd, dtype=float), np.array(theta_hat, dtype=float))
        return self._native_output(tau, thd, nat.signals(), state)

    output._rac_checked = True  # checked on both paths, as rates

    def _output_python_unchecked(self, t, q, qd, theta_hat):
        return self._materialize(self._fast(t, q, qd, theta_hat)[2])

    _output_python = _checked(_output_python_unchecked, "output")

    def _native_output(self, tau, thd, sig: dict, state) -> ControlOutput:
        """A ControlOutput from the native step's signals; refs, state, Y, target by the Python
        hot path at ``state`` = (t, q, q̇, θ̂) when first read."""
        return _LazyOutput(lambda: self._materialize(self._fast(*state)[2]), tau=tau, theta_hat_dot=thd,
                           x=sig["x"], x_d=sig["x_d"], e=sig["e"], w=sig["w"], w_ratio=sig["w_ratio"],
                           rho=sig["rho"], sigma=sig["sigma"],
                           signals={"v": sig["v"], "a": sig["a"], "rho": sig["rho"], "w": sig["w"],
                                    "sigma": sig["sigma"], "damping": 0.0})

    def _native_raise(self, code: int, t, q, qd, dt, th):
        """Raise the rac exception for a native error code, with the Python path's message."""
        if code in (1, 2, 3, 4, 8):  # shapes, non-finite or too large inputs, dt: the Python checks say which
            if dt is not None:
                self._check_measurement(t, q, qd, dt)
            self._check_inputs(t, q, qd, th)
        if code == 5:
            raise SingularJacobianError(f"task Jacobian is near-singular: smallest singular value "
                                        f"{self._native.smin:.3g} < {self.min_singular_value:.3g}")
        if code == 6:
            raise NonFiniteError(f"non-finite torque at t = {t} (theta_hat = {th})")
        if code == 7:
            raise NonFiniteError(f"theta_hat would become non-finite at t = {t:g}: theta_hat + dt * theta_hat_dot "
                                 f"with dt = {dt:g}; theta_hat is left unchanged")
        raise RuntimeError(f"native step failed with code {code} (inputs passed the Python checks)")  # pragma: no cover

    @last_output.setter
    def last_output(self, out) -> None:
        self._last_out, self._last_rec = out, None

    def _fast(self, t, q, qd, th):
        """τ, θ̂̇ and the intermediates (a tuple for :meth:`_materialize`) at one state."""
        (sample, kind, model, data, f, lwa, rows, obj_kind, lamM, center, grad, hess, lam, w_const, w_value,
         w_ratio, gamma, min_sv, idx, embed, theta_std, wide, compute) = self._k
        x_d, xd_dot, xd_ddot = sample(t)
        # task kinematics (eq. (1), eq. (2)) and error (eq. (8))
        R = x = None
        if kind == "rows":
            pin.computeJointJacobiansTimeVariation(model, data, q, qd)
            e = pin.updateFramePlacement(model, data, f).translation[rows] - x_d
            J = pin.getFrameJacobian(model, data, f, lwa)[rows]
            Jd = pin.getFrameJacobianTimeVariation(model, data, f, lwa)[rows]
            xdot = J.dot(qd)
            edot = xdot - xd_dot
        elif kind == "pose":
            pin.computeJointJacobiansTimeVariation(model, data, q, qd)
            M = pin.updateFramePlacement(model, data, f)
            J = pin.getFrameJacobian(model, data, f, lwa)
            Jd = pin.getFrameJacobianTimeVariation(model, data, f, lwa)
            x, R = np.array(M.translation), np.array(M.rotation)
            p_d, R_d = Pose._split(x_d)
            E = R.dot(R_d.T)
            e = np.concatenate((x - p_d, pin.log3(E)))
            xdot = J.dot(qd)
            edot = xdot - xd_dot
            edot[3:] = pin.Jlog3(E).dot(E.T.dot(xdot[3:]) - xd_dot[3:])
        else:
            task = self.task
            st = task.evaluate(q, qd)
            e, edot = task.error(st, x_d), task.error_rate(st, x_d, xd_dot)
            J, Jd, xdot, x, R = st.J, st.Jdot, st.xdot, st.x, st.rotation
        # objective (λ∇H, λ∇²H q̇) and weighting
        if obj_kind == "quadratic":
            lg, lhqd = lamM.dot(q - center), lamM.dot(qd)
        elif obj_kind == "zero":
            lg = lhqd = None
        else:
            lg = lam * np.asarray(grad(q))
            lhqd = np.asarray(hess(q)).dot(lam * qd)
        w, wr = w_const if w_const is not None else (w_value(t), w_ratio(t))
        # references (eq. (27), eq. (28), eq. (29))
        A = gram_inverse(J, min_sv)
        v, vdot, a, s = fused_references(J, Jd, A, xd_dot - gamma * e, xd_ddot - gamma * edot, lg, lhqd, qd, wr)
        # Y θ̂ (eq. (16)) and Yᵀ (q̇ - v) for eq. (22)
        if idx is not None:
            Y = wide(q, qd, v, a)
            theta_std[idx] = th
            Yth = Y.dot(theta_std)
        elif embed is not None:
            Y = wide(q, qd, v, a)
            Yth = Y.dot(embed.dot(th))
        else:
            Y = compute(q, qd, v, a)
            Yth = Y.dot(th)
        tau = self._torque(Yth, s)
        sigma = 0.0
        if self.adapt:
            g = s.dot(Y)
            if idx is not None:
                g = g[idx]
            elif embed is not None:
                g = g.dot(embed)
            if self.sigma0:
                sigma = self.sigma(th)
            thd = self._rate(g, w * w, sigma, th)
        else:
            thd = np.zeros(self.p)
        return tau, thd, (x_d, x, R, e, edot, xdot, J, Jd, A, lg, v, vdot, a, s, Y, w, wr, sigma, tau, thd)

    def _materialize(self, rec) -> ControlOutput:
        """The full :class:`ControlOutput` from :meth:`_fast`'s intermediates."""
        x_d, x, R, e, edot, xdot, J, Jd, A, lg, v, vdot, a, s, Y, w, w_ratio, sigma, tau, thd = rec
        xd_pos = np.asarray(Pose._split(x_d)[0]) if R is not None else x_d
        if x is None:  # position rows: x = e + x_d (e was formed from the frame's placement)
            x = e + x_d
        if self._embed_idx is not None:
            Y = Y[:, self._embed_idx]
        elif self._embed is not None:
            Y = Y.dot(self._embed)
        grad = np.zeros(self.n) if lg is None else lg / self.lam
        rho = w * s  # eq. (20)
        refs = References(v=v, vdot=vdot, a=a, e=e, edot=edot, J_pinv=J.T.dot(A), grad=grad, damping=0.0)
        state = TaskState(x=x, J=J, Jdot=Jd, xdot=xdot, rotation=R)
        return ControlOutput(
            tau=tau, theta_hat_dot=thd, x=x, x_d=xd_pos, e=e,
            signals={"v": v, "a": a, "rho": rho, "w": w, "sigma": sigma, "damping": 0.0},
            refs=refs, state=state, Y=Y, w=w, w_ratio=w_ratio, rho=rho, sigma=sigma, target=x_d,
        )

    def lyapunov(self, output: ControlOutput, D: np.ndarray, theta_hat: np.ndarray,
                 theta_true: np.ndarray) -> float:
        """V of Theorem 1 at a sample (see :mod:`rac.controllers.lyapunov`)."""
        return lyapunov(self, D, output, theta_hat, theta_true, self._Gamma)


def _diagonal(G: np.ndarray):
    """A diagonal gain as a float (a multiple of the identity) or its diagonal (n,); None if not diagonal."""
    d = np.diag(G).copy()
    if np.count_nonzero(G - np.diag(d)):
        return None
    return float(d[0]) if (d == d[0]).all() else d
