"""The adaptive law's native backend: the only module of rac that imports the native core ``rac._native``.

:func:`build` describes an :class:`~rac.controllers.AdaptiveController` to the core: each part
says what it is through its public ``native_spec()`` (plain data: a kind and its numbers), the
controller gives its gains (eq. (9), eq. (18), eq. (22), eq. (23)) and the robot its Pinocchio
model; :func:`core_params` turns these into the core's ``CoreParams`` fields by name. A part
without a description (a user's path, objective, weighting, task or regressor), a damped
controller or an arm the core cannot take keeps the controller in Python, with the reason.

:class:`NativeBackend` is then the controller's path for ``step`` (explicit and implicit),
``rates`` and ``output``: one native call each, with the checks of the Python path made in C++
(its :class:`rac._native.Code` turned into rac's exceptions here, with the Python path's
messages), and :meth:`NativeBackend.closed_loop` the continuous closed loop's right-hand side
in one call for a rigid-body plant (:class:`rac.robot.dynamics.RigidBodyDynamics`).
``tests/test_native.py`` and ``tests/test_native_rhs.py`` pin it to the Python path.
"""

from __future__ import annotations

import numpy as np

from ... import _native
from ...errors import NonFiniteError, SingularJacobianError
from ..adaptation import inertia_at, inertia_scale_now
from .hot_path import measured
from .output import LazyOutput

Code = _native.Code
_NO_MATRIX = np.zeros((0, 0))  # the native implicit step then forms D̂ = M(q) itself
_empty = np.empty  # bound once: the native step's output buffers are allocated per call
_EFFORT, _SHAPE = int(Code.EFFORT), int(Code.SHAPE)
#: what Core.run_sampled writes at an output sample, in its argument order (NativeBackend.closed_loop_step's block)
_BLOCK_RECORDS = ("tau", "x", "x_d", "e", "v", "a", "rho", "w", "sigma", "tau_applied")
_INPUT_CODES = frozenset(map(int, (Code.SHAPE, Code.NONFINITE, Code.TOO_LARGE, Code.BAD_DT, Code.BAD_INPUT)))


def native_available() -> bool:
    """True when the native core is built, loadable and current (see README, "Performance")."""
    return _native.available()


def native_unavailable_reason() -> str:
    """Why the native core cannot be used ("" when it can), with the command that builds it."""
    return _native.unavailable_reason()


def _spec(part, *args):
    describe = getattr(part, "native_spec", None)
    return describe(*args) if describe is not None else None


def _placement_row(H) -> np.ndarray:
    """A homogeneous (4, 4) placement as the core's 12 numbers (rotation row by row, translation)."""
    H = np.asarray(H, dtype=float)
    return np.concatenate([H[:3, :3].reshape(9), H[:3, 3]])


def _path_params(spec: dict) -> np.ndarray:
    kind = spec["kind"]
    if kind == "circle":
        return np.concatenate([spec["center"], spec["u"], spec["w"], [spec["radius"], spec["omega"], spec["phase"]]])
    if kind == "fixed":
        return np.asarray(spec["x"], dtype=float)
    if kind == "minimum_jerk":
        return np.concatenate([np.asarray(spec["start"], float), np.asarray(spec["goal"], float), [spec["duration"]]])
    return np.concatenate([np.asarray(spec["rotation"]).reshape(9), np.asarray(spec["translation"])])  # fixed_pose


_WEIGHTING_PARAMS = {"constant": ("c",), "power": ("alpha",), "exponential": ("b",),
                     "paper": ("b", "c", "k_exp", "k_pow")}


def _weighting(weighting) -> dict:
    """CoreParams' weighting fields, or ValueError naming a weighting the core does not implement."""
    spec, saturated, w_max, named = _spec(weighting), False, 0.0, weighting
    if spec is not None and spec["kind"] == "saturated":
        saturated, w_max, spec, named = True, float(spec["w_max"]), spec["base"], getattr(weighting, "base", weighting)
    if spec is None or spec["kind"] not in _WEIGHTING_PARAMS:
        raise ValueError(f"the weighting is a {type(named).__name__} (not a built-in one): it runs in Python")
    values = [spec[k] for k in _WEIGHTING_PARAMS[spec["kind"]]]
    return {"weighting": spec["kind"], "weighting_params": np.array(values + [0.0] * (4 - len(values))),
            "saturated": saturated, "w_max": w_max}


