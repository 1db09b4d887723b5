"""What a run did against the arm's limits: the one limit report of a result.

rac never clamps a torque in a controller; the report says whether a run is physically
meaningful for the arm (a 12 kN m torque against a 150 N m limit is a number, not a
result), and where a plant's limiter clipped. The simulators compute it for every result
(``info["limits"]``, :attr:`rac.sim.SimulationResult.limits`), partial ones too, and the
metrics blocks of ``rac reproduce`` and ``rac simulate`` carry it as ``limits``.

:func:`limit_report` is the report; :func:`summary` says it in one phrase. The older,
coarser ``limit_excursions`` figures (samples outside and per-joint sample counts by name,
``max_ratio``) are part of the same report's blocks now; :func:`excursions_view` gives them
in the old layout, which metrics blocks still carry under ``limit_excursions`` (deprecated:
read ``limits`` instead; the duplicate key goes in the next release).

The limiter itself (:class:`rac.robot.limits.TorqueLimiter`) lives in :mod:`rac.robot.limits`.
"""

from __future__ import annotations

import warnings

import numpy as np

from .plant import Plant

#: an excursion counts when it is beyond the limit by more than this (rad, rad/s, N m)
TOLERANCE = 1e-12


def _first_times(t: np.ndarray, mask: np.ndarray) -> list:
    """First time (s) each column of ``mask`` (N, n) is True, None where never."""
    any_ = mask.any(axis=0)
    idx = mask.argmax(axis=0)
    return [float(t[i]) if a else None for i, a in zip(idx, any_)]


def _json_limits(a: np.ndarray) -> list:
    return [float(v) if np.isfinite(v) else None for v in a]


def _excursions(t: np.ndarray, excess: np.ndarray, names) -> dict:
    """Per-joint figures of a limit excursion; ``excess`` (N, n) > 0 where outside."""
    N, n = excess.shape
    out = excess > TOLERANCE
    anyrow = out.any(axis=1)
    per_joint = out.sum(axis=0)
    return {
        "fraction": (per_joint / N).tolist() if N else [0.0] * n,
        "first_t": _first_times(t, out) if N else [None] * n,
        "max_excess": np.where(out, excess, 0.0).max(axis=0).tolist() if N else [0.0] * n,
        "entries": (out[:1].sum(axis=0) + (out[1:] & ~out[:-1]).sum(axis=0)).astype(int).tolist() if N else [0] * n,
        "fraction_any": float(anyrow.mean()) if N else 0.0,
        "first_t_any": float(t[anyrow.argmax()]) if anyrow.any() else None,
        "samples": int(anyrow.sum()),
        "joints": {str(names[j]) if j < len(names) else str(j): int(per_joint[j]) for j in np.flatnonzero(per_joint)},
    }


def _max_ratio(values: np.ndarray, lim: np.ndarray) -> float:
    """The largest |value_i| / limit_i over the run (0 when there is no finite limit > 0)."""
    finite = np.isfinite(lim) & (lim > 0)
    return float(np.max(np.abs(values[:, finite]) / lim[finite])) if values.size and finite.any() else 0.0


