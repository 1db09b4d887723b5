"""A plant's forward dynamics as plain data: what a fast path may compute in its place.

:class:`RigidBodyDynamics` states exactly what a plant's q̈ is when it is nothing but
Pinocchio's articulated-body algorithm on a model with viscous joint friction:

    q̈ = ABA(model, q, q̇, τ − f ⊙ q̇)          (rotor inertia in ``model.armature``)

A plant returns one from :meth:`rac.sim.Plant.rigid_body_dynamics` only when that is
all its :meth:`~rac.sim.Plant.acceleration` does (no torque limiter, no disturbance,
no subclass override). The simulators then bind the acceleration once
(:meth:`RigidBodyDynamics.acceleration_function`) and offer the description to the
controller's optional fused right-hand side (:meth:`rac.controllers.Controller.closed_loop_rhs`),
which may compute the closed loop natively; the fallback is always the plant's
own ``acceleration``. :meth:`RigidBodyDynamics.fingerprint` lets a driver refuse a
plant whose parameters change under a fast path that read them once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pinocchio as pin


def inertia_rows(model: pin.Model) -> np.ndarray:
    """(n, 10) per joint body: mass (kg), lever c (3, m) and the rotational inertia about the centre of
    mass as Pinocchio's Symmetric3 stores it (xx, yx, yy, zx, zy, zz), kg m²."""
    rows = []
    for i in range(1, model.njoints):
        Y = model.inertias[i]
        inertia = np.asarray(Y.inertia)
        rows.append([Y.mass, *np.asarray(Y.lever), inertia[0, 0], inertia[1, 0], inertia[1, 1], inertia[2, 0],
                     inertia[2, 1], inertia[2, 2]])
    return np.array(rows, dtype=float).reshape(-1, 10)


@dataclass(frozen=True)
class RigidBodyDynamics:
    """q̈ = ABA(model, q, q̇, τ − friction ⊙ q̇), the rotor inertia in ``model.armature``.

    Attributes:
        model: the plant's true Pinocchio model (payload included), fixed base, nq = nv = n.
        data: a ``pin.Data`` of ``model`` that the acceleration function may overwrite.
        friction: viscous joint friction f (n,), N m s/rad (or N s/m), >= 0.
    """

    model: pin.Model
    data: pin.Data
    friction: np.ndarray

    @property
    def n(self) -> int:
        return int(self.model.nv)

    @property
    def armature(self) -> np.ndarray:
        """Rotor inertia (n,), kg m², added to M's diagonal (``model.armature``)."""
        return np.asarray(self.model.armature, dtype=float)

    def acceleration_function(self) -> Callable[[float, np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
        """``(t, q, qd, tau) -> q̈`` (n,), bound once. The array may be a buffer that the next call
        overwrites: copy it (the simulators' right-hand side concatenates it at once)."""
        aba, model, data, friction = pin.aba, self.model, self.data, np.asarray(self.friction, dtype=float)
        if not friction.any():  # τ − 0 q̇ is τ
            return lambda t, q, qd, tau: aba(model, data, q, qd, tau)
        return lambda t, q, qd, tau: aba(model, data, q, qd, tau - friction * qd)

    def fingerprint(self) -> bytes:
        """The parameters as they are now (friction, armature, every body's inertia), as bytes: equal
        before and after a run unless something changed them."""
        return (np.asarray(self.friction, dtype=float).tobytes() + self.armature.tobytes()
                + inertia_rows(self.model).tobytes())
