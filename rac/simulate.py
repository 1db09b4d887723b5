"""Closed-loop simulation: plant + controller, integrated as one ODE.

State y = (q, q̇, θ̂) (n + n + p). The controller's θ̂ is part of the state, so
an error-controlled integrator treats the adaptation law like the mechanics.

Integrators:

* ``"dopri5"`` (default): Dormand-Prince 5(4) with error control (rtol, atol) and
  FSAL; each output period is reached exactly. This is the default because the
  paper's weighting makes the loop stiff late in the run: the adaptation gain
  grows like w_t² (w_t ≈ 700 at 10 s), and a fixed RK4 step of 1 ms is then
  outside its stability region and blows up.
* ``"rk4"``: classical fixed-step Runge-Kutta, ``substeps`` steps per output period.

A run that leaves the admissible region (non-finite state, |q̇| or |θ̂| above a
bound, a singular Jacobian, a collapsing step) stops with
:class:`~rac.errors.SimulationDivergedError`, which says when and why and carries
the result up to the last good sample. Joint-limit violations of the plant are not
errors: they are counted and reported in the result.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .controller import AdaptiveController
from .errors import RacError, SimulationDivergedError, SingularJacobianError
from .lyapunov import lyapunov
from .plant import Plant

# Dormand-Prince 5(4) tableau
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
_A = [
    [],
    [1 / 5],
    [3 / 40, 9 / 40],
    [44 / 45, -56 / 15, 32 / 9],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
    [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
]
_B5 = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0])
_B4 = np.array([5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40])
_E = _B5 - _B4


@dataclass
class SimulationResult:
    """Sampled closed-loop run. Arrays have the sample index first.

    Attributes:
        t: (N,) s.   q, qd: (N, n).   tau: (N, n).   theta_hat: (N, p).
        x: (N, k) task position (k = m, or 3 for a Pose task).   x_d: (N, k).
        e: (N, m) task error (eq. 8).   v: (N, n) reference velocity.
        w: (N,) weighting w_t.   V: (N,) Lyapunov function of Theorem 1 (NaN if θ unknown).
        theta_true: (p,) the plant's parameters in the controller's parameterisation, or None.
        joint_limit_violations: number of times a joint left its [lower, upper] range.
        joint_limit_samples: number of samples with some joint outside its range.
        info: settings and facts of the run (integrator, steps, wall time...).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    theta_hat: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    e: np.ndarray
    v: np.ndarray
    w: np.ndarray
    V: np.ndarray
    theta_true: np.ndarray | None = None
    joint_limit_violations: int = 0
    joint_limit_samples: int = 0
    joint_names: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    _ARRAYS = ("t", "q", "qd", "tau", "theta_hat", "x", "x_d", "e", "v", "w", "V")

    def save(self, path: str | Path) -> Path:
        """Write a ``.npz`` file (arrays + JSON metadata); returns the path."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "format": "rac.SimulationResult/1",
            "joint_limit_violations": self.joint_limit_violations,
            "joint_limit_samples": self.joint_limit_samples,
            "joint_names": list(self.joint_names),
            "info": self.info,
        }
        arrays = {k: getattr(self, k) for k in self._ARRAYS}
        if self.theta_true is not None:
            arrays["theta_true"] = self.theta_true
        np.savez_compressed(path, meta=np.array(json.dumps(meta, default=float)), **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "SimulationResult":
        """Read a file written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no result file {path}")
        with np.load(path, allow_pickle=False) as z:
            if "meta" not in z:
                raise ValueError(f"{path} is not a rac result file (no metadata)")
            meta = json.loads(str(z["meta"]))
            if meta.get("format") != "rac.SimulationResult/1":
                raise ValueError(f"{path}: unknown result format {meta.get('format')!r}")
            kw = {k: z[k] for k in cls._ARRAYS}
            theta_true = z["theta_true"] if "theta_true" in z else None
        return cls(**kw, theta_true=theta_true, joint_limit_violations=meta["joint_limit_violations"],
                   joint_limit_samples=meta["joint_limit_samples"], joint_names=meta["joint_names"],
                   info=meta["info"])

    def __len__(self) -> int:
        return len(self.t)


def _singular(t: float, q: np.ndarray, exc: SingularJacobianError) -> SimulationDivergedError:
    return SimulationDivergedError(t, f"{exc} at q = {np.array2string(q, precision=4)}")


def _no_check(t, y) -> None:
    pass


