"""The Plant interface: the simulated arm a controller is closed around.

Two drivers use a plant (:mod:`rac.sim.drivers`):

* :func:`rac.simulate` integrates the continuous closed loop as one ODE and needs
  the forward dynamics :meth:`Plant.acceleration` at (t, q, q̇, τ).
* :func:`rac.simulate_sampled` runs a controller's ``step`` every period and asks
  the plant to :meth:`Plant.advance` itself by one period under the held τ; the
  plant chooses its own internal integration (the default here: classical RK4 on
  :meth:`Plant.acceleration` in ``substeps`` steps; a MuJoCo plant steps MuJoCo).

A plant also reports its joint, velocity and effort limits (used to report
excursions), its true mass matrix (for Theorem 1's V) and, when it can, its true
parameters in a controller's parameterisation (:meth:`Plant.true_parameters`).
"""

from __future__ import annotations

import abc
from typing import Any

import numpy as np


class Plant(abc.ABC):
    """Interface of a simulated fixed-base arm with n joints (model order).

    Attributes every implementation sets:
        n: number of joints.
        joint_names: their names, model order.
        substeps: RK4 steps per period of the default :meth:`advance` (>= 1).
    """

    n: int
    joint_names: list
    substeps: int = 10

    @abc.abstractmethod
    def acceleration(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Forward dynamics q̈ (n,) under the joint torque τ (n,) at time t (s).

        A plant that can only step itself raises NotImplementedError; it then runs only
        in :func:`rac.simulate_sampled`.
        """

    @abc.abstractmethod
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """The plant's true inertia matrix M(q) (n, n)."""

    def advance(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The state (q, q̇) at t + dt under τ held constant from t (zero-order hold).

        Default: ``substeps`` classical RK4 steps on :meth:`acceleration`.
        """
        from .integrate import rk4_steps

        n = self.n

        def f(s, z):
            return np.concatenate([z[n:], self.acceleration(s, z[:n], z[n:], tau)])

        z = rk4_steps(f, t, np.concatenate([q, qd]), t + dt, self.substeps)
        return z[:n], z[n:]

    # The limits: those of the plant's ``robot`` (a rac.robot.Robot) when it has one, else none.
    @property
    def lower_limits(self) -> np.ndarray:
        """Lower joint position limits (n,) (-inf where there is none)."""
        robot = getattr(self, "robot", None)
        return robot.lower_limits if robot is not None else np.full(self.n, -np.inf)

    @property
    def upper_limits(self) -> np.ndarray:
        """Upper joint position limits (n,) (+inf where there is none)."""
        robot = getattr(self, "robot", None)
        return robot.upper_limits if robot is not None else np.full(self.n, np.inf)

    @property
    def velocity_limits(self) -> np.ndarray:
        """|q̇_i| limits (n,), rad/s or m/s (+inf where there is none)."""
        robot = getattr(self, "robot", None)
        return robot.velocity_limits if robot is not None else np.full(self.n, np.inf)

    @property
    def effort_limits(self) -> np.ndarray:
        """|τ_i| limits (n,), N m or N (+inf where there is none)."""
        robot = getattr(self, "robot", None)
        return robot.effort_limits if robot is not None else np.full(self.n, np.inf)

    def true_parameters(self, regressor: Any) -> np.ndarray | None:
        """The plant's parameters in ``regressor``'s parameterisation (p,), or None if unknown."""
        return None
