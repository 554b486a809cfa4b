"""Uniaxial response of the SPEC matrix, for 1D models of the 3D continuum.

The 3D continuum carries the isotropic matrix in parallel with the fibres at every
point (SPEC section 3). In homogeneous uniaxial stretch lambda of the incompressible
matrix (lateral stretch lambda^-1/2, I1 = lambda^2 + 2/lambda) its nominal stress is

    P_mat = dW/dlambda = 2 alpha_m1 alpha_m2 exp[alpha_m2 (I1 - 3)] (lambda - lambda^-2)

(compressive when shortening). Adding it to the Hill units gives the exact 1D
counterpart of a prismatic 3D fibre that deforms homogeneously.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def matrix_uniaxial(lf, m):
    """Nominal stress (kPa) and its derivative of the matrix at uniaxial stretch lf.

    ``m`` = (alpha_m1_kPa, alpha_m2, on); on = 0 switches the matrix off.
    """
    if m[2] == 0.0:
        return 0.0, 0.0
    a1, a2 = m[0], m[1]
    i1 = lf * lf + 2.0 / lf
    e = 2.0 * a1 * a2 * math.exp(a2 * (i1 - 3.0))
    g = lf - 1.0 / (lf * lf)
    return e * g, e * (a2 * 2.0 * g * g + 1.0 + 2.0 / (lf * lf * lf))


def packed_matrix(matrix=None) -> np.ndarray:
    """(alpha_m1, alpha_m2, on) of a :class:`surrogate.params.MatrixParams`, or off for None."""
    if matrix is None:
        return np.zeros(3)
    return np.array([matrix.alpha_m1_kPa, matrix.alpha_m2, 1.0])
