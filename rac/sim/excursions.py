"""Physical sanity of a run: how often and how far it left the plant's effort, velocity and joint limits.

rac never clamps a torque; these counts say whether a run is physically meaningful
for the arm (a 12 kN m torque against a 150 N m limit is a number, not a result).
"""

from __future__ import annotations

import numpy as np


def _one(values: np.ndarray, lo: np.ndarray, hi: np.ndarray, names) -> dict:
    """Samples outside [lo, hi] per joint, and the worst excursion."""
    if values.size == 0:
        return {"samples": 0, "joints": {}}
    out = (values < lo - 1e-12) | (values > hi + 1e-12)
    per_joint = out.sum(axis=0)
    joints = {str(names[j]) if j < len(names) else str(j): int(per_joint[j]) for j in np.flatnonzero(per_joint)}
    d = {"samples": int(out.any(axis=1).sum()), "joints": joints}
    return d


def limit_excursions(res, plant) -> dict:
    """Excursions of a :class:`~rac.sim.SimulationResult` against ``plant``'s limits.

    Returns a dict with ``effort``, ``velocity``, ``position``: each ``{"samples": number of
    samples with some joint outside its limit, "joints": {joint name: samples}}``; ``effort``
    and ``velocity`` also give ``max_ratio``, the largest |τ_i| / limit_i (|q̇_i| / limit_i)
    over the run (0 when the plant gives no limit).
    """
    names = list(getattr(plant, "joint_names", []) or getattr(res, "joint_names", []))
    report = {}
    for key, values, lim in (("effort", np.asarray(res.tau), np.asarray(plant.effort_limits, dtype=float)),
                             ("velocity", np.asarray(res.qd), np.asarray(plant.velocity_limits, dtype=float))):
        d = _one(values, -lim, lim, names)
        finite = np.isfinite(lim) & (lim > 0)
        d["max_ratio"] = (float(np.max(np.abs(values[:, finite]) / lim[finite]))
                          if values.size and finite.any() else 0.0)
        report[key] = d
    report["position"] = _one(np.asarray(res.q), np.asarray(plant.lower_limits, dtype=float),
                              np.asarray(plant.upper_limits, dtype=float), names)
    return report


def summary(report: dict) -> str:
    """One phrase for a summary line, e.g. ``effort limit exceeded in 120 samples (max 83x); ...``."""
    parts = []
    for key, label in (("effort", "effort"), ("velocity", "velocity"), ("position", "joint")):
        d = report.get(key, {})
        if d.get("samples"):
            worst = f", max {d['max_ratio']:.3g}x the limit" if d.get("max_ratio") else ""
            parts.append(f"{label} limit exceeded in {d['samples']} samples ({', '.join(d['joints'])}{worst})")
    return "; ".join(parts) if parts else "within effort, velocity and joint limits"