class _Closed:
    """The closed-loop right-hand side with divergence checks."""

    def __init__(self, ctrl: AdaptiveController, plant: Plant, qd_max: float, theta_max: float):
        self.ctrl, self.plant = ctrl, plant
        self.n, self.p = ctrl.n, ctrl.p
        self.qd_max, self.theta_max = qd_max, theta_max
        self.nfev = 0

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        n = self.n
        q, qd, th = y[:n], y[n:2 * n], y[2 * n:]
        try:
            out = self.ctrl.evaluate(t, q, qd, th)
        except SingularJacobianError as exc:
            raise _singular(t, q, exc) from exc
        qdd = self.plant.acceleration(t, q, qd, out.tau)
        self.nfev += 1
        return np.concatenate([qd, qdd, out.theta_hat_dot])

    def check(self, t: float, y: np.ndarray) -> None:
        n = self.n
        if not np.isfinite(y).all():
            bad = np.flatnonzero(~np.isfinite(y))
            raise SimulationDivergedError(t, f"non-finite state component(s) {self._names(bad)}")
        qd = y[n:2 * n]
        k = int(np.argmax(np.abs(qd)))
        if abs(qd[k]) > self.qd_max:
            raise SimulationDivergedError(t, f"|qd[{k}]| = {abs(qd[k]):.3g} exceeds qd_max = {self.qd_max:.3g}")
        th = y[2 * n:]
        if th.size and np.max(np.abs(th)) > self.theta_max:
            k = int(np.argmax(np.abs(th)))
            raise SimulationDivergedError(t, f"|theta_hat[{k}]| = {abs(th[k]):.3g} exceeds theta_max = {self.theta_max:.3g}")

    def _names(self, idx) -> str:
        n = self.n
        out = []
        for i in idx[:6]:
            out.append(f"q[{i}]" if i < n else f"qd[{i - n}]" if i < 2 * n else f"theta_hat[{i - 2 * n}]")
        return ", ".join(out)


def _dopri_segment(f, t0, y0, k0, t1, h, rtol, atol, max_step, h_min, stats, check):
    """Integrate from t0 to exactly t1 with error control. Returns (y, k_first_stage, h)."""
    t, y, k1 = t0, y0, k0
    while t < t1:
        h = min(h, max_step, t1 - t)
        last = t + h >= t1 * (1 - 1e-15) or (t1 - t - h) < 1e-14
        if last:
            h = t1 - t
        K = [k1]
        for s in range(1, 7):
            ys = y + h * sum(a * K[j] for j, a in enumerate(_A[s]) if a)
            K.append(f(t + _C[s] * h, ys))
        y_new = y + h * sum(b * K[j] for j, b in enumerate(_B5) if b)
        err_vec = h * sum(e * K[j] for j, e in enumerate(_E) if e)
        scale = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
        err = float(np.sqrt(np.mean((err_vec / scale) ** 2)))
        if not np.isfinite(err):
            for j, kj in enumerate(K):
                if not np.isfinite(kj).all():
                    raise SimulationDivergedError(
                        t + _C[j] * h, f"non-finite derivative (stage {j}) from the state at t = {t:.6g} s")
            err = np.inf
        if err <= 1.0:
            t = t1 if last else t + h
            y = y_new
            k1 = K[6]  # FSAL
            stats["accepted"] += 1
            stats["h_min_used"] = min(stats["h_min_used"], h)
            check(t, y)
            fac = 5.0 if err == 0 else min(5.0, max(0.2, 0.9 * err ** -0.2))
        else:
            stats["rejected"] += 1
            fac = max(0.1, 0.9 * err ** -0.2) if np.isfinite(err) else 0.1
        h = h * fac
        if stats["accepted"] + stats["rejected"] > stats["max_steps"]:
            raise SimulationDivergedError(
                t, f"more than {stats['max_steps']} integration steps (current step {h:.2e} s): the closed loop is "
                "too stiff or discontinuous here (for eq. (23)'s jump in sigma, set sigma_width > 0)")
        if h < h_min:
            raise SimulationDivergedError(t, f"step size fell below {h_min:.1e} s (stiff or discontinuous dynamics)")
    return y, k1, h


