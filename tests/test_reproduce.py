"""`rac reproduce`: all of section 6 on a short run (--quick), the figures, the report, metrics.json's blocks."""

import json
import re
import sys

import numpy as np
import pytest
from pages import si_value, si_values, table, value_after

from rac.cli import main
from rac.experiments import report as report_mod
from rac.experiments.section6 import EXPERIMENTS

RUN_KEYS = {"e_max", "e_final", "e_rms_last_5s", "r1_final", "q_final_paper", "theta_hat_final", "theta_true",
            "theta_hat_norm_max", "tau_max", "lyapunov_initial", "lyapunov_final", "lyapunov_increase_max",
            "joint_limit_violations", "wall_time_s", "integrator_steps", "e_rms_window_s", "limit_excursions",
            "limits"}
FIGURES = ["fig02", "fig03", "fig04", "fig05", "fig06", "fig07", "fig08", "fig09", "fig10", "fig11", "fig12",
           "fig13a", "fig13b", "fig13c", "fig14"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("section6")
    assert main(["reproduce", "--out", str(out), "--quick"]) == 0
    return out, json.loads((out / "metrics.json").read_text())


@pytest.mark.slow
def test_every_experiment_has_its_block(quick):
    out, m = quick
    assert m["format"] == "rac.metrics/2" and m["quick"] is True
    ex = m["experiments"]
    for name in ("adaptive", "nonadaptive", "ns_p5", "ns_p200", "ns_p5_printed", "ns_p200_printed",
                 "adaptive_no_sigma"):
        assert RUN_KEYS <= set(ex[name]), name
        assert "gains" in ex[name]
        assert (out / f"{name}.npz").is_file()
    assert ex["ns_p5"]["gains"]["P"] == 5.0 and ex["ns_p200"]["gains"]["P"] == 200.0
    assert ex["ns_p5_printed"]["gains"]["lambda_s"] == 50.0 and ex["ns_p5"]["gains"]["lambda_s"] == 5.0
    assert ex["nonadaptive"]["gains"]["w_t"] == 1.0 and ex["nonadaptive"]["theta_hat_final"] == [1.0] * 5
    # the printed sign of x_r diverges, and the divergence is a result with its time and reason
    assert 0 < ex["ns_printed_sign"]["diverged"]["t"] < 3.0 and ex["ns_printed_sign"]["diverged"]["reason"]
    z = m["zero_dynamics"]
    assert z["h_center"] == 0.6 and set(z["by_h_center"]) == {"0.6", "0.8"}
    for e in z["equilibria"]:
        assert set(e["q"]) == {"r1", "phi1", "phi2"} and isinstance(e["stable"], bool)
        assert e["v_s_abs"] < 1e-9 and e["simulated_stable"] is e["stable"]
    assert z["residual_max"] < 1e-8
    with np.load(out / "zero_dynamics.npz") as d:
        assert d["s"].shape[0] == d["q"].shape[0] and d["q"].shape[1] == 3


@pytest.mark.slow
def test_tracking_error_ordering_and_nonadaptive_steady_error(quick):
    """On a 2 s run already: ours < Niemeyer–Slotine P = 200I < P = 5I, and the non-adaptive error stays."""
    _, m = quick
    ex = m["experiments"]
    last = {k: ex[k]["e_rms_per_s"][-1] for k in ("adaptive", "ns_p200", "ns_p5", "nonadaptive",
                                                   "nonadaptive_true_theta")}
    assert last["adaptive"] < last["ns_p200"] < last["ns_p5"]
    assert last["nonadaptive"] > 1e-3                       # millimetres, not converging to zero
    assert last["nonadaptive_true_theta"] < 0.1 * last["nonadaptive"]  # with the true θ it dies out


@pytest.mark.slow
def test_figures_are_valid_non_blank_pngs(quick):
    import matplotlib.image as mpimg

    out, m = quick
    names = m["figures"]["files"]
    for prefix in FIGURES:
        match = [n for n in names if n.startswith(prefix + "_")]
        assert len(match) == 1, prefix
        f = out / match[0]
        assert f.read_bytes()[:8] == PNG_MAGIC
        img = mpimg.imread(f)
        assert img.shape[0] > 100 and img.shape[1] > 100
        assert img[..., :3].std() > 0.05  # not a blank canvas


@pytest.mark.slow
def test_report_has_a_row_for_every_claim(quick):
    out, _ = quick
    text = (out / "report.md").read_text()
    claims = text.split("## Claims", 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in claims.splitlines() if ln.startswith("| ") and ln[2].isdigit()]
    assert len(rows) >= 25
    joined = "\n".join(rows)
    for needle in ("A1–A3", "r1 ≈ 0.6", "non-adaptive law (θ̂ = (1,1,1,1,1), w_t = 1): a steady-state",
                   "P = 5I", "bounded and does not converge", "P = 200I", "converge to zero, slowly",
                   "closer to their actual values", "tend to zero", "never reaches", "remain bounded",
                   "almost immediately", "joint positions remain bounded", "ours < Niemeyer–Slotine",
                   "much larger gains", "without the σ term", "holds the prismatic joint"):
        assert needle in joined, needle
    for row in rows:
        assert any(f"**{v}**" in row for v in ("agrees", "partly", "disagrees", "not run")), row
    assert "Quick run" in text
    errata = text.split("## Errata", 1)[1]
    assert errata.count("*Check:*") == len(report_mod.ERRATA) >= 9
    for f in (out / "report.md").parent.glob("fig*.png"):
        assert f"]({f.name})" in text


def test_lap_to_lap_claims_compare_seconds_one_lap_apart(quick):
    """The lap-to-lap ratio divides the last second's RMS by the one 5 s (a lap) earlier; a run too
    short for that (--quick: 2 s) is not judged on it ("not run" with the reason), never compared
    with its first second."""
    per = [0.1 * (k + 1) for k in range(10)]  # a 10 s run: seconds 0..9
    assert report_mod._trend({"e_rms_per_s": per}) == pytest.approx(per[9] / per[4], rel=1e-15)
    assert report_mod._trend({"e_rms_per_s": per[:2]}) is None
    assert report_mod._trend({"e_rms_per_s": per[:6]}) == pytest.approx(per[5] / per[0], rel=1e-15)
    # a run that diverged before a lap is over disagrees; it is not "not run"
    assert report_mod._lap_verdict(True, {"e_rms_per_s": per[:3], "diverged": "at t = 3.2 s"}, None) == "disagrees"
    assert report_mod._lap_verdict(True, {"e_rms_per_s": per[:2]}, None) == "not run"
    out, _ = quick
    claims = (out / "report.md").read_text().split("## Claims", 1)[1].split("\n## ", 1)[0]
    for needle in ("non-adaptive law (θ̂ = (1,1,1,1,1), w_t = 1): a steady-state", "converge to zero, slowly"):
        rows = [ln for ln in claims.splitlines() if needle in ln]
        assert rows and all("**not run**" in r and "shorter than a lap" in r for r in rows), needle


@pytest.mark.slow
def test_quick_run_states_its_real_rms_window(quick):
    """--quick runs last 2 s: e_rms_last_5s covers those 2 s (checked against the saved samples), the
    block says so (e_rms_window_s) and the report speaks of the last 2 s, never of 5 s."""
    from rac.sim import SimulationResult

    out, m = quick
    for name in ("adaptive", "nonadaptive", "ns_p5"):
        blk = m["experiments"][name]
        assert blk["e_rms_window_s"] == pytest.approx(2.0, abs=1e-9)
        res = SimulationResult.load(out / f"{name}.npz")
        en = np.linalg.norm(res.e, axis=1)
        assert blk["e_rms_last_5s"] == pytest.approx(np.sqrt(np.mean(en**2)), rel=1e-12)  # every sample
    text = (out / "report.md").read_text()
    assert "over the last 2 s" in text and "last 5 s" not in text


def test_summary_and_metrics_name_the_rms_window(tmp_path, capsys):
    """A 6 s run: RMS over t ≥ 1 s (the last 5 s); a 1 s run: over all of it. The summary line says which."""
    from rac.experiments.metrics import rms_window_s
    from rac.sim import SimulationResult

    for duration, window in ((6.0, 5.0), (1.0, 1.0)):
        out = tmp_path / f"d{duration:g}"
        assert main(["reproduce", "--out", str(out), "--only", "nonadaptive", "--duration", str(duration),
                     "--no-figures"]) == 0
        line = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("nonadaptive ")][0]
        blk = json.loads((out / "metrics.json").read_text())["experiments"]["nonadaptive"]
        assert f"RMS |e| last {window:g} s = {blk['e_rms_last_5s']:.3g} m" in line
        assert blk["e_rms_window_s"] == pytest.approx(window, abs=1e-9) == rms_window_s(blk)
        res = SimulationResult.load(out / "nonadaptive.npz")
        en = np.linalg.norm(res.e, axis=1)[res.t >= duration - window - 1e-9]
        assert blk["e_rms_last_5s"] == pytest.approx(np.sqrt(np.mean(en**2)), rel=1e-12)
    # a block written before e_rms_window_s existed: the window follows from the run's length
    assert rms_window_s({"t_final": 2.0}) == 2.0 and rms_window_s({"duration": 10.0}) == 5.0


