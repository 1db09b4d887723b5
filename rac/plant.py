"""The simulated arm: Pinocchio forward dynamics (ABA) with its own, true parameters.

The plant is a separate copy of the model so that the controller's model is not
the plant by construction: it can carry a different payload, joint viscous
friction and an external disturbance torque.

    M(q) q̈ + C(q, q̇) q̇ + g(q) = τ - F_v q̇ + τ_dist(t, q, q̇)
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import pinocchio as pin

from ._checks import as_vector
from .robot import Robot


class Plant:
    """A simulated arm.

    Args:
        robot: the robot whose model is copied (not shared with the controller).
        payload_mass: extra point mass (kg) at ``payload_frame`` (may be negative to
            remove mass, as long as the body stays physical).
        payload_frame: frame name of the extra mass (default: the last frame of the model).
        friction: joint viscous friction coefficients F_v (n,) or a scalar (N m s/rad).
        disturbance: callable ``(t, q, qd) -> (n,)`` external torque.
    """

    def __init__(
        self,
        robot: Robot,
        payload_mass: float = 0.0,
        payload_frame: str | None = None,
        friction=0.0,
        disturbance: Callable | None = None,
    ):
        model = robot.model.copy()
        if payload_mass:
            fname = payload_frame or robot.model.frames[len(robot.model.frames) - 1].name
            fid = robot.frame_id(fname)
            frame = model.frames[fid]
            joint = frame.parentJoint
            added = frame.placement.act(pin.Inertia.FromSphere(float(payload_mass), 0.0))
            model.inertias[joint] = model.inertias[joint] + added
            if model.inertias[joint].mass <= 0:
                raise ValueError(f"payload {payload_mass} kg leaves body {model.names[joint]} with non-positive mass")
        self.robot = Robot(model=model, data=model.createData(), name=robot.name + "-plant", source=robot.source,
                           urdf_path=robot.urdf_path, unbounded_joints=robot.unbounded_joints)
        n = robot.nq
        f = np.asarray(friction, dtype=float)
        self.friction = np.full(n, float(f)) if f.ndim == 0 else as_vector(f, n, "friction")
        self.disturbance = disturbance
        self.n = n

    @property
    def model(self) -> pin.Model:
        return self.robot.model

    def acceleration(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ (n,) by ABA under τ, friction and disturbance."""
        u = tau - self.friction * qd
        if self.disturbance is not None:
            u = u + as_vector(self.disturbance(t, q, qd), self.n, "disturbance torque")
        return pin.aba(self.robot.model, self.robot.data, q, qd, u).copy()

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """True M(q) (n, n)."""
        return self.robot.mass_matrix(q)
