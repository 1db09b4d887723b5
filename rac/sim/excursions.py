"""Deprecated: the limit figures of a run are one report now, :mod:`rac.sim.limits`.

``limit_excursions`` and ``summary`` are re-exported from there for one release
(:func:`rac.sim.limits.limit_excursions` warns; its figures are the ``samples``, ``joints``
and ``max_ratio`` of the result's limit report, :func:`rac.sim.limits.limit_report`).
"""

from __future__ import annotations

from .limits import limit_excursions, summary

__all__ = ["limit_excursions", "summary"]
