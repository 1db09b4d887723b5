import json
from types import SimpleNamespace

import numpy as np
import pytest
from pages import si_value, table

import rac
from rac.controllers.saturation import Limited
from rac.errors import LimitError
from rac.robot.limits import TorqueLimiter
from rac.sim import PinocchioPlant, SimulationResult, simulate, simulate_sampled
from rac.sim.limits import limit_report

Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


def test_limiter_effort_then_rate():
    lim = TorqueLimiter(2, effort=[10.0, 5.0], rate=1000.0)
    np.testing.assert_array_equal(lim.apply(np.array([20.0, -1.0]), 1e-3), [10.0, -1.0])  # first call: no rate
    np.testing.assert_array_equal(lim.last_clipped, [True, False])
    # from (10, -1), 1 N m per 1 ms at most
    np.testing.assert_allclose(lim.apply(np.array([0.0, 3.0]), 1e-3), [9.0, 0.0])
    np.testing.assert_array_equal(lim.last_rate_limited, [True, True])
    lim.reset()
    np.testing.assert_array_equal(lim.apply(np.array([0.0, 3.0]), 1e-3), [0.0, 3.0])
    ramp = TorqueLimiter(2, rate=1000.0, initial=[0.0, 0.0])  # from a known torque
    np.testing.assert_allclose(ramp.apply(np.array([20.0, -0.5]), 1e-3), [1.0, -0.5])
    ramp.reset()
    np.testing.assert_allclose(ramp.apply(np.array([20.0, -0.5]), 1e-3), [1.0, -0.5])
    with pytest.raises(LimitError, match="effort limit"):
        TorqueLimiter(2, effort=[1.0, -1.0])
    with pytest.raises(LimitError, match="shape"):
        TorqueLimiter(2, rate=[1.0, 2.0, 3.0])


def test_report_figures_per_joint():
    """Fractions, first times, excesses and entries of a hand-made record."""
    plant = SimpleNamespace(lower_limits=np.array([-1.0, -np.inf]), upper_limits=np.array([1.0, np.inf]),
                            velocity_limits=np.array([2.0, 2.0]), effort_limits=np.array([10.0, np.inf]))
    t = np.arange(10) * 0.1
    q = np.zeros((10, 2))
    q[2:4, 0] = 1.5  # joint 0 above its range for 2 samples, then back, then below once
    q[7, 0] = -1.2
    q[:, 1] = 100.0  # unbounded joint: never outside
    qd = np.zeros((10, 2))
    qd[9, 1] = -3.0
    tau = np.zeros((10, 2))
    tau[5:, 0] = 12.0
    r = limit_report(t, q, qd, tau, plant)
    pos = r["position"]
    assert pos["fraction"] == [0.3, 0.0] and pos["entries"] == [2, 0]
    assert pos["first_t"][0] == pytest.approx(0.2) and pos["first_t"][1] is None
    assert pos["max_excess"][0] == pytest.approx(0.5)
    assert pos["upper"] == [1.0, None]  # JSON-ready: no infinities
    assert r["velocity"]["fraction"] == [0.0, 0.1] and r["velocity"]["first_t"][1] == pytest.approx(0.9)
    assert r["effort"]["fraction"] == [0.5, 0.0] and r["effort"]["max_excess"][0] == pytest.approx(2.0)
    assert r["effort"]["enforced"] is False
    assert r["position"]["fraction_any"] == pytest.approx(0.3)
    json.dumps(r, allow_nan=False)


def _hold(robot, duration=1.0):
    """The adaptive law on Panda with a circle at the hand, nominal θ̂(0)."""
    task = rac.Position(robot, "panda_hand_tcp")
    traj = rac.Circle(center=tuple(task.value(Q0) - [0.1, 0.0, 0.0]), radius=0.1, period=4.0)
    reg = rac.PinocchioRegressor(robot)
    return rac.AdaptiveController(task, traj, reg, K_r=100 * robot.mass_matrix(Q0), Gamma_inv=0.02, gamma=10.0,
                                  lam=-1.0, objective=rac.Quadratic(Q0, 1.0), theta_hat0=reg.parameters_of(robot),
                                  weighting=rac.Saturated(rac.PaperWeighting(), 7.0),
                                  backend="python")  # the published figures are the Python path's (chaotic run)


