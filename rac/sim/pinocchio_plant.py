"""The Pinocchio plant: forward dynamics (ABA) of a copy of the model, with its own, true parameters.

The plant is a separate copy of the model so that the controller's model is not
the plant by construction: it can carry a different payload, joint viscous
friction and an external disturbance torque.

    M(q) q̈ + C(q, q̇) q̇ + g(q) = τ - F_v q̇ + τ_dist(t, q, q̇)
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import pinocchio as pin

from .. import _checks as chk
from .._checks import as_vector
from ..robot import Robot
from .plant import Plant


class PinocchioPlant(Plant):
    """A simulated arm integrated from Pinocchio's ABA (the :class:`~rac.sim.Plant` of rac's own).

    Args:
        robot: the robot whose model is copied (not shared with the controller).
        payload_mass: extra point mass (kg) at ``payload_frame`` (may be negative to
            remove mass, as long as the body stays physical).
        payload_frame: frame name of the extra mass (default: the last frame of the model).
        friction: joint viscous friction coefficients F_v (n,) or a scalar (N m s/rad).
        disturbance: callable ``(t, q, qd) -> (n,)`` external torque.
        substeps: RK4 steps per period when a sampled loop advances the plant (>= 1).
    """

    def __init__(
        self,
        robot: Robot,
        payload_mass: float = 0.0,
        payload_frame: str | None = None,
        friction=0.0,
        disturbance: Callable | None = None,
        substeps: int = 10,
    ):
        if not isinstance(robot, Robot):
            raise chk.bad("robot", robot, "a rac.Robot (rac.load_robot)")
        payload_mass = chk.finite(payload_mass, "payload_mass")
        if disturbance is not None:
            chk.callable_arg(disturbance, "disturbance", "(t, q, qd) -> (n,) torque")
        model = robot.model.copy()
        if payload_mass:
            fname = payload_frame or robot.model.frames[len(robot.model.frames) - 1].name
            fid = robot.frame_id(fname)
            frame = model.frames[fid]
            joint = frame.parentJoint
            added = frame.placement.act(pin.Inertia.FromSphere(float(payload_mass), 0.0))
            model.inertias[joint] = model.inertias[joint] + added
            if model.inertias[joint].mass <= 0:
                raise chk.bad("payload_mass", payload_mass, f"> -{model.inertias[joint].mass - payload_mass:.4g} kg: "
                              f"it leaves body {model.names[joint]} with non-positive mass")
        self.robot = Robot(model=model, data=model.createData(), name=robot.name + "-plant", source=robot.source,
                           urdf_path=robot.urdf_path, unbounded_joints=robot.unbounded_joints)
        n = robot.nq
        f = chk.as_array(friction, "friction")
        self.friction = np.full(n, chk.finite(f, "friction")) if f.ndim == 0 else as_vector(f, n, "friction")
        if (self.friction < 0).any():
            raise chk.bad("friction", friction, "finite and >= 0 (N m s/rad; a negative coefficient adds energy)")
        self.disturbance = disturbance
        self.n = n
        self.joint_names = self.robot.joint_names
        self.substeps = chk.integer(substeps, "substeps", 1)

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

    @property
    def lower_limits(self) -> np.ndarray:
        return self.robot.lower_limits

    @property
    def upper_limits(self) -> np.ndarray:
        return self.robot.upper_limits

    @property
    def velocity_limits(self) -> np.ndarray:
        v = np.array(self.robot.model.velocityLimit, dtype=float)
        return np.where(v > 0, v, np.inf)  # URDF 0 means "not given"

    @property
    def effort_limits(self) -> np.ndarray:
        e = np.array(self.robot.model.effortLimit, dtype=float)
        return np.where(e > 0, e, np.inf)

    def true_parameters(self, regressor) -> np.ndarray | None:
        """``regressor.parameters_of(self.robot)`` where the regressor has it (the true θ)."""
        f = getattr(regressor, "parameters_of", None)
        return None if f is None else np.asarray(f(self.robot), dtype=float)
