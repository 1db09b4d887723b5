"""rac: adaptive control of kinematically redundant robots.

Implements Luo, Ahmad & Zribi, "Adaptive control of kinematically redundant
robots" (Purdue TR-EE 92-22, 1992) on Pinocchio models.

The names below are imported on first use (the lazy-loading pattern of Scientific Python's
SPEC 1, PEP 562's module ``__getattr__``): ``import rac`` loads only :mod:`rac.errors`, so
the ``rac`` command starts without Pinocchio, and the first read of an exported name (or of a
subpackage such as ``rac.robot``) imports what ``import rac`` used to: the controllers, robot,
sim and task modules (never scipy, matplotlib, meshcat or mujoco). ``dir(rac)`` and
``__all__`` list them all; type checkers see them through the ``TYPE_CHECKING`` imports.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from .errors import (
    GainError,
    MeasurementFaultError,
    NotRedundantError,
    RacError,
    RobotFileNotFoundError,
    RobotLoadError,
    ShapeError,
    SimulationDivergedError,
    SingularJacobianError,
    TrajectoryError,
    UnknownFrameError,
    UnknownRobotError,
    UnsupportedModelError,
)

__version__ = "0.1.0"

#: the lazily imported names: name -> the module that defines it
_LAZY = {
    **dict.fromkeys(("AdaptiveController", "AdaptiveOutput", "Controller", "ControllerOutput", "ControllerWrapper",
                     "NiemeyerSlotineController"), "rac.controllers"),
    **dict.fromkeys(("Gains", "shaped_gains"), "rac.controllers.gains"),
    **dict.fromkeys(("Constant", "Exponential", "PaperWeighting", "Power", "Saturated", "safe_w_max"),
                    "rac.controllers.weighting"),
    **dict.fromkeys(("Robot", "load_robot"), "rac.robot"),
    **dict.fromkeys(("BaseParameters", "PinocchioRegressor", "base_parameters", "standard_regressor"),
                    "rac.robot.regressor"),
    "RPRRegressor": "rac.robot.rpr",
    **dict.fromkeys(("PinocchioPlant", "Plant", "PlantWrapper", "Sample", "SimulationResult", "simulate",
                     "simulate_sampled", "FaultPolicy", "MeasurementGuard"), "rac.sim"),
    **dict.fromkeys(("FromFunctions", "JointLimits", "Manipulability", "Quadratic", "Zero", "paper_objective"),
                    "rac.task.objectives"),
    "Damping": "rac.task.redundancy",
    **dict.fromkeys(("PlanarPosition", "Pose", "Position", "make_task"), "rac.task.tasks"),
    **dict.fromkeys(("Circle", "Fixed", "FromCallable", "Line", "MinimumJerk", "PosePath"), "rac.task.trajectories"),
}

if TYPE_CHECKING:  # what the lazy names are, for type checkers and IDEs
    from .controllers import (  # noqa: F401
        AdaptiveController,
        AdaptiveOutput,
        Controller,
        ControllerOutput,
        ControllerWrapper,
        NiemeyerSlotineController,
    )
    from .controllers.gains import Gains, shaped_gains  # noqa: F401
    from .controllers.weighting import Constant, Exponential, PaperWeighting, Power, Saturated, safe_w_max  # noqa: F401
    from .robot import Robot, load_robot  # noqa: F401
    from .robot.regressor import BaseParameters, PinocchioRegressor, base_parameters, standard_regressor  # noqa: F401
    from .robot.rpr import RPRRegressor  # noqa: F401
    from .sim import PinocchioPlant, Plant, PlantWrapper, Sample, SimulationResult, simulate, simulate_sampled  # noqa: F401
    from .sim.faults import FaultPolicy, MeasurementGuard  # noqa: F401
    from .task.objectives import FromFunctions, JointLimits, Manipulability, Quadratic, Zero, paper_objective  # noqa: F401
    from .task.redundancy import Damping  # noqa: F401
    from .task.tasks import PlanarPosition, Pose, Position, make_task  # noqa: F401
    from .task.trajectories import Circle, Fixed, FromCallable, Line, MinimumJerk, PosePath  # noqa: F401

__all__ = [
    "AdaptiveController", "NiemeyerSlotineController", "AdaptiveOutput", "Controller", "ControllerOutput",
    "ControllerWrapper", "PinocchioPlant", "Sample", "Robot", "load_robot", "PlanarPosition", "Position", "Pose",
    "make_task", "Quadratic", "paper_objective", "PinocchioRegressor", "RPRRegressor", "BaseParameters",
    "base_parameters", "standard_regressor", "Constant", "Power", "Exponential", "PaperWeighting", "Saturated",
    "safe_w_max", "Circle", "Fixed", "MinimumJerk", "FromCallable", "Plant", "PlantWrapper", "simulate",
    "simulate_sampled", "SimulationResult",
    "RacError", "GainError", "NotRedundantError", "RobotFileNotFoundError", "RobotLoadError", "ShapeError",
    "SimulationDivergedError", "SingularJacobianError", "UnknownFrameError", "UnknownRobotError",
    "UnsupportedModelError", "TrajectoryError", "JointLimits", "Manipulability", "FromFunctions", "Zero", "Line",
    "PosePath", "Damping", "Gains", "shaped_gains", "FaultPolicy", "MeasurementGuard", "MeasurementFaultError",
]


#: subpackages readable as attributes after ``import rac`` (``rac.robot.rpr``, ``rac.sim.drivers``)
_SUBPACKAGES = ("analysis", "controllers", "robot", "sim", "task")


def _load() -> None:
    """Import what ``import rac`` imported before it was lazy (every module of :data:`_LAZY`), and bind
    the names: the first read of any of them pays for all, so ``rac.robot.rpr`` and the like keep
    working once ``rac`` is in use."""
    g = globals()
    for module in dict.fromkeys(_LAZY.values()):
        importlib.import_module(module)
    for name, module in _LAZY.items():
        g[name] = getattr(importlib.import_module(module), name)
    for sub in _SUBPACKAGES:
        g[sub] = importlib.import_module(f"{__name__}.{sub}")


def __getattr__(name: str):
    if name in _LAZY or name in _SUBPACKAGES:
        _load()
        return globals()[name]
    if name == "ControlOutput":  # deprecated alias, for one release
        import warnings

        warnings.warn("rac.ControlOutput is deprecated: use rac.AdaptiveOutput (the adaptive law's output; "
                      "ControllerOutput is every controller's)", DeprecationWarning, stacklevel=2)
        return __getattr__("AdaptiveOutput")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY) | set(_SUBPACKAGES))
