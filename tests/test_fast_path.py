"""The controller's hot path (step, rates) against its reference path (evaluate).

AdaptiveController.evaluate composes the task, compute_references, the regressor's
Y and eq. (18)/(22) one by one; step and rates take the fused hot path. They must
agree to 1e-12 (relative to each quantity's size) on every configuration the test
suite uses, including the fallbacks for user-defined tasks, objectives and regressors.
"""

import warnings
import zlib

import numpy as np
import pinocchio as pin
import pytest

from rac.controllers import AdaptiveController, Controller
from rac.controllers.weighting import Constant, Exponential, PaperWeighting, Power, Saturated
from rac.errors import EffortLimitWarning, ShapeError, SingularJacobianError
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.robot.regressor import PinocchioRegressor, base_parameters
from rac.robot.rpr import RPRRegressor, paper_transform
from rac.sim import PinocchioPlant, simulate
from rac.task.objectives import Quadratic, Zero, paper_objective
from rac.task.tasks import PlanarPosition, Pose, Position
from rac.task.trajectories import Circle, Fixed, FromCallable, MinimumJerk

# random states at the paper gains ask for torques beyond URDF effort limits: the warning is expected here
pytestmark = pytest.mark.filterwarnings("ignore::rac.errors.EffortLimitWarning")

Q0_PANDA = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
Q0_UR5 = np.array([0.3, -1.2, 1.5, -1.0, 1.2, 0.4])
Q0_KINOVA = np.array([0.2, 2.9, 1.3, -2.0, 1.4, 0.3])
Q0_RPR = np.array([0.7, 0.4, -0.7])


class Cubic:
    """A user objective (not a built-in): H = Σ q⁴/4 + q·c, handled by its own methods."""

    def __init__(self, n):
        self.c = np.linspace(-0.5, 0.5, n)

    def value(self, q):
        return float(np.sum(q**4) / 4 + q @ self.c)

    def gradient(self, q):
        return q**3 + self.c

    def hessian(self, q):
        return np.diag(3 * q**2)


class ShiftedPosition(Position):
    """A user task (overrides error): x - x_d - offset; takes the generic path."""

    def error(self, state, x_d):
        return state.x - x_d - 0.01


class DoubledRegressor:
    """A user regressor without the standard-layout methods: Y of a PinocchioRegressor, as is."""

    def __init__(self, robot):
        self.inner = PinocchioRegressor(robot)
        self.n_params = self.inner.n_params

    def compute(self, q, qd, v, a):
        return self.inner.compute(q, qd, v, a)


def _pose_traj(task, q0):
    M0 = task.value(q0)
    wd, pd = np.array([0.2, -0.1, 0.3]), np.array([0.05, 0.02, -0.03])
    return FromCallable(lambda t: (pin.SE3(pin.exp3(wd * t) @ M0.rotation, M0.translation + pd * t),
                                   np.concatenate([pd, wd]), np.zeros(6)))


