"""Screenshots of a meshcat page (live or exported) with headless Chromium.

Used by the tests and to make the docs' pictures. Chromium renders WebGL in
software (SwiftShader) when started with ``--disable-gpu --enable-unsafe-swiftshader``;
``--virtual-time-budget`` lets the page run that many milliseconds of its own
(virtual) time before the picture is taken, so the scene has arrived and rendered.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from ..errors import ViewerError

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "chrome")

# --disable-dev-shm-usage: containers often have a tiny /dev/shm
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-dev-shm-usage",
         "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-default-apps", "--hide-scrollbars", "--mute-audio")


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    """Linux: the browser gets SIGKILL when the process (thread) that started it ends, so that a
    killed test run or script leaves no Chromium behind."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def _child_options() -> dict:
    """Popen options for a browser: its own process group, and the parent-death signal when started from
    the main thread (the signal follows the starting *thread*)."""
    import threading

    opts: dict = {"start_new_session": True}
    if threading.current_thread() is threading.main_thread() and sys.platform.startswith("linux"):
        opts["preexec_fn"] = _die_with_parent
    return opts


def find_chromium() -> str | None:
    """Path of a Chromium/Chrome executable (``$RAC_CHROMIUM`` first), or None."""
    env = os.environ.get("RAC_CHROMIUM")
    if env:
        return env if shutil.which(env) or Path(env).is_file() else None
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot(url: str, out: str | Path, *, size: tuple[int, int] = (640, 480), budget_ms: int = 4000,
               timeout: float = 120.0, browser: str | None = None) -> Path:
    """Save a PNG of ``url`` as headless Chromium shows it after ``budget_ms`` of page time.

    Raises:
        ViewerError: no browser found, the browser failed or timed out, or wrote no file.
    """
    exe = browser or find_chromium()
    if exe is None:
        raise ViewerError("no Chromium found (install it, e.g. apt-get install chromium, or set RAC_CHROMIUM)")
    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.exists():
        out.unlink()
    _, err, code = _run_headless(exe, f"--screenshot={out}", url, size, budget_ms, timeout)
    if not out.is_file():
        raise ViewerError(f"{exe} wrote no screenshot of {url} (exit {code}): " + _tail(err))
    return out


def _run_headless(exe: str, action: str, url: str, size: tuple[int, int], budget_ms: int,
                  timeout: float) -> tuple[bytes, bytes, int]:
    """Headless Chromium with ``action`` (``--screenshot=...``, ``--dump-dom``) on ``url`` after ``budget_ms``
    of page time, in a fresh profile: ``(stdout, stderr, exit status)``; ViewerError after ``timeout`` s."""
    with tempfile.TemporaryDirectory(prefix="rac-chromium-") as profile:
        cmd = [exe, *FLAGS, f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
               f"--virtual-time-budget={int(budget_ms)}", action, url]
        # its own process group, so that a hung browser goes away with all its helpers
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, **_child_options())
        try:
            out, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired as exc:
            _kill_group(proc)
            raise ViewerError(f"{exe} took more than {timeout:g} s on {url}") from exc
        except BaseException:  # Ctrl-C, SIGTERM (rac's Terminated), ...: no browser left behind
            _kill_group(proc)
            raise
    return out, err, proc.returncode


def _kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL to the browser's process group (it and its helper processes), then reap it."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.communicate()


def _tail(err: bytes) -> str:
    """The last lines of a browser's stderr, on one line."""
    return " | ".join(err.decode("utf-8", "replace").strip().splitlines()[-5:])


def dump_dom(url: str, *, size: tuple[int, int] = (640, 480), budget_ms: int = 4000, timeout: float = 120.0,
             browser: str | None = None) -> str:
    """The page's DOM (HTML text) as headless Chromium has it after ``budget_ms`` of page time
    (what the page's scripts wrote: rac's overlay, its ready flag).

    Raises:
        ViewerError: no browser found, the browser failed or timed out.
    """
    exe = browser or find_chromium()
    if exe is None:
        raise ViewerError("no Chromium found (install it, e.g. apt-get install chromium, or set RAC_CHROMIUM)")
    out, err, code = _run_headless(exe, "--dump-dom", url, size, budget_ms, timeout)
    if code != 0 or not out:
        raise ViewerError(f"{exe} gave no DOM of {url} (exit {code}): " + _tail(err))
    return out.decode("utf-8", "replace")


class HeadlessBrowser:
    """A headless Chromium showing ``url`` until :meth:`close` (a live viewer's client).

    Used to keep a browser connected to a live meshcat server while a simulation
    streams to it. The browser runs in its own process group, killed by :meth:`close`.
    """

    def __init__(self, url: str, *, size: tuple[int, int] = (640, 480), browser: str | None = None):
        exe = browser or find_chromium()
        if exe is None:
            raise ViewerError("no Chromium found (install it, e.g. apt-get install chromium, or set RAC_CHROMIUM)")
        self._profile = tempfile.TemporaryDirectory(prefix="rac-chromium-")
        cmd = [exe, *FLAGS, f"--user-data-dir={self._profile.name}", f"--window-size={size[0]},{size[1]}",
               "--remote-debugging-port=0", url]
        self._proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      **_child_options())

    def close(self) -> None:
        if self._proc.poll() is None:
            os.killpg(self._proc.pid, signal.SIGKILL)
        self._proc.wait(timeout=10)
        self._profile.cleanup()

    def __enter__(self) -> "HeadlessBrowser":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
