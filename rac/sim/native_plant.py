"""The Pinocchio plant's native backend: its RK4 sub-steps in C++, the only module of rac.sim that
imports the native core ``rac._native``.

:meth:`rac.sim.PinocchioPlant.native_spec` describes the plant as plain data (its model with the
payload and armature, its friction, substeps and disturbance, the disturbance by its own
``native_spec()``: :mod:`rac.sim.disturbances`); :func:`build` makes the compiled plant from it,
or says why it cannot. :class:`NativeSubsteps` is then the plant's :meth:`~rac.sim.PinocchioPlant.advance`
in one native call: ``substeps`` classical RK4 steps of (q̇, ABA(q, q̇, τ − F_v q̇ + τ_d(t))) under
τ held, operation for operation as :func:`rac.sim.integrate.rk4_steps` on the Python plant, so the
two give the same numbers (``tests/test_native_plant.py``: to 1e-12 rad over a 10 s run).
"""

from __future__ import annotations

import numpy as np

from .. import _native

_empty = np.empty


def native_available() -> bool:
    """True when the native core is built, loadable and current."""
    return _native.available()


def native_unavailable_reason() -> str:
    """Why the native core cannot be used ("" when it can)."""
    return _native.unavailable_reason()


def build(spec: dict | None, why_not: str = "") -> tuple[NativeSubsteps | None, str]:
    """(the native sub-steps of the plant that ``spec`` describes, "") or (None, the reason).

    ``spec``: :meth:`rac.sim.PinocchioPlant.native_spec`'s dict (None: the plant cannot be described,
    ``why_not`` says why)."""
    if not _native.available():
        return None, _native.unavailable_reason()
    if spec is None:
        return None, why_not or "the plant has no native description"
    try:
        return NativeSubsteps(_native.make_plant(spec["model"], spec["friction"], spec["disturbance"])), ""
    except ValueError as exc:
        return None, str(exc)


class NativeSubsteps:
    """A plant's sub-steps through the native core; ``core`` is the extension's ``Plant``."""

    __slots__ = ("core", "n")

    def __init__(self, core):
        self.core, self.n = core, core.n

    def advance(self, t: float, q, qd, tau, friction: np.ndarray, dt: float,
                substeps: int) -> tuple[np.ndarray, np.ndarray]:
        """(q, q̇) (n,) each at t + dt: ``substeps`` RK4 steps under ``tau`` held and ``friction`` (n,)."""
        qn, qdn = _empty(self.n), _empty(self.n)
        try:
            code = self.core.advance(t, q, qd, tau, friction, dt, substeps, qn, qdn)
        except TypeError:  # not float64 vectors (a list, ints): convert once
            f = np.ascontiguousarray
            code = self.core.advance(t, f(q, dtype=float), f(qd, dtype=float), f(tau, dtype=float),
                                     f(friction, dtype=float), dt, substeps, qn, qdn)
        if code:
            raise ValueError(f"native plant advance refused its arguments ({_native.Code(code).name})")
        return qn, qdn

    def mass_matrices(self, Q: np.ndarray) -> np.ndarray:
        """M(q) (N, n, n) by CRBA at each row of ``Q`` (N, n), armature included, in one native call."""
        Q = np.ascontiguousarray(Q, dtype=float)
        out = _empty((len(Q), self.n, self.n))
        code = self.core.mass_matrices(Q.reshape(-1), out.reshape(-1))
        if code:
            raise ValueError(f"native plant mass_matrices refused its arguments ({_native.Code(code).name})")
        return out

    def acceleration(self, t: float, q, qd, tau, friction: np.ndarray) -> np.ndarray:
        """q̈ (n,) at (t, q, q̇) under τ, the friction and the disturbance (for the tests)."""
        qdd = _empty(self.n)
        code = self.core.acceleration(t, q, qd, tau, friction, qdd)
        if code:
            raise ValueError(f"native plant acceleration refused its arguments ({_native.Code(code).name})")
        return qdd
