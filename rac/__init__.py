"""rac: adaptive control of kinematically redundant robots.

Implements Luo, Ahmad & Zribi, "Adaptive control of kinematically redundant
robots" (Purdue TR-EE 92-22, 1992) on Pinocchio models.
"""

from .controllers import (
    AdaptiveController,
    AdaptiveOutput,
    Controller,
    ControllerOutput,
    ControllerWrapper,
    NiemeyerSlotineController,
)
from .controllers.gains import Gains, shaped_gains
from .controllers.weighting import Constant, Exponential, PaperWeighting, Power, Saturated, safe_w_max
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
from .robot import Robot, load_robot
from .robot.regressor import BaseParameters, PinocchioRegressor, base_parameters, standard_regressor
from .robot.rpr import RPRRegressor
from .sim import (
    FaultPolicy,
    MeasurementGuard,
    PinocchioPlant,
    Plant,
    PlantWrapper,
    Sample,
    SimulationResult,
    simulate,
    simulate_sampled,
)
from .task.objectives import FromFunctions, JointLimits, Manipulability, Quadratic, Zero, paper_objective
from .task.redundancy import Damping
from .task.tasks import PlanarPosition, Pose, Position, make_task
from .task.trajectories import Circle, Fixed, FromCallable, Line, MinimumJerk, PosePath

__version__ = "0.1.0"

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


def __getattr__(name):
    if name == "ControlOutput":  # deprecated alias, for one release
        import warnings

        warnings.warn("rac.ControlOutput is deprecated: use rac.AdaptiveOutput (the adaptive law's output; "
                      "ControllerOutput is every controller's)", DeprecationWarning, stacklevel=2)
        return AdaptiveOutput
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
