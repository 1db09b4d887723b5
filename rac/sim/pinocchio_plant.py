"""The Pinocchio plant: forward dynamics (ABA) of a copy of the model, with its own, true parameters.

The plant is a separate copy of the model so that the controller's model is not
the plant by construction: it can carry a different payload, joint viscous
friction and an external disturbance torque.

    (M(q) + B) q̈ + C(q, q̇) q̇ + g(q) = sat(τ) - F_v q̇ + τ_dist(t, q, q̇)

with B = diag(armature) the rotor inertia and sat the optional torque limits
(:mod:`rac.sim.limits`: effort saturation at the URDF's effort limits, and in a sampled
loop a torque-rate limit).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import pinocchio as pin

from .. import _checks as chk
from .._checks import as_vector
from ..errors import PlantOptionError
from ..robot import Robot
from ..robot.dynamics import RigidBodyDynamics
from ..robot.limits import TorqueLimiter, effort_limiter
from .plant import Plant, rate_limited


def add_payload(model: pin.Model, robot: Robot, mass: float, frame: str | None) -> str:
    """Add a point mass (kg) at the origin of ``frame`` to ``model`` (a copy of ``robot.model``).

    Returns the frame name used (default: the model's last frame).

    Raises:
        ArgumentError: the body would be left with non-positive mass.
    """
    fname = frame or robot.model.frames[len(robot.model.frames) - 1].name
    fid = robot.frame_id(fname)
    frm = model.frames[fid]
    joint = frm.parentJoint
    added = frm.placement.act(pin.Inertia.FromSphere(float(mass), 0.0))
    model.inertias[joint] = model.inertias[joint] + added
    if model.inertias[joint].mass <= 0:
        raise chk.bad("payload_mass", mass, f"> -{model.inertias[joint].mass - mass:.4g} kg: "
                      f"it leaves body {model.names[joint]} with non-positive mass")
    return fname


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
        armature: rotor inertia added to M's diagonal (n,) or scalar, kg m² (Pinocchio's
            ``model.armature``; URDF has no such field).
        torque_limits: saturate τ at the URDF's effort limits (True), at given limits
            (scalar or (n,), N m), or not (False, default).
        torque_rate_limit: in a sampled loop, limit |τ̇_i| (N m/s; libfranka: 1000), applied by
            :meth:`advance`; the continuous :func:`rac.simulate` refuses a plant with one, and
            its :meth:`acceleration` raises LimitError (:mod:`rac.sim.plant`).

    After each :meth:`advance`, ``last_applied_torque`` (n,) is the torque the plant
    applied over the period. :meth:`rigid_body_dynamics` describes the plain plant (no
    limiter, no disturbance) for :func:`rac.simulate`'s fast path.
    """

    def __init__(
        self,
        robot: Robot,
        payload_mass: float = 0.0,
        payload_frame: str | None = None,
        friction=0.0,
        disturbance: Callable | None = None,
        substeps: int = 10,
        armature=0.0,
        torque_limits=False,
        torque_rate_limit=None,
    ):
        if not isinstance(robot, Robot):
            raise chk.bad("robot", robot, "a rac.Robot (rac.load_robot)")
        payload_mass = chk.finite(payload_mass, "payload_mass")
        if disturbance is not None:
            chk.callable_arg(disturbance, "disturbance", "(t, q, qd) -> (n,) torque")
        model = robot.model.copy()
        if payload_mass:
            add_payload(model, robot, payload_mass, payload_frame)
        arm = np.asarray(armature, dtype=float)
        arm = np.full(robot.nq, float(arm)) if arm.ndim == 0 else as_vector(arm, robot.nq, "armature")
        if (arm < 0).any() or not np.isfinite(arm).all():
            raise PlantOptionError(f"armature must be finite and >= 0, got {arm}")
        model.armature = arm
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
        self.armature = arm
        self.limiter: TorqueLimiter | None = effort_limiter(n, torque_limits, self.effort_limits, torque_rate_limit)
        self.last_applied_torque: np.ndarray | None = None

    @property
    def model(self) -> pin.Model:
        return self.robot.model

    def acceleration(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ (n,) by ABA under τ (effort-saturated if enabled), friction and disturbance.

        Raises:
            LimitError: the plant has a torque-rate limit, which acts only across the periods of
                :meth:`advance` (see :mod:`rac.sim.plant`).
        """
        if self.limiter is not None:
            if self.limiter.rate is not None:
                raise rate_limited(self)
            tau = self.limiter.saturate(tau)
        return self._acceleration(t, q, qd, tau)

    def advance(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(q, q̇) at t + dt under τ held (after the torque limits): ``substeps`` RK4 steps."""
        from .integrate import rk4_steps

        if self.limiter is not None:
            tau = self.limiter.apply(tau, dt)
        self.last_applied_torque = np.array(tau, dtype=float)
        n = self.n

        def f(s, z):
            return np.concatenate([z[n:], self._acceleration(s, z[:n], z[n:], tau)])

        z = rk4_steps(f, t, np.concatenate([q, qd]), t + dt, self.substeps)
        return z[:n], z[n:]

    def rigid_body_dynamics(self) -> RigidBodyDynamics | None:
        """q̈ = ABA(model, q, q̇, τ − f q̇) as plain data (the plant's model, data and friction, not
        copies: a change to them shows in its ``fingerprint``), or None with a torque limiter or a
        disturbance, or in a subclass that overrides the dynamics (:meth:`acceleration` or
        ``_acceleration``): :func:`rac.simulate` then calls :meth:`acceleration`."""
        cls = type(self)
        if (self.limiter is not None or self.disturbance is not None
                or cls.acceleration is not PinocchioPlant.acceleration
                or cls._acceleration is not PinocchioPlant._acceleration):
            return None
        return RigidBodyDynamics(self.robot.model, self.robot.data, self.friction)

    def _acceleration(self, t, q, qd, tau):
        u = tau - self.friction * qd
        if self.disturbance is not None:
            u = u + as_vector(self.disturbance(t, q, qd), self.n, "disturbance torque")
        return pin.aba(self.robot.model, self.robot.data, q, qd, u).copy()

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """True M(q) (n, n)."""
        return self.robot.mass_matrix(q)

    def true_parameters(self, regressor) -> np.ndarray | None:
        """``regressor.parameters_of(self.robot)`` where the regressor has it (the true θ).

        None with armature: rotor inertia is not among the rigid-body parameters, unless the regressor
        has those columns (``parameters_of_plant``, :class:`rac.robot.extra_columns.ExtendedRegressor`).
        """
        g = getattr(regressor, "parameters_of_plant", None)
        if g is not None:
            return np.asarray(g(self), dtype=float)
        if self.armature.any():
            return None
        f = getattr(regressor, "parameters_of", None)
        return None if f is None else np.asarray(f(self.robot), dtype=float)