def test_run_blocks_carry_the_per_joint_limits(tmp_path):
    """Each run's metrics have the per-joint ``limits`` block of rac simulate's (position, velocity,
    effort): here Niemeyer–Slotine's f = ½qᵀq pulls r1 below its lower limit 0 within 2 s; the
    figures agree with the saved joint samples and with ``limit_excursions``."""
    from dataclasses import replace

    from rac.experiments.paper import PaperConfig
    from rac.experiments.section6 import reproduce_all
    from rac.sim import SimulationResult

    reproduce_all(tmp_path, replace(PaperConfig(), duration=2.0), only=["ns_p5"], figures=False, report=False)
    blk = json.loads((tmp_path / "metrics.json").read_text())["experiments"]["ns_p5"]
    lim = blk["limits"]
    assert set(lim) >= {"position", "velocity", "effort"}
    for key in ("position", "velocity", "effort"):
        assert all(len(lim[key][f]) == 3 for f in ("fraction", "first_t", "max_excess", "entries"))
    res = SimulationResult.load(tmp_path / "ns_p5.npz")
    r1 = res.q[:, 1]  # model order (phi1, r1, phi2); the RPR URDF's r1 range is [0, 1] m
    below = r1 < 0.0
    assert below.any() and lim["position"]["lower"][1] == 0.0 and lim["position"]["upper"][1] == 1.0
    assert lim["position"]["fraction"] == pytest.approx([0.0, below.mean(), 0.0])
    assert lim["position"]["first_t"][1] == pytest.approx(res.t[np.argmax(below)])
    assert lim["position"]["max_excess"][1] == pytest.approx(-r1.min())
    assert lim["position"]["entries"] == [0, 1, 0]
    assert blk["limit_excursions"]["position"]["joints"] == {"r1": int(below.sum())}
    assert lim["effort"]["enforced"] is False and max(lim["effort"]["fraction"]) == 0.0


