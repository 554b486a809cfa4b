"""A CSR matrix-vector product parallel over rows, for the Krylov solvers' large tangents.

scipy's ``K @ x`` runs on one thread: 6.5 ms (median of 50; 7.6 ms in a profiled clamp) for the
source bundle's free-free tangent (76k free equations, 5.7M entries), about a sixth of a
preconditioned GMRES iteration; this one 4.9 ms on two threads. Each row is summed in scipy's
order (left to right from 0), so the product is the same bit for bit.

Examples
--------
>>> import numpy as np, scipy.sparse as sp
>>> K = sp.random(2000, 2000, density=0.06, format="csr", random_state=1)    # 240k entries
>>> x = np.arange(2000.0)
>>> bool(np.array_equal(matvec(K, x), K @ x))
True
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

# below this many stored entries scipy's serial product is used (thread start-up outweighs it)
PARALLEL_MIN_NNZ = 200_000


@njit(parallel=True, cache=True)
def _csr_matvec(indptr, indices, data, x, y):
    for i in prange(indptr.size - 1):
        s = 0.0
        for jj in range(indptr[i], indptr[i + 1]):
            s += data[jj] * x[indices[jj]]
        y[i] = s


def matvec(K, x):
    """``K @ x`` for a scipy CSR matrix ``K`` (float64) and a vector ``x``: rows in parallel
    (numba's threads) from :data:`PARALLEL_MIN_NNZ` stored entries, scipy below."""
    if K.nnz < PARALLEL_MIN_NNZ or K.format != "csr" or K.dtype != np.float64 or x.ndim != 1:
        return K @ x
    y = np.empty(K.shape[0])
    _csr_matvec(K.indptr, K.indices, K.data, np.ascontiguousarray(x, dtype=np.float64), y)
    return y
