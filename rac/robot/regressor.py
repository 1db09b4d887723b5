"""The dynamic regressor Y(q, q̇, v, a) of eq. (15), eq. (16), eq. (17), and base parameters.

Y θ = M(q) a + C(q, q̇) v + g(q)                                   (eq. (16))

with C the Christoffel-symbol Coriolis matrix, for which Ṁ - 2C is skew-symmetric
(property P2, eq. (14)) and which Pinocchio's ``computeCoriolisMatrix`` returns.

**The mixed term from Pinocchio.** ``computeJointTorqueRegressor(q, x, a)`` gives
the regressor of M a + C(q, x) x + g, with the *same* vector x in both slots of C.
For the Christoffel form, h(x, y) := C(q, x) y is bilinear and symmetric in
(x, y), so with x = (q̇ + v)/2 and y = (q̇ - v)/2,

    h(x, x) - h(y, y) = h(x + y, x - y) = C(q, q̇) v   exactly.

Hence Y(q, q̇, v, a) = Y_g(q, x, a) - Y_0(q, y, 0), where Y_0 comes from a copy of
the model without gravity (two regressor calls, no finite differences).

**Base parameters.** The 10 standard parameters per body (Pinocchio's order:
m, mc, I at the joint frame) are not all identifiable. :func:`base_parameters`
samples the regressor at random states and selects a maximal set of independent
columns by QR with column pivoting; the others are combinations of them,
Y_dep = Y_base K, so Y θ_std = Y_base β with β = θ_base + K θ_dep.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from . import Robot

_PARAM_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


class StandardRegressor:
    """Y(q, q̇, v, a) (n, 10 n) on Pinocchio's standard parameters (eq. (16)), by two calls.

    Owns the gravity-free copy of the robot's model that the second call needs (see
    the module docstring); nothing else in rac uses it.
    """

    def __init__(self, robot: Robot):
        self.model, self.data = robot.model, robot.data
        self.model_no_gravity = robot.model.copy()
        self.model_no_gravity.gravity = pin.Motion.Zero()
        self.data_no_gravity = self.model_no_gravity.createData()
        self._zero = np.zeros(robot.nq)
        self._half = np.full(robot.nq, 0.5)

    def __call__(self, q: np.ndarray, qd: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        y = (qd - v) * self._half  # (q̇ - v) / 2
        x = qd - y  # (q̇ + v) / 2
        Yg = pin.computeJointTorqueRegressor(self.model, self.data, q, x, a)
        Y0 = pin.computeJointTorqueRegressor(self.model_no_gravity, self.data_no_gravity, q, y, self._zero)
        return Yg - Y0  # a new array: safe even where Pinocchio returns a buffer owned by data


def standard_regressor(robot: Robot, q: np.ndarray, qd: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Y(q, q̇, v, a) (n, 10 n) on Pinocchio's standard parameters (eq. (16)), one-off.

    Y @ robot.standard_parameters() equals M(q) a + C(q, q̇) v + g(q). Builds a
    :class:`StandardRegressor` each call: in a loop, make one and call it.
    """
    return StandardRegressor(robot)(q, qd, v, a)


def _pivoted_qr_columns(A: np.ndarray, tol: float) -> list[int]:
    """Indices of a maximal set of independent columns (modified Gram-Schmidt, column pivoting)."""
    R = A.copy()
    norms0 = np.linalg.norm(R, axis=0)
    scale = max(norms0.max(), 1.0)
    chosen: list[int] = []
    remaining = list(range(A.shape[1]))
    while remaining:
        norms = np.linalg.norm(R[:, remaining], axis=0)
        k = int(np.argmax(norms))
        if norms[k] <= tol * scale:
            break
        j = remaining.pop(k)
        qv = R[:, j] / norms[k]
        chosen.append(j)
        R[:, remaining] -= np.outer(qv, qv @ R[:, remaining])
    return chosen


