"""The meshcat server never outlives rac: real signals sent to a real ``rac view`` process.

After SIGTERM, SIGHUP, SIGINT (rac catches them) and SIGKILL (it cannot: the server's
parent-death check ends it), the server process is gone and its ports are closed.
"""

import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from rac.experiments.paper import PaperConfig, build_adaptive
from rac.sim import simulate
from rac.viz.server import free_port

pytestmark = [pytest.mark.filterwarnings("ignore:zmq.eventloop.ioloop is deprecated:DeprecationWarning"),
              pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc"),
              pytest.mark.slow]  # each starts a real rac view (seconds)

#: hang guards only (s): the machine may be slow, nothing here measures time
START, STOP = 180.0, 30.0


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    cfg = PaperConfig(duration=0.2)
    ctrl, plant, q0 = build_adaptive(cfg)
    return str(simulate(ctrl, plant, q0, duration=0.2).save(tmp_path_factory.mktemp("sig") / "run.npz"))


def _children(pid: int) -> set[int]:
    kids = set()
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{tid}/children") as f:
                kids |= {int(x) for x in f.read().split()}
    except FileNotFoundError:
        pass
    return kids


def _alive(pid: int) -> bool:
    """True while the process exists and is not a zombie (a zombie holds no socket)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False


def _listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(2.0)
        return s.connect_ex(("127.0.0.1", port)) == 0


def _wait(cond, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.1)
    return cond()


def _start_view(run_file: str):
    """``rac view RUN --port P`` as a real process; returns (process, port, server pid) once it serves."""
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "rac.cli", "view", run_file, "--port", str(port)],
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + START
    lines = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line and proc.poll() is not None:
            break
        lines.append(line)
        if "Ctrl-C to stop" in line:
            break
    if not any("Ctrl-C to stop" in x for x in lines):
        proc.kill()
        pytest.fail(f"rac view did not start: {''.join(lines)} {proc.stderr.read()}")
    kids = _children(proc.pid)
    assert len(kids) == 1, kids  # the meshcat server
    assert _listening(port)
    return proc, port, kids.pop()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT], ids=["TERM", "HUP", "INT"])
def test_a_caught_signal_stops_the_server(run_file, sig):
    proc, port, server = _start_view(run_file)
    try:
        proc.send_signal(sig)
        code = proc.wait(timeout=STOP)
        # SIGTERM/SIGHUP: rac closed the server and exits 128 + signum (rac.cli.main.Terminated, the
        # status a shell shows for a process the signal ended); SIGINT: a clean stop of the viewer
        assert code == (0 if sig == signal.SIGINT else 128 + sig), proc.stderr.read()
        assert not _alive(server), f"the meshcat server {server} outlived rac"
        assert not _listening(port)
    finally:
        if proc.poll() is None:
            proc.kill()
        if _alive(server):
            os.kill(server, signal.SIGKILL)


def test_the_server_ends_when_rac_is_killed(run_file):
    """SIGKILL cannot be caught: the server notices its parent's death itself."""
    proc, port, server = _start_view(run_file)
    try:
        proc.kill()
        proc.wait(timeout=STOP)
        assert _wait(lambda: not _alive(server), STOP), f"the meshcat server {server} outlived rac"
        assert _wait(lambda: not _listening(port), STOP)
    finally:
        if _alive(server):
            os.kill(server, signal.SIGKILL)


def test_the_parent_poll_alone_ends_the_server():
    """Without the Linux parent-death signal (other systems, a server started off the main
    thread) the server's poll of its parent pid ends it."""
    zmq_port, web_port = free_port(), free_port()
    code = (
        "import os, subprocess, sys, time\n"
        f"p = subprocess.Popen([sys.executable, '-m', 'rac.viz._server_main', '--zmq-port', '{zmq_port}',"
        f" '--web-port', '{web_port}', '--parent-pid', str(os.getpid())], stdout=subprocess.PIPE)\n"
        "print(p.pid, p.stdout.readline().decode().strip(), p.stdout.readline().decode().strip(), flush=True)\n"
        "time.sleep(600)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    server = None
    try:
        first = parent.stdout.readline().split()
        server = int(first[0])
        assert first[2].startswith("web_url=") and _listening(web_port)
        parent.kill()
        parent.wait(timeout=STOP)
        assert _wait(lambda: not _alive(server), STOP)
        assert not _listening(web_port)
    finally:
        if parent.poll() is None:
            parent.kill()
        if server is not None and _alive(server):
            os.kill(server, signal.SIGKILL)