def test_without_matplotlib_metrics_and_report_are_still_written(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "rac.viz.figures", None)
    out = tmp_path / "nompl"
    assert main(["reproduce", "--out", str(out), "--only", "adaptive", "--duration", "0.2"]) == 0
    err = capsys.readouterr().err
    assert "figures skipped" in err and "rac[plots]" in err
    m = json.loads((out / "metrics.json").read_text())
    assert "skipped" in m["figures"] and not list(out.glob("*.png"))
    assert "Figures skipped" in (out / "report.md").read_text()


def test_no_progress_off_a_terminal_and_unknown_experiment(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path / "p"), "--only", "nonadaptive", "--duration", "0.2",
                 "--no-figures"]) == 0
    err = capsys.readouterr().err
    assert "[1/1]" not in err and "simulated" not in err  # progress is for a terminal only (see the live test)
    assert main(["reproduce", "--out", str(tmp_path / "u"), "--only", "no_such_run"]) == 2
    err = capsys.readouterr().err
    assert "no_such_run" in err and all(name in err for name in EXPERIMENTS)


def _finds(claim: str) -> str:
    """The "rac" cell of docs/section6.md's "What it finds" row starting with ``claim``."""
    return table("section6", "claim of section 6", "rac", "verdict").cell(claim, "rac")


