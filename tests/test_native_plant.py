"""The native plant sub-steps, the fused sampled-loop step and the native step on any number of joints.

* PinocchioPlant's native RK4 sub-steps (rac.sim.native_plant) against its Python path
  (rac.sim.integrate.rk4_steps on pin.aba): the same numbers, per advance and over a 10 s run;
* the fused sample (AdaptiveController.closed_loop_step: native step + native sub-steps in one
  call) against the two calls: the same records;
* the native step's dynamic-size path (generated serial chains of 20 and 30 joints, and the
  Panda forced onto it) against the Python step and the fixed-size path.

Skipped when the extension is not built, unless RAC_REQUIRE_NATIVE=1.
"""

import os
import warnings

import numpy as np
import pytest

from rac import _native
from rac.controllers import AdaptiveController
from rac.controllers.adaptive import native as backend
from rac.errors import NativeFallbackWarning, ShapeError
from rac.robot.chains import chain_configuration, serial_chain
from rac.robot.regressor import PinocchioRegressor
from rac.sim import PinocchioPlant, simulate_sampled
from rac.sim.disturbances import ConstantTorque, SinusoidalTorque, TorqueSeries, TorqueSum
from rac.task.objectives import Quadratic
from rac.task.tasks import Pose, Position
from rac.task.trajectories import Circle

if not _native.available() and os.environ.get("RAC_REQUIRE_NATIVE") == "1":
    raise RuntimeError(f"RAC_REQUIRE_NATIVE=1 but {_native.IMPORT_ERROR}")
needs_native = pytest.mark.skipif(not _native.available(), reason=_native.IMPORT_ERROR or "native step not built")
pytestmark = pytest.mark.filterwarnings("ignore::rac.errors.EffortLimitWarning")

Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


def _disturbance(n=7):
    """A sum of the three kinds, each non-trivial over a 10 s run."""
    t = np.array([0.0, 0.7, 2.5, 6.0])
    return (ConstantTorque(np.linspace(-0.3, 0.3, n)) + SinusoidalTorque(np.linspace(0.2, 0.8, n), 1.3, 0.4, 0.05)
            + TorqueSeries(t, np.outer([0.0, 0.5, -0.4, 0.2], np.linspace(1.0, 0.3, n))))


def _plants(panda, **kw):
    """The same plant on the Python and the native path."""
    opts = dict(payload_mass=0.5, payload_frame="panda_hand_tcp", friction=np.linspace(0.1, 0.7, 7),
                armature=0.05, disturbance=_disturbance())
    opts.update(kw)
    py, nat = PinocchioPlant(panda, backend="python", **opts), PinocchioPlant(panda, backend="native", **opts)
    assert py.backend == "python" and nat.backend == "native", nat.backend_reason
    return py, nat


def _controller(robot, q0, frame, kind="position", backend="native", update="explicit", base=True, **options):
    task = (Pose if kind == "pose" else Position)(robot, frame)
    if kind == "pose":
        import pinocchio as pin

        from rac.task.trajectories import Fixed

        M0 = task.value(q0)
        path = Fixed(pin.SE3(pin.exp3(np.array([0.05, -0.02, 0.03])) @ M0.rotation, M0.translation + 0.02))
    else:
        x0 = task.value(q0)
        path = Circle(center=tuple(x0 - [0.05, 0, 0]), radius=0.05, period=3.0)
    reg = PinocchioRegressor(robot, base=base)
    return AdaptiveController(task, path, reg, K_r=20.0, Gamma_inv=0.5, gamma=5.0, lam=-0.8,
                              objective=Quadratic(q0, 1.0), theta_hat0=0.9 * reg.parameters_of(robot),
                              backend=backend, update=update, **options)


