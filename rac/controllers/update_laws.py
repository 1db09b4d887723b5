"""Update laws of θ̂ for :class:`rac.controllers.AdaptiveController` (``law=``): one interface, four names.

Every law here is the paper's time-weighted, σ-modified gradient law (eq. (20), eq. (22),
eq. (23)) plus an optional **data term** built from the law's own states z:

.. math::

    \\dot{\\hat\\theta} = -\\Gamma^{-1}\\big(w_t^2 Y^T s + \\sigma\\hat\\theta
                          + H(z)\\,\\hat\\theta - b(z)\\big),\\qquad \\dot z = f(t, q, \\dot q, \\tau, z)

with s = q̇ - v and Y = Y(q, q̇, v, a). H (p, p) is symmetric positive semi-definite and
H θ = b whenever the data are exact, so the term is the gradient of ½ θ̃ᵀ H θ̃ and adds
-θ̃ᵀ H θ̃ ≤ 0 to Theorem 1's V̇ (V = ½ ρᵀDρ + ½ θ̃ᵀΓθ̃, :mod:`rac.controllers.lyapunov`).

* ``"gradient"`` (:class:`GradientLaw`, the default): H = 0, no states. The paper's law;
  the controller runs it by its existing paths (the lean Python step, the native step),
  bit for bit as before.
* ``"composite"`` (:class:`CompositeLaw`, Slotine & Li, Automatica 25(4), 1989): the
  prediction error of the filtered torque equation, H = k_p Wᵀ W, b = k_p Wᵀ τ_f.
* ``"concurrent"`` (:class:`ConcurrentLaw`, Chowdhary & Johnson, IEEE CDC 2010 / IJACSP
  2011): the composite term plus a history stack of filtered pairs (W_j, τ_j) recorded to
  maximise λ_min(Σ W_jᵀW_j): H += k_c Σ W_jᵀW_j.
* ``"consistent"`` (:class:`ConsistentLaw`, Lee, Kwon & Park, "Natural adaptive control law for
  robot manipulators", IROS 2018): the gradient replaced by the natural gradient of the
  log-det barrier on each link's pseudo-inertia, which keeps every link's estimate
  physically realisable (see its docstring); no data term.

**The filtered torque equation without q̈** (the momentum form; Slotine & Li 1989 sec. 3).
With the momentum p = D(q) q̇ (θ-linear: p = P(q, q̇) θ) and Ḋ = C + Cᵀ (eq. (14)), the
arm's equation D q̈ + C q̇ + g = τ reads ṗ = τ - (g - Cᵀ q̇) = τ - Y_r(q, q̇) θ. Filter both
sides with f = λ_f/(s + λ_f) (time constant 1/λ_f); since f[ṗ] = λ_f (p - f[p]),

    τ_f := f[τ] = (λ_f P - f[λ_f P - Y_r]) θ = W θ.

So the states are Z = f[λ_f P - Y_r] (n × p) and τ_f (n), Ż = λ_f (λ_f P - Y_r - Z),
τ̇_f = λ_f (τ - τ_f), W = λ_f P - Z; no acceleration is measured. With z(0) = 0 the
identity is exact from a start at rest (q̇(0) = 0, so P(0) = 0); from a moving start it
holds up to a term decaying as exp(-λ_f t) (the sampled step starts Z at λ_f P(0), which
makes it exact). P and Y_r come from the controller's regressor ``compute(q, q̇, v, a)``
(:func:`momentum_parts`): P = Y(q, 0, 0, q̇) - Y(q, 0, 0, 0), Y_r = Y(q, q̇, q̇, 0) - Ḋq̇'s
regressor, the latter a central difference of P along q̇ (displacement 1e-5 rad: relative
error ~1e-10), so any regressor of the form D a + C v + g (+ friction columns at v) works.

**Stability** (composite). With τ_f = W θ, Wθ̂ - τ_f = W θ̃, and along the closed loop
V̇ = -ρᵀK_rρ - σ θ̃ᵀθ̂ - k_p ‖W θ̃‖² ≤ -ρᵀK_rρ (the σ-term is ≤ 0 where σ > 0, eq. (23)).
So V is bounded, ρ → 0 as in Theorem 1, and W θ̃ ∈ L2 → 0; θ̃ → 0 where W is persistently
exciting. (Concurrent:) the stack adds -k_c θ̃ᵀ(Σ W_jᵀW_j) θ̃ ≤ -k_c λ_min ‖θ̃‖²: once the
stack has full rank θ̃ → 0 exponentially (up to the σ-term), without persistent excitation.
``tests/test_update_laws.py`` checks V̇ = -ρᵀK_rρ - σθ̃ᵀθ̂ - θ̃ᵀHθ̃ at random states.

**Sampled step** (:meth:`UpdateLaw.advance`, used by the controller's ``step``). The filters
advance exactly over the period for τ (held) and with a first-order hold of the sampled
input λ_f P - Y_r (known at both ends of the period: the step at t_k advances the states
from t_(k-1) to t_k, then uses them). The data term is always treated implicitly (its gain
k_c Σ W_jᵀW_j grows with the stack): Δθ̂ solves (Γ + T H + T² w² c⁻¹ YᵀD̂⁻¹Y) Δθ̂ =
-T (w² Yᵀ s + σ θ̂ + H θ̂ - b), the D̂ term only with ``update="implicit"`` (then it is update
(I) of :mod:`rac.controllers.adaptation` by the push-through identity). Backward Euler on a
quadratic: stable for any H ≥ 0 and any T.

**The ODE.** A law with states appends them to the controller's adaptive state: the
controller's ``theta_hat`` is (θ̂, z) with p = ``n_params`` + ``law.n_states``, which the
continuous simulator integrates with the arm. The history stack is not a state of the ODE
(it changes by recording): the simulators record it at their samples
(:meth:`UpdateLaw.observe`, called from the controller's ``output``), so between samples
it is constant.
"""

