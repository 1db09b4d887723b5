"""A meshcat server that rac starts, owns and always stops.

meshcat's own ``Visualizer()`` starts its server on the first free ports from
6000 (ZMQ) and 7000 (web), serves the page on every interface and can leave the
process running after ``close()``. :class:`MeshcatServer` instead runs the same
server (meshcat's ``ZMQWebSocketBridge``) as a child process of its own
(:mod:`rac.viz._server_main`) with

* ports chosen by the operating system (or given), both bound to ``host``
  (``127.0.0.1`` unless asked otherwise);
* a count of the commands it received and of the messages it forwarded to
  browsers (``stats()``), which is how the tests count streamed frames;
* :meth:`close` (also on garbage collection and at interpreter exit) that
  terminates the process and waits for it;
* no orphans: SIGTERM and SIGHUP to this process close every server first (then the
  signal takes its course: the handler that was there, or the default, which ends the
  process), SIGINT is Python's KeyboardInterrupt (commands close their viewer), and the
  server process ends by itself when this process dies in any other way (SIGKILL, a
  crash): Linux's parent-death signal, and a poll of its parent pid elsewhere
  (:func:`rac.viz._server_main.die_with_parent`).
"""

from __future__ import annotations

import atexit
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import weakref

from ..errors import ViewerError, ViewerUnavailableError

#: seconds to wait for the server to print its URLs
START_TIMEOUT = 20.0


