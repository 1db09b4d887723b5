"""The robot layer: models and what is known about them.

* ``model.py``: the :class:`Robot` facade over a Pinocchio model (kinematics, M(q), limits).
* ``loading.py``: :func:`load_robot` (built-in URDFs, example-robot-data, files, locked joints).
* ``registry.py``: the one registry of known robots (frame, q0, locked joints).
* ``regressor.py``: Pinocchio's joint-torque regressor and its base parameters; ``rpr.py``: the
  paper's RPR arm (closed-form regressor, Table 1, joint order).
* ``dynamics.py``: a plant's forward dynamics as plain data; ``limits.py``: the torque limiter;
  ``chains.py``: generated n-joint serial chains.

The lowest layer of rac: may import only the shared modules (:mod:`rac.errors`,
:mod:`rac._checks`, :mod:`rac.io`, :mod:`rac.progress`).
"""

from .loading import BUILTIN_ROBOTS, builtin_urdf, load_robot
from .model import Robot

__all__ = ["BUILTIN_ROBOTS", "Robot", "builtin_urdf", "load_robot"]
