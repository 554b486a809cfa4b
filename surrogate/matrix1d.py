"""Uniaxial response of the shipped matrix, for 1D models of the 3D continuum.

The 3D continuum carries the isotropic matrix in parallel with the fibres at every
point (docs/theory.md section 3). In homogeneous uniaxial stretch lambda of the incompressible
matrix (lateral stretch lambda^-1/2, I1 = lambda^2 + 2/lambda) its nominal stress is

    P_mat = dW/dlambda = 2 alpha_m1 alpha_m2 exp[alpha_m2 (I1 - 3)] (lambda - lambda^-2)

(compressive when shortening). Adding it to the Hill units gives the exact 1D
counterpart of a prismatic 3D fibre that deforms homogeneously. A section with an
extracellular matrix (ECM, area fraction phi_e of the total cross-section) adds a second,
matrix-only region in parallel: per total area the matrix terms are
(1 - phi_e) P_mat(matrix) + phi_e P_mat(ECM matrix).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _uniaxial(lf, a1, a2):
    """Nominal stress (kPa) and its derivative of one shipped matrix (alpha_m1 = a1 kPa, alpha_m2 = a2)."""
    i1 = lf * lf + 2.0 / lf
    e = 2.0 * a1 * a2 * math.exp(a2 * (i1 - 3.0))
    g = lf - 1.0 / (lf * lf)
    return e * g, e * (a2 * 2.0 * g * g + 1.0 + 2.0 / (lf * lf * lf))


@njit(cache=True)
def matrix_uniaxial(lf, m):
    """Nominal stress (kPa) and its derivative of the matrix terms at uniaxial stretch lf.

    ``m`` = (alpha_m1_kPa, alpha_m2, w) or (alpha_m1_kPa, alpha_m2, w, ECM alpha_m1_kPa,
    ECM alpha_m2, w_ecm) (:func:`packed_matrix`): each matrix's stress times its weight w
    (its share of the cross-section; w = 0 switches it off, w = 1 is the matrix of a bundle
    without ECM).
    """
    s, ds = 0.0, 0.0
    if m[2] != 0.0:
        s, ds = _uniaxial(lf, m[0], m[1])
        s, ds = m[2] * s, m[2] * ds
    if m.shape[0] > 3 and m[5] != 0.0:
        se, dse = _uniaxial(lf, m[3], m[4])
        s += m[5] * se
        ds += m[5] * dse
    return s, ds


def packed_matrix(matrix=None, ecm_matrix=None, ecm_area_fraction: float = 0.0) -> np.ndarray:
    """The matrix terms for the numba kernels: (alpha_m1, alpha_m2, w, ECM alpha_m1, ECM alpha_m2,
    w_ecm) of :class:`surrogate.params.MatrixParams` ``matrix`` (weight w = 1 - ecm_area_fraction)
    and ``ecm_matrix`` (weight ecm_area_fraction); zeros for None.

    Examples
    --------
    >>> from surrogate.params import MatrixParams
    >>> packed_matrix(MatrixParams()).tolist()
    [0.821, 1.79, 1.0, 0.0, 0.0, 0.0]
    >>> packed_matrix(MatrixParams(), MatrixParams().with_shear_factor(0.5), 0.25).tolist()[2:]
    [0.75, 0.4105, 1.79, 0.25]
    """
    out = np.zeros(6)
    if matrix is not None:
        out[:3] = matrix.alpha_m1_kPa, matrix.alpha_m2, 1.0 - ecm_area_fraction
    if ecm_matrix is not None and ecm_area_fraction != 0.0:
        out[3:] = ecm_matrix.alpha_m1_kPa, ecm_matrix.alpha_m2, ecm_area_fraction
    return out
