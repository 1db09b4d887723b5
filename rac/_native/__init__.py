"""rac's optional native controller step (C++ against Pinocchio's headers, nanobind bindings).

Build it with ``python -m rac._native.build`` after ``pip install -e ".[native]"``
(see README, "Performance"). Without it, everything runs in Python.

:func:`native_core` turns an :class:`~rac.controllers.AdaptiveController` into the
extension's ``Core`` when every part of it is one the native step implements: a
revolute/prismatic fixed-base model, a built-in position or Pose task, a Circle, Fixed
or MinimumJerk path, the Zero or Quadratic objective, a Constant, Power, Exponential or
Paper weighting (optionally Saturated), and a PinocchioRegressor or the RPR arm's
RPRRegressor. Otherwise it returns the reason, which the controller reports.

:func:`closed_loop` gives :func:`rac.simulate` the closed loop's right-hand side in one
native call (the controller's rates and a plain PinocchioPlant's ABA), where it applies.
"""

from __future__ import annotations

import hashlib
import importlib.util
from pathlib import Path

import numpy as np

_BUILD = "build it with `pip install -e \".[native]\"` in rac's source tree (a C++17 compiler; README, Performance)"
_SOURCE = Path(__file__).with_name("_core.cpp")


def source_hash() -> str | None:
    """A digest of ``_core.cpp`` as it is now (None if the source is not shipped); the build
    compiles it into the extension, so an extension built from another version is refused."""
    try:
        return hashlib.sha256(_SOURCE.read_bytes()).hexdigest()[:16]
    except OSError:
        return None


def stale_reason(core, expected: str | None) -> str:
    """Why an imported extension does not match the source ("" when it does, or cannot be told)."""
    built = getattr(core, "source_hash", None)
    if expected is None or built == expected:
        return ""
    what = f"digest {built}" if built else "an older build, without a digest"
    return (f"the native extension was built from another version of rac/_native/_core.cpp ({what}; the source "
            f"now is {expected}); re{_BUILD}")


if importlib.util.find_spec(__name__ + "._core") is None:  # the compiled extension is optional
    _core = None
    IMPORT_ERROR = f"the native extension is not built; {_BUILD}"
else:
    try:  # (no `_core = None` before this line: `from . import` would return that attribute)
        from . import _core
    except ImportError as _exc:  # built for another Python or against other libraries
        _core = None
        IMPORT_ERROR = f"the native extension failed to load ({_exc}); re{_BUILD}"
    else:
        IMPORT_ERROR = stale_reason(_core, source_hash())  # e.g. after a pull, before a rebuild
        if IMPORT_ERROR:
            _core = None

#: Pinocchio joint model short names the native step implements, with its type codes
JOINT_CODES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2, "JointModelPX": 3, "JointModelPY": 4,
               "JointModelPZ": 5, "JointModelRevoluteUnaligned": 6, "JointModelPrismaticUnaligned": 7}


#: the native step's compile-time bound on the number of joints (NMAX in _core.cpp)
MAX_JOINTS = 16


def available() -> bool:
    """True when the extension is built and importable."""
    return _core is not None


def unavailable_reason() -> str:
    """Why the extension cannot be used ("" when it can)."""
    if _core is not None:
        return ""
    return IMPORT_ERROR or f"the native extension is not loaded; {_BUILD}"


def _se3_row(M) -> np.ndarray:
    return np.concatenate([np.asarray(M.rotation).reshape(9), np.asarray(M.translation)])


def model_arrays(model):
    """(types, axes, parents, placements) of a Pinocchio model's joints, or raise ValueError naming
    the first joint type the native step does not implement."""
    n = model.njoints - 1
    types = np.zeros(n, dtype=np.int32)
    axes = np.zeros((n, 3))
    parents = np.zeros(n, dtype=np.int32)
    placements = np.zeros((n, 12))
    for i in range(1, model.njoints):
        j = model.joints[i]
        name = j.shortname()
        if name not in JOINT_CODES:
            raise ValueError(f"joint {model.names[i]!r} is a {name}; the native step implements only "
                             f"{', '.join(JOINT_CODES)} (revolute and prismatic joints)")
        if j.idx_v != i - 1 or j.nv != 1:
            raise ValueError(f"joint {model.names[i]!r} is not the {i - 1}-th single degree of freedom")
        code = JOINT_CODES[name]
        types[i - 1] = code
        if code < 6:
            axes[i - 1, code % 3] = 1.0
        else:
            axes[i - 1] = np.asarray(j.axis, dtype=float)
        parents[i - 1] = model.parents[i]
        placements[i - 1] = _se3_row(model.jointPlacements[i])
    return types, axes, parents, placements


