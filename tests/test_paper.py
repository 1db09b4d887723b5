"""End to end: `rac reproduce --only adaptive` runs the section 6.6 experiment and writes metrics.json."""

import json

import numpy as np
import pytest

from rac.cli import main
from rac.robot.rpr import THETA_PAPER
from rac.sim import SimulationResult

CONFIG_KEYS = {"K_r", "Gamma_inv", "gamma", "lam", "circle_center", "circle_radius", "circle_period",
               "h", "h_r1_center", "duration", "method", "rtol", "atol", "output_period", "b", "c",
               "theta_bar", "sigma0", "sigma_width", "q0_paper"}
ADAPTIVE_KEYS = {"e_max", "e_final", "e_rms_last_5s", "r1_final", "theta_hat_final", "theta_hat_norm_max",
                 "tau_max", "lyapunov_increase_max", "joint_limit_violations", "wall_time_s"}


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    assert main(["reproduce", "--out", str(out), "--only", "adaptive", "--no-figures"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    return metrics, SimulationResult.load(out / "adaptive.npz")


@pytest.mark.slow
def test_metrics_file_format(reproduced):
    m, _ = reproduced
    assert m["format"] == "rac.metrics/2"
    assert CONFIG_KEYS <= set(m["config"])
    ad = m["experiments"]["adaptive"]
    assert ADAPTIVE_KEYS <= set(ad)
    assert len(ad["theta_hat_final"]) == 5
    assert m["config"]["circle_center"] == pytest.approx([0.63, 0.19])


@pytest.mark.slow
def test_paper_adaptive_run_tracks(reproduced):
    m, res = reproduced
    ad = m["experiments"]["adaptive"]
    en = np.linalg.norm(res.e, axis=1)
    after = res.t >= 2.0
    assert en[after].max() < 5e-5          # well under a millimetre after the transient
    assert ad["e_rms_last_5s"] < 1e-5
    assert ad["e_final"] < 1e-5
    assert ad["e_max"] < 0.01              # the transient itself stays small


@pytest.mark.slow
def test_paper_adaptive_run_bounded(reproduced):
    m, res = reproduced
    ad = m["experiments"]["adaptive"]
    assert ad["theta_hat_norm_max"] < 7.0  # θ̄ = 7 is never exceeded
    assert ad["joint_limit_violations"] == 0
    assert np.abs(res.qd).max() < 20.0
    assert ad["tau_max"] < 200.0
    assert 0.55 < ad["r1_final"] < 0.62    # r1 settles near 0.6 (section 6.6)
    assert np.isfinite(ad["wall_time_s"]) and ad["wall_time_s"] > 0


@pytest.mark.slow
def test_paper_run_lyapunov(reproduced):
    m, res = reproduced
    ad = m["experiments"]["adaptive"]
    assert ad["lyapunov_increase_max"] <= 1e-7 * ad["lyapunov_initial"]
    np.testing.assert_allclose(res.theta_true, THETA_PAPER)


def test_cli_reports_bad_input(capsys):
    assert main(["info", "no_such_robot"]) == 2
    assert "no_such_robot" in capsys.readouterr().err


def test_cli_options_reach_the_config(tmp_path):
    out = tmp_path / "short"
    assert main(["reproduce", "--out", str(out), "--only", "adaptive", "--duration", "0.5", "--h-r1-center", "0.8",
                 "--gamma", "4", "--sigma-width", "0.05", "--no-figures"]) == 0
    cfg = json.loads((out / "metrics.json").read_text())["config"]
    assert (cfg["duration"], cfg["h_r1_center"], cfg["gamma"], cfg["sigma_width"]) == (0.5, 0.8, 4.0, 0.05)
    res = SimulationResult.load(out / "adaptive.npz")
    assert res.t[-1] == pytest.approx(0.5)


@pytest.mark.slow
def test_diverged_run_keeps_its_results(tmp_path, capsys):
    """Fixed RK4 at 1 ms diverges late in the paper's run: the CLI says so, and keeps the partial run."""
    out = tmp_path / "rk4"
    assert main(["reproduce", "--out", str(out), "--only", "adaptive", "--method", "rk4"]) == 3  # diverged run
    err = capsys.readouterr().err
    assert "diverged at t =" in err and "complete\": false" in err
    ad = json.loads((out / "metrics.json").read_text())["experiments"]["adaptive"]
    assert 2.0 < ad["diverged"]["t"] < 10.0
    res = SimulationResult.load(out / "adaptive.npz")
    assert res.t[-1] == pytest.approx(ad["diverged"]["t"], abs=2e-3) and not res.info["complete"]
