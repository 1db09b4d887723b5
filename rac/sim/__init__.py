"""Simulation: the Plant interface (and PlantWrapper) and plants, integrators, closed-loop drivers, results.

The drivers (:mod:`rac.sim.drivers`) use only what :class:`Plant` and
:class:`rac.controllers.Controller` declare. Layer: ``rac.sim`` may import ``rac.controllers``,
``rac.analysis``, ``rac.task``, ``rac.robot`` and the shared modules, never ``rac.viz``,
``rac.experiments``, ``rac.cli``; the native core ``rac._native`` only from the plant's native
backend :mod:`rac.sim.native_plant` (the controllers' reach it through the Controller hooks).
:mod:`rac.sim.disturbances` holds the disturbance torques given as data.
"""

from ..robot.limits import TorqueLimiter
from .disturbances import ConstantTorque, SinusoidalTorque, TorqueSeries, TorqueSum
from .drivers import Sample, simulate, simulate_sampled
from .faults import FaultPolicy, MeasurementGuard
from .integrate import DEFAULT_METHOD, METHODS
from .pinocchio_plant import PinocchioPlant
from .plant import Plant, PlantWrapper
from .result import SimulationResult


def __getattr__(name):  # MuJoCoPlant needs the optional extra `mujoco`: import it on first use
    if name == "MuJoCoPlant":
        from .mujoco_plant import MuJoCoPlant

        return MuJoCoPlant
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["DEFAULT_METHOD", "METHODS", "ConstantTorque", "FaultPolicy", "MeasurementGuard", "MuJoCoPlant",
           "PinocchioPlant", "SinusoidalTorque", "TorqueLimiter", "TorqueSeries", "TorqueSum", "Plant", "PlantWrapper",
           "Sample", "SimulationResult", "simulate", "simulate_sampled"]