@pytest.mark.parametrize("kind", ["pinocchio", "mujoco"])
def test_heavy_payload_saturation_is_recorded(panda, kind, tmp_path):
    """15 kg at Panda's hand needs more than the wrist's 12 N m: the plant clips, the result says
    where, how often and from when."""
    kw = dict(payload_mass=15.0, payload_frame="panda_hand_tcp", torque_limits=True)
    if kind == "mujoco":
        pytest.importorskip("mujoco")
        plant = rac.sim.MuJoCoPlant(panda, **kw)
    else:
        plant = PinocchioPlant(panda, **kw)
    res = simulate_sampled(_hold(panda), plant, Q0, duration=0.5)
    eff = res.limits["effort"]
    limit = np.array(panda.model.effortLimit[:7])
    assert eff["enforced"] is True
    assert max(eff["fraction"]) > 0.5 and eff["first_t"][int(np.argmax(eff["fraction"]))] < 0.1
    applied = res.signal("tau_applied")[:-1]
    assert (np.abs(applied) <= limit + 1e-12).all()
    np.testing.assert_allclose(res.limits["applied"]["fraction"], (applied != res.tau[:-1]).mean(axis=0))
    # joints the plant clipped are the joints whose command exceeded the limit
    over = (np.abs(res.tau[:-1]) > limit).any(axis=0)
    np.testing.assert_array_equal(np.array(res.limits["applied"]["fraction"]) > 0, over)
    # the old summary fields are still there, and the per-joint entries add up to them
    assert res.joint_limit_violations == sum(res.limits["position"]["entries"])
    loaded = SimulationResult.load(res.save(tmp_path / "run.npz"))
    assert loaded.limits == json.loads(json.dumps(res.limits))


def test_no_windup_while_saturated(panda):
    """Under a long saturation (15 kg at the hand) the plain law winds θ̂ up without bound, while
    Limited's freeze rule keeps θ̂ constant once every sample is clipped."""
    kw = dict(payload_mass=15.0, payload_frame="panda_hand_tcp", torque_limits=True)
    plain = simulate_sampled(_hold(panda), PinocchioPlant(panda, **kw), Q0, duration=2.0)
    ctrl = Limited(_hold(panda), effort="urdf")
    frozen = simulate_sampled(ctrl, PinocchioPlant(panda, **kw), Q0, duration=2.0)
    th0 = frozen.theta_hat[0]
    d_plain = np.linalg.norm(plain.theta_hat - th0, axis=1)
    d_frozen = np.linalg.norm(frozen.theta_hat - th0, axis=1)
    assert d_plain[-1] > 1e3 and d_plain[-1] > 2 * d_plain[1000]  # still growing
    assert d_frozen.max() < 1.0
    # docs/real-arms.md's figures, read from its table (the plain run's exact value is round-off
    # sensitive: only its order, "above 1e4")
    published = table("real-arms", "after 2 s", "‖θ̂ − θ̂(0)‖")
    assert d_plain[-1] > si_value(published.cell("the plain law", "‖θ̂ − θ̂(0)‖"))
    assert d_frozen[-1] == pytest.approx(si_value(published.cell("`Limited`, Python", "‖θ̂ − θ̂(0)‖")), abs=0.006)
    assert np.linalg.norm(th0) == pytest.approx(si_value(published.cell("for scale", "‖θ̂ − θ̂(0)‖")), abs=0.05)
    limited = frozen.signal("limited")[:-1]
    assert limited[1000:].min() == 1.0  # saturated throughout the second half...
    assert d_frozen[-1] == d_frozen[1000]  # ...and θ̂ did not move there
    assert ctrl.frozen_samples == int(limited.sum())
    # the controller kept its command within the limits, and the record shows what it wanted
    assert max(frozen.limits["effort"]["fraction"]) == 0.0
    assert max(frozen.limits["effort"]["requested"]["fraction"]) > 0.5


