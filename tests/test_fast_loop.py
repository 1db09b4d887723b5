"""The sampled driver (issue 20's fast loop) records what the driver before it recorded.

The reference is the old loop, kept verbatim in tests/legacy_drivers.py: the same runs through
both must give the same signals, e_rms, limits and V (to 1e-9 relative; the integration is the
same, so they agree far closer), the same divergence (time, reason, partial result) and the same
decimated samples.
"""

from __future__ import annotations

import os

import legacy_drivers
import numpy as np
import pytest

from rac.errors import ArgumentError, SimulationDivergedError
from rac.experiments.arm import ArmConfig, arm_metrics, build
from rac.experiments.loop_bench import NullController, NullPlant
from rac.sim import drivers

RTOL = 1e-9


def _native_or_skip(backend: str):
    from rac.controllers.adaptive import native_available

    if backend == "native" and not native_available():
        if os.environ.get("RAC_REQUIRE_NATIVE") == "1":
            pytest.fail("native step not built (RAC_REQUIRE_NATIVE=1)")
        pytest.skip("native step not built")


def _panda(plant: str, backend: str, duration: float = 0.5, **options):
    cfg = ArmConfig(robot="panda", rate=1000.0, duration=duration, plant=plant, **options).resolved()
    ctrl, plant_obj, q0, _ = build(cfg)
    ctrl.set_backend(backend)
    return ctrl, plant_obj, q0


def _same(new, old, rtol=RTOL, every=1):
    """The same records (old's every ``every``-th sample: a decimated run against a full one)."""
    assert new.t.shape == old.t[::every].shape
    for name in ("t", "q", "qd", "tau", "theta_hat", "x", "x_d", "e"):
        np.testing.assert_allclose(getattr(new, name), getattr(old, name)[::every], rtol=rtol, atol=0, err_msg=name)
    assert set(new.signals) == set(old.signals)
    for k in old.signals:
        np.testing.assert_allclose(new.signals[k], old.signals[k][::every], rtol=rtol, atol=0, err_msg=k)
    if every != 1:
        return
    assert new.info["limits"] == old.info["limits"]
    assert new.info.get("not_recorded") == old.info.get("not_recorded")
    assert new.joint_limit_violations == old.joint_limit_violations
    assert new.joint_limit_samples == old.joint_limit_samples


@pytest.mark.parametrize("plant, backend", [("pinocchio", "python"), ("pinocchio", "native"),
                                            ("mujoco", "native")])
def test_panda_run_is_the_old_drivers(plant, backend):
    """A Panda run at 1 kHz (`rac simulate panda --rate 1000` with torque limits, so that the limit
    report has clipping to compare): every signal, V, e_rms and the limit report as before."""
    _native_or_skip(backend)
    ctrl, p, q0 = _panda(plant, backend, torque_limits=True)
    new = drivers.simulate_sampled(ctrl, p, q0, duration=0.5, dt=1e-3)
    ctrl, p, q0 = _panda(plant, backend, torque_limits=True)
    old = legacy_drivers.simulate_sampled(ctrl, p, q0, duration=0.5, dt=1e-3)
    _same(new, old)
    assert "V" in new.signals and np.isfinite(new.signals["V"]).all()
    a, b = arm_metrics(new), arm_metrics(old)
    assert a["e_rms_last_5s"] == pytest.approx(b["e_rms_last_5s"], rel=RTOL)
    assert a["lyapunov_final"] == pytest.approx(b["lyapunov_final"], rel=RTOL)


