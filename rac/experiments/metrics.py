"""What every metrics.json shares: its format version and the RMS window of ``e_rms_last_5s``.

The lowest module of :mod:`rac.experiments`: the runs (paper, section 6, arm) and the
report import it, it imports none of them.
"""

from __future__ import annotations

import numpy as np

#: version of metrics.json (docs/metrics.md): 2 added the section 6 baselines and ``zero_dynamics``;
#: every key of format 1 keeps its meaning
METRICS_FORMAT = "rac.metrics/2"


#: the window of ``e_rms_last_5s`` (s): the last 5 s of a run, or all of a shorter run
RMS_WINDOW = 5.0


def rms_window_s(block: dict) -> float:
    """The time span (s) that a metrics block's ``e_rms_last_5s`` covers.

    ``e_rms_window_s`` where recorded; in blocks written before it was, min(5 s, the run's
    ``t_final`` or ``duration``).
    """
    if block.get("e_rms_window_s") is not None:
        return float(block["e_rms_window_s"])
    span = block.get("t_final", block.get("duration"))
    return RMS_WINDOW if span is None else min(RMS_WINDOW, float(span))


def rms_window(t: np.ndarray, window: float) -> tuple[np.ndarray, float]:
    """(mask of the samples in the last ``window`` s, the span they cover in s)."""
    last = t >= t[-1] - window
    return last, float(t[-1] - t[last][0])
