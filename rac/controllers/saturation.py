"""Torque limits on the controller's side, with adaptation that does not wind up.

:class:`Limited` wraps any :class:`~rac.controllers.Controller` (for instance the
adaptive law of :mod:`rac.controllers.adaptive`) and limits the torque it sends, as a real
arm's loop must (libfranka refuses commands whose rate exceeds 1000 N m/s and clips at
its effort limits): effort saturation and an optional torque-rate limit
(:class:`rac.robot.limits.TorqueLimiter`).

**Anti-windup rule (freeze).** In a sample where the limiter changes the commanded
torque of *any* joint, θ̂ keeps its value: the update θ̂ ← θ̂ + dt θ̂̇ of that sample is
skipped (in the continuous loop of :func:`rac.simulate`, θ̂̇ = 0 wherever the effort
limit clips). The feedback part of τ still acts. Why: Theorem 1's V̇ ≤ -ρᵀK_rρ holds
only when the arm receives τ of eq. (18); while τ is clipped, the tracking error holds a
part M⁻¹(τ_applied - τ) that no parameter error explains, and the gradient law of
eq. (22) would integrate it without bound (wind-up). Freezing keeps the θ̃ part of V
constant while clipped, so θ̂ stays where the last unclipped sample left it.

The wrapper changes neither the wrapped controller's equations nor its files: it
restores θ̂ after the wrapped ``step``, so it works with any update rule ``step`` uses.
(With an update whose torque already uses the new estimate, such as an implicit one,
the torque of a frozen sample was computed with the candidate θ̂; only the stored θ̂
is rolled back.)
"""

from __future__ import annotations

import copy
import warnings

import numpy as np

from ..errors import EffortLimitWarning, LimitError
from ..robot.limits import TorqueLimiter
from .base import Controller, ControllerOutput, ControllerWrapper


class Limited(ControllerWrapper):
    """A controller whose torque is limited, with θ̂ frozen while the limit acts.

    Args:
        controller: the controller to wrap (its θ̂ is the one used and advanced).
        effort: |τ_i| ≤ effort_i, N m; scalar or (n,); None for none. ``"urdf"``: the
            controller's model's effort limits.
        rate: |τ̇_i| ≤ rate_i, N m/s; scalar or (n,); None for none (libfranka: 1000).
        freeze_adaptation: apply the anti-windup rule of the module docstring (default);
            False keeps adapting through saturation (to show the wind-up).
        initial_torque: the torque (n,) the rate limit starts from (the arm's torque when
            the loop starts); None: the first command passes unchanged.

    Recorded signals (besides the wrapped controller's): ``tau_unlimited`` (n,) the
    torque before the limits, ``limited`` (1.0 in samples where a limit acted, else 0.0).
    ``frozen_samples`` counts the samples whose update was skipped.

    As a :class:`~rac.controllers.base.ControllerWrapper` it keeps the wrapped controller's
    ``regressor`` (so the simulators still know the plant's θ and Theorem 1's V),
    ``task``, :meth:`lyapunov` and :meth:`desired_rotation` (a pose run's ``R_d``); it has
    no fused right-hand side (:meth:`closed_loop_rhs` is None), since it changes τ.
    """

    def __init__(self, controller: Controller, effort=None, rate=None, freeze_adaptation: bool = True,
                 initial_torque=None):
        super().__init__(controller)
        if isinstance(effort, str) and effort != "urdf":
            raise LimitError(f"effort must be 'urdf', a number, an (n,) array or None, got {effort!r}")
        if isinstance(effort, str):
            effort = controller.robot.effort_limits  # the URDF's, inf where it gives none
        self.limiter = TorqueLimiter(self.n, effort=effort, rate=rate, initial=initial_torque)
        self.freeze_adaptation = bool(freeze_adaptation)
        self.frozen_samples = 0

    def _limited(self, out: ControllerOutput, tau: np.ndarray, acted: bool, thd=None) -> ControllerOutput:
        signals = dict(out.signals)
        signals["tau_unlimited"] = out.tau
        signals["limited"] = 1.0 if acted else 0.0
        kw = {"tau": tau, "signals": signals}
        if thd is not None:
            kw["theta_hat_dot"] = thd
        new = copy.copy(out)  # not dataclasses.replace: outputs may be lazy subclasses (the native path's)
        for k, v in kw.items():
            setattr(new, k, v)
        return new

    def evaluate(self, t: float, q: np.ndarray, qd: np.ndarray, theta_hat: np.ndarray) -> ControllerOutput:
        """The wrapped evaluation with τ effort-saturated and θ̂̇ = 0 where it is (the rule above)."""
        out = self.inner.evaluate(t, q, qd, theta_hat)
        tau = self.limiter.saturate(out.tau)
        acted = bool((tau != out.tau).any())
        thd = np.zeros(self.p) if acted and self.freeze_adaptation else None
        return self._limited(out, tau, acted, thd)

    def step(self, t: float, q, qd, dt: float) -> np.ndarray:
        """One sample: the wrapped ``step``, then the limits; θ̂'s update undone where they acted."""
        before = self.inner.theta_hat.copy()
        with warnings.catch_warnings():
            if self.limiter.effort is not None:  # the command is clamped here: no "not clamped" warning
                warnings.simplefilter("ignore", EffortLimitWarning)
            self.inner.step(t, q, qd, dt)
        out = self.inner.last_output
        tau = self.limiter.apply(out.tau, dt)
        acted = bool(self.limiter.last_clipped.any())
        if acted and self.freeze_adaptation and self.p:
            self.inner.theta_hat = before
            self.frozen_samples += 1
        self.last_output = self._limited(out, tau, acted)
        return tau

    def reset(self, theta_hat0=None) -> None:
        super().reset(theta_hat0)
        self.limiter.reset()
        self.frozen_samples = 0

    def closed_loop_rhs(self, dynamics):
        """None: the limits change τ (and θ̂̇), which the wrapped controller's fused call would skip."""
        return None
