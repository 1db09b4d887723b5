"""The optional native step (rac/_native) against the Python path.

Skipped when the extension is not built, unless RAC_REQUIRE_NATIVE=1 (CI builds it and
sets it, so there a missing build fails instead of skipping).
"""

import os
import warnings

import numpy as np
import pinocchio as pin
import pytest

from rac import _native
from rac.controllers import AdaptiveController
from rac.controllers.weighting import Constant, Exponential, PaperWeighting, Power, Saturated
from rac.errors import NativeFallbackWarning, NativeUnavailableError, ShapeError, SingularJacobianError
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.robot.regressor import PinocchioRegressor
from rac.sim import simulate
from rac.task.objectives import Quadratic, Zero
from rac.task.tasks import Pose, Position
from rac.task.trajectories import Circle, Fixed, FromCallable, MinimumJerk

REQUIRED = os.environ.get("RAC_REQUIRE_NATIVE") == "1"
if not _native.available() and REQUIRED:
    raise RuntimeError(f"RAC_REQUIRE_NATIVE=1 but {_native.IMPORT_ERROR}")
pytestmark = [pytest.mark.skipif(not _native.available(), reason=_native.IMPORT_ERROR or "native step not built"),
              # random states with full gains exceed effort limits: the warning is tested in test_errors_*
              pytest.mark.filterwarnings("ignore::rac.errors.EffortLimitWarning")]

Q0 = {"panda": np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]), "ur5": np.array([0.3, -1.2, 1.5, -1.0, 1.2, 0.4]),
      "kinova": np.array([0.2, 2.9, 1.3, -2.0, 1.4, 0.3])}
FRAME = {"panda": "panda_hand_tcp", "ur5": "tool0", "kinova": "j2s6s200_end_effector"}


@pytest.fixture(scope="module")
def robots(panda, ur5, kinova):
    return {"panda": panda, "ur5": ur5, "kinova": kinova}


def _pair(robots, name, kind="position", traj="circle", w="paper", obj="quadratic", reg="base", gains="scalar",
          sigma=False, adapt=True):
    """The same controller on the native and on the Python backend."""
    robot = robots[name]
    q0, n = Q0[name], robot.nq
    task = (Pose if kind == "pose" else Position)(robot, FRAME[name])
    x0 = task.value(q0)
    if kind == "pose":
        path = Fixed(pin.SE3(pin.exp3(np.array([0.05, -0.02, 0.03])) @ x0.rotation, x0.translation + 0.02))
    else:
        path = {"circle": Circle(center=tuple(x0 - [0.05, 0, 0]), radius=0.05, period=3.0), "fixed": Fixed(x0 + 0.01),
                "minjerk": MinimumJerk(tuple(x0), tuple(x0 + [0.05, -0.02, 0.03]), 2.0)}[traj]
    regressor = PinocchioRegressor(robot, base=(reg == "base"))
    p = regressor.n_params
    weighting = {"paper": PaperWeighting(), "constant": Constant(2.0), "power": Power(0.2), "exp": Exponential(0.3),
                 "saturated": Saturated(PaperWeighting(), 20.0), "saturated-power": Saturated(Power(0.5), 1.5)}[w]
    objective = Quadratic(q0, np.linspace(0.5, 2.0, n)) if obj == "quadratic" else Zero(n)
    rng = np.random.default_rng(11)
    g = dict(K_r=20.0, Gamma_inv=0.5)
    if gains == "diagonal":
        g = dict(K_r=np.linspace(5, 30, n), Gamma_inv=np.linspace(0.1, 2.0, p))
    elif gains == "full":
        B, C = rng.standard_normal((n, n)), rng.standard_normal((p, p))
        g = dict(K_r=B @ B.T + n * np.eye(n), Gamma_inv=C @ C.T / p + np.eye(p))
    kw = dict(gamma=5.0, lam=-0.8, objective=objective, weighting=weighting, adapt=adapt,
              theta_hat0=0.9 * regressor.parameters_of(robot), **g)
    if sigma:
        kw.update(theta_bar=2.0, sigma0=4.0, sigma_width=0.3)
    nat = AdaptiveController(task, path, regressor, backend="native", **kw)
    py = AdaptiveController(task, path, regressor, backend="python", **kw)
    assert nat.backend == "native", nat.backend_reason
    assert py.backend == "python"
    return nat, py, q0


def _close(a, b, what, rtol=1e-10):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(1.0, float(np.abs(b).max())) if b.size else 1.0
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * scale, err_msg=what)


