"""The self-motion the viewer animates: :func:`rac.analysis.zero_dynamics.trace_self_motion` with the viewer's stops.

rac has one self-motion tracer, :func:`rac.analysis.zero_dynamics.trace_self_motion` (RK4 along
the unit null-space tangent in joint-space arc length, Gauss–Newton drift correction onto
K(q) = K(q0); its module docstring states the direction convention: ``direction`` is a
joint-space vector projected onto ker J(q0)). :func:`animation_path` calls it with what an
animation needs: each branch runs until a joint would leave its URDF range, J becomes
singular, the path closes on itself (then it is a loop q0 → q0) or ``length`` is reached.
"""

from __future__ import annotations

import numpy as np

from ..analysis.zero_dynamics import SelfMotionPath, trace_self_motion

#: joint-space step of the viewer's self-motion (rad, m)
ANIMATION_DS = 0.01
#: longest branch each way (joint-space length)
ANIMATION_LENGTH = 30.0

__all__ = ["ANIMATION_DS", "ANIMATION_LENGTH", "SelfMotionPath", "animation_path", "trace_self_motion"]


def animation_path(task, q0: np.ndarray, *, direction=None, ds: float = ANIMATION_DS,
                   length: float = ANIMATION_LENGTH) -> SelfMotionPath:
    """The self-motion through q0 to animate, from one end of its manifold piece to the other.

    Args:
        task: a :class:`rac.task.tasks.Task` (PlanarPosition, Position or Pose), K(q0) held fixed.
        q0: (n,) start, inside the joint ranges.
        direction: (n,) joint-space vector to start along (projected onto ker J(q0); default
            N_J(q0) e₁), as in :func:`rac.analysis.zero_dynamics.trace_self_motion`.
        ds: joint-space step.  length: longest branch each way.

    Raises:
        JointRangeError: q0 outside the joint ranges.  GainError: ds ≤ 0 or length < 0.
        ShapeError, SingularJacobianError: see :func:`rac.analysis.zero_dynamics.trace_self_motion`.
    """
    return trace_self_motion(task, q0, s_max=length, ds=ds, direction=direction, within_limits=True,
                             stop_when_closed=True)