def _controller(robots, case):
    """(controller, q0) for one named configuration."""
    name, kind, extra = case
    robot = robots[name]
    q0 = {"panda": Q0_PANDA, "ur5": Q0_UR5, "kinova": Q0_KINOVA, "rpr": Q0_RPR}[name]
    frame = {"panda": "panda_hand_tcp", "ur5": "tool0", "kinova": "j2s6s200_end_effector", "rpr": "ee"}[name]
    n = robot.nq
    if name == "rpr" and kind == "paper":
        ctrl, _, q0p = build_adaptive(PaperConfig())
        ctrl.set_backend("python")  # this file tests the Python hot path (tests/test_native.py the other)
        return ctrl, Q0_RPR
    task = {"planar": PlanarPosition, "position": Position, "pose": Pose, "user-task": ShiftedPosition}[kind](
        robot, frame)
    if kind == "pose":
        traj = _pose_traj(task, q0)
    else:
        x0 = task.value(q0)
        traj = {"circle": Circle(center=tuple(x0 - 0.05 * np.eye(len(x0))[0]), radius=0.05, period=3.0),
                "fixed": Fixed(x0),
                "minjerk": MinimumJerk(tuple(x0), tuple(x0 + 0.05), 2.0)}[extra.get("traj", "circle")]
    if name == "rpr":
        reg = RPRRegressor()
    elif extra.get("reg") == "standard":
        reg = PinocchioRegressor(robot, base=False)
    elif extra.get("reg") == "user":
        reg = DoubledRegressor(robot)
    else:
        reg = PinocchioRegressor(robot)
    if extra.get("reg") == "transform":
        bp = base_parameters(robot)
        reg = PinocchioRegressor(robot, base_params=bp, transform=paper_transform(robot, bp))
    p = reg.n_params
    obj = {"quadratic": Quadratic(q0, np.linspace(0.5, 2.0, n)), "zero": Zero(n), "cubic": Cubic(n),
           "paper": paper_objective()}[extra.get("obj", "quadratic")]
    wt = {"constant": Constant(2.0), "paper": PaperWeighting(), "power": Power(0.2), "exp": Exponential(0.3),
          "saturated": Saturated(PaperWeighting(), 20.0)}[extra.get("w", "paper")]
    rng = np.random.default_rng(7)
    gains = dict(K_r=20.0, Gamma_inv=0.5)
    if extra.get("gains") == "diagonal":
        gains = dict(K_r=np.linspace(5.0, 30.0, n), Gamma_inv=np.linspace(0.1, 2.0, p))
    elif extra.get("gains") == "full":
        B, C = rng.standard_normal((n, n)), rng.standard_normal((p, p))
        gains = dict(K_r=B @ B.T + n * np.eye(n), Gamma_inv=C @ C.T / p + np.eye(p))
    ctrl = AdaptiveController(task, traj, reg, gamma=5.0, lam=-0.8, objective=obj, weighting=wt,
                              theta_hat0=np.zeros(p), adapt=extra.get("adapt", True),
                              theta_bar=extra.get("theta_bar", np.inf), sigma0=extra.get("sigma0", 0.0),
                              sigma_width=extra.get("sigma_width", 0.0), backend="python", **gains)
    return ctrl, q0


CASES = [
    ("rpr", "paper", {}),
    ("rpr", "planar", {"w": "constant", "obj": "zero"}),
    ("rpr", "planar", {"w": "power", "obj": "cubic", "gains": "full", "theta_bar": 1.0, "sigma0": 3.0}),
    ("rpr", "planar", {"w": "exp", "traj": "fixed", "adapt": False}),
    ("panda", "position", {"w": "constant"}),
    ("panda", "position", {"w": "paper", "gains": "diagonal", "theta_bar": 2.0, "sigma0": 5.0, "sigma_width": 0.5}),
    ("panda", "position", {"w": "saturated", "obj": "zero", "traj": "minjerk", "reg": "standard"}),
    ("panda", "position", {"obj": "cubic", "reg": "user", "gains": "full"}),
    ("panda", "user-task", {"w": "exp"}),
    ("panda", "pose", {}),
    ("panda", "pose", {"w": "constant", "obj": "zero", "gains": "diagonal", "adapt": False}),
    ("ur5", "position", {}),
    ("ur5", "position", {"traj": "fixed", "w": "power", "obj": "cubic"}),
    ("kinova", "position", {"gains": "diagonal"}),
]
IDS = [f"{c[0]}-{c[1]}-" + "-".join(f"{k}={v}" for k, v in c[2].items()) for c in CASES]


@pytest.fixture(scope="module")
def robots(rpr, panda, ur5, kinova):
    return {"rpr": rpr, "panda": panda, "ur5": ur5, "kinova": kinova}


def _close(a, b, what):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(1.0, float(np.abs(b).max())) if b.size else 1.0
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * scale, err_msg=what)


