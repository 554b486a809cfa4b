"""MKL PARDISO LDL^T factors of a symmetric tangent, called directly through ctypes.

pypardiso (the optional extra ``pardiso``) finds MKL's runtime library; the calls are
made here because its wrapper leaves PARDISO on its defaults (``iparm[0] = 0``), which
for a real symmetric indefinite matrix means two steps of iterative refinement in
every solve, copies the index arrays at every call and offers neither single precision
nor a reused analysis. Here (measured on the 'source' bundle tangent, 76k equations,
2 cores, MKL 2026.2): analysis (METIS ordering, symbolic factorisation) 0.45 s, done
once per sparsity pattern and reused by later factorisations; numerical factorisation
1.9 s in float64, 1.1 s in float32; one solve 0.051 s in float64, 0.032 s in float32
(pypardiso's: 0.13 s, its refinement steps included). The solves are not refined:
the caller's flexible GMRES refines (:class:`fullfem.solve.linear.ReusedLUSolver`).

Reproducibility: on more than one MKL thread PARDISO schedules its work dynamically, so
factors and solves vary in the last bits from run to run (of the 'coarse' bundle tangent, 2 and
6 of 40 factor-and-solves differed from the first, 21 of 60 with the other core busy; repeated
solves with one set of factors of the 'source' bundle too), and results then agree to Newton's tolerance, not bit for bit. With
``MKL_NUM_THREADS=1`` (as in the workflows' Dask workers) or ``MKL_CBWR=AUTO`` (MKL's
conditional numerical reproducibility, read when MKL loads; the test suite sets it) they are
bit for bit the same. Measured cost of ``MKL_CBWR=AUTO`` on 2 threads: refactorisations level,
triangular solves 1.7-2x slower ('source' bundle float32 54 against 27-33 ms, 'source' fibre
0.57 against 0.31-0.33 ms), about what one thread costs.
"""
from __future__ import annotations

import ctypes
import functools

import numpy as np
import scipy.sparse as sp

MTYPE_REAL_SYMMETRIC_INDEFINITE = -2


class PardisoError(RuntimeError):
    """PARDISO returned an error code (the message names the phase and its meaning)."""


# MKL PARDISO error codes (MKL developer reference, "pardiso")
_ERRORS = {-1: "input inconsistent", -2: "not enough memory", -3: "reordering problem",
           -4: "zero pivot, numerical factorization or iterative refinement problem",
           -5: "unclassified (internal) error", -6: "reordering failed", -7: "diagonal matrix is singular",
           -8: "32-bit integer overflow problem", -9: "not enough memory for OOC",
           -10: "error opening OOC files", -11: "read/write error with OOC files",
           -12: "pardiso_64 called from 32-bit library", -13: "interrupted by the mkl_progress function",
           -15: "internal error for iparm[23]=10 and iparm[12]=1"}


@functools.lru_cache(maxsize=None)
def pardiso_function():
    """MKL's ``pardiso`` entry point with its prototype (the library as pypardiso finds it)."""
    import pypardiso
    path = pypardiso.PyPardisoSolver().libmkl._name     # CDLL._name: documented in the ctypes reference
    f = ctypes.CDLL(path).pardiso                       # own function object: pypardiso's keeps its prototype
    i32p = ctypes.POINTER(ctypes.c_int32)
    f.argtypes = [ctypes.c_void_p, i32p, i32p, i32p, i32p, i32p, ctypes.c_void_p, ctypes.c_void_p,
                  ctypes.c_void_p, ctypes.c_void_p, i32p, ctypes.c_void_p, i32p, ctypes.c_void_p,
                  ctypes.c_void_p, i32p]
    f.restype = None
    return f


def _iparm(single: bool) -> np.ndarray:
    """PARDISO's integer controls (0-based indices as in MKL's C interface)."""
    iparm = np.zeros(64, np.int32)
    iparm[0] = 1            # use the values below, not the defaults
    iparm[1] = 2            # METIS nested dissection
    iparm[7] = 0            # no iterative refinement unless pivots were perturbed
    iparm[9] = 8            # perturb pivots smaller than 1e-8 ||A||
    iparm[10] = 0           # no scaling and no weighted matching: the analysis depends on
    iparm[12] = 0           # the sparsity pattern only, so it can be reused (measured: no perturbed pivots)
    iparm[17] = -1          # report the factor's nonzeros
    iparm[20] = 1           # Bunch-Kaufman 1x1 and 2x2 pivots (symmetric indefinite)
    iparm[27] = 1 if single else 0
    iparm[34] = 0           # one-based indices
    return iparm


def _upper_triangle(K):
    """The upper triangle of a square CSR ``K`` in canonical format (sorted indices, no
    duplicates) in PARDISO's one-based CSR: ``(ia, ja, take)``, int32 row pointers and column
    indices; ``K.data[take]`` are its values."""
    n = K.shape[0]
    rows = np.repeat(np.arange(n, dtype=np.int32), np.diff(K.indptr))
    keep = K.indices >= rows
    take = np.flatnonzero(keep).astype(np.int32 if K.nnz < 2 ** 31 else np.int64)
    ia = np.zeros(n + 1, np.int32)
    np.cumsum(np.bincount(rows[keep], minlength=n), out=ia[1:])
    ia += 1
    ja = (K.indices[take] + 1).astype(np.int32)
    return ia, ja, take