def limit_report(t: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, plant,
                 tau_applied: np.ndarray | None = None, tau_requested: np.ndarray | None = None) -> dict:
    """Joint-position, velocity and effort limit figures of a recorded run, per joint (model order).

    Args:
        t: sample times (N,), s.   q, qd: (N, n).   tau: (N, n) the torque the controller sent.
        plant: the :class:`~rac.sim.Plant` (its limits, ``limiter`` and ``joint_names``), or
            any object with ``lower_limits``, ``upper_limits``, ``velocity_limits`` and
            ``effort_limits`` (then: no limiter, joints named by their index).
        tau_applied: (N, n) the torque the plant applied (NaN rows where unknown), or None.
        tau_requested: (N, n) the torque before a controller-side limit
            (:class:`rac.controllers.saturation.Limited`'s ``tau_unlimited``), or None.

    Returns:
        ``{"position": ..., "velocity": ..., "effort": ..., ["applied": ...]}``; each
        block has per-joint lists ``fraction`` (of samples outside), ``first_t`` (s, or
        None), ``max_excess`` (rad, rad/s or N m beyond the limit), ``entries`` (times the
        joint left the range), ``fraction_any``/``first_t_any`` over all joints,
        ``samples`` (samples with some joint outside) and ``joints`` ({joint name: samples
        outside}, only the joints that left), plus the limits themselves (None for none);
        ``velocity`` and ``effort`` also give ``max_ratio``, the largest |q̇_i| / limit_i
        (|τ_i| / limit_i) over the run (0 without limits). ``effort.enforced`` says whether
        the plant saturates τ; ``applied`` (sampled loops with plant-side limits) gives, per
        joint, the fraction of periods in which the plant changed the sent torque;
        ``effort.requested`` the same figures as ``effort`` for ``tau_requested``.
    """
    is_plant = isinstance(plant, Plant)
    limiter = plant.limiter if is_plant else None
    names = list(plant.joint_names) if is_plant else []
    lo, hi = np.asarray(plant.lower_limits, float), np.asarray(plant.upper_limits, float)
    vmax = np.asarray(plant.velocity_limits, float)
    emax = np.asarray(plant.effort_limits, float)
    q, qd, tau = np.asarray(q, float), np.asarray(qd, float), np.asarray(tau, float)
    with np.errstate(invalid="ignore"):
        pos = np.maximum(lo - q, q - hi)
        vel = np.abs(qd) - vmax
        eff = np.abs(tau) - emax
    report = {
        "position": {"lower": _json_limits(lo), "upper": _json_limits(hi),
                     **_excursions(t, np.nan_to_num(pos, nan=0.0), names)},
        "velocity": {"limit": _json_limits(vmax), **_excursions(t, np.nan_to_num(vel, nan=0.0), names),
                     "max_ratio": _max_ratio(qd, vmax)},
        "effort": {"limit": _json_limits(emax), "enforced": bool(limiter is not None and limiter.effort is not None),
                   **_excursions(t, np.nan_to_num(eff, nan=0.0), names), "max_ratio": _max_ratio(tau, emax)},
    }
    if tau_requested is not None:
        with np.errstate(invalid="ignore"):
            req = np.abs(tau_requested) - emax
        report["effort"]["requested"] = _excursions(t, np.nan_to_num(req, nan=0.0), names)
    if tau_applied is not None and limiter is not None:
        known = ~np.isnan(tau_applied).any(axis=1)
        changed = (tau_applied[known] != tau[known])
        report["applied"] = {
            "rate_limit": None if limiter.rate is None else _json_limits(limiter.rate),
            "fraction": (changed.mean(axis=0)).tolist() if known.any() else [0.0] * tau.shape[1],
            "first_t": _first_times(t[known], changed) if known.any() else [None] * tau.shape[1],
        }
    return report


def result_report(res, plant) -> dict:
    """The limit report of a :class:`~rac.sim.SimulationResult` against ``plant``: the one the
    simulator recorded (``res.limits``) when it has the current fields, else computed from the
    result's samples (a result saved by an older rac)."""
    if "samples" in res.limits.get("position", {}):
        return res.limits
    return limit_report(res.t, res.q, res.qd, res.tau, plant)


def excursions_view(report: dict) -> dict:
    """The report's coarse figures in the layout of the deprecated ``limit_excursions``:
    ``{"effort": {"samples", "joints", "max_ratio"}, "velocity": {...}, "position": {"samples", "joints"}}``."""
    keys = {"effort": ("samples", "joints", "max_ratio"), "velocity": ("samples", "joints", "max_ratio"),
            "position": ("samples", "joints")}
    return {block: {k: report[block][k] for k in ks} for block, ks in keys.items()}


def limit_excursions(res, plant) -> dict:
    """Deprecated: ``excursions_view(res.limits)`` (the same figures are in the result's limit report).

    Excursions of a :class:`~rac.sim.SimulationResult` against ``plant``'s limits: ``effort``,
    ``velocity``, ``position``, each ``{"samples": number of samples with some joint outside its
    limit, "joints": {joint name: samples}}``; ``effort`` and ``velocity`` also give
    ``max_ratio``, the largest |τ_i| / limit_i (|q̇_i| / limit_i) over the run.
    """
    warnings.warn("limit_excursions(res, plant) is deprecated: the same figures are in the result's limit report "
                  "(res.limits: samples, joints, max_ratio per block; rac.sim.limits.excursions_view gives the old "
                  "layout)", DeprecationWarning, stacklevel=2)
    return excursions_view(limit_report(res.t, res.q, res.qd, res.tau, plant))


def summary(report: dict) -> str:
    """One phrase for a summary line, e.g. ``effort limit exceeded in 120 samples (max 83x); ...``
    (of a :func:`limit_report` or the older ``limit_excursions`` layout)."""
    parts = []
    for key, label in (("effort", "effort"), ("velocity", "velocity"), ("position", "joint")):
        d = report.get(key, {})
        if d.get("samples"):
            worst = f", max {d['max_ratio']:.3g}x the limit" if d.get("max_ratio") else ""
            parts.append(f"{label} limit exceeded in {d['samples']} samples ({', '.join(d['joints'])}{worst})")
    return "; ".join(parts) if parts else "within effort, velocity and joint limits"
