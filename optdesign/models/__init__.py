"""Kinematic models behind one protocol (:class:`KinematicModel`)."""

from .base import LIMIT_TOL, KinematicModel
from .planar import PlanarModel

__all__ = ["KinematicModel", "PlanarModel", "LIMIT_TOL"]
