"""Interrupted work: Ctrl-C stops cleanly (one line, exit 130), keeps what was computed marked
incomplete, and never leaves a half-written file; progress is shown only on a terminal."""

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rac.cli import main
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.progress import Progress
from rac.sim import SimulationResult, simulate, simulate_sampled

ROOT = Path(__file__).resolve().parent.parent


def _interrupt_at(t_stop):
    def on_sample(t, sample):
        if t >= t_stop:
            raise KeyboardInterrupt
    return on_sample


@pytest.mark.parametrize("driver", [simulate, simulate_sampled])
def test_interrupted_simulation_keeps_its_partial_result(driver):
    ctrl, plant, q0 = build_adaptive(PaperConfig())
    kw = {} if driver is simulate else {"dt": 1e-4}
    with pytest.raises(KeyboardInterrupt) as info:
        driver(ctrl, plant, q0, duration=1.0, on_sample=_interrupt_at(0.05), **kw)
    part = info.value.partial
    assert part.info["complete"] is False and "interrupted" in part.info["reason"]
    assert part.t[-1] == pytest.approx(0.05, abs=2e-4) and len(part.q) == len(part.t)


def test_cli_ctrl_c_is_one_line_and_130(tmp_path, capsys, monkeypatch):
    import rac.experiments.paper as paper_mod

    real = paper_mod.run_adaptive
    monkeypatch.setattr(paper_mod, "run_adaptive", lambda cfg, on_sample=None: real(cfg, _interrupt_at(0.02)))
    out = tmp_path / "o"
    assert main(["reproduce", "--out", str(out), "--only", "adaptive", "--duration", "1"]) == 130
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert (len(lines) == 1 and lines[0].startswith("rac: interrupted; what it computed is in")
            and "Traceback" not in err)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["complete"] is False and "interrupted" in metrics["reason"]
    assert SimulationResult.load(out / "adaptive.npz").info["complete"] is False


def test_sigint_to_reproduce_leaves_a_directory_marked_incomplete(tmp_path):
    """A real Ctrl-C (SIGINT to the process) in the middle of a 30 s run of the paper's experiment.

    The run takes the Python step (RAC_BACKEND=python: real-time factor ~1-4 on this machine, so
    the run lasts 8 s or more) so that it is still running when the signal arrives: with the native
    step (real-time factor up to ~20) a 30 s run could finish within the 2 s this test waits. A
    longer run is no remedy: past ~18 s the paper's growing w_t makes LSODA's step collapse and the
    stall guard stops the run by itself."""
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT), RAC_BACKEND="python")
    p = subprocess.Popen([sys.executable, "-m", "rac.cli", "reproduce", "--out", str(out), "--only", "adaptive",
                          "--duration", "30"], cwd=ROOT, env=env,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    # the output directory appears when the run starts (run.json is written only at its end)
    while not out.is_dir() and time.monotonic() < deadline and p.poll() is None:
        time.sleep(0.05)
    time.sleep(2.0)  # inside the run (30 s simulated take > 8 s on the Python step)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 130, stderr
    assert stderr.strip().splitlines()[-1].startswith("rac: interrupted; what it computed is in")
    assert "Traceback" not in stderr
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["complete"] is False and "interrupted" in manifest["reason"]
    assert sorted(manifest["files"]) == ["adaptive.npz", "metrics.json"]
    metrics = json.loads((out / "metrics.json").read_text())  # complete JSON, not half a file
    assert metrics["complete"] is False
    res = SimulationResult.load(out / "adaptive.npz")
    assert res.info["complete"] is False and 0 < res.t[-1] < 30.0
    assert metrics["experiments"]["adaptive"]["e_max"] > 0
    assert [f.name for f in out.iterdir() if f.name.endswith(".tmp")] == []


def test_progress_only_on_a_terminal():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty, pipe = Tty(), io.StringIO()
    for stream in (tty, pipe):
        with Progress("paper run", 10.0, stream=stream, interval=0.0) as pr:
            pr(2.5, None)
    shown = tty.getvalue()
    assert "paper run: t = 2.500 / 10 s simulated (25%)" in shown and "s elapsed" in shown
    assert shown.endswith("\r")  # the line is erased at the end
    assert pipe.getvalue() == ""  # not a terminal: nothing
    quiet = Tty()
    Progress("x", 1.0, stream=quiet, enabled=False)(0.5, None)
    assert quiet.getvalue() == ""  # --quiet


def test_progress_is_throttled():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    s = Tty()
    pr = Progress("run", 1.0, stream=s, interval=3600.0)
    for k in range(1000):
        pr(k * 1e-3, None)
    assert s.getvalue().count("\r") == 1


@pytest.mark.parametrize("fault, status", [("interrupt", 130), ("diverged", 3)])
def test_cli_simulate_keeps_the_partial_run(tmp_path, capsys, monkeypatch, fault, status):
    """`rac simulate --out` writes what a diverged or interrupted run computed, marked incomplete."""
    import rac.sim
    from rac.errors import SimulationDivergedError

    real = rac.sim.simulate

    def failing(ctrl, plant, q0, **kw):
        if fault == "interrupt":
            return real(ctrl, plant, q0, **{**kw, "on_sample": _interrupt_at(0.05)})
        try:
            real(ctrl, plant, q0, **{**kw, "on_sample": _interrupt_at(0.05)})
        except KeyboardInterrupt as exc:
            raise SimulationDivergedError(0.05, "a test divergence", partial=exc.partial) from None

    monkeypatch.setattr(rac.sim, "simulate", failing)
    out = tmp_path / "run"  # --out is a directory: run.npz and metrics.json
    assert main(["simulate", "rpr", "--frame", "ee", "--task", "planar", "--out", str(out)]) == status
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and f"wrote what it computed to {out}" in lines[0]
    res = SimulationResult.load(out / "run.npz")
    assert res.info["complete"] is False and res.t[-1] == pytest.approx(0.05, abs=2e-3)
