"""rac stops on SIGTERM and SIGHUP as it does on Ctrl-C: partial results kept and marked incomplete, one line,
exit status 128 + the signal (issue 19). Real signals to a real process."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("sig, status, name", [(signal.SIGTERM, 143, "SIGTERM"), (signal.SIGHUP, 129, "SIGHUP")])
def test_sigterm_and_sighup_keep_partial_results_marked_incomplete(tmp_path, sig, status, name):
    """As tests/test_errors_interrupt.py's SIGINT test: a 30 s run of the paper's experiment on the Python
    step, signalled 2 s into the run."""
    out = tmp_path / "run"
    env = dict(os.environ, RAC_BACKEND="python")
    p = subprocess.Popen([sys.executable, "-m", "rac.cli", "reproduce", "--out", str(out), "--only", "adaptive",
                          "--duration", "30"], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    deadline = time.monotonic() + 120
    while not out.is_dir() and time.monotonic() < deadline and p.poll() is None:
        time.sleep(0.05)
    time.sleep(2.0)
    p.send_signal(sig)
    _, stderr = p.communicate(timeout=120)
    assert p.returncode == status, stderr
    last = stderr.strip().splitlines()[-1]
    assert last.startswith(f"rac: terminated ({name}); what it computed is in"), stderr
    assert "Traceback" not in stderr
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["complete"] is False
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["complete"] is False and metrics["experiments"]["adaptive"]["e_max"] > 0
    assert [f.name for f in out.iterdir() if f.name.endswith(".tmp")] == []


def test_handlers_are_restored_after_a_command(monkeypatch):
    from rac.cli import main

    before = signal.getsignal(signal.SIGTERM)
    assert main(["info", "rpr"]) == 0
    assert signal.getsignal(signal.SIGTERM) is before
