"""Numerical faults named right and caught early: state blow-up before a singular Jacobian, a
collapsing integrator step, output that would not fit in memory, non-finite values, and
physically impossible torques reported."""

import json
import warnings

import numpy as np
import pytest
from pages import table, text, value_after

import rac
from rac.cli import main
from rac.errors import (
    EffortLimitWarning,
    IntegratorStalledError,
    NonFiniteError,
    ResourceError,
    SimulationDivergedError,
)
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.sim import simulate
from rac.sim._guards import check_memory, record_bytes
from rac.sim.excursions import limit_excursions, summary


def _guard(name: str) -> str:
    """The "what rac does" cell of docs/errors.md's table of the two guards."""
    return table("errors", "guard", "the case", "what rac does").cell(name, "what rac does")


@pytest.fixture(scope="module")
def paper():
    return build_adaptive(PaperConfig())


def test_rk4_blow_up_is_named_a_state_blow_up(paper):
    """Fixed-step RK4 too coarse for the loop: reported as a state blow-up with what to do, not as
    'near-singular Jacobian at q = [-1.6e11 ...]' (a 10 ms step makes it diverge within 1 s)."""
    ctrl, plant, q0 = paper
    with pytest.raises(SimulationDivergedError) as info:
        simulate(ctrl, plant, q0, duration=2.0, method="rk4", output_period=0.02, substeps=1)
    msg = str(info.value)
    assert "state blow-up" in msg and "singular" not in msg
    assert "raise substeps" in msg
    assert info.value.partial is not None and not info.value.partial.info["complete"]


@pytest.mark.slow
def test_paper_rk4_blow_up_at_1ms(paper, capsys, tmp_path):
    """The issue's case: `rac reproduce --method rk4` (1 ms) diverges at t ~ 7.9 s, exit 3, named a blow-up."""
    assert main(["reproduce", "--out", str(tmp_path / "o"), "--only", "adaptive", "--method", "rk4", "--quiet"]) == 3
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert line.startswith("rac: error: simulation diverged at t = 7.9") and "state blow-up" in line
    assert "near-singular" not in line


def test_collapsing_step_stops_early_with_the_remedy():
    """eq. (23)'s bare jump in sigma (sigma_width = 0): LSODA's step collapses at t ~ 0.015 s.
    Before, the run went on for 500 000 steps (50 s); now it stops after a few thousand."""
    cfg = PaperConfig(sigma_width=0.0, duration=10.0)
    ctrl, plant, q0 = build_adaptive(cfg)
    with pytest.raises(IntegratorStalledError) as info:
        simulate(ctrl, plant, q0, duration=cfg.duration)
    err = info.value
    assert err.t < 0.05
    assert "step has collapsed" in err.reason and "sigma_width > 0" in str(err)  # the remedy: in the message (Advice)
    assert err.partial is not None and 2000 <= err.partial.info["steps_accepted"] <= 2600
    assert isinstance(err, SimulationDivergedError)
    published = _guard("integrator stall")  # after 2 250 steps (t = 0.0147 s, about a second) instead of ...
    assert err.partial.info["steps_accepted"] == pytest.approx(value_after(published, "steps: after"), abs=300)
    assert err.t == pytest.approx(value_after(published, "t ="), abs=0.0005)


def test_output_that_would_not_fit_is_refused_up_front(paper):
    ctrl, plant, q0 = paper
    with pytest.raises(ResourceError, match=r"1e\+08 samples; recording them needs about [\d.]+ GiB") as info:
        simulate(ctrl, plant, q0, duration=1e5)
    assert isinstance(info.value, MemoryError)
    # the estimate: 2 copies x 8 bytes x (3n + p + 3m + 3n + 3) floats per sample
    assert record_bytes(ctrl, 10) == 2 * 8 * (9 + 5 + 6 + 9 + 3) * 10
    published = table("errors", "guard", "the case").row("memory")
    assert value_after(published["the case"], "at 1 ms,") == 1e8  # --duration 1e5 at 1 ms, 1e8 samples
    assert record_bytes(ctrl, 10**8 + 1) / 2**30 == pytest.approx(value_after(published["what rac does"], "about"),
                                                                 abs=0.05)  # GiB
    with pytest.raises(ResourceError, match="more than the"):
        check_memory(ctrl, 1.0, 1e-3, available=1000)
    check_memory(ctrl, 1.0, 1e-3, available=10**9)  # 1001 samples fit


