"""Measurement faults of the sampled loop (rac.sim.faults): NaN, jump, stale and late samples each get the
policy's reaction (raise a named error, or hold / use and count), recorded in the result."""

import numpy as np
import pytest

import rac
from rac.errors import (
    ArgumentError,
    LateMeasurementError,
    MeasurementFaultError,
    MeasurementJumpError,
    NonFiniteMeasurementError,
    StaleMeasurementError,
)
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.sim import FaultPolicy, MeasurementGuard, simulate_sampled

DT = 1e-3
DURATION = 0.05  # 50 samples
K_FAULT = 20  # the faulty sample


@pytest.fixture(scope="module")
def paper():
    return build_adaptive(PaperConfig())


def _sensor(kind):
    """A sensor that is exact except at sample K_FAULT, where it has the fault ``kind`` (for "late": from
    K_FAULT on, the time stamps are 3 periods later, one missed deadline)."""
    state = {"k": 0, "prev": None}

    def sensor(t, q, qd):
        k = state["k"]
        state["k"] += 1
        tm = t + 3 * DT if (kind == "late" and k >= K_FAULT) else t
        if k == K_FAULT:
            if kind == "nonfinite":
                q = q.copy()
                q[1] = np.nan
            elif kind == "jump":
                q = q.copy()
                q[0] += 0.2
            elif kind == "stale":
                tm, q, qd = state["prev"]
        state["prev"] = (tm, q, qd)
        return tm, q, qd

    return sensor


ERRORS = {"nonfinite": NonFiniteMeasurementError, "jump": MeasurementJumpError, "stale": StaleMeasurementError,
          "late": LateMeasurementError}


@pytest.mark.parametrize("kind", list(ERRORS))
def test_each_fault_raises_its_named_error_with_the_partial_result(paper, kind):
    ctrl, plant, q0 = paper
    policy = FaultPolicy(max_jump=0.05)
    with pytest.raises(ERRORS[kind]) as err:
        simulate_sampled(ctrl, plant, q0, duration=DURATION, dt=DT, sensor=_sensor(kind), faults=policy)
    assert isinstance(err.value, MeasurementFaultError) and isinstance(err.value, rac.RacError)
    assert f"{kind}='raise'" in str(err.value)
    t_fault = K_FAULT * DT
    t_stamp = t_fault + {"late": 3 * DT, "stale": -DT}.get(kind, 0.0)  # the faulty sample's own time stamp
    assert f"t = {t_stamp:g}" in str(err.value)
    partial = err.value.partial
    assert partial is not None and not partial.info["complete"]
    assert partial.t[-1] == pytest.approx(t_fault - DT)  # every sample before the fault is kept
    assert partial.info["faults"][kind] == 1 and partial.info["faults"]["first_t"][kind] == pytest.approx(t_stamp)


@pytest.mark.parametrize("kind", ["nonfinite", "jump", "stale"])
def test_hold_sends_the_previous_torque_freezes_theta_and_counts(paper, kind):
    ctrl, plant, q0 = paper
    policy = FaultPolicy(max_jump=0.05, **{kind: "hold"})
    res = simulate_sampled(ctrl, plant, q0, duration=DURATION, dt=DT, sensor=_sensor(kind), faults=policy)
    ref = simulate_sampled(ctrl, plant, q0, duration=DURATION, dt=DT)
    f = res.info["faults"]
    assert f[kind] == 1 and f["held"] == 1
    assert f["first_t"][kind] == pytest.approx((K_FAULT - (kind == "stale")) * DT)  # the sample's time stamp
    assert all(f[k] == 0 for k in ERRORS if k != kind)
    assert res.info["complete"]
    k = K_FAULT
    np.testing.assert_array_equal(res.tau[:k], ref.tau[:k])  # identical until the fault
    np.testing.assert_array_equal(res.tau[k], res.tau[k - 1])  # the held sample re-sends τ
    np.testing.assert_array_equal(res.theta_hat[k + 1], res.theta_hat[k])  # θ̂ not advanced over it
    assert not np.array_equal(res.tau[k], ref.tau[k])


def test_late_sample_use_steps_over_the_measured_interval(paper):
    ctrl, plant, q0 = paper
    res = simulate_sampled(ctrl, plant, q0, duration=DURATION, dt=DT, sensor=_sensor("late"),
                           faults=FaultPolicy(late="use"))
    f = res.info["faults"]
    assert f["late"] == 1 and f["held"] == 0  # only the sample after the missed deadline is late
    # θ̂ advanced over 4 dt at the late sample: θ̂[k+1] - θ̂[k] = 4 dt θ̂̇[k] (explicit update, eq. (22))
    k = K_FAULT
    thd = ctrl.evaluate(res.t[k] + 3 * DT, res.q[k], res.qd[k], res.theta_hat[k]).theta_hat_dot
    np.testing.assert_allclose(res.theta_hat[k + 1] - res.theta_hat[k], 4 * DT * thd, rtol=1e-9, atol=1e-15)


def test_exact_sensor_and_zero_velocity_are_not_faults(paper):
    ctrl, plant, q0 = paper
    res = simulate_sampled(ctrl, plant, q0, duration=DURATION, dt=DT, sensor=lambda t, q, qd: (t, q, qd),
                           faults=FaultPolicy(max_jump=0.05))
    assert res.info["faults"]["held"] == 0 and all(res.info["faults"][k] == 0 for k in ERRORS)
    ref = simulate_sampled(ctrl, plant, q0, duration=DURATION, dt=DT)
    np.testing.assert_array_equal(res.tau, ref.tau)
    assert "faults" not in ref.info  # no sensor, no policy: the plant's state is the measurement


def test_guard_in_a_users_loop_and_hold_limits(paper):
    ctrl, plant, q0 = paper
    ctrl.reset()
    guard = MeasurementGuard(ctrl, FaultPolicy(nonfinite="hold", max_hold=2))
    q, qd = q0.copy(), np.zeros(3)
    with pytest.raises(NonFiniteMeasurementError, match="first sample"):
        guard.step(0.0, np.full(3, np.nan), qd, DT)  # nothing to hold yet
    tau0 = guard.step(DT, q, qd, DT)
    bad = np.array([np.nan, 0.0, 0.0])
    assert guard.step(2 * DT, bad, qd, DT) is tau0 and guard.step(3 * DT, bad, qd, DT) is tau0
    with pytest.raises(NonFiniteMeasurementError, match="2 samples held in a row"):
        guard.step(4 * DT, bad, qd, DT)
    assert guard.report()["nonfinite"] == 4 and guard.report()["held"] == 2


@pytest.mark.parametrize("kwargs, message", [
    ({"stale": "ignore"}, "FaultPolicy stale = 'ignore'; choose one of raise, hold"),
    ({"late": "hold"}, "FaultPolicy late = 'hold'; choose one of raise, use"),
    ({"max_jump": 0.0}, "FaultPolicy max_jump"),
    ({"late_tolerance": -1}, "FaultPolicy late_tolerance"),
    ({"max_hold": 0}, "FaultPolicy max_hold"),
])
def test_bad_policy_is_named(kwargs, message):
    with pytest.raises(ArgumentError, match=message.replace("(", r"\(")):
        FaultPolicy(**kwargs)
