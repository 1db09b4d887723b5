"""Controllers: the interface (``base.py``), the paper's adaptive law (``laz.py``) and
Theorem 1's Lyapunov function (``lyapunov.py``)."""

from .base import Controller, ControllerOutput
from .laz import AdaptiveController, ControlOutput

__all__ = ["AdaptiveController", "ControlOutput", "Controller", "ControllerOutput"]
