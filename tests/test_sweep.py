"""rac sweep on Dask distributed: specs, points, the task, a real scheduler and workers, a killed
worker, resume, Ctrl-C. Short RPR runs (0.2 s at 1 kHz) keep it to seconds per point."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rac.experiments import files

if os.environ.get("CI"):  # CI installs the sweep extra (dev includes it): missing is a failure
    import distributed  # noqa: F401
    import pyarrow  # noqa: F401
else:
    pytest.importorskip("distributed")
    pytest.importorskip("pyarrow")

from rac.experiments import sweep as S  # noqa: E402

RPR = """\
duration = 0.2
rate = 1000.0
[robot]
name = "rpr"
frame = "ee"
q0 = [0.0, 1.2, 0.4]
[task]
kind = "planar"
"""


@pytest.fixture(scope="module")
def base():
    return files.parse(RPR)


def _one_line_error(fn, *args, **kw) -> str:
    with pytest.raises(S.SweepSpecError) as info:
        fn(*args, **kw)
    msg = str(info.value)
    assert "\n" not in msg
    return msg


@pytest.mark.parametrize("grids, randoms, needle", [
    (["payload"], [], "expected KEY=V1,V2"),
    (["payload="], [], "expected KEY=V1,V2"),
    (["payloads=0,1"], [], "unknown key 'payloads' (did you mean payload?)"),
    (["payload=-1,0"], [], "plant.payload: must be >= 0"),
    (["payload=0,0"], [], "repeated"),
    (["plant.kind=mujoco,ode"], [], "plant.kind: must be one of"),
    ([], ["theta_scale=U(1,0)x3"], "a < b"),
    ([], ["theta_scale=Z(0,1)x3"], "expected KEY=U(a,b)xN"),
    ([], ["theta_scale=U(0,1)x0"], "draws must be >= 1"),
    ([], ["robot.name=U(0,1)x2"], "not a number"),
    ([], ["payload=U(-1,1)x2"], "plant.payload: must be >= 0"),
    ([], ["payload=U(0,1)x2", "theta_scale=U(0,1)x3"], "one number of draws"),
    (["theta_scale=0,1"], ["theta_scale=U(0,1)x3"], "both as a grid and at random"),
    ([], ["payload_com=U(0,1)x2"], "Ball(r) draws its three numbers"),
    ([], ["payload=Ball(0.05)x2"], "plant.payload is not a key of three numbers"),
    ([], ["payload_com=Ball(0)x2"], "radius r > 0"),
    ([], ["payload_com=Ball(inf)x2"], "radius r > 0"),
    ([], ["payload_com=Ball(a)x2"], "the radius must be a number"),
    ([], ["payload_com=Ball(0.05)x0"], "draws must be >= 1"),
    (["payload_com=0,0,0.05"], [], "each grid value is one in brackets (e.g. plant.payload_com=[0,0,0],"),
    (["payload_com=[0,0],[0,0,0.05]"], [], "plant.payload_com: must be a list of 3 numbers, got [0, 0]"),
])
def test_bad_specs_are_one_line_errors(grids, randoms, needle):
    assert needle in _one_line_error(S.make_sweep, grids, randoms)


def test_bad_sweep_table_and_cli_errors(tmp_path, capsys):
    from rac.cli import main

    assert "unknown key 'grids'" in _one_line_error(S.make_sweep, table={"grids": {}})
    assert "must be a list" in _one_line_error(S.make_sweep, table={"grid": {"payload": 1}})
    exp = tmp_path / "e.toml"
    exp.write_text(RPR)
    assert main(["sweep", str(exp), "--out", str(tmp_path / "o")]) == 2
    assert "nothing to sweep" in capsys.readouterr().err
    assert main(["sweep", str(exp), "--grid", "controller.K_r_scale=1,-2", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "controller.K_r_scale: must be > 0" in err


def test_points_are_grids_times_draws_seeded(base):
    sw = S.make_sweep(["controller.K_r_scale=50,100", "payload=0,0.5,1"], ["theta_scale=U(0,1.2)x4"], seed=7)
    pts = S.points(base, sw)
    assert len(pts) == 2 * 3 * 4 == sw.size()
    draws = np.random.default_rng(7).uniform(0.0, 1.2, 4)  # drawn independently of the grid
    for i, p in enumerate(pts):
        assert p.values["controller.theta_scale"] == draws[i % 4]
        assert p.doc["controller"]["theta_scale"] == draws[i % 4]
        assert p.doc["plant"]["payload"] == p.values["plant.payload"]
    assert len({p.key for p in pts}) == len(pts)
    again = S.points(base, S.make_sweep(["controller.K_r_scale=50,100", "payload=0,0.5,1"],
                                        ["theta_scale=U(0,1.2)x4"], seed=7))
    assert [p.key for p in again] == [p.key for p in pts]
    assert S.points(base, S.make_sweep([], ["theta_scale=U(0,1.2)x4"], seed=8))[0].values != pts[0].values


def test_a_grid_of_lists_on_the_command_line(base):
    """A list key's grid values are TOML lists, split on the commas outside brackets."""
    sw = S.make_sweep(["payload_com=[0,0,0],[0,0,0.05]", "payload=0.5,1"], [])
    pts = S.points(base, sw)
    assert len(pts) == 4
    assert sorted({tuple(p.doc["plant"]["payload_com"]) for p in pts}) == [(0, 0, 0), (0, 0, 0.05)]


