"""The task layer: what the end effector must do, and the redundancy it leaves.

* :mod:`.tasks`: task maps x = K(q) and their Jacobians (planar position, position, pose).
* :mod:`.redundancy`: J⁺, P_J, N_J and their time derivatives (section 4.2 of the paper).
* :mod:`.trajectories`: desired paths x_d(t) with ẋ_d and ẍ_d (circle, line, minimum jerk, ...).
* :mod:`.objectives`: the objective H(q) that the null-space motion optimises, with ∇H and its derivative.

May import :mod:`rac.robot` and the shared modules (:mod:`rac.errors`, :mod:`rac._checks`);
nothing above it (controllers, analysis, sim, viz, experiments, cli).
"""

from .objectives import FromFunctions, JointLimits, Manipulability, Quadratic, Zero, paper_objective
from .redundancy import Damping
from .tasks import PlanarPosition, Pose, Position, Task, TaskState, make_task
from .trajectories import Circle, Fixed, FromCallable, Line, MinimumJerk, PosePath

__all__ = ["Circle", "Damping", "Fixed", "FromCallable", "FromFunctions", "JointLimits", "Line", "Manipulability",
           "MinimumJerk", "PlanarPosition", "Pose", "PosePath", "Position", "Quadratic", "Task", "TaskState", "Zero",
           "make_task", "paper_objective"]
