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
the caller's flexible GMRES refines (:class:`fullfem.solve.linear.ReusedLUSolver`). Two
factorisations of one sparsity pattern (a kept seed and a release's own) share one analysis:
PARDISO's ``maxfct`` = :data:`MAX_FACTORS` numbered factorisations on one handle
(``PardisoLDL(share=...)``).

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
# Pivots of the LDL^T factorisation (``iparm[20]``): 0 1x1 diagonal pivots, 1 Bunch-Kaufman 1x1 and
# 2x2 pivots. PARDISO pivots only within supernodes and perturbs pivots below 1e-8 ||A|| either way
# (``iparm[9]``); the factors precondition GMRES, which refines them (lu_reuse). Measured with 1x1
# against Bunch-Kaufman: the 'source' bundle's clamp tangent (76k equations, float32, one MKL
# thread) refactors in 2.62 against 2.83 s (medians of 3) with the same fill (66.1M entries), no
# perturbed pivots either way and the same float32 accuracy (8.1e-4 against 8.0e-4); its p = 0.05
# clamp under the paper preset's conditions takes 44.8 against 48.5 s (benchmarks/release_policy.py,
# medians of 2), the force-velocity curve of benchmarks/bundle_bench.py 98.3 and 97.7 against
# 106.7 and 97.5 s (2 cores: within its noise), with the same factorisation counts and velocities;
# the quick reference tables are unchanged.
PIVOTING = 0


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
    iparm[20] = PIVOTING    # 1x1 diagonal pivots (see PIVOTING)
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


# Numerical factorisations that can share one analysis (PARDISO's ``maxfct``; ``mnum`` picks one):
# lu_reuse keeps a seed's factors beside its working ones, both of one sparsity pattern.
MAX_FACTORS = 2


class _Analysis:
    """One PARDISO handle: the ordering and symbolic factorisation of a sparsity pattern (the
    upper triangle ``ia``, ``ja`` of a CSR with index arrays ``source``, gathered from its data
    by ``take``), shared by up to :data:`MAX_FACTORS` numerical factorisations, numbers
    (``mnum``) 1, 2, ... in ``in_use``."""

    def __init__(self, n, dtype, source, upper):
        self.n, self.dtype, self.source, self.upper = n, dtype, source, upper
        self.ia, self.ja = upper[0], upper[1]
        self.iparm = _iparm(dtype == np.float32)
        self.pt = np.zeros(64, np.int64)          # PARDISO's internal handle
        self.in_use = set()

    @property
    def live(self) -> bool:
        return self.pt is not None

    def take(self, K, dtype):
        """The positions of this pattern's upper triangle in ``K.data`` if K (canonical CSR) has
        this pattern and dtype, else None; a gather when K comes in this analysis's own index arrays."""
        if not self.live or self.dtype != dtype:
            return None
        if self.source[0] is K.indptr and self.source[1] is K.indices:
            return self.upper[2]
        ia, ja, take = _upper_triangle(K)
        same = ia.size == self.ia.size and np.array_equal(ia, self.ia) and np.array_equal(ja, self.ja)
        return take if same else None

    def free_number(self):
        """The lowest factorisation number not in use, or None."""
        return next((m for m in range(1, MAX_FACTORS + 1) if m not in self.in_use), None)

    def call(self, phase: int, mnum: int, a, b=None, x=None) -> None:
        dummy = np.zeros(1, self.dtype)
        b = dummy if b is None else b
        x = dummy if x is None else x
        err = ctypes.c_int32(0)
        i32 = ctypes.c_int32
        pardiso_function()(self.pt.ctypes.data, ctypes.byref(i32(MAX_FACTORS)), ctypes.byref(i32(mnum)),
                            ctypes.byref(i32(MTYPE_REAL_SYMMETRIC_INDEFINITE)), ctypes.byref(i32(phase)),
                            ctypes.byref(i32(self.n)), a.ctypes.data, self.ia.ctypes.data,
                            self.ja.ctypes.data, None, ctypes.byref(i32(1)), self.iparm.ctypes.data,
                            ctypes.byref(i32(0)), b.ctypes.data, x.ctypes.data, ctypes.byref(err))
        if err.value != 0:
            raise PardisoError(f"PARDISO phase {phase} failed: error {err.value}"
                               f" ({_ERRORS.get(err.value, 'unknown')})")

    def release(self, mnum: int) -> None:
        """Release factorisation ``mnum`` (phase 0), and everything (phase -1) with the last one."""
        if not self.live:
            return
        self.in_use.discard(mnum)
        dummy = np.zeros(1, self.dtype)
        try:
            if self.in_use:
                self.call(0, mnum, dummy)
            else:
                self.call(-1, mnum, dummy)
        finally:
            if not self.in_use:
                self.pt = None


class PardisoLDL:
    """LDL^T factors of a symmetric sparse K by MKL PARDISO; ``solve(b)`` in float64.

    Parameters
    ----------
    K : square sparse matrix, symmetric (only its upper triangle is read)
    dtype : float64 or float32 factors (float32: half the memory, ~1.7x faster, accurate
        to ~1e-5 relative: a preconditioner)
    reuse : an earlier :class:`PardisoLDL` given up by the caller: its analysis (ordering
        and symbolic factorisation) and its place are taken over when K has its sparsity
        pattern and dtype (its factors are overwritten), else its memory is released first.
        Either way it can no longer solve.
    share : an earlier :class:`PardisoLDL` that stays: when K has its pattern and dtype, K is
        factored beside it on its analysis (up to :data:`MAX_FACTORS` factorisations share
        one), else analysed afresh. ``reuse`` is taken first when it matches.

    Attributes
    ----------
    analysed : whether this factorisation ran its own analysis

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
    >>> g = PardisoLDL(2.0 * K, share=f)                     # doctest: +SKIP
    >>> g.analysed, bool(np.allclose(K @ f.solve(np.ones(3)), 1.0))    # doctest: +SKIP
    (False, True)
    """

    def __init__(self, K, dtype=np.float64, reuse: PardisoLDL | None = None, share: PardisoLDL | None = None):
        K = sp.csr_matrix(K)
        self.n = int(K.shape[0])
        self.dtype = np.dtype(dtype)
        if self.dtype not in (np.dtype(np.float64), np.dtype(np.float32)):
            raise ValueError(f"PardisoLDL: dtype must be float64 or float32, got {self.dtype}")
        self._an, self._mnum = None, 0
        if K.shape[0] != K.shape[1]:
            raise ValueError(f"PardisoLDL: K must be square, got shape {K.shape}")
        if not K.has_canonical_format:
            K = K.copy()
            K.sum_duplicates()                    # sorts the indices too
        an = take = None
        if reuse is not None and reuse._an is not None:
            take = reuse._an.take(K, self.dtype)
            if take is not None:                  # its handle, number and analysis are ours now
                an, mnum, reuse._an = reuse._an, reuse._mnum, None
        if an is None and share is not None and share._an is not None and share._an.free_number() is not None:
            take = share._an.take(K, self.dtype)
            if take is not None:
                an, mnum = share._an, share._an.free_number()
        if reuse is not None:
            reuse.free()                          # (a no-op when taken over) before our factors exist
        self.analysed = an is None
        if an is None:
            upper = _upper_triangle(K)
            an, mnum, take = _Analysis(self.n, self.dtype, (K.indptr, K.indices), upper), 1, upper[2]
        self._a = np.ascontiguousarray(K.data[take], dtype=self.dtype)
        self._an, self._mnum = an, mnum
        an.in_use.add(mnum)
        if self.analysed:
            self._call(11)
        self._call(22)
        self.nnz = int(an.iparm[17])             # nonzeros of the factor
        self.perturbed_pivots = int(an.iparm[13])
        self.refinement_steps = 0                # of the last solve (PARDISO refines only after perturbed pivots)

    def _call(self, phase: int, b=None, x=None) -> None:
        try:
            self._an.call(phase, self._mnum, self._a, b, x)
        except PardisoError:
            self.free()
            raise

    def solve(self, b):
        """x with K x = b (float64; computed in the factors' precision, not refined)."""
        if self._an is None or not self._an.live:
            raise PardisoError("PardisoLDL.solve: the factors were freed or handed to a later factorisation")
        bb = np.ascontiguousarray(b, dtype=self.dtype)
        if bb.shape != (self.n,):
            raise ValueError(f"PardisoLDL.solve: b must have shape ({self.n},), got {np.shape(b)}")
        x = np.empty_like(bb)
        self._call(33, bb, x)
        self.refinement_steps = int(self._an.iparm[6])
        return x.astype(np.float64, copy=False)

    def free(self) -> None:
        """Release PARDISO's memory of these factors (and the analysis with its last factors)."""
        an, self._an = self._an, None
        if an is not None:
            an.release(self._mnum)

    def __del__(self):
        try:
            self.free()
        except Exception:  # noqa: BLE001  (interpreter shutdown)
            pass
