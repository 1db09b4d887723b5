"""The Plant interface: the simulated arm a controller is closed around.

Two drivers use a plant (:mod:`rac.sim.drivers`), and they use nothing but the members
declared here:

* :func:`rac.simulate` integrates the continuous closed loop as one ODE and needs
  the forward dynamics :meth:`Plant.acceleration` at (t, q, q̇, τ), or, where the plant
  offers it, its description as plain data (:meth:`Plant.rigid_body_dynamics`, the
  optional fast path).
* :func:`rac.simulate_sampled` calls :meth:`Plant.reset` once, then asks the plant to
  :meth:`Plant.advance` itself by one control period dt under the held τ and reads
  :attr:`Plant.last_applied_torque` after each period; the plant chooses its own internal
  integration (the default here: classical RK4 on :meth:`Plant.acceleration` in
  ``substeps`` steps; a MuJoCo plant steps MuJoCo).

Both read the plant's joint, velocity and effort limits and its torque limiter (to report
excursions and clipping), its true mass matrix (for Theorem 1's V) and, when it can, its
true parameters in a controller's parameterisation (:meth:`Plant.true_parameters`).

**Torque-rate limits.** A rate limit |τ̇_i| ≤ r_i acts across the periods of a sampled
loop, so only an ``advance`` can apply it. The rule every plant follows:

* a plant whose :attr:`~Plant.torque_rate_limit` is not None applies it in its own
  :meth:`~Plant.advance`; the default :meth:`Plant.advance` cannot, and raises
  :class:`~rac.errors.LimitError` for such a plant instead of ignoring the limit;
* the :meth:`~Plant.acceleration` of a rate-limited built-in plant raises
  :class:`~rac.errors.LimitError` (there is no instantaneous rate-limited torque), so a
  plant that integrates another, rate-limited plant's acceleration is refused, never run
  with the limit silently dropped;
* :func:`rac.simulate` refuses a plant with a rate limit (it needs a sampled loop).

**Wrapping a plant.** A plant that wraps another subclasses :class:`PlantWrapper`: it
delegates every member to ``inner`` (robot, limits, limiter, rate limit, reset, advance,
the torque applied, mass matrix, true parameters and, while it leaves the dynamics alone,
the fast path), so that nothing of the inner plant is lost; it overrides what it changes.
A plant written otherwise (holding another plant as an attribute) is a plant of its own:
what it does not declare takes the defaults here, and a result says what that left out
(``info["not_recorded"]``: no ``V`` without :meth:`~Plant.true_parameters`, no
``tau_applied`` without :attr:`~Plant.last_applied_torque`; ``info["native_rhs"]``).
"""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from ..errors import LimitError

if TYPE_CHECKING:  # annotations only
    from ..robot import Robot
    from ..robot.dynamics import RigidBodyDynamics
    from ..robot.limits import TorqueLimiter


def rate_limited(plant: "Plant") -> LimitError:
    """The LimitError of a rate-limited plant's :meth:`~Plant.acceleration` (see the module docstring)."""
    return LimitError(
        f"{type(plant).__name__} has a torque-rate limit (torque_rate_limit), which acts only across the periods of "
        "its own advance(): acceleration() has no rate-limited torque to use, and integrating it would lose the "
        "limit. Run it in simulate_sampled, with a wrapper that delegates advance (rac.sim.PlantWrapper); the "
        "continuous simulate needs the limit dropped")