def embedding(regressor, robot) -> np.ndarray:
    """E (10 n, p) with Y = Y_std E, from the regressor's ``native_spec(robot)`` (or, for a user's
    regressor, its public ``standard_embedding()``); ValueError when it has neither."""
    if hasattr(regressor, "native_spec"):
        spec = regressor.native_spec(robot)
        if spec is not None:
            return np.asarray(spec["embedding"], dtype=float)
    elif hasattr(regressor, "standard_embedding"):
        if getattr(regressor, "robot", robot).model.nv != robot.model.nv:
            raise ValueError("the regressor was built for another robot")
        return np.asarray(regressor.standard_embedding(), dtype=float)
    raise ValueError(f"the regressor is a {type(regressor).__name__} (not PinocchioRegressor or RPRRegressor): "
                     "it runs in Python")


def core_params(ctrl) -> dict:
    """The core's CoreParams fields for ``ctrl``, or ValueError with the reason it runs in Python."""
    robot, task, n = ctrl.robot, ctrl.task, ctrl.n
    model_arrays = _native.model_arrays(robot.model)  # ValueError: a joint the core does not implement
    if getattr(ctrl, "damping", None) is not None:
        raise ValueError("the damped mode (damping=...) runs in Python")
    ts = _spec(task)
    if ts is None:
        raise ValueError(f"the task is a user-defined {type(task).__name__}: it runs in Python")
    rows = tuple(ts["rows"])
    if not rows or rows != tuple(range(rows[0], rows[0] + len(rows))):
        raise ValueError("the task's rows are not contiguous")
    ps = _spec(ctrl.trajectory)
    if ps is None:
        raise ValueError(f"the path is a {type(ctrl.trajectory).__name__} (not Circle, Fixed or MinimumJerk): "
                         "it runs in Python")
    if (ps["kind"] == "fixed_pose") != (ts["kind"] == "pose"):
        raise ValueError("a Pose task needs a Fixed SE3 target on the native path")
    weighting = _weighting(ctrl.weighting)
    obj = ctrl.objective
    os_ = _spec(obj)
    if os_ is not None and os_["kind"] == "zero":
        objective = {"quadratic": False, "lam_M": np.zeros((n, n)), "center": np.zeros(n)}
    elif os_ is not None and os_["kind"] == "quadratic":
        objective = {"quadratic": True, "lam_M": ctrl.lam * os_["M"], "center": np.asarray(os_["center"], dtype=float)}
    else:
        raise ValueError(f"the objective is a {type(obj).__name__} (not Zero or Quadratic): it runs in Python")
    E = embedding(ctrl.regressor, robot)
    if E.shape != (10 * n, ctrl.p):
        raise ValueError(f"the regressor's embedding has shape {E.shape}, expected ({10 * n}, {ctrl.p})")
    return {"model": model_arrays, "task": ts["kind"], "frame_parent": int(ts["frame_parent_joint"]),
            "frame_placement": _placement_row(ts["frame_placement"]), "row0": int(rows[0]), "dim": len(rows),
            "path": ps["kind"], "path_params": np.asarray(_path_params(ps), dtype=float), **weighting, **objective,
            "gamma": ctrl.gamma, "lam": ctrl.lam, "min_singular_value": ctrl.min_singular_value,
            "K_r": ctrl.K_r, "Gamma_inv": ctrl.Gamma_inv, "theta_bar": ctrl.theta_bar, "sigma0": ctrl.sigma0,
            "sigma_width": ctrl.sigma_width, "adapt": bool(ctrl.adapt), "embedding": E,
            "effort": np.asarray(ctrl._effort_limits(), dtype=float)}


def build(ctrl, dynamic_size: bool = False) -> tuple[NativeBackend | None, str]:
    """(the native backend of ``ctrl``, "") when the core implements it, else (None, the reason).

    The core takes its fixed-size path up to ``rac._native.FIXED_MAX_JOINTS`` joints and its
    dynamic-size path above; ``dynamic_size=True`` takes the latter for any n (benchmarks, tests)."""
    if not _native.available():
        return None, _native.unavailable_reason()
    try:
        params = core_params(ctrl)
        if dynamic_size:
            params["dynamic_size"] = True
        return NativeBackend(_native.make_core(params), ctrl.n, ctrl.p), ""
    except ValueError as exc:
        return None, str(exc)


