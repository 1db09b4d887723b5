import numpy as np
import pytest

from rac.controllers import AdaptiveController
from rac.controllers.lyapunov import lyapunov_rate
from rac.controllers.weighting import Constant
from rac.errors import GainError, ShapeError, SingularJacobianError
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.robot.rpr import THETA_PAPER, RPRRegressor
from rac.sim import PinocchioPlant as Plant
from rac.sim import simulate, simulate_sampled
from rac.task.objectives import Quadratic, paper_objective
from rac.task.tasks import PlanarPosition
from rac.task.trajectories import Circle


def _ctrl(rpr, **kw):
    args = dict(K_r=50.0, Gamma_inv=5.0, gamma=10.0, lam=-1.0, objective=paper_objective())
    args.update(kw)
    return AdaptiveController(PlanarPosition(rpr, "ee"), Circle.through((0.83, 0.19), 0.2, 5.0), RPRRegressor(),
                              **args)


@pytest.mark.parametrize("kw, msg", [
    (dict(K_r=np.diag([1.0, -1.0, 1.0])), "K_r must be positive definite"),
    (dict(K_r=np.array([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]])), "K_r must be symmetric"),
    (dict(Gamma_inv=np.zeros(5)), "Gamma_inv must be positive definite"),
    (dict(gamma=0.0), "gamma must be > 0"),
    (dict(lam=0.0), "non-zero"),
    (dict(theta_bar=-1.0), "theta_bar"),
    (dict(sigma0=-1.0), "sigma0"),
    (dict(sigma_width=1.5), "sigma_width"),
])
def test_gain_validation(rpr, kw, msg):
    with pytest.raises(GainError, match=msg):
        _ctrl(rpr, **kw)


def test_shape_validation(rpr):
    with pytest.raises(ShapeError, match=r"K_r must be .*\(3, 3\)"):
        _ctrl(rpr, K_r=np.eye(4))
    with pytest.raises(ShapeError, match="theta_hat0"):
        _ctrl(rpr, theta_hat0=np.zeros(4))
    with pytest.raises(ShapeError, match="objective"):
        _ctrl(rpr, objective=Quadratic(np.zeros(4), 1.0))
    c = _ctrl(rpr)
    with pytest.raises(ShapeError, match=r"shape \(3,\)"):
        c.step(0.0, np.zeros(2), np.zeros(3), 1e-3)
    for q, qd in ((np.array([np.nan, 0.3, 0.0]), np.zeros(3)), (np.array([0.7, 0.3, -0.7]), np.array([0, np.inf, 0])),
                  (np.array([0.7, 0.3, -0.7]), np.array([np.nan, 0, 0]))):
        with pytest.raises(ValueError, match="non-finite measurement"):
            c.step(0.0, q, qd, 1e-3)
    with pytest.raises(ValueError, match="dt must be > 0"):
        c.step(0.0, np.array([0.7, 0.3, -0.7]), np.zeros(3), 0.0)


def test_singular_configuration_raises(rpr):
    c = _ctrl(rpr)
    with pytest.raises(SingularJacobianError):
        c.step(0.0, np.array([0.3, 0.0, np.pi / 2]), np.zeros(3), 1e-3)


def test_torque_is_eq18_with_true_parameters(rpr, rng):
    """With θ̂ = θ, Y θ̂ = D a + C v: τ equals the model-based law."""
    c = _ctrl(rpr, theta_hat0=THETA_PAPER)
    q, qd = np.array([0.7, 0.4, -0.7]), rng.standard_normal(3)
    out = c.evaluate(0.2, q, qd, THETA_PAPER)
    D, C = rpr.mass_matrix(q), rpr.coriolis_matrix(q, qd)
    np.testing.assert_allclose(out.tau, D @ out.refs.a + C @ out.refs.v - 50.0 * (qd - out.refs.v), atol=1e-10)


def test_adaptation_law_eq22(rpr, rng):
    c = _ctrl(rpr, theta_bar=1.0, sigma0=3.0)
    q, qd = np.array([0.7, 0.4, -0.7]), rng.standard_normal(3)
    th = np.full(5, 2.0)  # |θ̂| > θ̄: σ = σ0
    out = c.evaluate(0.2, q, qd, th)
    assert out.sigma == 3.0
    np.testing.assert_allclose(out.theta_hat_dot, -5.0 * (out.Y.T @ out.rho * out.w) - 3.0 * 5.0 * th, atol=1e-12)
    assert _ctrl(rpr, theta_bar=10.0, sigma0=3.0).evaluate(0.2, q, qd, th).sigma == 0.0
    c_frozen = _ctrl(rpr, adapt=False)
    np.testing.assert_array_equal(c_frozen.evaluate(0.2, q, qd, th).theta_hat_dot, 0.0)


