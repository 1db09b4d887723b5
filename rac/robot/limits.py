"""Torque limits of a real arm: effort saturation and a torque-rate limit.

A :class:`TorqueLimiter` maps a commanded torque τ_c (n,) to the torque an arm
applies, one sample at a time:

1. rate limit (if ``rate`` is set): τ_r,i = τ_prev,i + clip(τ_c,i - τ_prev,i, -r_i dt, r_i dt),
   where τ_prev is the previous *output* (after :meth:`reset`, the ``initial`` torque
   if one was given, else the first call passes τ_c unchanged); libfranka's limit is
   1000 N m/s on every joint;
2. effort saturation (if ``effort`` is set): τ_i = clip(τ_r,i, -e_i, e_i).

It records which joints were changed by each step. Plants use one to model the
actuators (:class:`~rac.sim.PinocchioPlant`, :class:`~rac.sim.MuJoCoPlant`); the
controller wrapper :class:`rac.controllers.saturation.Saturated` uses one to limit
its own command and freeze the adaptation while it does (it lives here, below both
layers, for that reason).
"""

from __future__ import annotations

import numpy as np

from ..errors import LimitError


def _limit_vector(value, n: int, name: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise LimitError(f"{name} must be a scalar or have shape ({n},), got shape {a.shape}")
    if np.isnan(a).any() or (a <= 0).any():
        raise LimitError(f"{name} must be > 0 (use inf for no limit), got {a}")
    return a


class TorqueLimiter:
    """Effort saturation and a torque-rate limit on n joints.

    Args:
        n: number of joints.
        effort: |τ_i| ≤ effort_i, N m (or N); scalar or (n,); None for none (inf entries allowed).
        rate: |τ̇_i| ≤ rate_i, N m/s; scalar or (n,); None for none.
        initial: the torque (n,) the rate limit starts from after :meth:`reset` (for
            instance what the arm applies when the loop starts); None: the first command.

    Attributes:
        last_clipped: (n,) bool, joints changed by the last :meth:`apply`.
        last_rate_limited: (n,) bool, joints whose rate was limited by the last :meth:`apply`.
    """

    def __init__(self, n: int, effort=None, rate=None, initial=None):
        self.n = int(n)
        self.effort = None if effort is None else _limit_vector(effort, self.n, "effort limit")
        self.rate = None if rate is None else _limit_vector(rate, self.n, "torque-rate limit")
        self.initial = None
        if initial is not None:
            a = np.asarray(initial, dtype=float)
            if a.shape != (self.n,) or not np.isfinite(a).all():
                raise LimitError(f"initial torque must be finite with shape ({self.n},), got {a}")
            self.initial = a
        self.reset()

    @property
    def active(self) -> bool:
        """True when some limit is finite."""
        return any(a is not None and np.isfinite(a).any() for a in (self.effort, self.rate))

    def reset(self) -> None:
        """Forget the previous output (the next call starts the rate limit afresh)."""
        self._prev: np.ndarray | None = None if self.initial is None else self.initial.copy()
        self.last_clipped = np.zeros(self.n, dtype=bool)
        self.last_rate_limited = np.zeros(self.n, dtype=bool)

    def saturate(self, tau: np.ndarray) -> np.ndarray:
        """Effort saturation only (stateless), (n,)."""
        if self.effort is None:
            return tau
        return np.clip(tau, -self.effort, self.effort)

    def apply(self, tau: np.ndarray, dt: float) -> np.ndarray:
        """The applied torque (n,) for the command ``tau`` (n,) held over ``dt`` s; updates the state."""
        tau = np.asarray(tau, dtype=float)
        out = tau
        self.last_rate_limited = np.zeros(self.n, dtype=bool)
        if self.rate is not None and self._prev is not None:
            step = self.rate * dt
            out = self._prev + np.clip(tau - self._prev, -step, step)
            self.last_rate_limited = out != tau
        out = self.saturate(out)
        self.last_clipped = out != tau
        self._prev = out.copy()
        return out

    def to_dict(self) -> dict:
        """JSON-ready description (None for absent or infinite limits)."""
        conv = lambda a: None if a is None else [None if not np.isfinite(v) else float(v) for v in a]  # noqa: E731
        return {"effort": conv(self.effort), "rate": conv(self.rate)}


def effort_limiter(n: int, torque_limits, effort_limits: np.ndarray, torque_rate_limit=None) -> TorqueLimiter | None:
    """The limiter a plant builds from its options.

    Args:
        torque_limits: False (no saturation), True (the model's effort limits
            ``effort_limits``), or explicit limits (scalar or (n,)).
        torque_rate_limit: None or a rate limit (scalar or (n,)), N m/s.
    """
    if torque_limits is True:
        effort = effort_limits
    elif torque_limits is False or torque_limits is None:
        effort = None
    else:
        effort = torque_limits
    if effort is None and torque_rate_limit is None:
        return None
    return TorqueLimiter(n, effort=effort, rate=torque_rate_limit)
