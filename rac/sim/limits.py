"""What a run did against the arm's limits: the per-joint limit report of a result.

The limiter itself (:class:`rac.robot.limits.TorqueLimiter`) lives in :mod:`rac.robot.limits`.
"""

from __future__ import annotations

import numpy as np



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
