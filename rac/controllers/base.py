"""The Controller interface: what every joint-torque controller in rac provides.

A controller maps the measured state (t, q, q̇) and its parameter estimate θ̂ to a
joint torque τ and, for adaptive laws, to the rate θ̂̇. rac's simulators
(:func:`rac.simulate`, :func:`rac.simulate_sampled`) and a user's own torque loop
drive any controller through this interface only:

* :meth:`Controller.evaluate` is pure: the right-hand side of the closed loop whose
  state is (q, q̇, θ̂). It returns a :class:`ControllerOutput`.
* :meth:`Controller.step` is for a sampled loop: τ for the measured state, θ̂
  advanced by one explicit Euler step θ̂ ← θ̂ + dt θ̂̇ (zero-order hold). The output
  of that evaluation stays readable as :attr:`Controller.last_output`, so a loop that
  logs signals never evaluates twice.

A non-adaptive controller has ``p = 0`` (θ̂ is an empty vector) or simply returns a
zero θ̂̇. Writing one takes a constructor, :meth:`evaluate` and the attributes
``robot``, ``n``, ``p``, ``theta_hat0``; :class:`Controller` supplies ``step``,
``reset`` and the bookkeeping (see ``tests/test_controller_contract.py`` for a
computed-torque controller in ~30 lines).

**Checks every controller gets.** A subclass's ``evaluate`` is wrapped once, when
the class is defined (:meth:`Controller.__init_subclass__`): its inputs are checked
for shape ((n,), (n,), (p,)) and finiteness, and its output τ and θ̂̇ for
finiteness, so NaN or inf never leaves a controller. Any failure is a
:class:`~rac.errors.RacError` naming the argument or the quantity
(:class:`~rac.errors.ShapeError`, :class:`~rac.errors.ArgumentError`,
:class:`~rac.errors.NonFiniteError`). The checks are a few scalar tests and one
dot product per vector (the README's "Performance" section gives their cost).
:meth:`Controller.step` also refuses a dt that is not finite and > 0, never lets θ̂
become non-finite, and warns (:class:`~rac.errors.EffortLimitWarning`) when τ
exceeds the model's effort limits; it never clamps τ.
"""

from __future__ import annotations

import abc
import functools
import math
import operator
import warnings
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ..errors import ArgumentError, EffortLimitWarning, NonFiniteError, RacError, ShapeError


@dataclass
class ControllerOutput:
    """What one controller evaluation returns; the simulators record it per sample.

    Attributes:
        tau: joint torques (n,), N m (revolute) or N (prismatic).
        theta_hat_dot: θ̂̇ (p,); zeros for a non-adaptive controller.
        x: task value K(q) (k,): the position (k = m, or 3 for a 6-D pose task).
        x_d: desired task value (k,), same convention as ``x``.
        e: task error (m,) (eq. (8) for the adaptive law).
        signals: further named signals, scalars or arrays of fixed shape, recorded by
            the simulators under these names (for the adaptive law: ``v``, ``a``,
            ``rho``, ``w``, ``sigma``, ``damping``).
    """

    tau: np.ndarray
    theta_hat_dot: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    e: np.ndarray
    signals: Mapping[str, Any] = field(default_factory=dict)


def check_parts(task=None, trajectory=None, regressor=None, objective=None, weighting=None) -> None:
    """ArgumentError unless each given part has the methods a controller calls on it."""
    from ..task.tasks import Task

    if task is not None and not isinstance(task, Task):
        raise ArgumentError(f"task must be a rac task (PlanarPosition, Position, Pose), got {type(task).__name__}")
    need = (("trajectory", trajectory, ("sample",), "sample(t) -> (x_d, xd_dot, xd_ddot)"),
            ("regressor", regressor, ("compute", "n_params"), "compute(q, qd, v, a) and n_params"),
            ("objective", objective, ("gradient", "hessian"), "gradient(q) and hessian(q)"),
            ("weighting", weighting, ("value", "ratio"), "value(t) and ratio(t)"))
    for name, part, attrs, what in need:
        if part is not None and not all(hasattr(part, a) for a in attrs):
            raise ArgumentError(f"{name} must be an object with {what}, got {type(part).__name__}")
    if regressor is not None:
        try:
            p = operator.index(regressor.n_params)
        except TypeError:
            p = -1
        if p < 0:
            raise ArgumentError(f"regressor.n_params must be an integer >= 0, got {regressor.n_params!r}")


def numbers(**values) -> tuple:
    """The given values as floats (NaN and inf pass), or ArgumentError naming the one that is not a number."""
    from .._checks import as_float

    return tuple(as_float(v, k) for k, v in values.items())