def test_sigma_ramp(rpr):
    c = _ctrl(rpr, theta_bar=7.0, sigma0=20.0, sigma_width=0.1)
    unit = np.ones(5) / np.sqrt(5)
    assert c.sigma(6.2 * unit) == 0.0
    assert c.sigma(6.65 * unit) == pytest.approx(10.0)
    assert c.sigma(7.5 * unit) == 20.0


def test_lyapunov_derivative_matches_theorem1(rpr, rng):
    """V̇ computed from its definition equals -ρᵀK_rρ - σθ̃ᵀθ̂ (Theorem 1) at arbitrary states."""
    cfg = PaperConfig()
    ctrl, plant, _ = build_adaptive(cfg)
    for _ in range(10):
        q = np.array([rng.uniform(-1, 1), rng.uniform(0.3, 0.9), rng.uniform(-2, -0.3)])
        qd = rng.standard_normal(3)
        th = rng.standard_normal(5) * 3
        t = rng.uniform(0, 10)
        Vdot, bound = lyapunov_rate(ctrl, plant, t, q, qd, th, THETA_PAPER)
        assert Vdot == pytest.approx(bound, rel=1e-8, abs=1e-8 * ctrl.weighting.value(t) ** 2)
        out = ctrl.evaluate(t, q, qd, th)
        assert bound <= -out.rho @ ctrl.K_r @ out.rho + 1e-9


def test_step_at_1khz_agrees_with_continuous_run(rpr):
    """A 1 kHz loop (zero-order hold) stays within 2e-3 rad/m of the continuous closed loop
    over 0.5 s, and the gap shrinks about linearly with the period."""
    ctrl = _ctrl(rpr, K_r=10.0, Gamma_inv=1.0, gamma=5.0, weighting=Constant())
    plant = Plant(rpr)
    q0 = np.array([0.7, 0.3, -0.7])
    T = 0.5
    cont = simulate(ctrl, plant, q0, duration=T, output_period=0.01, rtol=1e-10, atol=1e-12)
    assert np.abs(cont.q[-1] - q0).max() > 0.5  # the arm really moves
    gaps = []
    for dt in (1e-3, 2.5e-4):
        res = simulate_sampled(ctrl, plant, q0, duration=T, dt=dt)
        assert res.t[-1] == pytest.approx(T)
        gaps.append(max(np.abs(res.q[-1] - cont.q[-1]).max(),
                        0.1 * np.abs(res.theta_hat[-1] - cont.theta_hat[-1]).max()))
    assert gaps[0] < 2e-3
    assert gaps[1] < gaps[0] / 2.5
    # step() leaves the controller holding the final estimate
    np.testing.assert_array_equal(ctrl.theta_hat, res.theta_hat[-1])


def test_regressor_must_fit_robot(panda):
    from rac.task.tasks import Position
    with pytest.raises(ShapeError, match="does not fit panda"):
        AdaptiveController(Position(panda, "panda_hand_tcp"), Circle((0.3, 0.0, 0.5), 0.1, 4.0), RPRRegressor(),
                           K_r=1.0, Gamma_inv=1.0, gamma=1.0, lam=-1.0)


def _panda_setup(panda, kind):
    import pinocchio as pin

    from rac.controllers.weighting import PaperWeighting
    from rac.robot.regressor import PinocchioRegressor
    from rac.task.tasks import Pose, Position
    from rac.task.trajectories import FromCallable

    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    reg = PinocchioRegressor(panda)
    if kind == "position":
        task = Position(panda, "panda_hand_tcp")
        traj = Circle(center=tuple(task.value(q0) - [0.1, 0, 0]), radius=0.1, period=4.0)
    else:
        task = Pose(panda, "panda_hand_tcp")
        M0 = task.value(q0)
        wd, pd = np.array([0.2, -0.1, 0.3]), np.array([0.05, 0.02, -0.03])
        traj = FromCallable(lambda t: (pin.SE3(pin.exp3(wd * t) @ M0.rotation, M0.translation + pd * t),
                                       np.concatenate([pd, wd]), np.zeros(6)))
    ctrl = AdaptiveController(task, traj, reg, K_r=20.0, Gamma_inv=0.5, gamma=5.0, lam=-1.0,
                              objective=Quadratic(q0, 1.0), weighting=PaperWeighting(),
                              theta_hat0=0.8 * reg.parameters_of(panda))
    return ctrl, q0


