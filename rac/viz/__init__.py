"""Visualisation: the meshcat viewer (extra ``viewer``) and matplotlib figures (extra ``plots``).

Importing this package does not import meshcat; the viewer classes are loaded on
first use, so that ``rac`` works without the extra.

The viewer only reads results or listens to a run: it may import the simulation layer and
those below it (sim, controllers, analysis, task, robot, shared modules), never the
experiments or the command line.
"""

from __future__ import annotations

_LAZY = {
    "MeshcatViewer": "meshcat_viewer", "MeshcatServer": "server", "LivePublisher": "stream",
    "path_points": "stream", "animate": "animate", "replay": "animate", "animate_self_motion": "animate",
    "trace_self_motion": "selfmotion", "SelfMotionPath": "selfmotion", "animation_path": "selfmotion",
    "load_run": "runfile", "robot_for_run": "runfile",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