def test_ball_draws_are_uniform_in_the_ball_and_seeded(base):
    """payload_com=Ball(r): every draw within r of the origin, spread over the ball (the fraction
    inside r/2 near its volume share 1/8, directions centred), the same draws for the same seed,
    drawn jointly with the other random keys."""
    sw = S.make_sweep([], ["payload_com=Ball(0.05)x400", "payload=U(0,2)x400"], seed=3)
    pts = S.points(base, sw)
    c = np.array([p.values["plant.payload_com"] for p in pts])
    assert c.shape == (400, 3)
    r = np.linalg.norm(c, axis=1)
    assert r.max() <= 0.05 and r.max() > 0.048
    assert abs(np.mean(r < 0.025) - 1 / 8) < 0.05
    assert np.abs(c.mean(axis=0)).max() < 0.006  # ~ 3 std of the mean (0.05/sqrt(5*400))
    assert all(list(p.doc["plant"]["payload_com"]) == p.values["plant.payload_com"] for p in pts)
    again = S.points(base, S.make_sweep([], ["payload_com=Ball(0.05)x400", "payload=U(0,2)x400"], seed=3))
    assert [p.key for p in again] == [p.key for p in pts]
    assert len({p.key for p in pts}) == 400


@pytest.mark.parametrize("table, needle", [
    ({"cases": {}}, "must be a table of named cases"),
    ({"cases": {"a": 1}}, "cases.a: must be a table of file values"),
    ({"cases": {"a": {"controller.adaptt": False}}}, "unknown key 'controller.adaptt'"),
    ({"cases": {"a": {"payload": -1.0}}}, "plant.payload: must be >= 0"),
    ({"cases": {"a": {"payload": 1.0}}, "grid": {"payload": [0, 1]}}, "cases.a: plant.payload is also swept"),
])
def test_bad_cases_are_one_line_errors(table, needle):
    assert needle in _one_line_error(S.make_sweep, table=table)


def test_cases_are_a_grid_of_named_value_sets(base, tmp_path):
    """Each case sets its values on every draw (the same draws for every case), and its name is
    the table's ``case`` column; a case value is the same point as that value set in the file."""
    sw = S.make_sweep(table={"seed": 4, "random": {"theta_scale": "U(0,1)x2"},
                             "cases": {"paper": {}, "frozen": {"controller": {"adapt": False}},
                                       "loaded": {"plant.payload": 0.5, "plant.payload_com": [0.0, 0.1, 0.0]}}})
    assert sw.grids[0] == ("case", ("paper", "frozen", "loaded")) and sw.size() == 6
    pts = S.points(base, sw)
    assert [p.values["case"] for p in pts] == ["paper"] * 2 + ["frozen"] * 2 + ["loaded"] * 2
    assert [p.values["controller.theta_scale"] for p in pts[:2]] == [p.values["controller.theta_scale"]
                                                                     for p in pts[2:4]]
    assert [p.doc["controller"]["adapt"] for p in pts] == [True, True, False, False, True, True]
    same = files.with_values(base, payload=0.5, payload_com=(0.0, 0.1, 0.0),
                             theta_scale=pts[4].values["controller.theta_scale"])
    assert pts[4].key == files.experiment_hash(same)
    run = S.run_sweep(base, sw, tmp_path, workers=0, quiet=True)
    assert [r["case"] for r in run.rows] == ["paper"] * 2 + ["frozen"] * 2 + ["loaded"] * 2
    assert [r["case"] for r in S.read_table(tmp_path)] == [r["case"] for r in run.rows]
    assert all(r["status"] == "ok" for r in run.rows)


