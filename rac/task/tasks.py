"""End-effector tasks: the kinematic map K(q), its Jacobian J(q) and J̇(q, q̇).

A task turns the measured joint state into what the redundancy resolution of
section 2 needs (eq. (1), eq. (2), eq. (8)): the task value x = K(q), J = ∂K/∂q (m, n),
J̇ (m, n), the error e = x - x_d (eq. (8)) and its time derivative ė.

Three tasks are provided, all of one frame of the robot:

* :class:`PlanarPosition`: (x, y) of the frame in the world, m = 2 (the paper's task).
* :class:`Position`: (x, y, z), m = 3.
* :class:`Pose`: position and orientation, m = 6. The orientation error is the
  world-frame rotation vector e_R = log(R R_dᵀ) (SO(3) log), the task velocity is
  the twist (ṗ, ω) in world axes, and ė_R is the exact derivative of e_R.

Jacobians are taken in Pinocchio's LOCAL_WORLD_ALIGNED convention (world axes,
origin at the frame), so J q̇ is (ṗ, ω) in the world.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .._checks import as_vector
from ..errors import ArgumentError, NotRedundantError, ShapeError
from ..robot import Robot


@dataclass
class TaskState:
    """Kinematics of a task at one state (arrays are owned by this object).

    Attributes:
        x: task value K(q): (m,) for position tasks; for Pose, (3,) position (the
            rotation is in ``rotation``).
        J: task Jacobian (m, n).
        Jdot: its time derivative (m, n) along q̇.
        xdot: task velocity J q̇ (m,).
        rotation: the frame's rotation matrix (3, 3) (Pose only, else None).
    """

    x: np.ndarray
    J: np.ndarray
    Jdot: np.ndarray
    xdot: np.ndarray
    rotation: np.ndarray | None = None


class Task:
    """Base class. Subclasses set ``dim`` and the rows of the frame Jacobian they use.

    Args:
        robot: the robot.
        frame: name of the controlled frame (for example ``"ee"`` or ``"panda_hand_tcp"``).

    Raises:
        UnknownFrameError: the frame is not in the model.
        NotRedundantError: the task dimension m is not below the number of joints n.
    """

    dim: int = 0
    _rows: slice = slice(0, 0)

    def __init__(self, robot: Robot, frame: str):
        if not isinstance(robot, Robot):
            raise ArgumentError(f"robot must be a rac.Robot (rac.load_robot), got {type(robot).__name__}")
        self.robot = robot
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        n = robot.nq
        if self.dim >= n:
            raise NotRedundantError(
                f"{type(self).__name__} has dimension m = {self.dim} but {robot.name} has n = {n} joints: "
                f"the arm is not redundant for this task (need m < n)"
            )
        self.n = n
        self.r = n - self.dim  # degree of redundancy r = n - m

    def _frame_kinematics(self, q: np.ndarray, qd: np.ndarray):
        m, d, f = self.robot.model, self.robot.data, self.frame_id
        pin.computeJointJacobiansTimeVariation(m, d, q, qd)  # also does FK and the joint Jacobians
        M = pin.updateFramePlacement(m, d, f)  # a view of data.oMf[f]
        J6 = pin.getFrameJacobian(m, d, f, pin.LOCAL_WORLD_ALIGNED)
        dJ6 = pin.getFrameJacobianTimeVariation(m, d, f, pin.LOCAL_WORLD_ALIGNED)
        return M, J6, dJ6

    def evaluate(self, q: np.ndarray, qd: np.ndarray) -> TaskState:
        """K(q), J(q), J̇(q, q̇) and J q̇ (eq. (1), eq. (2)). ``q``, ``qd``: (n,)."""
        M, J6, dJ6 = self._frame_kinematics(q, qd)
        # getFrameJacobian* return new arrays (not buffers of data): views are safe
        J = J6[self._rows]
        # but the placement M is a view into data.oMf: copy it
        return TaskState(x=M.translation[self._rows].copy(), J=J, Jdot=dJ6[self._rows], xdot=J @ qd)

    def error(self, state: TaskState, x_d) -> np.ndarray:
        """e = K(q) - x_d (eq. (8)), shape (m,)."""
        return state.x - x_d

    def error_rate(self, state: TaskState, x_d, xd_dot: np.ndarray) -> np.ndarray:
        """ė = J q̇ - ẋ_d, shape (m,)."""
        return state.xdot - xd_dot

    def check_target(self, x_d, xd_dot, xd_ddot):
        """Validate one sample of the desired path; returns it as arrays."""
        m = self.dim
        return (as_vector(x_d, m, "x_d"), as_vector(xd_dot, m, "xd_dot"), as_vector(xd_ddot, m, "xd_ddot"))

    def native_spec(self) -> dict | None:
        """This task as plain data, for a backend that implements the built-in tasks itself (the
        adaptive law's Python hot path and native core), or None when a subclass changes the
        kinematics (``evaluate``, ``error``, ``error_rate``, ``_frame_kinematics``; a Pose's
        ``_split`` too), which only its own methods know.

        Returns:
            ``{"kind": "rows" | "pose", "frame_id": int, "frame_parent_joint": int,
            "frame_placement": (4, 4) homogeneous placement of the frame in that joint,
            "rows": the rows (ints) of the frame's world-aligned Jacobian the task uses}``.
        """
        base = Pose if isinstance(self, Pose) else Task
        names = ("evaluate", "error", "error_rate", "_frame_kinematics") + (("_split",) if base is Pose else ())
        cls = type(self)
        if any(getattr(cls, k) is not getattr(base, k) for k in names):
            return None
        frame = self.robot.model.frames[self.frame_id]
        return {"kind": "pose" if base is Pose else "rows", "frame_id": int(self.frame_id),
                "frame_parent_joint": int(frame.parentJoint), "frame_placement": np.array(frame.placement.homogeneous),
                "rows": tuple(int(i) for i in np.arange(6)[self._rows])}

    def value(self, q: np.ndarray):
        """K(q) only (a copy)."""
        m, d = self.robot.model, self.robot.data
        pin.framesForwardKinematics(m, d, q)
        return np.array(d.oMf[self.frame_id].translation[self._rows])


class PlanarPosition(Task):
    """(x, y) of a frame in the world plane, m = 2: the paper's task (section 6)."""

    dim = 2
    _rows = slice(0, 2)


class Position(Task):
    """(x, y, z) of a frame in the world, m = 3."""

    dim = 3
    _rows = slice(0, 3)


class Pose(Task):
    """Position and orientation of a frame, m = 6.

    The desired pose x_d is a ``pinocchio.SE3`` (or a tuple (p (3,), R (3, 3)));
    the desired velocity is the world twist ẋ_d = (ṗ_d, ω_d) (6,) and ẍ_d its
    derivative (6,). The error is

    .. math:: e = \\begin{bmatrix} p - p_d \\\\ \\log(R R_d^T) \\end{bmatrix},

    the rotation part expressed in world axes. With E = R R_dᵀ, Ė = E [Eᵀω - ω_d]×,
    so ė_R = Jlog3(E) (Eᵀ ω - ω_d) exactly (Pinocchio's Jlog3 is the right Jacobian of log).
    Because Jlog3(E)ᵀ e_R = e_R, a controlled twist ω = ω_d - γ e_R (E ≈ I) decreases
    ‖e_R‖ monotonically; far from the target and with ω_d ≠ 0 the decrease is only local.
    """

    dim = 6
    _rows = slice(0, 6)

    def evaluate(self, q: np.ndarray, qd: np.ndarray) -> TaskState:
        M, J6, dJ6 = self._frame_kinematics(q, qd)
        return TaskState(x=np.array(M.translation), J=J6, Jdot=dJ6, xdot=J6 @ qd, rotation=np.array(M.rotation))

    @staticmethod
    def _split(x_d):
        if isinstance(x_d, pin.SE3):
            return np.asarray(x_d.translation), np.asarray(x_d.rotation)
        p, R = x_d
        return np.asarray(p, dtype=float), np.asarray(R, dtype=float)

    def check_target(self, x_d, xd_dot, xd_ddot):
        p, R = self._split(x_d)
        if p.shape != (3,) or R.shape != (3, 3):
            raise ShapeError(f"a Pose target is an SE3 or (p (3,), R (3, 3)), got shapes {p.shape}, {R.shape}")
        return pin.SE3(R, p), as_vector(xd_dot, 6, "xd_dot"), as_vector(xd_ddot, 6, "xd_ddot")

    def error(self, state: TaskState, x_d) -> np.ndarray:
        p_d, R_d = self._split(x_d)
        E = state.rotation @ R_d.T
        return np.concatenate([state.x - p_d, pin.log3(E)])

    def error_rate(self, state: TaskState, x_d, xd_dot: np.ndarray) -> np.ndarray:
        p_d, R_d = self._split(x_d)
        E = state.rotation @ R_d.T
        w = state.xdot[3:]
        w_d = xd_dot[3:]
        de_rot = pin.Jlog3(E) @ (E.T @ w - w_d)
        return np.concatenate([state.xdot[:3] - xd_dot[:3], de_rot])

    def value(self, q: np.ndarray):
        m, d = self.robot.model, self.robot.data
        pin.framesForwardKinematics(m, d, q)
        return pin.SE3(d.oMf[self.frame_id])


TASKS = {"planar": PlanarPosition, "position": Position, "pose": Pose}


def make_task(kind: str, robot: Robot, frame: str) -> Task:
    """Build a task by name: ``"planar"``, ``"position"`` or ``"pose"``."""
    try:
        cls = TASKS[kind]
    except (KeyError, TypeError):
        raise ArgumentError(f"unknown task {kind!r}; choose one of {', '.join(TASKS)}") from None
    return cls(robot, frame)
