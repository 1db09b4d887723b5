"""The figures README.md publishes for the paper's run, pinned with stated tolerances.

Each figure is checked twice: the code must still produce it (within the tolerance),
and README.md must still print it (the exact text), so the two cannot drift apart.
Tolerances are a few units of the last digit printed, loose enough for integrator
round-off across platforms and tight enough that a change of the law shows.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rac.experiments.paper import PaperConfig, adaptive_metrics, run_adaptive
from rac.robot.rpr import to_paper

README = (Path(__file__).resolve().parent.parent / "README.md").read_text()


@pytest.fixture(scope="module")
def paper_run():
    res = run_adaptive(PaperConfig())
    return res, adaptive_metrics(res)


def _in_readme(text: str) -> None:
    assert text in README, f"README.md no longer prints {text!r}: update the README or this test"


pytestmark = pytest.mark.slow


def test_tracking_figures(paper_run):
    res, m = paper_run
    en = np.linalg.norm(res.e, axis=1)
    assert m["e_max"] == pytest.approx(3.97e-3, abs=0.01e-3)
    assert res.t[en.argmax()] == pytest.approx(0.038, abs=1.5e-3)
    assert m["e_final"] == pytest.approx(2.9e-8, abs=0.3e-8)
    assert m["e_rms_last_5s"] == pytest.approx(7.6e-7, abs=0.3e-7)
    _in_readme("4.0 mm (t = 0.038 s) / 2.9e-8 m / 7.6e-7 m")


def test_r1_figures(paper_run):
    res, m = paper_run
    r1 = to_paper(res.q)[:, 0]
    after = res.t >= 2.0
    assert m["r1_final"] == pytest.approx(0.575, abs=0.001)
    assert r1[after].min() == pytest.approx(0.569, abs=0.001)
    assert r1[after].max() == pytest.approx(0.601, abs=0.001)
    _in_readme("0.575 m (0.569–0.601 after t = 2 s")


def test_parameter_figures(paper_run):
    res, m = paper_run
    assert m["theta_hat_norm_max"] == pytest.approx(6.96, abs=0.005)
    np.testing.assert_allclose(m["theta_hat_final"], [5.22, 3.04, 1.83, -0.51, -0.20], atol=0.006)
    sigma_on = res.t[res.signals["sigma"] > 0]
    assert sigma_on.min() == pytest.approx(0.015, abs=1.5e-3) and sigma_on.max() == pytest.approx(0.34, abs=0.005)
    _in_readme("| max ‖θ̂‖ | 6.96; σ > 0 at times between t = 0.015 and 0.34 s")
    _in_readme("(5.22, 3.04, 1.83, −0.51, −0.20)")


def test_torque_and_lyapunov_figures(paper_run):
    res, m = paper_run
    assert m["tau_max"] == pytest.approx(120.0, abs=0.5)
    assert res.t[np.abs(res.tau).max(axis=1).argmax()] == 0.0
    assert m["lyapunov_initial"] == pytest.approx(24.2, abs=0.05)
    assert m["lyapunov_final"] == pytest.approx(0.150, abs=0.0005)
    assert m["lyapunov_increase_max"] <= 1e-9  # round-off of the integrator only
    _in_readme("| max \\|τ_i\\| | 120 N m (at t = 0")
    _in_readme("24.2 → 0.150, never increases")