def _check_agreement(nat, py, q0, rng, k=5):
    n, p = nat.n, nat.p
    for _ in range(k):
        t = float(rng.uniform(0, 3))
        q = q0 + 0.15 * rng.standard_normal(n)
        if nat.robot.name == "rpr":
            q[1] = abs(q[1]) + 0.2
        qd = rng.standard_normal(n)
        th = py.theta_hat0 + rng.standard_normal(p)
        ref = py.evaluate(t, q, qd, th)
        tau, thd = nat.rates(t, q, qd, th)
        _close(tau, ref.tau, "tau")
        _close(thd, ref.theta_hat_dot, "theta_hat_dot")
        sig = nat._native.core.signals()
        for key, val in (("x", ref.x), ("x_d", ref.x_d), ("e", ref.e), ("edot", ref.refs.edot), ("v", ref.refs.v),
                         ("vdot", ref.refs.vdot), ("a", ref.refs.a), ("rho", ref.rho)):
            _close(sig[key], val, key)
        for key in ("w", "w_ratio", "sigma"):
            assert sig[key] == pytest.approx(getattr(ref, key), rel=1e-12, abs=1e-300), key
        nat.reset(th)
        py.reset(th)
        dt = 1e-3
        _close(nat.step(t, q, qd, dt), py.step(t, q, qd, dt), "step tau")
        _close(nat.theta_hat, py.theta_hat, "step theta_hat")
        _close(nat.theta_hat, th + dt * ref.theta_hat_dot, "Euler step")
        out = nat.last_output
        for f in ("tau", "theta_hat_dot", "x", "x_d", "e", "rho"):
            _close(getattr(out, f), getattr(ref, f), "last_output." + f)


@pytest.mark.parametrize("name, opts", [
    ("panda", {}),
    ("panda", {"kind": "pose"}),
    ("panda", {"kind": "pose", "w": "constant", "obj": "zero", "gains": "diagonal"}),
    ("panda", {"traj": "minjerk", "w": "saturated", "reg": "standard", "gains": "full"}),
    ("panda", {"traj": "fixed", "w": "exp", "sigma": True}),
    ("panda", {"w": "saturated-power", "adapt": False}),
    ("ur5", {}),
    ("ur5", {"w": "power", "obj": "zero", "gains": "diagonal", "sigma": True}),
    ("kinova", {}),
    ("kinova", {"traj": "minjerk", "w": "constant", "gains": "full"}),
], ids=lambda v: v if isinstance(v, str) else "-".join(f"{k}={x}" for k, x in v.items()) or "default")
def test_native_matches_python(robots, name, opts):
    """τ, θ̂̇, the Euler step and the output signals agree with the Python path on random states."""
    nat, py, q0 = _pair(robots, name, **opts)
    _check_agreement(nat, py, q0, np.random.default_rng(len(str(opts)) + len(name)))


def _implicit_twins(nat, py):
    for c in (nat, py):
        c.update = "implicit"
        c.prepare()
    assert nat.backend == "native", nat.backend_reason


@pytest.mark.parametrize("name, opts", [
    ("panda", {}),
    ("panda", {"kind": "pose", "w": "constant", "gains": "diagonal", "sigma": True}),
    ("panda", {"reg": "standard", "gains": "full"}),
    ("panda", {"gains": "full", "sigma": True}),
    ("panda", {"adapt": False}),
    ("ur5", {"w": "power"}),
    ("kinova", {}),
], ids=lambda v: v if isinstance(v, str) else "-".join(f"{k}={x}" for k, x in v.items()) or "default")
def test_native_implicit_update_matches_python(robots, name, opts):
    """update="implicit": the native step (Y formed in C++) gives the Python step's τ, θ̂ and
    last_output over 45 samples (c refreshed every 20 samples and after the reset at 30)."""
    nat, py, q0 = _pair(robots, name, **opts)
    _implicit_twins(nat, py)
    rng = np.random.default_rng(5 + len(str(opts)))
    for k in range(45):
        if k == 30:
            nat.reset()
            py.reset()
        t, q, qd = 0.2 + 1e-3 * k, q0 + 0.1 * rng.standard_normal(nat.n), rng.standard_normal(nat.n)
        _close(nat.step(t, q, qd, 1e-3), py.step(t, q, qd, 1e-3), f"tau at sample {k}")
        _close(nat.theta_hat, py.theta_hat, f"theta_hat at sample {k}")
        assert getattr(nat, "_auto_c", None) == getattr(py, "_auto_c", None)
        if k % 11 == 0:
            a, b = nat.last_output, py.last_output
            for f in ("tau", "theta_hat_dot", "x", "e", "rho"):
                _close(getattr(a, f), getattr(b, f), "last_output." + f)
    if not opts.get("adapt", True):
        np.testing.assert_array_equal(nat.theta_hat, nat.theta_hat0)


