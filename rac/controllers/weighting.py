"""Time weighting functions w_t of eq. (20) to eq. (27) and section 6.6.

The controller uses ρ = w_t (q̇ - v) (eq. (20)); the reference acceleration needs
ẇ_t / w_t (eq. (27)). Each weighting has ``value(t)`` and ``ratio(t)`` = ẇ_t / w_t
(exact, not a finite difference) and ``derivative(t)`` = ẇ_t.

**Sampled controllers and w_max.** The adaptation gain seen by the closed loop
grows like w_t² (θ̂̇ = -Γ⁻¹ Yᵀ (q̇ - v) w_t², eq. (22)), and the fast mode of the
velocity error / parameter error pair oscillates at about

    ω_f ≈ w_t √(λ_max(Y Γ⁻¹ Yᵀ) / λ_min(D))   (rad/s).

A controller sampled at period T (zero-order hold, explicit update) is stable only
while ω_f T stays below about 1 (it is unstable past 2). The paper's w_t grows
without bound, so every sampled implementation eventually fails; cap it with
:class:`Saturated`, choosing

    w_max ≈ 0.5 / (T √(λ_max(Y Γ⁻¹ Yᵀ) / λ_min(D)))

for the largest |Y| expected along the task. :func:`safe_w_max` evaluates this. It is
a rule of thumb from one probe state, not a guarantee: the velocity loop must be
sampled fast enough too (T · λ_max(M⁻¹K_r) well below 1; shape K_r like M for arms
with light wrists, see scripts/panda_loop.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import _checks as chk


class Weighting:
    """Interface: value(t) = w_t > 0, ratio(t) = ẇ_t / w_t."""

    def value(self, t: float) -> float:  # pragma: no cover - interface
        raise NotImplementedError

    def ratio(self, t: float) -> float:  # pragma: no cover - interface
        raise NotImplementedError

    def derivative(self, t: float) -> float:
        """ẇ_t."""
        return self.ratio(t) * self.value(t)

    def native_spec(self) -> dict | None:
        """This weighting as plain data for a native backend: ``{"kind": ..., parameter: value}``
        (``constant``: c; ``power``: alpha; ``exponential``: b; ``paper``: b, c, k_exp, k_pow;
        :class:`Saturated` adds its own); None for any other weighting (a user's, or a subclass of
        a built-in one, whose methods may differ)."""
        kind, names = _NATIVE.get(type(self), (None, ()))
        if kind is None:
            return None
        return {"kind": kind, **{k: float(getattr(self, k)) for k in names}}


@dataclass(frozen=True)
class Constant(Weighting):
    """w_t = c (default 1: the unweighted law, used by the non-adaptive variant of section 6.4)."""

    c: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "c", chk.positive(self.c, "Constant weighting c"))

    def value(self, t):
        return self.c

    def ratio(self, t):
        return 0.0


@dataclass(frozen=True)
class Power(Weighting):
    """w_t = (t + 1)^(1+α), α > 0 (eq. (25))."""

    alpha: float = 0.1

    def __post_init__(self):
        object.__setattr__(self, "alpha", chk.positive(self.alpha, "Power weighting alpha", what=" (eq. (25))"))

    def value(self, t):
        try:
            return (t + 1.0) ** (1.0 + self.alpha) if t > -1.0 else _before_start("Power", t)
        except OverflowError:
            return math.inf

    def ratio(self, t):
        return (1.0 + self.alpha) / (t + 1.0)


@dataclass(frozen=True)
class Exponential(Weighting):
    """w_t = exp(b t), b > 0 (Corollary 1)."""

    b: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "b", chk.positive(self.b, "Exponential weighting b"))

    def value(self, t):
        try:
            return math.exp(self.b * t)
        except OverflowError:
            return math.inf

    def ratio(self, t):
        return self.b


@dataclass(frozen=True)
class PaperWeighting(Weighting):
    """w_t⁻¹ = k_e exp(-b t) + k_p (t + 1)^(-c) (section 6.6; b = 2, c = 1.1, k_e = 0.1, k_p = 0.02).

    w_0 = 1/(k_e + k_p) ≈ 8.33, and w_t ≈ 700 at t = 10 s. ẇ/w = -(d w⁻¹/dt) / w⁻¹.
    """

    b: float = 2.0
    c: float = 1.1
    k_exp: float = 0.1
    k_pow: float = 0.02

    def __post_init__(self):
        for name, check in (("b", chk.positive), ("c", chk.positive), ("k_exp", chk.nonnegative),
                            ("k_pow", chk.positive)):
            object.__setattr__(self, name, check(getattr(self, name), f"PaperWeighting {name}"))

    def inverse(self, t):
        if not t > -1.0:
            _before_start("PaperWeighting", t)
        try:
            return self.k_exp * math.exp(-self.b * t) + self.k_pow * (t + 1.0) ** (-self.c)
        except OverflowError:
            return math.inf

    def value(self, t):
        inv = self.inverse(t)
        return 1.0 / inv if inv > 0 else math.inf

    def ratio(self, t):
        if not self.inverse(t) > 0:
            return 0.0  # w_t has overflowed: its ratio tends to (1 + c) / t -> 0
        dinv = -self.b * self.k_exp * math.exp(-self.b * t) - self.c * self.k_pow * (t + 1.0) ** (-self.c - 1.0)
        return -dinv / self.inverse(t)


@dataclass(frozen=True)
class Saturated(Weighting):
    """min(w_t, w_max): any weighting capped at w_max (ẇ = 0 once capped).

    The cap makes the law implementable by a sampled controller; see the module
    docstring and :func:`safe_w_max` for choosing w_max from the sample period.
    """

    base: Weighting
    w_max: float

    def __post_init__(self):
        if not isinstance(self.base, Weighting):
            raise chk.bad("Saturated base", self.base, "a Weighting")
        object.__setattr__(self, "w_max", chk.positive(self.w_max, "w_max"))

    def value(self, t):
        return min(self.base.value(t), self.w_max)

    def ratio(self, t):
        return 0.0 if self.base.value(t) >= self.w_max else self.base.ratio(t)

    def native_spec(self) -> dict | None:
        """``{"kind": "saturated", "w_max": w_max, "base": the base's native_spec() or None}``; None in
        a subclass."""
        if type(self) is not Saturated:
            return None
        describe = getattr(self.base, "native_spec", None)
        return {"kind": "saturated", "w_max": float(self.w_max), "base": describe() if describe is not None else None}


#: the built-in weightings a native backend implements: kind and parameters of Weighting.native_spec
_NATIVE = {Constant: ("constant", ("c",)), Power: ("power", ("alpha",)), Exponential: ("exponential", ("b",)),
           PaperWeighting: ("paper", ("b", "c", "k_exp", "k_pow"))}


def _before_start(kind: str, t: float):
    raise chk.bad("t", t, f"> -1 s for the {kind} weighting (it is defined for t >= 0)")


@chk.renamed_argument("period", "dt")
def safe_w_max(dt: float, Y: np.ndarray, Gamma_inv: np.ndarray, D: np.ndarray, margin: float = 0.5) -> float:
    """w_max = margin / (T √(λ_max(Y Γ⁻¹ Yᵀ) / λ_min(D))) for the control period T = ``dt`` (s).

    ``Y`` (n, p) should be the largest regressor expected along the task, ``D`` (n, n) the
    inertia matrix there.
    """
    dt, margin = chk.positive(dt, "dt", what=" (s)"), chk.positive(margin, "margin")
    Y = chk.check_finite(chk.as_array(Y, "Y"), "Y")
    if Y.ndim != 2 or Y.size == 0:
        raise chk.ShapeError(f"Y must be a non-empty matrix (n, p), got shape {Y.shape}")
    n, p = Y.shape
    Gamma_inv = chk.gain_matrix(Gamma_inv, p, "Gamma_inv")
    D = chk.gain_matrix(D, n, "D")
    lam_y = float(np.linalg.eigvalsh(Y @ Gamma_inv @ Y.T)[-1])
    lam_d = float(np.linalg.eigvalsh(D)[0])
    if not lam_y > 0:
        raise chk.bad("Y", Y, "a regressor with Y Gamma^-1 Y^T != 0 (here it is zero: no w_max bound)")
    return margin / (dt * math.sqrt(lam_y / lam_d))