# -- disturbances as data ------------------------------------------------------------------------------
def test_disturbances_are_what_they_say():
    """Each kind's value from its definition, the sum term by term, and bad input refused."""
    c = ConstantTorque([1.0, -2.0])
    np.testing.assert_array_equal(c(3.0, None, None), [1.0, -2.0])
    s = SinusoidalTorque([2.0, 1.0], [0.5, 0.25], phase=[0.0, np.pi / 2], offset=0.1)
    # t = 0.5 s: 2 sin(π/2) + 0.1 and 1 sin(π/4 + π/2) + 0.1
    np.testing.assert_allclose(s(0.5), [2.1, np.cos(np.pi / 4) + 0.1], rtol=0, atol=1e-15)
    ts = TorqueSeries([0.0, 1.0, 3.0], [[0.0, 1.0], [2.0, 1.0], [0.0, -1.0]])
    np.testing.assert_allclose(ts(0.5), [1.0, 1.0])   # halfway along the first segment
    np.testing.assert_allclose(ts(2.0), [1.0, 0.0])   # halfway along the second
    np.testing.assert_array_equal(ts(-1.0), [0.0, 1.0])  # held before the first knot
    np.testing.assert_array_equal(ts(9.0), [0.0, -1.0])  # and after the last
    np.testing.assert_allclose((c + s + ts)(0.5), c(0.5) + s(0.5) + ts(0.5), rtol=0, atol=1e-15)
    assert isinstance(c + s + ts, TorqueSum) and len((c + s + ts).terms) == 3
    assert c.native_spec()["kind"] == "constant" and (c + s).native_spec()["kind"] == "sum"
    with pytest.raises(ShapeError):
        SinusoidalTorque([1.0, 2.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="increasing"):
        TorqueSeries([0.0, 0.0], [[1.0], [2.0]])
    with pytest.raises(ValueError, match="finite"):
        ConstantTorque([np.nan])
    with pytest.raises(ShapeError, match="joints"):
        ConstantTorque([1.0]) + ConstantTorque([1.0, 2.0])
    with pytest.raises(ValueError):
        c.torque[0] = 5.0  # immutable: the native sub-steps read it once


def test_a_disturbance_of_another_size_is_refused(panda):
    with pytest.raises(ShapeError, match="7 joints"):
        PinocchioPlant(panda, disturbance=ConstantTorque([1.0, 2.0]))


# -- the native sub-steps ------------------------------------------------------------------------------
@needs_native
@pytest.mark.parametrize("opts", [{}, {"disturbance": None, "friction": 0.0, "armature": 0.0, "payload_mass": 0.0},
                                  {"substeps": 1}, {"substeps": 3, "disturbance": SinusoidalTorque(np.ones(7), 5.0)}],
                         ids=["all", "plain", "one-substep", "sinusoid"])
def test_native_substeps_are_the_python_ones(panda, rng, opts):
    """One advance from random states: the native RK4 sub-steps give the Python path's (q, q̇)."""
    py, nat = _plants(panda, **opts)
    for _ in range(5):
        t = float(rng.uniform(0, 8))
        q, qd, tau = Q0 + 0.3 * rng.standard_normal(7), rng.standard_normal(7), 10 * rng.standard_normal(7)
        (qa, qda), (qb, qdb) = py.advance(t, q, qd, tau, 1e-3), nat.advance(t, q, qd, tau, 1e-3)
        np.testing.assert_allclose(qb, qa, rtol=0, atol=1e-14)
        np.testing.assert_allclose(qdb, qda, rtol=0, atol=1e-11)
        np.testing.assert_array_equal(nat.last_applied_torque, py.last_applied_torque)
        assert not np.shares_memory(nat.last_applied_torque, tau)


@needs_native
def test_native_plant_reads_friction_substeps_and_a_new_disturbance(panda, rng):
    """friction and substeps are read at each advance, a new disturbance is described again (or run in
    Python), and reset() re-reads the model's inertias."""
    py, nat = _plants(panda)
    q, qd, tau = Q0.copy(), rng.standard_normal(7), rng.standard_normal(7)

    def same():
        (qa, qda), (qb, qdb) = py.advance(0.2, q, qd, tau, 1e-3), nat.advance(0.2, q, qd, tau, 1e-3)
        np.testing.assert_allclose(np.r_[qb, qdb], np.r_[qa, qda], rtol=0, atol=1e-11)
        return qdb

    before = same()
    for p in (py, nat):
        p.friction[:] = 3.0
        p.substeps = 4
    assert np.abs(same() - before).max() > 1e-4  # the change was applied, on both
    for p in (py, nat):
        p.disturbance = ConstantTorque(np.full(7, 2.0))
    same()
    assert nat.backend == "native"
    for p in (py, nat):
        p.disturbance = lambda t, q, qd: np.full(7, 0.5)  # a user's callable: the Python path
    with pytest.warns(NativeFallbackWarning, match="rac.sim.disturbances"):  # backend="native" asked: said once
        same()
    same()
    assert nat.backend == "python" and "rac.sim.disturbances" in nat.backend_reason
    for p in (py, nat):
        p.disturbance = None
        m = p.model
        m.inertias[4] = type(m.inertias[4])(m.inertias[4].mass * 1.5, m.inertias[4].lever, m.inertias[4].inertia)
        p.reset()
    assert nat.backend == "native"
    same()


@needs_native
def test_native_plant_falls_back_and_says_why(panda):
    class Stiff(PinocchioPlant):
        def _acceleration(self, t, q, qd, tau):
            return super()._acceleration(t, q, qd, tau - 5.0 * (q - Q0))

    assert Stiff(panda).backend == "python" and "overrides" in Stiff(panda).backend_reason
    with pytest.warns(NativeFallbackWarning, match="rac.sim.disturbances"):
        p = PinocchioPlant(panda, disturbance=lambda t, q, qd: np.zeros(7), backend="native")
    assert p.backend == "python"
    assert PinocchioPlant(panda, backend="python").native_spec()["kind"] == "pinocchio_rk4"
    with pytest.raises(ValueError, match="backend"):
        PinocchioPlant(panda, backend="fast")


@needs_native
def test_mass_matrices_at_once_are_mass_matrix_row_by_row(panda, rng):
    """PinocchioPlant.mass_matrices (one native CRBA call for N states, the V after a run) is its
    mass_matrix at each state, payload (off the frame's origin) and armature included; the Python plant
    (Plant.mass_matrices: row by row) too."""
    py, nat = _plants(panda, payload_com=[0.01, -0.02, 0.03])
    Q = Q0 + 0.3 * rng.standard_normal((50, 7))
    for plant in (nat, py):
        M = plant.mass_matrices(Q)
        assert M.shape == (50, 7, 7)
        for k in (0, 17, 49):
            ref = plant.mass_matrix(Q[k])
            np.testing.assert_allclose(M[k], ref, rtol=0, atol=1e-12 * np.abs(ref).max())
        np.testing.assert_array_equal(M, np.swapaxes(M, 1, 2))


# -- the fused sample of the sampled loop ---------------------------------------------------------------
def _records(res):
    out = {"q": res.q, "qd": res.qd, "tau": res.tau, "theta_hat": res.theta_hat, "x": res.x, "x_d": res.x_d,
           "e": res.e}
    out.update({f"signal {k}": v for k, v in res.signals.items()})
    return out


def _same_records(a, b, atol=0.0):
    ra, rb = _records(a), _records(b)
    assert ra.keys() == rb.keys()
    for k in ra:
        np.testing.assert_allclose(ra[k], rb[k], rtol=0, atol=atol, err_msg=k)
    assert a.info["limits"] == b.info["limits"]


@needs_native
@pytest.mark.parametrize("kind", ["position", "pose"])
def test_fused_step_records_what_the_two_calls_record(panda, kind, monkeypatch):
    """simulate_sampled with the fused sample gives, sample for sample, the records of step + advance."""
    _, plant = _plants(panda)
    ctrl = _controller(panda, Q0, "panda_hand_tcp", kind)
    fused = simulate_sampled(ctrl, plant, Q0, duration=0.4, dt=1e-3)
    assert fused.info["fused_step"] is True
    monkeypatch.setattr(AdaptiveController, "closed_loop_step", lambda self, plant: None)
    two = simulate_sampled(ctrl, plant, Q0, duration=0.4, dt=1e-3)
    assert two.info["fused_step"] is False
    _same_records(fused, two, atol=1e-12)
    np.testing.assert_allclose(fused.signals["tau_applied"][:-1], fused.tau[:-1], rtol=0, atol=0)


def _without_blocks(monkeypatch):
    """The sampled driver without the fused block: every sample by the fused sample, one call each."""
    from rac.sim import drivers

    monkeypatch.setattr(drivers, "_block_records", lambda rec, run_block: None)


@needs_native
@pytest.mark.parametrize("output_period", [None, 5e-3])
def test_fused_blocks_record_what_the_fused_sample_records(panda, output_period, monkeypatch):
    """The fused block (Core.run_sampled: many samples per call, written into the record's rows) gives bit
    for bit the records of the fused sample called once per sample, full and decimated."""
    _, plant = _plants(panda)
    ctrl = _controller(panda, Q0, "panda_hand_tcp")
    blocks = simulate_sampled(ctrl, plant, Q0, duration=0.5, dt=1e-3, output_period=output_period)
    assert blocks.info["fused_block_samples"] == 499  # all but sample 0 and the last (a pure evaluation)
    _without_blocks(monkeypatch)
    one = simulate_sampled(ctrl, plant, Q0, duration=0.5, dt=1e-3, output_period=output_period)
    assert one.info["fused_step"] is True and one.info["fused_block_samples"] == 0
    _same_records(blocks, one, atol=0.0)
    np.testing.assert_array_equal(blocks.signals["tau_applied"], one.signals["tau_applied"])
    np.testing.assert_array_equal(ctrl.theta_hat, simulate_sampled(ctrl, plant, Q0, duration=0.5, dt=1e-3,
                                                                   output_period=output_period).theta_hat[-1])


def _diverged_with_and_without_blocks(monkeypatch, make_controller, plant, **run):
    """A sampled run from Q0 that stops, with the fused blocks and then one fused sample at a time (a fresh
    controller each): the same error (time, reason) and partial records both ways; the first error."""
    from rac.errors import SimulationDivergedError

    errs = []
    for blocks in (True, False):
        if not blocks:
            _without_blocks(monkeypatch)
        with pytest.raises(SimulationDivergedError) as info:
            simulate_sampled(make_controller(), plant, Q0, dt=1e-3, **run)
        errs.append(info.value)
    a, b = errs
    assert (a.t, a.reason) == (b.t, b.reason)
    assert a.partial.info["fused_block_samples"] > 0
    _same_records(a.partial, b.partial, atol=0.0)
    return a


@needs_native
def test_a_run_that_diverges_inside_a_fused_block_stops_as_one_sample_at_a_time(panda, monkeypatch):
    """|q̇| leaves qd_max inside a block: the same error (time, reason) and partial result as the fused
    sample one call at a time."""
    _, plant = _plants(panda)
    a = _diverged_with_and_without_blocks(monkeypatch, lambda: _controller(panda, Q0, "panda_hand_tcp"), plant,
                                          duration=1.0, qd_max=0.05)
    assert 0 < a.t < 1.0 and "qd_max" in a.reason


@needs_native
def test_a_step_that_fails_inside_a_fused_block_raises_as_one_sample_at_a_time(panda, monkeypatch):
    """The step refuses a sample inside a block (here the Jacobian's test, trace((J Jᵀ)⁻¹) σ_min² > 1, with a
    min_singular_value the run crosses at t ≈ 0.15 s): that sample runs by the fused sample, which raises step's
    error; the same error and partial result as one call per sample."""
    _, plant = _plants(panda)
    a = _diverged_with_and_without_blocks(
        monkeypatch, lambda: _controller(panda, Q0, "panda_hand_tcp", min_singular_value=0.2458), plant,
        duration=0.5)
    assert 0.01 < a.t < 0.5 and "singular" in a.reason


@needs_native
def test_fused_blocks_stop_for_the_effort_warning_and_go_on(monkeypatch):
    """A τ beyond an effort limit inside a block: the sample runs by the fused sample, which warns once
    (EffortLimitWarning, as step does); the blocks then go on, and record what one call per sample does."""
    from rac.robot import load_robot

    robot = load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    robot.model.effortLimit[:] = 23.0  # |τ| grows from 20.6 N m (sample 0) to 26 N m (0.18 s) on this run
    _, plant = _plants(robot)
    ctrl = _controller(robot, Q0, "panda_hand_tcp")
    calls, check = [], AdaptiveController._check_effort

    def counted(self, t, tau, stacklevel=3):
        calls.append((t, self._effort_warned))
        return check(self, t, tau, stacklevel=stacklevel)

    monkeypatch.setattr(AdaptiveController, "_check_effort", counted)
    blocks = simulate_sampled(ctrl, plant, Q0, duration=0.3, dt=1e-3)
    assert ctrl._effort_warned and [w for _, w in calls].count(False) == 1  # warned once (then ignored)
    assert len(calls) == 1 and 0.01 < calls[0][0] < 0.2  # inside a block, by the fused sample
    assert blocks.info["fused_block_samples"] == 298  # the blocks went on (all but samples 0, it and the last)
    assert np.abs(blocks.tau[0]).max() < 23.0 < np.abs(blocks.tau).max()
    _without_blocks(monkeypatch)
    one = simulate_sampled(ctrl, plant, Q0, duration=0.3, dt=1e-3)
    _same_records(blocks, one, atol=0.0)


@needs_native
def test_fused_step_is_refused_where_it_does_not_apply(panda):
    _, plant = _plants(panda)
    ctrl = _controller(panda, Q0, "panda_hand_tcp")
    assert ctrl.closed_loop_step(plant) is not None
    assert _controller(panda, Q0, "panda_hand_tcp", backend="python").closed_loop_step(plant) is None
    assert _controller(panda, Q0, "panda_hand_tcp", update="implicit").closed_loop_step(plant) is None
    assert ctrl.closed_loop_step(PinocchioPlant(panda, torque_limits=True)) is None  # its limiter runs in Python
    assert ctrl.closed_loop_step(PinocchioPlant(panda, disturbance=lambda t, q, qd: np.zeros(7))) is None
    assert ctrl.closed_loop_step(PinocchioPlant(panda, backend="python")) is None  # asked in Python: kept so


@needs_native
def test_fused_step_raises_what_step_raises(panda):
    """A failure inside the fused call is step's error (here θ̂ driven non-finite), θ̂ left unchanged."""
    from rac.errors import NonFiniteError

    _, plant = _plants(panda)
    ctrl = _controller(panda, Q0, "panda_hand_tcp")
    f = ctrl.closed_loop_step(plant)
    th = ctrl.theta_hat.copy()
    with pytest.raises(NonFiniteError, match="theta_hat"):
        f(0.1, Q0, np.full(7, 1e200), 1e-3)
    np.testing.assert_array_equal(ctrl.theta_hat, th)
    tau, q1, qd1 = f(0.1, Q0, np.zeros(7), 1e-3)  # and then works
    assert np.isfinite(q1).all() and ctrl.last_output.tau is not None


@needs_native
@pytest.mark.slow
def test_native_plant_and_fused_loop_over_a_10_s_run(panda):
    """The 10 s Panda run at 1 kHz with payload, armature, friction and all three disturbance kinds: the
    native sub-steps (fused with the native step) follow the Python plant to 1e-12 rad; V, e agree."""
    py, nat = _plants(panda)
    ctrl = _controller(panda, Q0, "panda_hand_tcp")
    ref = simulate_sampled(ctrl, py, Q0, duration=10.0, dt=1e-3)  # the native step, the Python advance
    assert ref.info["fused_step"] is False
    run = simulate_sampled(ctrl, nat, Q0, duration=10.0, dt=1e-3)
    assert run.info["fused_step"] is True and run.info["complete"]
    assert np.abs(run.q - ref.q).max() <= 1e-12
    assert np.abs(ref.q[-1] - Q0).max() > 0.05  # it moved
    _same_records(run, ref, atol=1e-9)


# -- the native step on any number of joints ----------------------------------------------------------------
@needs_native
@pytest.mark.parametrize("n", [20, 30])
def test_native_step_on_long_chains_is_the_python_step(n, rng):
    """A 20- and a 30-joint chain keep the native step (the dynamic-size path): τ, θ̂ and the output
    agree with the Python step to 1e-12 (relative to their size)."""
    robot, q0 = serial_chain(n), chain_configuration(n)
    with warnings.catch_warnings():
        warnings.simplefilter("error", NativeFallbackWarning)
        nat = _controller(robot, q0, "ee", base=False)
    py = _controller(robot, q0, "ee", backend="python", base=False)
    assert nat.backend == "native" and nat._native.core.dynamic_size
    for _ in range(3):
        t, q, qd = float(rng.uniform(0, 3)), q0 + 0.1 * rng.standard_normal(n), 0.5 * rng.standard_normal(n)
        th = py.theta_hat0 * (1 + 0.1 * rng.standard_normal(py.p))
        nat.reset(th)
        py.reset(th)
        a, b = nat.step(t, q, qd, 1e-3), py.step(t, q, qd, 1e-3)
        assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(b).max())
        assert np.abs(nat.theta_hat - py.theta_hat).max() <= 1e-12 * max(1.0, np.abs(py.theta_hat).max())
        for f in ("x", "x_d", "e", "rho", "theta_hat_dot"):
            ref = getattr(py.last_output, f)
            assert np.abs(getattr(nat.last_output, f) - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max()), f


