"""Desired end-effector paths x_d(t) with ẋ_d(t) and ẍ_d(t).

A trajectory is any object with ``sample(t) -> (x_d, ẋ_d, ẍ_d)``; position tasks
use arrays (m,), the Pose task an SE3 and two twists (6,).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable
import math

import numpy as np

from . import _checks as chk
from .errors import RacError, ShapeError


@dataclass(frozen=True)
class Circle:
    """A circle traced at constant speed in a plane.

    x_d(t) = center + radius (cos φ(t) u + sin φ(t) w), φ(t) = phase + 2π s t / period,
    s = +1 counter-clockwise, -1 clockwise (about u × w).

    Args:
        center: (2,) or (3,) centre (m).
        radius: m.
        period: time of one lap (s).
        phase: angle at t = 0 (rad).
        clockwise: direction.
        plane: for 3-D circles, the two orthonormal in-plane axes (u, w); default x, y.
    """

    center: tuple
    radius: float
    period: float
    phase: float = 0.0
    clockwise: bool = False
    plane: tuple | None = None

    def __post_init__(self):
        object.__setattr__(self, "radius", chk.positive(self.radius, "Circle radius", what=" (m)"))
        object.__setattr__(self, "period", chk.positive(self.period, "Circle period", what=" (s)"))
        object.__setattr__(self, "phase", chk.finite(self.phase, "Circle phase"))
        c = chk.as_array(self.center, "Circle center")
        if c.shape not in ((2,), (3,)):
            raise chk.bad("Circle center", c, "a point with 2 or 3 coordinates", ShapeError)
        chk.check_finite(c, "Circle center")
        if self.plane is None:
            u, w = np.eye(c.shape[0])[:2]
        else:
            try:
                u, w = (chk.check_finite(chk.as_array(a, "Circle plane"), "Circle plane") for a in self.plane)
            except (TypeError, ValueError) as exc:
                if isinstance(exc, RacError):
                    raise
                raise chk.bad("Circle plane", self.plane, "two vectors (u, w)") from None
            if (u.shape != c.shape or w.shape != c.shape or not (np.linalg.norm(u) > 0 and np.linalg.norm(w) > 0)
                    or abs(u @ w) > 1e-9 * np.linalg.norm(u) * np.linalg.norm(w)):
                raise chk.bad("Circle plane", self.plane, "two non-zero orthogonal vectors of the centre's dimension")
            u, w = u / np.linalg.norm(u), w / np.linalg.norm(w)
        omega = (-1.0 if self.clockwise else 1.0) * 2 * math.pi / self.period
        object.__setattr__(self, "_c", c)
        object.__setattr__(self, "_u", u)
        object.__setattr__(self, "_w", w)
        object.__setattr__(self, "_omega", omega)
        object.__setattr__(self, "_cuw", tuple(zip(c.tolist(), u.tolist(), w.tolist())))

    @classmethod
    def through(cls, point, radius: float, period: float, start_angle: float = 0.0, clockwise: bool = False) -> "Circle":
        """The circle that is at ``point`` at t = 0, at angle ``start_angle`` seen from its centre."""
        p = np.asarray(point, dtype=float)
        d = np.zeros_like(p)
        d[0], d[1] = np.cos(start_angle), np.sin(start_angle)
        return cls(center=tuple(float(v) for v in p - radius * d), radius=radius, period=period,
                   phase=start_angle, clockwise=clockwise)

    def sample(self, t: float):
        # scalar algebra on Python floats, one array per output: ~3x faster than numpy ops on 2-3 entries
        om = self._omega
        ph = self.phase + om * t
        cs, sn = math.cos(ph), math.sin(ph)
        r = self.radius
        rv, rom = r * om, -r * om * om
        x, xd, xdd = [], [], []
        for ci, ui, wi in self._cuw:
            radial = cs * ui + sn * wi
            x.append(ci + r * radial)
            xd.append(rv * (cs * wi - sn * ui))
            xdd.append(rom * radial)
        return np.array(x), np.array(xd), np.array(xdd)


@dataclass(frozen=True)
class Fixed:
    """A fixed target: x_d(t) = x, ẋ_d = ẍ_d = 0 (self-motion at a fixed end-effector).

    ``x`` is a position (m,) for position tasks or a ``pinocchio.SE3`` for the Pose task
    (whose velocity and acceleration are then 6-vectors of zeros).
    """

    x: object

    def __post_init__(self):
        if not hasattr(self.x, "rotation"):
            a = chk.as_array(self.x, "Fixed x")
            if a.ndim != 1:
                raise chk.bad("Fixed x", a, "a position vector or a pinocchio.SE3", ShapeError)
            chk.check_finite(a, "Fixed x")

    def sample(self, t: float):
        if hasattr(self.x, "rotation"):
            return self.x, np.zeros(6), np.zeros(6)
        x = np.asarray(self.x, dtype=float)
        return x, np.zeros_like(x), np.zeros_like(x)


@dataclass(frozen=True)
class MinimumJerk:
    """Straight line from ``start`` to ``goal`` with a minimum-jerk time law over ``duration`` s."""

    start: tuple
    goal: tuple
    duration: float

    def __post_init__(self):
        object.__setattr__(self, "duration", chk.positive(self.duration, "MinimumJerk duration", what=" (s)"))
        p0 = chk.check_finite(chk.as_array(self.start, "MinimumJerk start"), "MinimumJerk start")
        p1 = chk.check_finite(chk.as_array(self.goal, "MinimumJerk goal"), "MinimumJerk goal")
        if p0.ndim != 1 or p0.shape != p1.shape:
            raise ShapeError(f"MinimumJerk start and goal must be vectors of one length, got shapes "
                                 f"{p0.shape} and {p1.shape}")

    def sample(self, t: float):
        p0, p1 = np.asarray(self.start, float), np.asarray(self.goal, float)
        s = min(max(t / self.duration, 0.0), 1.0)
        inside = 0.0 < t < self.duration
        f = 10 * s**3 - 15 * s**4 + 6 * s**5
        fd = (30 * s**2 - 60 * s**3 + 30 * s**4) / self.duration if inside else 0.0
        fdd = (60 * s - 180 * s**2 + 120 * s**3) / self.duration**2 if inside else 0.0
        d = p1 - p0
        return p0 + f * d, fd * d, fdd * d


@dataclass(frozen=True)
class FromCallable:
    """Wrap a user function ``f(t) -> (x_d, ẋ_d, ẍ_d)``."""

    f: Callable

    def __post_init__(self):
        chk.callable_arg(self.f, "FromCallable f", "f(t) -> (x_d, xd_dot, xd_ddot)")

    def sample(self, t: float):
        return self.f(t)
