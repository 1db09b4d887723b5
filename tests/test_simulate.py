import numpy as np
import pytest

from rac.controllers.lyapunov import lyapunov_rate
from rac.controllers.weighting import Constant
from rac.errors import SimulationDivergedError
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.robot.rpr import THETA_PAPER
from rac.sim import SimulationResult, simulate


@pytest.fixture(scope="module")
def adaptive_run():
    cfg = PaperConfig(duration=1.5)
    ctrl, plant, q0 = build_adaptive(cfg)
    return ctrl, plant, simulate(ctrl, plant, q0, duration=cfg.duration)


def test_lyapunov_never_increases(adaptive_run):
    """Theorem 1: V is non-increasing along the adaptive run (beyond integration error)."""
    _, _, res = adaptive_run
    assert np.isfinite(res.V).all()
    dV = np.diff(res.V)
    assert dV.max() <= 1e-7 * res.V[0]
    assert res.V[-1] < 0.05 * res.V[0]  # and it does decrease


def test_lyapunov_bound_along_run(adaptive_run):
    """V̇ ≤ -ρᵀK_rρ at samples of the run, and V̇ equals Theorem 1's expression."""
    ctrl, plant, res = adaptive_run
    for i in range(0, len(res.t), 150):
        Vdot, bound = lyapunov_rate(ctrl, plant, res.t[i], res.q[i], res.qd[i], res.theta_hat[i], THETA_PAPER)
        out = ctrl.evaluate(res.t[i], res.q[i], res.qd[i], res.theta_hat[i])
        assert Vdot == pytest.approx(bound, rel=1e-7, abs=1e-9)
        assert Vdot <= -out.rho @ ctrl.K_r @ out.rho + 1e-9


def test_non_adaptive_true_parameters_track_exactly():
    """Section 6.4 with θ̂ = θ: the error decays like exp(-γ t) down to round-off."""
    cfg = PaperConfig(duration=4.0)
    ctrl, plant, q0 = build_adaptive(cfg, adapt=False, theta_hat0=THETA_PAPER, weighting=Constant())
    # at the default atol = 1e-9 the integrator itself leaves ~3e-9 m; tighten it to see the law
    res = simulate(ctrl, plant, q0, duration=cfg.duration, rtol=1e-10, atol=1e-12)
    en = np.linalg.norm(res.e, axis=1)
    assert en[-1] < 1e-10
    np.testing.assert_array_equal(res.theta_hat, np.tile(THETA_PAPER, (len(res.t), 1)))


@pytest.mark.slow
def test_non_adaptive_wrong_parameters_keep_an_error():
    """Section 6.4 with θ̂ = (1, 1, 1, 1, 1): a steady-state error remains."""
    cfg = PaperConfig(duration=10.0)
    ctrl, plant, q0 = build_adaptive(cfg, adapt=False, theta_hat0=np.ones(5), weighting=Constant())
    res = simulate(ctrl, plant, q0, duration=cfg.duration)
    en = np.linalg.norm(res.e, axis=1)
    last_lap = res.t >= 5.0
    assert np.sqrt(np.mean(en[last_lap] ** 2)) > 5e-4
    assert en[last_lap].max() < 0.05  # bounded


@pytest.mark.slow
def test_fixed_rk4_at_1ms_diverges_on_the_paper_run():
    """The stiffness warning of the issue: RK4 at 1 ms leaves its stability region late in the run."""
    ctrl, plant, q0 = build_adaptive(PaperConfig())
    with pytest.raises(SimulationDivergedError) as info:
        simulate(ctrl, plant, q0, duration=10.0, method="rk4")
    err = info.value
    assert 2.0 < err.t < 10.0
    assert "exceeds" in err.reason or "non-finite" in err.reason or "singular" in err.reason
    assert err.partial is not None and len(err.partial) > 1000 and not err.partial.info["complete"]


def test_save_and_load(adaptive_run, tmp_path):
    _, _, res = adaptive_run
    path = res.save(tmp_path / "run.npz")
    back = SimulationResult.load(path)
    for k in SimulationResult._ARRAYS:
        np.testing.assert_array_equal(getattr(back, k), getattr(res, k))
    assert sorted(back.signals) == sorted(res.signals) and {"v", "a", "rho", "w", "sigma", "V"} <= set(res.signals)
    for k in res.signals:
        np.testing.assert_array_equal(back.signals[k], res.signals[k])
    np.testing.assert_array_equal(back.theta_true, res.theta_true)
    assert back.joint_names == res.joint_names and back.info == res.info
    with pytest.raises(FileNotFoundError):
        SimulationResult.load(tmp_path / "missing.npz")


def test_joint_limit_violations_are_reported():
    """H centred at r1 = -0.3 drives the prismatic joint below 0: reported, not hidden."""
    cfg = PaperConfig(duration=3.0, h_r1_center=-0.3, lam=-5.0)
    ctrl, plant, q0 = build_adaptive(cfg, adapt=False, theta_hat0=THETA_PAPER, weighting=Constant())
    try:
        res = simulate(ctrl, plant, q0, duration=cfg.duration)
    except SimulationDivergedError as exc:  # may end at the r1 = 0 singularity; the partial run tells
        res = exc.partial
    assert res.joint_limit_violations >= 1
    assert res.joint_limit_samples > 0
    assert res.q[:, 1].min() < 0.0