@dataclass
class BaseParameters:
    """An identifiable base-parameter set of a robot.

    Attributes:
        indices: standard-parameter columns kept as base columns (nb,).
        dependent: the other columns (nd,).
        K: (nb, nd) with Y_std[:, dependent] = Y_std[:, indices] @ K.
        body_names: the joint (body) names, in model order.
    """

    indices: np.ndarray
    dependent: np.ndarray
    K: np.ndarray
    body_names: list

    @property
    def names(self) -> list:
        """A readable name of each base column (body:parameter)."""
        return [self._std_name(j) for j in self.indices]

    @property
    def n_base(self) -> int:
        return len(self.indices)

    def from_standard(self, theta_std: np.ndarray) -> np.ndarray:
        """β = θ_std[indices] + K θ_std[dependent] (nb,)."""
        return theta_std[self.indices] + self.K @ theta_std[self.dependent]

    def to_standard(self, beta: np.ndarray) -> np.ndarray:
        """The map back: a standard parameter vector (10 n,) whose base parameters are β.

        It puts β on the base columns and zeros elsewhere, so Y_std θ_std = Y_base β.
        (The standard parameters are not unique: any θ_std with the same β gives the
        same torques.)
        """
        n_std = len(self.body_names) * 10
        th = np.zeros(n_std)
        th[self.indices] = beta
        return th

    def describe(self) -> list[str]:
        """Each base parameter as a linear combination of standard ones, as text."""
        out = []
        for i, name in enumerate(self.names):
            terms = [name]
            for j, d in enumerate(self.dependent):
                c = self.K[i, j]
                if abs(c) > 1e-9:
                    terms.append(f"{c:+.6g}*{self._std_name(d)}")
            out.append(" ".join(terms))
        return out

    def _std_name(self, col: int) -> str:
        return self.body_names[col // 10] + ":" + _PARAM_NAMES[col % 10]


def base_parameters(
    robot: Robot,
    n_samples: int = 40,
    seed: int = 0,
    tol: float = 1e-9,
    assume_zero: str | np.ndarray | None = None,
) -> BaseParameters:
    """Find an identifiable base set by pivoted QR on sampled regressors.

    Args:
        robot: the robot.
        n_samples: number of random states (q in the joint limits; q̇, v, a standard normal).
        seed: random seed (the result is deterministic for a seed).
        tol: relative column-norm threshold for independence.
        assume_zero: standard parameters known to be zero, which are then not estimated:
            None (default, a general rigid-body model), ``"model"`` (every parameter that
            is exactly zero in the URDF, e.g. centres of mass on the link axes by design),
            or a boolean mask of shape (10 n,).

    For the RPR arm, the general model has 7 base parameters (the two links' lateral
    first moments m c_y are identifiable in general); with ``assume_zero="model"``
    (the paper's assumption of centres on the link axes) it has exactly the paper's 5.
    """
    rng = np.random.default_rng(seed)
    n = robot.nq
    n_std = 10 * n
    if assume_zero is None:
        known = np.zeros(n_std, dtype=bool)
    elif isinstance(assume_zero, str):
        if assume_zero != "model":
            raise ValueError(f"assume_zero must be None, 'model' or a mask, got {assume_zero!r}")
        known = robot.standard_parameters() == 0.0
    else:
        known = np.asarray(assume_zero, dtype=bool)
        if known.shape != (n_std,):
            raise ValueError(f"assume_zero mask must have shape ({n_std},), got {known.shape}")
    free = np.flatnonzero(~known)
    blocks = []
    Ystd = StandardRegressor(robot)
    for _ in range(n_samples):
        q = robot.random_configuration(rng)
        qd, v, a = rng.standard_normal((3, n))
        blocks.append(Ystd(q, qd, v, a))
    W = np.vstack(blocks)[:, free]
    chosen_local = set(_pivoted_qr_columns(W, tol))
    idx_local = np.array(sorted(chosen_local), dtype=int)
    dep_local = np.array([j for j in range(W.shape[1]) if j not in chosen_local], dtype=int)
    Wb = W[:, idx_local]
    if dep_local.size:
        K, *_ = np.linalg.lstsq(Wb, W[:, dep_local], rcond=None)
        K[np.abs(K) < 1e-10] = 0.0
    else:
        K = np.zeros((idx_local.size, 0))
    bodies = [robot.model.names[i] for i in range(1, robot.model.njoints)]
    return BaseParameters(indices=free[idx_local], dependent=free[dep_local], K=K, body_names=bodies)


class PinocchioRegressor:
    """Y(q, q̇, v, a) for any robot, on its base parameters (or the standard ones).

    Args:
        robot: the robot (its model's structure; the parameters are what is estimated).
        base: True for the identifiable base set (default), False for all 10 n standard parameters.
        base_params: a precomputed :class:`BaseParameters` (else computed here).
        transform: optional (nb, p) matrix T mapping a user parameterisation θ (p,) to the
            base one, β = T θ; the regressor then returns Y_base T (for instance the
            paper's five RPR parameters, see rac.robot.rpr.paper_transform).
    """

    def __init__(self, robot: Robot, base: bool = True, base_params: BaseParameters | None = None,
                 transform: np.ndarray | None = None):
        self.robot = robot
        self.base = base
        self.base_params = (base_params or base_parameters(robot)) if base else None
        self.transform = None if transform is None else np.asarray(transform, dtype=float)
        self._standard = StandardRegressor(robot)

    @property
    def n_params(self) -> int:
        if self.transform is not None:
            return self.transform.shape[1]
        return self.base_params.n_base if self.base else 10 * self.robot.nq

    def compute(self, q: np.ndarray, qd: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Y (n, p) with Y θ = M a + C(q, q̇) v + g (eq. (16))."""
        Y = self._standard(q, qd, v, a)
        if self.base:
            Y = Y[:, self.base_params.indices]
        if self.transform is not None:
            Y = Y @ self.transform
        return Y

    def compute_standard(self, q: np.ndarray, qd: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Y_std (n, 10 n) on the standard parameters, without selecting columns (the hot path).

        Y = Y_std E with E = :meth:`standard_embedding`; the controller's fast path keeps θ̂
        as E θ̂ (zeros off the base columns) instead of copying Y's columns.
        """
        return self._standard(q, qd, v, a)

    def standard_embedding(self) -> np.ndarray:
        """E (10 n, p) with Y = Y_std E: a column selection for base parameters, E_base T with
        a transform, the identity for standard parameters (a new array)."""
        n_std = 10 * self.robot.nq
        if self.base:
            E = np.zeros((n_std, self.base_params.n_base))
            E[self.base_params.indices, np.arange(self.base_params.n_base)] = 1.0
        else:
            E = np.eye(n_std)
        if self.transform is not None:
            E = E @ self.transform
        return E

    def native_spec(self, robot: Robot | None = None) -> dict:
        """This regressor as plain data for a native backend, which forms Y from the model's standard
        regressor: ``{"kind": "standard_embedding", "embedding": E (10 n, p)}`` with Y = Y_std E.

        Raises:
            ValueError: ``robot`` (the controller's) has another number of joints than this regressor's.
        """
        if robot is not None and robot.model.nv != self.robot.model.nv:
            raise ValueError("the regressor was built for another robot")
        return {"kind": "standard_embedding", "embedding": self.standard_embedding()}

    def parameters_of(self, robot: Robot) -> np.ndarray:
        """The parameter vector (p,) of a model of the same structure (e.g. the true plant)."""
        th = robot.standard_parameters()
        if self.base:
            th = self.base_params.from_standard(th)
        if self.transform is not None:
            th = np.linalg.lstsq(self.transform, th, rcond=None)[0]
        return th
