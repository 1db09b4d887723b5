"""The adaptive law of Luo, Ahmad & Zribi (eq. (18), eq. (20), eq. (22), eq. (23)): one law, three paths.

It holds :mod:`.law` (:class:`AdaptiveController`: its parts, gains and :meth:`~AdaptiveController.evaluate`,
the readable reference; the damped mode's :class:`~.law.ReferencePath`), :mod:`.output`
(:class:`AdaptiveOutput` and its lazy form), :mod:`.hot_path` (the lean Python ``step``/``rates``
with its named records :class:`~.hot_path.HotPath` and :class:`~.hot_path.HotRecord`) and
:mod:`.native` (the native backend: the parts' self-descriptions turned into the native core's
parameters, its calls and the fused closed loop). It may import rac's task, robot, errors and
checks layers and its sibling modules in :mod:`rac.controllers`; only :mod:`.native` imports
the native core ``rac._native``.
"""

from ..update_laws import LAWS
from .law import AdaptiveController
from .native import native_available, native_unavailable_reason
from .output import AdaptiveOutput

__all__ = ["LAWS", "AdaptiveController", "AdaptiveOutput", "native_available", "native_unavailable_reason"]


def __getattr__(name):
    if name == "ControlOutput":  # renamed (ControllerOutput is the contract's, rac.controllers.base)
        import warnings

        warnings.warn("rac.controllers.adaptive.ControlOutput is deprecated: it is AdaptiveOutput now",
                      DeprecationWarning, stacklevel=2)
        return AdaptiveOutput
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