def test_a_point_with_the_cached_model_is_the_plain_run(base):
    """run_point (worker cache, dict in) gives the metrics run_arm gives the same config."""
    from rac.experiments.arm import run_arm

    cfg = files.with_values(base, payload=0.3, theta_scale=0.4)
    doc = files.to_document(cfg.resolved())
    first, second = S.run_point(doc), S.run_point(doc)  # the second uses the cached model
    direct = S.point_metrics(run_arm(cfg))
    assert first["status"] == second["status"] == "ok"
    for k, v in direct.items():
        if k != "wall_time_s":
            assert first[k] == second[k] == v, k


def test_a_row_says_which_backend_ran_without_a_warning(base, recwarn, monkeypatch):
    """A law the native step does not implement runs on the Python path: the row's
    controller_backend says so, and no NativeFallbackWarning reaches the worker's stderr."""
    import rac.controllers.adaptive.law as law_mod
    from rac._native import available
    from rac.errors import NativeFallbackWarning

    monkeypatch.setattr(law_mod, "_SAID", set())  # as in a fresh worker: the warning not said yet

    rows = {law: S.run_point(files.to_document(files.with_values(base, law=law, duration=0.05).resolved()))
            for law in ("gradient", "concurrent")}
    assert all(r["status"] == "ok" for r in rows.values())
    assert rows["concurrent"]["controller_backend"] == "python"
    assert rows["gradient"]["controller_backend"] == ("native" if available() else "python")
    assert not [w for w in recwarn if issubclass(w.category, NativeFallbackWarning)]
    table_row = S.row_of(S.points(base, S.make_sweep(["payload=0,1"]))[0], rows["concurrent"], ["plant.payload"])
    assert table_row["controller_backend"] == "python" and table_row["plant_backend"] in ("native", "python")


def test_failing_points_are_rows(base, tmp_path):
    sw = S.make_sweep(["task.kind=planar,pose"])  # RPR (n = 3) is not redundant for a 6-D pose task
    run = S.run_sweep(base, sw, tmp_path, workers=0)
    st = {r["task.kind"]: r for r in run.rows}
    assert st["planar"]["status"] == "ok" and st["planar"]["error"] == ""
    assert st["pose"]["status"] == "refused" and "NotRedundantError" in st["pose"]["error"]
    assert math.isnan(st["pose"]["e_rms"])
    bad = S.run_point({"robot": {"name": 42}})
    assert bad["status"] == "error" and "robot.name" in bad["error"]


def test_resume_skips_finished_points_and_interrupt_leaves_a_table(base, tmp_path):
    sw = S.make_sweep(["controller.K_r_scale=50,100"], ["theta_scale=U(0,1)x2"], seed=3)
    seen = []

    def stop_after_two(row):
        seen.append(row["point"])
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt) as info:
        S.run_sweep(base, sw, tmp_path, workers=0, on_row=stop_after_two)
    assert "2 of 4 points" in info.value.rac_note
    table = S.read_table(tmp_path)
    assert sorted(r["point"] for r in table) == sorted(seen)
    rows = {r["point"]: r for r in table}
    rows[seen[1]]["status"] = "error"  # an error point is run again
    S.write_table(list(rows.values()), tmp_path)
    rerun = []
    run = S.run_sweep(base, sw, tmp_path, workers=0, on_row=lambda r: rerun.append(r["point"]))
    assert run.skipped == 1 and run.ran == 3 and seen[0] not in rerun and seen[1] in rerun
    final = S.read_table(tmp_path)
    assert len(final) == 4 and len({r["point"] for r in final}) == 4
    assert all(r["status"] == "ok" for r in final)
    assert {r["point"]: r["point_time_s"] for r in final}[seen[0]] == rows[seen[0]]["point_time_s"]
    other = S.make_sweep(["controller.K_r_scale=60"])
    assert "another sweep" in _one_line_error(S.run_sweep, base, other, tmp_path, workers=0)


def test_cli_writes_table_summary_and_plots(tmp_path, capsys):
    from rac.cli import main

    exp = tmp_path / "e.toml"
    exp.write_text(RPR + '\n[sweep]\nseed = 4\n[sweep.grid]\npayload = [0, 0.5]\n')
    out = tmp_path / "o"
    assert main(["sweep", str(exp), "--grid", "controller.K_r_scale=60,120", "--random", "theta_scale=U(0,1)x2",
                 "--workers", "0", "--out", str(out), "--quiet"]) == 0
    assert "8 points (0 finished before, 8 run" in capsys.readouterr().out
    for name in ("results.parquet", "results.csv", "summary.md", "experiment.toml", "heatmap.png", "ecdf.png",
                 "vs_plant_payload.png", "vs_controller_K_r_scale.png", "vs_controller_theta_scale.png"):
        assert (out / name).is_file(), name
    rows = S.read_table(out)
    assert [r["index"] for r in rows] == list(range(8))
    summary = (out / "summary.md").read_text()
    for pay, kr in ((0.0, 60.0), (0.5, 120.0)):
        med = np.median([r["e_rms"] for r in rows if r["plant.payload"] == pay and r["controller.K_r_scale"] == kr])
        assert f"| {pay:.4g} | {kr:.4g} | 2 | " in summary and f"{med:.3e}" in summary
    assert main(["sweep", str(exp), "--grid", "controller.K_r_scale=60,120", "--random", "theta_scale=U(0,1)x2",
                 "--workers", "0", "--out", str(out), "--quiet"]) == 0
    assert "8 points (8 finished before, 0 run" in capsys.readouterr().out


