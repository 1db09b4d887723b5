"""The figures docs/section6.md publishes for the paper's run ("What the run gives"), and the
generated report's (docs/reproduction.md), pinned with stated tolerances.

Each figure is read from its table cell (tests/pages.py) and compared with what the code
computes now: the page and the code cannot drift apart, and a page may be reflowed freely.
Tolerances are a few units of the last digit printed, loose enough for integrator
round-off across platforms and tight enough that a change of the law shows.
"""

from __future__ import annotations

import numpy as np
import pytest
from pages import si_values, table, value_after

from rac.experiments.paper import PaperConfig, adaptive_metrics, run_adaptive
from rac.robot.rpr import to_paper

pytestmark = pytest.mark.slow


def _gives(quantity: str) -> str:
    """The "rac" cell of the row ``quantity`` of section6.md's "What the run gives"."""
    return table("section6", "quantity", "rac", "the paper").cell(quantity, "rac")


def _claim(number: int) -> str:
    """The "we measure" cell of claim ``number`` of the generated report."""
    return table("reproduction", "#", "section", "we measure").cell(str(number), "we measure")


@pytest.fixture(scope="module")
def paper_run():
    res = run_adaptive(PaperConfig())
    return res, adaptive_metrics(res)


def test_tracking_figures(paper_run):
    res, m = paper_run
    en = np.linalg.norm(res.e, axis=1)
    e_max, t_max, e_final, e_rms = si_values(_gives("max |e|"))  # 4.0 mm (t = 0.038 s) / 2.9e-8 m / 7.6e-7 m
    assert m["e_max"] == pytest.approx(e_max, abs=0.05e-3)
    assert res.t[en.argmax()] == pytest.approx(t_max, abs=1.5e-3)
    assert m["e_final"] == pytest.approx(e_final, abs=0.3e-8)
    assert m["e_rms_last_5s"] == pytest.approx(e_rms, abs=0.3e-7)
    # the generated report, claim 22: max |e| 3.97 mm, |e| at the end 2.9e-08 m, RMS 7.6e-07 m
    claim = _claim(22)
    assert m["e_max"] == pytest.approx(value_after(claim, "max |e|"), abs=0.01e-3)
    assert m["e_final"] == pytest.approx(value_after(claim, "at the end"), abs=0.3e-8)


def test_r1_figures(paper_run):
    res, m = paper_run
    r1 = to_paper(res.q)[:, 0]
    after = res.t >= 2.0
    r1_final, low, high, _ = si_values(_gives("r1 at 10 s"))  # 0.575 m (0.569–0.601 after t = 2 s
    assert m["r1_final"] == pytest.approx(r1_final, abs=0.001)
    assert r1[after].min() == pytest.approx(low, abs=0.001)
    assert r1[after].max() == pytest.approx(high, abs=0.001)


def test_parameter_figures(paper_run):
    res, m = paper_run
    cell = _gives("max ‖θ̂‖")  # 6.96; σ > 0 at times between t = 0.015 and 0.34 s
    assert m["theta_hat_norm_max"] == pytest.approx(si_values(cell)[0], abs=0.005)
    sigma_on = res.t[res.signals["sigma"] > 0]
    assert sigma_on.min() == pytest.approx(value_after(cell, "between t ="), abs=1.5e-3)
    assert sigma_on.max() == pytest.approx(si_values(cell)[-1], abs=0.005)
    theta = si_values(_gives("θ̂ at 10 s"))  # (5.22, 3.04, 1.83, −0.51, −0.20) vs θ = (...)
    np.testing.assert_allclose(m["theta_hat_final"], theta[:5], atol=0.006)


def test_torque_and_lyapunov_figures(paper_run):
    res, m = paper_run
    assert m["tau_max"] == pytest.approx(si_values(_gives("max |τ_i|"))[0], abs=0.5)  # 120 N m (at t = 0
    assert res.t[np.abs(res.tau).max(axis=1).argmax()] == 0.0
    v0, v1 = si_values(_gives("V of Theorem 1"))[:2]  # 24.2 → 0.150, never increases
    assert m["lyapunov_initial"] == pytest.approx(v0, abs=0.05)
    assert m["lyapunov_final"] == pytest.approx(v1, abs=0.0005)
    assert m["lyapunov_increase_max"] <= 1e-9  # round-off of the integrator only
