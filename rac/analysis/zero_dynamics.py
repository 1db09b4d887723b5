"""The self-motion manifold and the zero dynamics on it (sections 5 and 6.3).

For a redundant arm and a fixed task value x0 = K(q0), the self-motion manifold
through q0 is {q : K(q) = x0}, connected to q0. Its tangent space is ker J = span N_J
(eq. (35) integrates N_J to trace it). On it the unperturbed closed loop reduces to
the zero dynamics

    q̇ = λ P_J ∇H(q),  q ∈ Q_N                                    (eq. (51))

and, writing the motion along the manifold's arc length s (ds = ‖dq‖), to the scalar
flow ṡ = v_s(s) with

    v_s = ⟨N_J, λ P_J ∇H⟩ = λ N_Jᵀ ∇H                             (section 6.3, Fig. 3)

for a unit N_J pointing towards increasing s. The equilibria are the zeros of v_s;
one is attractive where dv_s/ds < 0 and repelling where dv_s/ds > 0.

This module is rac's one tracer of self-motion (the viewer's self-motion animation,
:mod:`rac.viz.selfmotion`, uses it too). What it does:

* :func:`trace_self_motion` integrates dq/ds = t(q), t a unit vector of ker J(q)
  (classical RK4 in s), from q0 in both directions, and after every step pulls q back
  onto K(q) = x0 by Gauss–Newton steps q ← q − J⁺ e(q), e the task error of eq. (8)
  against x0 (drift correction; J⁺ moves q orthogonally to the manifold, so s is not
  disturbed to first order). It works for every task, a 6-D pose included.

  **Direction convention.** ``direction`` is a joint-space vector d (n,); the traced
  curve leaves q0 towards increasing s along t(q0) = P_J d / ‖P_J d‖ (P_J = I − J⁺J,
  eq. (3)). The default is d = N_J(q0) e₁, the first vector of the basis of
  :func:`rac.task.redundancy.null_space_basis` (for r = 1 the normalised generalised cross
  product of J's rows, eq. (56) on the RPR arm). Along the curve t keeps its
  orientation: for r = 1, t = ±N_J(q) with the sign of the previous tangent; for r > 1
  (an r-dimensional manifold, of which the curve is one path) the previous tangent
  projected onto ker J, P_J t (eq. (3)): the direction in the null space that turns
  least. The backward branch (s < 0) is the same curve continued through q0, so
  ``tangent`` points towards increasing s everywhere.
* :func:`phase_portrait` gives v_s along a traced path; :func:`find_equilibria` finds its
  zeros (refined by root finding on the manifold) and their class;
  :func:`simulate_zero_dynamics` integrates eq. (51) from any q, to confirm a class from
  beside each equilibrium.
* :meth:`SelfMotionPath.as_dict` exposes the traced path (s, q(s)) as plain data (for a
  viewer that animates the self-motion).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from ..errors import GainError, JointRangeError, RacError, ShapeError, SingularJacobianError
from ..task.redundancy import MIN_SINGULAR_VALUE, null_space_basis, pseudo_inverse


class ManifoldProjectionError(RacError, ArithmeticError):
    """The drift correction could not bring q back onto K(q) = x0."""


#: how a branch ended (the start of ``SelfMotionPath.stop_reasons``' texts)
STOP_LENGTH, STOP_CLOSED, STOP_LIMIT, STOP_SINGULAR = "reached s", "closed", "joint limit", "singular"


@dataclass
class SelfMotionPath:
    """A traced curve on the self-motion manifold K(q) = x0.

    Attributes:
        s: arc length (N,) (joint-space length: m and rad mixed, as in q), 0 at q0,
            negative on the backward branch, increasing.
        q: configurations (N, n), model (URDF) order.
        tangent: unit tangent dq/ds (N, n), in ker J, oriented along increasing s.
        x0: the task value K(q0) held fixed ((m,) array, or a ``pinocchio.SE3`` for a Pose task).
        q0: the start (n,).
        residual_max: max ‖e(q)‖ (task error against x0, eq. (8)) over the path after
            the drift correction (m, rad).
        stop_reasons: why each branch ended, {"backward": ..., "forward": ...}; each text
            starts with one of ``"reached s"``, ``"closed"``, ``"joint limit"``, ``"singular"``.
        joint_names: model joint names.
        direction: the unit tangent at q0 (n,), where the forward branch starts
            (the module docstring's direction convention).
        closed: the forward branch came back to q0 (a loop from q0 to q0; no backward branch).
    """

    s: np.ndarray
    q: np.ndarray
    tangent: np.ndarray
    x0: object
    q0: np.ndarray
    residual_max: float
    stop_reasons: dict = field(default_factory=dict)
    joint_names: list = field(default_factory=list)
    direction: np.ndarray = field(default_factory=lambda: np.ones(1))
    closed: bool = False

    def __len__(self) -> int:
        return len(self.s)

    @property
    def length(self) -> float:
        """Joint-space length of the path, s[-1] − s[0]."""
        return float(self.s[-1] - self.s[0])

    def as_dict(self) -> dict:
        """Plain data: ``{"s": [...], "q": [[...], ...], "joint_names": [...], "x0": [...], ...}`` (model order).

        ``x0`` of a Pose task is its 4×4 homogeneous matrix (nested lists)."""
        x0 = self.x0.homogeneous if isinstance(self.x0, pin.SE3) else self.x0
        return {"s": self.s.tolist(), "q": self.q.tolist(), "joint_names": list(self.joint_names),
                "x0": np.asarray(x0).tolist(), "q0": self.q0.tolist(), "residual_max": self.residual_max,
                "stop_reasons": dict(self.stop_reasons), "closed": self.closed}

    def interpolate(self, s: float) -> np.ndarray:
        """q at arc length s (linear between samples; (n,))."""
        return np.array([np.interp(s, self.s, self.q[:, j]) for j in range(self.q.shape[1])])


class _Manifold:
    """e, J and the oriented tangent of the traced curve, for one task at one x0."""

    def __init__(self, task, x0, min_singular_value):
        self.task = task
        self.x0 = x0
        self.r = task.r
        self.msv = min_singular_value
        self.zero = np.zeros(task.n)

    def residual(self, q):
        """(e(q) = the task error of eq. (8) against x0 (m,), J(q) (m, n))."""
        st = self.task.evaluate(q, self.zero)
        return self.task.error(st, self.x0), st.J

    def jacobian(self, q):
        return self.task.evaluate(q, self.zero).J

    def start(self, q0, direction):
        """The unit tangent at q0 of the module docstring's convention (n,)."""
        J = self.jacobian(q0)
        if direction is None:
            t = null_space_basis(J)[:, 0]
        else:
            d = np.asarray(direction, dtype=float)
            if d.shape != (self.task.n,) or not np.isfinite(d).all() or np.linalg.norm(d) == 0:
                raise ShapeError(f"direction must be a non-zero joint-space vector of shape ({self.task.n},), "
                                 f"got {direction!r}")
            Jp, _ = pseudo_inverse(J, self.msv)
            t = d - Jp @ (J @ d)  # P_J d (eq. (3))
            if np.linalg.norm(t) < 1e-9 * np.linalg.norm(d):
                raise SingularJacobianError(f"direction {direction!r} is orthogonal to the null space of J(q0): "
                                            "it moves the end-effector only")
        return t / np.linalg.norm(t)

    def tangent(self, q, prev):
        """Unit tangent at q: ±N_J (r = 1) or the previous tangent projected onto ker J (r > 1), oriented along prev."""
        J = self.jacobian(q)
        if self.r == 1:
            t = null_space_basis(J) @ np.ones(1)
        else:
            Jp, _ = pseudo_inverse(J, self.msv)
            t = prev - Jp @ (J @ prev)  # P_J prev (eq. (3))
        nrm = np.linalg.norm(t)
        if nrm < 1e-12:
            raise SingularJacobianError("the traced direction left the null space of J")
        t = t / nrm
        if float(t @ prev) < 0.0:
            t = -t
        return t

    def project(self, q, tol=1e-13, max_iter=20):
        """q pulled back onto K(q) = x0 (Gauss–Newton with J⁺)."""
        for _ in range(max_iter):
            res, J = self.residual(q)
            if np.linalg.norm(res) < tol:
                return q
            Jp, _ = pseudo_inverse(J, self.msv)
            q = q - Jp @ res
        res = np.linalg.norm(self.residual(q)[0])
        if res < 1e-10:
            return q
        raise ManifoldProjectionError(f"could not return to K(q) = x0: residual {res:.3g} after {max_iter} steps")

    def step(self, q, h, tangent):
        """One RK4 step of dq/ds = (unit tangent) of signed length h, then the drift correction; (q, tangent)."""
        k1 = self.tangent(q, tangent)
        k2 = self.tangent(q + 0.5 * h * k1, k1)
        k3 = self.tangent(q + 0.5 * h * k2, k1)
        k4 = self.tangent(q + h * k3, k1)
        qn = self.project(q + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4))
        return qn, self.tangent(qn, k1)


