"""Bad arguments, at every public entry point: each works or raises a RacError subclass that
names the argument, the bad value and what is allowed (and still is a ValueError)."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rac
from rac.cli import main
from rac.controllers.weighting import Constant, Exponential, PaperWeighting, Power, Saturated
from rac.errors import ArgumentError, GainError, RacError, RobotLoadError, ShapeError
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.sim import PinocchioPlant, simulate, simulate_sampled
from rac.task.trajectories import Circle, Fixed, FromCallable, MinimumJerk


@pytest.fixture(scope="module")
def paper():
    return build_adaptive(PaperConfig())


# -- the CLI: every documented bad-option case is one line and exit status 2 ---------------------------
BAD_OPTIONS = [
    (["reproduce", "--out", "{tmp}/a", "--duration", "0.2", "--method", "rk4", "--substeps", "0"],
     "--substeps: must be an integer >= 1, got '0'"),
    (["reproduce", "--out", "{tmp}/a", "--duration", "0"], "--duration: must be a finite number > 0, got 0"),
    (["reproduce", "--out", "{tmp}/a", "--duration", "nan"], "--duration: must be a finite number > 0, got nan"),
    (["reproduce", "--out", "{tmp}/a", "--gamma", "0"], "--gamma: must be a finite number > 0, got 0"),
    (["reproduce", "--out", "{tmp}/a", "--sigma-width", "1.5"], "--sigma-width: must be in [0, 1), got 1.5"),
    (["reproduce", "--out", "{tmp}/a", "--rtol", "-1"], "--rtol: must be a finite number > 0, got -1"),
    (["reproduce", "--out", "{tmp}/a", "--method", "euler"], "--method: invalid choice: 'euler'"),
    (["reproduce", "--out", "{tmp}/a", "--friction", "-1"], "--friction: must be a finite number >= 0, got -1"),
    (["reproduce", "--out", "{tmp}/a", "--payload-change", "-100"], "payload_mass must be > -"),
    (["reproduce", "--out", "{tmp}/file"], "--out must be a directory, got"),
    (["reproduce", "--out", "{tmp}/file/sub"], "is a file, not a directory"),
    (["reproduce"], "the following arguments are required: --out"),
    (["simulate", "rpr", "--frame", "ee", "--task", "planar", "--duration", "0"],
     "--duration: must be a finite number > 0"),
    (["simulate", "rpr", "--frame", "ee", "--task", "planar", "--radius", "0"],
     "--radius: must be a finite number > 0"),
    (["simulate", "rpr", "--frame", "ee", "--task", "planar", "--period", "-4"],
     "--period: must be a finite number > 0"),
    (["simulate", "rpr", "--frame", "ee", "--task", "planar", "--payload", "-5"],
     "--payload: must be a finite number >= 0"),
    (["simulate", "rpr", "--frame", "ee", "--task", "planar", "--lam", "0"], "--lam: must be a finite non-zero number"),
    (["simulate", "rpr", "--frame", "ee", "--task", "planar", "--kr", "inf"],
     "--kr: must be a finite number > 0, got inf"),
    (["simulate", "rpr", "--frame", "ee", "--task", "planar", "--q0", "0", "0.5"],
     "--q0 must have shape (3,), got (2,)"),
    (["simulate", "rpr", "--frame", "ee", "--task", "planar", "--q0", "0", "nan", "0"],
     "--q0: must be a finite number"),
    (["simulate", "rpr", "--frame", "ee", "--task", "planar", "--out", "{tmp}/file/x.npz"],
     "is a file, not a directory"),
    (["simulate", "rpr", "--frame", "ee", "--task", "planar", "--out", "{tmp}/file"], "--out must be a directory, got"),
    (["simulate", "rpr", "--frame", "tip", "--task", "planar"], "no frame 'tip'"),
    (["simulate", "no_such_robot", "--frame", "ee"], "no_such_robot"),
    (["simulate", "rpr", "--frame", "ee", "--task", "planar", "--no-such-option"], "unrecognized arguments"),
    (["bench", "--repeat", "0"], "--repeat: must be an integer >= 1"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
]


@pytest.mark.parametrize("argv, message", BAD_OPTIONS, ids=[" ".join(a[:1] + a[-2:]) for a, _ in BAD_OPTIONS])
def test_cli_bad_option_is_one_line_and_exit_2(tmp_path, capsys, argv, message):
    (tmp_path / "file").write_text("not a directory")
    status = main([a.replace("{tmp}", str(tmp_path)) for a in argv])
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert status == 2
    assert len(lines) == 1 and lines[0].startswith("rac: error: "), captured.err
    assert message in lines[0]
    assert "Traceback" not in captured.err
    assert captured.out == ""  # nothing ran: checked before any work
    assert not (tmp_path / "a").exists()  # and nothing was created


def test_cli_debug_shows_the_traceback(capsys):
    assert main(["simulate", "rpr", "--frame", "tip", "--task", "planar", "--debug"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().splitlines()[-1].startswith("rac: error: ")


# -- the API -------------------------------------------------------------------------------------------
def _is_rac_value_error(exc) -> bool:
    return isinstance(exc, RacError) and isinstance(exc, ValueError)


def test_evaluate_rejects_wrong_shapes_and_non_finite_inputs(paper):
    ctrl, _, q0 = paper
    th, z = ctrl.theta_hat0, np.zeros(3)
    with pytest.raises(ShapeError, match=r"shape \(3,\).*got \(2,\)"):  # not a Pinocchio C++ message
        ctrl.evaluate(0.0, q0[:2], z, th)
    with pytest.raises(ShapeError, match=r"theta_hat \(5,\)"):
        ctrl.evaluate(0.0, q0, z, th[:3])
    for q, qd, theta, name in ((q0, np.array([np.inf, 0, 0]), th, "qd[0] = inf"),
                               (q0, z, np.full(5, np.nan), "theta_hat[0] = nan"),
                               (np.array([0.0, np.nan, 0.0]), z, th, "q[1] = nan")):
        with pytest.raises(ArgumentError, match=name.replace("[", r"\[").replace("]", r"\]")) as info:
            ctrl.evaluate(0.0, q, qd, theta)
        assert _is_rac_value_error(info.value)
    with pytest.raises(ArgumentError, match="t must be a finite number"):
        ctrl.evaluate(np.nan, q0, z, th)


def test_step_rejects_bad_dt_and_keeps_theta_hat(paper):
    ctrl, _, q0 = paper
    ctrl.reset()
    before = ctrl.theta_hat.copy()
    for dt in (np.inf, np.nan, 0.0, -1e-3, "1e-3"):
        with pytest.raises(ArgumentError, match="dt must be > 0 and finite"):
            ctrl.step(0.0, q0, np.zeros(3), dt)
    np.testing.assert_array_equal(ctrl.theta_hat, before)
    assert np.isfinite(ctrl.theta_hat).all()


@pytest.mark.parametrize("kw, name", [
    (dict(duration=0.0), "duration"), (dict(duration=np.inf), "duration"), (dict(output_period=-1.0), "period"),
    (dict(output_period=1.0, duration=0.5), "period"), (dict(method="euler"), "method"),
    (dict(method="rk4", substeps=0), "substeps"), (dict(method="rk4", substeps=1.5), "substeps"),
    (dict(rtol=0.0), "rtol"), (dict(atol=np.nan), "atol"), (dict(qd_max=-1.0), "qd_max"),
    (dict(theta_max=0.0), "theta_max"), (dict(max_steps=0), "max_steps"), (dict(on_sample=3), "on_sample"),
    (dict(q0=np.zeros(2)), "q0"), (dict(q0=np.array([0.0, np.inf, 0.0])), "q0"), (dict(qd0=[0, 0, np.nan]), "qd0"),
])
def test_simulate_rejects_bad_arguments(paper, kw, name):
    ctrl, plant, q0 = paper
    kw = dict(kw)
    q = kw.pop("q0", q0)
    with pytest.raises(RacError, match=name) as info:
        simulate(ctrl, plant, q, **{"duration": 0.01, **kw})
    assert _is_rac_value_error(info.value)


def test_simulate_sampled_and_plant_mismatch(paper, panda):
    with pytest.raises(ArgumentError, match="controller must be a rac.Controller"):
        simulate("my controller", paper[1], paper[2], duration=0.01)
    with pytest.raises(ArgumentError, match="controller must be a rac.Controller"):
        simulate_sampled(None, paper[1], paper[2], duration=0.01)
    ctrl, plant, q0 = paper
    with pytest.raises(ArgumentError, match="period must be a finite number > 0"):
        simulate_sampled(ctrl, plant, q0, duration=0.1, dt=0.0)
    with pytest.raises(ArgumentError, match="plant must be a Plant with the controller's n = 3 joints"):
        simulate(ctrl, PinocchioPlant(panda), q0, duration=0.01)


@pytest.mark.parametrize("make, name", [
    (lambda: Circle((0, 0), 0.0, 1.0), "Circle radius"), (lambda: Circle((0, 0), 0.1, np.inf), "Circle period"),
    (lambda: Circle((0, np.nan), 0.1, 1.0), "Circle center"), (lambda: Circle((0, 0, 0, 0), 0.1, 1.0), "Circle center"),
    (lambda: Circle((0, 0, 0), 0.1, 1.0, plane=((1, 0, 0), (1, 0, 0))), "Circle plane"),
    (lambda: Circle("abc", 0.1, 1.0), "Circle center"),
    (lambda: MinimumJerk((0, 0), (1, 1), 0.0), "MinimumJerk duration"),
    (lambda: MinimumJerk((0, 0), (1, 1, 1), 1.0), "MinimumJerk start and goal"),
    (lambda: Fixed((0.0, np.inf)), "Fixed x"), (lambda: FromCallable(3.0), "FromCallable f"),
    (lambda: Constant(0.0), "Constant weighting c"), (lambda: Constant(np.inf), "Constant weighting c"),
    (lambda: Power(-0.1), "Power weighting alpha"), (lambda: Exponential(np.nan), "Exponential weighting b"),
    (lambda: PaperWeighting(k_pow=0.0), "PaperWeighting k_pow"), (lambda: Saturated(Constant(), 0.0), "w_max"),
    (lambda: Saturated(3.0, 1.0), "Saturated base"),
    (lambda: rac.Quadratic([0.0, np.nan], 1.0), "center"), (lambda: rac.Quadratic([0.0, 0.0], np.inf), "weights"),
    (lambda: rac.Quadratic([0.0, 0.0], -1.0), "weights"),
    (lambda: rac.make_task("pos", rac.load_robot("rpr"), "ee"), "unknown task 'pos'"),
    (lambda: rac.PlanarPosition("rpr", "ee"), "robot must be a rac.Robot"),
    (lambda: rac.load_robot(None), "source must be a robot name"),
    (lambda: rac.load_robot("rpr", locked_joints="phi1"), "locked_joints must be a list"),
])
def test_constructors_name_the_bad_argument(make, name):
    with pytest.raises(RacError, match=name) as info:
        make()
    assert isinstance(info.value, ValueError)


def test_plant_arguments(rpr):
    with pytest.raises(ArgumentError, match=r"payload_mass must be > -\d.* kg: it leaves body phi2"):
        PinocchioPlant(rpr, payload_mass=-50.0, payload_frame="ee")
    with pytest.raises(ArgumentError, match="payload_mass must be a finite number, got nan"):
        PinocchioPlant(rpr, payload_mass=np.nan)
    with pytest.raises(ArgumentError, match="friction must be finite and >= 0"):
        PinocchioPlant(rpr, friction=-1.0)
    with pytest.raises(ArgumentError, match="substeps must be an integer >= 1, got 0"):
        PinocchioPlant(rpr, substeps=0)
    with pytest.raises(ArgumentError, match="disturbance must be a callable"):
        PinocchioPlant(rpr, disturbance="wind")


@pytest.mark.parametrize("kw, cls, name", [
    (dict(gamma="fast"), ArgumentError, "gamma must be a real number"),
    (dict(min_singular_value=0.0), GainError, "min_singular_value"),
    (dict(theta_bar=np.nan), GainError, "theta_bar"),
    (dict(sigma_width=np.nan), GainError, "sigma_width"),
    (dict(K_r=np.nan), GainError, "K_r must be finite"),
    (dict(Gamma_inv="big"), ShapeError, "Gamma_inv must be an array of real numbers"),
    (dict(theta_hat0=[0, 0, np.inf, 0, 0]), ArgumentError, r"theta_hat0\[2\]"),
    (dict(weighting=2.0), ArgumentError, "weighting must be an object with value"),
    (dict(objective="H"), ArgumentError, "objective must be an object with gradient"),
])
def test_controller_constructor_names_the_argument(kw, cls, name):
    cfg = PaperConfig()
    ctrl, _, _ = build_adaptive(cfg)
    base = dict(K_r=cfg.K_r, Gamma_inv=cfg.Gamma_inv, gamma=cfg.gamma, lam=cfg.lam)
    with pytest.raises(cls, match=name) as info:
        rac.AdaptiveController(ctrl.task, ctrl.trajectory, ctrl.regressor, **{**base, **kw})
    assert _is_rac_value_error(info.value)


# -- property-based: random shapes, NaN, inf, negative and huge values ---------------------------------
SPECIAL = st.sampled_from([np.nan, np.inf, -np.inf, 0.0, -1.0, 1e308, -1e308, 1e150, 1e-300])
NUMBER = st.one_of(st.floats(allow_nan=True, allow_infinity=True), SPECIAL)


def arrays(max_len: int = 8):
    shape = st.one_of(st.just(()), st.lists(st.integers(0, max_len), min_size=1, max_size=2).map(tuple))
    return shape.flatmap(lambda s: st.lists(NUMBER, min_size=int(np.prod(s)), max_size=int(np.prod(s)))
                         .map(lambda v: np.array(v, dtype=float).reshape(s)))


VALUES = st.one_of(NUMBER, arrays(), st.sampled_from(["x", None, [1.0, "a"]]))
FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _finite_or_rac(f):
    """f() returns something finite (arrays, numbers, objects) or raises a RacError; nothing else."""
    try:
        out = f()
    except RacError:
        return None
    for v in (out if isinstance(out, tuple) else (out,)):
        if isinstance(v, (float, np.ndarray)) and np.asarray(v).dtype.kind == "f":
            assert np.isfinite(v).all(), f"non-finite result {v}"
    return out


@FAST
@given(a=VALUES, b=VALUES, c=VALUES)
def test_property_trajectories_and_weightings(a, b, c):
    _finite_or_rac(lambda: Circle(a, b, c))
    _finite_or_rac(lambda: MinimumJerk(a, b, c))
    _finite_or_rac(lambda: Fixed(a))
    for w in (lambda: Constant(a), lambda: Power(a), lambda: Exponential(a), lambda: PaperWeighting(a, b, 0.1, c),
              lambda: Saturated(Constant(), a)):
        _finite_or_rac(w)


@FAST
@given(period=VALUES, Y=VALUES, G=VALUES, D=VALUES, margin=VALUES)
def test_property_safe_w_max(period, Y, G, D, margin):
    w = _finite_or_rac(lambda: rac.safe_w_max(period, Y, G, D, margin))
    if w is not None:
        assert w > 0


@FAST
@given(center=VALUES, weights=VALUES)
def test_property_objective(center, weights):
    obj = _finite_or_rac(lambda: rac.Quadratic(center, weights))
    if obj is not None:
        assert np.isfinite(obj.M).all() and np.linalg.eigvalsh(obj.M)[0] > 0


@FAST
@given(payload=VALUES, friction=VALUES, substeps=VALUES)
def test_property_plant(rpr, payload, friction, substeps):
    _finite_or_rac(lambda: PinocchioPlant(rpr, payload_mass=payload, payload_frame="ee", friction=friction,
                                          substeps=substeps))


@FAST
@given(K_r=VALUES, Gamma_inv=VALUES, gamma=VALUES, lam=VALUES, theta_bar=VALUES, sigma0=VALUES, width=VALUES,
       theta_hat0=VALUES)
def test_property_controller_constructor(paper, K_r, Gamma_inv, gamma, lam, theta_bar, sigma0, width, theta_hat0):
    ctrl, _, _ = paper
    _finite_or_rac(lambda: rac.AdaptiveController(
        ctrl.task, ctrl.trajectory, ctrl.regressor, K_r=K_r, Gamma_inv=Gamma_inv, gamma=gamma, lam=lam,
        theta_bar=theta_bar, sigma0=sigma0, sigma_width=width, theta_hat0=theta_hat0))


VEC3 = st.lists(st.floats(-10, 10), min_size=3, max_size=3).map(np.array)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(t=st.one_of(st.floats(-1e3, 1e3), NUMBER), q=VALUES, qd=VALUES, th=VALUES, dt=VALUES, d=VEC3, v=VEC3,
       scale=st.sampled_from([1.0, 1e-3, 1e3, 1e150, 1e300]))
def test_property_evaluate_and_step_are_finite_or_rac_error(paper, t, q, qd, th, dt, d, v, scale):
    """No NaN or inf ever leaves the controller: evaluate and step on random, NaN, inf and huge inputs."""
    import warnings

    ctrl, _, q0 = paper
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # effort-limit warnings for the huge cases
        for args in ((t, q, qd, th), (t, q0 + scale * d, qd, th), (t, q0 + d, scale * v, ctrl.theta_hat0),
                     (0.1, q0 + d, v, scale * np.ones(5))):
            out = _finite_or_rac(lambda: ctrl.evaluate(*args))
            if out is not None:
                assert np.isfinite(out.tau).all() and np.isfinite(out.theta_hat_dot).all()
        for theta0 in (ctrl.theta_hat0, np.full(5, scale)):
            ctrl.reset(theta0)
            tau = _finite_or_rac(lambda: ctrl.step(t, q0 + d, scale * v, dt))
            if tau is not None:
                assert np.isfinite(tau).all()
            assert np.isfinite(ctrl.theta_hat).all()
        ctrl.reset(np.zeros(5))


def test_valueerror_compatibility():
    """Every new argument error is also the built-in a caller would catch."""
    from rac import errors

    for cls in (errors.ArgumentError, errors.ShapeError, errors.GainError, errors.ResultFileError):
        assert issubclass(cls, ValueError) and issubclass(cls, RacError)
    assert issubclass(errors.OutputPathError, OSError)
    assert issubclass(errors.ResourceError, MemoryError)
    assert issubclass(errors.NonFiniteError, ArithmeticError)
    assert issubclass(errors.IntegratorStalledError, errors.SimulationDivergedError)
    assert issubclass(RobotLoadError, ValueError)


@FAST
@given(frame=st.one_of(st.text(max_size=12), st.sampled_from(["ee", "load", "", "universe"]), st.integers(), st.none()),
       kind=st.one_of(st.text(max_size=8), st.sampled_from(["planar", "position", "pose"]), st.none()))
def test_property_tasks(rpr, frame, kind):
    """make_task with any kind and frame: a task, or a RacError (unknown task/frame, not redundant)."""
    task = _finite_or_rac(lambda: rac.make_task(kind, rpr, frame))
    if task is not None:
        assert task.dim < rpr.nq and np.isfinite(task.value(np.array([0.1, 0.5, 0.2]))).all()


@FAST
@given(a=VALUES, b=VALUES, c=VALUES, d=VALUES)
def test_property_newer_paths_objectives_gains(rpr, a, b, c, d):
    """Line, PosePath, JointLimits, Manipulability, FromFunctions, Damping, the gain rules: finite or RacError."""
    from rac.controllers import gains
    from rac.task import objectives, redundancy, trajectories

    _finite_or_rac(lambda: trajectories.Line(a, b, c))
    _finite_or_rac(lambda: trajectories.PosePath(Line3, a, b, c))
    _finite_or_rac(lambda: objectives.JointLimits(a, b, c))
    _finite_or_rac(lambda: objectives.Manipulability(rac.PlanarPosition(rpr, "ee"), a))
    _finite_or_rac(lambda: redundancy.Damping(a, b))
    _finite_or_rac(lambda: gains.velocity_gain(a, b, c))
    _finite_or_rac(lambda: gains.max_dt(a, b, c))
    _finite_or_rac(lambda: gains.adaptation_gain(a, b, c, d))
    _finite_or_rac(lambda: gains.shaped_gains(rpr, a, b))


Line3 = Circle((0.0, 0.0, 0.5), 0.1, 2.0)
