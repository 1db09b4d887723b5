"""External disturbance torques given as data: τ_d(t) (n,) for :class:`rac.sim.PinocchioPlant`.

A plant's ``disturbance`` is any callable ``(t, q, qd) -> (n,)`` torque (N m, or N on a
prismatic joint) added to the commanded one (``τ − F_v q̇ + τ_d``). A user's callable runs in
Python; the disturbances here are plain data, so the plant's native sub-steps
(:mod:`rac.sim.native_plant`) compute them in C++ too, with the same numbers in the same order:

* :class:`ConstantTorque`: τ_d = τ_0;
* :class:`SinusoidalTorque`: τ_d,i = offset_i + amplitude_i sin(2π f_i t + phase_i);
* :class:`TorqueSeries`: linear between knots (t_k, τ_k), held before the first and after the last;
* their sum, ``a + b`` (:class:`TorqueSum`), term by term in that order.

Each is immutable (its arrays are read-only) and describes itself by ``native_spec()``.
``tests/test_native_plant.py`` checks the native sub-steps against these ``__call__``\\ s.
"""

from __future__ import annotations

import math

import numpy as np

from .. import _checks as chk
from ..errors import ShapeError


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _vectors(names: tuple[str, ...], values: tuple) -> list[np.ndarray]:
    """The arguments as finite float vectors of one length (scalars broadcast), or ShapeError."""
    arrays = [chk.check_finite(chk.as_array(v, name), name) for name, v in zip(names, values)]
    for name, a in zip(names, arrays):
        if a.ndim > 1:
            raise chk.bad(name, a, "a scalar or a vector (n,)", ShapeError)
    try:
        shape = np.broadcast_shapes(*(a.shape for a in arrays))
    except ValueError:
        raise ShapeError(f"{', '.join(names)} must be scalars or vectors of one length (n,), got shapes "
                         f"{', '.join(str(a.shape) for a in arrays)}") from None
    n = shape[0] if shape else 1
    return [_frozen(np.broadcast_to(a, (n,))) for a in arrays]


class Disturbance:
    """A disturbance torque given as data: ``d(t, q, qd)`` (n,), N m; ``n`` its number of joints;
    ``a + b`` their sum. A subclass implements ``__call__`` and ``native_spec``."""

    n: int

    def __call__(self, t: float, q=None, qd=None) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def native_spec(self) -> dict | None:  # pragma: no cover - abstract
        raise NotImplementedError

    def __add__(self, other):
        if not isinstance(other, Disturbance):
            return NotImplemented
        return TorqueSum(self, other)


class ConstantTorque(Disturbance):
    """τ_d(t) = ``torque`` (n,), N m (a load, a bias).

    Raises:
        ArgumentError, ShapeError: a non-finite torque or not a vector.
    """

    def __init__(self, torque):
        (self.torque,) = _vectors(("torque",), (torque,))
        self.n = self.torque.size

    def __call__(self, t: float, q=None, qd=None) -> np.ndarray:
        return self.torque.copy()

    def native_spec(self) -> dict | None:
        """``{"kind": "constant", "torque": (n,)}``; None in a subclass (its ``__call__`` may differ)."""
        return {"kind": "constant", "torque": self.torque} if type(self) is ConstantTorque else None