def _states(ctrl, q0, rng, k=4):
    n, p = ctrl.n, ctrl.p
    for _ in range(k):
        q = q0 + 0.15 * rng.standard_normal(n)
        if ctrl.robot.name == "rpr":
            q[1] = abs(q[1]) + 0.2  # away from r1 = 0 (singular)
        yield float(rng.uniform(0.0, 3.0)), q, rng.standard_normal(n), 2.0 * rng.standard_normal(p)


def _compare(ctrl, out, ref):
    for f in ("tau", "theta_hat_dot", "x", "x_d", "e", "Y", "rho"):
        _close(getattr(out, f), getattr(ref, f), f)
    for f in ("w", "w_ratio", "sigma"):
        assert getattr(out, f) == pytest.approx(getattr(ref, f), rel=1e-12, abs=1e-300), f
    for f in ("v", "vdot", "a", "e", "edot", "J_pinv", "grad"):
        _close(getattr(out.refs, f), getattr(ref.refs, f), "refs." + f)
    for f in ("x", "J", "Jdot", "xdot"):
        _close(getattr(out.state, f), getattr(ref.state, f), "state." + f)
    assert (out.state.rotation is None) == (ref.state.rotation is None)
    if ref.state.rotation is not None:
        _close(out.state.rotation, ref.state.rotation, "rotation")
    assert set(out.signals) == set(ref.signals)
    for k in ref.signals:
        _close(out.signals[k], ref.signals[k], "signals." + k)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_hot_path_agrees_with_evaluate(robots, case):
    """rates() and step()'s τ, θ̂ and last_output equal evaluate()'s to 1e-12, and step is an
    explicit Euler step of evaluate."""
    ctrl, q0 = _controller(robots, case)
    rng = np.random.default_rng(zlib.crc32(str(case).encode()))
    for t, q, qd, th in _states(ctrl, q0, rng):
        ref = ctrl.evaluate(t, q, qd, th)
        tau, thd = ctrl.rates(t, q, qd, th)
        _close(tau, ref.tau, "rates tau")
        _close(thd, ref.theta_hat_dot, "rates theta_hat_dot")
        dt = 1e-3
        ctrl.reset(th)
        tau_s = ctrl.step(t, q, qd, dt)
        _close(tau_s, ref.tau, "step tau")
        _close(ctrl.theta_hat, th + dt * ref.theta_hat_dot, "step theta_hat (Euler)")
        out = ctrl.last_output
        assert out is ctrl.last_output  # built once
        _compare(ctrl, out, ref)
    if not case[2].get("adapt", True):
        np.testing.assert_array_equal(thd, 0.0)


def test_fallbacks_are_taken(robots):
    """User tasks, objectives and regressors run through their own methods (the generic path)."""
    ctrl, _ = _controller(robots, ("panda", "user-task", {}))
    assert ctrl._hot.kind == "generic"
    ctrl, _ = _controller(robots, ("panda", "position", {"obj": "cubic", "reg": "user"}))
    assert ctrl._hot.kind == "rows" and ctrl._hot.obj_kind == "generic"
    assert ctrl._hot.idx is None and ctrl._hot.embed is None
    ctrl, _ = _controller(robots, ("panda", "position", {}))
    assert ctrl._hot.idx is not None and ctrl._hot.idx.size == ctrl.p  # base columns, scattered


