"""Simulation: the Plant interface and plants, integrators, closed-loop drivers, results."""

from .drivers import Sample, simulate, simulate_sampled
from .integrate import DEFAULT_METHOD, METHODS
from .pinocchio_plant import PinocchioPlant
from .plant import Plant
from .result import SimulationResult

__all__ = ["DEFAULT_METHOD", "METHODS", "PinocchioPlant", "Plant", "Sample", "SimulationResult", "simulate",
           "simulate_sampled"]