def _rk4_segment(f, t0, y0, t1, substeps, check):
    h = (t1 - t0) / substeps
    t, y = t0, y0
    for _ in range(substeps):
        k1 = f(t, y)
        k2 = f(t + h / 2, y + h / 2 * k1)
        k3 = f(t + h / 2, y + h / 2 * k2)
        k4 = f(t + h, y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
        check(t, y)
    return y


def _start(controller, plant, q0, qd0, theta_true):
    """Validated initial state (copies) and the plant's θ for V."""
    n = controller.n
    q0 = controller.robot.check_q(q0, "q0").copy()
    qd0 = np.zeros(n) if qd0 is None else controller.robot.check_q(qd0, "qd0").copy()
    if plant.n != n:
        raise ValueError(f"plant has {plant.n} joints, controller {n}")
    if theta_true is None and hasattr(controller.regressor, "parameters_of"):
        theta_true = controller.regressor.parameters_of(plant.robot)
    return q0, qd0, None if theta_true is None else np.asarray(theta_true, dtype=float)


def simulate(
    controller: AdaptiveController,
    plant: Plant,
    q0,
    qd0=None,
    duration: float = 10.0,
    *,
    output_period: float = 1e-3,
    method: str = "dopri5",
    rtol: float = 1e-7,
    atol: float = 1e-9,
    max_step: float = np.inf,
    substeps: int = 1,
    qd_max: float = 1e3,
    theta_max: float = 1e6,
    theta_true=None,
    max_steps: int = 500_000,
) -> SimulationResult:
    """Simulate the closed loop from (q0, q̇0, θ̂(0) = controller.theta_hat0).

    Args:
        controller: the controller (its ``theta_hat`` attribute is not touched).
        plant: the simulated arm (same joint structure as the controller's robot).
        q0, qd0: initial joint state (n,) (qd0 defaults to zeros).
        duration: s.
        output_period: sampling period of the result (s).
        method: ``"dopri5"`` (adaptive, default) or ``"rk4"`` (fixed step).
        rtol, atol: tolerances of ``dopri5``.
        max_step: largest ``dopri5`` step (s).
        substeps: ``rk4`` steps per output period.
        qd_max: bound on |q̇_i| (rad/s or m/s); exceeding it is divergence.
        theta_max: bound on |θ̂_i|; exceeding it is divergence.
        max_steps: budget of integration steps (accepted + rejected); exceeding it stops the
            run with SimulationDivergedError (a stiff or discontinuous closed loop).
        theta_true: the plant's θ in the controller's parameterisation, for V; by default
            ``controller.regressor.parameters_of(plant.robot)`` when available.

    Raises:
        SimulationDivergedError: see the module docstring (with ``partial`` results).
    """
    n, p = controller.n, controller.p
    q0, qd0, theta_true = _start(controller, plant, q0, qd0, theta_true)
    if method not in ("dopri5", "rk4"):
        raise ValueError(f"unknown method {method!r}: choose 'dopri5' or 'rk4'")
    if not (duration > 0 and output_period > 0):
        raise ValueError("duration and output_period must be > 0")

    n_out = int(round(duration / output_period)) + 1
    times = np.linspace(0.0, (n_out - 1) * output_period, n_out)
    Y = np.empty((n_out, 2 * n + p))
    y = np.concatenate([q0, qd0, controller.theta_hat0])
    Y[0] = y
    rhs = _Closed(controller, plant, qd_max, theta_max)
    stats = {"accepted": 0, "rejected": 0, "h_min_used": np.inf, "max_steps": max_steps}
    wall0 = time.perf_counter()
    done = 1
    try:
        rhs.check(0.0, y)
        if method == "dopri5":
            k = rhs(0.0, y)
            h = min(output_period, 1e-4)
            for i in range(1, n_out):
                y, k, h = _dopri_segment(rhs, times[i - 1], y, k, times[i], h, rtol, atol, max_step,
                                         1e-12 * max(1.0, duration), stats, rhs.check)
                Y[i] = y
                done = i + 1
        else:
            for i in range(1, n_out):
                y = _rk4_segment(rhs, times[i - 1], y, times[i], substeps, rhs.check)
                Y[i] = y
                done = i + 1
    except SimulationDivergedError as err:
        err.partial = _postprocess(controller, plant, times[:done], Y[:done], theta_true, stats,
                                   time.perf_counter() - wall0, method, rtol, atol, rhs.nfev, complete=False)
        raise
    wall = time.perf_counter() - wall0
    return _postprocess(controller, plant, times, Y, theta_true, stats, wall, method, rtol, atol, rhs.nfev)


def simulate_sampled(
    controller: AdaptiveController,
    plant: Plant,
    q0,
    qd0=None,
    duration: float = 1.0,
    *,
    period: float = 1e-3,
    substeps: int = 10,
    qd_max: float = 1e3,
    theta_max: float = 1e6,
    theta_true=None,
) -> SimulationResult:
    """Simulate a sampled torque loop: ``controller.step`` every ``period`` s, τ held
    (zero-order hold) while the plant is integrated by RK4 in ``substeps`` steps.

    This is how the controller runs on a real arm; compare with :func:`simulate`
    (the continuous closed loop) to see what sampling costs. ``controller.theta_hat``
    is reset to θ̂(0) first and holds the final estimate afterwards. The result has one
    sample per period; ``theta_hat[k]`` is the estimate used for ``tau[k]``.

    Raises:
        SimulationDivergedError: non-finite state, |q̇| or |θ̂| above the bounds, or a
            singular Jacobian, with the time and the partial result.
    """
    n, p = controller.n, controller.p
    q, qd, theta_true = _start(controller, plant, q0, qd0, theta_true)
    if not (duration > 0 and period > 0 and substeps >= 1):
        raise ValueError("duration and period must be > 0 and substeps >= 1")
    n_out = int(round(duration / period)) + 1
    times = np.arange(n_out) * period
    Y = np.empty((n_out, 2 * n + p))
    checker = _Closed(controller, plant, qd_max, theta_max)
    controller.reset()
    wall0 = time.perf_counter()
    done = 0

    def acc(t, x, tau):
        return np.concatenate([x[n:], plant.acceleration(t, x[:n], x[n:], tau)])

    try:
        for k in range(n_out):
            t = times[k]
            x = np.concatenate([q, qd])
            Y[k] = np.concatenate([x, controller.theta_hat])
            checker.check(t, Y[k])
            done = k + 1
            if k == n_out - 1:
                break
            try:
                tau = controller.step(t, q, qd, period)
            except SingularJacobianError as exc:
                raise _singular(t, q, exc) from exc
            # RK4 on the plant with τ held; the full state is checked once per period above
            x = _rk4_segment(lambda s, z: acc(s, z, tau), t, x, t + period, substeps, _no_check)
            q, qd = x[:n], x[n:]
    except SimulationDivergedError as err:
        err.partial = _postprocess(controller, plant, times[:done], Y[:done], theta_true, _NO_STATS,
                                   time.perf_counter() - wall0, f"sampled {period:g} s", None, None, 0,
                                   complete=False)
        raise
    return _postprocess(controller, plant, times, Y, theta_true, _NO_STATS, time.perf_counter() - wall0,
                        f"sampled {period:g} s", None, None, 0)


_NO_STATS = {"accepted": 0, "rejected": 0, "h_min_used": np.inf}


def _postprocess(ctrl, plant, times, Ys, theta_true, stats, wall, method, rtol, atol, nfev, complete=True):
    n = ctrl.n
    N = len(times)
    q, qd, th = Ys[:, :n].copy(), Ys[:, n:2 * n].copy(), Ys[:, 2 * n:].copy()
    k = 3 if ctrl.task.dim == 6 else ctrl.task.dim
    tau = np.full((N, n), np.nan)
    x = np.full((N, k), np.nan)
    x_d = np.full((N, k), np.nan)
    e = np.full((N, ctrl.task.dim), np.nan)
    v = np.full((N, n), np.nan)
    w = np.full(N, np.nan)
    V = np.full(N, np.nan)
    G = np.linalg.inv(ctrl.Gamma_inv)
    for i in range(N):
        try:
            out = ctrl.evaluate(times[i], q[i], qd[i], th[i])
        except RacError:
            continue
        tau[i], v[i], e[i], w[i] = out.tau, out.refs.v, out.refs.e, out.w
        x[i] = out.state.x
        xd = out.x_d
        x_d[i] = np.asarray(xd.translation) if hasattr(xd, "translation") else xd
        if theta_true is not None:
            V[i] = lyapunov(ctrl, plant.mass_matrix(q[i]), out, th[i], theta_true, G)
    lo, hi = plant.robot.lower_limits, plant.robot.upper_limits
    outside = (q < lo - 1e-12) | (q > hi + 1e-12)
    any_out = outside.any(axis=1)
    entries = int(outside[0].sum() + np.sum(outside[1:] & ~outside[:-1]))
    info = {
        "method": method,
        "rtol": rtol,
        "atol": atol,
        "steps_accepted": stats["accepted"],
        "steps_rejected": stats["rejected"],
        "smallest_step": stats["h_min_used"] if np.isfinite(stats["h_min_used"]) else None,
        "rhs_evaluations": nfev,
        "wall_time_s": wall,
        "complete": complete,
    }
    return SimulationResult(
        t=np.asarray(times, dtype=float), q=q, qd=qd, tau=tau, theta_hat=th, x=x, x_d=x_d, e=e, v=v, w=w, V=V,
        theta_true=None if theta_true is None else np.asarray(theta_true, dtype=float),
        joint_limit_violations=entries, joint_limit_samples=int(any_out.sum()),
        joint_names=ctrl.robot.joint_names, info=info,
    )