def test_plant_with_other_payload_is_not_the_model():
    """A heavier load in the plant (+1 kg): the adaptive law still tracks, θ_true reflects the load."""
    cfg = PaperConfig(duration=3.0, payload_change=1.0, theta_bar=10.0)  # Theorem 1 needs θ̄ > ‖θ‖ = 8.06
    ctrl, plant, q0 = build_adaptive(cfg)
    res = simulate(ctrl, plant, q0, duration=cfg.duration)
    assert res.theta_true[0] == pytest.approx(6.8)
    assert np.linalg.norm(res.e[-1]) < 1e-4
    assert np.diff(res.V).max() <= 1e-7 * res.V[0]


def test_bad_arguments(adaptive_run):
    ctrl, plant, _ = adaptive_run
    with pytest.raises(ValueError, match="method"):
        simulate(ctrl, plant, np.zeros(3), method="euler")
    with pytest.raises(ValueError, match="q0"):
        simulate(ctrl, plant, np.zeros(2))


def test_singular_jacobian_stops_the_run_with_time_and_place(rpr):
    """H pulling the arm to r1 = 0, φ2 = π/2 (singular, section 6.1) along the self-motion
    manifold of a fixed target: the run stops there and says when and where."""
    from rac.controllers import AdaptiveController
    from rac.robot.rpr import RPRRegressor
    from rac.sim import PinocchioPlant as Plant
    from rac.task.objectives import Quadratic
    from rac.task.tasks import PlanarPosition
    from rac.task.trajectories import Fixed

    ctrl = AdaptiveController(PlanarPosition(rpr, "ee"), Fixed((0.0, 0.6)), RPRRegressor(), K_r=50.0,
                              Gamma_inv=1.0, gamma=5.0, lam=-5.0, objective=Quadratic([0, 0, np.pi / 2], [1, 100, 1]),
                              theta_hat0=THETA_PAPER, adapt=False)
    with pytest.raises(SimulationDivergedError, match="singular") as info:
        simulate(ctrl, Plant(rpr), np.array([0.3, 0.4, 1.2]), duration=6.0)
    err = info.value
    assert 1.0 < err.t < 6.0
    assert "q = [" in err.reason
    # the partial record ends at the last accepted integrator step before the failure
    assert err.partial is not None and 0 <= err.t - err.partial.t[-1] < 0.1


@pytest.mark.slow
def test_default_tolerance_is_accurate_on_the_paper_run():
    """The default rtol 1e-7 agrees with rtol 1e-10 over the first 2 s (the stiff transient)."""
    ctrl, plant, q0 = build_adaptive(PaperConfig())
    a = simulate(ctrl, plant, q0, duration=2.0)
    b = simulate(ctrl, plant, q0, duration=2.0, rtol=1e-10, atol=1e-12)
    assert np.abs(a.q - b.q).max() < 1e-6
    assert np.abs(a.e - b.e).max() < 1e-7      # against errors of ~1e-6..4e-3 m
    assert np.abs(a.theta_hat - b.theta_hat).max() < 1e-4


def test_format_1_files_still_load(tmp_path):
    """A result file written by rac 0.1's format 1 (v, w, V as top-level arrays) loads into signals."""
    import json

    N, n, p = 4, 3, 5
    arrays = {k: np.arange(N * n, dtype=float).reshape(N, n) for k in ("q", "qd", "tau", "v")}
    arrays.update(t=np.linspace(0, 0.003, N), theta_hat=np.ones((N, p)), x=np.zeros((N, 2)), x_d=np.zeros((N, 2)),
                  e=np.zeros((N, 2)), w=np.full(N, 8.3), V=np.array([3.0, 2.0, 1.0, 0.5]))
    meta = {"format": "rac.SimulationResult/1", "joint_limit_violations": 0, "joint_limit_samples": 0,
            "joint_names": ["phi1", "r1", "phi2"], "info": {"method": "dopri5"}}
    path = tmp_path / "old.npz"
    np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)
    res = SimulationResult.load(path)
    np.testing.assert_array_equal(res.V, [3.0, 2.0, 1.0, 0.5])
    np.testing.assert_array_equal(res.signals["v"], arrays["v"])
    assert res.w[0] == 8.3 and res.joint_names == ["phi1", "r1", "phi2"] and len(res) == N


