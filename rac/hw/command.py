"""What happens to a controller's torque on its way to a torque-controlled arm, one cycle at a time.

A robot that compensates gravity itself (Franka's FCI, as the real arm does) adds its own
g(q) to whatever it is sent, so the command is τ_c = τ − ĝ(q), ĝ the gravity the robot
removes. Then, in this order (:class:`CommandShaper`):

1. **start ramp**: τ_c ← s(t) τ_c with s(t) = ½ (1 − cos(π t / T_ramp)) for t < T_ramp, 1 after
   (a smooth engagement from zero torque, so the first command is no step);
2. **low-pass** (optional): libfranka's first-order filter (``franka/lowpass_filter.h``),
   y_k = a u_k + (1 − a) y_{k−1}, a = T / (T + 1 / (2π f_c));
3. **torque-rate limit**: |τ_c,k − τ_c,k−1| ≤ rate · T per joint (libfranka's ``limitRate`` of
   ``franka/rate_limiting.h`` with its ``kMaxTorqueRate`` = 1000 N m/s), from zero torque at the
   start. libfranka applies (2) and (3) only in its callback ``control()`` path;
   ``ActiveTorqueControl.writeOnce`` passes torques through, so with readOnce/writeOnce they are
   the client's job, and this is where rac does them. :class:`~rac.robot.limits.TorqueLimiter`
   is the rate limit (the same one the simulated plants use).

Nothing here clamps a torque to the effort limits: an excess is the watchdog's to report
(:mod:`rac.hw.franka`), never a silent clip. ``tests/test_franka_command.py`` checks each step
against its formula.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import LimitError
from ..robot.limits import TorqueLimiter

#: libfranka's torque-rate clamp (N m/s, every joint; rate_limiting.h) and its 1 kHz cycle (s)
FRANKA_TORQUE_RATE = 1000.0 - 1e-3  # kMaxTorqueRate - kLimitEps: the clamp stays inside the robot's check
FRANKA_PERIOD = 1e-3


class CommandShaper:
    """Start ramp, optional low-pass and torque-rate limit on a (n,) torque command (see the module docstring).

    Args:
        n: number of joints.
        ramp_time: T_ramp, s (> 0; the command is zero at t = 0 and whole from T_ramp on).
        rate: torque-rate limit, N m/s (scalar or (n,); None: none).
        cutoff: low-pass cut-off f_c, Hz (None: no filter; libfranka's default is 100 Hz).
        period: the cycle T, s (the rate limit and the filter are per cycle, as libfranka's).

    Attributes:
        last_rate_limited: (n,) bool, joints the rate limit changed in the last :meth:`shape`.
    """

    def __init__(self, n: int, ramp_time: float = 0.5, rate=FRANKA_TORQUE_RATE, cutoff: float | None = None,
                 period: float = FRANKA_PERIOD):
        if not (math.isfinite(ramp_time) and ramp_time > 0):
            raise LimitError(f"ramp_time must be > 0 s, got {ramp_time}")
        if cutoff is not None and not (math.isfinite(cutoff) and cutoff > 0):
            raise LimitError(f"low-pass cutoff must be > 0 Hz (or None), got {cutoff}")
        if not (math.isfinite(period) and period > 0):
            raise LimitError(f"period must be > 0 s, got {period}")
        self.n, self.ramp_time, self.cutoff, self.period = int(n), float(ramp_time), cutoff, float(period)
        self.limiter = TorqueLimiter(self.n, rate=rate, initial=np.zeros(self.n)) if rate is not None else None
        self.gain = None if cutoff is None else period / (period + 1.0 / (2.0 * math.pi * cutoff))
        self.reset()

    def reset(self) -> None:
        """Start again from zero torque."""
        self._y = np.zeros(self.n)
        self.last_rate_limited = np.zeros(self.n, dtype=bool)
        if self.limiter is not None:
            self.limiter.reset()

    def ramp(self, t: float) -> float:
        """s(t) of the start ramp, in [0, 1]."""
        if t >= self.ramp_time:
            return 1.0
        return 0.5 * (1.0 - math.cos(math.pi * max(t, 0.0) / self.ramp_time))

    def shape(self, t: float, tau_c: np.ndarray) -> np.ndarray:
        """The torque to send (n,) for the command ``tau_c`` (n,) (gravity already removed) at time ``t`` s."""
        u = self.ramp(t) * np.asarray(tau_c, dtype=float)
        if self.gain is not None:
            u = self.gain * u + (1.0 - self.gain) * self._y  # libfranka's lowpassFilter
            self._y = u
        if self.limiter is not None:
            u = self.limiter.apply(u, self.period)
            self.last_rate_limited = self.limiter.last_rate_limited
        return u

    def to_dict(self) -> dict:
        """JSON-ready settings."""
        rate = None if self.limiter is None else self.limiter.to_dict()["rate"]
        return {"ramp_time_s": self.ramp_time, "torque_rate_limit": rate, "lowpass_cutoff_hz": self.cutoff,
                "period_s": self.period}