from __future__ import annotations

import abc
from typing import ClassVar

import numpy as np

from ..errors import GainError

#: the update laws' names (``AdaptiveController(law=...)``)
LAWS = ("gradient", "composite", "concurrent", "consistent")

#: displacement along q̇ of the central difference of P (rad or m)
FD_STEP = 1e-5


def momentum_parts(compute, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P, Y_r), both (n, p): P θ = D(q) q̇ (the momentum) and Y_r θ = g(q) - Cᵀ(q, q̇) q̇.

    ``compute(q, q̇, v, a)`` is a regressor with Y θ = D a + C(q, q̇) v + g (eq. (16)),
    friction columns evaluated at v allowed. Ḋq̇'s regressor is the central difference of
    P(·, q̇) along q̇ (step :data:`FD_STEP` in q), so Y_r = Y(q, q̇, q̇, 0) - Ḋq̇ (Ḋ = C + Cᵀ,
    eq. (14)).
    """
    z = np.zeros_like(qd)
    Y0 = compute(q, z, z, z)
    P = compute(q, z, z, qd) - Y0
    Yc = compute(q, qd, qd, z)  # C q̇ + g (+ friction at q̇)
    speed = float(np.sqrt(qd @ qd))
    if speed == 0.0:
        return P, Yc
    h = FD_STEP / speed
    qp, qm = q + h * qd, q - h * qd
    Pp = compute(qp, z, z, qd) - compute(qp, z, z, z)
    Pm = compute(qm, z, z, qd) - compute(qm, z, z, z)
    return P, Yc - (Pp - Pm) / (2.0 * h)


class UpdateLaw(abc.ABC):
    """The contract of an update law: the gradient law plus a data term from the law's states.

    The controller calls :meth:`bind` once; then, in the continuous ODE, :meth:`state_rate`
    and :meth:`data_term` at every right-hand side evaluation (pure functions of their
    arguments and of what :meth:`observe` recorded), and in a sampled loop :meth:`advance`
    then :meth:`data_term` at each step. The controller forms θ̂̇ (module docstring).

    Attributes:
        name: the law's name in :data:`LAWS`.
        n_states: the size of z (0: no states), set by :meth:`bind`.
        signal_names: the diagnostics :meth:`data_term` returns (recorded per sample).
    """

    name: ClassVar[str] = "?"
    n_states: int = 0
    signal_names: ClassVar[tuple] = ()
    #: True: the law replaces the gradient step itself (:meth:`estimate_rate`, :meth:`estimate_step`)
    replaces_gradient: ClassVar[bool] = False

    def estimate_rate(self, theta_hat: np.ndarray, g: np.ndarray) -> np.ndarray:
        """θ̂̇ (p,) for g = w² Yᵀ s (p,), for a law that :attr:`replaces_gradient` (else not called)."""
        raise NotImplementedError

    def estimate_step(self, theta_hat: np.ndarray, g: np.ndarray, dt: float) -> np.ndarray:
        """θ̂ after a sampled step of dt s, for a law that :attr:`replaces_gradient` (else not called)."""
        raise NotImplementedError

    def bind(self, ctrl) -> None:
        """Size the law for the controller (n joints, p = ``ctrl.n_params``); called once."""
        self.n, self.p = ctrl.n, ctrl.n_params
        self.compute = ctrl.regressor.compute

    def initial_state(self) -> np.ndarray:
        """z(0) (n_states,): zeros (exact for a start at rest, module docstring)."""
        return np.zeros(self.n_states)

    @abc.abstractmethod
    def state_rate(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, z: np.ndarray) -> np.ndarray:
        """ż (n_states,) at one state of the continuous loop, under the commanded torque τ (n,) N m."""

    @abc.abstractmethod
    def data_term(self, t: float, q: np.ndarray, qd: np.ndarray, z: np.ndarray,
                  theta_hat: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None, dict]:
        """(H (p, p) symmetric PSD, b (p,), signals): θ̂̇ gets -Γ⁻¹(H θ̂ - b); (None, None, signals) for none.

        ``signals`` holds scalars named by :attr:`signal_names` (the diagnostics at this state).
        """

    def advance(self, t: float, q: np.ndarray, qd: np.ndarray, z: np.ndarray, dt: float) -> np.ndarray:
        """z at this sample of a sampled loop, from z at the previous sample and what :meth:`applied`
        recorded there (the first sample after :meth:`reset` initialises z). Default: z."""
        return z

    def applied(self, tau: np.ndarray) -> None:
        """Note the torque commanded at this sample (held over the period). Default: nothing."""

    def observe(self, t: float, q: np.ndarray, qd: np.ndarray, z: np.ndarray) -> None:
        """Record what the law keeps outside z (a history stack) at an accepted sample. Default: nothing."""

    def reset(self) -> None:
        """Forget what :meth:`advance`, :meth:`applied` and :meth:`observe` kept (a new run)."""


class GradientLaw(UpdateLaw):
    """The paper's law (eq. (22), eq. (23)): no data term, no states.

    The controller runs it by its existing paths; this class is the interface's trivial case.
    """

    name = "gradient"

    def state_rate(self, t, q, qd, tau, z):
        return z[:0]

    def data_term(self, t, q, qd, z, theta_hat):
        return None, None, {}


class CompositeLaw(UpdateLaw):
    """Composite adaptation (Slotine & Li 1989): the gradient law plus k_p Wᵀ(W θ̂ - τ_f).

    Args:
        filter_rate: λ_f of the first-order filter f = λ_f/(s + λ_f), 1/s (> 0).
        k_p: weight of the prediction error (> 0), in units of Γ / (N m)².
        filter_order: 1 (default) or 2. With 1, W = λ_f P - Z carries the measured q̇ unfiltered
            (through λ_f P = λ_f D q̇), so noise on q̇ enters W and the stack at full bandwidth. With 2
            the pair is filtered once more, W₂ = f[W], τ_f₂ = f[τ_f]: τ_f₂ = W₂ θ holds exactly as
            τ_f = W θ does (f is linear and time-invariant; both start at 0 from rest), and white noise
            on q̇ reaches W₂ only through f (at 1 kHz and λ_f = 10 1/s its standard deviation shrinks by
            √(λ_f T / 2) ≈ 0.07): the first filter's argument (Slotine & Li 1989) applied once more.

    States z = (vec Z (n p, row-major), τ_f (n)), with order 2 followed by (vec W₂, τ_f₂) (module
    docstring). Signals: ``prediction_error`` ‖W θ̂ - τ_f‖ (N m) and ``regressor_norm`` ‖W‖_F (of the pair
    the law uses: W₂, τ_f₂ with order 2).
    """

    name = "composite"
    signal_names = ("prediction_error", "regressor_norm")

    def __init__(self, filter_rate: float = 10.0, k_p: float = 1.0, filter_order: int = 1):
        if not (np.isfinite(filter_rate) and filter_rate > 0):
            raise GainError(f"filter_rate (λ_f of the composite law's filter) must be > 0 (1/s), got {filter_rate}")
        if not (np.isfinite(k_p) and k_p > 0):
            raise GainError(f"k_p (the prediction-error weight) must be > 0, got {k_p}")
        if filter_order not in (1, 2) or isinstance(filter_order, bool):
            raise GainError(f"filter_order must be 1 or 2, got {filter_order!r}")
        self.filter_rate, self.k_p, self.filter_order = float(filter_rate), float(k_p), int(filter_order)
        self._prev = None  # (u, τ, λ_f P) of the previous sample (sampled loop)
        self._memo = None  # ((q, q̇) bytes, momentum_parts there)

    def bind(self, ctrl) -> None:
        super().bind(ctrl)
        self._memo = None  # a new regressor
        self.n_states = (self.n * self.p + self.n) * self.filter_order

    def _split(self, z):
        """(Z, τ_f) of the first filter, and with order 2 also (W₂, τ_f₂) (else None, None)."""
        n, p = self.n, self.p
        k = n * p + n
        Z, tf = z[:n * p].reshape(n, p), z[n * p:k]
        if self.filter_order == 1:
            return Z, tf, None, None
        return Z, tf, z[k:k + n * p].reshape(n, p), z[k + n * p:]

    def _parts(self, q, qd):
        """momentum_parts at (q, q̇), kept for the last state: one sampled step asks for them up to
        five times at the same state (advance, state_rate, data_term twice, observe), 7 regressor
        calls each. The same arithmetic, so the same bits; callers never write into them."""
        key = (q.tobytes(), qd.tobytes())
        memo = self._memo
        if memo is None or memo[0] != key:
            memo = self._memo = (key, momentum_parts(self.compute, q, qd))
        return memo[1]

    def _input(self, q, qd):
        """(λ_f P, u = λ_f P - Y_r) at (q, q̇)."""
        P, Yr = self._parts(q, qd)
        lP = self.filter_rate * P
        return lP, lP - Yr

    def _lP(self, q, qd):
        return self.filter_rate * self._parts(q, qd)[0]

    def filtered(self, q, qd, z) -> tuple[np.ndarray, np.ndarray]:
        """(W (n, p), τ_f (n,)) of the filtered torque equation τ_f = W θ at this state (with order 2:
        (W₂, τ_f₂), τ_f₂ = W₂ θ)."""
        Z, tf, W2, tf2 = self._split(z)
        if W2 is not None:
            return W2, tf2
        return self._lP(q, qd) - Z, tf

    def state_rate(self, t, q, qd, tau, z):
        Z, tf, W2, tf2 = self._split(z)
        lP, u = self._input(q, qd)
        lf = self.filter_rate
        rate = [(lf * (u - Z)).ravel(), lf * (tau - tf)]
        if W2 is not None:
            rate += [(lf * (lP - Z - W2)).ravel(), lf * (tf - tf2)]
        return np.concatenate(rate)

    def advance(self, t, q, qd, z, dt):
        lP, u = self._input(q, qd)
        prev, self._u_now, self._lP_now = self._prev, u, lP
        if prev is None:  # the first sample: W(0) = 0 and τ_f(0) = 0 make τ_f = W θ exact from here
            first = [lP.ravel(), np.zeros(self.n)]
            if self.filter_order == 2:
                first += [np.zeros(self.n * self.p), np.zeros(self.n)]
            return np.concatenate(first)
        u_old, tau_old, lP_old = prev
        Z, tf, W2, tf2 = self._split(z)
        lT = self.filter_rate * dt
        a = np.exp(-lT)
        beta = -np.expm1(-lT)  # 1 - a
        ramp = 1.0 - beta / lT  # the first-order hold's weight of the input's change over the period
        Z_new = a * Z + beta * u_old + ramp * (u - u_old)
        tf_new = a * tf + beta * tau_old  # τ held over the period: exact
        out = [Z_new.ravel(), tf_new]
        if W2 is not None:
            W_old, W_new = lP_old - Z, lP - Z_new  # the first filter's W at both ends: a first-order hold
            W2 = a * W2 + beta * W_old + ramp * (W_new - W_old)
            # f[τ_f] with τ_f(s) = τ + (τ_f(0) - τ) e^(-λ_f s) over the period (τ held): exact
            tf2 = a * tf2 + beta * tau_old + (tf - tau_old) * lT * a
            out += [W2.ravel(), tf2]
        return np.concatenate(out)

    def applied(self, tau):
        self._prev = (self._u_now, np.array(tau, dtype=float), self._lP_now)

    def reset(self):
        self._prev = None
        self._memo = None

    def data_term(self, t, q, qd, z, theta_hat):
        W, tf = self.filtered(q, qd, z)
        err = W @ theta_hat - tf
        k = self.k_p
        return k * (W.T @ W), k * (W.T @ tf), {"prediction_error": float(np.sqrt(err @ err)),
                                               "regressor_norm": float(np.sqrt(np.sum(W * W)))}


class ConcurrentLaw(CompositeLaw):
    """Concurrent learning (Chowdhary & Johnson 2010/2011) on the composite law's filtered data.

    θ̂̇ = -Γ⁻¹(w² Yᵀs + σθ̂ + k_p Wᵀ(Wθ̂ - τ_f) + k_c Σ_j W_jᵀ(W_j θ̂ - τ_j)) with a history
    stack of at most ``stack_size`` pairs (W_j, τ_j) of the filtered torque equation. A new
    pair is a candidate every ``record_every`` s when ‖W - W_last‖_F ≥ ``novelty`` ‖W‖_F;
    it is appended while the stack has room, and once full it replaces the pair whose
    replacement maximises λ_min(Σ W_jᵀW_j), if that increases it (the singular-value
    maximising rule of Chowdhary & Johnson 2011).

    Args:
        filter_rate, k_p, filter_order: as :class:`CompositeLaw` (the stack records the pair the law uses).
        k_c: weight of the stack (> 0).
        stack_size: the most pairs kept (≥ 1).
        record_every: the least time between candidates, s.
        novelty: relative change of W a candidate needs (≥ 0).

    Signals: the composite ones, ``stack_lambda_min`` λ_min(Σ W_jᵀW_j) and ``stack_size``.
    """

    name = "concurrent"
    signal_names = CompositeLaw.signal_names + ("stack_lambda_min", "stack_size")

    def __init__(self, filter_rate: float = 10.0, k_p: float = 1.0, k_c: float = 1.0, stack_size: int = 30,
                 record_every: float = 0.05, novelty: float = 0.1, filter_order: int = 1):
        super().__init__(filter_rate, k_p, filter_order)
        if not (np.isfinite(k_c) and k_c > 0):
            raise GainError(f"k_c (the history stack's weight) must be > 0, got {k_c}")
        if int(stack_size) < 1:
            raise GainError(f"stack_size must be >= 1, got {stack_size}")
        if not (record_every >= 0 and np.isfinite(record_every)):
            raise GainError(f"record_every must be a finite time >= 0 (s), got {record_every}")
        if not (novelty >= 0 and np.isfinite(novelty)):
            raise GainError(f"novelty must be >= 0, got {novelty}")
        self.k_c, self.stack_size = float(k_c), int(stack_size)
        self.record_every, self.novelty = float(record_every), float(novelty)
        self.reset()

    def reset(self):
        super().reset()
        self.stack: list[tuple[np.ndarray, np.ndarray]] = []
        self._t_last = -np.inf
        self._info = self._rhs = None
        self._lam = 0.0

    def _sums(self):
        p = self.p
        Hs, bs = np.zeros((p, p)), np.zeros(p)
        for W, tf in self.stack:
            Hs += W.T @ W
            bs += W.T @ tf
        return Hs, bs

    def observe(self, t, q, qd, z):
        if t < self._t_last:  # a new run (the continuous simulator does not reset the controller)
            self.reset()
        if t - self._t_last < self.record_every:
            return
        W, tf = self.filtered(q, qd, z)
        nW = float(np.sqrt(np.sum(W * W)))
        if nW == 0.0:
            return
        if self.stack:
            last = self.stack[-1][0]
            if np.sqrt(np.sum((W - last) ** 2)) < self.novelty * nW:
                return
        self._t_last = t
        pair = (W.copy(), tf.copy())
        if len(self.stack) < self.stack_size:
            self.stack.append(pair)
        else:
            Hs, _ = self._sums()
            G = W.T @ W
            best, best_lam = None, self._lam
            for j, (Wj, _) in enumerate(self.stack):
                lam = float(np.linalg.eigvalsh(Hs - Wj.T @ Wj + G)[0])
                if lam > best_lam:
                    best, best_lam = j, lam
            if best is None:
                return
            self.stack.pop(best)
            self.stack.append(pair)
        self._info, self._rhs = self._sums()
        self._lam = float(np.linalg.eigvalsh(self._info)[0])

    def data_term(self, t, q, qd, z, theta_hat):
        H, b, sig = super().data_term(t, q, qd, z, theta_hat)
        if self._info is not None:
            H = H + self.k_c * self._info
            b = b + self.k_c * self._rhs
        sig["stack_lambda_min"] = self._lam
        sig["stack_size"] = float(len(self.stack))
        return H, b, sig


# -- the physically consistent law -------------------------------------------------------------------
def _pseudo_inertia_map() -> np.ndarray:
    """L (16, 10): vec J = L π for one body, π = (m, m c, Ixx, Ixy, Iyy, Ixz, Iyz, Izz) (Pinocchio's order,
    inertia about the joint frame's origin) and J = [[Σ, m c], [m cᵀ, m]], Σ = ½ tr(I) 1 - I."""
    L = np.zeros((16, 10))
    for k in range(10):
        pi = np.zeros(10)
        pi[k] = 1.0
        m, h = pi[0], pi[1:4]
        Ixx, Ixy, Iyy, Ixz, Iyz, Izz = pi[4:]
        I = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
        J = np.zeros((4, 4))
        J[:3, :3] = 0.5 * np.trace(I) * np.eye(3) - I
        J[:3, 3] = J[3, :3] = h
        J[3, 3] = m
        L[:, k] = J.ravel()
    return L


_L = _pseudo_inertia_map()
_L_PINV = np.linalg.solve(_L.T @ _L, _L.T)  # (10, 16): π = L⁺ vec J for a symmetric J
_L_ADJ = _L @ np.linalg.inv(_L.T @ _L)  # (16, 10): vec G with L^T vec G = g, G in the range of L (symmetric)


def pseudo_inertias(theta: np.ndarray) -> np.ndarray:
    """The pseudo-inertia J_i (n_bodies, 4, 4) of each body of standard parameters θ (10 n_bodies,)."""
    return (np.asarray(theta, dtype=float).reshape(-1, 10) @ _L.T).reshape(-1, 4, 4)


def realisability_margin(theta: np.ndarray) -> np.ndarray:
    """λ_min(J_i) (n_bodies,) of each body's pseudo-inertia: > 0 iff that body's parameters are
    physically realisable (a positive mass distribution; Wensing, Kim & Slotine, RA-L 2018); its
    distance from the boundary of the realisable set in the spectral norm (kg m², kg m, kg mixed)."""
    return np.linalg.eigvalsh(pseudo_inertias(theta))[:, 0]


def _sym_fn(J: np.ndarray, f) -> np.ndarray:
    w, V = np.linalg.eigh(J)
    return (V * f(w)) @ V.T


class ConsistentLaw(UpdateLaw):
    """The natural-gradient law on pseudo-inertias (Lee, Kwon & Park, IROS 2018): estimates stay realisable.

    The paper's gradient step -Γ⁻¹ w² Yᵀs (eq. (22)) is replaced, body by body, by the natural
    gradient of the log-det barrier ψ(J) = -log det J on the body's pseudo-inertia J (4 × 4,
    linear in its 10 standard parameters π: J = L(π)):

        J̇̂_i = -γ Ĵ_i G_i Ĵ_i,    G_i the symmetric 4 × 4 with ⟨G_i, L(δπ)⟩ = (w² Y_iᵀ s)ᵀ δπ,

    γ the scalar Γ⁻¹. **Stability**: with the Bregman divergence of ψ, d(J‖Ĵ) = log det Ĵ -
    log det J + tr(Ĵ⁻¹ J) - 4, d/dt d(J_i‖Ĵ_i) = tr(Ĵ⁻¹J̇̂Ĵ⁻¹(Ĵ - J)) = -γ ⟨G_i, L(π̃_i)⟩ =
    -γ w² (Y_iᵀs)ᵀ π̃_i, so V = ½ ρᵀDρ + γ⁻¹ Σ_i d(J_i‖Ĵ_i) has V̇ = -ρᵀK_rρ exactly as
    Theorem 1's V (``tests/test_update_laws.py`` checks it). d grows without bound as Ĵ
    approaches the boundary (a singular Ĵ), so along the continuous law every Ĵ_i stays
    positive definite: every estimate is physically realisable. The σ-term of eq. (23) is not
    applied (the barrier bounds θ̂ instead).

    **Sampled step**: the geodesic step of the affine-invariant metric ⟨X, J⁻¹XJ⁻¹⟩, of which
    the law is the gradient flow: Ĵ⁺ = Ĵ^½ exp(-T γ Ĵ^½ G Ĵ^½) Ĵ^½, positive definite for
    any T in exact arithmetic (first-order consistent with the continuous law); in floating point
    while the condition number of Ĵ⁺ stays below ~1e15 (a step that makes an estimate grow by
    e^35 loses it: keep T γ ‖Ĵ^½ G Ĵ^½‖ moderate).

    **Parameterisation**: the controller's regressor must be on the standard parameters, 10 per
    body (``PinocchioRegressor(robot, base=False)``): realisability is a property of each
    body's own parameters, which the base parameters (combinations across bodies) do not
    have. The log-Cholesky parameterisation (Rucker & Wensing 2022; ``pin.LogCholeskyParameters``)
    would keep the same set by a change of variables; the natural gradient was chosen here
    because it keeps the standard parameters as the estimate (so Y, τ and metrics are those of
    the other laws) and has the exact Lyapunov function above, where a gradient in
    log-Cholesky coordinates has none of the paper's form.

    Signals: ``realisability_margin`` λ_min(Ĵ_i) per body (n_bodies,), > 0 while realisable.
    """

    name = "consistent"
    signal_names = ("realisability_margin",)
    replaces_gradient = True

    def bind(self, ctrl) -> None:
        super().bind(ctrl)
        if self.p % 10 or self.p != 10 * ctrl.n:
            raise GainError(f"law='consistent' needs the per-link parameterisation, 10 standard parameters per "
                            f"body ({10 * ctrl.n}), got {self.p}: use PinocchioRegressor(robot, base=False)")
        gi = ctrl.Gamma_inv
        if np.count_nonzero(gi - gi[0, 0] * np.eye(self.p)):
            raise GainError("law='consistent' needs a scalar Gamma_inv (γ of the natural gradient)")
        self.gain = float(gi[0, 0])

    def check_estimate(self, theta_hat: np.ndarray) -> None:
        """GainError unless every body of θ̂ (p,) is realisable (J_i ≻ 0): the law starts inside the set."""
        m = realisability_margin(theta_hat)
        if not (m > 0).all():
            k = int(np.argmin(m))
            raise GainError(f"law='consistent' needs a physically realisable theta_hat0: body {k} has "
                            f"lambda_min(J) = {m[k]:.3g} <= 0 (for instance a zero or negative mass)")

    def _G(self, g: np.ndarray) -> np.ndarray:
        return (g.reshape(-1, 10) @ _L_ADJ.T).reshape(-1, 4, 4)

    def estimate_rate(self, theta_hat: np.ndarray, g: np.ndarray) -> np.ndarray:
        """θ̂̇ (p,) of the continuous law for g = w² Yᵀ s (p,)."""
        J = pseudo_inertias(theta_hat)
        Jd = -self.gain * (J @ self._G(g) @ J)
        return (Jd.reshape(-1, 16) @ _L_PINV.T).ravel()

    def estimate_step(self, theta_hat: np.ndarray, g: np.ndarray, dt: float) -> np.ndarray:
        """θ̂ after one sampled step of length dt (the geodesic step of the class docstring)."""
        out = []
        for J, G in zip(pseudo_inertias(theta_hat), self._G(g)):
            R = _sym_fn(J, np.sqrt)
            J1 = R @ _sym_fn(R @ G @ R * (-dt * self.gain), np.exp) @ R
            out.append(_L_PINV @ (0.5 * (J1 + J1.T)).ravel())
        return np.concatenate(out)

    def state_rate(self, t, q, qd, tau, z):
        return z[:0]

    def data_term(self, t, q, qd, z, theta_hat):
        return None, None, {"realisability_margin": realisability_margin(theta_hat)}


def make_law(law, **options) -> UpdateLaw:
    """An :class:`UpdateLaw` from a name in :data:`LAWS` (with ``options``: its class's settings) or an instance.

    Raises:
        GainError: an unknown name, or settings the law does not take.
    """
    if isinstance(law, UpdateLaw):
        return law
    classes = {"gradient": GradientLaw, "composite": CompositeLaw, "concurrent": ConcurrentLaw,
               "consistent": ConsistentLaw}
    if law not in classes:
        raise GainError(f"law must be one of {', '.join(LAWS)} or a rac.controllers.update_laws.UpdateLaw, "
                        f"got {law!r}")
    try:
        return classes[law](**options)
    except TypeError as exc:
        raise GainError(f"law {law!r}: {exc}") from None
