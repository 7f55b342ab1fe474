"""Potential family: desired potentials that controllers sum."""

from .frame_position_potential import FramePositionPotential
from .potential import Potential, SumPotential, ZeroPotential
from .quadratic_potential import CappedQuadraticPotential, QuadraticPotential
from .steering_potential import SteeringPotential

__all__ = [
    "FramePositionPotential",
    "Potential",
    "CappedQuadraticPotential",
    "QuadraticPotential",
    "SteeringPotential",
    "SumPotential",
    "ZeroPotential",
]
