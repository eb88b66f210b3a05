"""Excitation design: the motion that tells apart the effects a diagnosis could not.

Modules: :mod:`~fditk.design.fourier` (periodic Fourier-series trajectories),
:mod:`~fditk.design.criterion` (the effects' momentum-residual regressors along a motion
and their information matrix), :mod:`~fditk.design.excite` (the optimisation,
:func:`design_excitation`), :mod:`~fditk.design.result` (:class:`ExcitationResult`) and
:mod:`~fditk.design.report` (PNG and HTML of a design).
"""
from fditk.design.criterion import EffectSpec, InformationModel, parse_effects
from fditk.design.excite import (
    ExcitationError,
    ExcitationResult,
    design_excitation,
    effects_from_diagnosis,
    joint_limits,
)
from fditk.design.fourier import FourierTrajectory, fourier_basis

__all__ = ["EffectSpec", "InformationModel", "parse_effects", "ExcitationError",
           "ExcitationResult", "design_excitation", "effects_from_diagnosis", "joint_limits",
           "FourierTrajectory", "fourier_basis"]