# -- the desired rotation of a pose run (signal R_d) -------------------------------------------------------
def _pose_controller(panda):
    import pinocchio as pin

    from rac import AdaptiveController, PaperWeighting, PinocchioRegressor, Pose, Quadratic
    from rac.task.trajectories import MinimumJerk, PosePath

    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    task = Pose(panda, "panda_hand_tcp")
    M0 = task.value(q0)
    R1 = pin.exp3(np.array([0.3, -0.4, 0.35])) @ M0.rotation
    path = PosePath(MinimumJerk(tuple(M0.translation), tuple(M0.translation + [0.02, 0.03, -0.01]), 0.3), M0,
                    goal_rotation=R1, rotation_duration=0.3)
    reg = PinocchioRegressor(panda)
    ctrl = AdaptiveController(task, path, reg, K_r=100 * panda.mass_matrix(q0), Gamma_inv=0.02, gamma=10.0,
                              lam=-1.0, objective=Quadratic(q0, 1.0), weighting=PaperWeighting(),
                              theta_hat0=reg.parameters_of(panda), adapt=False)
    return ctrl, path, q0


@pytest.mark.parametrize("loop", ["continuous", "sampled", "limited"])
def test_pose_runs_record_the_desired_rotation(panda, tmp_path, loop):
    """R_d (N, 3, 3) is the rotation of the target the controller used at each sample (its output's
    ``target``), it turns as the path asks, and it survives save/load."""
    import pinocchio as pin

    from rac import PinocchioPlant
    from rac.controllers.saturation import Limited
    from rac.sim import simulate_sampled

    ctrl, path, q0 = _pose_controller(panda)
    plant = PinocchioPlant(panda)
    if loop == "continuous":
        res = simulate(ctrl, plant, q0, duration=0.4, output_period=0.01)
    else:
        run = Limited(ctrl, effort="urdf") if loop == "limited" else ctrl
        res = simulate_sampled(run, plant, q0, duration=0.4, dt=1e-3)
    assert res.R_d is not None and res.R_d.shape == (len(res.t), 3, 3)
    for k in range(0, len(res.t), 7):
        target = ctrl.evaluate(res.t[k], res.q[k], res.qd[k], res.theta_hat[k]).target
        np.testing.assert_allclose(res.R_d[k], target.rotation, atol=1e-14)
        np.testing.assert_allclose(res.x_d[k], target.translation, atol=1e-14)
    # the desired frame turns by the path's 0.62 rad between the first and the last sample
    turn = np.linalg.norm(pin.log3(res.R_d[-1] @ res.R_d[0].T))
    assert turn == pytest.approx(np.linalg.norm([0.3, -0.4, 0.35]), abs=1e-9)
    back = SimulationResult.load(res.save(tmp_path / "pose.npz"))
    np.testing.assert_array_equal(back.R_d, res.R_d)


def test_position_runs_record_no_desired_rotation(adaptive_run, tmp_path):
    _, _, res = adaptive_run
    assert res.R_d is None and "R_d" not in res.signals
    assert SimulationResult.load(res.save(tmp_path / "planar.npz")).R_d is None


def test_desired_rotation_never_forces_a_lazy_output(panda):
    """The native path's outputs compute ``target`` only when read (a Python re-evaluation): the
    recorder's R_d then comes from the trajectory, with the same value, and the output stays lazy."""
    from rac.controllers.adaptive.output import LazyOutput

    ctrl, path, q0 = _pose_controller(panda)
    full = ctrl.evaluate(0.2, q0, np.zeros(7), ctrl.theta_hat0)

    def fill():
        raise AssertionError("the lazy fields were computed")

    lazy = LazyOutput(fill, tau=full.tau, theta_hat_dot=full.theta_hat_dot, x=full.x, x_d=full.x_d, e=full.e)
    R_d = ctrl.desired_rotation  # the Controller hook the recorder asks (rac.controllers.base)
    np.testing.assert_allclose(R_d(0.2, lazy), path.sample(0.2)[0].rotation, atol=0)
    np.testing.assert_allclose(R_d(0.2, full), full.target.rotation, atol=0)
    assert "target" not in vars(lazy)


@pytest.mark.parametrize("backend", ["python", "native"])
def test_a_plant_changed_during_the_run_is_refused(backend):
    """simulate's fast right-hand sides read the plant's friction, armature and inertias once; a
    plant changed from on_sample is refused with a clear error instead of being ignored. A plant
    with a torque limiter (the plain path, which reads them live) still applies the change."""
    from rac import _native
    from rac.errors import ArgumentError
    from rac.sim import PinocchioPlant

    if backend == "native" and not _native.available():
        pytest.skip("native step not built")
    ctrl, plant, q0 = build_adaptive(PaperConfig())
    ctrl.set_backend(backend)

    def bump(t, sample):
        if t >= 0.1:
            plant.friction[:] = 20.0

    with pytest.raises(ArgumentError, match="changed during the run"):
        simulate(ctrl, plant, q0, duration=0.3, on_sample=bump)
    limited = PinocchioPlant(plant.robot, torque_limits=True)
    ctrl.reset()
    runs = {}
    for name, change in (("same", False), ("bumped", True)):
        limited.friction[:] = 0.0
        res = simulate(ctrl, limited, q0, duration=0.3,
                       on_sample=(lambda t, s: limited.friction.__setitem__(slice(None), 20.0) if t >= 0.1 else None)
                       if change else None)
        runs[name] = res.q[-1]
        ctrl.reset()
    assert np.abs(runs["bumped"] - runs["same"]).max() > 1e-4  # the change was applied