def test_native_implicit_update_matches_python_rpr():
    """The paper's RPR controller (a massless first body, the dense closed-form embedding) with
    update="implicit": native and Python steps agree over 45 samples."""
    nat, _, q0 = build_adaptive(PaperConfig())
    py, _, _ = build_adaptive(PaperConfig())
    py.set_backend("python")
    _implicit_twins(nat, py)
    rng = np.random.default_rng(3)
    for k in range(45):
        q, qd = q0 + 0.02 * rng.standard_normal(3), rng.standard_normal(3)
        _close(nat.step(0.3 + 1e-3 * k, q, qd, 1e-3), py.step(0.3 + 1e-3 * k, q, qd, 1e-3), f"tau at sample {k}")
        _close(nat.theta_hat, py.theta_hat, f"theta_hat at sample {k}")


def test_native_implicit_update_includes_the_models_armature(panda):
    """D̂ = M(q) of the controller's model includes its armature (pinocchio.crba adds it), on the
    native path as on the Python one."""
    from rac.robot import load_robot

    robot = load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    robot.model.armature = np.linspace(0.1, 0.5, robot.nq)
    q0 = Q0["panda"]
    task = Position(robot, FRAME["panda"])
    reg = PinocchioRegressor(robot)
    kw = dict(K_r=20.0, Gamma_inv=0.5, gamma=5.0, lam=-1.0, theta_hat0=reg.parameters_of(robot), update="implicit",
              inertia_scale=0.8)
    nat = AdaptiveController(task, Circle(center=tuple(task.value(q0) - [0.05, 0, 0]), radius=0.05, period=3.0), reg,
                             backend="native", **kw)
    py = AdaptiveController(nat.task, nat.trajectory, reg, backend="python", **kw)
    assert nat.backend == "native", nat.backend_reason
    rng = np.random.default_rng(9)
    for k in range(5):
        q, qd = q0 + 0.1 * rng.standard_normal(7), rng.standard_normal(7)
        _close(nat.step(0.1 + 1e-3 * k, q, qd, 1e-3), py.step(0.1 + 1e-3 * k, q, qd, 1e-3), "tau with armature")
        _close(nat.theta_hat, py.theta_hat, "theta_hat with armature")


def test_native_implicit_update_checks_and_user_inertia(robots):
    """The implicit native step keeps step's checks, and a user inertia function reaches it."""
    nat, py, q0 = _pair(robots, "panda")
    for c in (nat, py):
        c.inertia = lambda q: 2.0 * robots["panda"].mass_matrix(q)
        c.inertia_scale = 0.6
    _implicit_twins(nat, py)
    qd = np.linspace(-0.5, 0.5, 7)
    _close(nat.step(0.1, q0, qd, 1e-3), py.step(0.1, q0, qd, 1e-3), "tau with a user inertia")
    _close(nat.theta_hat, py.theta_hat, "theta_hat with a user inertia")
    with pytest.raises(ValueError, match="non-finite measurement"):
        nat.step(0.1, np.where(np.arange(7) == 1, np.nan, q0), qd, 1e-3)
    with pytest.raises(ValueError, match="dt must be > 0"):
        nat.step(0.1, q0, qd, 0.0)
    with pytest.raises(ShapeError):
        nat.step(0.1, q0[:6], qd, 1e-3)
    _close(nat.step(0.1, list(q0), qd[::-1][::-1], 1e-3), py.step(0.1, list(q0), qd, 1e-3), "converted inputs")


def test_native_matches_python_rpr():
    """The paper's RPR run (closed-form RPRRegressor, its five parameters embedded in the standard ones)."""
    cfg = PaperConfig()
    nat, _, q0 = build_adaptive(cfg)
    py, _, _ = build_adaptive(cfg)
    nat.set_backend("native")
    py.set_backend("python")
    assert nat.backend == "native", nat.backend_reason
    _check_agreement(nat, py, q0, np.random.default_rng(2), k=8)