def _trajectory(traj, task_kind: str):
    from ..task.trajectories import Circle, Fixed, MinimumJerk

    t = type(traj)
    if t is Circle:
        return 1, np.concatenate([traj._c, traj._u, traj._w, [traj.radius, traj._omega, traj.phase]])
    if t is Fixed:
        if hasattr(traj.x, "rotation"):
            return 4, _se3_row(traj.x)
        return 2, np.asarray(traj.x, dtype=float)
    if t is MinimumJerk:
        return 3, np.concatenate([np.asarray(traj.start, float), np.asarray(traj.goal, float), [traj.duration]])
    raise ValueError(f"the path is a {t.__name__} (not Circle, Fixed or MinimumJerk): it runs in Python")


def _weighting(w):
    from ..controllers.weighting import Constant, Exponential, PaperWeighting, Power, Saturated

    sat, w_max = False, 0.0
    if type(w) is Saturated:
        sat, w_max, w = True, float(w.w_max), w.base
    t = type(w)
    if t is Constant:
        return 0, np.array([w.c, 0, 0, 0]), sat, w_max
    if t is Power:
        return 1, np.array([w.alpha, 0, 0, 0]), sat, w_max
    if t is Exponential:
        return 2, np.array([w.b, 0, 0, 0]), sat, w_max
    if t is PaperWeighting:
        return 3, np.array([w.b, w.c, w.k_exp, w.k_pow]), sat, w_max
    raise ValueError(f"the weighting is a {t.__name__} (not a built-in one): it runs in Python")


def embedding(regressor, robot) -> np.ndarray:
    """E (10 n, p) with Y = Y_std E for the regressors the native step takes."""
    from ..robot.regressor import StandardRegressor, base_parameters
    from ..robot.rpr import RPRRegressor, paper_transform

    if hasattr(regressor, "standard_embedding"):
        if getattr(regressor, "robot", robot).model.nv != robot.model.nv:
            raise ValueError("the regressor was built for another robot")
        return np.asarray(regressor.standard_embedding(), dtype=float)
    if type(regressor) is RPRRegressor:
        bp = base_parameters(robot)
        T = paper_transform(robot, bp)
        E = np.zeros((10 * robot.nq, bp.n_base))
        E[bp.indices, np.arange(bp.n_base)] = 1.0
        E = E @ T
        # Y_std E must be the closed form: check on random states (it is exact for the RPR URDF)
        rng = np.random.default_rng(5)
        Ys = StandardRegressor(robot)
        for _ in range(5):
            q = robot.random_configuration(rng)
            qd, v, a = rng.standard_normal((3, robot.nq))
            Yr = regressor.compute(q, qd, v, a)
            if np.abs(Ys(q, qd, v, a) @ E - Yr).max() > 1e-12 * max(1.0, np.abs(Yr).max()):
                raise ValueError("the closed-form RPR regressor does not match this model's standard regressor")
        return E
    raise ValueError(f"the regressor is a {type(regressor).__name__} (not PinocchioRegressor or RPRRegressor): "
                     "it runs in Python")


def native_core(ctrl):
    """(Core, "") for a controller the native step implements, else (None, reason)."""
    if _core is None:
        return None, unavailable_reason()
    from ..task.objectives import Quadratic, Zero
    from ..task.tasks import Pose, Task

    try:
        robot, task, n = ctrl.robot, ctrl.task, ctrl.n
        model = robot.model
        types, axes, parents, placements = model_arrays(model)
        if n > MAX_JOINTS:
            raise ValueError(f"{robot.name} has {n} joints; the native step is compiled for at most {MAX_JOINTS}")
        if getattr(ctrl, "damping", None) is not None:
            raise ValueError("the damped mode (damping=...) runs in Python")
        kind = ctrl._k[1]  # the hot path's classification of the task
        if kind == "generic":
            raise ValueError(f"the task is a user-defined {type(task).__name__}: it runs in Python")
        if kind == "pose":
            task_kind, row0 = 1, 0
        else:
            rows = task._rows
            if rows.step not in (None, 1):
                raise ValueError("the task's rows are not contiguous")
            task_kind, row0 = 0, rows.start or 0
        frame = model.frames[task.frame_id]
        traj_kind, traj_params = _trajectory(ctrl.trajectory, "pose" if task_kind else "rows")
        if (traj_kind == 4) != (task_kind == 1):
            raise ValueError("a Pose task needs a Fixed SE3 target on the native path")
        w_kind, w_params, w_sat, w_max = _weighting(ctrl.weighting)
        obj = ctrl.objective
        if type(obj) is Zero:
            quad, lamM, center = False, np.zeros((n, n)), np.zeros(n)
        elif type(obj) is Quadratic:
            quad, lamM, center = True, ctrl.lam * obj.M, np.asarray(obj.center, dtype=float)
        else:
            raise ValueError(f"the objective is a {type(obj).__name__} (not Zero or Quadratic): it runs in Python")
        E = embedding(ctrl.regressor, robot)
        if E.shape != (10 * n, ctrl.p):
            raise ValueError(f"the regressor's embedding has shape {E.shape}, expected ({10 * n}, {ctrl.p})")
        core = _core.Core(types, axes, parents, placements, int(frame.parentJoint), _se3_row(frame.placement),
                          np.asarray(model.gravity.linear, dtype=float), task_kind, int(row0), int(task.dim),
                          traj_kind, np.asarray(traj_params, dtype=float), w_kind, w_params, w_sat, w_max, quad,
                          lamM, center, ctrl.gamma, ctrl.lam, ctrl.min_singular_value, ctrl.K_r, ctrl.Gamma_inv,
                          ctrl.theta_bar, ctrl.sigma0, ctrl.sigma_width, ctrl.adapt, E)
        core.set_effort(np.asarray(ctrl._effort_limits(), dtype=float))
        core.set_inertias(_inertia_rows(model), np.asarray(model.armature, dtype=float))  # D̂ = M(q), implicit update
    except ValueError as exc:
        return None, str(exc)
    return core, ""