def _ns(run: str, column: str) -> str:
    """A cell of docs/section6.md's table of the Niemeyer–Slotine runs."""
    return table("section6", "run", "λ_s", "max |τ|").cell(f"`{run}`", column)


@pytest.mark.slow
def test_the_numbers_the_docs_publish(tmp_path):
    """docs/section6.md, "What it finds" and the Niemeyer–Slotine runs: the full-length baselines
    and the zero dynamics, each figure read from its table cell, with the tolerances below."""
    from rac.experiments.section6 import reproduce_all

    m = reproduce_all(tmp_path, only=["zero_dynamics", "nonadaptive", "nonadaptive_true_theta", "ns_p5", "ns_p200",
                                      "ns_p5_printed", "ns_p200_printed", "ns_printed_sign"],
                      figures=False, report=False, save_results=False)
    ex = m["experiments"]
    # the Niemeyer–Slotine runs: first torques, the printed sign's divergence, r1 leaving its range
    # the peaks the page gives are the resolved ones (tau_peak: dense output between the 1 ms samples),
    # "<peak> at t = <time>": both numbers read from the cell
    for run, rel in (("ns_p5_printed", 0.02), ("ns_p200_printed", 0.03), ("ns_p5", 0.02), ("ns_p200", 0.02)):
        cell = _ns(run, "max |τ|")
        peak, t_peak = si_values(cell)
        assert ex[run]["tau_peak"]["value"] == pytest.approx(peak, rel=rel), run
        assert ex[run]["tau_peak"]["t"] == pytest.approx(t_peak, abs=0.02e-3), run
        assert ex[run]["tau_max"] <= ex[run]["tau_peak"]["value"] * (1 + 1e-9), run  # the grid cannot exceed it
    assert ex["ns_printed_sign"]["diverged"]["t"] == pytest.approx(
        value_after(_ns("ns_printed_sign", "max |τ|"), "diverges at t ="), abs=0.05)
    for run in ("ns_p5", "ns_p200", "ns_p5_printed", "ns_p200_printed"):
        assert ex[run]["r1_min"] == pytest.approx(si_value(_ns(run, "lowest r1")), abs=0.01), run
        assert ex[run]["joint_limit_violations"] > 0  # "leaves its range in every comparison run"
    # What it finds
    cell = _finds("non-adaptive law")
    assert ex["nonadaptive"]["e_rms_last_5s"] == pytest.approx(value_after(cell, "5–10 s ="), rel=0.05)
    assert ex["nonadaptive_true_theta"]["e_rms_last_5s"] < 5 * value_after(cell, "about")  # about 1e-8 m
    cell = _finds("Niemeyer–Slotine, P = 5I")
    assert ex["ns_p5"]["e_rms_last_5s"] == pytest.approx(value_after(cell, "5–10 s ="), rel=0.05)
    per = np.array(ex["ns_p5"]["e_rms_per_s"])  # "as over 1–5 s"
    assert np.sqrt(np.mean(per[1:5] ** 2)) == pytest.approx(np.sqrt(np.mean(per[5:] ** 2)), rel=0.1)
    assert ex["ns_p5"]["theta_error_final"] == pytest.approx(value_after(cell, "‖â − a‖ ="), abs=0.1)
    cell = _finds("Niemeyer–Slotine, P = 200I")
    assert ex["ns_p200"]["e_rms_last_5s"] == pytest.approx(si_values(cell)[0], rel=0.05)
    assert ex["ns_p200"]["theta_error_final"] == pytest.approx(value_after(cell, "‖â − a‖ ="), abs=0.1)
    cell = _finds("attractive equilibria")
    centred, printed = cell.split("with the printed 0.8")
    said = centred.split("attractive at")[1].split("repelling")[0]
    # "(r1, φ1, φ2) = (0.5723, 1.009, −1.516) (A3 ...), (0.5727, −0.551, 1.516) (A2), and at r1 = 0.671"
    triples = [tuple(float(x.replace("−", "-")) for x in t)
               for t in re.findall(r"\(([−\-]?[\d.]+), ([−\-]?[\d.]+), ([−\-]?[\d.]+)\)", said)]
    assert len(triples) >= 2, said
    attractive = sorted([t[0] for t in triples] + [value_after(said, "at r1 =")])  # 0.5723 ... 0.671
    repelling = si_values(centred.split("repelling at")[1])  # 0.252 and 1.451
    z = m["zero_dynamics"]
    stable = [e["q"] for e in z["equilibria"] if e["stable"]]
    for t in triples:  # each equilibrium the page names in full is one the analysis found attractive
        assert any(all(abs(q[j] - v) <= 2e-3 for j, v in zip(("r1", "phi1", "phi2"), t)) for q in stable), t
    att = sorted(round(q["r1"], 3) for q in stable)
    rep = sorted(round(e["q"]["r1"], 3) for e in z["equilibria"] if not e["stable"])
    assert att[0] == pytest.approx(attractive[0], abs=2e-3) and att[-1] == pytest.approx(attractive[-1], abs=2e-3)
    assert rep[0] == pytest.approx(repelling[0], abs=2e-3) and rep[-1] == pytest.approx(repelling[1], abs=2e-3)
    assert z["flow_from_q0"]["q_final"]["r1"] == pytest.approx(triples[0][0], abs=2e-3)  # "where the flow settles"
    assert z["by_h_center"]["0.8"]["flow_from_q0"]["q_final"]["r1"] == pytest.approx(
        value_after(printed, "settles at r1 ="), abs=2e-3)


