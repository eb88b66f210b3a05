"""Residual generators: the generalized-momentum residual and the F/T-sensor adjoint residual."""
from fditk.residuals.ftsensor import ForceSensorResidual, adjugate
from fditk.residuals.momentum import (
           MomentumResidual,
           OnlineResidual,
           ResidualResult,
           scan,
)

__all__ = ["MomentumResidual", "OnlineResidual", "ResidualResult", "scan", "scan_columns",
           "ForceSensorResidual", "adjugate"]