# -- the real engine ------------------------------------------------------------------------------

def _dask_cli() -> list[str]:
    exe = Path(sys.executable).parent / "dask"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "dask"]


def _start_worker(addr: str, env: dict) -> subprocess.Popen:
    return subprocess.Popen(_dask_cli() + ["worker", addr, "--nthreads", "1", "--no-nanny", "--host", "127.0.0.1",
                                           "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


@pytest.fixture(scope="module")
def engine(tmp_path_factory):
    """A real `dask scheduler` and two `dask worker` processes on 127.0.0.1 (random ports)."""
    from distributed import Client

    sched_file = tmp_path_factory.mktemp("dask") / "scheduler.json"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    addr = None
    procs = [subprocess.Popen(_dask_cli() + ["scheduler", "--host", "127.0.0.1", "--port", "0",
                                             "--no-dashboard", "--scheduler-file", str(sched_file)],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(600):  # a hang guard, not a timing
            if sched_file.exists() and sched_file.stat().st_size:
                break
            time.sleep(0.1)
        import json

        addr = json.loads(sched_file.read_text())["address"]
        procs += [_start_worker(addr, env) for _ in range(2)]
        with Client(addr, timeout="60s") as c:
            c.wait_for_workers(2, timeout=120)
        yield addr, procs
    finally:
        try:  # the scheduler shuts its workers and itself down
            if addr:
                with Client(addr, timeout="10s") as c:
                    c.shutdown()
        except Exception:
            pass
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()


@pytest.mark.slow
def test_a_real_scheduler_gives_the_in_process_table(base, tmp_path, engine):
    addr, _ = engine
    sw = S.make_sweep(["controller.K_r_scale=50,100"], ["theta_scale=U(0,1.2)x3"], seed=11)
    local = S.run_sweep(base, sw, tmp_path / "local", workers=0)
    remote = S.run_sweep(base, sw, tmp_path / "remote", scheduler=addr)
    assert remote.scheduler == addr and remote.workers == 2
    assert [r["point"] for r in remote.rows] == [r["point"] for r in local.rows]
    for a, b in zip(local.rows, remote.rows):
        assert a["status"] == b["status"] == "ok"
        assert b["worker"].startswith("tcp://127.0.0.1:")
        for m in S.METRICS:
            if m not in ("wall_time_s", "point_time_s"):
                assert b[m] == pytest.approx(a[m], rel=1e-12, abs=1e-12, nan_ok=True), m
    on_disk = S.read_table(tmp_path / "remote")
    assert [r["point"] for r in on_disk] == [r["point"] for r in remote.rows]
    assert len({r["worker"] for r in on_disk}) == 2  # both workers ran points


@pytest.mark.slow
def test_a_killed_worker_loses_no_point(base, tmp_path, engine):
    addr, procs = engine
    victim = procs[1]
    sw = S.make_sweep(["controller.K_r_scale=40,60,80,100"], ["theta_scale=U(0,1)x2"], seed=5)

    def kill_after_first(row):
        if victim.poll() is None:
            victim.kill()  # SIGKILL mid-sweep: its task is rescheduled on the other worker
            victim.wait(timeout=20)

    run = S.run_sweep(base, sw, tmp_path, scheduler=addr, on_row=kill_after_first)
    assert victim.poll() is not None
    table = S.read_table(tmp_path)
    keys = [r["point"] for r in table]
    assert len(keys) == 8 and len(set(keys)) == 8 == len(run.rows)
    assert {p.key for p in S.points(base, sw)} == set(keys)
    assert all(r["status"] == "ok" for r in table)  # the scheduler reran the lost worker's point


# -- the example study published in docs/experiment-files.md ---------------------------------------

STUDY = Path(__file__).resolve().parents[1] / "docs" / "study"


def _study_rows() -> list[dict]:
    import csv

    with open(STUDY / "results.csv") as f:
        return list(csv.DictReader(f))


CASES = {"gradient": "gradient law", "non-adaptive": "non-adaptive", "concurrent": "concurrent learning"}


def test_the_study_table_is_the_studys_results():
    """The quantiles on the page are those of the committed results.csv (3 significant digits),
    and its prose (paired draws, payloads within their ranges, the ratios) is read from it."""
    from pages import prose_value, si_values, table

    rows = _study_rows()
    assert len(rows) == 300 and all(r["status"] == "ok" for r in rows)
    t = table("experiment-files", "case", "e_rms p10")
    by = {c: [r for r in rows if r["case"] == c] for c in CASES}
    assert [len(v) for v in by.values()] == [100, 100, 100]
    for case, label in CASES.items():
        row = t.row(label)
        e = np.percentile([float(r["e_rms"]) for r in by[case]], [10, 50, 90])
        th = np.percentile([float(r["theta_rel_error_final"]) for r in by[case]], [10, 50, 90])
        got = [si_values(row[h])[0] for h in ("e_rms p10", "e_rms p50", "e_rms p90")]
        np.testing.assert_allclose(got, e, rtol=5e-3)
        got = [float(row[h].rstrip(" %")) / 100 for h in ("θ rel err p10", "θ rel err p50", "θ rel err p90")]
        np.testing.assert_allclose(got, th, rtol=5e-3, atol=5e-6)
    # the draws: the same payload, centre of mass and s for each case (paired), within their ranges
    draws = [[(r["plant.payload"], r["plant.payload_com"], r["controller.theta_scale"]) for r in v]
             for v in by.values()]
    assert draws[0] == draws[1] == draws[2]
    com = np.array([[float(x) for x in r["plant.payload_com"].split(",")] for r in by["gradient"]])
    assert np.linalg.norm(com, axis=1).max() <= 0.05
    assert all(0 <= float(r["plant.payload"]) < 2 for r in by["gradient"])
    e = {c: np.array([float(r["e_rms"]) for r in v]) for c, v in by.items()}
    th = {c: np.array([float(r["theta_rel_error_final"]) for r in v]) for c, v in by.items()}
    said = lambda label: prose_value("experiment-files", label)  # noqa: E731
    assert np.median(e["non-adaptive"] / e["gradient"]) == pytest.approx(said("the median ratio is"), abs=0.05)
    assert np.sum(e["gradient"] < e["non-adaptive"]) == said("lowers the RMS error in")
    assert np.sum(th["concurrent"] < 0.01) == said("within 1 % of θ in")
    assert 100 * th["concurrent"].max() == pytest.approx(said("of the 100 draws ("), abs=0.005)
    assert np.all(e["concurrent"] < e["gradient"])  # "tracks better than the gradient law in each draw"
    # the timing paragraph: the median wall time of a point's simulation, per law
    wall = {c: np.median([float(r["wall_time_s"]) for r in v]) for c, v in by.items()}
    assert wall["gradient"] == pytest.approx(said("A point's simulation took"), rel=0.02)
    assert wall["concurrent"] == pytest.approx(said("(gradient law, native step) and"), rel=0.02)
    over = np.mean([float(r["point_time_s"]) - float(r["wall_time_s"]) for r in rows])
    assert over == pytest.approx(said("points, with"), abs=0.0005)
    # the sweep's own count and the reduction of the parameter error by the gradient law
    summary = (STUDY / "summary.md").read_text()
    assert f"workers in {said('count was')} s; mean set-up overhead per point {said('points, with')} s" in summary
    red = 1 - np.median(th["gradient"]) / np.median(th["non-adaptive"])
    assert 0.2 < red < 0.3  # "only a quarter of the parameter error"


@pytest.mark.slow
def test_the_study_reruns(tmp_path):
    """Two points of the committed study (a gradient and a concurrent-learning one), rerun from
    examples/study_payloads.toml, give its rows."""
    root = Path(__file__).resolve().parents[1]
    exp = root / "examples" / "study_payloads.toml"
    base = files.load(exp)
    table = files.tomllib.loads(exp.read_text())["sweep"]
    pts = S.points(base, S.make_sweep(table=table))
    rows = {r["point"]: r for r in _study_rows()}
    assert {p.key for p in pts} == set(rows)
    for p in (pts[3], pts[250]):
        got, want = S.run_point(p.doc), rows[p.key]
        assert got["status"] == want["status"] == "ok"
        for m in ("e_rms", "e_max", "tau_max", "theta_error_final", "theta_rel_error_final"):
            assert got[m] == pytest.approx(float(want[m]), rel=1e-6), m
