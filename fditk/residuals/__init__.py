"""Residual generators: the generalized-momentum residual and the F/T-sensor adjoint residual."""
from fditk.residuals.ftsensor import ForceSensorResidual, adjugate
from fditk.residuals.momentum import MomentumResidual, OnlineResidual, ResidualResult
from fditk.residuals.recursion import scan, scan_columns

__all__ = ["MomentumResidual", "OnlineResidual", "ResidualResult", "scan", "scan_columns",
           "ForceSensorResidual", "adjugate"]
