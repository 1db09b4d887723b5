"""The Controller interface: what every joint-torque controller in rac provides.

A controller maps the measured state (t, q, q̇) and its parameter estimate θ̂ to a
joint torque τ and, for adaptive laws, to the rate θ̂̇. rac's simulators
(:func:`rac.simulate`, :func:`rac.simulate_sampled`) and a user's own torque loop
drive any controller through this interface only:

* :meth:`Controller.evaluate` is pure: the right-hand side of the closed loop whose
  state is (q, q̇, θ̂). It returns a :class:`ControllerOutput`.
* :meth:`Controller.step` is for a sampled loop: τ for the measured state, θ̂
  advanced by one explicit Euler step θ̂ ← θ̂ + dt θ̂̇ (zero-order hold). The output
  of that evaluation stays readable as :attr:`Controller.last_output`, so a loop that
  logs signals never evaluates twice.

A non-adaptive controller has ``p = 0`` (θ̂ is an empty vector) or simply returns a
zero θ̂̇. Writing one takes a constructor, :meth:`evaluate` and the attributes
``robot``, ``n``, ``p``, ``theta_hat0``; :class:`Controller` supplies ``step``,
``reset`` and the bookkeeping (see ``tests/test_controller_contract.py`` for a
computed-torque controller in ~30 lines).
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ..errors import ShapeError


@dataclass
class ControllerOutput:
    """What one controller evaluation returns; the simulators record it per sample.

    Attributes:
        tau: joint torques (n,), N m (revolute) or N (prismatic).
        theta_hat_dot: θ̂̇ (p,); zeros for a non-adaptive controller.
        x: task value K(q) (k,): the position (k = m, or 3 for a 6-D pose task).
        x_d: desired task value (k,), same convention as ``x``.
        e: task error (m,) (eq. (8) for the adaptive law).
        signals: further named signals, scalars or arrays of fixed shape, recorded by
            the simulators under these names (for the adaptive law: ``v``, ``a``,
            ``rho``, ``w``, ``sigma``).
    """

    tau: np.ndarray
    theta_hat_dot: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    e: np.ndarray
    signals: Mapping[str, Any] = field(default_factory=dict)


class Controller(abc.ABC):
    """Interface of a joint-torque controller for a fixed-base arm.

    Attributes every implementation sets in its constructor:
        robot: the controller's model (:class:`rac.robot.Robot`).
        n: number of joints.
        p: number of estimated parameters (0 for a non-adaptive controller).
        theta_hat0: initial estimate (p,).
        theta_hat: current estimate (p,), used and advanced by :meth:`step`.
    """

    robot: Any
    n: int
    p: int
    theta_hat0: np.ndarray
    theta_hat: np.ndarray
    #: output of the last :meth:`step` (None before the first one)
    last_output: ControllerOutput | None = None

    @abc.abstractmethod
    def evaluate(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray) -> ControllerOutput:
        """τ and θ̂̇ at one state; changes no state of the controller.

        Args:
            t: time, s.
            q: joint positions (n,), model order.
            qd: joint velocities (n,).
            theta_hat: parameter estimate (p,).

        Returns:
            The :class:`ControllerOutput` at (t, q, q̇, θ̂).
        """

    def rates(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(τ (n,), θ̂̇ (p,)) at one state, no output object: the simulators' right-hand side.

        The default takes them from :meth:`evaluate`; a controller with a leaner path
        overrides it (it must return the same values).
        """
        out = self.evaluate(t, q, qd, theta_hat)
        return out.tau, out.theta_hat_dot

    def output(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray) -> ControllerOutput:
        """The output the simulators record at a sample: :meth:`evaluate`'s by default.

        A controller with a faster path may return the same values computed there (parts
        used only for analysis may be computed when first read).
        """
        return self.evaluate(t, q, qd, theta_hat)

    def lyapunov(self, output: ControllerOutput, D: np.ndarray, theta_hat: np.ndarray,
                 theta_true: np.ndarray) -> float | None:
        """A Lyapunov function of the closed loop at a recorded sample, if the law has one.

        Args:
            output: the controller's output at the sample.
            D: the plant's true inertia matrix M(q) (n, n).
            theta_hat: the estimate at the sample (p,).
            theta_true: the plant's true parameters in this controller's parameterisation (p,).

        Returns:
            V, or None (default) when the controller has no such function. The
            simulators record it as the signal ``V`` and report whether it increased.
        """
        return None

    def reset(self, theta_hat0=None) -> None:
        """Set θ̂ back to θ̂(0) (or to a new θ̂(0), shape (p,)) and forget the last output."""
        if theta_hat0 is not None:
            a = np.asarray(theta_hat0, dtype=float)
            if a.shape != (self.p,):
                raise ShapeError(f"theta_hat0 must have shape ({self.p},), got {a.shape}")
            self.theta_hat0 = a.copy()
        self.theta_hat = np.array(self.theta_hat0, dtype=float)
        self.last_output = None

    def step(self, t: float, q, qd, dt: float) -> np.ndarray:
        """One sample of a torque loop: τ (n,) for the measured state, θ̂ advanced by dt.

        θ̂ ← θ̂ + dt θ̂̇ (explicit Euler, consistent with τ held over the period). The
        full output is :attr:`last_output` afterwards.

        Raises:
            ShapeError: q or qd not of shape (n,).
            ValueError: non-finite measurements, or dt not > 0.
            ArithmeticError: the torque came out non-finite.
        """
        q, qd = self._check_measurement(t, q, qd, dt)
        out = self.evaluate(t, q, qd, self.theta_hat)
        self._accept(t, out, dt)
        return out.tau

    # -- helpers for implementations ---------------------------------------------------
    def _check_measurement(self, t, q, qd, dt):
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        if q.shape != (self.n,) or qd.shape != (self.n,):
            raise ShapeError(f"q and qd must have shape ({self.n},), got {q.shape} and {qd.shape}")
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        if not math.isfinite(q.dot(q) + qd.dot(qd)):  # one cheap test for NaN/inf in either
            if not (np.isfinite(q).all() and np.isfinite(qd).all()):
                raise ValueError(f"non-finite measurement at t = {t}: q = {q}, qd = {qd}")
            raise ValueError(f"measurement too large at t = {t}: q = {q}, qd = {qd}")  # |q|² overflowed
        return q, qd

    def _accept(self, t, out: ControllerOutput, dt: float) -> None:
        if not math.isfinite(out.tau @ out.tau):
            raise ArithmeticError(f"non-finite torque at t = {t} (theta_hat = {self.theta_hat})")
        self.last_output = out
        if self.p:
            self.theta_hat = self.theta_hat + dt * out.theta_hat_dot