class Plant(abc.ABC):
    """Interface of a simulated fixed-base arm with n joints (model order).

    Attributes an implementation sets (``n`` always; the others have defaults):
        n: number of joints.
        joint_names: their names, model order (default: none).
        robot: the plant's own model (:class:`rac.robot.Robot`), whose limits the plant
            reports, or None (default: no model, no limits).
        substeps: RK4 steps per period of the default :meth:`advance` (>= 1).
        limiter: the :class:`~rac.robot.limits.TorqueLimiter` the plant applies to τ
            (effort saturation in :meth:`acceleration` and :meth:`advance`, a rate limit in
            :meth:`advance`), or None (default).
        last_applied_torque: (n,) the torque the plant applied over the last
            :meth:`advance`, or None (before the first one, after :meth:`reset`, or for a
            plant that does not know it); the sampled loop records it as ``tau_applied``.
    """

    n: int
    joint_names: Sequence[str] = ()
    robot: Robot | None = None
    substeps: int = 10
    limiter: TorqueLimiter | None = None
    last_applied_torque: np.ndarray | None = None

    @abc.abstractmethod
    def acceleration(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Forward dynamics q̈ (n,) under the joint torque τ (n,) at time t (s).

        A plant that can only step itself raises NotImplementedError; it then runs only
        in :func:`rac.simulate_sampled`.
        """

    @abc.abstractmethod
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """The plant's true inertia matrix M(q) (n, n)."""

    def mass_matrices(self, Q: np.ndarray) -> np.ndarray:
        """M(q) (N, n, n) at each row of ``Q`` (N, n), for the simulators' V after a run. Default:
        :meth:`mass_matrix` row by row; a plant may compute them at once (the same values, to rounding)."""
        return np.array([self.mass_matrix(q) for q in Q]).reshape(len(Q), self.n, self.n)

    def advance(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The state (q, q̇) at t + dt under τ held constant from t (zero-order hold).

        Default: ``substeps`` classical RK4 steps on :meth:`acceleration`, and
        :attr:`last_applied_torque` = τ (effort-saturated by :attr:`limiter`, as
        :meth:`acceleration` is expected to do).

        Raises:
            LimitError: the plant declares a torque-rate limit, which this default cannot
                apply (a plant with one overrides ``advance``; see the module docstring).
        """
        from .integrate import rk4_steps

        if self.torque_rate_limit is not None:
            raise LimitError(
                f"{type(self).__name__} declares a torque-rate limit (torque_rate_limit) but advances by the default "
                "Plant.advance, which cannot apply it: the rate limit would be lost. A plant with a rate limit "
                "applies it in its own advance (a wrapper delegates it: rac.sim.PlantWrapper)")
        n = self.n

        def f(s, z):
            return np.concatenate([z[n:], self.acceleration(s, z[:n], z[n:], tau)])

        z = rk4_steps(f, t, np.concatenate([q, qd]), t + dt, self.substeps)
        applied = tau if self.limiter is None else self.limiter.saturate(tau)
        self.last_applied_torque = np.array(applied, dtype=float)
        return z[:n], z[n:]

    def reset(self) -> None:
        """Start a new run: the limiter forgets its previous output (a rate limit starts afresh) and
        :attr:`last_applied_torque` is None. :func:`rac.simulate_sampled` calls it first."""
        if self.limiter is not None:
            self.limiter.reset()
        self.last_applied_torque = None

    @property
    def torque_rate_limit(self) -> np.ndarray | None:
        """The torque-rate limit (n,) N m/s the plant's :meth:`advance` applies, or None
        (default: the :attr:`limiter`'s)."""
        return None if self.limiter is None else self.limiter.rate

    def rigid_body_dynamics(self) -> RigidBodyDynamics | None:
        """The fast path: the plant's forward dynamics as plain data, or None (default).

        A plant returns a :class:`rac.robot.dynamics.RigidBodyDynamics` only when its
        :meth:`acceleration` is exactly that description's q̈ (Pinocchio's ABA with viscous
        friction; no limiter, no disturbance, no override). :func:`rac.simulate` then binds
        the acceleration once and offers the description to the controller's fused
        right-hand side; with None (the documented fallback) it calls :meth:`acceleration`.
        The description's parameters are compared during the run (its ``fingerprint``): a
        plant changed under the fast path is refused.
        """
        return None

    # The limits: those of the plant's ``robot`` when it has one, else none.
    @property
    def lower_limits(self) -> np.ndarray:
        """Lower joint position limits (n,) (-inf where there is none)."""
        return self.robot.lower_limits if self.robot is not None else np.full(self.n, -np.inf)

    @property
    def upper_limits(self) -> np.ndarray:
        """Upper joint position limits (n,) (+inf where there is none)."""
        return self.robot.upper_limits if self.robot is not None else np.full(self.n, np.inf)

    @property
    def velocity_limits(self) -> np.ndarray:
        """|q̇_i| limits (n,), rad/s or m/s (+inf where there is none)."""
        return self.robot.velocity_limits if self.robot is not None else np.full(self.n, np.inf)

    @property
    def effort_limits(self) -> np.ndarray:
        """|τ_i| limits (n,), N m or N (+inf where there is none)."""
        return self.robot.effort_limits if self.robot is not None else np.full(self.n, np.inf)

    def true_parameters(self, regressor: Any) -> np.ndarray | None:
        """The plant's parameters in ``regressor``'s parameterisation (p,), or None if unknown
        (default; ``regressor`` may be None: the controller has none)."""
        return None


class PlantWrapper(Plant):
    """A plant that wraps another (``inner``) and changes part of it, losing nothing else.

    Every member is the inner plant's: ``n``, ``joint_names``, ``robot``, ``substeps``, the
    limits, :attr:`limiter`, :attr:`torque_rate_limit`, :meth:`reset`, :meth:`acceleration`,
    :meth:`advance` and the torque it applied, :meth:`mass_matrix`,
    :meth:`true_parameters` and :meth:`rigid_body_dynamics`. A subclass overrides what it
    changes, and then:

    * overriding :meth:`acceleration` (say, adding a disturbance) makes :meth:`advance`
      integrate the wrapper's own acceleration (the inner plant's ``advance`` would not see
      the change) and turns the fast path off (:meth:`rigid_body_dynamics` is None); an
      inner plant with a torque-rate limit is then refused by :meth:`Plant.advance`
      (LimitError), since integrating an acceleration cannot apply it;
    * overriding :meth:`advance` makes it the wrapper's own: it sets
      :attr:`last_applied_torque` (or leaves it None: unknown).

    Args:
        inner: the wrapped :class:`Plant`.
    """

    def __init__(self, inner: Plant):
        if not isinstance(inner, Plant):
            from .. import _checks as chk

            raise chk.bad("inner", inner, "a rac.sim.Plant (for example rac.PinocchioPlant)")
        self.inner = inner
        self.n = inner.n
        self.last_applied_torque = None

    def _changes_dynamics(self) -> bool:
        """True if a subclass overrides :meth:`acceleration`."""
        return type(self).acceleration is not PlantWrapper.acceleration

    # the inner plant's attributes, read through (they may change on it)
    @property
    def joint_names(self) -> Sequence[str]:
        return self.inner.joint_names

    @property
    def robot(self) -> Robot | None:
        return self.inner.robot

    @property
    def substeps(self) -> int:
        return self.inner.substeps

    @property
    def limiter(self) -> TorqueLimiter | None:
        return self.inner.limiter

    @property
    def torque_rate_limit(self) -> np.ndarray | None:
        return self.inner.torque_rate_limit

    @property
    def lower_limits(self) -> np.ndarray:
        return self.inner.lower_limits

    @property
    def upper_limits(self) -> np.ndarray:
        return self.inner.upper_limits

    @property
    def velocity_limits(self) -> np.ndarray:
        return self.inner.velocity_limits

    @property
    def effort_limits(self) -> np.ndarray:
        return self.inner.effort_limits

    def acceleration(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The inner plant's q̈."""
        return self.inner.acceleration(t, q, qd, tau)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """The inner plant's M(q)."""
        return self.inner.mass_matrix(q)

    def advance(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The inner plant's ``advance`` (its limits, rate limit and applied torque), or, when the
        wrapper changes the dynamics, :meth:`Plant.advance` on the wrapper's acceleration."""
        if self._changes_dynamics():
            return Plant.advance(self, t, q, qd, tau, dt)
        out = self.inner.advance(t, q, qd, tau, dt)
        self.last_applied_torque = self.inner.last_applied_torque
        return out

    def reset(self) -> None:
        """The inner plant's reset; the wrapper forgets its last applied torque too."""
        self.inner.reset()
        self.last_applied_torque = None

    def rigid_body_dynamics(self) -> RigidBodyDynamics | None:
        """The inner plant's, unless the wrapper changes the dynamics (then None)."""
        return None if self._changes_dynamics() else self.inner.rigid_body_dynamics()

    def true_parameters(self, regressor: Any) -> np.ndarray | None:
        """The inner plant's parameters (the wrapper's change is not among them: a subclass that
        changes the inertias overrides this)."""
        return self.inner.true_parameters(regressor)
