"""Pseudo-rigid-body (PRB) model of a tip-loaded tube and its fit by Algorithm 2 (Ch. 2.2-2.4).

One import place for the PRB names; the code lives in three modules: :mod:`.prb_model` (the
model and its kinematics, Eq. 2.5-2.8), :mod:`.prb_fit` (Algorithm 2, Eq. 2.15 and 2.17) and
:mod:`.prb_variable` (the variable-length model and its power laws, Eq. 2.18).
"""
from .loads import LoadGrid
from .prb_fit import (
    PRBFit,
    continuum_joint_angles,
    error_metrics,
    estimate_wrenches,
    fit_prb,
    optimal_stiffness,
)
from .prb_model import (
    MAX_DOF,
    PRBModel,
    check_dof,
    check_segment_lengths,
    chord_angles,
    equal_segments,
    link_angles,
    precurvature_integral,
    relative_angles,
    rest_configuration,
    suffix_sum,
    unloaded_points,
    wrap_angle,
)
from .prb_variable import PowerLaw, VariableLengthPRB, fit_variable_length

__all__ = ["LoadGrid", "MAX_DOF", "PRBModel", "PRBFit", "PowerLaw", "VariableLengthPRB",
           "check_dof", "check_segment_lengths", "chord_angles", "continuum_joint_angles",
           "equal_segments", "error_metrics", "estimate_wrenches", "fit_prb",
           "fit_variable_length", "link_angles", "optimal_stiffness", "precurvature_integral",
           "relative_angles", "rest_configuration", "suffix_sum", "unloaded_points",
           "wrap_angle"]
