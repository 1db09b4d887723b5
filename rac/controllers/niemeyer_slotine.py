"""Niemeyer and Slotine's adaptive Cartesian controller for redundant arms, as the paper's section 6.5 states it.

The comparison scheme of section 6.5 (Niemeyer & Slotine, ACC 1990: their section 3.2 and
their equations 4 and 6, the paper's reference [19]), built from the same tasks, redundancy quantities, objectives and
regressor as the paper's own law:

.. math::

    \\dot x_r &= \\dot x_d - \\Lambda (x - x_d)
        \\qquad\\text{(usual sign; the paper prints } -\\Lambda (x_d - x)\\text{)} \\\\
    \\ddot x_r &= \\ddot x_d - \\Lambda (\\dot x - \\dot x_d) \\\\
    \\Psi &= -\\lambda_s \\nabla f, \\qquad f = \\tfrac12 q^T q \\text{ (default)} \\\\
    \\dot q_r &= J^+ \\dot x_r + P_J \\Psi \\\\
    \\ddot q_r &= J^+ (\\ddot x_r - \\dot J \\dot q_r)
        + P_J (\\dot\\Psi + \\dot J^T (J^+)^T (\\dot q_r - \\Psi)) \\\\
    s &= \\dot q - \\dot q_r, \\qquad
    \\tau = Y(q, \\dot q, \\dot q_r, \\ddot q_r)\\, \\hat a - K_D s, \\qquad
    \\dot{\\hat a} = -P\\, Y^T s

q̈_r is the exact time derivative of q̇_r along the motion: with d(J⁺)/dt and Ṗ_J of the
paper's section 4.2 (:mod:`rac.task.redundancy`),
q̈_r = J⁺ẍ_r + (dJ⁺/dt) ẋ_r + P_J Ψ̇ + Ṗ_J Ψ, which expands to the printed form above
(``tests/test_niemeyer_slotine.py`` checks both against a finite difference of q̇_r).

Settings the paper leaves open or prints inconsistently (the reproduction report lists
them as errata):

* Λ is never given: it is a constructor argument (the paper's experiments use
  Λ = γ I, the γ of our own law, so that both schemes correct the task error at the
  same rate).
* The printed ẋ_r = ẋ_d − Λ(x_d − x) has the error's sign flipped: with it the task
  error obeys ė = +Λe on the sliding surface s = 0 and grows. ``error_sign="usual"``
  (default) uses ẋ_d − Λ(x − x_d); ``error_sign="printed"`` uses the printed sign.
* The printed regressor arguments Y(q, q̇, q̈, q̈_r) read Y(q, q̇, q̇_r, q̈_r) (the
  sliding-mode form of their equation 4); the regressor is n×p and â ∈ R^p (printed
  n×n and Rⁿ).

With the plant's true parameters a, V = ½ sᵀD s + ½ (â − a)ᵀP⁻¹(â − a) satisfies
V̇ = −sᵀK_D s (the standard Slotine–Li argument); :meth:`lyapunov` returns V so the
simulators report whether it ever increases.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import as_vector, gain_matrix
from ..errors import GainError, RacError
from ..robot import Robot
from ..task.objectives import Quadratic, check_objective
from ..task.redundancy import MIN_SINGULAR_VALUE, redundancy
from ..task.tasks import Pose, Task, TaskState
from .base import Controller, ControllerOutput, check_regressor_fits

#: allowed values of ``error_sign``
ERROR_SIGNS = ("usual", "printed")


class UnsupportedTaskError(RacError, TypeError):
    """The scheme is implemented for position tasks (x_d a vector), not for a Pose task."""


@dataclass(kw_only=True)
class NiemeyerSlotineOutput(ControllerOutput):
    """One evaluation of the scheme: τ, â̇, x, x_d, e and the signals ``qr_dot``, ``qr_ddot``, ``s``.

    Attributes:
        qr_dot: q̇_r (n,).  qr_ddot: q̈_r (n,).  s: q̇ − q̇_r (n,).
        xr_dot: ẋ_r (m,).  xr_ddot: ẍ_r (m,).  psi: Ψ (n,).
        state: the task kinematics.  Y: regressor (n, p).
    """

    qr_dot: np.ndarray
    qr_ddot: np.ndarray
    s: np.ndarray
    xr_dot: np.ndarray
    xr_ddot: np.ndarray
    psi: np.ndarray
    state: TaskState
    Y: np.ndarray


class NiemeyerSlotineController(Controller):
    """The adaptive scheme of section 6.5 on any redundant arm with a position task.

    Args:
        task: the end-effector task (a position task: PlanarPosition or Position).
        trajectory: object with ``sample(t) -> (x_d, ẋ_d, ẍ_d)``.
        regressor: object with ``compute(q, q̇, v, a) -> Y (n, p)`` and ``n_params``.
        K_D: sliding-vector gain, SPD (n, n) (scalar or diagonal accepted), N m s/rad.
        P: adaptation gain, SPD (p, p) (scalar or diagonal accepted).
        Lambda: Λ, SPD (m, m) (scalar or diagonal accepted), 1/s. Not given in the paper.
        lambda_s: λ_s > 0 of Ψ = −λ_s ∇f, 1/s.
        objective: f(q) with gradient and Hessian (default f = ½ qᵀq, section 6.5).
        error_sign: ``"usual"`` (ẋ_r = ẋ_d − Λ(x − x_d)) or ``"printed"`` (the paper's
            ẋ_r = ẋ_d − Λ(x_d − x)); see the module docstring.
        theta_hat0: â(0) (p,) (default zeros, as in section 6.5).
        adapt: False freezes â.
        min_singular_value: below this σ_min(J) the controller raises SingularJacobianError.

    Raises:
        GainError: a gain that is not SPD, λ_s ≤ 0, or an unknown ``error_sign``.
        ShapeError: gains or â(0) of the wrong size, or a regressor that does not fit.
        UnsupportedTaskError: a :class:`~rac.task.tasks.Pose` task.
    """

    def __init__(self, task: Task, trajectory, regressor, *, K_D, P, Lambda, lambda_s: float, objective=None,
                 error_sign: str = "usual", theta_hat0=None, adapt: bool = True,
                 min_singular_value: float = MIN_SINGULAR_VALUE):
        if isinstance(task, Pose):
            raise UnsupportedTaskError(f"task must be a position task (PlanarPosition or Position), got "
                                       f"{type(task).__name__}")
        self.task = task
        self.robot: Robot = task.robot
        n = self.robot.nq
        p = int(regressor.n_params)
        m = task.dim
        self.n, self.p, self.m = n, p, m
        self.trajectory = trajectory
        self.regressor = regressor
        self.K_D = gain_matrix(K_D, n, "K_D")
        self.P = gain_matrix(P, p, "P")
        self._P_inv = np.linalg.inv(self.P)
        self.Lambda = gain_matrix(Lambda, m, "Lambda")
        if not (np.isfinite(lambda_s) and lambda_s > 0):
            raise GainError(f"lambda_s must be a finite number > 0, got {lambda_s}")
        self.lambda_s = float(lambda_s)
        if error_sign not in ERROR_SIGNS:
            raise GainError(f"error_sign must be one of {ERROR_SIGNS}, got {error_sign!r}")
        self.error_sign = error_sign
        self._sign = 1.0 if error_sign == "usual" else -1.0
        self.objective = objective if objective is not None else Quadratic(np.zeros(n), 1.0)
        check_objective(self.objective, n)
        self.adapt = bool(adapt)
        self.min_singular_value = float(min_singular_value)
        self.theta_hat0 = np.zeros(p) if theta_hat0 is None else as_vector(theta_hat0, p, "theta_hat0").copy()
        self.theta_hat = self.theta_hat0.copy()
        self.last_output = None
        task.check_target(*trajectory.sample(0.0))
        check_regressor_fits(regressor, self.robot, p)

    def reference(self, t: float, q: np.ndarray, qd: np.ndarray):
        """The reference signals at one state; q̈_r is the exact time derivative of q̇_r.

        Args:
            t: time, s.  q, qd: joint state (n,), model order.

        Returns:
            (q̇_r (n,), q̈_r (n,), ẋ_r (m,), ẍ_r (m,), Ψ (n,), the task state, e = x − x_d (m,)).

        Raises:
            SingularJacobianError: J is near-singular at q.
        """
        x_d, xd_dot, xd_ddot = self.trajectory.sample(t)
        state = self.task.evaluate(q, qd)
        e = self.task.error(state, x_d)  # x − x_d
        edot = self.task.error_rate(state, x_d, xd_dot)
        L = self._sign * self.Lambda
        xr_dot = xd_dot - L @ e
        xr_ddot = xd_ddot - L @ edot
        obj = self.objective
        psi = -self.lambda_s * obj.gradient(q)
        psi_dot = -self.lambda_s * (obj.hessian(q) @ qd)
        R = redundancy(state.J, state.Jdot, self.min_singular_value)
        qr_dot = R.J_pinv @ xr_dot + R.P @ psi
        qr_ddot = R.J_pinv @ xr_ddot + R.J_pinv_dot @ xr_dot + R.P @ psi_dot + R.P_dot @ psi
        return qr_dot, qr_ddot, xr_dot, xr_ddot, psi, state, e

    def evaluate(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray) -> NiemeyerSlotineOutput:
        """τ = Y(q, q̇, q̇_r, q̈_r) â − K_D s and â̇ = −P Yᵀ s at one state; no state changes.

        Args:
            t: time, s.  q, qd: joint state (n,), model order.  theta_hat: â (p,).

        Raises:
            SingularJacobianError: J is near-singular at q.
        """
        qr_dot, qr_ddot, xr_dot, xr_ddot, psi, state, e = self.reference(t, q, qd)
        Y = self.regressor.compute(q, qd, qr_dot, qr_ddot)
        s = qd - qr_dot
        tau = Y @ theta_hat - self.K_D @ s
        thd = -(self.P @ (Y.T @ s)) if self.adapt else np.zeros(self.p)
        return NiemeyerSlotineOutput(
            tau=tau, theta_hat_dot=thd, x=state.x, x_d=state.x - e, e=e,
            signals={"qr_dot": qr_dot, "qr_ddot": qr_ddot, "s": s},
            qr_dot=qr_dot, qr_ddot=qr_ddot, s=s, xr_dot=xr_dot, xr_ddot=xr_ddot, psi=psi, state=state, Y=Y,
        )

    def lyapunov(self, output: NiemeyerSlotineOutput, D: np.ndarray, theta_hat: np.ndarray,
                 theta_true: np.ndarray) -> float:
        """V = ½ sᵀ D s + ½ (â − a)ᵀ P⁻¹ (â − a), with V̇ = −sᵀK_D s along the closed loop."""
        th = theta_hat - theta_true
        s = output.s
        return 0.5 * float(s @ D @ s) + 0.5 * float(th @ self._P_inv @ th)