def trace_self_motion(task, q0, *, s_max: float = 6.0, s_min: float | None = None, ds: float = 0.01,
                      direction=None, within_limits: bool = False, stop_when_closed: bool = False,
                      min_singular_value: float = MIN_SINGULAR_VALUE) -> SelfMotionPath:
    """Trace the self-motion manifold through q0 by integrating N_J (eq. (35)) in both directions.

    The end-effector is held at x0 = K(q0): after the drift correction of every step the
    task error is below 1e-10 (m, rad; 1e-13 as a rule).

    Args:
        task: the task (its ``evaluate`` and ``error`` give J and e; m < n): PlanarPosition,
            Position or Pose.
        q0: start (n,), model order; x0 = K(q0).
        s_max: arc length of the forward branch (joint-space units: m and rad mixed).
        s_min: end of the backward branch (≤ 0; default −s_max).
        ds: step in s.
        direction: joint-space vector (n,) to start along, projected onto ker J(q0)
            (default N_J(q0) e₁); see the module docstring.
        within_limits: stop a branch before a joint leaves its URDF range (q0 must be inside).
        stop_when_closed: stop where the forward branch returns to q0 (within 1.5 ds, after
            more than 4 ds): the path is then the loop q0 → q0 (``closed``), with no backward branch.
        min_singular_value: a branch stops where J becomes this close to singular.

    Returns:
        The path, samples ordered by increasing s, with ``stop_reasons`` per branch.

    Raises:
        GainError: ds ≤ 0, s_max < 0 or s_min > 0.
        ShapeError: ``direction`` is not a non-zero (n,) vector.
        JointRangeError: ``within_limits`` and q0 outside the joint ranges.
        SingularJacobianError: J is singular at q0 itself, or ``direction`` has no null-space part.
    """
    if not (np.isfinite(ds) and ds > 0):
        raise GainError(f"ds must be a finite number > 0, got {ds}")
    s_min = -s_max if s_min is None else s_min
    if not (s_max >= 0 and s_min <= 0):
        raise GainError(f"need s_min <= 0 <= s_max, got s_min = {s_min}, s_max = {s_max}")
    q0 = task.robot.check_q(q0, "q0").astype(float).copy()
    lo, hi = task.robot.lower_limits, task.robot.upper_limits
    if within_limits and ((q0 < lo) | (q0 > hi)).any():
        bad = [f"{n} = {v:.4g} not in [{a:.4g}, {b:.4g}]" for n, v, a, b in
               zip(task.robot.joint_names, q0, lo, hi) if not a <= v <= b]
        raise JointRangeError(f"q0 is outside the joint limits: {'; '.join(bad)}")
    man = _Manifold(task, task.value(q0), min_singular_value)
    t0 = man.start(q0, direction)
    branches, reasons = {}, {}
    closed = False
    for name, sign, length in (("forward", 1.0, s_max), ("backward", -1.0, -s_min)):
        qs, ts, ss = [q0], [t0], [0.0]
        q, t = q0, t0
        if closed:  # the forward branch was a loop: nothing to trace backwards
            branches[name] = (np.array(ss), np.array(qs), np.array(ts))
            reasons[name] = reasons["forward"]
            continue
        n_steps = int(np.ceil(length / ds - 1e-9))
        reasons[name] = f"{STOP_LENGTH} = {sign * length:g}"
        for k in range(n_steps):
            h = min(ds, length - k * ds)
            try:
                q, t = man.step(q, sign * h, t)
            except (SingularJacobianError, ManifoldProjectionError) as exc:
                reasons[name] = f"{STOP_SINGULAR} at s = {ss[-1]:.4g}: {exc}"
                break
            if within_limits and ((q < lo - 1e-12) | (q > hi + 1e-12)).any():
                reasons[name] = f"{STOP_LIMIT} at s = {ss[-1]:.4g}: a joint would leave its range"
                break
            qs.append(q)
            ts.append(t)
            ss.append(ss[-1] + sign * h)
            if stop_when_closed and sign > 0 and ss[-1] > 4 * ds and np.linalg.norm(q - q0) < 1.5 * ds:
                ss.append(ss[-1] + float(np.linalg.norm(q0 - q)))
                qs.append(q0)
                ts.append(t0)
                closed = True
                reasons[name] = f"{STOP_CLOSED} at s = {ss[-1]:.4g}: back at q0"
                break
        branches[name] = (np.array(ss), np.array(qs), np.array(ts))
    sf, qf, tf = branches["forward"]
    sb, qb, tb = branches["backward"]
    s = np.concatenate([sb[:0:-1], sf])
    q = np.concatenate([qb[:0:-1], qf])
    tan = np.concatenate([tb[:0:-1], tf])  # both branches keep t0's orientation (towards +s)
    resid = max(float(np.linalg.norm(man.residual(qi)[0])) for qi in q)
    return SelfMotionPath(s=s, q=q, tangent=tan, x0=man.x0, q0=q0, residual_max=resid, stop_reasons=reasons,
                          joint_names=list(task.robot.joint_names), direction=t0.copy(), closed=closed)


