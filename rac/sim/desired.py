"""The desired end-effector rotation of a pose run, recorded as the result's signal ``R_d``.

A controller's output carries the desired *position* ``x_d`` (3,) for a 6-D pose task;
the desired orientation is the rotation of the trajectory's SE3 at the same time (what
:class:`rac.controllers.AdaptiveController` used as its ``target``). The simulators record
it per sample as ``R_d`` (N, 3, 3) for a controller (or a wrapper of one, through
``inner``) with a :class:`rac.task.tasks.Pose` task and a ``trajectory``, so that a replay can
draw the desired frame as well as the actual one.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

#: the signal name of the desired rotation in a :class:`rac.sim.SimulationResult`
SIGNAL = "R_d"


def desired_rotation(controller) -> Callable[[float, object], np.ndarray] | None:
    """(t, output) ↦ R_d(t) (3, 3) for a pose-task controller with a trajectory, else None.

    The rotation of the output's ``target`` when the output already holds it (the Python
    paths of the adaptive law: no cost), else of ``trajectory.sample(t)`` (≈ 17 µs; the
    native path computes ``target`` only on demand, by a Python re-evaluation).
    """
    from ..task.tasks import Pose

    c = controller
    while not hasattr(c, "trajectory") and hasattr(c, "inner"):  # e.g. controllers.saturation.Limited
        c = c.inner
    task, trajectory = getattr(c, "task", None), getattr(c, "trajectory", None)
    if not isinstance(task, Pose) or not hasattr(trajectory, "sample"):
        return None

    def rotation(t: float, out=None) -> np.ndarray:
        target = getattr(out, "__dict__", {}).get("target")  # never triggers a lazy evaluation
        return Pose._split(target if target is not None else trajectory.sample(t)[0])[1]

    return rotation