def test_transform_regressor_embedding(rpr):
    """A regressor with a transform T (β = T θ) embeds θ̂ densely; the hot path still agrees."""
    bp = base_parameters(rpr)
    reg = PinocchioRegressor(rpr, base_params=bp, transform=paper_transform(rpr, bp))
    E = reg.standard_embedding()
    rng = np.random.default_rng(3)
    q, qd, v, a = Q0_RPR, *rng.standard_normal((3, 3))
    np.testing.assert_allclose(reg.compute_standard(q, qd, v, a) @ E, reg.compute(q, qd, v, a), atol=1e-12)
    ctrl = AdaptiveController(PlanarPosition(rpr, "ee"), Circle.through((0.83, 0.19), 0.2, 5.0), reg,
                              K_r=50.0, Gamma_inv=5.0, gamma=10.0, lam=-1.0, objective=paper_objective(),
                              backend="python")
    assert ctrl._hot.embed is not None
    th = rng.standard_normal(5)
    ref = ctrl.evaluate(0.4, q, qd, th)
    tau, thd = ctrl.rates(0.4, q, qd, th)
    _close(tau, ref.tau, "tau")
    _close(thd, ref.theta_hat_dot, "thd")


def test_hot_path_input_checks(robots):
    """step keeps its checks: shapes, non-finite or overflowing measurements, dt, a non-finite
    torque, a singular Jacobian (rates raises it too)."""
    ctrl, q0 = _controller(robots, ("panda", "position", {}))
    qd = np.zeros(7)
    with pytest.raises(ShapeError, match=r"shape \(7,\)"):
        ctrl.step(0.0, q0[:6], qd, 1e-3)
    with pytest.raises(ValueError, match="non-finite measurement"):
        ctrl.step(0.0, np.where(np.arange(7) == 2, np.nan, q0), qd, 1e-3)
    with pytest.raises(ValueError, match="non-finite measurement"):
        ctrl.step(0.0, q0, np.full(7, np.inf), 1e-3)
    with pytest.raises(ValueError, match="too large"):
        ctrl.step(0.0, q0, np.full(7, 1e308), 1e-3)  # their sum overflows
    for dt in (0.0, -1e-3, np.nan):
        with pytest.raises(ValueError, match="dt must be > 0"):
            ctrl.step(0.0, q0, qd, dt)
    ctrl.theta_hat = np.full(ctrl.p, np.inf)
    with pytest.raises(ValueError, match="theta_hat"):  # a non-finite estimate is refused as an input
        ctrl.step(0.0, q0, qd, 1e-3)
    ctrl.theta_hat = np.full(ctrl.p, 1e306)  # finite, but Y θ̂ overflows at a fast motion
    with pytest.raises(ArithmeticError, match="non-finite torque"):
        ctrl.step(0.0, q0, np.full(7, 1e3), 1e-3)
    rpr_ctrl, _ = _controller(robots, ("rpr", "paper", {}))
    q_sing = np.array([0.3, 0.0, np.pi / 2])  # r1 = 0, φ2 = π/2: J loses rank
    with pytest.raises(SingularJacobianError):
        rpr_ctrl.step(0.0, q_sing, np.zeros(3), 1e-3)
    with pytest.raises(SingularJacobianError):
        rpr_ctrl.rates(0.0, q_sing, np.zeros(3), np.zeros(5))


