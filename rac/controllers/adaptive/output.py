"""What one evaluation of the adaptive law returns: :class:`AdaptiveOutput`, and its lazy form.

:class:`AdaptiveOutput` is :class:`~rac.controllers.ControllerOutput` (τ of eq. (18), θ̂̇ of
eq. (22), x, x_d, e, signals) with the law's intermediates for analysis. :class:`LazyOutput`
is the same record whose analysis-only fields (``refs``, ``state``, ``Y``, ``target``) are
computed when first read: the hot paths return it so that a sample that is only logged never
pays for them. :attr:`AdaptiveOutput.target_if_computed` reads ``target`` without forcing
that computation (the simulators' desired-rotation recorder uses it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...task.tasks import TaskState
from ..base import ControllerOutput
from ..references import References


@dataclass(kw_only=True)
class AdaptiveOutput(ControllerOutput):
    """Everything one evaluation of the adaptive law computed.

    Besides :class:`~rac.controllers.ControllerOutput`'s τ (eq. (18)), θ̂̇ (eq. (22); zeros
    when adaptation is off), x, x_d, e and ``signals`` (v, a, rho, w, sigma, damping):

    Attributes:
        refs: v, v̇, a, e, ė (:class:`rac.controllers.references.References`).
        state: the task kinematics (x, J, J̇).
        Y: regressor (n, p).
        w: w_t.
        w_ratio: ẇ_t / w_t (1/s).
        rho: ρ = w_t (q̇ - v) (n,) (eq. (20)).
        sigma: σ(t) of eq. (23).
        target: the desired task value as the path gives it (an SE3 for a Pose task).
    """

    refs: References
    state: TaskState
    Y: np.ndarray
    w: float
    w_ratio: float
    rho: np.ndarray
    sigma: float
    target: object

    @property
    def target_if_computed(self):
        """``target`` if this output holds it already, else None; never computes it (see :class:`LazyOutput`)."""
        return self.__dict__.get("target")


class LazyOutput(AdaptiveOutput):
    """An :class:`AdaptiveOutput` whose analysis-only fields (refs, state, Y, target) are computed
    when first read, all four at once, by ``fill()`` (a function returning the full output)."""

    LAZY = ("refs", "state", "Y", "target")

    def __init__(self, fill, **fields):
        self.__dict__.update(fields)
        self._fill = fill

    def __getattr__(self, name):  # only for the attributes not (yet) in __dict__
        if name in LazyOutput.LAZY:
            full = self._fill()
            for k in LazyOutput.LAZY:
                self.__dict__[k] = getattr(full, k)
            return self.__dict__[name]
        raise AttributeError(name)