def phase_portrait(path: SelfMotionPath, objective, lam: float) -> np.ndarray:
    """v_s = λ N_Jᵀ ∇H along the path (N,) (section 6.3), N_J the path's unit tangent."""
    return np.array([lam * float(t @ objective.gradient(q)) for q, t in zip(path.q, path.tangent)])


@dataclass
class Equilibrium:
    """A zero of v_s on the traced path.

    Attributes:
        s: arc length.  q: configuration (n,), model order.
        v_s: |v_s| there (≈ 0).  slope: dv_s/ds (1/s).
        stable: slope < 0 (attractive).
        within_limits: q inside the URDF joint ranges.
    """

    s: float
    q: np.ndarray
    v_s: float
    slope: float
    stable: bool
    within_limits: bool


def find_equilibria(task, path: SelfMotionPath, objective, lam: float, *, delta: float = 1e-4,
                    min_singular_value: float = MIN_SINGULAR_VALUE) -> list[Equilibrium]:
    """The zeros of v_s along a traced path, refined on the manifold, with dv_s/ds and their class.

    Each sign change of v_s between two samples is refined by Brent's method on the
    step length h from the earlier sample (a step of the tracer, so the point stays
    on K(q) = x0); dv_s/ds is a central difference over ±``delta`` along the manifold.
    """
    man = _Manifold(task, path.x0, min_singular_value)
    vs = phase_portrait(path, objective, lam)
    lo, hi = task.robot.lower_limits, task.robot.upper_limits
    out = []

    def v_at(q0, t0, h):
        q, t = man.step(q0, h, t0) if h != 0 else (q0, t0)
        return lam * float(t @ objective.gradient(q)), q, t

    for k in range(len(path) - 1):
        a, b = vs[k], vs[k + 1]
        if a == 0.0 or a * b < 0.0:
            q0, t0 = path.q[k], path.tangent[k]
            h_max = path.s[k + 1] - path.s[k]
            h = 0.0 if a == 0.0 else brentq(lambda h: v_at(q0, t0, h)[0], 0.0, h_max, xtol=1e-14, rtol=1e-14)
            v, qe, te = v_at(q0, t0, h)
            vp = v_at(qe, te, delta)[0]
            vm = v_at(qe, te, -delta)[0]
            slope = (vp - vm) / (2 * delta)
            inside = bool(((qe >= lo - 1e-12) & (qe <= hi + 1e-12)).all())
            out.append(Equilibrium(s=float(path.s[k] + h), q=qe, v_s=abs(v), slope=float(slope),
                                   stable=bool(slope < 0), within_limits=inside))
    return out


