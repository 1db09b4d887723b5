"""Measurement noise: the controller reads a noisy q, q̇ (white Gaussian, seeded).

:class:`MeasurementNoise` wraps a controller of a sampled loop: each period its ``step``
gets q + n_q and q̇ + n_q̇, with n_q ~ N(0, q_std² I), n_q̇ ~ N(0, qd_std² I) drawn from a
``numpy.random.Generator`` seeded at construction and at every :meth:`reset` (so a run is
a function of its seed). The plant's state is exact; only what the controller sees is not.
The continuous loop (``simulate``) has no sampling instants to draw at and does not call
``step``: it sees no noise (:class:`rac.experiments.arm.ArmConfig` refuses noise there).
"""

from __future__ import annotations

import numpy as np

from ..errors import ArgumentError
from .base import Controller, ControllerWrapper


class MeasurementNoise(ControllerWrapper):
    """Gaussian noise on the joint measurements of a sampled loop.

    Args:
        controller: the wrapped controller.
        q_std: standard deviation of the position noise, rad (or m), >= 0.
        qd_std: standard deviation of the velocity noise, rad/s (or m/s), >= 0.
        seed: seed of the generator (integer >= 0).
    """

    def __init__(self, controller: Controller, q_std: float = 0.0, qd_std: float = 0.0, seed: int = 0):
        super().__init__(controller)
        for name, v in (("q_std", q_std), ("qd_std", qd_std)):
            if not (np.isfinite(v) and v >= 0):
                raise ArgumentError(f"{name} must be a standard deviation >= 0, got {v}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ArgumentError(f"seed must be an integer >= 0, got {seed!r}")
        self.q_std, self.qd_std, self.seed = float(q_std), float(qd_std), int(seed)
        self.rng = np.random.default_rng(self.seed)

    def step(self, t: float, q, qd, dt: float) -> np.ndarray:
        q = np.asarray(q, dtype=float) + self.q_std * self.rng.standard_normal(self.n)
        qd = np.asarray(qd, dtype=float) + self.qd_std * self.rng.standard_normal(self.n)
        tau = self.inner.step(t, q, qd, dt)
        self.last_output = self.inner.last_output
        return tau

    def closed_loop_rhs(self, dynamics):
        """None: noise changes what the controller reads, so the inner fused right-hand side does not apply."""
        return None

    def reset(self, theta_hat0=None) -> None:
        super().reset(theta_hat0)
        self.rng = np.random.default_rng(self.seed)
