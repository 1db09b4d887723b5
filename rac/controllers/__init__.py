"""Controllers: the interface (``base.py``), the paper's adaptive law (the package ``adaptive/``),
Theorem 1's Lyapunov function (``lyapunov.py``), and
Niemeyer and Slotine's scheme of section 6.5 (``niemeyer_slotine.py``).

It may import the layers below it (rac.analysis, rac.task, rac.robot and the shared modules);
only the adaptive law's native backend (``adaptive/native.py``) imports the native core ``rac._native``."""

from .adaptive import AdaptiveController, AdaptiveOutput
from .base import Controller, ControllerOutput, ControllerWrapper
from .niemeyer_slotine import NiemeyerSlotineController, NiemeyerSlotineOutput

__all__ = ["AdaptiveController", "AdaptiveOutput", "Controller", "ControllerOutput", "ControllerWrapper",
           "NiemeyerSlotineController",
           "NiemeyerSlotineOutput"]


def __getattr__(name):
    if name == "ControlOutput":  # deprecated alias, for one release
        import warnings

        warnings.warn("rac.controllers.ControlOutput is deprecated: use rac.controllers.AdaptiveOutput "
                      "(the adaptive law's output; ControllerOutput is every controller's)",
                      DeprecationWarning, stacklevel=2)
        return AdaptiveOutput
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
