"""The Pinocchio plant: forward dynamics (ABA) of a copy of the model, with its own, true parameters.

The plant is a separate copy of the model so that the controller's model is not
the plant by construction: it can carry a different payload, joint viscous
friction and an external disturbance torque.

    (M(q) + B) q̈ + C(q, q̇) q̇ + g(q) = sat(τ) - F_v q̇ + τ_dist(t, q, q̇)

with B = diag(armature) the rotor inertia and sat the optional torque limits
(:mod:`rac.sim.limits`: effort saturation at the URDF's effort limits, and in a sampled
loop a torque-rate limit).

A sampled loop advances the plant by ``substeps`` classical RK4 steps per period under τ held
(:meth:`PinocchioPlant.advance`). With the native core built, these sub-steps run in C++
(:mod:`rac.sim.native_plant`; ``backend``), with the same numbers as the Python path here, which
stays the reference and the fallback: for a disturbance that is a user's callable (one of
:mod:`rac.sim.disturbances` is data, and runs natively), a subclass that changes the dynamics, a
joint the core does not implement, or ``backend="python"``.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import pinocchio as pin

from .. import _checks as chk
from .._checks import as_vector
from ..errors import PlantOptionError, ShapeError
from ..robot import Robot
from ..robot.dynamics import RigidBodyDynamics
from ..robot.limits import TorqueLimiter, effort_limiter
from .disturbances import Disturbance
from .plant import Plant, rate_limited

BACKENDS = ("auto", "native", "python")

#: RK4 steps per control period of :meth:`PinocchioPlant.advance` by default. Measured on the 10 s
#: Panda run at 1 kHz (``rac simulate panda --rate 1000``) against 40 sub-steps: 1 step 9.1e-12 rad,
#: 2 steps 5.7e-13 rad, 4 and more round-off (2.5e-14 rad), e_rms and V equal to 7 digits; 2 keeps
#: RK4 stable for friction modes up to F_v / m ≈ 5600 /s at 1 ms. A ``substeps=`` you pass is kept
#: (a stiff plant, large friction on a light link, wants more).
DEFAULT_SUBSTEPS = 2


def payload_offset(com) -> np.ndarray:
    """The payload's centre-of-mass offset ``com`` (3,) in metres, checked (None: at the frame's origin).

    Raises:
        ShapeError: not three numbers.   ArgumentError: not finite.
    """
    if com is None:
        return np.zeros(3)
    c = chk.as_array(com, "payload_com")
    if c.shape != (3,):
        raise chk.bad("payload_com", com, "three numbers (x, y, z), m, in the payload frame", ShapeError)
    if not np.isfinite(c).all():
        raise chk.bad("payload_com", com, "finite (x, y, z), m")
    return c.astype(float)


def add_payload(model: pin.Model, robot: Robot, mass: float, frame: str | None, com=None) -> str:
    """Add a point mass (kg) to ``model`` (a copy of ``robot.model``) at ``com`` (3,), m, in the
    coordinates of ``frame`` (default: at the frame's origin).

    Returns the frame name used (default: the model's last frame).

    Raises:
        ArgumentError: the body would be left with non-positive mass, or ``com`` is not 3 numbers.
    """
    c = payload_offset(com)
    fname = frame or robot.model.frames[len(robot.model.frames) - 1].name
    fid = robot.frame_id(fname)
    frm = model.frames[fid]
    joint = frm.parentJoint
    # a point mass m at c (frame coordinates): Inertia(m, c, 0) about the frame, moved to the joint's frame
    added = frm.placement.act(pin.Inertia(float(mass), c, np.zeros((3, 3))))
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
        payload_com: the extra mass's position (3,), m, in ``payload_frame``'s coordinates
            (default: the frame's origin).
        friction: joint viscous friction coefficients F_v (n,) or a scalar (N m s/rad).
        disturbance: callable ``(t, q, qd) -> (n,)`` external torque (N m); one of
            :mod:`rac.sim.disturbances` (constant, sinusoidal, a series, their sum) is plain
            data, which the native sub-steps compute too.
        substeps: RK4 steps per period when a sampled loop advances the plant (>= 1; default
            :data:`DEFAULT_SUBSTEPS`, 2, chosen by measurement).
        armature: rotor inertia added to M's diagonal (n,) or scalar, kg m² (Pinocchio's
            ``model.armature``; URDF has no such field).
        torque_limits: saturate τ at the URDF's effort limits (True), at given limits
            (scalar or (n,), N m), or not (False, default).
        torque_rate_limit: in a sampled loop, limit |τ̇_i| (N m/s; libfranka: 1000), applied by
            :meth:`advance`; the continuous :func:`rac.simulate` refuses a plant with one, and
            its :meth:`acceleration` raises LimitError (:mod:`rac.sim.plant`).
        backend: ``"auto"`` (default: the native sub-steps when the core is built and
            describes this plant, else Python), ``"native"`` (warns with the reason when it
            falls back; NativeUnavailableError if the core is not built) or ``"python"``.
            :attr:`backend` says which runs, :attr:`backend_reason` why not native.

    After each :meth:`advance`, ``last_applied_torque`` (n,) is the torque the plant
    applied over the period. :meth:`rigid_body_dynamics` describes the plain plant (no
    limiter, no disturbance) for :func:`rac.simulate`'s fast path; :meth:`native_spec` the
    plant's sub-steps for the native ones.

    The native sub-steps read ``friction`` and ``substeps`` at each :meth:`advance` and the
    ``disturbance`` when it is assigned anew; the model's inertias and armature when they are
    built: at construction and at each :meth:`reset` (:func:`rac.simulate_sampled` calls it
    first). A change to ``model.inertias`` or ``model.armature`` in the middle of a run is
    therefore seen from the next :meth:`reset` on (use ``backend="python"`` for a plant whose
    inertias change as it runs).
    """

    def __init__(
        self,
        robot: Robot,
        payload_mass: float = 0.0,
        payload_frame: str | None = None,
        payload_com=None,
        friction=0.0,
        disturbance: Callable | None = None,
        substeps: int = DEFAULT_SUBSTEPS,
        armature=0.0,
        torque_limits=False,
        torque_rate_limit=None,
        backend: str = "auto",
    ):
        if not isinstance(robot, Robot):
            raise chk.bad("robot", robot, "a rac.Robot (rac.load_robot)")
        payload_mass = chk.finite(payload_mass, "payload_mass")
        if disturbance is not None:
            chk.callable_arg(disturbance, "disturbance", "(t, q, qd) -> (n,) torque")
        payload_com = payload_offset(payload_com)
        model = robot.model.copy()
        if payload_mass:
            add_payload(model, robot, payload_mass, payload_frame, payload_com)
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
        if isinstance(disturbance, Disturbance) and disturbance.n != n:
            raise chk.bad("disturbance", disturbance,
                          f"a disturbance on the plant's {n} joints (it has {disturbance.n})", ShapeError)
        if backend not in BACKENDS:
            raise chk.bad("backend", backend, "'auto', 'native' or 'python'")
        self._requested_backend = backend
        self._build_native(warn_stacklevel=3)

    # -- the native sub-steps (rac.sim.native_plant) ---------------------------------------
    def native_spec(self) -> dict | None:
        """The plant's sub-steps as plain data for a native backend, or None where they are not plain
        ABA with friction and a described disturbance (a user's callable, a subclass that overrides
        the dynamics or :meth:`advance`).

        Returns ``{"kind": "pinocchio_rk4", "model": the plant's pin.Model (payload, armature),
        "friction": (n,) (the plant's array itself), "substeps", "disturbance": its native_spec()
        or None}``; the torque limiter is not part of it (the plant applies it before the sub-steps,
        :attr:`limiter`)."""
        return self._native_spec_and_reason()[0]

    def _native_spec_and_reason(self) -> tuple[dict | None, str]:
        cls = type(self)
        if (cls.advance is not PinocchioPlant.advance or cls._acceleration is not PinocchioPlant._acceleration
                or cls.acceleration is not PinocchioPlant.acceleration):
            return None, f"{cls.__name__} overrides the plant's dynamics or advance(): they run in Python"
        d = self.disturbance
        dspec = None
        if d is not None:
            describe = getattr(d, "native_spec", None)
            dspec = describe() if describe is not None else None
            if dspec is None:
                return None, (f"the disturbance is a {type(d).__name__} (not one of rac.sim.disturbances): "
                              "the sub-steps run in Python")
        return {"kind": "pinocchio_rk4", "model": self.robot.model, "friction": self.friction,
                "substeps": self.substeps, "disturbance": dspec}, ""

    def _build_native(self, warn_stacklevel: int = 2) -> None:
        """(Re)build the native sub-steps from the plant as it is now (or say why not)."""
        self._native, self._native_disturbance = None, self.disturbance
        self.backend, self.backend_reason = "python", "the Python path was requested"
        name = self._requested_backend
        if name == "python":
            return
        from . import native_plant

        if name == "native" and not native_plant.native_available():
            from ..errors import NativeUnavailableError

            raise NativeUnavailableError(f"backend='native': {native_plant.native_unavailable_reason()}")
        spec, why = self._native_spec_and_reason()
        nat, reason = native_plant.build(spec, why)
        if nat is None:
            self.backend_reason = reason
            if name == "native":
                import warnings

                from ..errors import NativeFallbackWarning

                warnings.warn(f"native plant sub-steps not used: {reason}", NativeFallbackWarning,
                              stacklevel=warn_stacklevel)
            return
        self._native = nat
        self.backend, self.backend_reason = "native", ""

    def reset(self) -> None:
        """:meth:`Plant.reset`, and the native sub-steps re-read the model (inertias, armature)."""
        super().reset()
        if self._requested_backend != "python":
            self._build_native()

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
        self.last_applied_torque = tau = np.array(tau, dtype=float)
        nat = self._native
        if nat is not None:
            if self.disturbance is self._native_disturbance:
                return nat.advance(t, q, qd, tau, self.friction, dt, self.substeps)
            self._build_native()  # a new disturbance: described again (or the Python path)
            if self._native is not None:
                return self._native.advance(t, q, qd, tau, self.friction, dt, self.substeps)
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

    def mass_matrices(self, Q: np.ndarray) -> np.ndarray:
        """M(q) (N, n, n) at each row of ``Q`` (N, n): in one native call where the sub-steps run natively
        (the model they read at the last ``reset()``) and :meth:`mass_matrix` is this class's, else row by
        row (:meth:`Plant.mass_matrices`)."""
        nat = self._native
        if nat is None or type(self).mass_matrix is not PinocchioPlant.mass_matrix:
            return super().mass_matrices(Q)
        return nat.mass_matrices(Q)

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
