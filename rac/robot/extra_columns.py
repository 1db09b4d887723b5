"""Regressor columns for what real arms and MuJoCo plants have beyond the rigid bodies.

Per joint i (the controller's references v, a in place of q̇, q̈, as eq. (16) does for the
rigid bodies):

* rotor inertia (armature) b_i:  column a_i e_i           (τ_i += b_i q̈_i)
* viscous friction f_v,i:        column v_i e_i           (τ_i += f_v,i q̇_i)
* Coulomb friction f_c,i:        column tanh(v_i/ε) e_i   (τ_i += f_c,i tanh(q̇_i/ε), a smooth sign;
  ε = :data:`COULOMB_EPS` = 0.01 rad/s by default: 96 % of f_c at 0.02 rad/s)

:class:`ExtendedRegressor` composes them with the rigid-body regressor, Y = [Y_RBD | Y_extra],
and reduces the whole to a base set by the pivoted QR of :mod:`rac.robot.regressor` (the
first joint's armature is not separable from its link's inertia about the axis, for
instance: one base column then carries both). With v = q̇ and a = q̈,
Y θ = rnea(q, q̇, q̈) + B q̈ + F_v q̇ + F_c tanh(q̇/ε) (``tests/test_extra_columns.py``;
Pinocchio's ``computeJointTorqueRegressor`` ignores ``model.armature`` while ``rnea`` adds it,
so the regressor uses a model copy without armature and the armature column supplies it).
Viscous and Coulomb friction at v rather than q̇ keep the law's passivity: the difference
F_v s and F_c (tanh(q̇/ε) - tanh(v/ε)) is monotone in s = q̇ - v, dissipative.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from . import Robot
from .regressor import StandardRegressor, _pivoted_qr_columns

#: ε of the smooth Coulomb sign tanh(q̇/ε), rad/s (m/s for a prismatic joint)
COULOMB_EPS = 0.01

EXTRAS = ("armature", "viscous", "coulomb")


class ExtendedRegressor:
    """Y(q, q̇, v, a) = [Y_RBD | Y_extra] on a base set of the rigid-body and the extra parameters.

    Args:
        robot: the robot (its structure; the parameters are what is estimated).
        extras: which columns to add, a subset of :data:`EXTRAS`, 3 n columns at most.
        coulomb_eps: ε of tanh(v/ε) (> 0).
        base: True (default) for a base set over the whole, False for all 10 n + k n columns.
        n_samples, seed, tol: the base reduction's random states (as
            :func:`rac.robot.regressor.base_parameters`).

    Attributes:
        indices, dependent, K: base columns of the full layout (standard parameters then the
            extras, joint by joint), the others, and Y_full[:, dependent] = Y_full[:, indices] K.
        names: one name per base column.
    """

    def __init__(self, robot: Robot, extras=EXTRAS, coulomb_eps: float = COULOMB_EPS, base: bool = True,
                 n_samples: int = 40, seed: int = 0, tol: float = 1e-9):
        extras = tuple(extras)
        bad = [e for e in extras if e not in EXTRAS]
        if bad or len(set(extras)) != len(extras):
            raise ValueError(f"extras must be distinct names among {', '.join(EXTRAS)}, got {extras!r}")
        if not (np.isfinite(coulomb_eps) and coulomb_eps > 0):
            raise ValueError(f"coulomb_eps must be > 0 (rad/s), got {coulomb_eps}")
        self.robot, self.extras, self.coulomb_eps, self.base = robot, extras, float(coulomb_eps), bool(base)
        rigid = robot.model.copy()
        rigid.armature = np.zeros(robot.model.nv)  # the armature is a column here, not in the model
        self._standard = StandardRegressor(Robot(model=rigid, data=rigid.createData(), name=robot.name,
                                                 source=robot.source))
        n = robot.nq
        self.n_full = 10 * n + len(extras) * n
        bodies = [robot.model.names[i] for i in range(1, robot.model.njoints)]
        names = [f"{b}:{p}" for b in bodies for p in ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz",
                                                       "Iyz", "Izz")]
        names += [f"{robot.joint_names[i]}:{e}" for e in extras for i in range(n)]
        if self.base:
            rng = np.random.default_rng(seed)
            blocks = []
            for _ in range(n_samples):
                q = robot.random_configuration(rng)
                qd, v, a = rng.standard_normal((3, n))
                blocks.append(self.compute_full(q, qd, v, a))
            A = np.vstack(blocks)
            chosen = sorted(_pivoted_qr_columns(A, tol))
            self.indices = np.array(chosen, dtype=int)
            self.dependent = np.array([j for j in range(self.n_full) if j not in set(chosen)], dtype=int)
            if self.dependent.size:
                K, *_ = np.linalg.lstsq(A[:, self.indices], A[:, self.dependent], rcond=None)
                K[np.abs(K) < 1e-10] = 0.0
            else:
                K = np.zeros((len(chosen), 0))
            self.K = K
        else:
            self.indices, self.dependent = np.arange(self.n_full), np.zeros(0, dtype=int)
            self.K = np.zeros((self.n_full, 0))
        self.names = [names[j] for j in self.indices]

    @property
    def n_params(self) -> int:
        return len(self.indices)

    def compute_full(self, q: np.ndarray, qd: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """[Y_std | Y_extra] (n, 10 n + k n) before the base reduction."""
        cols = [self._standard(q, qd, v, a)]
        for e in self.extras:
            x = a if e == "armature" else v if e == "viscous" else np.tanh(v / self.coulomb_eps)
            cols.append(np.diag(x))
        return np.hstack(cols)

    def compute(self, q: np.ndarray, qd: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Y (n, p) with Y θ = M a + C(q, q̇) v + g + B a + F_v v + F_c tanh(v/ε) (eq. (16) and the extras)."""
        return self.compute_full(q, qd, v, a)[:, self.indices]

    def full_parameters(self, robot: Robot, armature=0.0, viscous=0.0, coulomb=0.0) -> np.ndarray:
        """The full parameter vector (10 n + k n,): ``robot``'s standard parameters, then the extras."""
        n = robot.nq
        vals = {"armature": armature, "viscous": viscous, "coulomb": coulomb}
        parts = [robot.standard_parameters()]
        parts += [np.broadcast_to(np.asarray(vals[e], dtype=float), (n,)) for e in self.extras]
        return np.concatenate(parts)

    def from_full(self, theta_full: np.ndarray) -> np.ndarray:
        """β = θ[indices] + K θ[dependent] (p,)."""
        return theta_full[self.indices] + self.K @ theta_full[self.dependent]

    def parameters_of(self, robot: Robot, armature=None, viscous=0.0, coulomb=0.0) -> np.ndarray:
        """β (p,) of a model of this structure with these extras (armature default: ``robot.model.armature``)."""
        arm = np.asarray(robot.model.armature, dtype=float) if armature is None else armature
        return self.from_full(self.full_parameters(robot, arm, viscous, coulomb))

    def parameters_of_plant(self, plant) -> np.ndarray:
        """β (p,) of a plant: its rigid bodies (payload included), ``armature``, viscous ``damping``
        (MuJoCo) or ``friction`` (the Pinocchio plant's viscous), Coulomb ``friction`` (MuJoCo)."""
        robot = getattr(plant, "reference", plant).robot
        arm = np.asarray(getattr(plant, "armature", 0.0), dtype=float)
        if hasattr(plant, "damping"):  # the MuJoCo plant: damping viscous, friction Coulomb (frictionloss)
            visc, coul = plant.damping, plant.friction
        else:
            visc, coul = getattr(plant, "friction", 0.0), 0.0
        return self.from_full(self.full_parameters(robot, arm, visc, coul))


def rnea_with_extras(model: pin.Model, data: pin.Data, q, qd, qdd, viscous=0.0, coulomb=0.0,
                     eps: float = COULOMB_EPS) -> np.ndarray:
    """rnea(q, q̇, q̈) (armature included by Pinocchio) + F_v q̇ + F_c tanh(q̇/ε): the torque the extended
    regressor reproduces (n,)."""
    return np.array(pin.rnea(model, data, q, qd, qdd)) + viscous * qd + coulomb * np.tanh(qd / eps)