def _checked(f, name: str):
    """``f`` (a controller's ``evaluate`` or ``rates``) with the input and output checks around it."""

    @functools.wraps(f)
    def wrapper(self, t, q, qd, theta_hat):
        q, qd, theta_hat = self._check_inputs(t, q, qd, theta_hat)
        try:
            out = f(self, t, q, qd, theta_hat)
        except (OverflowError, ZeroDivisionError, FloatingPointError, ValueError) as exc:
            if isinstance(exc, ValueError) and (isinstance(exc, RacError) or "math domain" not in str(exc)):
                raise  # a real error, not math.cos(inf) and the like
            raise NonFiniteError(f"{type(self).__name__}.{name} overflowed at t = {t:g}: {exc} "
                                 "(an input or a gain is too large)") from exc
        if name != "rates":  # evaluate, output
            return self._check_output(t, q, qd, theta_hat, out)
        tau, thd = out
        if not math.isfinite(sum(np.asarray(tau).tolist()) + sum(np.asarray(thd).tolist())):
            self.evaluate(t, q, qd, theta_hat)  # the full output names the non-finite signal
            raise NonFiniteError(f"{type(self).__name__}.rates: non-finite tau or theta_hat_dot at t = {t:g}")
        return out

    wrapper._rac_checked = True
    return wrapper


