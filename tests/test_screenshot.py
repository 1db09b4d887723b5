"""rac.viz.screenshot without a real browser: a stand-in executable shows that a browser (and its
helper processes) never outlives an interrupted or timed-out screenshot."""

import os
import signal
import stat
import time
from pathlib import Path

import pytest

from rac.errors import ViewerError
from rac.viz.screenshot import screenshot

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")


def _fake_browser(tmp_path: Path) -> tuple[Path, Path]:
    """A 'browser' that starts a helper process (as Chromium does) and hangs."""
    child = tmp_path / "child.pid"
    exe = tmp_path / "browser"
    exe.write_text(f"#!/bin/sh\nsleep 300 &\necho $! > {child}.tmp && mv {child}.tmp {child}\nwait\n")
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    return exe, child


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"  # a zombie has ended; only its parent (init here) has not reaped it yet


def _gone(pid: int, wait: float = 30.0) -> bool:
    end = time.monotonic() + wait
    while time.monotonic() < end:
        if not _alive(pid):
            return True
        time.sleep(0.05)
    return False


def test_an_interrupted_screenshot_leaves_no_browser(tmp_path):
    exe, child = _fake_browser(tmp_path)

    def interrupt(signum, frame):  # Ctrl-C once the browser's helper runs
        if child.exists():
            raise KeyboardInterrupt
        signal.setitimer(signal.ITIMER_REAL, 0.05)

    old = signal.signal(signal.SIGALRM, interrupt)
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.05)
        with pytest.raises(KeyboardInterrupt):
            screenshot("about:blank", tmp_path / "x.png", browser=str(exe), timeout=600)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    pid = int(child.read_text())
    try:
        assert _gone(pid), "the browser's helper process outlived the interrupted screenshot"
    finally:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)


def test_a_timed_out_screenshot_is_a_viewer_error_and_leaves_no_browser(tmp_path):
    exe, child = _fake_browser(tmp_path)
    with pytest.raises(ViewerError, match="took more than 1 s"):
        screenshot("about:blank", tmp_path / "x.png", browser=str(exe), timeout=1.0)
    end = time.monotonic() + 30
    while not child.exists() and time.monotonic() < end:  # (the helper may not have started at all)
        time.sleep(0.05)
    if child.exists():
        assert _gone(int(child.read_text()))