def test_cli_refuses_a_huge_duration(tmp_path, capsys):
    out = tmp_path / "big"
    assert main(["reproduce", "--out", str(out), "--duration", "1e5", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rac: error: duration = 100000 s") and "GiB" in err
    assert not out.exists()


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning", "ignore:invalid value:RuntimeWarning")
def test_huge_gain_overflow_is_an_error_not_nan(paper):
    ctrl, _, q0 = paper
    big = rac.AdaptiveController(ctrl.task, ctrl.trajectory, ctrl.regressor, K_r=1e300, Gamma_inv=1e300,
                                 gamma=10.0, lam=-1.0)
    with pytest.raises(NonFiniteError, match="non-finite"):
        big.evaluate(0.0, q0, np.array([1e10, 1e10, 1e10]), np.full(5, 1e300))


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_step_never_makes_theta_hat_infinite(paper):
    ctrl, _, q0 = paper
    ctrl.reset(np.ones(5))
    with pytest.raises(NonFiniteError, match="theta_hat would become non-finite"):
        ctrl.step(0.1, q0, np.ones(3), 1e308)  # theta_hat_dot ~ 1e2: dt * theta_hat_dot overflows
    np.testing.assert_array_equal(ctrl.theta_hat, np.ones(5))
    ctrl.reset(np.zeros(5))


def _near_singular_controller(rpr, effort):
    """RPR arm with small effort limits, started with r1 just above the singular r1 = 0 (section 6.1)."""
    robot = rac.load_robot("rpr")
    robot.model.effortLimit[:] = effort
    task = rac.PlanarPosition(robot, "ee")
    ctrl = rac.AdaptiveController(task, rac.Fixed((0.4, 0.3)), rac.RPRRegressor(), K_r=50.0, Gamma_inv=1.0,
                                  gamma=10.0, lam=-1.0, theta_hat0=np.array([5.8, 3.09, 1.836, 0.5, 0.167]))
    return robot, ctrl


def test_near_singular_start_warns_of_the_effort_limit(rpr):
    """A start with sigma_min just above the threshold commands far more than the arm can give:
    step() says so (and does not clamp); the run's report counts the excursions."""
    robot, ctrl = _near_singular_controller(rpr, 10.0)
    q = np.array([0.3, 2e-3, 0.2])  # (phi1, r1, phi2): r1 = 2 mm
    with pytest.warns(EffortLimitWarning, match=r"exceeds the effort limit 10 .*does not clamp"):
        tau = ctrl.step(0.0, q, np.zeros(3), 1e-3)
    assert np.abs(tau).max() > 10.0  # returned as computed
    with warnings.catch_warnings():
        warnings.simplefilter("error", EffortLimitWarning)
        ctrl.step(1e-3, q, np.zeros(3), 1e-3)  # warned once per controller, not per step
    ctrl.reset()
    with pytest.warns(EffortLimitWarning):
        ctrl.step(0.0, q, np.zeros(3), 1e-3)  # again after reset()
    res = simulate(ctrl, rac.PinocchioPlant(robot), q, duration=0.01)
    rep = limit_excursions(res, rac.PinocchioPlant(robot))
    assert rep["effort"]["samples"] > 0 and rep["effort"]["max_ratio"] > 1.0
    assert "effort limit exceeded" in summary(rep)


def test_no_warning_within_limits(rpr):
    robot, ctrl = _near_singular_controller(rpr, 1e9)
    with warnings.catch_warnings():
        warnings.simplefilter("error", EffortLimitWarning)
        ctrl.step(0.0, np.array([0.3, 2e-3, 0.2]), np.zeros(3), 1e-3)


def test_cli_summary_reports_effort_excursions(capsys):
    """The issue's UR5 with a 1000 kg payload: the summary says the torques are far beyond the limits."""
    assert main(["simulate", "ur5", "--frame", "tool0", "--q0", "0", "-1.2", "1.5", "-1.9", "-1.57", "0",
                 "--payload", "1000", "--duration", "0.2"]) == 0
    out = capsys.readouterr().out
    line = [l for l in out.splitlines() if l.startswith("limits:")][0]
    assert "effort limit exceeded" in line and "shoulder_lift_joint" in line
    ratio = float(line.split("max ")[1].split("x")[0])
    samples = int(line.split("exceeded in ")[1].split()[0])
    # docs/errors.md shows the same command's output: its limits line, within 5 % and 5 samples
    shown = [ln for ln in text("errors").splitlines() if ln.startswith("limits: effort limit exceeded")]
    assert len(shown) == 1
    assert ratio == pytest.approx(value_after(shown[0], "max"), rel=0.05)
    assert samples == pytest.approx(value_after(shown[0], "exceeded in"), abs=5)


def test_metrics_report_limit_excursions(tmp_path):
    """metrics.json carries the excursions of the paper run (RPR limits: 1000 N m, 20 and 5 rad/s)."""
    assert main(["reproduce", "--out", str(tmp_path / "o"), "--duration", "0.2", "--quiet"]) == 0
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    ex = m["experiments"]["adaptive"]["limit_excursions"]
    assert ex["effort"]["samples"] == 0 and 0 < ex["effort"]["max_ratio"] < 1  # 120 N m of 1000
    assert m["complete"] is True


def test_substeps_zero_no_longer_freezes_the_arm(tmp_path, capsys):
    """`--method rk4 --substeps 0` used to leave the arm frozen and mark the run complete."""
    assert main(["reproduce", "--out", str(tmp_path / "x"), "--duration", "0.2", "--method", "rk4",
                 "--substeps", "0"]) == 2
    assert not (tmp_path / "x").exists()
    with pytest.raises(rac.RacError, match="substeps"):
        ctrl, plant, q0 = build_adaptive(PaperConfig())
        simulate(ctrl, plant, q0, duration=0.2, method="rk4", substeps=0)


class _Lean(rac.Controller):
    """A controller with its own lean ``rates`` and ``step`` (as a fast path would have)."""

    def __init__(self, robot, bad=None):
        self.robot, self.n, self.p = robot, robot.nq, 2
        self.theta_hat0 = np.zeros(2)
        self.bad = bad
        self.reset()

    def evaluate(self, t, q, qd, theta_hat):
        tau = -qd + (self.bad if self.bad is not None else 0.0)
        z = np.zeros(3)
        return rac.ControllerOutput(tau=tau, theta_hat_dot=np.ones(2), x=z, x_d=z, e=z, signals={"k": tau})

    def rates(self, t, q, qd, theta_hat):
        return -qd + (self.bad if self.bad is not None else 0.0), np.ones(2)

    def step(self, t, q, qd, dt):
        q, qd = self._check_measurement(t, q, qd, dt)
        tau, thd = self.rates(t, q, qd, self.theta_hat)
        self.theta_hat = self._finish_step(t, tau, thd, dt)
        return tau


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_lean_paths_get_the_same_checks(rpr):
    """A subclass's own ``rates`` is wrapped like ``evaluate``; a ``step`` that bypasses evaluate uses
    ``_check_measurement`` and ``_finish_step`` and so refuses the same inputs and outputs."""
    good = _Lean(rpr)
    q = np.array([0.1, 0.5, 0.2])
    tau, thd = good.rates(0.0, q, np.ones(3), np.zeros(2))
    np.testing.assert_array_equal(tau, -np.ones(3))
    with pytest.raises(rac.errors.ArgumentError, match=r"qd\[1\] = nan"):
        good.rates(0.0, q, np.array([0, np.nan, 0]), np.zeros(2))
    with pytest.raises(rac.errors.ArgumentError, match="dt must be > 0"):
        good.step(0.0, q, np.zeros(3), np.inf)
    with pytest.raises(rac.errors.ArgumentError, match=r"q\[0\] = inf"):
        good.step(0.0, np.array([np.inf, 0.5, 0.2]), np.zeros(3), 1e-3)
    good.step(0.0, q, np.zeros(3), 1e-3)
    np.testing.assert_allclose(good.theta_hat, 1e-3 * np.ones(2))
    good.theta_hat = np.array([1.5e308, 0.0])
    with pytest.raises(NonFiniteError, match="theta_hat would become non-finite"):
        good.step(0.0, q, np.zeros(3), 1e308)  # 1.5e308 + 1e308 overflows
    np.testing.assert_array_equal(good.theta_hat, [1.5e308, 0.0])
    bad = _Lean(rpr, bad=np.array([0.0, np.nan, 0.0]))
    with pytest.raises(NonFiniteError, match="non-finite signal"):
        bad.rates(0.0, q, np.zeros(3), np.zeros(2))  # named through evaluate's signals
    with pytest.raises(NonFiniteError):
        bad.step(0.0, q, np.zeros(3), 1e-3)