class NativeBackend:
    """A controller's path through the native core (see the module docstring); ``core`` is the extension's ``Core``."""

    __slots__ = ("core", "n", "p")

    def __init__(self, core, n: int, p: int):
        self.core, self.n, self.p = core, n, p

    def step(self, ctrl, t, q, qd, dt):
        """One sample: τ, θ̂ ← θ̂ + dt θ̂̇ (explicit Euler) in one native call, or the implicit update."""
        if ctrl.update != "explicit":
            return self.step_implicit(ctrl, t, q, qd, dt)
        core = self.core
        tau, th_new = _empty(self.n), _empty(self.p)
        try:
            code = core.step(t, q, qd, dt, ctrl.theta_hat, tau, th_new)
        except TypeError:  # not contiguous float64 vectors: convert (and check) in Python first
            q, qd = ctrl._check_measurement(t, q, qd, dt)
            ctrl.theta_hat = np.ascontiguousarray(ctrl.theta_hat, dtype=float)
            code = core.step(t, q, qd, dt, ctrl.theta_hat, tau, th_new)
        if code:
            return self.accept(ctrl, code, t, q, qd, dt, ctrl.theta_hat, tau, th_new, stacklevel=5)
        ctrl._last_out, ctrl._last_rec = None, self
        ctrl.theta_hat = th_new
        return tau

    def step_implicit(self, ctrl, t, q, qd, dt):
        """The implicit update (:mod:`rac.controllers.adaptation`) in C++: Y and, by default, D̂ = M(q)
        formed there; c (the inertia scale) from here."""
        q, qd = measured(ctrl, t, q, qd, dt)
        restart = ctrl._last_out is None and ctrl._last_rec is None  # first sample, or after reset()
        if ctrl.inertia is not None:
            D_hat = np.ascontiguousarray(inertia_at(ctrl.inertia, ctrl.robot, q), dtype=float)
            c = inertia_scale_now(ctrl, D_hat, dt, restart) if ctrl.adapt else 1.0
        else:
            D_hat = _NO_MATRIX
            c = inertia_scale_now(ctrl, lambda: ctrl.robot.mass_matrix(q), dt, restart) if ctrl.adapt else 1.0
        if not (q.flags.c_contiguous and qd.flags.c_contiguous):
            q, qd = np.ascontiguousarray(q), np.ascontiguousarray(qd)
        th = np.ascontiguousarray(ctrl.theta_hat, dtype=float)
        tau, th_new = _empty(self.n), _empty(self.p)
        code = self.core.step_implicit(t, q, qd, dt, th, D_hat, float(c), tau, th_new)
        return self.accept(ctrl, code, t, q, qd, dt, th, tau, th_new, stacklevel=6)

    def accept(self, ctrl, code: int, t, q, qd, dt, th, tau, th_new, stacklevel: int) -> np.ndarray:
        """After a native step: raise for a failure code, warn once for Code.EFFORT (τ computed and
        returned), keep θ̂_{k+1}; returns τ. ``stacklevel`` is the warning's, counted from
        ``_check_effort`` to the caller of ``step``."""
        if code:
            if code != _EFFORT:
                self.raise_for(ctrl, code, t, q, qd, dt, th)
            ctrl._check_effort(t, tau, stacklevel=stacklevel)
        ctrl._last_out, ctrl._last_rec = None, self
        ctrl.theta_hat = th_new
        return tau

    def rates(self, ctrl, t, q, qd, theta_hat):
        """τ, θ̂̇ by the native core, with Controller's input and output checks made in C++."""
        core = self.core
        tau, thd = _empty(self.n), _empty(self.p)
        try:
            code = core.rates(t, q, qd, theta_hat, tau, thd)
        except TypeError:  # not contiguous float64 vectors: convert (and check) in Python first
            q, qd, theta_hat = ctrl._check_inputs(t, q, qd, theta_hat)
            code = core.rates(t, q, qd, theta_hat, tau, thd)
        if code:
            self.raise_for(ctrl, code, t, q, qd, None, theta_hat)
        return tau, thd

    def output(self, ctrl, t, q, qd, theta_hat) -> LazyOutput:
        """The output at one state: τ, θ̂̇, x, x_d, e, v, a, ρ, w, σ from the core; ``refs``, ``state``,
        ``Y`` and ``target`` by the Python hot path when first read."""
        tau, thd = self.rates(ctrl, t, q, qd, theta_hat)  # with the checks, in C++
        state = (t, np.array(q, dtype=float), np.array(qd, dtype=float), np.array(theta_hat, dtype=float))
        return self._output(ctrl, tau, thd, self.core.signals(), state)

    def last_output(self, ctrl) -> LazyOutput:
        """The output of the last native step (the core kept its state and signals)."""
        core = self.core
        sig = core.signals(True)
        return self._output(ctrl, sig["tau"], sig["theta_hat_dot"], sig, core.last_step())

    @staticmethod
    def _output(ctrl, tau, thd, sig: dict, state) -> LazyOutput:
        return LazyOutput(lambda: ctrl._hot.materialize(ctrl, ctrl._hot.fast(ctrl, *state)[2]), tau=tau,
                          theta_hat_dot=thd, x=sig["x"], x_d=sig["x_d"], e=sig["e"], w=sig["w"],
                          w_ratio=sig["w_ratio"], rho=sig["rho"], sigma=sig["sigma"],
                          signals={"v": sig["v"], "a": sig["a"], "rho": sig["rho"], "w": sig["w"],
                                   "sigma": sig["sigma"], "damping": 0.0})

    def raise_for(self, ctrl, code: int, t, q, qd, dt, th):
        """Raise the rac exception for a failure code, with the Python path's message."""
        if code in _INPUT_CODES:  # shapes, non-finite or too large inputs, dt: the Python checks say which
            if dt is not None:
                ctrl._check_measurement(t, q, qd, dt)
            ctrl._check_inputs(t, q, qd, th)
        if code == Code.SINGULAR:
            raise SingularJacobianError(f"task Jacobian is near-singular: smallest singular value "
                                        f"{self.core.smin:.3g} < {ctrl.min_singular_value:.3g}")
        if code == Code.BAD_TORQUE:
            raise NonFiniteError(f"non-finite torque at t = {t} (theta_hat = {th})")
        if code == Code.BAD_THETA:
            raise NonFiniteError(f"theta_hat would become non-finite at t = {t:g}: theta_hat + dt * theta_hat_dot "
                                 f"with dt = {dt:g}; theta_hat is left unchanged")
        name = Code(code).name if code in set(Code) else code  # pragma: no cover - the core's codes are above
        raise RuntimeError(f"native step failed with code {name} (inputs passed the Python checks)")  # pragma: no cover

    def closed_loop_step(self, ctrl, plant):
        """``f(t, q, qd, dt) -> (tau, q_next, qd_next)``: ``ctrl.step`` and ``plant.advance`` in one native
        call (:meth:`rac.controllers.AdaptiveController.closed_loop_step`), or None when the plant does
        not describe its sub-steps (``native_spec()``), runs them in Python (its ``backend``), has a
        torque limiter, or the core cannot take it.

        The core steps as :meth:`step` does (the same checks and codes, raised or warned here by
        :meth:`accept`), then advances the plant under τ (when the step returned τ); the plant's
        ``friction`` and ``substeps`` are read at each call. A sample where the plant gained a limiter
        or another disturbance, or inputs the core does not read in place, takes the two calls."""
        if getattr(plant, "backend", "native") != "native":  # the plant's sub-steps were asked in Python
            return None
        describe = getattr(plant, "native_spec", None)
        spec = describe() if describe is not None else None
        if spec is None or spec.get("kind") != "pinocchio_rk4" or getattr(plant, "limiter", None) is not None:
            return None
        try:
            cplant = _native.make_plant(spec["model"], spec["friction"], spec["disturbance"])
        except ValueError:
            return None
        if cplant.n != self.n:
            return None
        core, n, p, disturbance = self.core, self.n, self.p, getattr(plant, "disturbance", None)
        step, advance, accept = ctrl.step, plant.advance, self.accept

        def two_calls(t, q, qd, dt):
            tau = step(t, q, qd, dt)
            q1, qd1 = advance(t, q, qd, tau, dt)
            return tau, q1, qd1

        def fused(t, q, qd, dt):
            if plant.limiter is not None or getattr(plant, "disturbance", None) is not disturbance:
                return two_calls(t, q, qd, dt)
            tau, th_new, q1, qd1 = _empty(n), _empty(p), _empty(n), _empty(n)
            th = ctrl.theta_hat
            try:
                code = core.step_advance(cplant, t, q, qd, dt, th, tau, th_new, plant.friction, plant.substeps,
                                         q1, qd1)
            except TypeError:  # not contiguous float64 vectors: step converts and checks them
                return two_calls(t, q, qd, dt)
            if code:
                accept(ctrl, code, t, q, qd, dt, th, tau, th_new, stacklevel=5)  # raises, or warns (EFFORT)
            else:
                ctrl._last_out, ctrl._last_rec = None, self
                ctrl.theta_hat = th_new
            plant.last_applied_torque = tau.copy()
            return tau, q1, qd1

        def block(times, k0: int, count: int, every: int, dt: float, q, qd, state_rows, records: dict):
            """Samples k0 … k0 + count - 1 as ``fused`` runs them one by one, in one native call
            (``Core.run_sampled``), written into the driver's rows: ``state_rows`` = (bq, bqd, bth, j0), the
            block buffers (rows j0 …) of the states before each step; ``records``: name -> the record's
            array (N, ...) of each name in :attr:`block.records`, written at row k // every of an output
            sample. Stops before a sample whose step returns a code (the caller runs it by ``fused``, which
            raises or warns). Returns (samples done, q, q̇ after them); (None, q, q̇) when the block does not
            apply (any more: a limiter, another disturbance, arrays it cannot take; ``fused`` then runs)."""
            if plant.limiter is not None or getattr(plant, "disturbance", None) is not disturbance:
                return None, q, qd
            bq, bqd, bth, j0 = state_rows
            qo, qdo, tho, tlo = _empty(n), _empty(n), _empty(p), _empty(n)
            flat = [records[k].reshape(-1) for k in _BLOCK_RECORDS]
            warned = bool(getattr(ctrl, "_effort_warned", False))  # EFFORT then needs no warning: go on
            try:
                done, code = core.run_sampled(cplant, times, k0, count, every, dt, q, qd, ctrl.theta_hat,
                                              plant.friction, plant.substeps, warned,
                                              bq.reshape(-1), bqd.reshape(-1), bth.reshape(-1), j0, *flat,
                                              qo, qdo, tho, tlo)
            except TypeError:  # not contiguous float64 vectors: the two calls convert and check them
                return None, q, qd
            if code == _SHAPE and not done:  # arrays of other sizes than the core's
                return None, q, qd
            if done:
                ctrl._last_out, ctrl._last_rec = None, self
                ctrl.theta_hat = tho
                plant.last_applied_torque = tlo
                return done, qo, qdo
            return 0, q, qd

        block.records = frozenset(_BLOCK_RECORDS)
        block.constants = {"damping": 0.0}  # the signals the native output holds constant (_output)
        fused.block = block
        return fused

    def closed_loop(self, dynamics):
        """``f(t, y, ydot) -> code``: ẏ = (q̇, q̈, θ̂̇) of the closed loop y = (q, q̇, θ̂) in one native call,
        for the plant q̈ = ABA(model, q, q̇, τ − friction ⊙ q̇) that ``dynamics`` describes
        (:class:`rac.robot.dynamics.RigidBodyDynamics`); None if the core cannot take its model.
        ``f`` returns 0, or a non-zero :class:`rac._native.Code` where the caller must recompute by
        the Python path (which raises the error)."""
        try:
            arrays = _native.model_arrays(dynamics.model)
            if len(arrays["joint_types"]) != self.n:
                return None
            self.core.set_plant(_native.model_struct(arrays), np.asarray(dynamics.friction, dtype=float))
        except ValueError:
            return None
        return self.core.closed_loop
