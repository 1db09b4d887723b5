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
its own command and freeze the adaptation while it does.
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


def _first_times(t: np.ndarray, mask: np.ndarray) -> list:
    """First time (s) each column of ``mask`` (N, n) is True, None where never."""
    any_ = mask.any(axis=0)
    idx = mask.argmax(axis=0)
    return [float(t[i]) if a else None for i, a in zip(idx, any_)]


def _json_limits(a: np.ndarray) -> list:
    return [float(v) if np.isfinite(v) else None for v in a]


def _excursions(t: np.ndarray, excess: np.ndarray) -> dict:
    """Per-joint figures of a limit excursion; ``excess`` (N, n) > 0 where outside."""
    N, n = excess.shape
    out = excess > 1e-12
    anyrow = out.any(axis=1)
    return {
        "fraction": (out.sum(axis=0) / N).tolist() if N else [0.0] * n,
        "first_t": _first_times(t, out) if N else [None] * n,
        "max_excess": np.where(out, excess, 0.0).max(axis=0).tolist() if N else [0.0] * n,
        "entries": (out[:1].sum(axis=0) + (out[1:] & ~out[:-1]).sum(axis=0)).astype(int).tolist() if N else [0] * n,
        "fraction_any": float(anyrow.mean()) if N else 0.0,
        "first_t_any": float(t[anyrow.argmax()]) if anyrow.any() else None,
    }


def limit_report(t: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, plant,
                 tau_applied: np.ndarray | None = None, tau_requested: np.ndarray | None = None) -> dict:
    """Joint-position, velocity and effort limit figures of a recorded run, per joint (model order).

    Args:
        t: sample times (N,), s.   q, qd: (N, n).   tau: (N, n) the torque the controller sent.
        plant: the plant (its ``lower_limits``, ``upper_limits``, ``velocity_limits``,
            ``effort_limits`` and, if any, ``limiter``).
        tau_applied: (N, n) the torque the plant applied (NaN rows where unknown), or None.
        tau_requested: (N, n) the torque before a controller-side limit
            (:class:`rac.controllers.saturation.Limited`'s ``tau_unlimited``), or None.

    Returns:
        ``{"position": ..., "velocity": ..., "effort": ..., ["applied": ...]}``; each
        block has per-joint lists ``fraction`` (of samples outside), ``first_t`` (s, or
        None), ``max_excess`` (rad, rad/s or N m beyond the limit), ``entries`` (times the
        joint left the range), and ``fraction_any``/``first_t_any`` over all joints, plus
        the limits themselves (None for none). ``effort.enforced`` says whether the plant
        saturates τ; ``applied`` (sampled loops with plant-side limits) gives, per joint,
        the fraction of periods in which the plant changed the sent torque;
        ``effort.requested`` the same figures as ``effort`` for ``tau_requested``.
    """
    lo, hi = np.asarray(plant.lower_limits, float), np.asarray(plant.upper_limits, float)
    vmax = np.asarray(plant.velocity_limits, float)
    emax = np.asarray(plant.effort_limits, float)
    with np.errstate(invalid="ignore"):
        pos = np.maximum(lo - q, q - hi)
        vel = np.abs(qd) - vmax
        eff = np.abs(tau) - emax
    limiter = getattr(plant, "limiter", None)
    report = {
        "position": {"lower": _json_limits(lo), "upper": _json_limits(hi),
                     **_excursions(t, np.nan_to_num(pos, nan=0.0))},
        "velocity": {"limit": _json_limits(vmax), **_excursions(t, np.nan_to_num(vel, nan=0.0))},
        "effort": {"limit": _json_limits(emax), "enforced": bool(limiter is not None and limiter.effort is not None),
                   **_excursions(t, np.nan_to_num(eff, nan=0.0))},
    }
    if tau_requested is not None:
        with np.errstate(invalid="ignore"):
            req = np.abs(tau_requested) - emax
        report["effort"]["requested"] = _excursions(t, np.nan_to_num(req, nan=0.0))
    if tau_applied is not None and limiter is not None:
        known = ~np.isnan(tau_applied).any(axis=1)
        changed = (tau_applied[known] != tau[known])
        report["applied"] = {
            "rate_limit": None if limiter.rate is None else _json_limits(limiter.rate),
            "fraction": (changed.mean(axis=0)).tolist() if known.any() else [0.0] * tau.shape[1],
            "first_t": _first_times(t[known], changed) if known.any() else [None] * tau.shape[1],
        }
    return report
