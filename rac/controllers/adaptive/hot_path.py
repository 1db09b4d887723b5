"""The adaptive law's lean Python path: :meth:`AdaptiveController.step`, ``rates`` and ``output``
without building the analysis record.

The same equations as :meth:`AdaptiveController.evaluate` (task error eq. (8), references
eq. (27), eq. (28), eq. (29), torque eq. (18), ρ eq. (20), adaptation eq. (22) with σ of
eq. (23)), with what does not change between calls prepared once (:class:`HotPath`, built by
:meth:`HotPath.of` from the controller's settings): bound methods, the built-in task,
objective and weighting special cases, and θ̂ laid out in the regressor's standard columns
(no column copy of Y). The reference algebra is fused
(:func:`rac.controllers.references.fused_references`); the intermediates a full output needs
are kept as a :class:`HotRecord`, turned into an :class:`~.output.AdaptiveOutput` only when
read (:meth:`HotPath.materialize`). ``tests/test_fast_path.py`` pins this path to
``evaluate`` (1e-12); a change to the law goes into both, through the controller's shared
``_torque`` (eq. (18)) and ``_rate`` (eq. (22)) where possible.

Imports: numpy, pinocchio, rac.task and its sibling modules in rac.controllers; never ``rac._native``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import numpy as np
import pinocchio as pin

from ...task.objectives import Quadratic, Zero
from ...task.redundancy import gram_inverse
from ...task.tasks import Pose, TaskState
from ..adaptation import implicit_increment, inertia_at, inertia_scale_now
from ..base import _checked
from ..references import References, fused_references
from ..weighting import Constant
from .output import AdaptiveOutput

_F8 = np.dtype(float)


class HotRecord(NamedTuple):
    """The intermediates of one hot-path evaluation, for its full output (:meth:`HotPath.materialize`).

    ``x`` and ``R`` are None for a position task (x = e + x_d then); ``lg`` (λ∇H) is None for H = 0;
    ``Y`` is in the regressor's standard columns when θ̂ is embedded (:attr:`HotPath.idx`, ``embed``).
    (A NamedTuple, built in :meth:`HotPath.fast` by ``tuple.__new__`` from its fields in this order: ~1.7k
    instructions less per step than a dataclass's ``__init__``.)
    """

    x_d: Any
    x: np.ndarray | None
    R: np.ndarray | None
    e: np.ndarray
    edot: np.ndarray
    xdot: np.ndarray
    J: np.ndarray
    Jdot: np.ndarray
    A: np.ndarray  # (J Jᵀ)⁻¹
    lg: np.ndarray | None
    v: np.ndarray
    vdot: np.ndarray
    a: np.ndarray
    s: np.ndarray  # q̇ - v
    Y: np.ndarray
    w: float
    w_ratio: float
    sigma: float
    tau: np.ndarray
    theta_hat_dot: np.ndarray


_new = tuple.__new__


def _column_selection(E: np.ndarray):
    """(idx, None) when E selects columns (one 1 per column, distinct rows), else (None, E)."""
    selection = (np.count_nonzero(E) == E.shape[1] and ((E == 1.0).sum(axis=0) == 1).all()
                 and (np.count_nonzero(E, axis=1) <= 1).all())
    return (np.argmax(E, axis=0), None) if selection else (None, E)


@dataclass(slots=True)
class HotPath:
    """The constants the hot path closes over, prepared once from a controller (:meth:`of`), and the path.

    Attributes:
        kind: the task kinematics: ``"rows"`` (built-in position rows), ``"pose"`` (the built-in
            Pose) or ``"generic"`` (the task's own methods), from the task's ``native_spec()``.
        obj_kind: ``"zero"``, ``"quadratic"`` (λ M, q_C below) or ``"generic"`` (its gradient/Hessian).
        w_const: (w, 0) for a constant weighting, else None (``w_value``, ``w_ratio`` are called).
        idx: θ̂ scattered into these standard columns (Y θ̂ = Y_std θ_std), or None.
        embed: E (10 n, p) with Y = Y_std E when θ̂ is embedded densely, or None.
    """

    task: Any
    sample: Callable
    kind: str
    model: pin.Model
    data: pin.Data
    frame: int
    lwa: Any
    rows: Any
    obj_kind: str
    lamM: np.ndarray | None
    center: np.ndarray | None
    grad: Callable
    hess: Callable
    lam: float
    w_const: tuple | None
    w_value: Callable
    w_ratio: Callable
    gamma: np.ndarray  # γ (m,), for u = ẋ_d - γ e
    min_sv: float
    idx: np.ndarray | None
    embed: np.ndarray | None
    theta_std: np.ndarray | None
    wide: Callable | None  # the regressor's compute_standard
    compute: Callable  # the regressor's compute
    n: int
    p: int

    @classmethod
    def of(cls, ctrl) -> "HotPath":
        """The hot path of ``ctrl`` from its current settings (see the module docstring)."""
        task, robot = ctrl.task, ctrl.robot
        spec = task.native_spec() if hasattr(task, "native_spec") else None
        kind = spec["kind"] if spec is not None else "generic"  # built-in kinematics, or the task's own
        obj = ctrl.objective
        lamM = center = None
        if type(obj) is Zero:
            obj_kind = "zero"
        elif type(obj) is Quadratic:
            obj_kind = "quadratic"
            lamM, center = ctrl.lam * obj.M, obj.center.copy()
        else:
            obj_kind = "generic"
        wt = ctrl.weighting
        w_const = (wt.value(0.0), 0.0) if type(wt) is Constant else None  # a constant is two constants
        # regressor: θ̂ embedded in the standard layout, Y θ̂ = Y_std (E θ̂), no column copy
        reg = ctrl.regressor
        idx = embed = theta_std = wide = None
        if hasattr(reg, "compute_standard") and hasattr(reg, "standard_embedding"):
            wide = reg.compute_standard
            E = np.asarray(reg.standard_embedding(), dtype=float)
            idx, embed = _column_selection(E)
            if idx is not None:  # scatter θ̂ into these columns, gather Yᵀ s from them
                theta_std = np.zeros(E.shape[0])  # zeros off the base columns, kept so
        return cls(task=task, sample=ctrl.trajectory.sample, kind=kind, model=robot.model, data=robot.data,
                   frame=task.frame_id, lwa=pin.LOCAL_WORLD_ALIGNED, rows=task._rows, obj_kind=obj_kind, lamM=lamM,
                   center=center, grad=obj.gradient, hess=obj.hessian, lam=ctrl.lam, w_const=w_const,
                   w_value=wt.value, w_ratio=wt.ratio, gamma=np.full(task.dim, ctrl.gamma),
                   min_sv=ctrl.min_singular_value, idx=idx, embed=embed, theta_std=theta_std, wide=wide,
                   compute=reg.compute, n=ctrl.n, p=ctrl.p)

    # -- the law -------------------------------------------------------------------------
    def fast(self, ctrl, t, q, qd, th, keep: bool = True):
        """(τ, θ̂̇, :class:`HotRecord` or None without ``keep``) at one state, unchecked."""
        x_d, xd_dot, xd_ddot = self.sample(t)
        # task kinematics (eq. (1), eq. (2)) and error (eq. (8))
        kind = self.kind
        R = x = None
        if kind == "rows":
            model, data, f, lwa, rows = self.model, self.data, self.frame, self.lwa, self.rows
            pin.computeJointJacobiansTimeVariation(model, data, q, qd)
            e = pin.updateFramePlacement(model, data, f).translation[rows] - x_d
            J = pin.getFrameJacobian(model, data, f, lwa)[rows]
            Jd = pin.getFrameJacobianTimeVariation(model, data, f, lwa)[rows]
            xdot = J.dot(qd)
            edot = xdot - xd_dot
        elif kind == "pose":
            model, data, f, lwa = self.model, self.data, self.frame, self.lwa
            pin.computeJointJacobiansTimeVariation(model, data, q, qd)
            M = pin.updateFramePlacement(model, data, f)
            J = pin.getFrameJacobian(model, data, f, lwa)
            Jd = pin.getFrameJacobianTimeVariation(model, data, f, lwa)
            x, R = np.array(M.translation), np.array(M.rotation)
            p_d, R_d = Pose._split(x_d)
            E = R.dot(R_d.T)
            e = np.concatenate((x - p_d, pin.log3(E)))
            xdot = J.dot(qd)
            edot = xdot - xd_dot
            edot[3:] = pin.Jlog3(E).dot(E.T.dot(xdot[3:]) - xd_dot[3:])
        else:
            task = self.task
            st = task.evaluate(q, qd)
            e, edot = task.error(st, x_d), task.error_rate(st, x_d, xd_dot)
            J, Jd, xdot, x, R = st.J, st.Jdot, st.xdot, st.x, st.rotation
        # objective (λ∇H, λ∇²H q̇) and weighting
        obj_kind = self.obj_kind
        if obj_kind == "quadratic":
            lamM = self.lamM
            lg, lhqd = lamM.dot(q - self.center), lamM.dot(qd)
        elif obj_kind == "zero":
            lg = lhqd = None
        else:
            lam = self.lam
            lg = lam * np.asarray(self.grad(q))
            lhqd = np.asarray(self.hess(q)).dot(lam * qd)
        w_const = self.w_const
        w, wr = w_const if w_const is not None else (self.w_value(t), self.w_ratio(t))
        # references (eq. (27), eq. (28), eq. (29))
        A = gram_inverse(J, self.min_sv)
        gamma = self.gamma
        v, vdot, a, s = fused_references(J, Jd, A, xd_dot - gamma * e, xd_ddot - gamma * edot, lg, lhqd, qd, wr)
        # Y θ̂ (eq. (16)) and Yᵀ (q̇ - v) for eq. (22)
        idx, embed = self.idx, self.embed
        if idx is not None:
            Y = self.wide(q, qd, v, a)
            theta_std = self.theta_std
            theta_std[idx] = th
            Yth = Y.dot(theta_std)
        elif embed is not None:
            Y = self.wide(q, qd, v, a)
            Yth = Y.dot(embed.dot(th))
        else:
            Y = self.compute(q, qd, v, a)
            Yth = Y.dot(th)
        tau = ctrl._torque(Yth, s)  # eq. (18)
        sigma = 0.0
        if ctrl.adapt:
            g = s.dot(Y)
            if idx is not None:
                g = g[idx]
            elif embed is not None:
                g = g.dot(embed)
            if ctrl.sigma0:
                sigma = ctrl.sigma(th)  # eq. (23)
            thd = ctrl._rate(g, w * w, sigma, th)  # eq. (22)
        else:
            thd = np.zeros(self.p)
        if not keep:
            return tau, thd, None
        return tau, thd, _new(HotRecord, (x_d, x, R, e, edot, xdot, J, Jd, A, lg, v, vdot, a, s, Y, w, wr, sigma, tau,
                                          thd))

    def own_columns(self, Y: np.ndarray) -> np.ndarray:
        """Y in the regressor's own columns (as ``compute`` gives it) from the hot path's Y."""
        if self.idx is not None:
            return Y[:, self.idx]
        if self.embed is not None:
            return Y.dot(self.embed)
        return Y

    def materialize(self, ctrl, rec: HotRecord) -> AdaptiveOutput:
        """The full :class:`~.output.AdaptiveOutput` from a :class:`HotRecord`."""
        x_d, x, e = rec.x_d, rec.x, rec.e
        xd_pos = np.asarray(Pose._split(x_d)[0]) if rec.R is not None else x_d
        if x is None:  # position rows: x = e + x_d (e was formed from the frame's placement)
            x = e + x_d
        grad = np.zeros(self.n) if rec.lg is None else rec.lg / self.lam
        rho = rec.w * rec.s  # eq. (20)
        refs = References(v=rec.v, vdot=rec.vdot, a=rec.a, e=e, edot=rec.edot, J_pinv=rec.J.T.dot(rec.A), grad=grad,
                          damping=0.0)
        state = TaskState(x=x, J=rec.J, Jdot=rec.Jdot, xdot=rec.xdot, rotation=rec.R)
        return AdaptiveOutput(
            tau=rec.tau, theta_hat_dot=rec.theta_hat_dot, x=x, x_d=xd_pos, e=e,
            signals={"v": rec.v, "a": rec.a, "rho": rho, "w": rec.w, "sigma": rec.sigma, "damping": 0.0},
            refs=refs, state=state, Y=self.own_columns(rec.Y), w=rec.w, w_ratio=rec.w_ratio, rho=rho,
            sigma=rec.sigma, target=x_d,
        )

    # -- the controller's entry points on this path -----------------------------------------
    def rates(self, ctrl, t, q, qd, theta_hat):
        """τ, θ̂̇ with :class:`~rac.controllers.Controller`'s checks made cheaply on the simulators'
        usual arguments (float64 vectors of the right shapes, finite sums); anything else, and any
        failure, goes through the checked version, which names the fault."""
        try:
            ok = (q.dtype is _F8 and qd.dtype is _F8 and theta_hat.dtype is _F8 and q.shape == ctrl._shape
                  and qd.shape == ctrl._shape and theta_hat.shape == ctrl._pshape
                  and math.isfinite(t + sum(q.tolist()) + sum(qd.tolist()) + sum(theta_hat.tolist())))
        except (AttributeError, TypeError, ValueError):
            ok = False
        if ok:
            try:
                tau, thd, _ = self.fast(ctrl, t, q, qd, theta_hat, False)
            except (OverflowError, ZeroDivisionError, FloatingPointError, ValueError):
                ok = False
            else:
                ok = math.isfinite(sum(tau.tolist()) + sum(thd.tolist()))
        if not ok:
            return _rates_checked(ctrl, t, q, qd, theta_hat)
        return tau, thd

    def output(self, ctrl, t, q, qd, theta_hat) -> AdaptiveOutput:
        """evaluate's values at one state, by this path (checked)."""
        return _output_checked(ctrl, t, q, qd, theta_hat)

    def step(self, ctrl, t, q, qd, dt):
        """One sample: τ, θ̂ ← θ̂ + dt θ̂̇ (explicit Euler), or the implicit update (``update="implicit"``)."""
        if ctrl.update != "explicit":
            return self.step_implicit(ctrl, t, q, qd, dt)
        q, qd = measured(ctrl, t, q, qd, dt)
        th = ctrl.theta_hat
        tau, thd, rec = self.fast(ctrl, t, q, qd, th)
        new = th + dt * thd if self.p else th
        tl = tau.tolist()
        if not math.isfinite(sum(tl) + sum(new.tolist())):  # name the fault: a bad θ̂, τ or new θ̂
            ctrl._check_inputs(t, q, qd, th)
            ctrl._finish_step(t, tau, thd, dt)
        if not ctrl._effort_warned and ctrl._over_effort(tl):
            ctrl._check_effort(t, tau, stacklevel=4)  # the warning, once (never a clamp), at the caller of step
        ctrl.theta_hat = new
        ctrl._last_out, ctrl._last_rec = None, rec
        return tau

    def step_implicit(self, ctrl, t, q, qd, dt):
        """The implicit update (:func:`rac.controllers.adaptation.implicit_step`, update (I) of
        :mod:`rac.controllers.adaptation`) on this path's intermediates: the same τ_k = Y θ̂_{k+1}
        - K_r s_k (eq. (18)) and θ̂_{k+1}, with the checks of step."""
        q, qd = measured(ctrl, t, q, qd, dt)
        th = ctrl.theta_hat
        restart = ctrl._last_out is None and ctrl._last_rec is None  # first sample, or after reset()
        tau, thd, rec = self.fast(ctrl, t, q, qd, th)
        if ctrl.adapt:
            Y = self.own_columns(rec.Y)  # the regressor's own columns, as evaluate's Y
            D_hat = inertia_at(ctrl.inertia, ctrl.robot, q)
            c = inertia_scale_now(ctrl, D_hat, dt, restart)
            d = implicit_increment(Y, rec.s, rec.w, ctrl.Gamma_inv, D_hat, dt, rec.sigma, th, c)
            tau = tau + Y @ d
            thd = d / dt
            rec = rec._replace(tau=tau, theta_hat_dot=thd)  # last_output: the applied τ and rate
        if not math.isfinite(sum(tau.tolist()) + sum(thd.tolist())):
            ctrl._check_inputs(t, q, qd, th)  # a non-finite θ̂ is named as an input
        ctrl._check_torque(t, tau, stacklevel=6)  # finite τ; the effort warning, at the caller of step
        ctrl.theta_hat = ctrl._advanced(t, thd, dt)  # θ̂ + dt θ̂̇, refused if non-finite
        ctrl._last_out, ctrl._last_rec = None, rec
        return tau


def measured(ctrl, t, q, qd, dt):
    """(q, q̇) after the checks of Controller.step, made cheaply: float64 (n,) arrays with a finite
    sum pass at once; anything else goes through ``_check_measurement`` (which converts or names
    the fault). θ̂ (the controller's own) must be a float64 (p,) array too; its finiteness is left
    to the output test (a non-finite θ̂ gives a non-finite τ, then named)."""
    th = ctrl.theta_hat
    try:
        ok = (q.dtype is _F8 and qd.dtype is _F8 and th.dtype is _F8 and q.shape == ctrl._shape
              and qd.shape == ctrl._shape and th.shape == ctrl._pshape
              and dt > 0 and math.isfinite(t + dt + sum(q.tolist()) + sum(qd.tolist())))
    except (AttributeError, TypeError, ValueError):
        ok = False
    return (q, qd) if ok else ctrl._check_measurement(t, q, qd, dt)


def _rates_unchecked(ctrl, t, q, qd, theta_hat):
    tau, thd, _ = ctrl._hot.fast(ctrl, t, q, qd, theta_hat, False)
    return tau, thd


def _output_unchecked(ctrl, t, q, qd, theta_hat):
    hot = ctrl._hot
    return hot.materialize(ctrl, hot.fast(ctrl, t, q, qd, theta_hat)[2])


_rates_checked = _checked(_rates_unchecked, "rates")  # Controller's input and output checks around them
_output_checked = _checked(_output_unchecked, "output")