def test_native_closed_loop_matches_python():
    """A short paper run: the native right-hand side gives the Python trajectory."""
    cfg = PaperConfig()
    nat, plant, q0 = build_adaptive(cfg)
    py, _, _ = build_adaptive(cfg)
    nat.set_backend("native")
    py.set_backend("python")
    r1 = simulate(nat, plant, q0, duration=0.3, rtol=1e-9, atol=1e-11)
    r2 = simulate(py, plant, q0, duration=0.3, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(r1.q, r2.q, atol=1e-8)
    np.testing.assert_allclose(r1.theta_hat, r2.theta_hat, atol=1e-6)


def test_native_errors_map_to_rac_exceptions(robots):
    nat, _, q0 = _pair(robots, "panda")
    qd = np.zeros(7)
    with pytest.raises(ShapeError, match=r"shape \(7,\)"):
        nat.step(0.0, q0[:6], qd, 1e-3)
    with pytest.raises(ShapeError, match="theta_hat"):
        nat.rates(0.0, q0, qd, np.zeros(3))
    with pytest.raises(ValueError, match="non-finite measurement"):
        nat.step(0.0, np.where(np.arange(7) == 3, np.nan, q0), qd, 1e-3)
    with pytest.raises(ValueError, match="too large"):
        nat.step(0.0, q0, np.full(7, 1e308), 1e-3)  # their sum overflows
    with pytest.raises(ValueError, match="dt must be > 0"):
        nat.step(0.0, q0, qd, 0.0)
    nat.theta_hat = np.full(nat.p, np.inf)
    with pytest.raises(ValueError, match="theta_hat"):  # a non-finite estimate is refused as an input
        nat.step(0.0, q0, qd, 1e-3)
    nat.theta_hat = np.full(nat.p, 1e306)  # finite, but Y θ̂ overflows at a fast motion
    with pytest.raises(ArithmeticError, match="non-finite torque"):
        nat.step(0.0, q0, np.full(7, 1e3), 1e-3)
    # lists and other dtypes are converted, not refused
    nat.reset()
    tau = nat.step(0.0, list(q0), [0] * 7, 1e-3)
    assert tau.shape == (7,) and np.isfinite(tau).all()
    rpr_ctrl, _, _ = build_adaptive(PaperConfig())
    rpr_ctrl.set_backend("native")
    q_sing = np.array([0.3, 0.0, np.pi / 2])
    with pytest.raises(SingularJacobianError, match="smallest singular value"):
        rpr_ctrl.step(0.0, q_sing, np.zeros(3), 1e-3)
    with pytest.raises(SingularJacobianError):
        rpr_ctrl.rates(0.0, q_sing, np.zeros(3), np.zeros(5))


def test_user_callables_fall_back_and_say_so(panda):
    """A user path keeps the controller in Python: a warning for backend='native', the reason always."""
    task = Position(panda, FRAME["panda"])
    x0 = task.value(Q0["panda"])
    path = FromCallable(lambda t: (x0, np.zeros(3), np.zeros(3)))
    reg = PinocchioRegressor(panda)
    kw = dict(K_r=10.0, Gamma_inv=1.0, gamma=5.0, lam=-1.0)
    with pytest.warns(NativeFallbackWarning, match="FromCallable"):
        c = AdaptiveController(task, path, reg, backend="native", **kw)
    assert c.backend == "python" and "FromCallable" in c.backend_reason
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        c = AdaptiveController(task, path, reg, backend="auto", **kw)
    assert c.backend == "python" and "FromCallable" in c.backend_reason


def test_unsupported_joint_is_refused_clearly():
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelSphericalZYX(), pin.SE3.Identity(), "ball")
    model.addJoint(j, pin.JointModelRZ(), pin.SE3.Identity(), "wrist")
    with pytest.raises(ValueError, match="'ball' is a JointModelSphericalZYX"):
        _native.model_arrays(model)


def test_the_codes_are_the_cores_by_name():
    """rac._native.Code mirrors _core.cpp's enum Code name for name: in the source and in the extension."""
    import re
    from pathlib import Path

    src = (Path(_native.__file__).with_name("_core.cpp")).read_text()
    body = re.search(r"enum Code \{([^}]*)\}", src).group(1)
    in_source = {k: int(v) for k, v in re.findall(r"(\w+)\s*=\s*(\d+)", body)}
    assert in_source == {c.name: c.value for c in _native.Code}
    assert {k: int(v.value) for k, v in _native._core.Code.__members__.items()} == in_source


def test_the_kinds_are_the_cores_by_name():
    """The task, path and weighting kinds the Python side names are the extension's."""
    for field, names in _native.KINDS.items():
        enum = getattr(_native._core, {"task": "TaskKind", "path": "PathKind", "weighting": "WeightKind"}[field])
        assert set(enum.__members__) == set(names), field


