"""Peaks that the output grid would hide: the torque peak of a run, resolved.

A run is recorded every ``output_period`` (1 ms in section 6); a fast transient at the start
(Niemeyer–Slotine's with the printed λ_s = 50 peaks at 0.13–0.36 ms) falls between two samples,
and the largest recorded |τ| is then neither the peak nor τ(0). :func:`torque_peak` re-runs the
first :data:`WINDOW` s of the same closed loop with the integrator's dense output sampled every
:data:`RESOLUTION` s (the integrator's own interpolant, far finer than its steps there) and takes
the largest of that and the whole run's recorded maximum. The block says which one it is.
"""

from __future__ import annotations

import numpy as np

from ..sim import simulate

#: the start-up window re-run at a fine resolution, s
WINDOW = 2e-3
#: the resolution of the dense output there, s (the printed-gain peaks change by < 0.02 % at 0.2 µs)
RESOLUTION = 5e-7


def torque_peak(build, res, method: str, rtol: float, atol: float, output_period: float,
                window: float = WINDOW, resolution: float = RESOLUTION) -> dict:
    """``{"value", "t", "joint", "tau0", "output_grid_max", "how"}``: max_t,i |τ_i(t)| (N m) of the run ``res``
    built by ``build()``, with the first ``window`` s resolved every ``resolution`` s; ``tau0`` is max_i |τ_i(0)|,
    ``output_grid_max`` the largest recorded value (what the output grid alone gives)."""
    a = np.abs(res.tau)
    k = np.unravel_index(int(np.nanargmax(a)), a.shape)
    grid = {"value": float(a[k]), "t": float(res.t[k[0]]), "joint": int(k[1])}
    ctrl, plant, q0 = build()
    span = min(window, float(res.t[-1]))
    fine = simulate(ctrl, plant, q0, duration=span, output_period=resolution, method=method, rtol=rtol, atol=atol)
    b = np.abs(fine.tau)
    j = np.unravel_index(int(np.nanargmax(b)), b.shape)
    how = (f"dense output every {resolution * 1e6:g} µs over the first {span * 1e3:g} ms, and the "
           f"{output_period * 1e3:g} ms output grid after")
    if b[j] >= grid["value"]:
        peak = {"value": float(b[j]), "t": float(fine.t[j[0]]), "joint": int(j[1])}
    else:
        peak = dict(grid)
    return {**peak, "tau0": float(np.abs(res.tau[0]).max()), "output_grid_max": grid["value"],
            "output_grid_t": grid["t"], "how": how}
