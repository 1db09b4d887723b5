"""A one-line progress display for long runs, fed by the simulators' ``on_sample`` callback.

Shows what runs, the simulated time reached and the elapsed wall time, redrawn at
most every 0.2 s on one terminal line; it shows nothing when the stream is not a
terminal (a pipe, a file, CI) or when disabled (``rac ... --quiet``)::

    with Progress("paper run", duration=10.0) as progress:
        simulate(ctrl, plant, q0, duration=10.0, on_sample=progress)
"""

from __future__ import annotations

import sys
import time
from typing import IO


class Progress:
    """Callable as ``on_sample(t, sample)``; also a context manager that clears its line at the end.

    Args:
        label: what runs, e.g. ``"paper run (section 6.6)"``.
        duration: simulated time of the whole run, s (for "t / duration").
        stream: where to draw (default ``sys.stderr``).
        enabled: force on or off; default: on only if ``stream`` is a terminal.
        interval: least wall time between two redraws, s.
    """

    def __init__(self, label: str, duration: float | None = None, stream: IO | None = None,
                 enabled: bool | None = None, interval: float = 0.2):
        self.label = label
        self.duration = duration
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty and isatty())
        self.enabled = enabled
        self.interval = interval
        self.t0 = time.monotonic()
        self._last = -float("inf")
        self._width = 0

    def __call__(self, t: float, sample=None) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < self.interval:
            return
        self._last = now
        total = f" / {self.duration:g}" if self.duration else ""
        pct = f" ({100 * t / self.duration:.0f}%)" if self.duration else ""
        self._draw(f"{self.label}: t = {t:.3f}{total} s simulated{pct}, {now - self.t0:.1f} s elapsed")

    def note(self, text: str) -> None:
        """Show ``text`` (what runs now) on the progress line."""
        if self.enabled:
            self._draw(f"{self.label}: {text}")

    def _draw(self, line: str) -> None:
        pad = max(self._width - len(line), 0)
        self.stream.write("\r" + line + " " * pad)
        self.stream.flush()
        self._width = len(line)

    def close(self) -> None:
        """Erase the progress line."""
        if self.enabled and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()
            self._width = 0

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