class PardisoLDL:
    """LDL^T factors of a symmetric sparse K by MKL PARDISO; ``solve(b)`` in float64.

    Parameters
    ----------
    K : square sparse matrix, symmetric (only its upper triangle is read)
    dtype : float64 or float32 factors (float32: half the memory, ~1.7x faster, accurate
        to ~1e-5 relative: a preconditioner)
    reuse : an earlier :class:`PardisoLDL` given up by the caller: its analysis (ordering
        and symbolic factorisation) is taken over when K has its sparsity pattern and
        dtype (its factors are overwritten), else its memory is released first. Either
        way it can no longer solve.

    Raises
    ------
    PardisoError : PARDISO failed (the message says in which phase and why).

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> K = sp.csr_matrix(np.array([[4.0, 1.0, 0.0], [1.0, -3.0, 1.0], [0.0, 1.0, 2.0]]))
    >>> f = PardisoLDL(K)                                    # doctest: +SKIP
    >>> bool(np.allclose(K @ f.solve(np.ones(3)), 1.0))      # doctest: +SKIP
    True
    """

    def __init__(self, K, dtype=np.float64, reuse: PardisoLDL | None = None):
        K = sp.csr_matrix(K)
        self.n = int(K.shape[0])
        self.dtype = np.dtype(dtype)
        if self.dtype not in (np.dtype(np.float64), np.dtype(np.float32)):
            raise ValueError(f"PardisoLDL: dtype must be float64 or float32, got {self.dtype}")
        self._pt = None
        live = reuse is not None and reuse._pt is not None and reuse.dtype == self.dtype
        if live and reuse._source[0] is K.indptr and reuse._source[1] is K.indices:
            # the tangent of a fixed sparsity pattern comes in the same index arrays every time:
            # its upper triangle is a gather (K.indices are not modified in place by callers)
            self._source, (ia, ja, take) = reuse._source, reuse._upper
            A_data, same = K.data[take], True
        else:
            if K.shape[0] != K.shape[1]:
                raise ValueError(f"PardisoLDL: K must be square, got shape {K.shape}")
            if not K.has_canonical_format:
                K = K.copy()
                K.sum_duplicates()                # sorts the indices too
            self._source, (ia, ja, take) = (K.indptr, K.indices), _upper_triangle(K)
            A_data = K.data[take]
            same = live and ia.size == reuse._ia.size and np.array_equal(ia, reuse._ia) and np.array_equal(ja, reuse._ja)
        self._upper = (ia, ja, take)
        self._a = np.ascontiguousarray(A_data, dtype=self.dtype)
        if same:
            self._pt, self._iparm, self._ia, self._ja = reuse._pt, reuse._iparm, reuse._ia, reuse._ja
            reuse._pt = None                      # its handle (and factors) are ours now
            self.analysed = False
        else:
            if reuse is not None:
                reuse.free()                      # before our factors exist (peak memory)
            self._ia, self._ja = ia, ja
            self._iparm = _iparm(self.dtype == np.float32)
            self._pt = np.zeros(64, np.int64)     # PARDISO's internal handle
            self._call(11)
            self.analysed = True
        self._call(22)
        self.nnz = int(self._iparm[17])          # nonzeros of the factor
        self.perturbed_pivots = int(self._iparm[13])
        self.refinement_steps = 0                # of the last solve (PARDISO refines only after perturbed pivots)

    def _call(self, phase: int, b=None, x=None) -> None:
        dummy = np.zeros(1, self.dtype)
        b = dummy if b is None else b
        x = dummy if x is None else x
        err = ctypes.c_int32(0)
        i32 = ctypes.c_int32
        pardiso_function()(self._pt.ctypes.data, ctypes.byref(i32(1)), ctypes.byref(i32(1)),
                            ctypes.byref(i32(MTYPE_REAL_SYMMETRIC_INDEFINITE)), ctypes.byref(i32(phase)),
                            ctypes.byref(i32(self.n)), self._a.ctypes.data, self._ia.ctypes.data,
                            self._ja.ctypes.data, None, ctypes.byref(i32(1)), self._iparm.ctypes.data,
                            ctypes.byref(i32(0)), b.ctypes.data, x.ctypes.data, ctypes.byref(err))
        if err.value != 0:
            if phase != -1:
                self.free()
            raise PardisoError(f"PARDISO phase {phase} failed: error {err.value}"
                               f" ({_ERRORS.get(err.value, 'unknown')})")

    def solve(self, b):
        """x with K x = b (float64; computed in the factors' precision, not refined)."""
        if self._pt is None:
            raise PardisoError("PardisoLDL.solve: the factors were freed or handed to a later factorisation")
        bb = np.ascontiguousarray(b, dtype=self.dtype)
        if bb.shape != (self.n,):
            raise ValueError(f"PardisoLDL.solve: b must have shape ({self.n},), got {np.shape(b)}")
        x = np.empty_like(bb)
        self._call(33, bb, x)
        self.refinement_steps = int(self._iparm[6])
        return x.astype(np.float64, copy=False)

    def free(self) -> None:
        """Release PARDISO's memory (factors and analysis)."""
        if self._pt is not None:
            try:
                self._call(-1)                    # (a failing phase -1 does not recurse here)
            finally:
                self._pt = None

    def __del__(self):
        try:
            self.free()
        except Exception:  # noqa: BLE001  (interpreter shutdown)
            pass
