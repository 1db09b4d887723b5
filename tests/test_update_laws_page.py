"""The figures of docs/update-laws.md, recomputed: the paper's RPR run with the gradient and the
concurrent-learning law (scripts/tools/update_laws.py makes the table)."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest
from helpers import load_script
from pages import si_value, table, text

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


MC_CSV = Path(__file__).resolve().parent.parent / "docs" / "update-laws" / "monte_carlo.csv"


def _mc_rows() -> dict:
    """{law: [(realisable, rms, min margin) per run]} of the committed Monte Carlo table."""
    out: dict = {"gradient": [], "consistent": []}
    with open(MC_CSV) as f:
        for r in csv.DictReader(f):
            assert int(r["run"]) == len(out[r["law"]])  # every run, in order
            out[r["law"]].append((bool(int(r["realisable"])), float(r["rms_m"]), float(r["min_margin"])))
    return out


def test_monte_carlo_table():
    """The Monte Carlo table of the page is that of its committed per-run table (100 runs of 10 s per law,
    seed 0; scripts/tools/consistent_monte_carlo.py --csv): the counts exactly, the median RMS errors to 1 %,
    the smallest margins to 2 % (the page's 2-3 digits)."""
    stats = _mc_rows()
    t = table(PAGE, "law", "runs realisable")
    for law, rows in stats.items():
        assert len(rows) == 100
        cells = t.row(law)
        ran, total = (int(v) for v in re.search(r"(\d+)\s*/\s*(\d+)", cells[t.header[t.column(
            "runs realisable")]]).groups())
        assert (sum(r[0] for r in rows), len(rows)) == (ran, total)
        assert np.median([r[1] for r in rows]) == pytest.approx(si_value(cells[t.header[t.column("median")]]),
                                                                rel=0.01)
        margin = float(cells[t.header[t.column("smallest")]].replace("−", "-"))
        assert min(r[2] for r in rows) == pytest.approx(margin, rel=0.02)


@pytest.mark.slow
@pytest.mark.parametrize("run", [0, 41, 99])
def test_monte_carlo_runs_rerun(run):
    """Three runs of the committed table (both laws, the same θ̂(0) draw), rerun, give its rows: whether
    every link stayed realisable exactly, the RMS error and the smallest margin to 1e-6 (deterministic runs;
    the tolerance covers BLAS round-off)."""
    mc = load_script("consistent_monte_carlo")
    theta0 = mc.draws(run + 1)[run]
    for law, rows in _mc_rows().items():
        ok, rms, margin = mc.one(law, theta0, 5.0, 10.0, 5.0)
        assert ok == rows[run][0], law
        assert rms == pytest.approx(rows[run][1], rel=1e-6), law
        assert margin == pytest.approx(rows[run][2], rel=1e-6, abs=1e-12), law


# -- Panda on the MuJoCo plant (scripts/tools/update_laws_panda.py; each run 20 s of simulated time, 15 to 80 s wall)
_PANDA_RUNS: dict = {}


def _panda(label: str, noise: float = 0.0) -> dict:
    """The figures of the run a row of the page names ("smooth, concurrent, k_p = 100, k_c = 1e5, order 2"),
    run once per session."""
    friction = label.split(",")[0].strip()
    law = "gradient" if "gradient" in label else "concurrent"
    kp = re.search(r"k_p = ([\d.e]+)", label)
    kc = re.search(r"k_c = ([\d.e]+)", label)
    order = re.search(r"order (\d)", label)
    key = (friction, law, float(kp.group(1)) if kp else 100.0, float(kc.group(1)) if kc else 1e5,
           int(order.group(1)) if order else 1, noise)
    if key not in _PANDA_RUNS:
        tool = load_script("update_laws_panda")
        _PANDA_RUNS[key] = tool.run(key[1], 20.0, key[2], key[3], 30, key[0], key[5], key[4])
    return _PANDA_RUNS[key]


def _pct(cell: str) -> float:
    return float(cell.split("%")[0]) / 100.0


PANDA_ROWS = ["smooth, gradient", "smooth, concurrent, k_p = 10, k_c = 1e4",
              "smooth, concurrent, k_p = 100, k_c = 1e5, order 1", "smooth, concurrent, k_p = 100, k_c = 1e5, order 2",
              "frictionloss, concurrent, k_p = 10, k_c = 1e4",
              "frictionloss, concurrent, k_p = 100, k_c = 1e5, order 1",
              "frictionloss, concurrent, k_p = 100, k_c = 1e5, order 2"]


@pytest.mark.slow
@pytest.mark.parametrize("label", PANDA_ROWS)
def test_panda_table(label):
    """Each row of the Panda table: the errors to 0.1 percentage point, the time to 10 % to 0.05 s, the RMS
    tracking error to 20 % (the runs are deterministic; round-off in 20 000 steps of a fast adaptive loop)."""
    t = table(PAGE, "plant friction, law", "‖θ̂ − θ‖/‖θ‖ at 5 s")
    row = t.row(label)
    r = _panda(row[t.header[0]])
    for T, col in (("5", "‖θ̂ − θ‖/‖θ‖ at 5 s"), ("10", "at 10 s"), ("20", "at 20 s")):
        assert r["rel_error"][T] == pytest.approx(_pct(row[t.header[t.column(col)]]), abs=1e-3), col
    assert r["rel_error_excited"]["20"] == pytest.approx(_pct(row[t.header[t.column("without")]]), abs=1e-3)
    when = row[t.header[t.column("≤ 10 %")]]
    if when == "never":
        assert r["below_10pct_from"] is None
    else:
        assert r["below_10pct_from"] == pytest.approx(si_value(when), abs=0.05)
    assert r["e_rms_last_5s"] == pytest.approx(si_value(row[t.header[t.column("RMS")]]), rel=0.2)
    assert r["e_rms_last_5s"] <= 1e-4  # the tracking aim, every row
    if label == "smooth, concurrent, k_p = 100, k_c = 1e5, order 1":  # the aim, with the structure right
        assert r["rel_error"]["20"] <= 0.10 and r["below_10pct_from"] <= 20.0


@pytest.mark.slow
def test_panda_diagnostics():
    """The measured causes: joint 7 barely moves in every run; F_v,7 is 9.7 % of ‖θ‖; MuJoCo's damping is
    -D q̇ exactly; its frictionloss differs from f tanh(q̇/ε) by the page's RMS on joints 1 to 6, the smooth
    model not at all."""
    page = " ".join(text(PAGE).split())
    lo7, hi7, lo, hi = (float(v) for v in re.search(r"RMS q̇₇ = ([\d.e-]+) to ([\d.e-]+) rad/s against ([\d.]+) to "
                                                    r"([\d.]+) rad/s", page).groups())
    for label in PANDA_ROWS:
        r = _panda(label)
        assert lo7 * 0.95 <= r["qd_rms"][6] <= hi7 * 1.05, label
        assert lo * 0.95 <= min(r["qd_rms"][:6]) and max(r["qd_rms"][:6]) <= hi * 1.05, label
    tool = load_script("update_laws_panda")
    r = _panda("frictionloss, concurrent, k_p = 10, k_c = 1e4")
    names = [n for n in r["extras"]]
    assert tool.UNEXCITED in names
    share = float(re.search(r"F_v,7 = 0.5, ([\d.]+) % of ‖θ‖", page).group(1)) / 100
    norm = float(re.search(r"‖θ‖ = ([\d.]+)", page).group(1))
    assert 0.5 / norm == pytest.approx(share, abs=5e-4)
    assert r["damping_mismatch_max"] <= 1e-14
    a, b = (float(v) for v in re.search(r"RMS ([\d.]+) to ([\d.]+) N m, ", page).groups())
    assert a * 0.995 <= min(r["coulomb_mismatch_rms"][:6]) and max(r["coulomb_mismatch_rms"][:6]) <= b * 1.005
    smooth = _panda("smooth, concurrent, k_p = 10, k_c = 1e4")
    assert max(smooth["coulomb_mismatch_rms"]) < 1e-12 and smooth["damping_mismatch_max"] < 1e-12


_PARAM_COLUMNS = {"smooth, order 1": ("smooth, concurrent, k_p = 100, k_c = 1e5, order 1", 0.0),
                  "smooth, order 2": ("smooth, concurrent, k_p = 100, k_c = 1e5, order 2", 0.0),
                  "smooth, order 2, noise": ("smooth, concurrent, k_p = 100, k_c = 1e5, order 2", 1e-3),
                  "frictionloss, order 1": ("frictionloss, concurrent, k_p = 100, k_c = 1e5, order 1", 0.0)}


@pytest.mark.slow
def test_panda_per_parameter_table():
    """Every armature and friction estimate of the page to 0.5 % of its true value (and its relative error
    to 0.5 percentage point); the aim with the structure right: joints 1 to 6 within 10 %."""
    t = table(PAGE, "parameter", "true", "smooth, order 1")
    for column, (label, noise) in _PARAM_COLUMNS.items():
        r = _panda(label, noise)
        for row in t.rows:
            kind, joint = row[0].split()
            got = r["extras"][f"panda_joint{joint}:{kind}"]
            assert got["true"] == pytest.approx(float(row[1]))
            cell = row[t.header.index(column)]
            est, err = (float(v) for v in re.match(r"([\d.]+) \(([\d.]+) %\)", cell).groups())
            assert got["estimate"] == pytest.approx(est, abs=0.005 * got["true"]), (column, row[0])
            assert 100 * got["rel_error"] == pytest.approx(err, abs=0.5), (column, row[0])
            if column == "smooth, order 1" and joint != "7":
                assert got["rel_error"] <= 0.10


@pytest.mark.slow
@pytest.mark.parametrize("label", ["smooth, order 1", "smooth, order 2", "frictionloss, order 2"])
def test_panda_noise_table(label):
    """The noise rows (0.001 rad/s on q̇, seed 0): the errors to 0.1 percentage point, the ratios to 2 %;
    the aim for filter_order 2: within 2× of the noise-free error."""
    t = table(PAGE, "plant friction, law", "‖θ̂ − θ‖/‖θ‖ at 20 s, noise-free")
    t.row(label)  # exactly one row
    cells = next(r for r in t.rows if r[0].startswith(label))  # by position: two headers read "with noise"
    full = f"{label.split(',')[0]}, concurrent, k_p = 100, k_c = 1e5, {label.split(', ')[1]}"
    clean, noisy = _panda(full), _panda(full, 1e-3)
    figures = (clean["rel_error"]["20"], noisy["rel_error"]["20"], None,
               clean["rel_error_excited"]["20"], noisy["rel_error_excited"]["20"], None)
    for k, v in enumerate(figures):
        if v is not None:
            assert v == pytest.approx(_pct(cells[1 + k]), abs=1e-3), t.header[1 + k]
    assert figures[1] / figures[0] == pytest.approx(float(cells[3]), rel=0.02)
    assert figures[4] / figures[3] == pytest.approx(float(cells[6]), rel=0.02)
    assert noisy["e_rms_last_5s"] == pytest.approx(si_value(cells[7]), rel=0.2)
    if "order 2" in label and label.startswith("smooth"):
        assert figures[1] <= 2 * figures[0] and figures[4] <= 2 * figures[3]


@pytest.mark.slow
@pytest.mark.parametrize("label", ["order 1", "order 2", "order 1, noise", "order 2, noise"])
def test_panda_pose_table(label):
    """The pose-task rows: errors to 0.1 percentage point, the largest armature/friction error to 0.5
    percentage point, the time to 10 % to 0.05 s, the position RMS to 20 %; noise-free, every parameter
    within 1 %."""
    t = table(PAGE, "pose task, law", "‖θ̂ − θ‖/‖θ‖ at 5 s")
    row = next(r for r in t.rows if r[0] == label)
    order, noise = int(label.split()[1].rstrip(",")), 1e-3 if "noise" in label else 0.0
    key = ("pose", order, noise)
    if key not in _PANDA_RUNS:
        tool = load_script("update_laws_panda")
        _PANDA_RUNS[key] = tool.run("concurrent", 20.0, 100.0, 1e5, 30, "smooth", noise, order, "pose")
    r = _PANDA_RUNS[key]
    for k, T in enumerate(("5", "10", "20")):
        assert r["rel_error"][T] == pytest.approx(_pct(row[1 + k]), abs=1e-3), T
    if row[4] == "never":
        assert r["below_10pct_from"] is None
    else:
        assert r["below_10pct_from"] == pytest.approx(si_value(row[4]), abs=0.05)
    worst = max(v["rel_error"] for v in r["extras"].values())
    assert worst == pytest.approx(_pct(row[5]), abs=5e-3)
    assert r["e_position_rms_last_5s"] == pytest.approx(si_value(row[6]), rel=0.2)
    assert r["qd_rms"][6] == pytest.approx(0.21, abs=0.005)
    if noise == 0.0:
        assert worst < 0.01
