"""Residual generators: the generalized-momentum residual and the F/T-sensor adjoint residual.

Both run the one residual recursion of :mod:`fditk.residuals.recursion` (Euler or
trapezoid; default ``"trapezoid"``), batch or online, in generated C or the CasADi
virtual machine.  Input they cannot take raises :class:`ResidualInputError` (a
``ValueError``) naming the parameter, sample and column; no run returns NaN or infinity.
"""
from fditk.errors import ResidualInputError
from fditk.residuals.csources import ResidualSources, write_residual_sources
from fditk.residuals.filtered import FilteredMomentumResidual, OnlineFilteredResidual
from fditk.residuals.ftsensor import ForceSensorResidual, adjugate
from fditk.residuals.momentum import MomentumResidual
from fditk.residuals.online import OnlineResidual
from fditk.residuals.recursion import (METHODS, scan, scan_columns, step_function, update,
                                       update_function)
from fditk.residuals.result import ResidualResult, residual_report

__all__ = ["MomentumResidual", "OnlineResidual", "ResidualResult", "residual_report", "scan",
           "scan_columns", "update", "update_function", "step_function", "METHODS",
           "ForceSensorResidual", "adjugate", "ResidualSources", "write_residual_sources",
           "ResidualInputError", "FilteredMomentumResidual", "OnlineFilteredResidual"]