@pytest.mark.parametrize("kind", ["position", "pose"])
def test_lyapunov_derivative_panda(panda, rng, kind):
    """Theorem 1's V̇ identity on a 7-joint arm with gravity, for the 3-D and the 6-D task:
    checks v̇ (incl. the SO(3) error rate), the regressor and the adaptation law together."""
    ctrl, q0 = _panda_setup(panda, kind)
    plant = Plant(panda)
    theta = ctrl.regressor.parameters_of(panda)
    for _ in range(5):
        q = q0 + 0.1 * rng.standard_normal(7)
        qd = rng.standard_normal(7)
        th = theta + rng.standard_normal(theta.size)
        t = rng.uniform(0, 3)
        Vdot, bound = lyapunov_rate(ctrl, plant, t, q, qd, th, theta)
        assert Vdot == pytest.approx(bound, rel=1e-7, abs=1e-7 * ctrl.weighting.value(t) ** 2)


def test_panda_closed_loop(panda):
    """The adaptive law on Panda (3-D position task, 43 base parameters, gravity): V decreases, e shrinks."""
    ctrl, q0 = _panda_setup(panda, "position")
    res = simulate(ctrl, Plant(panda), q0, duration=1.0)
    assert np.diff(res.V).max() <= 1e-7 * res.V[0]
    en = np.linalg.norm(res.e, axis=1)
    assert en[-1] < 1e-3 and en[-1] < 0.2 * en.max()


def test_sampled_loop_needs_w_max(rpr):
    """rac.controllers.weighting's claim: at 1 kHz the paper's unbounded w_t destabilises the loop
    (within 0.5 s on this arm), while w capped at safe_w_max(1 ms) keeps it bounded."""
    from rac.controllers.weighting import PaperWeighting, Saturated, safe_w_max
    from rac.errors import SimulationDivergedError

    dt = 1e-3
    ctrl, plant, q0 = build_adaptive(PaperConfig())
    probe = ctrl.evaluate(0.3, q0, np.array([1.0, 2.0, -3.0]), np.zeros(5))
    w_max = safe_w_max(dt, probe.Y, ctrl.Gamma_inv, plant.mass_matrix(q0))
    plant.substeps = 4  # RK4 steps of the plant per period
    with pytest.raises(SimulationDivergedError) as info:
        simulate_sampled(ctrl, plant, q0, duration=1.0, dt=dt)
    assert info.value.t < 0.5
    capped, _, _ = build_adaptive(PaperConfig(), weighting=Saturated(PaperWeighting(), w_max))
    res = simulate_sampled(capped, plant, q0, duration=2.0, dt=dt)
    assert np.abs(res.tau).max() < 200.0
    assert np.linalg.norm(res.e[-1]) < 0.01


def test_panda_pose_task_closed_loop(panda):
    """6-D pose task (r = 1) with a moving, rotating target: V decreases, both errors stay small."""
    ctrl, q0 = _panda_setup(panda, "pose")
    res = simulate(ctrl, Plant(panda), q0, duration=1.0)
    assert np.diff(res.V).max() <= 1e-7 * res.V[0]
    e_pos, e_rot = np.linalg.norm(res.e[:, :3], axis=1), np.linalg.norm(res.e[:, 3:], axis=1)
    assert e_pos.max() < 2e-3 and e_rot.max() < 2e-3
    assert e_pos[-1] < 1e-4 and e_rot[-1] < 1e-4


def test_control_output_is_a_deprecated_alias_of_adaptive_output():
    """The adaptive law's output is AdaptiveOutput; ControlOutput still imports, with a DeprecationWarning."""
    import importlib

    from rac.controllers import AdaptiveOutput, ControllerOutput

    assert issubclass(AdaptiveOutput, ControllerOutput)
    for module in ("rac", "rac.controllers", "rac.controllers.adaptive"):
        with pytest.warns(DeprecationWarning, match="AdaptiveOutput"):
            assert getattr(importlib.import_module(module), "ControlOutput") is AdaptiveOutput
    import rac

    assert "ControlOutput" not in rac.__all__ and "AdaptiveOutput" in rac.__all__
    with pytest.raises(AttributeError):
        rac.NoSuchName