def test_core_params_are_named_and_checked(panda):
    """The core takes its parameters by name; unknown names and inconsistent sizes are refused."""
    from rac.controllers.adaptive import native

    nat, _, _ = _pair({"panda": panda}, "panda")
    fields = native.core_params(nat)
    assert _native.make_core(fields).n == 7
    with pytest.raises(AttributeError):
        _native.make_core({**fields, "gamma_typo": 1.0})
    with pytest.raises(ValueError, match="no path"):
        _native.make_core({**fields, "path": "spiral"})
    with pytest.raises(ValueError, match="path_params"):
        _native.make_core({**fields, "path_params": np.zeros(3)})
    with pytest.raises(ValueError, match="K_r"):
        _native.make_core({**fields, "K_r": np.eye(6)})
    with pytest.raises(ValueError, match="fixed_pose"):
        _native.make_core({**fields, "path": "fixed_pose", "path_params": np.zeros(12)})


def test_parts_describe_themselves_as_plain_data(panda):
    """Each built-in part's native_spec() is plain data (no rac objects); user parts and subclasses have none."""
    from rac.robot.regressor import PinocchioRegressor as PR

    task = Position(panda, FRAME["panda"])
    x0 = task.value(Q0["panda"])
    parts = [task, Pose(panda, FRAME["panda"]), Circle(center=tuple(x0), radius=0.1, period=2.0), Fixed(x0),
             Fixed(pin.SE3.Identity()), MinimumJerk(tuple(x0), tuple(x0 + 0.1), 1.0), Zero(7), Quadratic(Q0["panda"]),
             Constant(2.0), Power(0.2), Exponential(0.3), PaperWeighting(), Saturated(Power(0.5), 3.0)]

    def plain(v):
        return (v is None or isinstance(v, (bool, int, float, str, np.ndarray)) or
                (isinstance(v, (tuple, list)) and all(plain(x) for x in v)) or
                (isinstance(v, dict) and all(plain(x) for x in v.values())))

    for part in parts:
        spec = part.native_spec()
        assert isinstance(spec, dict) and isinstance(spec["kind"], str) and plain(spec), type(part).__name__
    assert plain(PR(panda).native_spec(panda))

    class MyCircle(Circle):
        pass

    class MyTask(Position):
        def evaluate(self, q, qd):
            return super().evaluate(q, qd)

    assert MyCircle(center=tuple(x0), radius=0.1, period=2.0).native_spec() is None
    assert MyTask(panda, FRAME["panda"]).native_spec() is None
    assert Saturated(Saturated(Power(0.5), 3.0), 2.0).native_spec()["base"]["kind"] == "saturated"


def test_an_extension_built_from_another_source_is_refused():
    """The build compiles a digest of _core.cpp into the extension; one built from another version
    (a pull without a rebuild) is refused at import with the command that fixes it, never run."""
    assert _native._core.source_hash == _native.source_hash() is not None  # this build is current

    class Old:  # an extension from before the digest existed, or from another source
        pass

    why = _native.stale_reason(Old(), _native.source_hash())
    assert "built from another version" in why and 'pip install -e ".[native]"' in why
    Old.source_hash = "0123456789abcdef"
    assert "0123456789abcdef" in _native.stale_reason(Old(), _native.source_hash())
    assert _native.stale_reason(Old(), None) == ""  # no source shipped: nothing to compare


def test_not_built_raises_when_native_is_requested(monkeypatch, panda):
    monkeypatch.setattr(_native, "_core", None)
    task = Position(panda, FRAME["panda"])
    path = Fixed(task.value(Q0["panda"]))
    kw = dict(K_r=10.0, Gamma_inv=1.0, gamma=5.0, lam=-1.0)
    with pytest.raises(NativeUnavailableError):
        AdaptiveController(task, path, PinocchioRegressor(panda), backend="native", **kw)
    c = AdaptiveController(task, path, PinocchioRegressor(panda), backend="auto", **kw)
    assert c.backend == "python" and c.backend_reason


def test_sample_output_is_evaluate_with_lazy_extras():
    """What the simulators record on the native path equals evaluate's output, extras included."""
    cfg = PaperConfig()
    nat, _, q0 = build_adaptive(cfg)
    py, _, _ = build_adaptive(cfg)
    nat.set_backend("native")
    qd, th = np.array([0.3, -0.2, 0.5]), np.array([5.0, 3.0, 1.5, 0.4, 0.2])
    out, ref = nat.output(0.7, q0, qd, th), py.evaluate(0.7, q0, qd, th)
    for f in ("tau", "theta_hat_dot", "x", "x_d", "e", "rho"):
        _close(getattr(out, f), getattr(ref, f), f)
    for k in ref.signals:
        _close(out.signals[k], ref.signals[k], k)
    _close(out.Y, ref.Y, "Y")  # computed when read
    _close(out.refs.vdot, ref.refs.vdot, "vdot")
    _close(out.state.J, ref.state.J, "J")
