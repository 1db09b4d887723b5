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
``robot``, ``n``, ``p``, ``theta_hat0`` (:meth:`Controller.__init__` sets them, or the
constructor does); :class:`Controller` supplies ``theta_hat`` (θ̂(0) until the first
step), ``last_output``, ``step``, ``reset`` and the bookkeeping (see
``tests/test_controller_contract.py`` for a computed-torque controller in ~30 lines, and
``tests/test_contracts.py`` for one that sets nothing else). A joint-space controller
returns outputs without ``x``, ``x_d``, ``e`` (they default to None; its result then has
empty ``(N, 0)`` arrays for them).

**What the simulators use, and nothing else.** The attributes ``robot``, ``n``, ``p``,
``theta_hat0``, ``theta_hat``, ``last_output``, ``regressor`` (the parameterisation of
θ̂, for the plant's true θ and Theorem 1's V; None by default) and ``task`` (the task
whose error the outputs carry; None by default), the methods :meth:`~Controller.evaluate`,
:meth:`~Controller.rates`, :meth:`~Controller.output`, :meth:`~Controller.step`,
:meth:`~Controller.reset`, :meth:`~Controller.lyapunov`, and two optional hooks whose
defaults are the documented fallbacks:

* :meth:`Controller.closed_loop_rhs` (default None: the simulator calls ``rates`` and the
  plant's acceleration): a fused closed-loop right-hand side, for instance native code;
* :meth:`Controller.closed_loop_step` (default None: the sampled loop calls ``step`` and the
  plant's ``advance``): a fused sample of a sampled loop, controller step and plant sub-steps
  in one call, for instance native code;
* :meth:`Controller.desired_rotation` (default None: no ``R_d`` signal): the desired
  end-effector rotation of a pose task, recorded as the result's signal ``R_d``.

A controller that wraps another subclasses :class:`ControllerWrapper`, which delegates
all of these (the fused right-hand side only while the wrapper leaves τ and θ̂̇ alone).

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
from typing import TYPE_CHECKING, Any, Callable, Mapping

import numpy as np

from ..errors import ArgumentError, EffortLimitWarning, NonFiniteError, RacError, ShapeError

if TYPE_CHECKING:  # annotations only
    from ..robot.dynamics import RigidBodyDynamics

#: a fused closed-loop right-hand side ``f(t, y, ydot) -> code`` (:meth:`Controller.closed_loop_rhs`)
ClosedLoopRHS = Callable[[float, np.ndarray, np.ndarray], int]
#: a fused sample of a sampled loop ``f(t, q, qd, dt) -> (tau, q_next, qd_next)`` (:meth:`Controller.closed_loop_step`)
ClosedLoopStep = Callable[[float, np.ndarray, np.ndarray, float], tuple]
#: float64 (numpy's dtype objects of float64 arrays are this one: ``is`` is the quick test of _check_output)
_F64 = np.dtype(np.float64)


@dataclass
class ControllerOutput:
    """What one controller evaluation returns; the simulators record it per sample.

    Attributes:
        tau: joint torques (n,), N m (revolute) or N (prismatic).
        theta_hat_dot: θ̂̇ (p,); zeros for a non-adaptive controller.
        x: task value K(q) (k,): the position (k = m, or 3 for a 6-D pose task); None
            (default) for a controller without a task.
        x_d: desired task value (k,), same convention as ``x``; None without a task.
        e: task error (m,) (eq. (8) for the adaptive law); None without a task.
        signals: further named signals, scalars or arrays of fixed shape, recorded by
            the simulators under these names (for the adaptive law: ``v``, ``a``,
            ``rho``, ``w``, ``sigma``, ``damping``).

    A controller's outputs either all carry ``x``, ``x_d``, ``e`` or none does: the
    simulators size the result from the first one.
    """

    tau: np.ndarray
    theta_hat_dot: np.ndarray
    x: np.ndarray | None = None
    x_d: np.ndarray | None = None
    e: np.ndarray | None = None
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

    Attributes every implementation sets in its constructor (or by :meth:`__init__`):
        robot: the controller's model (:class:`rac.robot.Robot`).
        n: number of joints.
        p: number of estimated parameters (0 for a non-adaptive controller).
        theta_hat0: initial estimate (p,).

    Attributes with defaults:
        theta_hat: current estimate (p,), used and advanced by :meth:`step`; θ̂(0) until the
            first step or :meth:`reset` (a constructor may set it).
        last_output: output of the last :meth:`step` (None before the first one).
        regressor: the regressor whose parameterisation θ̂ is in (the simulators ask the
            plant for its θ in it, for Theorem 1's V), or None (default).
        task: the end-effector task whose value and error the outputs carry
            (:class:`rac.task.tasks.Task`), or None (default: a joint-space controller).
    """

    robot: Any
    n: int
    p: int
    theta_hat0: np.ndarray
    theta_hat: np.ndarray
    #: output of the last :meth:`step` (None before the first one)
    last_output: ControllerOutput | None = None
    #: the parameterisation of θ̂ (``compute`` and ``n_params``; ``parameters_of`` for a plant's θ), or None
    regressor: Any = None
    #: the task the outputs' x, x_d, e belong to, or None
    task: Any = None

    def __init__(self, robot, p: int = 0, theta_hat0=None):
        """Set ``robot``, ``n`` = robot.nq, ``p``, ``theta_hat0`` (default zeros) and ``theta_hat``.

        A subclass may call it or set these itself.
        """
        self.robot = robot
        self.n = int(robot.nq)
        self.p = operator.index(p)
        th0 = np.zeros(self.p) if theta_hat0 is None else np.array(theta_hat0, dtype=float)
        if th0.shape != (self.p,):
            raise ShapeError(f"theta_hat0 must have shape ({self.p},), got {th0.shape}")
        self.theta_hat0 = th0
        self.theta_hat = th0.copy()
        self.last_output = None

    def __getattr__(self, name):
        """θ̂ of a controller whose constructor set only θ̂(0): θ̂(0), from the first use on."""
        if name == "theta_hat":
            try:
                th0 = self.theta_hat0
            except AttributeError:
                raise AttributeError(f"{type(self).__name__} has no theta_hat0: a Controller's constructor sets "
                                     "robot, n, p and theta_hat0 (p,) (or calls Controller.__init__)") from None
            self.theta_hat = np.array(th0, dtype=float)
            return self.theta_hat
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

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

    def lyapunov_series(self) -> Callable[[Mapping[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray],
                                          np.ndarray] | None:
        """:meth:`lyapunov` at every recorded sample in one call, for the simulators to compute after the run,
        or None (default: they call :meth:`lyapunov` at each recorded sample).

        Returns:
            ``f(signals, D, theta_hat, theta_true) -> V (N,)``, from the recorded ``signals`` (name -> array
            (N, ...)), the plant's M(q) at each sample D (N, n, n), θ̂ (N, p) and θ (p,): the values
            :meth:`lyapunov` gives sample by sample (to rounding), or None if the signals lack what it needs.
        """
        return None

    def closed_loop_rhs(self, dynamics: RigidBodyDynamics) -> ClosedLoopRHS | None:
        """A fused right-hand side of the closed loop with a plant of these dynamics, or None (default).

        Args:
            dynamics: the plant's forward dynamics (:meth:`rac.sim.Plant.rigid_body_dynamics`).

        Returns:
            ``f(t, y, ydot) -> code``: for y = (q, q̇, θ̂) (2n + p,) it writes ẏ = (q̇, q̈, θ̂̇)
            into ``ydot`` (the same values as :meth:`rates` and the plant's acceleration) and
            returns 0, or a non-zero code where the simulator must compute that call by the
            Python path (which raises the real error: a singular Jacobian, a non-finite
            value). None: :func:`rac.simulate` calls :meth:`rates` and the plant's
            acceleration (the fallback, always correct).
        """
        return None

    def closed_loop_step(self, plant: Any) -> ClosedLoopStep | None:
        """A fused sample of a sampled loop with ``plant`` (a :class:`rac.sim.Plant`), or None (default).

        Returns:
            ``f(t, q, qd, dt) -> (tau, q_next, qd_next)``: what ``tau = self.step(t, q, qd, dt)``
            followed by ``q_next, qd_next = plant.advance(t, q, qd, tau, dt)`` give, with the
            same effects (θ̂ advanced, :attr:`last_output`, the plant's ``last_applied_torque``)
            and the same errors, in one call. :func:`rac.simulate_sampled` asks for it once per
            run, after ``plant.reset()``; f reads what the plant's ``advance`` reads live
            (friction, substeps) at each call, and takes the fallback for a sample where the plant
            changed what f was made from. None: the driver calls :meth:`step` and the plant's
            ``advance`` (the fallback, always correct).
        """
        return None

    def desired_rotation(self, t: float, output: ControllerOutput) -> np.ndarray | None:
        """The desired end-effector rotation R_d(t) (3, 3) of a pose task at a recorded sample, or
        None (default: no such task).

        The simulators ask it once, at the first sample; if it returns an array, they record it
        at every sample as the result's signal ``R_d`` (:attr:`rac.sim.SimulationResult.R_d`).
        ``output`` is the controller's output there (the implementation must not make a lazy
        output compute what it has not computed yet, if it can read R_d elsewhere).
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
            raise ArgumentError(f"dt must be > 0 and finite (the control period, s), got {dt!r}")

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
        """``out`` if τ and θ̂̇ are float64 arrays (n,), (p,) and finite, at every call; else ShapeError
        naming the field (:func:`check_fields`, where the quick test fails) or NonFiniteError naming the
        first non-finite signal. (A wrong shape at a later call must not broadcast into θ̂ + dt θ̂̇ or the
        recorded rows: ``tests/test_controller_contract.py``.)"""
        try:
            tau, thd = out.tau, out.theta_hat_dot
            ok = (tau.dtype is _F64 and thd.dtype is _F64 and tau.shape == (self.n,)
                  and thd.shape == (self.p,))
        except AttributeError:  # not arrays (or not an output)
            ok = False
        if not ok:
            check_fields(self, out)  # names the field (raises), or accepts another float dtype
            tau, thd = out.tau, out.theta_hat_dot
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
            raise NonFiniteError(f"non-finite torque at t = {t:g} (max |theta_hat| = "
                                 f"{np.abs(self.theta_hat).max() if self.p else 0.0:.3g})")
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


def _describe(value) -> str:
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape} and dtype {value.dtype}"
    return f"a {type(value).__name__}" + (f" of length {len(value)}" if hasattr(value, "__len__") else "")


def check_fields(controller, out, where: str = "evaluate") -> None:
    """ShapeError unless ``out`` keeps the :class:`ControllerOutput` contract for ``controller``.

    The one check of what a controller returns (the drivers call it on the first output of a run;
    every wrapped ``evaluate`` calls it when its quick test of τ and θ̂̇ fails): τ a float array
    (n,), θ̂̇ a float array (p,), x, x_d, e each None or a 1-D float array (all None or none), and
    ``signals`` a mapping. The message names the controller, the field and the expected shape.
    """
    name = f"{type(controller).__name__}.{where}"
    if not all(hasattr(out, f) for f in ("tau", "theta_hat_dot")):
        raise ShapeError(f"{name} returned {_describe(out)}; expected a rac.ControllerOutput (tau, theta_hat_dot, ...)")
    n, p = controller.n, controller.p
    for field_name, shape in (("tau", (n,)), ("theta_hat_dot", (p,))):
        v = getattr(out, field_name)
        if not (isinstance(v, np.ndarray) and v.shape == shape and v.dtype.kind == "f"):
            raise ShapeError(f"{name} returned {field_name} as {_describe(v)}; expected a float numpy array of "
                             f"shape {shape} (np.asarray(..., dtype=float))")
    task = [getattr(out, f, None) for f in ("x", "x_d", "e")]
    if any(v is not None for v in task):
        for field_name, v in zip(("x", "x_d", "e"), task):
            if not (isinstance(v, np.ndarray) and v.ndim == 1 and v.dtype.kind == "f"):
                raise ShapeError(f"{name} returned {field_name} as {_describe(v)}; expected a 1-D float numpy "
                                 "array (x, x_d and e are all given or all None)")
    signals = getattr(out, "signals", {})
    if not isinstance(signals, Mapping):
        raise ShapeError(f"{name} returned signals as {_describe(signals)}; expected a mapping name -> value")


class ControllerWrapper(Controller):
    """A controller that wraps another (``inner``) and changes part of it, losing nothing else.

    Every member is the inner controller's: ``robot``, ``n``, ``p``, ``theta_hat`` (the
    inner one is used and advanced), ``theta_hat0``, ``regressor``, ``task``,
    :meth:`evaluate`, :meth:`rates`, :meth:`output`, :meth:`step` and its ``last_output``,
    :meth:`reset`, :meth:`lyapunov`, :meth:`desired_rotation`, :meth:`closed_loop_rhs` and
    :meth:`closed_loop_step`; any other attribute (a trajectory, gains) is read from ``inner`` too. A subclass
    overrides what it changes; one that overrides :meth:`evaluate` (it changes τ or θ̂̇)
    gets :meth:`rates`, :meth:`output` and :meth:`step` computed from its own ``evaluate``
    (as :class:`Controller` does) and no fused right-hand side (:meth:`closed_loop_rhs` is
    None: the inner one would skip the change).

    Args:
        inner: the wrapped :class:`Controller`.
    """

    def __init__(self, inner: Controller):
        if not isinstance(inner, Controller):
            raise ArgumentError(f"inner must be a rac.Controller, got {type(inner).__name__}")
        self.inner = inner
        self.robot = inner.robot
        self.n, self.p = inner.n, inner.p
        self.last_output = None

    def _changes_outputs(self) -> bool:
        """True if a subclass overrides :meth:`evaluate`."""
        return type(self).evaluate is not ControllerWrapper.evaluate

    # θ̂ lives in the wrapped controller
    @property
    def theta_hat(self) -> np.ndarray:
        return self.inner.theta_hat

    @theta_hat.setter
    def theta_hat(self, value) -> None:
        self.inner.theta_hat = value

    @property
    def theta_hat0(self) -> np.ndarray:
        return self.inner.theta_hat0

    @property
    def n_params(self) -> int:
        """The size of the wrapped controller's parameter estimate (``p`` without an update law's states)."""
        return getattr(self.inner, "n_params", self.inner.p)

    @property
    def regressor(self):
        """The wrapped controller's regressor (the simulators ask the plant for θ in it)."""
        return self.inner.regressor

    @property
    def task(self):
        """The wrapped controller's task."""
        return self.inner.task

    def evaluate(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray) -> ControllerOutput:
        return self.inner.evaluate(t, q, qd, theta_hat)

    evaluate._rac_checked = True  # the inner controller checks its own

    def rates(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray):
        if self._changes_outputs():
            return Controller.rates(self, t, q, qd, theta_hat)
        return self.inner.rates(t, q, qd, theta_hat)

    rates._rac_checked = True  # checked by the inner controller, or by the subclass's evaluate

    def output(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray) -> ControllerOutput:
        if self._changes_outputs():
            return self.evaluate(t, q, qd, theta_hat)
        return self.inner.output(t, q, qd, theta_hat)

    output._rac_checked = True

    def step(self, t: float, q, qd, dt: float) -> np.ndarray:
        if self._changes_outputs():
            return Controller.step(self, t, q, qd, dt)
        tau = self.inner.step(t, q, qd, dt)
        self.last_output = self.inner.last_output
        return tau

    def reset(self, theta_hat0=None) -> None:
        self.inner.reset(theta_hat0)
        self.last_output = None

    def lyapunov(self, output, D, theta_hat, theta_true):
        return self.inner.lyapunov(output, D, theta_hat, theta_true)

    def desired_rotation(self, t: float, output: ControllerOutput) -> np.ndarray | None:
        return self.inner.desired_rotation(t, output)

    def closed_loop_rhs(self, dynamics: RigidBodyDynamics) -> ClosedLoopRHS | None:
        """The inner controller's, while the wrapper leaves τ and θ̂̇ alone (else None)."""
        cls = type(self)
        if (self._changes_outputs() or cls.rates is not ControllerWrapper.rates
                or cls.output is not ControllerWrapper.output):
            return None
        return self.inner.closed_loop_rhs(dynamics)

    def closed_loop_step(self, plant: Any) -> ClosedLoopStep | None:
        """The inner controller's fused sample, while the wrapper leaves τ, θ̂̇ and :meth:`step` alone
        (else None); the wrapper's :attr:`last_output` follows the inner one's, as in :meth:`step`."""
        cls = type(self)
        if self._changes_outputs() or cls.step is not ControllerWrapper.step:
            return None
        f = self.inner.closed_loop_step(plant)
        if f is None:
            return None
        inner = self.inner

        def fused(t, q, qd, dt):
            out = f(t, q, qd, dt)
            self.last_output = inner.last_output
            return out

        return fused

    def __getattr__(self, name):  # a trajectory, gains... of the wrapped controller
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)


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