@pytest.mark.parametrize("backend", ["python", "native"])
def test_desired_rotation_hook(panda, backend):
    """R_d(t) of a Pose task: the output's target when it holds it, else the trajectory's; never
    forcing a lazy output; None for a position task."""
    import pinocchio as pin

    from rac.controllers.adaptive import native_available
    from rac.controllers.adaptive.output import LazyOutput
    from rac.robot.regressor import PinocchioRegressor
    from rac.task.tasks import Pose, Position
    from rac.task.trajectories import Fixed

    if backend == "native" and not native_available():
        pytest.skip("native step not built")
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    task = Pose(panda, "panda_hand_tcp")
    M0 = task.value(q0)
    target = pin.SE3(pin.exp3(np.array([0.05, -0.02, 0.03])) @ M0.rotation, M0.translation)
    reg = PinocchioRegressor(panda)
    ctrl = AdaptiveController(task, Fixed(target), reg, K_r=20.0, Gamma_inv=0.5, gamma=5.0, lam=-1.0,
                              theta_hat0=reg.parameters_of(panda), backend=backend)
    assert ctrl.backend == backend
    out = ctrl.output(0.2, q0, np.zeros(7), ctrl.theta_hat0)
    np.testing.assert_array_equal(ctrl.desired_rotation(0.2, out), target.rotation)
    np.testing.assert_array_equal(ctrl.desired_rotation(0.2), target.rotation)
    if backend == "native":
        assert isinstance(out, LazyOutput) and out.target_if_computed is None  # not computed by asking
        assert "target" not in vars(out)
        out.Y  # noqa: B018 - computes the lazy fields
    assert out.target_if_computed is out.target
    np.testing.assert_array_equal(ctrl.desired_rotation(0.2, out), target.rotation)
    pos = AdaptiveController(Position(panda, "panda_hand_tcp"), Fixed(M0.translation), reg, K_r=20.0,
                             Gamma_inv=0.5, gamma=5.0, lam=-1.0, backend=backend)
    assert pos.desired_rotation(0.2, pos.output(0.2, q0, np.zeros(7), pos.theta_hat0)) is None


@pytest.mark.parametrize("backend", ["python", "native"])
def test_the_explicit_steps_effort_warning_points_at_the_caller(panda, backend):
    import warnings

    from rac.controllers.adaptive import native_available
    from rac.errors import EffortLimitWarning
    from rac.robot.regressor import PinocchioRegressor
    from rac.task.tasks import Position
    from rac.task.trajectories import Fixed

    if backend == "native" and not native_available():
        pytest.skip("native step not built")
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    task = Position(panda, "panda_hand_tcp")
    reg = PinocchioRegressor(panda)
    ctrl = AdaptiveController(task, Fixed(task.value(q0)), reg, K_r=20.0, Gamma_inv=0.5, gamma=5.0, lam=-1.0,
                              theta_hat0=50.0 * np.ones(reg.n_params), backend=backend)
    assert ctrl.backend == backend
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        ctrl.step(0.1, q0, np.full(7, 0.2), 1e-3)
    hits = [x for x in w if issubclass(x.category, EffortLimitWarning)]
    assert hits and hits[0].filename == __file__


def test_only_the_native_backend_imports_the_native_core():
    """In the adaptive package (its __init__ included, which import-linter's package-wide contract
    cannot single out), only native.py imports rac._native; and rac._native imports nothing of rac."""
    import ast
    from pathlib import Path

    import rac

    root = Path(rac.__file__).parent

    def imports(path, package):
        out = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                out |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
                mod = ".".join(base + ([node.module] if node.module else []))
                out |= {mod} | {f"{mod}.{a.name}" for a in node.names}
        return out

    for path in sorted((root / "controllers" / "adaptive").glob("*.py")):
        uses = any(m == "rac._native" or m.startswith("rac._native.")
                   for m in imports(path, "rac.controllers.adaptive"))
        assert uses == (path.name == "native.py"), path.name
    leaf = set().union(*(imports(f, "rac._native") for f in sorted((root / "_native").glob("*.py"))))
    assert not {m for m in leaf if m.startswith("rac.") and not m.startswith("rac._native")}, leaf
