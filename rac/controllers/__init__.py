"""Controllers: the interface (``base.py``), the paper's adaptive law (``adaptive.py``) and
Theorem 1's Lyapunov function (``lyapunov.py``), and
Niemeyer and Slotine's scheme of section 6.5 (``niemeyer_slotine.py``)."""

from .base import Controller, ControllerOutput
from .adaptive import AdaptiveController, ControlOutput
from .niemeyer_slotine import NiemeyerSlotineController, NiemeyerSlotineOutput

__all__ = ["AdaptiveController", "ControlOutput", "Controller", "ControllerOutput", "NiemeyerSlotineController",
           "NiemeyerSlotineOutput"]