class Controller(abc.ABC):
    """Interface of a joint-torque controller for a fixed-base arm.

    Attributes every implementation sets in its constructor:
        robot: the controller's model (:class:`rac.robot.Robot`).
        n: number of joints.
        p: number of estimated parameters (0 for a non-adaptive controller).
        theta_hat0: initial estimate (p,).
        theta_hat: current estimate (p,), used and advanced by :meth:`step`.
    """

    robot: Any
    n: int
    p: int
    theta_hat0: np.ndarray
    theta_hat: np.ndarray
    #: output of the last :meth:`step` (None before the first one)
    last_output: ControllerOutput | None = None

    def __init_subclass__(cls, **kwargs):
        """Wrap the subclass's ``evaluate`` (and ``rates`` and ``output``, if it has its own) with the
        input and output checks, once per class."""
        super().__init_subclass__(**kwargs)
        for name in ("evaluate", "rates", "output"):
            f = cls.__dict__.get(name)
            if f is None or getattr(f, "__isabstractmethod__", False) or getattr(f, "_rac_checked", False):
                continue
            setattr(cls, name, _checked(f, name))

    @abc.abstractmethod
    def evaluate(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray) -> ControllerOutput:
        """τ and θ̂̇ at one state; changes no state of the controller.

        Args:
            t: time, s.
            q: joint positions (n,), model order.
            qd: joint velocities (n,).
            theta_hat: parameter estimate (p,).

        Returns:
            The :class:`ControllerOutput` at (t, q, q̇, θ̂).
        """

    def rates(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(τ (n,), θ̂̇ (p,)) at one state, no output object: the simulators' right-hand side.

        The default takes them from :meth:`evaluate`; a controller with a leaner path
        overrides it (it must return the same values; it is checked like evaluate).
        """
        out = self.evaluate(t, q, qd, theta_hat)
        return out.tau, out.theta_hat_dot

    def output(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray) -> ControllerOutput:
        """The output the simulators record at a sample: :meth:`evaluate`'s by default.

        A controller with a faster path may return the same values computed there (parts
        used only for analysis may be computed when first read).
        """
        return self.evaluate(t, q, qd, theta_hat)

    def lyapunov(self, output: ControllerOutput, D: np.ndarray, theta_hat: np.ndarray,
                 theta_true: np.ndarray) -> float | None:
        """A Lyapunov function of the closed loop at a recorded sample, if the law has one.

        Args:
            output: the controller's output at the sample.
            D: the plant's true inertia matrix M(q) (n, n).
            theta_hat: the estimate at the sample (p,).
            theta_true: the plant's true parameters in this controller's parameterisation (p,).

        Returns:
            V, or None (default) when the controller has no such function. The
            simulators record it as the signal ``V`` and report whether it increased.
        """
        return None

    def reset(self, theta_hat0=None) -> None:
        """Set θ̂ back to θ̂(0) (or to a new θ̂(0), shape (p,)) and forget the last output."""
        if theta_hat0 is not None:
            a = np.asarray(theta_hat0, dtype=float)
            if a.shape != (self.p,):
                raise ShapeError(f"theta_hat0 must have shape ({self.p},), got {a.shape}")
            self.theta_hat0 = a.copy()
        self.theta_hat = np.array(self.theta_hat0, dtype=float)
        self.last_output = None
        self._effort_warned = False

    def step(self, t: float, q, qd, dt: float) -> np.ndarray:
        """One sample of a torque loop: τ (n,) for the measured state, θ̂ advanced by dt.

        θ̂ ← θ̂ + dt θ̂̇ (explicit Euler, consistent with τ held over the period). The
        full output is :attr:`last_output` afterwards. A τ beyond the model's effort
        limits is returned as computed (never clamped) with an
        :class:`~rac.errors.EffortLimitWarning`.

        Raises:
            ShapeError: q or qd not of shape (n,).
            ArgumentError: non-finite measurements or t, or dt not a finite number > 0.
            NonFiniteError: τ or the new θ̂ came out non-finite (θ̂ is then left unchanged).
        """
        self._check_dt(dt)
        out = self.evaluate(t, q, qd, self.theta_hat)
        self._accept(t, out, dt)
        return out.tau

    # -- the checks (cheap: scalar tests and one sum per vector) ----------------------
    def _check_measurement(self, t, q, qd, dt):
        """For a ``step`` that does not go through :meth:`evaluate`: dt, then q, q̇ (and θ̂) as
        :meth:`_check_inputs` checks them; returns (q, q̇) as float arrays."""
        self._check_dt(dt)
        q, qd, _ = self._check_inputs(t, q, qd, self.theta_hat)
        return q, qd

    def _finish_step(self, t, tau, theta_hat_dot, dt) -> np.ndarray:
        """For a ``step`` that does not go through :meth:`evaluate`: check τ (finite, effort
        warning) and return the new θ̂ = θ̂ + dt θ̂̇, refusing a non-finite one."""
        self._check_torque(t, tau)
        if self.p:
            self.theta_hat = self._advanced(t, theta_hat_dot, dt)
        return self.theta_hat

    @staticmethod
    def _check_dt(dt) -> None:
        try:
            ok = dt > 0 and math.isfinite(dt)  # False for NaN
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ArgumentError(f"dt must be > 0 and finite (the sample period, s), got {dt!r}")

    def _check_inputs(self, t, q, qd, theta_hat):
        """q, qd, θ̂ as float arrays of shapes (n,), (n,), (p,), all finite, t finite."""
        try:
            q = np.asarray(q, dtype=float)
            qd = np.asarray(qd, dtype=float)
            theta_hat = np.asarray(theta_hat, dtype=float)
        except (TypeError, ValueError):
            raise ShapeError(f"q, qd and theta_hat must be arrays of real numbers, got {type(q).__name__}, "
                             f"{type(qd).__name__} and {type(theta_hat).__name__}") from None
        n = self.n
        if q.shape != (n,) or qd.shape != (n,) or theta_hat.shape != (self.p,):
            raise ShapeError(f"q and qd must have shape ({n},) and theta_hat ({self.p},), "
                             f"got {q.shape}, {qd.shape} and {theta_hat.shape}")
        try:
            # NaN and inf propagate through a sum (inf - inf is NaN); sum of a list: ~0.15 µs per vector
            ok = math.isfinite(t + sum(q.tolist()) + sum(qd.tolist()) + sum(theta_hat.tolist()))
        except TypeError:
            ok = False
        if not ok:
            self._bad_inputs(t, q, qd, theta_hat)
        return q, qd, theta_hat

    @staticmethod
    def _bad_inputs(t, q, qd, theta_hat):
        """Raise the ArgumentError that names the bad input (slow path of :meth:`_check_inputs`)."""
        try:
            t_ok = not isinstance(t, (bool, np.bool_)) and math.isfinite(t)
        except TypeError:
            raise ArgumentError(f"t must be a finite number (s), got {t!r}") from None
        if not t_ok:
            raise ArgumentError(f"t must be a finite number (s), got {t!r}")
        for name, a in (("q", q), ("qd", qd), ("theta_hat", theta_hat)):
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                k = int(bad[0])
                raise ArgumentError(f"non-finite measurement at t = {t:g}: {name}[{k}] = {a[k]} "
                                    f"(q, qd and theta_hat must be finite)")
        a = np.concatenate([q, qd, theta_hat])
        raise ArgumentError(f"the inputs at t = {t:g} are too large: their sum overflows (largest |entry| "
                            f"{np.abs(a).max():.3g}); q, qd and theta_hat must be finite and physical")

    def _check_output(self, t, q, qd, theta_hat, out: ControllerOutput) -> ControllerOutput:
        """``out`` if τ and θ̂̇ are finite, else NonFiniteError naming the first non-finite signal."""
        tau, thd = np.asarray(out.tau), np.asarray(out.theta_hat_dot)
        if math.isfinite(sum(tau.tolist()) + sum(thd.tolist())):
            return out
        what = "tau" if not np.isfinite(tau).all() else "theta_hat_dot"
        causes = [k for k, v in out.signals.items()
                  if not np.isfinite(np.asarray(v, dtype=float)).all()]
        cause = (f"non-finite signal(s) {', '.join(causes)}" if causes else
                 "overflow in the torque law (a gain, theta_hat or the state is too large)")
        raise NonFiniteError(f"{type(self).__name__}: {what} is non-finite at t = {t:g} ({cause}) "
                             f"with finite inputs q = {np.array2string(q, precision=4)}, "
                             f"qd = {np.array2string(qd, precision=4)}")

    def _effort_limits(self) -> np.ndarray:
        """|τ_i| limits of the controller's model (n,) (inf where the URDF gives none), cached."""
        lim = getattr(self, "_effort_cache", None)
        if lim is None or not hasattr(self, "_effort_list"):  # (an object pickled before _effort_list)
            try:
                lim = self.robot.effort_limits  # the URDF's, inf where it gives none
            except AttributeError:
                lim = np.full(self.n, np.inf)
            if lim.shape != (self.n,):
                lim = np.full(self.n, np.inf)
            self._effort_cache = lim
            self._effort_min = float(np.min(lim)) if lim.size else np.inf
            self._effort_list = lim.tolist()  # for the exact test on Python floats (_over_effort)
        return lim

    def _check_effort(self, t, tau: np.ndarray, stacklevel: int = 3) -> None:
        """EffortLimitWarning (once until reset) if τ exceeds the model's effort limits; never clamps."""
        if getattr(self, "_effort_warned", False):  # warned already: nothing to test until reset()
            return
        lim = self._effort_limits()
        if self._over_effort(np.asarray(tau).tolist()):
            self._effort_warned = True  # once per controller until reset(): a loop must not flood stderr
            k = int(np.argmax(np.abs(tau) / lim))
            warnings.warn(EffortLimitWarning(
                f"tau[{k}] = {tau[k]:.4g} exceeds the effort limit {lim[k]:.4g} of joint {k} at t = {t:g} "
                f"(|tau| / limit = {abs(tau[k]) / lim[k]:.3g}; rac does not clamp it; warned once until reset())"),
                stacklevel=stacklevel)

    def _over_effort(self, tau_list: list) -> bool:
        """True if a torque (as a list of floats) exceeds its joint's effort limit: the exact test of
        :meth:`_check_effort`, in ~0.5 µs (a torque loop on an arm whose joints have different
        limits passes the smallest one all the time)."""
        limits = getattr(self, "_effort_list", None)
        if limits is None:  # not cached yet (or an object pickled before _effort_list)
            self._effort_limits()
            limits = self._effort_list
        if max(map(abs, tau_list), default=0.0) <= self._effort_min:
            return False
        return any(map(operator.gt, map(abs, tau_list), limits))

    def _check_torque(self, t, tau, stacklevel: int = 5) -> None:
        """NonFiniteError for a non-finite τ; the effort-limit warning (:meth:`_check_effort`)."""
        tau = np.asarray(tau)
        if not math.isfinite(sum(tau.tolist())):  # evaluate() already refuses this; a guard for unwrapped subclasses
            raise NonFiniteError(f"non-finite torque at t = {t} (theta_hat = {self.theta_hat})")
        self._check_effort(t, tau, stacklevel=stacklevel)

    def _advanced(self, t, theta_hat_dot, dt) -> np.ndarray:
        """θ̂ + dt θ̂̇, or NonFiniteError (θ̂ is then left unchanged)."""
        new = self.theta_hat + dt * theta_hat_dot
        if not math.isfinite(sum(new.tolist())):
            raise NonFiniteError(f"theta_hat would become non-finite at t = {t:g}: theta_hat + dt * theta_hat_dot "
                                 f"with dt = {dt:g} (max |theta_hat_dot| = {np.abs(theta_hat_dot).max():.3g}); "
                                 "theta_hat is left unchanged")
        return new

    def _accept(self, t, out: ControllerOutput, dt: float, record: bool = True) -> None:
        self._check_torque(t, out.tau)
        if record:
            self.last_output = out
        if self.p:
            self.theta_hat = self._advanced(t, out.theta_hat_dot, dt)


def check_regressor_fits(regressor, robot, p: int) -> None:
    """Raise ShapeError unless ``regressor.compute`` gives Y of shape (n, p) for ``robot``.

    One probe at the neutral configuration with zero velocities; shared by the
    controllers that take a regressor (the adaptive law, Niemeyer–Slotine).
    """
    n = robot.nq
    z = np.zeros(n)
    try:
        Y0 = np.asarray(regressor.compute(robot.neutral(), z, z, z))
    except (ValueError, TypeError, RuntimeError) as exc:
        raise ShapeError(f"the regressor does not fit {robot.name} (n = {n}): {exc}") from exc
    if Y0.shape != (n, p):
        raise ShapeError(f"regressor returns Y of shape {Y0.shape}, expected ({n}, {p}) for {robot.name}")
