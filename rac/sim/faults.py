"""Measurement faults of a sampled loop: what happens to a bad sample before it reaches the law.

A real arm's measurements fail in four ways that the controller alone cannot see:

==========  ===========================================================================  =========
fault       detected when                                                                 reactions
==========  ===========================================================================  =========
nonfinite   q or q̇ has a NaN or an inf                                                   raise, hold
jump        \\|q − (q_prev + T_prev q̇_prev)\\|_∞ > ``max_jump`` (off unless ``max_jump``)      raise, hold
stale       q and q̇ are bit-for-bit the previous sample's while q̇ ≠ 0 (a repeated packet)  raise, hold
late        the sample's time stamp is more than (1 + ``late_tolerance``) dt after the    raise, use
            previous one (a missed deadline: dt larger than configured)
==========  ===========================================================================  =========

* **raise** stops the loop with the fault's :class:`~rac.errors.MeasurementFaultError` subclass
  (:class:`~rac.errors.NonFiniteMeasurementError`, :class:`~rac.errors.MeasurementJumpError`,
  :class:`~rac.errors.StaleMeasurementError`, :class:`~rac.errors.LateMeasurementError`), which
  names the fault, the time and the joint; :func:`rac.simulate_sampled` turns it into a
  :class:`~rac.errors.SimulationDivergedError` carrying the partial result.
* **hold** skips the sample: the law is not evaluated, θ̂ is not advanced, and the previous τ is
  sent again (the zero-order hold goes on for one more period). At most ``max_hold`` samples in a
  row are held; the next fault raises (a sensor that stays bad is not a glitch). A fault on the
  first sample raises (there is no τ to hold).
* **use** (late samples only) steps the law with the measured interval instead of dt, so θ̂
  integrates over the time that really passed.

Every fault is counted, with the time of the first, in :meth:`MeasurementGuard.report`
(:func:`rac.simulate_sampled` puts it in ``result.info["faults"]``). The policy's defaults raise on
everything detectable; jumps are checked only when ``max_jump`` is set.

In your own loop, wrap the controller's step::

    guard = rac.MeasurementGuard(ctrl, rac.FaultPolicy(stale="hold", max_jump=0.05, jump="hold"))
    tau = guard.step(t, q, qd, dt)      # instead of ctrl.step(t, q, qd, dt)
    guard.report()                     # {"nonfinite": 0, "jump": 0, "stale": 2, "late": 0, ...}
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .. import _checks as chk
from ..controllers.base import Controller
from ..errors import (
    ArgumentError,
    LateMeasurementError,
    MeasurementJumpError,
    NonFiniteMeasurementError,
    StaleMeasurementError,
)

FAULTS = ("nonfinite", "jump", "stale", "late")
_ALLOWED = {"nonfinite": ("raise", "hold"), "jump": ("raise", "hold"), "stale": ("raise", "hold"),
            "late": ("raise", "use")}


@dataclass(frozen=True)
class FaultPolicy:
    """The reaction to each measurement fault (see the module docstring for the table).

    Args:
        nonfinite, jump, stale: ``"raise"`` (default) or ``"hold"``.
        late: ``"raise"`` (default) or ``"use"`` (step with the measured interval).
        max_jump: largest allowed |q − (q_prev + T q̇_prev)| per joint between samples, rad (m for a
            prismatic joint); None (default) does not check jumps.
        late_tolerance: a sample is late when its interval exceeds (1 + late_tolerance) dt
            (default 0.5), ≥ 0.
        max_hold: most samples held in a row before a fault raises anyway (default 10), ≥ 1.
    """

    nonfinite: str = "raise"
    jump: str = "raise"
    stale: str = "raise"
    late: str = "raise"
    max_jump: float | None = None
    late_tolerance: float = 0.5
    max_hold: int = 10

    def __post_init__(self):
        for name in FAULTS:
            value = getattr(self, name)
            if value not in _ALLOWED[name]:
                raise ArgumentError(f"FaultPolicy {name} = {value!r}; choose one of {', '.join(_ALLOWED[name])}")
        if self.max_jump is not None:
            object.__setattr__(self, "max_jump", chk.positive(self.max_jump, "FaultPolicy max_jump"))
        object.__setattr__(self, "late_tolerance", chk.nonnegative(self.late_tolerance, "FaultPolicy late_tolerance"))
        object.__setattr__(self, "max_hold", chk.integer(self.max_hold, "FaultPolicy max_hold", 1))


class MeasurementGuard:
    """A controller's ``step`` behind the fault checks of a :class:`FaultPolicy`.

    Args:
        controller: a :class:`rac.Controller`.
        policy: the reactions (default :class:`FaultPolicy`: raise on every fault).

    :meth:`step` has ``Controller.step``'s signature and contract; it costs a few vector
    tests per sample (q, q̇ kept from the previous sample).
    """

    def __init__(self, controller, policy: FaultPolicy | None = None):
        if policy is None:
            policy = FaultPolicy()
        if not isinstance(policy, FaultPolicy):
            raise ArgumentError(f"policy must be a rac.FaultPolicy, got {type(policy).__name__}")
        if not isinstance(controller, Controller):
            raise ArgumentError(f"controller must be a rac.Controller, got {type(controller).__name__}")
        self.controller, self.policy = controller, policy
        self.reset()

    def reset(self) -> None:
        """Forget the previous sample and the counts (a new run)."""
        self.counts = dict.fromkeys(FAULTS, 0)
        self.first_t: dict[str, float | None] = dict.fromkeys(FAULTS, None)
        self.held = 0  # samples held (total)
        self._run = 0  # samples held in a row
        self._prev = None  # (t, q, qd) of the previous accepted sample (the jump's prediction)
        self._rx = None  # (t, q, qd) of the previous new sample received (stale and late)
        self._gap = 1  # samples since that one (a repeated packet in between makes it 2)
        self._tau = None  # the last τ sent

    def report(self) -> dict:
        """Counts per fault, the time of each first one (None: none), samples held, and the policy."""
        return {**self.counts, "first_t": dict(self.first_t), "held": self.held, "policy": asdict(self.policy)}

    def _fault(self, kind: str, t: float, message: str, error) -> bool:
        """Count a fault; True to hold the sample, False to go on; raise ``error`` per the policy."""
        self.counts[kind] += 1
        if self.first_t[kind] is None:
            self.first_t[kind] = float(t)
        action = getattr(self.policy, kind)
        if action == "raise":
            raise error(f"{message} (FaultPolicy {kind}='raise')")
        if action == "use":
            return False
        if self._tau is None:
            raise error(f"{message}, on the first sample: there is no torque to hold")
        if self._run >= self.policy.max_hold:
            raise error(f"{message}, after {self._run} samples held in a row (FaultPolicy max_hold = "
                        f"{self.policy.max_hold}): the measurement stays bad")
        return True

    def step(self, t: float, q, qd, dt: float) -> np.ndarray:
        """τ (n,) for the measured (t, q, q̇): the controller's ``step``, or the previous τ for a held sample.

        Raises:
            NonFiniteMeasurementError, MeasurementJumpError, StaleMeasurementError,
            LateMeasurementError: a fault whose reaction is ``"raise"`` (or a hold that cannot hold).
        """
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        q, qd = q.copy(), qd.copy()  # kept for the next sample's tests (the caller may reuse its arrays)
        hold, step_dt = self._screen(t, q, qd, dt)
        if hold:
            self._run += 1
            self.held += 1
            return self._tau
        tau = self.controller.step(t, q, qd, step_dt)
        self._run = 0
        self._prev, self._tau = self._rx, tau
        return tau

    def _screen(self, t, q, qd, dt) -> tuple[bool, float]:
        """(hold this sample?, the dt to step with)."""
        if not math.isfinite(sum(q.tolist()) + sum(qd.tolist())):
            bad = np.flatnonzero(~np.isfinite(np.concatenate([q, qd])))
            k = int(bad[0]) if bad.size else 0
            name, j = ("q", k) if k < q.size else ("qd", k - q.size)
            self._rx, self._gap = (float(t), q, qd), 1  # received (on time or not), though unusable
            return self._fault("nonfinite", t, f"non-finite measurement at t = {t:g}: {name}[{j}] = "
                               f"{np.concatenate([q, qd])[k]}", NonFiniteMeasurementError), dt
        rx, self._rx = self._rx, (float(t), q, qd)
        gap, self._gap = self._gap, 1
        if rx is None:
            return False, dt
        t1, q1, qd1 = rx
        interval = float(t) - t1
        if (np.array_equal(q, q1) and np.array_equal(qd, qd1) and qd.any()) or not interval > 0:
            self._rx = rx  # a repeated packet is not a new sample: the next one is measured from the last new one
            self._gap += 1
            return self._fault("stale", t, f"stale measurement at t = {t:g}: it repeats the sample of t = {t1:g} "
                               "(q and qd identical while qd != 0, or a time stamp that does not advance)",
                               StaleMeasurementError), dt
        if self.policy.max_jump is not None and self._prev is not None:
            t0, q0, qd0 = self._prev
            dev = np.abs(q - (q0 + (float(t) - t0) * qd0))
            j = int(np.argmax(dev))
            if dev[j] > self.policy.max_jump:
                message = (f"q[{j}] jumped by {dev[j]:.4g} at t = {t:g} beyond its prediction q_prev + T qd_prev "
                           f"(max_jump = {self.policy.max_jump:g})")
                return self._fault("jump", t, message, MeasurementJumpError), dt
        if interval > (gap + self.policy.late_tolerance) * dt:
            self._fault("late", t, f"late measurement at t = {t:g}: {interval:.4g} s after the previous sample, "
                        f"dt = {dt:g} s (late_tolerance = {self.policy.late_tolerance:g})", LateMeasurementError)
            return False, interval  # "use": step over the time that really passed
        return False, dt


def sampled_step(controller, faults: FaultPolicy | None, sensor):
    """``(step, report)`` for :func:`rac.simulate_sampled`: ``step(t, q, qd, dt) -> τ`` and ``report() -> dict | None``.

    Without a policy and a sensor this is the controller's own ``step`` (the plant's state is the
    measurement: nothing to screen) and no report. Otherwise each sample goes through
    ``sensor(t, q, qd) -> (t_meas, q_meas, qd_meas)`` (the measurement model: noise, drops, delays;
    default: exact) and then a :class:`MeasurementGuard` with ``faults`` (default
    :class:`FaultPolicy`).
    """
    if faults is None and sensor is None:
        return controller.step, lambda: None
    guard = MeasurementGuard(controller, faults)
    if sensor is None:
        return guard.step, guard.report
    chk.callable_arg(sensor, "sensor", "(t, q, qd) -> (t, q, qd)")

    def step(t, q, qd, dt):
        try:
            tm, qm, qdm = sensor(t, q.copy(), qd.copy())
        except (TypeError, ValueError) as exc:
            raise ArgumentError(f"sensor(t, q, qd) must return (t, q, qd): {exc}") from None
        return guard.step(tm, qm, qdm, dt)

    return step, guard.report
