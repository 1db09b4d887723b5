"""Integrators for the closed loop: scipy's error-controlled solvers and a fixed-step RK4.

``METHODS`` lists what :func:`rac.simulate` accepts:

* ``"RK45"``, ``"DOP853"``, ``"Radau"``, ``"BDF"``, ``"LSODA"``: ``scipy.integrate``'s
  solvers, driven step by step through their ``OdeSolver.step()`` API, with dense
  output used only inside the last step to reach each output time. ``"dopri5"`` is
  accepted as the old name of ``"RK45"`` (Dormand–Prince 5(4)).
* ``"rk4"``: classical fixed-step Runge–Kutta, ``substeps`` steps per output period.

Why LSODA is the default: the paper's weighting w_t grows to ≈ 700 at 10 s and the
adaptation gain grows like w_t², so the closed loop is non-stiff early and stiff
late in the run; LSODA switches between Adams and BDF formulas by itself. Measured
on the paper's 10 s run at rtol 1e-7 (same figures to 4 digits with every method):
LSODA 3.7 s, Radau 5.1 s, DOP853 5.4 s, RK45 5.9 s, BDF 8.2 s, fixed RK4 (0.25 ms) 8.2 s
(docs/performance.md has the current figures, from ``rac bench``).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

SCIPY_METHODS = ("RK45", "DOP853", "Radau", "BDF", "LSODA")
METHODS = SCIPY_METHODS + ("rk4",)
ALIASES = {"dopri5": "RK45"}
#: default method of rac.simulate (chosen by measurement on the paper run, see docs/performance.md)
DEFAULT_METHOD = "LSODA"


def canonical_method(method: str) -> str:
    """The canonical name of an integrator, or ArgumentError (a ValueError) listing the choices."""
    from ..errors import ArgumentError

    m = ALIASES.get(method, method) if isinstance(method, str) else method
    if m not in METHODS:
        raise ArgumentError(f"unknown integration method {method!r}; choose one of {', '.join(METHODS)} "
                         f"(or 'dopri5' for RK45)")
    return m


def scipy_solver(method: str, fun: Callable, t0: float, y0: np.ndarray, t_bound: float, *,
                 rtol: float, atol: float, max_step: float, first_step: float | None = None):
    """A ``scipy.integrate.OdeSolver`` of the given method, ready to ``step()``."""
    from scipy import integrate

    cls = getattr(integrate, method)
    kw = dict(rtol=rtol, atol=atol, max_step=max_step)
    if first_step is not None:
        kw["first_step"] = first_step
    return cls(fun, t0, y0, t_bound, **kw)


def rk4_steps(f: Callable, t0: float, y0: np.ndarray, t1: float, substeps: int,
              k1: np.ndarray | None = None, check: Callable | None = None) -> np.ndarray:
    """y(t1) by ``substeps`` classical RK4 steps of ẏ = f(t, y) from y(t0) = y0.

    ``k1`` is f(t0, y0) when the caller has it already; ``check(t, y)`` runs after each step.
    """
    h = (t1 - t0) / substeps
    t, y = t0, y0
    for i in range(substeps):
        k1 = f(t, y) if (k1 is None or i) else k1
        k2 = f(t + h / 2, y + h / 2 * k1)
        k3 = f(t + h / 2, y + h / 2 * k2)
        k4 = f(t + h, y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t = t0 + (i + 1) * h
        if check is not None:
            check(t, y)
    return y
