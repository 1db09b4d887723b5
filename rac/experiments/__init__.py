"""Named experiments: the paper's section 6 as configurations, metrics and reports.

* :mod:`.paper`: the configuration (:class:`PaperConfig`) and the section 6.6 run.
* :mod:`.section6`: every experiment of section 6 and :func:`reproduce_all` (``rac reproduce``).
* :mod:`.report`: report.md, one row per claim, and the errata.
* :mod:`.metrics`: what every metrics.json shares (format, RMS window).
* :mod:`.arm`: any arm (``rac simulate``); :mod:`.bench`: ``rac bench``.
* :mod:`.files`: experiment files (TOML, :func:`load`, ``rac run``); :mod:`.sweep`: ``rac sweep`` on Dask.

May import every layer below it (viz, sim, controllers, analysis, task, robot and the shared
modules); only :mod:`rac.cli` imports it.
"""

from .files import load
from .paper import PaperConfig, adaptive_metrics, build_adaptive, run_adaptive
from .section6 import EXPERIMENTS, reproduce, reproduce_all, run_specs, self_motion_path, zero_dynamics_analysis

__all__ = ["load", "PaperConfig", "build_adaptive", "reproduce", "run_adaptive", "adaptive_metrics", "EXPERIMENTS",
           "reproduce_all", "run_specs", "self_motion_path", "zero_dynamics_analysis"]