def test_lean_checks_take_every_other_input_to_the_full_checks(robots):
    """step and rates test float64 (n,) arrays cheaply; lists, other dtypes and shapes go through
    the full checks, which convert or refuse exactly as before (same τ, same errors)."""
    ctrl, q0 = _controller(robots, ("panda", "position", {}))
    rng = np.random.default_rng(11)
    qd = 0.3 * rng.standard_normal(7)
    th = 0.5 * rng.standard_normal(ctrl.p)
    for conv in (list, lambda a: a.astype(np.float32), lambda a: a[::-1].copy()[::-1]):  # last: a strided view
        f = lambda a: np.asarray(conv(a), dtype=float)  # noqa: E731 - what the full checks convert to
        ref = ctrl.evaluate(0.2, f(q0), f(qd), f(th))
        ctrl.reset(f(th))
        _close(ctrl.step(0.2, conv(q0), conv(qd), 1e-3), ref.tau, "step tau from converted inputs")
        _close(ctrl.rates(0.2, conv(q0), conv(qd), conv(th))[0], ref.tau, "rates tau from converted inputs")
    q_int = np.round(q0).astype(int)  # an integer array is converted, not refused
    ctrl.reset(th)
    _close(ctrl.step(0.2, q_int, qd, 1e-3), ctrl.evaluate(0.2, q_int.astype(float), qd, th).tau, "int q")
    with pytest.raises(ShapeError):
        ctrl.step(0.2, q0.reshape(7, 1), qd, 1e-3)  # a column would broadcast if it got through
    with pytest.raises(ShapeError):
        ctrl.rates(0.2, q0, qd.reshape(1, 7), th)
    with pytest.raises(ShapeError):
        ctrl.rates(0.2, q0, qd, th[:-1])
    with pytest.raises(ValueError, match="non-finite measurement.*theta_hat"):
        ctrl.rates(0.2, q0, qd, np.where(np.arange(ctrl.p) == 5, np.nan, th))
    with pytest.raises(ValueError, match="t must be a finite number"):
        ctrl.rates(np.inf, q0, qd, th)
    with pytest.raises(ValueError, match="dt must be > 0"):
        ctrl.step(0.2, q0, qd, np.array([1e-3, 1e-3]))
    ctrl.reset(th)
    before = ctrl.theta_hat.copy()
    ctrl.theta_hat[3] = np.nan  # a user writing into the estimate is caught before anything changes
    with pytest.raises(ValueError, match="theta_hat"):
        ctrl.step(0.2, q0, qd, 1e-3)
    assert np.isnan(ctrl.theta_hat[3]) and np.array_equal(np.delete(ctrl.theta_hat, 3), np.delete(before, 3))
    for bad in (1.0, before[:-1]):  # a scalar would broadcast into every parameter; a short one fails in numpy
        for update in ("explicit", "implicit"):
            ctrl.update = update
            ctrl.theta_hat = bad
            with pytest.raises(ShapeError, match="theta_hat"):
                ctrl.step(0.2, q0, qd, 1e-3)
    ctrl.update = "explicit"


def test_python_step_warns_once_above_effort_limits(robots):
    """The lean step's effort pre-test still gives the EffortLimitWarning once, τ unclamped."""
    ctrl, q0 = _controller(robots, ("panda", "position", {}))
    ctrl.reset(np.full(ctrl.p, 50.0))  # a heavy estimate: |τ| far above Panda's 87 N m
    qd = np.full(7, 2.0)
    with pytest.warns(EffortLimitWarning):
        tau = ctrl.step(0.1, q0, qd, 1e-3)
    assert np.abs(tau).max() > 87.0  # returned as computed
    with warnings.catch_warnings():
        warnings.simplefilter("error", EffortLimitWarning)
        ctrl.step(0.1, q0, qd, 1e-3)  # warned once until reset()


def test_effort_test_is_per_joint(robots):
    """The effort test compares each joint with its own limit (Panda: 87 N m for joints 1-4, 12 N m
    for 5-7): 13 N m at the shoulder is fine, 13 N m at the wrist is over."""
    ctrl, _ = _controller(robots, ("panda", "position", {}))
    assert ctrl._effort_list == [87.0] * 4 + [12.0] * 3
    assert not ctrl._over_effort([13.0, -50.0, 0.0, 86.9, 11.9, -12.0, 0.0])
    assert ctrl._over_effort([0.0] * 6 + [-12.5])
    assert ctrl._over_effort([87.5] + [0.0] * 6)
    assert not ctrl._over_effort([np.nan] * 7)  # a NaN is the finiteness check's business


def test_last_output_lifecycle(robots):
    ctrl, q0 = _controller(robots, ("rpr", "paper", {}))
    assert ctrl.last_output is None
    ctrl.step(0.1, q0, np.zeros(3), 1e-3)
    out = ctrl.last_output
    assert out is not None and out.tau.shape == (3,)
    # the recorded output does not change when the controller's buffers are reused by later steps
    tau0 = out.tau.copy()
    ctrl.step(0.2, q0 + 0.1, np.ones(3), 1e-3)
    np.testing.assert_array_equal(out.tau, tau0)
    ctrl.reset()
    assert ctrl.last_output is None