def test_limited_evaluate_freezes_the_rate(panda):
    ctrl = Limited(_hold(panda), effort=1.0)
    out = ctrl.evaluate(0.0, Q0, np.zeros(7), ctrl.theta_hat)
    assert np.abs(out.tau).max() == 1.0 and not out.theta_hat_dot.any()
    free = Limited(_hold(panda), effort=1.0, freeze_adaptation=False).evaluate(0.0, Q0, np.full(7, 0.1),
                                                                              ctrl.theta_hat)
    assert free.theta_hat_dot.any()


def test_torque_rate_limit(panda):
    """A 1000 N m/s limit (libfranka's): no applied step exceeds 1 N m per 1 ms sample."""
    plant = PinocchioPlant(panda, torque_rate_limit=1000.0)
    ctrl = _hold(panda)
    res = simulate_sampled(ctrl, plant, Q0, duration=0.3)
    applied = res.signal("tau_applied")[:-1]
    assert np.abs(np.diff(applied, axis=0)).max() <= 1.0 + 1e-9
    assert max(res.limits["applied"]["fraction"]) > 0  # the first samples (gravity from zero) are limited
    with pytest.raises(LimitError, match="sampled loop"):
        simulate(ctrl, plant, Q0, duration=0.1)


def test_continuous_simulate_saturates_too(panda):
    plant = PinocchioPlant(panda, torque_limits=True)
    tau = np.full(7, 200.0)
    clipped = np.minimum(tau, panda.model.effortLimit[:7])
    np.testing.assert_allclose(plant.acceleration(0.0, Q0, np.zeros(7), tau),
                               PinocchioPlant(panda).acceleration(0.0, Q0, np.zeros(7), clipped))


def test_bad_limit_arguments_name_themselves(panda):
    with pytest.raises(LimitError, match="'urdf'"):
        Limited(_hold(panda), effort="max")
    from rac.errors import PlantOptionError

    with pytest.raises(PlantOptionError, match="armature"):
        PinocchioPlant(panda, armature=-1.0)


def test_controller_side_rate_limit_freezes_while_ramping(panda):
    """Limited(rate=1000): the sent torque ramps at most 1 N m per 1 ms sample from the first
    command, and θ̂ is held exactly in the samples where the ramp acted."""
    g0 = panda.gravity(Q0)
    ctrl = Limited(_hold(panda), rate=1000.0, initial_torque=g0)
    res = simulate_sampled(ctrl, PinocchioPlant(panda), Q0, duration=0.2)
    sent = res.tau[:-1]
    assert np.abs(np.diff(sent, axis=0)).max() <= 1.0 + 1e-9
    assert np.abs(sent[0] - g0).max() <= 1.0 + 1e-9
    limited = res.signal("limited")[:-1].astype(bool)
    assert limited.any() and not limited.all()
    moved = np.any(res.theta_hat[1:] != res.theta_hat[:-1], axis=1)
    np.testing.assert_array_equal(moved[limited], False)
    assert moved[~limited].all()


def test_limited_step_does_not_warn_about_a_torque_it_clamps(panda):
    import warnings

    from rac.errors import EffortLimitWarning

    qd = np.full(7, 20.0)  # K_r (q̇ - v) far beyond the URDF's effort limits
    with pytest.warns(EffortLimitWarning):  # the bare law warns: it does not clamp
        _hold(panda).step(0.0, Q0, qd, 1e-3)
    ctrl = Limited(_hold(panda), effort="urdf")
    with warnings.catch_warnings():
        warnings.simplefilter("error", EffortLimitWarning)
        tau = ctrl.step(0.0, Q0, qd, 1e-3)
    assert (np.abs(tau) <= panda.model.effortLimit[:7]).all() and ctrl.last_output.signals["limited"] == 1.0