def simulate_zero_dynamics(task, objective, lam: float, q_start, duration: float, *, rtol: float = 1e-10,
                           atol: float = 1e-12, n_out: int = 201,
                           min_singular_value: float = MIN_SINGULAR_VALUE) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the zero dynamics q̇ = λ P_J ∇H(q) (eq. (51)) from q_start.

    Returns:
        (t (n_out,), q (n_out, n)). K(q) stays at K(q_start) since J P_J = 0.

    Raises:
        GainError: duration ≤ 0.
        SingularJacobianError: J became singular on the way.
    """
    if not (np.isfinite(duration) and duration > 0):
        raise GainError(f"duration must be a finite number > 0, got {duration}")
    zero = np.zeros(task.n)

    def f(_t, q):
        J = task.evaluate(q, zero).J
        Jp, _ = pseudo_inverse(J, min_singular_value)
        g = objective.gradient(q)
        return lam * (g - Jp @ (J @ g))  # eq. (51)

    t_eval = np.linspace(0.0, duration, n_out)
    sol = solve_ivp(f, (0.0, duration), np.asarray(q_start, dtype=float), method="RK45", t_eval=t_eval,
                    rtol=rtol, atol=atol)
    if not sol.success:
        raise ManifoldProjectionError(f"integrating eq. (51) failed: {sol.message}")
    return sol.t, sol.y.T


def check_equilibrium_by_simulation(task, path: SelfMotionPath, eq: Equilibrium, objective, lam: float, *,
                                    offset: float = 0.02, time_constants: float = 6.0,
                                    max_duration: float = 60.0) -> dict:
    """Simulate eq. (51) from both sides of an equilibrium (±offset in s) and classify it.

    The run lasts ``time_constants`` / |dv_s/ds| (at most ``max_duration``). The point is
    attractive if both runs end closer to it than they started, repelling if both end
    farther away.

    Returns:
        ``{"duration", "start_distance", "end_distance": [minus side, plus side],
        "stable": bool | None (None: the two sides disagree), "task_drift"}``.
    """
    T = min(max_duration, time_constants / max(abs(eq.slope), 1e-9))
    man = _Manifold(task, path.x0, MIN_SINGULAR_VALUE)
    k = int(np.argmin(np.abs(path.s - eq.s)))
    t_e = path.tangent[k]
    starts, ends, drift = [], [], 0.0
    for sgn in (-1.0, 1.0):
        qs, _ = man.step(eq.q, sgn * offset, t_e)
        _, qt = simulate_zero_dynamics(task, objective, lam, qs, T)
        starts.append(float(np.linalg.norm(qs - eq.q)))
        ends.append(float(np.linalg.norm(qt[-1] - eq.q)))
        drift = max(drift, float(np.linalg.norm(man.residual(qt[-1])[0])))
    closer = [e < s0 for e, s0 in zip(ends, starts)]
    stable = True if all(closer) else False if not any(closer) else None
    return {"duration": T, "offset": offset, "start_distance": starts, "end_distance": ends, "stable": stable,
            "task_drift": drift}