@needs_native
@pytest.mark.parametrize("kind", ["position", "pose"])
def test_fixed_and_dynamic_size_paths_agree(panda, kind, rng):
    """The Panda forced onto the dynamic-size path gives the fixed-size path's τ, θ̂̇ and implicit update."""
    ctrl = _controller(panda, Q0, "panda_hand_tcp", kind)
    params = backend.core_params(ctrl)
    fixed, dyn = _native.make_core(params), _native.make_core({**params, "dynamic_size": True})
    assert dyn.dynamic_size and not fixed.dynamic_size
    n, p = 7, ctrl.p
    for _ in range(4):
        t, q, qd = float(rng.uniform(0, 3)), Q0 + 0.2 * rng.standard_normal(n), rng.standard_normal(n)
        th = ctrl.theta_hat0 + 0.1 * rng.standard_normal(p)
        outs = []
        for core in (fixed, dyn):
            tau, thd, tau_i, th_i = np.empty(n), np.empty(p), np.empty(n), np.empty(p)
            assert core.rates(t, q, qd, th, tau, thd) == 0
            code = core.step_implicit(t, q, qd, 1e-3, th, np.zeros((0, 0)), 1.0, tau_i, th_i)
            assert code in (0, int(_native.Code.EFFORT))  # EFFORT: computed, beyond an effort limit
            outs.append(np.concatenate([tau, thd, tau_i, th_i]))
        assert np.abs(outs[0] - outs[1]).max() <= 1e-12 * max(1.0, np.abs(outs[0]).max())
