"""Robot models: the :class:`Robot` facade (``model.py``) and loading (``loading.py``)."""

from .loading import BUILTIN_ROBOTS, builtin_urdf, load_robot
from .model import Robot

__all__ = ["BUILTIN_ROBOTS", "Robot", "builtin_urdf", "load_robot"]