def require_meshcat():
    """Import and return the ``meshcat`` package, or raise ViewerUnavailableError saying how to install it."""
    try:
        import warnings

        import zmq  # noqa: F401

        with warnings.catch_warnings():  # meshcat 0.3.2 imports zmq.eventloop.ioloop (deprecated)
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat  # noqa: F401
            import meshcat.geometry  # noqa: F401
            import meshcat.visualizer  # noqa: F401
    except ImportError as exc:
        raise ViewerUnavailableError(
            f"the viewer needs meshcat ({exc.name or exc} is missing): pip install 'rac[viewer]'") from exc
    return meshcat


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` that was free a moment ago (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


_LIVE: "weakref.WeakSet[MeshcatServer]" = weakref.WeakSet()
_PREVIOUS: dict = {}  # signal number -> the handler rac's replaced


def _on_signal(signum, frame) -> None:
    """SIGTERM/SIGHUP: stop every server, then let the signal do what it did before rac."""
    _close_all()
    previous = _PREVIOUS.get(signum, signal.SIG_DFL)
    if callable(previous):
        previous(signum, frame)
        return
    if previous == signal.SIG_IGN:
        return
    signal.signal(signum, signal.SIG_DFL)  # the default: the process ends by this signal
    os.kill(os.getpid(), signum)


def _install_signal_handlers() -> None:
    """Once, from the main thread: SIGTERM and SIGHUP close the servers before anything else."""
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in (getattr(signal, "SIGTERM", None), getattr(signal, "SIGHUP", None)):
        if sig is None or signal.getsignal(sig) is _on_signal:
            continue
        try:
            _PREVIOUS[sig] = signal.signal(sig, _on_signal)
        except (ValueError, OSError):  # pragma: no cover - not allowed here
            pass


@atexit.register
def _close_all() -> None:  # pragma: no cover - interpreter exit
    for srv in list(_LIVE):
        srv.close()


class MeshcatServer:
    """A meshcat server process owned by this object.

    Args:
        host: interface of the web page (default 127.0.0.1; ``"0.0.0.0"`` serves other
            machines too). The ZMQ command socket always listens on 127.0.0.1.
        web_port: port of the page (default: a free one).
        zmq_port: port of the ZMQ command socket (default: a free one).

    Attributes:
        zmq_url: ``tcp://host:port`` for :class:`meshcat.Visualizer`.
        web_url: the page to open in a browser (``http://host:port/static/``).

    Raises:
        ViewerUnavailableError: meshcat is not installed.
        ViewerError: the server did not start (its stderr is in the message).
    """

    def __init__(self, host: str = "127.0.0.1", web_port: int | None = None, zmq_port: int | None = None):
        require_meshcat()
        self.host = host
        bind = "127.0.0.1" if host in ("0.0.0.0", "", "::") else host
        self.zmq_port = int(zmq_port) if zmq_port else free_port("127.0.0.1")
        self.web_port = int(web_port) if web_port else free_port(bind)
        self.zmq_url = f"tcp://127.0.0.1:{self.zmq_port}"  # commands only ever come from this machine
        cmd = [sys.executable, "-u", "-m", "rac.viz._server_main", "--host", host,
               "--zmq-port", str(self.zmq_port), "--web-port", str(self.web_port), "--parent-pid", str(os.getpid())]
        if threading.current_thread() is threading.main_thread():
            # Linux delivers the parent-death signal when the *thread* that started the child ends:
            # only the main thread's end is the process's end
            cmd.append("--pdeathsig")
        _install_signal_handlers()
        env = dict(os.environ)
        here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        env["PYTHONPATH"] = here + os.pathsep + env.get("PYTHONPATH", "")
        self._proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                                      start_new_session=True)
        self.web_url = self._read_url()
        # drain stderr so a chatty server (one line per websocket) never blocks on a full pipe
        self._stderr_tail: list[str] = []
        threading.Thread(target=self._drain, daemon=True).start()
        _LIVE.add(self)
        self._finalizer = weakref.finalize(self, _terminate, self._proc)

    def _read_url(self) -> str:
        deadline = time.monotonic() + START_TIMEOUT
        url = None
        while time.monotonic() < deadline:
            line = self._proc.stdout.readline().decode("utf-8", "replace").strip()
            if line.startswith("web_url="):
                url = line.split("=", 1)[1]
                break
            if not line and self._proc.poll() is not None:
                break
        if url is None:
            err = ""
            if self._proc.poll() is not None:
                err = self._proc.stderr.read().decode("utf-8", "replace").strip()[-800:]
            _terminate(self._proc)
            raise ViewerError(f"the meshcat server did not start on {self.host} "
                              f"(ports {self.zmq_port}, {self.web_port}): {err or 'no answer'}")
        return url

    def _drain(self) -> None:
        try:
            for raw in iter(self._proc.stderr.readline, b""):
                self._stderr_tail = (self._stderr_tail + [raw.decode("utf-8", "replace").rstrip()])[-20:]
        except (ValueError, OSError):  # the pipe was closed by close()
            pass

    @property
    def running(self) -> bool:
        """True while the server process is alive."""
        return self._proc.poll() is None

    @property
    def pid(self) -> int:
        return self._proc.pid

    def stats(self, timeout: float = 5.0) -> dict:
        """Counts kept by the server: ``received`` (commands by type), ``forwarded``
        (messages written to browsers), ``websockets`` (browsers connected now) and
        ``connections`` (browsers connected so far)."""
        import zmq

        ctx = zmq.Context.instance()
        sock = ctx.socket(zmq.REQ)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.RCVTIMEO, int(timeout * 1000))
        sock.setsockopt(zmq.SNDTIMEO, int(timeout * 1000))
        try:
            sock.connect(self.zmq_url)
            sock.send(b"rac_stats")
            return json.loads(sock.recv().decode("utf-8"))
        except zmq.ZMQError as exc:
            raise ViewerError(f"the meshcat server at {self.zmq_url} did not answer: {exc}") from exc
        finally:
            sock.close()

    def close(self) -> None:
        """Stop the server process (idempotent)."""
        self._finalizer()
        _LIVE.discard(self)

    def __enter__(self) -> "MeshcatServer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "running" if self.running else "stopped"
        return f"MeshcatServer({self.web_url}, zmq {self.zmq_url}, {state})"


def _terminate(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:  # pragma: no cover
            proc.kill()
            proc.wait(timeout=5)
    for f in (proc.stdout, proc.stderr):
        try:
            if f is not None:
                f.close()
        except OSError:  # pragma: no cover
            pass


def wait_for_browser(server, timeout: float, poll: float = 0.2, ready: bool = True) -> bool:
    """Wait until a browser shows the scene (True) or ``timeout`` s passed (False).

    ``ready``: a page that has received and drawn the whole stored scene (rac's page says
    so); otherwise any connected page."""
    deadline = time.monotonic() + timeout
    key = "ready" if ready else "websockets"
    while time.monotonic() < deadline:
        if server.stats()[key] > 0:
            return True
        time.sleep(poll)
    return False
