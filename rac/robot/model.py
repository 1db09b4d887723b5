"""The Robot facade: the one place that owns a Pinocchio ``Model``/``Data``.

A :class:`Robot` holds the Pinocchio model of a fixed-base arm and its data, and
answers the kinematic and dynamic questions the rest of rac asks of the model's
true parameters (mass matrix, Coriolis matrix, gravity, limits). Building one from
a URDF or an example-robot-data name is :mod:`rac.robot.loading`'s job.

Joint vectors are always in the model's (URDF) order.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from .._checks import as_vector
from ..errors import UnknownFrameError, UnsupportedModelError


@dataclass
class Robot:
    """A fixed-base arm: Pinocchio model and data, in one place.

    Attributes:
        model: the Pinocchio model (true inertial parameters of the URDF).
        data: its data buffer. Functions of rac that write to it copy what they keep.
        name: a short name (robot name or file stem).
        source: the URDF path or example-robot-data name it came from.
        visual_model: Pinocchio geometry model for viewers, or None.
        collision_model: Pinocchio geometry model, or None.
        urdf_path: the URDF file the model was built from, if known.
        unbounded_joints: names of joints without position limits (URDF "continuous"
            joints, loaded as revolute angles); their limits read ±inf.
    """

    model: pin.Model
    data: pin.Data
    name: str
    source: str
    visual_model: object | None = None
    collision_model: object | None = None
    urdf_path: Path | None = None
    #: joints without position limits (URDF "continuous", loaded as revolute angles)
    unbounded_joints: tuple = ()

    def __post_init__(self) -> None:
        if self.model.nq != self.model.nv:
            raise UnsupportedModelError(
                f"{self.name}: nq = {self.model.nq} != nv = {self.model.nv}; rac handles fixed-base arms "
                "with revolute/prismatic joints only (no free-flyer or spherical joints). "
                "Lock such joints, or load with continuous_as_revolute=True for continuous joints."
            )
        if self.model.nv == 0:
            raise UnsupportedModelError(f"{self.name}: the model has no degrees of freedom")

    # -- basic facts -----------------------------------------------------------------
    @property
    def nq(self) -> int:
        """Number of joints n (= nv for the arms rac handles)."""
        return self.model.nq

    @property
    def joint_names(self) -> list[str]:
        """Names of the actuated joints, in model order (without 'universe')."""
        return [self.model.names[i] for i in range(1, self.model.njoints)]

    @property
    def bounded(self) -> np.ndarray:
        """Mask (n,) of joints with position limits (False for continuous joints)."""
        return np.array([name not in self.unbounded_joints for name in self.joint_names])

    @property
    def lower_limits(self) -> np.ndarray:
        """Lower joint position limits, shape (n,); -inf for continuous joints."""
        return np.where(self.bounded, np.array(self.model.lowerPositionLimit, dtype=float), -np.inf)

    @property
    def upper_limits(self) -> np.ndarray:
        """Upper joint position limits, shape (n,); +inf for continuous joints."""
        return np.where(self.bounded, np.array(self.model.upperPositionLimit, dtype=float), np.inf)

    @property
    def velocity_limits(self) -> np.ndarray:
        """|q̇_i| limits, shape (n,); +inf where the URDF gives none (its 0 means "not given")."""
        v = np.array(self.model.velocityLimit, dtype=float)
        return np.where(v > 0, v, np.inf)

    @property
    def effort_limits(self) -> np.ndarray:
        """|τ_i| limits, shape (n,); +inf where the URDF gives none (its 0 means "not given")."""
        e = np.array(self.model.effortLimit, dtype=float)
        return np.where(e > 0, e, np.inf)

    def frame_id(self, frame: str) -> int:
        """Index of a frame, or UnknownFrameError listing close names."""
        if not isinstance(frame, str) or not self.model.existFrame(frame):
            names = [f.name for f in self.model.frames]
            close = difflib.get_close_matches(str(frame), names, n=5)
            hint = f"; did you mean {', '.join(close)}?" if close else f"; frames: {', '.join(names)}"
            raise UnknownFrameError(f"{self.name} has no frame {frame!r}{hint}")
        return self.model.getFrameId(frame)

    def check_q(self, q, name: str = "q") -> np.ndarray:
        """Return q as a float vector of shape (n,), or raise ShapeError."""
        return as_vector(q, self.nq, name)

    def neutral(self) -> np.ndarray:
        """The neutral configuration, clipped into the joint limits, shape (n,)."""
        q = pin.neutral(self.model)
        return np.clip(q, self.lower_limits, self.upper_limits)  # unbounded: inf limits

    def random_configuration(self, rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
        """A configuration drawn uniformly inside the joint limits (shrunk by ``margin`` of the range)."""
        lo, hi = self.lower_limits, self.upper_limits
        lo = np.where(np.isfinite(lo), lo, -np.pi)
        hi = np.where(np.isfinite(hi), hi, np.pi)
        span = hi - lo
        return rng.uniform(lo + margin * span, hi - margin * span)

    # -- dynamics (true parameters of the model) ------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) (n, n), symmetric, from CRBA (copied out of ``data``)."""
        M = pin.crba(self.model, self.data, q)  # CRBA fills the upper triangle
        if not (M.flags.owndata and M.flags.c_contiguous):  # a view of data.M, or column-major: a C copy
            M = np.array(M, order="C")
        lower = self.__dict__.get("_lower")
        if lower is None:  # flat indices of the strict lower triangle and of its transpose
            r, c = np.tril_indices(self.nq, -1)
            lower = self.__dict__["_lower"] = (r * self.nq + c, c * self.nq + r)
        flat = M.reshape(-1)  # a view (C-contiguous)
        flat[lower[0]] = flat[lower[1]]
        return M

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, q̇) (n, n) with Ṁ - 2C skew-symmetric (the Christoffel form), a copy."""
        return pin.computeCoriolisMatrix(self.model, self.data, q, qd).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q) (n,) in N or N m."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """τ = M q̈ + C q̇ + g (n,), by RNEA."""
        return pin.rnea(self.model, self.data, q, qd, qdd).copy()

    def standard_parameters(self) -> np.ndarray:
        """Pinocchio's standard inertial parameters, 10 per joint body, shape (10 n,).

        Per body: m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz (inertia
        about the joint frame origin), the column order of Pinocchio's regressors.
        """
        return np.concatenate([self.model.inertias[i].toDynamicParameters() for i in range(1, self.model.njoints)])

    def summary(self) -> str:
        """A human-readable description of the model."""
        lines = [f"robot {self.name} ({self.source})", f"  joints n = {self.nq}:"]
        for i, jname in enumerate(self.joint_names):
            j = self.model.joints[i + 1]
            lines.append(
                f"    {i}: {jname:<24s} {j.shortname():<12s} [{self.lower_limits[i]: .4g}, {self.upper_limits[i]: .4g}]"
            )
        masses = [self.model.inertias[i].mass for i in range(1, self.model.njoints)]
        lines.append(f"  total mass: {sum(masses):.4g} kg")
        lines.append(f"  frames: {', '.join(f.name for f in self.model.frames if f.type == pin.FrameType.BODY)}")
        g = np.array(self.model.gravity.linear)
        lines.append(f"  gravity: {g}")
        return "\n".join(lines)
