"""Desired end-effector paths x_d(t) with ẋ_d(t) and ẍ_d(t).

A trajectory is any object with ``sample(t) -> (x_d, ẋ_d, ẍ_d)``; position tasks
use arrays (m,), the Pose task an SE3 and two twists (6,): the world twist
(ṗ_d, ω_d) and its derivative (p̈_d, ω̇_d) (the convention of :class:`rac.task.tasks.Pose`).

Provided: :class:`Circle`, :class:`Line` (constant speed), :class:`MinimumJerk`
(rest to rest on a straight line), :class:`Fixed`, :class:`PosePath` (any 3-D
position path with a fixed or slerped orientation, for the Pose task) and
:class:`FromCallable` (a user's function). Every class goes through the
finite-difference harness of ``tests/test_derivatives.py`` (ẋ_d, ẍ_d and, for SE3
targets, ω_d and ω̇_d).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import pinocchio as pin

from .. import _checks as chk
from ..errors import RacError, ShapeError, TrajectoryError


def minimum_jerk_law(t: float, duration: float) -> tuple[float, float, float]:
    """s(t) = 10τ³ - 15τ⁴ + 6τ⁵, τ = t / duration clipped to [0, 1], with ṡ and s̈ (1/s, 1/s²).

    s goes from 0 to 1 with zero velocity and acceleration at both ends (C² in t).
    """
    if not 0.0 < t < duration:
        return (0.0 if t <= 0.0 else 1.0), 0.0, 0.0
    s = t / duration
    f = s**3 * (10 - 15 * s + 6 * s**2)
    fd = 30 * s**2 * (1 - s) ** 2 / duration
    fdd = 60 * s * (1 - s) * (1 - 2 * s) / duration**2
    return f, fd, fdd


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
    def through(cls, point, radius: float, period: float, start_angle: float = 0.0,
                clockwise: bool = False) -> "Circle":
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

    def native_spec(self) -> dict | None:
        """This path as plain data for a native backend: ``{"kind": "circle", "center", "u", "w" (k,),
        "radius", "omega" (rad/s, signed), "phase"}`` with x_d = center + radius (cos φ u + sin φ w),
        φ = phase + omega t; None in a subclass (its methods may differ)."""
        if type(self) is not Circle:
            return None
        return {"kind": "circle", "center": self._c.copy(), "u": self._u.copy(), "w": self._w.copy(),
                "radius": self.radius, "omega": self._omega, "phase": self.phase}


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

    def native_spec(self) -> dict | None:
        """This target as plain data for a native backend: ``{"kind": "fixed", "x": (m,)}``, or for an
        SE3 ``{"kind": "fixed_pose", "rotation": (3, 3), "translation": (3,)}``; None in a subclass."""
        if type(self) is not Fixed:
            return None
        if hasattr(self.x, "rotation"):
            return {"kind": "fixed_pose", "rotation": np.array(self.x.rotation),
                    "translation": np.array(self.x.translation)}
        return {"kind": "fixed", "x": np.asarray(self.x, dtype=float)}


def _endpoints(start, goal, cls: str) -> tuple[np.ndarray, np.ndarray]:
    p0 = chk.check_finite(chk.as_array(start, f"{cls} start"), f"{cls} start")
    p1 = chk.check_finite(chk.as_array(goal, f"{cls} goal"), f"{cls} goal")
    if p0.ndim != 1 or p0.shape != p1.shape:
        raise ShapeError(f"{cls} start and goal must be vectors of one length, got shapes {p0.shape} and {p1.shape}")
    return p0, p1


@dataclass(frozen=True)
class Line:
    """A straight segment at constant speed: x_d(t) = start + (goal - start) clip(t / duration, 0, 1).

    ẋ_d = (goal - start) / duration on 0 ≤ t < duration and 0 after; ẍ_d = 0. The
    velocity jumps at both ends (the controller's v jumps with it, eq. (28)); use
    :class:`MinimumJerk` for a rest-to-rest motion. Units: m, s.
    """

    start: tuple
    goal: tuple
    duration: float

    def __post_init__(self):
        p0, p1 = _endpoints(self.start, self.goal, "Line")
        T = chk.positive(self.duration, "Line duration", what=" (s)")
        object.__setattr__(self, "duration", T)
        object.__setattr__(self, "_p0", p0)
        object.__setattr__(self, "_d", p1 - p0)
        object.__setattr__(self, "_T", T)

    def sample(self, t: float):
        T, d = self._T, self._d
        s = min(max(t / T, 0.0), 1.0)
        rate = 1.0 / T if 0.0 <= t < T else 0.0
        return self._p0 + s * d, rate * d, np.zeros_like(d)


@dataclass(frozen=True)
class MinimumJerk:
    """Straight line from ``start`` to ``goal`` with a minimum-jerk time law over ``duration`` s.

    x_d(t) = start + s(t) (goal - start), s from :func:`minimum_jerk_law` (rest at both
    ends, C² in t); x_d = goal after ``duration``.
    """

    start: tuple
    goal: tuple
    duration: float

    def __post_init__(self):
        p0, p1 = _endpoints(self.start, self.goal, "MinimumJerk")
        object.__setattr__(self, "duration", chk.positive(self.duration, "MinimumJerk duration", what=" (s)"))
        object.__setattr__(self, "_p0", p0)
        object.__setattr__(self, "_d", p1 - p0)

    def sample(self, t: float):
        f, fd, fdd = minimum_jerk_law(t, self.duration)
        d = self._d
        return self._p0 + f * d, fd * d, fdd * d

    def native_spec(self) -> dict | None:
        """This path as plain data for a native backend: ``{"kind": "minimum_jerk", "start", "goal"
        (k,), "duration" (s)}`` (the time law of :func:`minimum_jerk_law`); None in a subclass."""
        if type(self) is not MinimumJerk:
            return None
        return {"kind": "minimum_jerk", "start": np.asarray(self.start, dtype=float),
                "goal": np.asarray(self.goal, dtype=float), "duration": self.duration}


def _rotation(R, name: str) -> np.ndarray:
    if isinstance(R, pin.SE3):
        R = R.rotation
    R = chk.as_array(R, name)
    if (R.shape != (3, 3) or not np.isfinite(R).all() or not np.allclose(R.T @ R, np.eye(3), atol=1e-9)
            or np.linalg.det(R) < 0):
        raise chk.bad(name, R, "a rotation matrix (3, 3) or a pinocchio.SE3", TrajectoryError)
    return R


@dataclass(frozen=True)
class PosePath:
    """A Pose target (:class:`rac.task.tasks.Pose`): a 3-D position path and an orientation.

    The orientation is ``rotation`` held fixed, or, with ``goal_rotation``, slerped
    from ``rotation`` (R₀) to ``goal_rotation`` (R₁) about one world axis:

        R_d(t) = exp(s(t) φ) R₀,  φ = log(R₁ R₀ᵀ) (rotation vector, world axes),

    s(t) the minimum-jerk law over ``rotation_duration`` s (:func:`minimum_jerk_law`), so
    ω_d = ṡ φ and ω̇_d = s̈ φ (world axes; exact, since φ is constant).

    ``sample(t)`` returns (SE3(R_d, p_d), (ṗ_d, ω_d) (6,), (p̈_d, ω̇_d) (6,)).

    Args:
        position: any trajectory with 3-D samples (:class:`Circle` with a 3-D centre,
            :class:`Line`, :class:`MinimumJerk`, :class:`FromCallable`...).
        rotation: R₀ (3, 3) or an SE3 (its rotation is used).
        goal_rotation: R₁, or None for a fixed orientation.
        rotation_duration: s (needed with ``goal_rotation``). |φ| must be below π (the
            slerp axis is ambiguous at a half turn).
    """

    position: object
    rotation: object
    goal_rotation: object | None = None
    rotation_duration: float | None = None

    def __post_init__(self):
        R0 = _rotation(self.rotation, "rotation")
        p, pd, pdd = (np.asarray(a, dtype=float) for a in self.position.sample(0.0))
        if p.shape != (3,) or pd.shape != (3,) or pdd.shape != (3,):
            raise chk.bad("PosePath position", self.position, "a path with 3-D samples (got shape "
                          f"{p.shape})", ShapeError)
        phi = np.zeros(3)
        if self.goal_rotation is not None:
            R1 = _rotation(self.goal_rotation, "goal_rotation")
            if self.rotation_duration is None:
                raise chk.bad("PosePath rotation_duration", None, "a duration > 0 (s) when goal_rotation is given",
                              TrajectoryError)
            object.__setattr__(self, "rotation_duration",
                               chk.positive(self.rotation_duration, "PosePath rotation_duration", what=" (s)"))
            phi = pin.log3(R1 @ R0.T)
            if np.linalg.norm(phi) > math.pi - 1e-6:
                raise chk.bad("PosePath goal_rotation", R1, "less than a half turn from rotation (the slerp axis is "
                              "undefined at π)", TrajectoryError)
        object.__setattr__(self, "_R0", R0)
        object.__setattr__(self, "_phi", phi)

    @classmethod
    def hold(cls, position, pose) -> "PosePath":
        """The position path with the orientation of ``pose`` (an SE3 or a rotation) held fixed."""
        return cls(position, pose)

    def sample(self, t: float):
        p, pd, pdd = (np.asarray(a, dtype=float) for a in self.position.sample(t))
        if self.goal_rotation is None:
            z = np.zeros(3)
            return pin.SE3(self._R0, p), np.concatenate([pd, z]), np.concatenate([pdd, z])
        s, sd, sdd = minimum_jerk_law(t, self.rotation_duration)
        phi = self._phi
        R = pin.exp3(s * phi) @ self._R0
        return pin.SE3(R, p), np.concatenate([pd, sd * phi]), np.concatenate([pdd, sdd * phi])


@dataclass(frozen=True)
class FromCallable:
    """Wrap a user function ``f(t) -> (x_d, ẋ_d, ẍ_d)`` (arrays (m,), or for the Pose task
    an SE3 and two world twists (6,)); the controller checks its shapes once at t = 0."""

    f: Callable

    def __post_init__(self):
        chk.callable_arg(self.f, "FromCallable f", "f(t) -> (x_d, xd_dot, xd_ddot)")

    def sample(self, t: float):
        return self.f(t)