def _inertia_rows(model) -> np.ndarray:
    """(n, 10): mass, lever (3) and the rotational inertia about the centre of mass as Pinocchio's
    Symmetric3 stores it (xx, yx, yy, zx, zy, zz), per joint body."""
    rows = []
    for i in range(1, model.njoints):
        Y = model.inertias[i]
        I = np.asarray(Y.inertia)
        rows.append([Y.mass, *np.asarray(Y.lever), I[0, 0], I[1, 0], I[1, 1], I[2, 0], I[2, 1], I[2, 2]])
    return np.array(rows, dtype=float)


def closed_loop(ctrl, plant):
    """(f, "") with ``f(t, y, ydot) -> code`` the continuous closed loop's ẏ in one native call, or
    (None, reason).

    ``f`` writes ẏ = (q̇, q̈, θ̂̇) for y = (q, q̇, θ̂) into ``ydot``: the controller's native rates (the
    same τ and θ̂̇, the same checks) and the plant's ABA, and returns 0, or a non-zero code where
    the caller must recompute by the Python path (which raises the error). Taken when the
    controller runs natively and the plant is a plain :class:`~rac.sim.PinocchioPlant` (no torque
    limiter, no disturbance; friction and armature are fine) whose native ABA gives, bit for bit,
    pin.aba's q̈ on a few random states (checked here); otherwise the simulator calls
    ``controller.rates`` and ``plant.acceleration``, with the same results.
    """
    from ..controllers.adaptive import AdaptiveController
    from ..sim.pinocchio_plant import PinocchioPlant

    core = getattr(ctrl, "_native", None)
    if core is None:
        return None, "the controller does not run natively"
    if (not isinstance(ctrl, AdaptiveController) or type(ctrl).rates is not AdaptiveController.rates
            or "rates" in vars(ctrl)):  # a subclass's or an instance's own rates
        return None, "the controller's rates are not AdaptiveController's"
    if type(plant) is not PinocchioPlant or plant._rhs_acceleration() is None:
        return None, "the plant is not a plain PinocchioPlant (no torque limiter, no disturbance)"
    if not hasattr(core, "closed_loop"):
        return None, f"the native extension predates the fused right-hand side; re{_BUILD}"
    model, n = plant.model, ctrl.n
    try:
        types, axes, parents, placements = model_arrays(model)
        if len(types) != n:
            raise ValueError("the plant has another number of joints")
        core.set_plant(types, axes, parents, placements, np.asarray(model.gravity.linear, dtype=float),
                       _inertia_rows(model), np.asarray(plant.armature, dtype=float),
                       np.asarray(plant.friction, dtype=float))
    except ValueError as exc:
        return None, str(exc)
    rng = np.random.default_rng(3)
    qdd = np.empty(n)
    for _ in range(3):  # the same q̈ as pin.aba, bit for bit, or not used
        q = plant.robot.random_configuration(rng)
        qd, tau = rng.standard_normal((2, n))
        if core.plant_acceleration(q, qd, tau, qdd) or not np.array_equal(qdd, plant.acceleration(0.0, q, qd, tau)):
            return None, "the native ABA does not reproduce pin.aba bit for bit on this machine"
    return core.closed_loop, ""