@pytest.mark.parametrize("output_period", [None, 4e-3])
def test_the_fused_native_blocks_record_what_the_old_driver_records(output_period):
    """The Panda run without torque limits, where the sampled loop runs the native step and sub-steps in
    blocks (Core.run_sampled), against the old driver's step + advance one sample at a time: every signal,
    V and the limit report to 1e-12 relative."""
    _native_or_skip("native")
    ctrl, p, q0 = _panda("pinocchio", "native")
    new = drivers.simulate_sampled(ctrl, p, q0, duration=0.5, dt=1e-3, output_period=output_period)
    assert new.info["fused_block_samples"] == 499
    ctrl, p, q0 = _panda("pinocchio", "native")
    old = legacy_drivers.simulate_sampled(ctrl, p, q0, duration=0.5, dt=1e-3)
    _same(new, old, rtol=1e-12, every=4 if output_period else 1)


def test_pose_run_records_the_same_desired_rotation(panda):
    ctrl, p, q0 = _panda("pinocchio", "python", task="pose")
    new = drivers.simulate_sampled(ctrl, p, q0, duration=0.3)
    old = legacy_drivers.simulate_sampled(ctrl, p, q0, duration=0.3)
    assert "R_d" in new.signals
    _same(new, old)


def test_decimated_run_is_every_kth_sample_of_the_full_one():
    """output_period = 5 dt: the same closed loop (every control sample still runs), each 5th recorded."""
    ctrl, p, q0 = _panda("pinocchio", "python")
    full = drivers.simulate_sampled(ctrl, p, q0, duration=0.3, dt=1e-3)
    dec = drivers.simulate_sampled(ctrl, p, q0, duration=0.3, dt=1e-3, output_period=5e-3)
    assert len(dec.t) == 61 and dec.info["output_period"] == pytest.approx(5e-3)
    for name in ("t", "q", "qd", "tau", "theta_hat", "e"):
        np.testing.assert_array_equal(getattr(dec, name), getattr(full, name)[::5], err_msg=name)
    np.testing.assert_array_equal(dec.signals["V"], full.signals["V"][::5])
    np.testing.assert_array_equal(dec.signals["tau_applied"], full.signals["tau_applied"][::5])


def test_output_period_must_be_a_multiple_of_dt():
    ctrl, p, q0 = _panda("pinocchio", "python")
    with pytest.raises(ArgumentError, match="output_period"):
        drivers.simulate_sampled(ctrl, p, q0, duration=0.1, dt=1e-3, output_period=2.5e-3)


class _Runaway(NullPlant):
    """A plant whose velocity grows by 1 rad/s per sample on joint 2 (then goes NaN at sample `nan_at`)."""

    def __init__(self, n, nan_at=None):
        super().__init__(n)
        self.k, self.nan_at = 0, nan_at

    def advance(self, t, q, qd, tau, dt):
        self.k += 1
        self.last_applied_torque = tau
        qd = qd.copy()
        qd[2] += 1.0
        if self.nan_at is not None and self.k >= self.nan_at:
            qd[2] = np.nan
        return q + dt * qd, qd


@pytest.mark.parametrize("qd_max, nan_at", [(150.5, None), (1e9, 97), (1e9, 64), (70.5, None)])
@pytest.mark.parametrize("with_callback", [False, True])
def test_divergence_is_reported_as_before(panda, qd_max, nan_at, with_callback):
    """A run that leaves the bounds (inside a check block, or on a block's edge; a NaN state) stops with
    the old error: the same time and reason, the same partial result."""
    seen = []
    cb = (lambda t, s: seen.append(s.index)) if with_callback else None
    errs = []
    for mod in (drivers, legacy_drivers):
        ctrl, plant = NullController(panda), _Runaway(panda.nq, nan_at)
        with pytest.raises(SimulationDivergedError) as info:
            mod.simulate_sampled(ctrl, plant, np.zeros(panda.nq), duration=1.0, qd_max=qd_max, on_sample=cb)
        errs.append(info.value)
    new, old = errs
    assert (new.t, new.reason) == (old.t, old.reason)
    _same(new.partial, old.partial)
    assert not new.partial.info["complete"]
    if with_callback:  # each recorded sample was handed over once, by both drivers
        half = len(seen) // 2
        assert seen[:half] == seen[half:] == list(range(len(old.partial.t)))


