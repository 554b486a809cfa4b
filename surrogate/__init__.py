"""Lumped multi-Hill surrogate: the Hill three-element law and bundles of Hill units."""
from .params import (FibreParams, MatrixParams, ParameterError, ParameterSet,
                     load_fibre_params, load_parameter_set)

__all__ = ["FibreParams", "MatrixParams", "ParameterError", "ParameterSet",
           "load_fibre_params", "load_parameter_set"]