class _EvaluateOnly(AdaptiveController):
    """The same law with the simulators' right-hand side taken from evaluate (Controller.rates)."""

    rates = Controller.rates


def test_simulate_rhs_uses_rates_and_matches_evaluate(robots):
    """A simulation whose right-hand side is the hot path equals one driven by evaluate."""
    cfg = PaperConfig(duration=0.3)
    fast, plant, q0 = build_adaptive(cfg)
    fast.set_backend("python")
    kw = {k: getattr(fast, k) for k in ("K_r", "Gamma_inv", "gamma", "lam", "objective", "weighting",
                                        "theta_bar", "sigma0", "sigma_width")}
    slow = _EvaluateOnly(fast.task, fast.trajectory, fast.regressor, **kw)
    calls = {"n": 0}
    orig = fast.rates

    def counting(*a):
        calls["n"] += 1
        return orig(*a)

    fast.rates = counting
    r1 = simulate(fast, plant, q0, duration=0.3, rtol=1e-9, atol=1e-11)
    r2 = simulate(slow, PinocchioPlant(plant.robot), q0, duration=0.3, rtol=1e-9, atol=1e-11)
    assert calls["n"] > 0
    np.testing.assert_allclose(r1.q, r2.q, atol=1e-9)
    np.testing.assert_allclose(r1.theta_hat, r2.theta_hat, atol=1e-7)
    np.testing.assert_allclose(r1.signals["a"], r2.signals["a"], atol=1e-6)


@pytest.mark.parametrize("case", CASES[:6], ids=IDS[:6])
def test_recorded_output_equals_evaluate(robots, case):
    """The output the simulators record (Controller.output, by the hot path) is evaluate's."""
    ctrl, q0 = _controller(robots, case)
    for t, q, qd, th in _states(ctrl, q0, np.random.default_rng(4), k=2):
        _compare(ctrl, ctrl.output(t, q, qd, th), ctrl.evaluate(t, q, qd, th))


def test_damped_mode_and_implicit_update_take_the_reference_path(rpr):
    """The damped mode is not on the hot path: rates, output and step then give evaluate's values,
    and the native step is not used (with the reason). The implicit update is (its Python step is
    pinned to its evaluate version in tests/test_adaptation.py, its native one in tests/test_native.py)."""
    from rac.task.redundancy import Damping

    base = dict(K_r=50.0, Gamma_inv=5.0, gamma=10.0, lam=-1.0, objective=paper_objective())
    traj = Circle.through((0.83, 0.19), 0.2, 5.0)
    damped = AdaptiveController(PlanarPosition(rpr, "ee"), traj, RPRRegressor(), damping=Damping(), **base)
    from rac import _native

    assert damped.backend == "python" and ("damped" in damped.backend_reason or not _native.available())
    q, qd, th = np.array([0.7, 0.05, -0.7]), np.array([0.3, -0.2, 0.1]), np.full(5, 0.5)  # r1 near 0: damped
    ref = damped.evaluate(0.2, q, qd, th)
    tau, thd = damped.rates(0.2, q, qd, th)
    np.testing.assert_array_equal(tau, ref.tau)
    np.testing.assert_array_equal(thd, ref.theta_hat_dot)
    _compare(damped, damped.output(0.2, q, qd, th), ref)
    implicit = AdaptiveController(PlanarPosition(rpr, "ee"), traj, RPRRegressor(), update="implicit", **base)
    assert implicit.backend == ("native" if _native.available() else "python")  # the implicit step is native too
    implicit.reset(th)
    tau_i = implicit.step(0.2, q, qd, 1e-3)
    assert np.isfinite(tau_i).all() and not np.array_equal(implicit.theta_hat, th)