def test_the_null_fixtures_cost_nothing_and_record_their_outputs(panda):
    """The benchmark's null controller and plant: the state never changes, the outputs are recorded."""
    ctrl, plant = NullController(panda), NullPlant(panda.nq)
    q0 = np.linspace(-0.5, 0.5, panda.nq)
    res = drivers.simulate_sampled(ctrl, plant, q0, duration=0.2)
    assert len(res.t) == 201
    np.testing.assert_array_equal(res.q, np.tile(q0, (201, 1)))
    assert set(res.signals) >= {"v", "a", "rho", "w", "sigma", "tau_applied"}
    assert res.info["not_recorded"]["V"].startswith("the controller has no regressor")


@pytest.mark.parametrize("loop, plant, backend", [("sampled", "pinocchio", "native"),
                                                  ("sampled", "pinocchio", "python"), ("sampled", "mujoco", "native"),
                                                  ("continuous", "pinocchio", "native")])
def test_V_after_the_run_is_V_per_sample(loop, plant, backend):
    """Theorem 1's V, computed after the run from the recorded ρ, θ̂ and M(q) (Controller.lyapunov_series), is
    what lyapunov() gives sample by sample (the path a callback takes: it is handed V), and is
    ½ ρᵀ M(q) ρ + ½ θ̃ᵀ Γ θ̃ at the recorded samples."""
    _native_or_skip(backend)
    ctrl, p, q0 = _panda(plant, backend)
    sim = drivers.simulate_sampled if loop == "sampled" else drivers.simulate
    after = sim(ctrl, p, q0, duration=0.2)
    handed = []
    each = sim(ctrl, p, q0, duration=0.2, on_sample=lambda t, s: handed.append(s.V))
    np.testing.assert_allclose(after.signals["V"], each.signals["V"], rtol=1e-12, atol=0)
    np.testing.assert_array_equal(each.signals["V"], handed)
    G, th_true = np.linalg.inv(ctrl.Gamma_inv), after.theta_true
    for k in (0, len(after.t) // 2, len(after.t) - 1):
        rho, dth = after.signals["rho"][k], after.theta_hat[k] - th_true
        V = 0.5 * rho @ p.mass_matrix(after.q[k]) @ rho + 0.5 * dth @ G @ dth
        assert after.signals["V"][k] == pytest.approx(V, rel=1e-12)


def test_a_controllers_own_lyapunov_is_called_per_sample():
    """A lyapunov() set on the instance (or a subclass's) is not Theorem 1's: no series, V is what it returns."""
    ctrl, p, q0 = _panda("pinocchio", "python")
    ctrl.lyapunov = lambda out, D, theta_hat, theta_true: float(out.tau[0])
    assert ctrl.lyapunov_series() is None
    res = drivers.simulate_sampled(ctrl, p, q0, duration=0.05)
    np.testing.assert_array_equal(res.signals["V"], res.tau[:, 0])


def test_V_after_the_run_in_chunks_and_a_series_that_disagrees_at_sample_0(monkeypatch):
    """The after-the-run V in chunks (here of 7 samples: the chunk edges inside the run) is V per sample;
    a series that does not give sample 0's V is dropped for V per sample."""
    ctrl, p, q0 = _panda("pinocchio", "python")
    each = drivers.simulate_sampled(ctrl, p, q0, duration=0.05, on_sample=lambda t, s: None)
    monkeypatch.setattr(drivers._Recorder, "V_CHUNK", 7)
    after = drivers.simulate_sampled(ctrl, p, q0, duration=0.05)
    np.testing.assert_allclose(after.signals["V"], each.signals["V"], rtol=1e-12, atol=0)
    ctrl.lyapunov_series = lambda: (lambda signals, D, theta_hat, theta_true: np.ones(len(D)))
    wrong = drivers.simulate_sampled(ctrl, p, q0, duration=0.05)
    np.testing.assert_array_equal(wrong.signals["V"], each.signals["V"])
