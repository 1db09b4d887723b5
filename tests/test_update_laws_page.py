"""The figures of docs/update-laws.md, recomputed: the paper's RPR run with the gradient and the
concurrent-learning law (scripts/tools/update_laws.py makes the table)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from pages import si_value, table

from rac.controllers.update_laws import ConcurrentLaw
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.sim import simulate

PAGE = "update-laws"


def _tuple(cell: str) -> np.ndarray:
    return np.array([float(v.replace("−", "-")) for v in re.findall(r"[−-]?\d+\.\d+", cell)])


def _run(law):
    cfg = PaperConfig()
    ctrl, plant, q0 = build_adaptive(cfg, law=law)
    res = simulate(ctrl, plant, q0, duration=cfg.duration, output_period=cfg.output_period, method=cfg.method,
                   rtol=cfg.rtol, atol=cfg.atol)
    theta = plant.true_parameters(ctrl.regressor)
    th = res.theta_hat[:, :ctrl.n_params]
    worst = (np.abs(th - theta) / np.abs(theta)).max(axis=1)
    en = np.linalg.norm(res.e, axis=1)
    last = res.t >= res.t[-1] - 5.0
    bad = np.flatnonzero(worst > 0.05)
    t5 = float(res.t[bad[-1] + 1]) if bad.size and bad[-1] + 1 < len(res.t) else (0.0 if not bad.size else None)
    return th[-1], worst[-1], t5, en.max(), float(np.sqrt(np.mean(en[last] ** 2)))


@pytest.mark.slow
@pytest.mark.parametrize("row,law", [
    ("gradient", "gradient"),
    ("concurrent, k_c = 0.01", ConcurrentLaw(filter_rate=10.0, k_p=0.001, k_c=0.01, stack_size=20, record_every=0.05)),
])
def test_rpr_table(row, law):
    t = table(PAGE, "law", "θ̂(10 s)")
    cells = t.row(row)
    th, worst, t5, e_max, rms = _run(law)
    np.testing.assert_allclose(th, _tuple(cells[t.header[t.column("θ̂(10 s)")]]), atol=2e-3)
    assert worst == pytest.approx(float(cells[t.header[t.column("largest")]]), abs=2e-3)
    within = cells[t.header[t.column("all five")]]
    if within == "never":
        assert t5 is None
    else:
        assert t5 == pytest.approx(si_value(within), abs=0.02)
    assert e_max == pytest.approx(si_value(cells[t.header[t.column("max")]]), rel=0.01)
    assert rms == pytest.approx(si_value(cells[t.header[t.column("RMS")]]), rel=0.2)
    if row != "gradient":  # the aim: every parameter within 5 % by 10 s, tracking no worse than the paper's law
        assert worst < 0.05
        g = t.row("gradient")
        assert e_max <= si_value(g[t.header[t.column("max")]]) * 1.001
        assert rms <= si_value(g[t.header[t.column("RMS")]])
