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


@pytest.mark.slow
def test_monte_carlo_first_runs():
    """The first runs of scripts/tools/consistent_monte_carlo.py (seed 0) give the page's outcome: the
    Euclidean law loses realisability in every run the page counts as lost, the consistent law in none."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "scripts" / "tools" / "consistent_monte_carlo.py"
    spec = importlib.util.spec_from_file_location("consistent_monte_carlo", path)
    mc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mc)
    t = table(PAGE, "law", "runs realisable")
    counts = {law: [int(v) for v in re.search(r"(\d+)\s*/\s*(\d+)", t.row(law)[t.header[t.column(
        "runs realisable")]]).groups()] for law in ("gradient", "consistent")}
    rng = np.random.default_rng(0)
    for _ in range(3):
        theta0 = mc.random_theta(rng, 3)
        for law in ("gradient", "consistent"):
            ok, rms, margin = mc.one(law, theta0, 5.0, 1.0)
            ran, total = counts[law][0], counts[law][1]
            if ran == total:
                assert ok, (law, margin)
            if ran == 0:
                assert not ok, (law, margin)


@pytest.mark.slow
def test_panda_row():
    from rac.experiments.arm import ArmConfig, build, execute

    t = table(PAGE, "law", "error at 5 s")
    row = t.row("concurrent, k_p = 10, k_c = 1000")
    cfg = ArmConfig("panda", plant="mujoco", rate=1000.0, armature=0.1, damping=0.5, friction=0.05, payload=1.0,
                    theta_scale=0.0, duration=20.0, law="concurrent", update="implicit",
                    law_k_p=10.0, law_k_c=1000.0, law_stack=30,
                    columns=("armature", "viscous", "coulomb")).resolved()
    ctrl, plant, q0, extras = build(cfg)
    run = execute(cfg, ctrl, plant, q0, extras)
    theta = np.asarray(run.metrics["theta_true"])
    th = run.result.theta_hat[:, :ctrl.n_params]
    rel = np.linalg.norm(th - theta, axis=1) / np.linalg.norm(theta)
    for T, col in ((5.0, "error at 5 s"), (10.0, "at 10 s"), (20.0, "at 20 s")):
        assert rel[int(round(T * 1000))] == pytest.approx(float(row[t.header[t.column(col)]]), abs=0.005)
    assert run.metrics["e_rms_last_5s"] == pytest.approx(si_value(row[t.header[t.column("RMS")]]), rel=0.2)