def test_committed_report_stands_on_its_own():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text()
    assert "docs/reproduction.md" in readme and "../shared" not in readme  # linked, and self-contained
    assert "reproduction.md" in (root / "mkdocs.yml").read_text()  # a page of the site
    doc = (root / "docs" / "reproduction.md").read_text()
    assert "Quick run" not in doc and "## Errata" in doc
    links = [ln.split("](", 1)[1].rstrip(")") for ln in doc.splitlines() if ln.startswith("![")]
    assert len(links) == len(FIGURES)
    for link in links:
        f = root / "docs" / link
        assert f.is_file() and f.read_bytes()[:8] == PNG_MAGIC and f.stat().st_size < 100_000


def test_live_progress_reports_simulated_time(tmp_path, monkeypatch):
    """Each experiment gets a start and an end line; on a terminal the simulated time is shown as it runs."""
    import io

    from rac.experiments.paper import PaperConfig
    from rac.experiments.section6 import reproduce_all

    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty = Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    monkeypatch.setattr("rac.progress.time.monotonic", iter(np.arange(0.0, 1e4, 1.0)).__next__)  # always redraw
    lines, samples = [], []
    reproduce_all(tmp_path, PaperConfig(duration=0.5), only=["ns_p5"], figures=False, report=False,
                  save_results=False, say=lines.append, live=True, on_sample=lambda t, s: samples.append(t))
    assert lines[0].startswith("[1/1] ns_p5") and "done in" in lines[-1]
    assert "[1/1] ns_p5: t = 0.500 / 0.5 s simulated (100%)" in tty.getvalue()
    assert len(samples) == 501



def test_every_check_the_errata_cite_exists():
    """The report's errata name tests as their checks: each named test must exist in that file."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    cited = 0
    for _, _, _, check in report_mod.ERRATA:
        current = None
        for m in re.finditer(r"`(tests/\w+\.py)::(\w+)`|`(test_\w+)`", check):
            if m.group(1):
                current = (root / m.group(1)).read_text()
                name = m.group(2)
            else:
                name = m.group(3)
            assert current is not None and f"def {name}(" in current, (check, name)
            cited += 1
    assert cited >= 10


@pytest.mark.slow
def test_publish_copies_the_report_and_figures_for_docs(quick, tmp_path):
    out, m = quick
    page = report_mod.publish(out, tmp_path / "docs")
    assert page == tmp_path / "docs" / "reproduction.md"
    text = page.read_text()
    for name in m["figures"]["files"]:
        assert f"](figures/{name})" in text
        assert (tmp_path / "docs" / "figures" / name).read_bytes() == (out / name).read_bytes()
