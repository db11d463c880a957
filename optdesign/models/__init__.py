"""Kinematic models behind one protocol (:class:`KinematicModel`).

``import optdesign.models`` imports numpy only; CasADi is imported by the
symbolic methods when they run.
"""

from .base import LIMIT_TOL, CheckedCell, KinematicModel, MeasuringCell, finite_difference_jacobian
from .dh import dh_model, mdh_model
from .identifiability import (BaseParameterModel, IdentifiabilityReport, identifiability_report,
                              identifiable_model, require_identifiable)
from .measurement import Measurement
from .planar import PlanarModel
from .spatial import SerialModel
from .urdf import urdf_model

__all__ = ["finite_difference_jacobian", "KinematicModel", "MeasuringCell", "CheckedCell", "Measurement", "PlanarModel", "LIMIT_TOL", "SerialModel", "dh_model", "mdh_model",
           "urdf_model", "identifiable_model", "identifiability_report", "require_identifiable",
           "BaseParameterModel", "IdentifiabilityReport"]
