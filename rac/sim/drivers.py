"""Closed-loop drivers: any :class:`~rac.controllers.Controller` against any :class:`~rac.sim.Plant`.

* :func:`simulate`: the continuous closed loop as one ODE with state y = (q, q̇, θ̂)
  (n + n + p), so an error-controlled integrator treats the adaptation law like
  the mechanics (integrators: :mod:`rac.sim.integrate`).
* :func:`simulate_sampled`: a sampled torque loop, ``controller.step`` every control
  period dt with τ held while the plant advances itself (:meth:`rac.sim.Plant.advance`).

Both record, at each output time, exactly what the controller returned there (one
evaluation per sample, never repeated afterwards), Theorem 1's V where the
controller provides a Lyapunov function and the plant knows its θ, and hand each
sample to an optional ``on_sample(t, sample)`` callback (a live viewer, progress).

The drivers use only what :class:`~rac.controllers.Controller` and :class:`~rac.sim.Plant`
declare (:mod:`rac.controllers.base`, :mod:`rac.sim.plant`): the optional fast paths are
the plant's :meth:`~rac.sim.Plant.rigid_body_dynamics` and the controller's
:meth:`~rac.controllers.Controller.closed_loop_rhs`, a pose run's desired rotation is the
controller's :meth:`~rac.controllers.Controller.desired_rotation`.

A run that leaves the admissible region (non-finite state, |q̇| or |θ̂| above a
bound, a singular Jacobian, a failing or collapsing integrator step) stops with
:class:`~rac.errors.SimulationDivergedError`, which says when and why and carries
the result up to the last good sample. What a run could not record is said in
``info["not_recorded"]`` (``V``: the controller has no regressor or Lyapunov function, or
the plant does not know its parameters; ``tau_applied``: the plant's ``advance`` did not
report the torque it applied), never silently left out. Joint-limit excursions of the plant are not
errors: they are counted and reported in the result (``info["limits"]``: position,
velocity and effort excursions per joint, and the plant's torque saturation,
see :func:`rac.sim.limits.limit_report`).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .. import _checks as chk
from ..controllers.base import Controller, ControllerOutput
from ..errors import (
    ArgumentError,
    EffortLimitWarning,
    LimitError,
    MeasurementFaultError,
    NonFiniteError,
    SimulationDivergedError,
    SingularJacobianError,
)
from ._guards import check_memory, stall_monitor
from .contract import check_first
from .faults import FaultPolicy, sampled_step
from .integrate import DEFAULT_METHOD, canonical_method, rk4_steps, scipy_solver
from .limits import limit_report
from .plant import Plant
from .result import DESIRED_ROTATION, SimulationResult


@dataclass
class Sample:
    """One recorded sample, as handed to ``on_sample(t, sample)``.

    Attributes:
        index: sample number (0-based).   t: time, s.
        q, qd: joint state (n,).   theta_hat: the estimate used at this sample (p,).
        output: what the controller returned here.   V: Theorem 1's V, or None.
    """

    index: int
    t: float
    q: np.ndarray
    qd: np.ndarray
    theta_hat: np.ndarray
    output: ControllerOutput
    V: float | None


class _Recorder:
    """Preallocated per-sample arrays, filled from the controller's outputs.

    The arrays of x, x_d, e are kept only if the first output has them; R_d only if the
    controller's ``desired_rotation`` gives one at the first sample.
    """

    def __init__(self, controller: Controller, plant: Plant, times: np.ndarray, theta_true, on_sample,
                 sampled: bool = False):
        self.ctrl, self.plant, self.times = controller, plant, times
        self.theta_true, self.no_V = _true_parameters(controller, plant, theta_true)
        self.on_sample = on_sample
        # Theorem 1's V after the run, vectorised, where the controller offers it; per sample with a callback
        # (it is handed V) or where the controller has only lyapunov()
        self.V_series = (None if on_sample is not None or self.theta_true is None
                         else controller.lyapunov_series())
        # V by lyapunov() at each recorded sample (else at sample 0 only, the rest after the run)
        self.per_sample_V = self.theta_true is not None and self.V_series is None
        self.sampled = sampled  # a sampled loop: the plant reports the torque it applied
        n, p, N = controller.n, controller.p, len(times)
        self.q = np.empty((N, n))
        self.qd = np.empty((N, n))
        self.theta_hat = np.empty((N, p))
        self.tau = self.x = self.x_d = self.e = self.R_d = None
        self.signals: dict = {}
        self.count = 0
        self.tau_applied: np.ndarray | None = None  # what the plant applied (sampled loops)

    def applied(self, i: int, tau) -> None:
        """Note the torque the plant applied over the period starting at sample i (None: unknown)."""
        if tau is None:
            return
        if self.tau_applied is None:
            self.tau_applied = np.full((len(self.times), self.ctrl.n), np.nan)
        self.tau_applied[i] = tau

    def _alloc(self, t: float, out: ControllerOutput):
        """Size the arrays from the first output; returns the first R_d (or None)."""
        N = len(self.times)
        full = lambda a: np.full((N,) + np.shape(a), np.nan)  # noqa: E731
        task = lambda a: None if a is None else full(a)  # noqa: E731  (x, x_d, e: optional)
        self.tau, self.x, self.x_d, self.e = full(out.tau), task(out.x), task(out.x_d), task(out.e)
        self.signals = {k: full(v) for k, v in out.signals.items()}
        self.signals["V"] = np.full(N, np.nan)
        R = self.ctrl.desired_rotation(t, out)
        if R is not None:
            self.R_d = self.signals[DESIRED_ROTATION] = np.full((N, 3, 3), np.nan)
        return R

    def record(self, t: float, q, qd, th, out: ControllerOutput) -> None:
        i = self.count
        first = self.tau is None
        R = self._alloc(t, out) if first else None
        self.q[i], self.qd[i], self.theta_hat[i], self.tau[i] = q, qd, th, out.tau
        if self.x is not None:
            self.x[i] = out.x
        if self.x_d is not None:
            self.x_d[i] = out.x_d
        if self.e is not None:
            self.e[i] = out.e
        for k, v in out.signals.items():
            self.signals[k][i] = v
        if self.R_d is not None:
            self.R_d[i] = R if first else self.ctrl.desired_rotation(t, out)
        V = self._lyapunov(i, out, q, th)
        self.count = i + 1
        if self.on_sample is not None:
            self.on_sample(t, Sample(i, t, self.q[i], self.qd[i], self.theta_hat[i], out, V))

    def _lyapunov(self, i: int, out: ControllerOutput, q, th) -> float | None:
        """Theorem 1's V at output sample i (recorded in ``signals["V"]``), or None without the plant's θ or
        where it is computed after the run (:meth:`_V_after`). At sample 0 V is computed both ways: the series
        is kept only if it takes these signals and gives the per-sample value (to 1e-12 relative)."""
        if self.theta_true is None:
            return None
        if self.V_series is not None and i:
            return None  # after the run (_V_after)
        D = self.plant.mass_matrix(q)
        V = self.ctrl.lyapunov(out, D, th, self.theta_true)
        if V is not None:
            self.signals["V"][i] = V
        if self.V_series is not None:  # i == 0: does the series give this V from the recorded signals?
            first = self.V_series({k: a[:1] for k, a in self.signals.items()}, D[None], np.asarray(th)[None],
                                  self.theta_true)
            if V is None or first is None or not abs(float(first[0]) - V) <= 1e-12 * abs(V):
                self.V_series = None  # it does not: V per sample
                self.per_sample_V = True
        return V

    #: samples per chunk of the after-the-run V (the M(q) of a chunk: CHUNK n² floats)
    V_CHUNK = 4096

    def _V_after(self, N: int) -> None:
        """V at output samples [1, N) (sample 0 is per sample: :meth:`_lyapunov`) by the controller's
        ``lyapunov_series``, from the recorded signals, θ̂ and the plant's M(q) at each recorded q
        (:meth:`~rac.sim.Plant.mass_matrices`), in chunks of :data:`V_CHUNK` samples."""
        f, self.V_series = self.V_series, None
        if f is None or N < 2 or "V" not in self.signals:
            return
        mass, V = self.plant.mass_matrices, self.signals["V"]
        for a in range(1, N, self.V_CHUNK):
            b = min(N, a + self.V_CHUNK)
            D = mass(self.q[a:b])
            V[a:b] = f({k: v[a:b] for k, v in self.signals.items()}, D, self.theta_hat[a:b], self.theta_true)

    def finish(self) -> None:
        """What the recorder computes after the run, before its result is cut: V (:meth:`_V_after`)."""
        self._V_after(self.count)

    def record_output(self, i: int, t: float, q, qd, th, out: ControllerOutput) -> None:
        """Output sample i of a sampled loop: what the controller returned (τ, x, x_d, e, signals, R_d) and V;
        the state (q, q̇, θ̂) goes into ``self.q``/``qd``/``theta_hat`` separately (:class:`_StateBlock`)."""
        if self.tau is None:
            R = self._alloc(t, out)
            self._rows = [(k, a) for k, a in self.signals.items() if k != "V" and a is not self.R_d]
            self._task = [(name, a) for name, a in (("x", self.x), ("x_d", self.x_d), ("e", self.e))
                          if a is not None]
        else:
            R = None
        self.tau[i] = out.tau
        for name, a in self._task:
            a[i] = getattr(out, name)
        sig = out.signals
        for k, a in self._rows:
            a[i] = sig[k]
        if self.R_d is not None:
            self.R_d[i] = R if R is not None else self.ctrl.desired_rotation(t, out)
        V = self._lyapunov(i, out, q, th) if self.per_sample_V or not i else None
        self.count = i + 1
        if self.on_sample is not None:
            self._pending = (out, V)

    def announce(self, i: int, t: float) -> None:
        """Hand output sample i (recorded, its state checked) to ``on_sample``."""
        out, V = self._pending
        self.on_sample(t, Sample(i, t, self.q[i], self.qd[i], self.theta_hat[i], out, V))

    def result(self, info: dict) -> SimulationResult:
        N = self.count
        self._V_after(N)
        cut = lambda a: a[:N].copy()  # noqa: E731
        none = np.empty((N, 0))  # x, x_d, e of a controller without a task
        if self.tau is None:  # nothing recorded
            self.tau = np.empty((0, self.ctrl.n))
        q = cut(self.q)
        signals = {k: cut(v) for k, v in self.signals.items()}
        if "V" in signals and np.isnan(signals["V"]).all():
            del signals["V"]
        V = signals.get("V")
        if V is not None and N > 1:
            info["lyapunov_increase_max"] = float(max(0.0, np.nanmax(np.diff(V))))
        lo, hi = self.plant.lower_limits, self.plant.upper_limits
        outside = (q < lo - 1e-12) | (q > hi + 1e-12)
        entries = int(outside[0].sum() + np.sum(outside[1:] & ~outside[:-1])) if N else 0
        applied = None if self.tau_applied is None else cut(self.tau_applied)
        if applied is not None:
            signals["tau_applied"] = applied
        missing = {}  # what the run could not record, and why (the contracts' fallbacks, said)
        if "V" not in signals and N:
            missing["V"] = self.no_V or "the controller's lyapunov() gave None (it has no Lyapunov function)"
        if self.sampled and applied is None and N > 1:
            missing["tau_applied"] = "the plant's advance() did not report the torque it applied (last_applied_torque)"
        if missing:
            info["not_recorded"] = missing
        info["limits"] = limit_report(self.times[:N], q, cut(self.qd), cut(self.tau), self.plant, applied,
                                      signals.get("tau_unlimited"))
        return SimulationResult(
            t=self.times[:N].astype(float), q=q, qd=cut(self.qd), tau=cut(self.tau), theta_hat=cut(self.theta_hat),
            x=none if self.x is None else cut(self.x), x_d=none if self.x_d is None else cut(self.x_d),
            e=none if self.e is None else cut(self.e), signals=signals,
            theta_true=None if self.theta_true is None else np.asarray(self.theta_true, dtype=float),
            joint_limit_violations=entries, joint_limit_samples=int(outside.any(axis=1).sum()),
            joint_names=list(self.plant.joint_names), info=info,
        )


class _Checks:
    """Divergence checks on the closed-loop state y = (q, q̇, θ̂)."""

    def __init__(self, n: int, qd_max: float, theta_max: float, hint: str = ""):
        self.n, self.qd_max, self.theta_max = n, qd_max, theta_max
        self.hint = hint  # appended to a state blow-up's reason (what to do)
        self._bounds: np.ndarray | None = None  # |y| <= bounds: the usual case (sized on the first call)

    def _bounds_for(self, size: int) -> np.ndarray:
        """(|q| < inf, |q̇| <= qd_max, |θ̂| <= theta_max) as one bound per component of y (|q_i| < inf is
        |q_i| <= the largest float)."""
        n = self.n
        b = np.full(size, self.theta_max)
        b[:n], b[n:2 * n] = np.finfo(float).max, self.qd_max
        self._bounds = b
        return b

    def __call__(self, t: float, y: np.ndarray) -> None:
        b = self._bounds
        if b is None or b.size != y.size:
            b = self._bounds_for(y.size)
        if (abs(y) <= b).all():  # the usual case, in one comparison (False for a NaN)
            return
        n = self.n
        if not np.isfinite(y).all():
            bad = np.flatnonzero(~np.isfinite(y))
            raise SimulationDivergedError(t, f"state blow-up: non-finite state component(s) {self._names(bad)}"
                                          + self.hint)
        qd = y[n:2 * n]
        k = int(np.argmax(np.abs(qd)))
        if abs(qd[k]) > self.qd_max:
            raise SimulationDivergedError(t, f"state blow-up: |qd[{k}]| = {abs(qd[k]):.3g} exceeds qd_max = "
                                          f"{self.qd_max:.3g}" + self.hint)
        th = y[2 * n:]
        if th.size and np.max(np.abs(th)) > self.theta_max:
            k = int(np.argmax(np.abs(th)))
            raise SimulationDivergedError(t, f"state blow-up: |theta_hat[{k}]| = {abs(th[k]):.3g} exceeds theta_max = "
                                          f"{self.theta_max:.3g}" + self.hint)

    def _names(self, idx) -> str:
        n = self.n
        return ", ".join(f"q[{i}]" if i < n else f"qd[{i - n}]" if i < 2 * n else f"theta_hat[{i - 2 * n}]"
                         for i in idx[:6])


def _singular(t: float, q: np.ndarray, exc: SingularJacobianError) -> SimulationDivergedError:
    return SimulationDivergedError(t, f"{exc} at q = {np.array2string(q, precision=4)}")


#: every this many recorded samples (and at the last) simulate checks that the plant is unchanged
PLANT_CHECK_EVERY = 100

#: the controller failures a simulator turns into SimulationDivergedError
_FAILURES = (SingularJacobianError, NonFiniteError, ArgumentError)


def _evaluate(f, t: float, q, qd, th, check=None, y=None):
    """``f(t, q, qd, th)`` (a controller's ``evaluate`` or ``output``) at one state; a failure is reported
    as a state blow-up first if the state is one."""
    try:
        return f(t, q, qd, th)
    except _FAILURES as exc:
        _failed(t, q, qd, th, exc, check, y)


def _failed(t: float, q, qd, th, exc: Exception, check=None, y=None):
    """Raise SimulationDivergedError for the controller failure ``exc`` at this state (a state blow-up
    first if the state is one)."""
    if check is not None:  # a blown-up state trips the Jacobian first: name the real fault
        check(t, np.concatenate([q, qd, th]) if y is None else y)
    if isinstance(exc, SingularJacobianError):
        raise _singular(t, q, exc) from exc
    raise SimulationDivergedError(t, f"the controller failed: {exc}") from exc


# -- what both drivers share: the arguments, the start, the run's info and its ending ---------------------
def _joints(controller, plant) -> int:
    """n of a controller and a plant with n joints, or ArgumentError naming the one that is not."""
    if not isinstance(controller, Controller):
        raise chk.bad("controller", controller, "a rac.Controller (for example rac.AdaptiveController)")
    n = controller.n
    if not isinstance(plant, Plant) or plant.n != n:
        has = plant.n if isinstance(plant, Plant) else f"none: a {type(plant).__name__}, not a rac.sim.Plant"
        raise chk.bad("plant", plant, f"a Plant with the controller's n = {n} joints (it has {has})")
    return n


def _start(controller: Controller, q0, qd0, duration: float, period: float, name: str, what: str = " (s)"):
    """Validated initial state (copies) and the output times (every ``period`` s, the argument ``name``)."""
    n = controller.n
    q0 = controller.robot.check_q(q0, "q0").copy()
    qd0 = np.zeros(n) if qd0 is None else controller.robot.check_q(qd0, "qd0").copy()
    duration = chk.positive(duration, "duration", what=" (s)")
    period = chk.positive(period, name, what=what)
    if period > duration:
        raise chk.bad(name, period, f"<= duration = {duration:g} s")
    check_memory(controller, duration, period)
    n_out = int(round(duration / period)) + 1
    times = np.arange(n_out) * period
    return q0, qd0, times


def _true_parameters(controller: Controller, plant: Plant, theta_true):
    """(the plant's θ in the controller's parameterisation or None, why it is None or None)."""
    if theta_true is None:
        if controller.regressor is None:
            return None, "the controller has no regressor (Controller.regressor is None)"
        theta_true = plant.true_parameters(controller.regressor)
        if theta_true is None:
            return None, "the plant does not know its parameters in the controller's regressor (true_parameters)"
    theta_true = np.asarray(theta_true, dtype=float)
    n_est = getattr(controller, "n_params", controller.p)  # θ̂'s size: an update law's filter states follow it
    if theta_true.shape not in ((controller.p,), (n_est,)):  # the plant's parameterisation is not the controller's
        return None, f"the plant's parameters have shape {theta_true.shape}, not the controller's ({n_est},)"
    return theta_true, None


def _bounds(qd_max, theta_max, on_sample) -> tuple[float, float]:
    """The divergence bounds, checked; and on_sample, if given, callable."""
    qd_max = chk.positive(qd_max, "qd_max", allow_inf=True)
    theta_max = chk.positive(theta_max, "theta_max", allow_inf=True)
    if on_sample is not None:
        chk.callable_arg(on_sample, "on_sample", "(t, sample)")
    return qd_max, theta_max


def _describe(controller) -> dict:
    """What ran, for a result's ``info`` (and the viewer's overlay): ``controller`` (its class),
    ``robot`` and ``task`` (the task's class) when the controller has them."""
    d = {"controller": type(controller).__name__}
    name = controller.robot.name  # Controller's declared attributes: robot (a rac.Robot), task (or None)
    if name:
        d["robot"] = str(name)
    if controller.task is not None:
        d["task"] = type(controller.task).__name__
    return d


class _RunInfo:
    """``info`` of a result: what ran (:func:`_describe`), the driver's settings, its counters, the wall
    time since the start, and whether (and why not) the run completed."""

    def __init__(self, settings: dict, counters: Callable[[], dict], controller=None):
        if controller is not None:
            settings = {**_describe(controller), **settings}
        self.settings, self.counters = settings, counters
        self.wall0 = time.perf_counter()

    def __call__(self, complete: bool, reason: str | None = None) -> dict:
        d = {**self.settings, **self.counters(), "wall_time_s": time.perf_counter() - self.wall0,
             "complete": complete}
        if reason is not None:
            d["reason"] = reason
        return d


def _run(rec: _Recorder, times: np.ndarray, info: _RunInfo, loop: Callable[[], None]) -> SimulationResult:
    """Run ``loop`` and return the recorded result; a divergence or an interruption carries the result up
    to there (``partial``, with ``info["complete"]`` False and the reason)."""
    try:
        loop()
    except (SimulationDivergedError, MeasurementFaultError) as err:
        err.partial = rec.result(info(False, str(err)))
        raise
    except KeyboardInterrupt as exc:  # keep what was computed; the caller decides what to write
        t_last = float(times[rec.count - 1]) if rec.count else 0.0
        exc.partial = rec.result(info(False, f"interrupted (KeyboardInterrupt) after t = {t_last:.6g} s"))
        raise
    rec.finish()  # V after the run is part of its wall time (info["wall_time_s"])
    return rec.result(info(True))


# -- the continuous closed loop ------------------------------------------------------------------------------
def _fused_rhs(controller: Controller, dynamics):
    """The controller's fused closed-loop right-hand side for these plant dynamics, or None."""
    return controller.closed_loop_rhs(dynamics)


def _python_rhs(controller: Controller, accel, check: _Checks, stats: dict, n: int):
    """ẏ = (q̇, q̈, θ̂̇) from ``controller.rates`` and ``accel`` (the plant's acceleration)."""
    # it runs ~5000 times per simulated second: bound once, no per-call look-ups
    rates, concat, n2 = controller.rates, np.concatenate, 2 * n

    def rhs(t, y):
        q, qd, th = y[:n], y[n:n2], y[n2:]
        try:
            tau, thd = rates(t, q, qd, th)  # the lean path
        except _FAILURES as exc:
            _failed(t, q, qd, th, exc, check, y)
        stats["nfev"] += 1
        return concat((qd, accel(t, q, qd, tau), thd))

    return rhs


def _with_fused(fused, python_rhs, size: int, stats: dict):
    """The fused right-hand side, with the Python one for each call it refuses (which computes it, or
    raises the real error)."""
    empty = np.empty

    def rhs(t, y):
        ydot = empty(size)
        if fused(t, y, ydot):
            return python_rhs(t, y)
        stats["nfev"] += 1
        return ydot

    return rhs


class _PlantWatch:
    """The fast paths read the plant's dynamics once: a plant whose dynamics changed during the run (its
    fingerprint, or no longer a plain description) is refused instead of being ignored."""

    def __init__(self, plant: Plant, dynamics):
        self.plant = plant
        self.frozen = None if dynamics is None else dynamics.fingerprint()

    def __call__(self, t: float) -> None:
        if self.frozen is None:
            return
        now = self.plant.rigid_body_dynamics()
        if now is None or now.fingerprint() != self.frozen:
            raise ArgumentError(f"the plant's parameters (friction, armature or inertias) changed during the run "
                                f"(seen at t = {t:.6g} s): simulate reads them once, at the start; model a "
                                "plant that changes with a disturbance or a Plant subclass")


class _Sampler:
    """Records sample i at state y (the controller's ``output`` there); returns ẏ there from it if
    ``with_ydot`` (RK4's first stage)."""

    def __init__(self, controller: Controller, rec: _Recorder, accel, check: _Checks, watch: _PlantWatch,
                 times: np.ndarray):
        self.output, self.rec, self.accel, self.check, self.watch = controller.output, rec, accel, check, watch
        self.ctrl, self.plant = controller, watch.plant
        self.times, self.last, self.n = times, len(times) - 1, controller.n

    def __call__(self, i: int, y: np.ndarray, with_ydot: bool = True):
        t, n = self.times[i], self.n
        if i % PLANT_CHECK_EVERY == 0 or i == self.last:
            self.watch(t)
        q, qd, th = y[:n], y[n:2 * n], y[2 * n:]
        out = _evaluate(self.output, t, q, qd, th, self.check, y)  # evaluate's values, fast
        if i == 0:  # the contract boundary, once per run
            check_first(self.ctrl, out, "output")
        self.rec.record(t, q, qd, th, out)
        if with_ydot:
            qdd = self.accel(t, q, qd, out.tau)
            if i == 0:
                check_first(self.ctrl, plant=self.plant, method="acceleration", value=qdd)
            return np.concatenate((qd, qdd, out.theta_hat_dot))
        return None


def _continuous_loop(method, rhs, y, times, check, sample, stats, substeps, rtol, atol, max_step, max_steps):
    """Integrate from y at times[0], recording every output time (the first sample's ẏ is RK4's first stage)."""
    check(0.0, y)
    k1 = sample(0, y)
    if method == "rk4":
        _rk4_loop(rhs, y, k1, times, substeps, check, sample, stats)
    else:
        _scipy_loop(method, rhs, y, times, rtol, atol, max_step, max_steps, check, sample, stats)


def _rk4_loop(rhs, y, k1, times, substeps: int, check, sample, stats) -> None:
    """Fixed-step RK4, ``substeps`` steps per output period, each first stage k1 the sample's ẏ."""
    for i in range(1, len(times)):
        y = rk4_steps(rhs, times[i - 1], y, times[i], substeps, k1=k1, check=check)
        stats["steps"] += substeps
        k1 = sample(i, y)


def _scipy_loop(method, rhs, y0, times, rtol, atol, max_step, max_steps, check, sample, stats):
    """Drive a scipy OdeSolver to times[-1]; record each output time from the dense output of its step."""
    first = min(times[1] - times[0], 1e-4) if len(times) > 1 else None
    solver = scipy_solver(method, rhs, times[0], y0, times[-1], rtol=rtol, atol=atol, max_step=max_step,
                          first_step=first)
    stalled = stall_monitor(method, times[-1], max_steps)
    i = 1
    while i < len(times):
        t_old = solver.t
        msg = solver.step()
        stats["steps"] += 1
        stalled(stats["steps"], solver)
        if solver.status == "failed":
            raise SimulationDivergedError(
                t_old, f"the {method} integrator failed: {msg} (stiff or discontinuous dynamics; for eq. (23)'s "
                "jump in sigma set sigma_width > 0, or try method='Radau')")
        check(solver.t, solver.y)
        if stats["steps"] > max_steps:
            raise SimulationDivergedError(
                solver.t, f"more than {max_steps} integration steps (current step {solver.step_size:.2e} s): the "
                "closed loop is too stiff or discontinuous here (for eq. (23)'s jump in sigma, set sigma_width > 0)")
        if i < len(times) and times[i] <= solver.t:
            dense = solver.dense_output()
            while i < len(times) and times[i] <= solver.t:
                yi = solver.y if times[i] == solver.t else dense(times[i])
                sample(i, yi, False)
                i += 1
        if solver.status == "finished" and i < len(times):  # round-off at the end
            sample(i, solver.y, False)
            i += 1


def simulate(
    controller: Controller,
    plant: Plant,
    q0,
    qd0=None,
    duration: float = 10.0,
    *,
    output_period: float = 1e-3,
    method: str = DEFAULT_METHOD,
    rtol: float = 1e-7,
    atol: float = 1e-9,
    max_step: float = np.inf,
    substeps: int = 1,
    qd_max: float = 1e3,
    theta_max: float = 1e6,
    theta_true=None,
    max_steps: int = 500_000,
    on_sample: Callable[[float, Sample], None] | None = None,
) -> SimulationResult:
    """Simulate the continuous closed loop from (q0, q̇0, θ̂(0) = controller.theta_hat0).

    Args:
        controller: any :class:`~rac.controllers.Controller` (its ``theta_hat`` is not touched).
        plant: the simulated arm, a :class:`~rac.sim.Plant` with the controller's n joints; it
            must implement :meth:`~rac.sim.Plant.acceleration`.
        q0, qd0: initial joint state (n,) (qd0 defaults to zeros).
        duration: s.
        output_period: sampling period of the result (s).
        method: one of :data:`rac.sim.integrate.METHODS` (default ``"LSODA"``; ``"dopri5"``
            means ``"RK45"``).
        rtol, atol: tolerances of the error-controlled methods.
        max_step: largest step of the error-controlled methods (s).
        substeps: ``rk4`` steps per output period.
        qd_max: bound on |q̇_i| (rad/s or m/s); exceeding it is divergence.
        theta_max: bound on |θ̂_i|; exceeding it is divergence.
        theta_true: the plant's θ in the controller's parameterisation, for V; by default
            ``plant.true_parameters(controller.regressor)``.
        max_steps: budget of integrator steps; exceeding it stops the run with
            SimulationDivergedError (a stiff or discontinuous closed loop).
        on_sample: called as ``on_sample(t, sample)`` after each recorded sample.

    The fast paths: where the plant describes its dynamics as plain data
    (:meth:`~rac.sim.Plant.rigid_body_dynamics`: a plain :class:`~rac.sim.PinocchioPlant`, no
    torque limiter, no disturbance), the right-hand side binds that acceleration once, and if
    the controller offers a fused right-hand side for it
    (:meth:`~rac.controllers.Controller.closed_loop_rhs`: a natively running
    AdaptiveController), ẏ is one call (the same values bit for bit); ``info["native_rhs"]``
    says whether it was used. Otherwise ``controller.rates`` and ``plant.acceleration``.
    The described parameters (friction, armature, inertias) are read once, at the start:
    changing them during the run (from ``on_sample``) raises ArgumentError; a plant that
    changes is a disturbance or a subclass.

    Raises:
        SimulationDivergedError: see the module docstring (with ``partial`` results).
        ArgumentError: the plant's parameters changed during the run (checked every
            :data:`PLANT_CHECK_EVERY` samples and at the end).
        LimitError: the plant has a torque-rate limit (it needs a sampled loop).
    """
    n = _joints(controller, plant)
    method = canonical_method(method)
    if plant.torque_rate_limit is not None:
        raise LimitError("the plant has a torque-rate limit (torque_rate_limit), which needs a sampled loop: "
                         "use simulate_sampled, or drop the limit for the continuous simulate")
    substeps = chk.integer(substeps, "substeps", 1)
    rtol, atol = chk.positive(rtol, "rtol"), chk.positive(atol, "atol")
    max_step = chk.positive(max_step, "max_step", allow_inf=True)
    qd_max, theta_max = _bounds(qd_max, theta_max, on_sample)
    max_steps = chk.integer(max_steps, "max_steps", 1)
    q0, qd0, times = _start(controller, q0, qd0, duration, output_period, "output_period")
    hint = (f" (fixed-step rk4 with h = {output_period / substeps:.3g} s is unstable here: raise substeps, or "
            f"use an error-controlled method such as {DEFAULT_METHOD})") if method == "rk4" else ""
    check = _Checks(n, qd_max, theta_max, hint)
    rec = _Recorder(controller, plant, times, theta_true, on_sample)
    stats = {"steps": 0, "nfev": 0}

    dynamics = plant.rigid_body_dynamics()  # the fast path, or None: the plant's own acceleration
    accel = plant.acceleration if dynamics is None else dynamics.acceleration_function()
    rhs = _python_rhs(controller, accel, check, stats, n)
    fused = None if dynamics is None else _fused_rhs(controller, dynamics)
    if fused is not None:  # controller and plant in one call; the Python path for what it refuses
        rhs = _with_fused(fused, rhs, 2 * n + controller.p, stats)
    sample = _Sampler(controller, rec, accel, check, _PlantWatch(plant, dynamics), times)

    info = _RunInfo({"method": method, "rtol": rtol if method != "rk4" else None,
                     "atol": atol if method != "rk4" else None, "substeps": substeps if method == "rk4" else None},
                    lambda: {"steps_accepted": stats["steps"], "rhs_evaluations": stats["nfev"],
                             "native_rhs": fused is not None}, controller)
    y = np.concatenate([q0, qd0, controller.theta_hat0])
    return _run(rec, times, info, lambda: _continuous_loop(method, rhs, y, times, check, sample, stats, substeps,
                                                           rtol, atol, max_step, max_steps))


# -- the sampled torque loop ---------------------------------------------------------------------------------
#: the default control period of simulate_sampled, s (1 kHz)
DEFAULT_DT = 1e-3


def _control_period(dt, period) -> float:
    """dt, or the deprecated ``period`` keyword (with a DeprecationWarning); the default 1 ms."""
    if period is not None:
        if dt is not None:
            raise ArgumentError("give the control period as dt only (period is its deprecated name)")
        warnings.warn("simulate_sampled(period=...) is deprecated: the control period is dt (s), as in "
                      "Controller.step and Plant.advance", DeprecationWarning, stacklevel=3)
        return period
    return DEFAULT_DT if dt is None else dt


#: control samples per divergence check of the sampled loop (without ``on_sample``): the states of a block
#: are checked together, vectorised, at its end (see :func:`simulate_sampled`)
CHECK_BLOCK = 64


class _StateBlock:
    """The states (q, q̇, θ̂) of the control samples of one block, written row by row as the loop runs and
    checked together at the block's end (one vectorised test; the exact per-state check, with its
    message, only where that test fails); the output samples among them then go into the recorder."""

    def __init__(self, n: int, p: int, size: int, every: int, check: _Checks, times: np.ndarray, rec):
        self.q, self.qd, self.th = np.empty((size, n)), np.empty((size, n)), np.empty((size, p))
        self.size, self.every, self.check, self.times, self.rec = size, every, check, times, rec
        self.qd_max, self.theta_max = check.qd_max, check.theta_max
        self.k0 = 0  # the control sample of row 0

    def flush(self, rows: int) -> None:
        """Check rows [0, rows) (SimulationDivergedError at the first bad state, the outputs recorded up to
        it kept), copy their output samples into the recorder, start the next block."""
        if rows <= 0:
            return
        q, qd, th = self.q[:rows], self.qd[:rows], self.th[:rows]
        ok = (np.isfinite(q).all() and (abs(qd) <= self.qd_max).all()
              and (not th.size or (abs(th) <= self.theta_max).all()))  # False for a NaN
        if not ok:
            for j in range(rows):
                try:
                    self.check(float(self.times[self.k0 + j]), np.concatenate([q[j], qd[j], th[j]]))
                except SimulationDivergedError:
                    self._copy(j)  # the good states before it
                    self.rec.count = min(self.rec.count, -(-(self.k0 + j) // self.every))
                    raise
        self._copy(rows)
        self.k0 += rows

    def _copy(self, rows: int) -> None:
        """The output samples among rows [0, rows) into the recorder's state arrays."""
        e, k0 = self.every, self.k0
        first = -(-k0 // e)  # the first output sample at or after k0
        j0 = first * e - k0
        if j0 >= rows:
            return
        sel = slice(j0, rows, e)
        i1 = first + len(range(j0, rows, e))
        rec = self.rec
        rec.q[first:i1], rec.qd[first:i1], rec.theta_hat[first:i1] = self.q[sel], self.qd[sel], self.th[sel]


def _sampled_loop(controller: Controller, plant: Plant, q, qd, times, dt: float, every: int, check: _Checks,
                  rec: _Recorder, stats: dict, measurement=None, step=None) -> None:
    """``controller.step`` (or ``step``: the measurement guard of :mod:`rac.sim.faults`) at each control sample
    but the last (a pure evaluation), the plant advanced by dt, both in one call where the controller offers it
    (:meth:`~rac.controllers.Controller.closed_loop_step`) and no guard stands between them; every ``every``-th
    sample recorded (see :func:`simulate_sampled` for what runs per sample)."""
    last = len(times) - 1
    per_sample = rec.on_sample is not None  # a callback sees each sample checked, before the next
    size = 1 if per_sample else every * max(1, CHECK_BLOCK // every)
    block = _StateBlock(controller.n, controller.p, size, every, check, times, rec)
    Bq, Bqd, Bth = block.q, block.qd, block.th
    guarded = measurement is not None or (step is not None and step != controller.step)
    step = controller.step if step is None else step
    advance, record = plant.advance, rec.record_output
    applied = rec.applied
    # the fused sample (step + advance in one call), unless a measurement guard stands between them
    fused = None if guarded else controller.closed_loop_step(plant)
    stats["fused_step"] = fused is not None
    stats["fused_block_samples"] = 0
    # several fused samples per call where the fused sample offers it (its `block`) and the recorder's rows
    # are what it writes (_block_records); from sample 1 on (sample 0: the contract checks, V by lyapunov())
    run_block = None if per_sample or fused is None else getattr(fused, "block", None)
    records = None
    tl = times.tolist()
    j = 0  # the row of sample k in the block
    k = 0
    try:
        while k <= last:
            if run_block is not None and 0 < k < last:
                if records is None:
                    records = _block_records(rec, run_block)
                    if records is None:
                        run_block = None
                        continue
                count = min(size - j, last - k)
                done, q, qd = run_block(times, k, count, every, dt, q, qd, (Bq, Bqd, Bth, j), records)
                if done is None:  # it does not apply (any more): one sample at a time
                    run_block = None
                elif done:
                    stats["fused_block_samples"] += done
                    i0, i1 = -(-k // every), (k + done - 1) // every + 1  # the output samples among them
                    for name, value in run_block.constants.items():
                        rec.signals[name][i0:i1] = value
                    rec.count = max(rec.count, i1)
                    k += done
                    j += done
                    if j == size:
                        block.flush(j)
                        j = 0
                    if done == count:
                        continue
                    # done < count: sample k has a code (its step raises or warns): the fused sample below
            t = tl[k]
            th = controller.theta_hat
            Bq[j], Bqd[j], Bth[j] = q, qd, th  # the state of sample k (a copy: θ̂ may change in place)
            out_k = k % every == 0
            if k == last:
                block.flush(j + 1)
                if out_k:
                    rec.record_output(k // every, t, Bq[j], Bqd[j], Bth[j],
                                      _evaluate(controller.evaluate, t, Bq[j], Bqd[j], Bth[j]))
                    if per_sample:
                        rec.announce(k // every, t)
                break
            # -- the measurement guard: the one per-sample place between the plant and the controller.
            # `measurement(k, t, q, qd)` returns the (q, qd) the controller is given (default: the plant's
            # state itself); a guard for NaN, stale or late samples goes here.
            qm, qdm = (q, qd) if measurement is None else measurement(k, t, q, qd)
            try:
                if fused is None:
                    tau = step(t, qm, qdm, dt)
                else:
                    tau, q_next, qd_next = fused(t, q, qd, dt)
            except (SingularJacobianError, NonFiniteError, ArgumentError, MeasurementFaultError) as exc:
                block.flush(j + 1)  # a blown-up state trips the controller first: name the real fault
                if isinstance(exc, SingularJacobianError):
                    raise _singular(t, q, exc) from exc
                if isinstance(exc, NonFiniteError):
                    raise SimulationDivergedError(t, f"the controller failed: {exc}") from exc
                raise
            if k == 0:  # the contract boundary, once per run (rac.sim.contract)
                check_first(controller, controller.last_output, "step")
            if out_k:
                record(k // every, t, Bq[j], Bqd[j], Bth[j], controller.last_output)
            state = advance(t, q, qd, tau, dt) if fused is None else (q_next, qd_next)
            if k == 0:
                check_first(controller, plant=plant, method="advance", value=state)
            q, qd = state
            if out_k:
                applied(k // every, plant.last_applied_torque)
            j += 1
            if j == size:
                block.flush(j)
                j = 0
                if per_sample and out_k:
                    rec.announce(k // every, t)
            k += 1
    except KeyboardInterrupt:
        rec.count = min(rec.count, -(-block.k0 // every))  # the checked samples
        raise


def _block_records(rec: _Recorder, run_block) -> dict | None:
    """The recorder's arrays by name for a fused block (``run_block.records``: what it writes at an output
    sample; ``run_block.constants``: the signals it holds constant), or None if the recorder keeps other
    rows (a desired rotation, other signals), needs V at each sample (no ``lyapunov_series``), or arrays the
    block cannot write in place."""
    if rec.tau is None or rec.R_d is not None or rec.tau_applied is None:
        return None
    if rec.per_sample_V and not np.isnan(rec.signals["V"][0]):
        return None  # V by lyapunov() at each recorded sample
    arrays = {"tau": rec.tau, "tau_applied": rec.tau_applied, **{name: a for name, a in rec._task},
              **{k: a for k, a in rec._rows}}
    if set(arrays) != set(run_block.records) | set(run_block.constants):
        return None
    if not all(a.flags.c_contiguous and a.dtype == np.float64 for a in arrays.values()):
        return None
    return {k: arrays[k] for k in run_block.records}


def _decimation(dt: float, output_period) -> int:
    """Control samples per recorded sample: ``output_period`` / dt, an integer >= 1 (None: 1)."""
    if output_period is None:
        return 1
    output_period = chk.positive(output_period, "output_period", what=" (s)")
    ratio = output_period / dt
    every = int(round(ratio))
    if every < 1 or abs(ratio - every) > 1e-9 * ratio:
        raise chk.bad("output_period", output_period, f"a whole multiple of the control period dt = {dt:g} s")
    return every


def simulate_sampled(
    controller: Controller,
    plant: Plant,
    q0,
    qd0=None,
    duration: float = 1.0,
    *,
    dt: float | None = None,
    output_period: float | None = None,
    qd_max: float = 1e3,
    theta_max: float = 1e6,
    theta_true=None,
    on_sample: Callable[[float, Sample], None] | None = None,
    period: float | None = None,
    sensor: Callable | None = None,
    faults: FaultPolicy | None = None,
) -> SimulationResult:
    """Simulate a sampled torque loop: ``controller.step`` every control period ``dt`` s, τ held
    (zero-order hold) while the plant advances itself (:meth:`rac.sim.Plant.advance`).

    This is how the controller runs on a real arm; compare with :func:`simulate`
    (the continuous closed loop) to see what sampling costs. ``plant.reset()`` and
    ``controller.reset()`` are called first (θ̂ back to θ̂(0)); ``controller.theta_hat``
    holds the final estimate afterwards. The result has one sample per output period (by
    default one per control period): what ``step`` returned there (its ``last_output``);
    ``theta_hat[k]`` is the estimate used for ``tau[k]``; the signal ``tau_applied`` is the
    plant's ``last_applied_torque`` over the period that starts there, where the plant reports
    it. The last sample is a pure evaluation (no step).

    Args:
        controller, plant, q0, qd0, duration, qd_max, theta_max, theta_true, on_sample: as
            for :func:`simulate`.
        dt: the control period, s (default 1e-3: 1 kHz).
        output_period: the period of the recorded samples, s, a whole multiple of dt (default:
            dt, every control sample); the run then ends at the last whole output period.
            Limits, excursions and V are those of the recorded samples.
        period: deprecated name of ``dt`` (a DeprecationWarning; removed in the next release).
        sensor: the measurement model, ``sensor(t, q, qd) -> (t_meas, q_meas, qd_meas)`` (noise, drops,
            delays); default: the plant's state, exactly.
        faults: what to do with a faulty measurement (NaN, jump, stale, late):
            :class:`rac.sim.faults.FaultPolicy` (default with a sensor: raise on every fault). With a
            sensor or a policy, ``info["faults"]`` counts the faults and the samples held.

    ``info["dt"]`` (and, for metrics that read it, ``info["period"]``) is the control period,
    ``info["output_period"]`` the recorded one; ``info["fused_step"]`` says whether each sample was the
    controller's step and the plant's advance in one call
    (:meth:`~rac.controllers.Controller.closed_loop_step`: a natively running AdaptiveController on a
    :class:`~rac.sim.PinocchioPlant` without torque limits nor a measurement guard), which records what
    the two calls do. Where the fused sample also offers a block (the native one: ``Core.run_sampled``) and
    no ``on_sample`` is given, the samples between the first and the last run as whole blocks of the
    divergence check (:data:`CHECK_BLOCK` samples per call), written straight into the block buffer and
    the record's rows, with the same numbers bit for bit (``info["fused_block_samples"]`` counts them); a
    sample whose step raises or warns runs by the fused sample alone, so the error or warning is step's.

    What runs per control sample, and nothing else: ``controller.step``, ``plant.advance``
    (the plant's own integration: its hook, whatever it does inside), the read of
    ``plant.last_applied_torque``, and three row writes of the state (q, q̇, θ̂) into a
    block buffer; at a recorded sample also the read of ``controller.last_output`` and its
    values written into the preallocated result arrays, and V (the plant's ``mass_matrix``
    and the controller's ``lyapunov``, where both exist). The divergence guard (non-finite
    state, |q̇| > ``qd_max``, |θ̂| > ``theta_max``) runs once per block of
    :data:`CHECK_BLOCK` samples on the whole block (vectorised, ~0.1 µs per sample), and
    at once when the controller refuses a state (its own per-sample input checks: a
    non-finite state, a singular Jacobian); a run that diverged therefore stops at most
    one block later, with the same error (time, reason) and the same partial result (up
    to the last good sample) as a check at every sample. With ``on_sample`` every sample
    is checked before it is handed over. Limits and excursions are computed after the
    run, vectorised (:func:`rac.sim.limits.limit_report`).

    **The measurement guard.** Between the plant's state and the controller there is one
    per-sample place, marked in ``_sampled_loop``: with ``sensor`` or ``faults``, the step is
    :mod:`rac.sim.faults`'s guarded step (the sensor's (t, q, q̇), then the NaN, jump, stale and
    late tests and the policy's reaction); without them, ``controller.step`` itself, at no cost.

    Raises:
        SimulationDivergedError: non-finite state, |q̇| or |θ̂| above the bounds, or a
            singular Jacobian, with the time and the partial result.
        ArgumentError: ``output_period`` not a whole multiple of dt.
        LimitError: the plant declares a torque-rate limit that its ``advance`` cannot
            apply (:mod:`rac.sim.plant`), or advances by integrating a rate-limited
            plant's acceleration: the limit would be lost.
        MeasurementFaultError: a fault whose reaction is ``"raise"`` (its subclass names it), with
            the result up to there as ``partial``.
    """
    dt = _control_period(dt, period)
    n = _joints(controller, plant)
    qd_max, theta_max = _bounds(qd_max, theta_max, on_sample)
    dt = chk.positive(dt, "the control period", what=" (s, argument dt)")
    every = _decimation(dt, output_period)
    name = "the control period" if every == 1 else "output_period"
    q, qd, out_times = _start(controller, q0, qd0, duration, dt * every, name, " (s, argument dt)")
    times = np.arange((len(out_times) - 1) * every + 1) * dt  # the control samples
    check = _Checks(n, qd_max, theta_max)
    rec = _Recorder(controller, plant, times[::every], theta_true, on_sample, sampled=True)
    controller.reset()
    plant.reset()  # a plant's torque-rate limiter starts afresh
    stats = {"fused_step": False}
    step, faults_report = sampled_step(controller, faults, sensor)
    info = _RunInfo({"method": f"sampled {dt:g} s", "period": dt, "dt": dt, "output_period": dt * every,
                     "plant_substeps": plant.substeps},
                    lambda: {"steps_accepted": len(times) - 1, **stats, **_faults_info(faults_report())},
                    controller)
    with warnings.catch_warnings():  # effort excursions are reported in the result, not warned per step
        warnings.simplefilter("ignore", EffortLimitWarning)
        return _run(rec, rec.times, info,
                    lambda: _sampled_loop(controller, plant, q, qd, times, dt, every, check, rec, stats, step=step))


def _faults_info(report: dict | None) -> dict:
    return {} if report is None else {"faults": report}