class SinusoidalTorque(Disturbance):
    """τ_d,i(t) = offset_i + amplitude_i sin(2π frequency_i t + phase_i).

    Args:
        amplitude: N m, scalar or (n,).   frequency: Hz, scalar or (n,), >= 0.
        phase: rad, scalar or (n,).   offset: N m, scalar or (n,).
    (The scalars broadcast to the vectors' length; give one (n,) vector to fix n.)
    """

    def __init__(self, amplitude, frequency, phase=0.0, offset=0.0):
        self.amplitude, self.frequency, self.phase, self.offset = _vectors(
            ("amplitude", "frequency", "phase", "offset"), (amplitude, frequency, phase, offset))
        if (self.frequency < 0).any():
            raise chk.bad("frequency", frequency, ">= 0 (Hz)")
        self.omega = _frozen(2 * math.pi * self.frequency)  # rad/s
        self.n = self.amplitude.size

    def __call__(self, t: float, q=None, qd=None) -> np.ndarray:
        return self.offset + self.amplitude * np.sin(self.omega * t + self.phase)

    def native_spec(self) -> dict | None:
        """``{"kind": "sinusoid", "offset", "amplitude", "omega" (rad/s), "phase"}`` (n,) each; None in a
        subclass."""
        if type(self) is not SinusoidalTorque:
            return None
        return {"kind": "sinusoid", "offset": self.offset, "amplitude": self.amplitude, "omega": self.omega,
                "phase": self.phase}


class TorqueSeries(Disturbance):
    """A torque profile: linear between the knots (t_k, τ_k), τ_0 before t_0, τ_{K-1} after t_{K-1}.

    Args:
        times: (K,) s, strictly increasing, K >= 1.
        torques: (K, n) N m, the torque at each knot (a measured or a designed profile).

    Raises:
        ShapeError: shapes that do not fit.   ArgumentError: non-finite values, times not increasing.
    """

    def __init__(self, times, torques):
        times = chk.check_finite(chk.as_array(times, "times"), "times")
        torques = chk.check_finite(chk.as_array(torques, "torques"), "torques")
        if times.ndim != 1 or times.size < 1:
            raise chk.bad("times", times, "a vector (K,) of at least one time", ShapeError)
        if torques.ndim != 2 or torques.shape[0] != times.size:
            raise ShapeError(f"torques must have shape ({times.size}, n) (one row per time), got {torques.shape}")
        if (np.diff(times) <= 0).any():
            raise chk.bad("times", times, "strictly increasing")
        self.times, self.torques = _frozen(times), _frozen(torques)
        self.n = torques.shape[1]

    def __call__(self, t: float, q=None, qd=None) -> np.ndarray:
        times, T = self.times, self.torques
        k = int(np.searchsorted(times, t, side="right")) - 1
        if k < 0:
            return T[0].copy()
        if k >= times.size - 1:
            return T[-1].copy()
        w = (t - times[k]) / (times[k + 1] - times[k])
        return T[k] + w * (T[k + 1] - T[k])

    def native_spec(self) -> dict | None:
        """``{"kind": "series", "times": (K,), "torques": (K, n)}``; None in a subclass."""
        return {"kind": "series", "times": self.times, "torques": self.torques} if type(self) is TorqueSeries else None


class TorqueSum(Disturbance):
    """τ_d = Σ terms, added in order (``a + b + c``); the terms' n must agree."""

    def __init__(self, *terms: Disturbance):
        flat: list[Disturbance] = []
        for d in terms:
            if not isinstance(d, Disturbance):
                raise chk.bad("terms", d, "rac.sim.disturbances terms (ConstantTorque, SinusoidalTorque, ...)")
            flat.extend(d.terms if type(d) is TorqueSum else (d,))
        if not flat:
            raise chk.bad("terms", terms, "at least one disturbance")
        if len({d.n for d in flat}) != 1:
            raise ShapeError(f"the terms of a disturbance sum have different numbers of joints: {[d.n for d in flat]}")
        self.terms = tuple(flat)
        self.n = flat[0].n

    def __call__(self, t: float, q=None, qd=None) -> np.ndarray:
        out = self.terms[0](t, q, qd)
        for d in self.terms[1:]:
            out = out + d(t, q, qd)
        return out

    def native_spec(self) -> dict | None:
        """``{"kind": "sum", "terms": [spec, ...]}``, or None if a term has no description."""
        if type(self) is not TorqueSum:
            return None
        specs = [d.native_spec() for d in self.terms]
        return None if any(s is None for s in specs) else {"kind": "sum", "terms": specs}
