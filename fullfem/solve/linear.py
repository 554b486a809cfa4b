"""Pluggable linear solvers of the Newton iterations (:mod:`fullfem.solve.newton`).

Linear solvers (``make_linear_solver(name)``):

- ``superlu``: scipy ``splu`` with ``permc_spec="MMD_AT_PLUS_A"`` in symmetric mode (direct).
- ``lu_reuse``: the last factorisation preconditions GMRES on later tangents; refactors
  when that fails or has cost as much as a factorisation (fewer factorisations over a
  protocol). Factors: SuperLU (nested dissection, float32 from ``SINGLE_MIN_EQ``), or
  MKL PARDISO's LDL^T (:class:`fullfem.solve.pardiso.PardisoLDL`, float32 from ``SINGLE_MIN_EQ``)
  from ``PARDISO_MIN_EQ`` equations when pypardiso is installed (``pip install .[pardiso]``;
  the source bundle's force-velocity curve takes 3.1 min instead of 8.7 with SuperLU).
- ``amg``: pyamg smoothed aggregation with the six rigid-body modes as
  near-null space, as a preconditioner of CG; the CG tolerance follows the
  Newton residual (inexact Newton, see :func:`fullfem.solve.newton.linear_tolerance`).
- ``pardiso``: pypardiso (MKL PARDISO, a factorisation per solve) if importable, else
  :class:`LinearSolverError`.
- ``auto`` (default): lu_reuse (PARDISO's LDL^T from ``PARDISO_MIN_EQ`` equations when
  pypardiso is installed, at any size); without PARDISO, SuperLU below ``AUTO_AMG_MIN_EQ``
  free equations and amg above (see :class:`AutoSolver` for the figures).

Examples
--------
>>> import numpy as np, scipy.sparse as sp
>>> K = sp.csr_matrix(np.array([[4.0, 1.0], [1.0, 3.0]]))
>>> x = make_linear_solver("superlu").solve(K, np.array([1.0, 2.0]), 1e-10)
>>> np.allclose(K @ x, [1.0, 2.0])
True
"""
from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fullfem.solve.csr import matvec
from fullfem.solve.fgmres import fgmres
from fullfem.solve.pardiso import PardisoError, PardisoLDL, pardiso_function

AUTO_AMG_MIN_EQ = 120000
ND_MIN_EQ = 5000          # below, MMD fills about as little and orders faster
SINGLE_MIN_EQ = 40000     # lu_reuse factors in float32 from here (see ReusedLUSolver)
# lu_reuse factors with MKL PARDISO from here, if pypardiso is installed. Measured (PARDISO on
# MKL's 2 threads, SuperLU on one; refactorisation with the analysis reused / triangular solve,
# ms): 243 eq 1.3/0.05 against SuperLU's 0.6/0.03, 912 eq 3.6/0.09 against 3.5/0.09 (level),
# 'medium' fibre 1.2k eq 7.1/0.13 against 14/0.27, 'source' fibre 2.6k eq 15/0.22 against
# 40/0.66 (PARDISO on one thread, as in the Dask workers: 11-12/0.52-0.62), 'coarse' bundle
# 6.4k eq 52/0.98 against 141/2.1, 'fine' fibre 19k eq 241/4.0 against 1417/22. Was 20000:
# the source fibre's load clamp took 0.53-0.58 s instead of 0.30-0.35 s (fibre_protocols.py).
PARDISO_MIN_EQ = 1000
KEEP_SEED_MAX_MB = 512    # lu_reuse keeps a seed's factors up to this size (source bundle: 264 MB)


class LinearSolverError(RuntimeError):
    """A linear solver is unavailable or failed."""


def solver_info(solver) -> dict:
    """What a linear solver object used so far, as scalars for a manifest or benchmark JSON:
    ``linear_solver`` (name), ``factorisation`` (``pardiso_ldl``, ``superlu``, ``none`` or
    ``pypardiso`` per solve), ``factor_dtype``, ``n_factorisations`` and
    ``n_krylov_iterations`` (where the solver counts them).

    Examples
    --------
    >>> solver_info(make_linear_solver("superlu"))["factorisation"]
    'superlu'
    """
    inner = getattr(solver, "_lu", solver)               # AutoSolver -> its ReusedLUSolver
    inner = inner if isinstance(inner, ReusedLUSolver) else solver
    return {"linear_solver": getattr(solver, "name", type(solver).__name__),
            "factorisation": getattr(inner, "last_backend", getattr(inner, "backend_name", "none")),
            "factor_dtype": getattr(inner, "last_dtype", "float64"),
            "n_factorisations": int(getattr(inner, "n_factor", 0)),
            "n_krylov_iterations": int(getattr(inner, "n_krylov_iterations", 0))}


class LinearSolver:
    """The interface every linear solver of :func:`fullfem.solve.newton.newton` implements.

    - ``solve(K, b, tol, near_null=None)``: x with K x = b (K the CSR free-free tangent, nN/um),
      to the relative tolerance ``tol`` where the solver is ``iterative``, else exactly;
    - ``factor(K, near_null=None)``: factor K now for the solves that follow and return the
      factors as a seed for ``reset`` (default: None, the solver keeps no factors);
    - ``reset(seed=None)``: forget reusable state (so what follows does not depend on the
      past) or start from ``seed`` (default: nothing to forget);
    - ``name`` (the :data:`LINEAR_SOLVERS` key), ``iterative`` (inexact solves: Newton then
      watches for stagnation and retries with accurate solves) and ``keeps_factors`` (whether
      ``factor`` stores anything worth seeding with).

    Examples
    --------
    >>> s = make_linear_solver("superlu")
    >>> isinstance(s, LinearSolver), s.iterative, s.factor(None), s.reset()
    (True, False, None, None)
    """

    name = "linear_solver"
    iterative = False
    keeps_factors = False

    def solve(self, K, b, tol, near_null=None):
        raise NotImplementedError(f"{type(self).__name__}.solve")

    def factor(self, K, near_null=None):
        return None

    def reset(self, seed=None) -> None:
        return None


class PermutedLU:
    """SuperLU factors of ``K[perm][:, perm]`` (float64 or float32) that solve with ``K``
    itself, in float64."""

    def __init__(self, lu, perm, dtype=np.float64):
        self.lu, self.perm, self.dtype = lu, perm, np.dtype(dtype)
        self.nnz = lu.nnz

    def solve(self, b):
        bp = b if self.perm is None else b[self.perm]
        y = self.lu.solve(bp.astype(self.dtype, copy=False)).astype(np.float64, copy=False)
        if self.perm is None:
            return y
        x = np.empty_like(y)
        x[self.perm] = y
        return x


@functools.lru_cache(maxsize=None)
def pardiso_available() -> bool:
    """True if pypardiso (MKL PARDISO) can be imported and finds its library (checked once
    per process: the library search takes ~0.2 s; the entry point found here is the one
    :class:`fullfem.solve.pardiso.PardisoLDL` calls)."""
    try:
        pardiso_function()
        return True
    except Exception:  # noqa: BLE001  (ImportError, or MKL's library not found)
        return False


def symmetric_lu(K, diag_pivot_thresh: float = 0.0, perm=None, dtype=np.float64):
    """SuperLU factors of a symmetric K in SymmetricMode (diagonal pivots unless a diagonal is
    below ``diag_pivot_thresh`` times its column maximum).

    The ordering is ``perm`` (e.g. :func:`fullfem.solve.ordering.nested_dissection`), kept as
    given, or SuperLU's MMD on A^T + A when ``perm`` is None. ``dtype`` float32 halves the
    factors' memory (a preconditioner, not a solver: its solves are accurate to ~1e-1 on
    these ill-conditioned tangents). Returns a :class:`PermutedLU`.
    """
    Kc = sp.csr_matrix(K)
    if perm is not None:
        Kc = Kc[perm][:, perm]
    Kc = Kc.tocsc().astype(dtype, copy=False)
    lu = spla.splu(Kc, permc_spec="MMD_AT_PLUS_A" if perm is None else "NATURAL",
                   diag_pivot_thresh=diag_pivot_thresh, options={"SymmetricMode": True})
    return PermutedLU(lu, perm, dtype)


class _Ordering:
    """Cache of the fill-reducing ordering of one sparsity pattern.

    With equation coordinates (``NearNull.coords``) it is a geometric nested
    dissection, else None (SuperLU's MMD).
    """

    def __init__(self):
        self._key = None
        self.perm = None

    def __call__(self, K, near_null):
        coords = getattr(near_null, "coords", None)
        if coords is None or K.shape[0] < ND_MIN_EQ:
            return None
        key = (id(coords), K.shape[0], K.nnz)
        if key != self._key:
            from fullfem.solve.ordering import nested_dissection
            self.perm = nested_dissection(K, coords)
            self._key = key
        return self.perm


class SuperLUSolver(LinearSolver):
    """Sparse LU (scipy SuperLU) with MMD ordering on A^T + A, in symmetric mode.

    The tangents are symmetric, so SuperLU's symmetric mode (diagonal pivots, the
    symmetric MMD ordering kept) is used; it cuts fill ~4x and factor time 10-25x
    against partial pivoting (cylinder 'source', 2.6k eqs: 0.45 s -> 0.04 s; bundle
    'coarse', 6.4k eqs: 4.3 s -> 0.26 s; bundle 'medium', 30k eqs: 115 s -> 4.6 s). If the
    solution's residual is not small (an unsuitable pivot in an indefinite tangent),
    it refactors with partial pivoting.
    """

    name = "superlu"
    backend_name = "superlu"

    def __init__(self):
        self._order = _Ordering()

    def solve(self, K, b, tol, near_null=None):
        Kc = K.tocsc()
        x = symmetric_lu(Kc, perm=self._order(K, near_null)).solve(b)
        if np.all(np.isfinite(x)) and np.linalg.norm(Kc @ x - b) <= 1e-8 * np.linalg.norm(b):
            return x
        return spla.splu(Kc, permc_spec="MMD_AT_PLUS_A").solve(b)


@dataclass
class NearNull:
    """Near-null space of the free-free system for AMG, with its node blocking.

    B : (nf, 6) rigid-body modes on the free equations
    slot : (nf,) increasing position of each free equation in a padded space of
        ``n_pad = 3 * n_block_nodes`` dofs, so that every node is a 3x3 block
        (missing components are padded with decoupled unit equations)
    coords : (nf, 3) position (um) of each free equation's node, for the nested
        dissection ordering of the direct solvers (:mod:`fullfem.solve.ordering`)
    """

    B: np.ndarray
    slot: np.ndarray | None = None
    n_pad: int = 0
    coords: np.ndarray | None = None


class AMGSolver(LinearSolver):
    """pyamg smoothed aggregation (rigid-body near-null space) preconditioned CG.

    The free-free system is padded to 3x3 node blocks (:class:`NearNull`) and
    given to pyamg as BSR, so aggregates hold whole nodes.

    Tangents away from equilibrium (e.g. right after the Dirichlet predictor) can
    have a few small negative eigenvalues; when CG fails the same hierarchy then
    preconditions restarted GMRES. ``last_iterations`` and ``last_method`` tell
    what was used.
    """

    name = "amg"
    iterative = True        # solves to a tolerance, not exactly (see fullfem.solve.newton)

    def __init__(self, max_iter: int = 300):
        import pyamg  # noqa: F401  (fail early if missing)
        self.max_iter = max_iter
        self.last_iterations = 0
        self.last_method = ""
        self._pad_key = None

    def _pad(self, K, nn: NearNull):
        """Padded BSR matrix and rigid-body modes; the index maps are cached per pattern."""
        slot, npad = nn.slot, nn.n_pad
        key = (id(slot), K.nnz, K.shape[0])
        if self._pad_key != key:
            nf, nnz = K.shape[0], K.nnz
            counts = np.diff(K.indptr)
            rowcnt = np.ones(npad, np.int64)
            rowcnt[slot] = counts
            indptr = np.concatenate([[0], np.cumsum(rowcnt)])
            indices = np.empty(indptr[-1], np.int64)
            src = np.empty(indptr[-1], np.int64)
            rows = np.repeat(np.arange(nf), counts)
            pos = indptr[slot][rows] + (np.arange(nnz) - K.indptr[rows])
            indices[pos] = slot[K.indices]
            src[pos] = np.arange(nnz)
            padr = np.setdiff1d(np.arange(npad), slot)
            indices[indptr[padr]] = padr
            src[indptr[padr]] = nnz
            Bp = np.zeros((npad, nn.B.shape[1]))
            Bp[slot] = nn.B
            self._pad_maps = (indptr, indices, src, Bp)
            self._pad_key = key
        indptr, indices, src, Bp = self._pad_maps
        d = np.append(K.data, float(np.abs(K.diagonal()).mean()))[src]
        Kp = sp.csr_matrix((d, indices, indptr), shape=(npad, npad)).tobsr(blocksize=(3, 3))
        return Kp, Bp

    def solve(self, K, b, tol, near_null=None):
        nn = near_null if isinstance(near_null, NearNull) else NearNull(near_null)
        bn = float(np.linalg.norm(b))
        if bn == 0.0:
            return np.zeros_like(b)
        if nn.slot is not None:
            Kp, Bp = self._pad(K, nn)
            bp = np.zeros(nn.n_pad)
            bp[nn.slot] = b
            xp = self._solve(Kp, bp, Bp, tol)
            return xp[nn.slot]
        return self._solve(K, b, nn.B, tol)

    def _solve(self, K, b, B, tol):
        import pyamg
        ml = pyamg.smoothed_aggregation_solver(K, B=B, symmetry="symmetric",
                                               strength=("symmetric", {"theta": 0.0}),
                                               smooth="jacobi", max_coarse=500)
        bn = float(np.linalg.norm(b))
        res = []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")           # pyamg warns when CG detects indefiniteness
            x = ml.solve(b, tol=tol, accel="cg", maxiter=self.max_iter, residuals=res)
        self.last_method, self.last_iterations = "cg", len(res) - 1
        rel = float(np.linalg.norm(b - K @ x)) / bn
        if rel <= 2.0 * tol:
            return x
        res = []                   # CG broke down (indefinite) or stalled: flexible GMRES (right preconditioned)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            x = ml.solve(b, x0=x, tol=tol, accel="fgmres", maxiter=self.max_iter, residuals=res)
        self.last_method, self.last_iterations = "cg+gmres", self.last_iterations + len(res) - 1
        rel = float(np.linalg.norm(b - K @ x)) / bn
        if rel > 2.0 * tol:
            raise LinearSolverError(f"amg: neither cg nor gmres reached rel. tol {tol:.1e}"
                                    f" (rel. residual {rel:.2e})")
        return x


class PardisoSolver(LinearSolver):
    """MKL PARDISO through pypardiso."""

    name = "pardiso"
    backend_name = "pypardiso"

    def __init__(self):
        try:
            import pypardiso
        except ImportError:
            raise LinearSolverError("linear solver 'pardiso' needs the pypardiso package"
                                    " (pip install pypardiso); use 'superlu' or 'amg'") from None
        self._pp = pypardiso

    def solve(self, K, b, tol, near_null=None):
        return self._pp.spsolve(sp.csr_matrix(K), b)



class AutoSolver(LinearSolver):
    """lu_reuse, with PARDISO's LDL^T factors at any size when pypardiso is installed; without
    PARDISO, lu_reuse (SuperLU) below ``AUTO_AMG_MIN_EQ`` free equations and amg above.

    (Before, ``pardiso`` - a fresh unsymmetric factorisation per solve - was used above
    ``AUTO_AMG_MIN_EQ`` even with PARDISO's LDL^T available: the 66k-hexahedra bundle's
    Newton iterations then each paid a full factorisation.)

    Measured on 2 shared cores (benchmarks/fe_assembly.py, passive_block.py,
    bundle_bench.py), one solve: 5.2k dofs (5x5x50 block) superlu ~0.1 s, amg ~0.4 s;
    with partial pivoting superlu took 106 s at 21k dofs and > 17 min, > 5 GB at 67k.
    In symmetric mode with SuperLU's MMD ordering: 4.6 s at 26k (bundle 'medium') and
    120 s, 3.2 GB at 76k (bundle 'source'); with the nested dissection ordering
    (:mod:`fullfem.solve.ordering`, used from ``ND_MIN_EQ`` equations) 2.0 s and 22 s, 1.5 GB;
    amg takes ~6 s per Newton iteration at 76k (near incompressibility: 150-300 CG
    iterations; active tangents can be indefinite and CG then falls back to FGMRES).
    The direct LU is exact and robust, so it is used up to ``AUTO_AMG_MIN_EQ``, reused
    across Newton iterations and steps (:class:`ReusedLUSolver`: a 0.1 s load clamp of
    the 'source' fibre took 2.2 s instead of 6.6 s with a factorisation per iteration (0.7 s
    now, with the quadratic predictor of :class:`fullfem.specimen.protocols.StepControl`),
    same velocity to 1e-10; on the 'source' bundle a GMRES iteration costs one float32
    triangular solve, ~0.13 s, and a 0.1 s clamp at p = 0.3 takes 46 s). With pypardiso
    installed the LU path factors with PARDISO from ``PARDISO_MIN_EQ`` equations: on the
    25k-node block (67k dofs, benchmarks/fe_assembly.py) one solve takes 1.6 s (lu_reuse's
    first solve: float32 LDL^T by :mod:`fullfem.solve.pardiso` + FGMRES to 1e-8; median of 3 runs),
    3.3 s with pypardiso's spsolve (the ``pardiso`` solver; 2.7 s in an earlier run), SuperLU
    with nested dissection 12.9 s, amg 26-35 s with 303 CG iterations; the passive 2 %
    Newton step takes 6.1-7.0 s instead of 18.3 s; the source bundle's force-velocity curve
    3.1 min instead of 8.7 (benchmarks/bundle_bench.py).
    """

    name = "auto"
    iterative = True
    keeps_factors = True

    def __init__(self):
        self._lu = ReusedLUSolver()
        self._big = None

    def reset(self, seed=None) -> None:
        """Forget reusable state, or start from ``seed`` (see :meth:`ReusedLUSolver.reset`)."""
        self._lu.reset(seed)

    @property
    def n_factor(self) -> int:
        """Factorisations so far (of the LU path; see :class:`ReusedLUSolver`)."""
        return self._lu.n_factor

    @property
    def n_krylov(self) -> int:
        """Solves done by preconditioned GMRES alone so far (LU path)."""
        return self._lu.n_krylov

    @property
    def n_krylov_iterations(self) -> int:
        """Preconditioned GMRES iterations so far (LU path)."""
        return self._lu.n_krylov_iterations

    def _uses_lu(self, n_eq: int) -> bool:
        return n_eq < AUTO_AMG_MIN_EQ or self._lu.uses_pardiso(n_eq)

    def factor(self, K, near_null=None):
        """A seed for :meth:`reset` (LU factors) if K is solved by the LU, else None."""
        return self._lu.factor(K, near_null) if self._uses_lu(K.shape[0]) else None

    def solve(self, K, b, tol, near_null=None):
        if self._uses_lu(K.shape[0]):
            return self._lu.solve(K, b, tol, near_null)
        if self._big is None:
            self._big = AMGSolver()
        return self._big.solve(K, b, tol, near_null)


@dataclass
class LUSeed:
    """Factors a :class:`ReusedLUSolver` can start from (:meth:`ReusedLUSolver.reset`).

    The solver that holds it keeps it when it refactors (``keep_seed``, the default: a second
    factorisation in memory), so every release can start from it again; without ``keep_seed``,
    or when :meth:`ReusedLUSolver.factor` makes a new seed, ``lu`` becomes None and the owner
    computes a new seed.
    """

    lu: object
    n: int


REFINE_CYCLES = 2   # GMRES restarts on the true residual before ReusedLUSolver's direct fallback
ROUNDOFF_FLOOR_FACTOR = 10.0   # a restarted solve within this factor of its tolerance is at its roundoff floor


class ReusedLUSolver(LinearSolver):
    """Lazily refactored LU: the last factorisation preconditions GMRES on the next tangents.

    Between load steps of a protocol the tangent changes little, so the LU of an
    earlier tangent (:func:`symmetric_lu`) is an excellent preconditioner: a
    solve then costs a few triangular solves instead of a factorisation. When GMRES
    does not reach Newton's tolerance ``tol`` within ``max_krylov`` iterations (or the
    size changes) the current tangent is factored and solved directly. ``n_factor`` and
    ``n_krylov`` count the two kinds of solve, ``n_krylov_iterations`` the GMRES
    iterations. The next solve refactors (the LU is *stale*) when a solve needed more
    than ``stale_iterations``, or when the iterations beyond those of the solve with the
    fresh factors (of a seed: of its first solve) add up to ``factor_cost_iterations``, the
    cost of a factorisation in GMRES iterations (rent or buy, ``_drifted``; measured:
    ~30 on the 'coarse' bundle, 40-60 on 'medium' and 'source'). The decisions count iterations, not
    seconds, so that results do not depend on the machine's speed or load. Measured on
    the 'source' bundle with SuperLU factors, 0.1 s clamps (benchmarks/bundle_bench.py):
    p = 0.1/0.15/0.2 102/97/73 s before, 101/82/60 s with it, p = 0.3/0.4 46/35 -> 56/42 s
    (refactors that did not pay), p >= 0.5 about the same (32-20 -> 30-18 s). From
    ``single_min_eq`` equations (default ``SINGLE_MIN_EQ``) the factors are float32:
    measured on the 'source' bundle, a clamp tangent preconditioned by the seed LU needs
    the same GMRES iterations (3/7/9/12 for 1e-2/1e-4/1.7e-5/1e-6) in float32 as in
    float64, each 22 % faster, the factorisation takes 12 s instead of 22 s and half the
    memory (SuperLU); PARDISO's float32 factors solve in 0.032 s instead of 0.051 s and
    factor in 1.1 s instead of 1.9 s. GMRES refines to float64 accuracy. With PARDISO
    (from ``pardiso_min_eq`` equations) the same measurements give 0.1 s clamps of
    9-35 s (p = 0.9 ... 0.1) instead of 11-91 s with SuperLU. Refactoring keeps a seed
    (:class:`LUSeed`) it started from (``keep_seed``), so at most two factorisations are in
    memory: the source bundle's float32 factors take 264 MB (66M entries). Keeping the seed
    saves its recomputation in every release that refactors (the force-velocity curve of
    benchmarks/bundle_bench.py needs 14 instead of 18 factorisations, the same velocities to
    the 6 digits printed, at a peak of 1.53-1.58 GB), and a refactorisation beside a kept seed
    factors on the seed's PARDISO analysis (``PardisoLDL(share=...)``: two factorisations on
    one ordering and symbolic factorisation, instead of 0.4-0.8 s for an analysis of its own
    on the source bundle). The measurement history is in benchmarks/HISTORY.md.
    With ``keep_seed=False``, or factors larger than ``keep_seed_max_mb`` (default
    ``KEEP_SEED_MAX_MB``; the 4x bundle's load clamp peaked at 6720 MiB keeping them, 4559 MiB
    without), a refactorisation drops the seed and frees its memory, and the next release
    recomputes it.
    """

    name = "lu_reuse"
    iterative = True
    keeps_factors = True

    def reset(self, seed: LUSeed | None = None) -> None:
        """Forget the stored factorisation, so that what follows does not depend on the past;
        or start from ``seed`` (from :meth:`factor`, still holding its factors), so that
        what follows depends only on the seed."""
        self._seed = seed if seed is not None and seed.lu is not None else None
        self._lu, self._n = (None, -1) if self._seed is None else (seed.lu, seed.n)
        self._stale = False
        self._excess_its = 0
        self._baseline_its = None

    def factor(self, K, near_null=None) -> LUSeed:
        """Factor K now (it preconditions the next solves) and return the factors as a seed
        for :meth:`reset`; a seed given before is dropped (its ``lu`` becomes None)."""
        self._drop_seed()
        self._factor(K, near_null)
        self._seed = LUSeed(self._lu, self._n)
        return self._seed

    def __init__(self, max_krylov: int = 45, diag_pivot_thresh: float = 1e-3, single_min_eq: int | None = None,
                 stale_iterations: int = 20, factor_cost_iterations: int | None = None,
                 backend: str = "auto", pardiso_min_eq: int | None = None, keep_seed: bool = True,
                 keep_seed_max_mb: float = KEEP_SEED_MAX_MB):
        if backend not in ("auto", "superlu", "pardiso"):
            raise ValueError(f"ReusedLUSolver: backend must be 'auto', 'superlu' or 'pardiso', got {backend!r}")
        if backend == "pardiso" and not pardiso_available():
            raise LinearSolverError("ReusedLUSolver backend 'pardiso' needs pypardiso (pip install pypardiso)")
        self.backend = backend
        self.keep_seed = bool(keep_seed)
        self.keep_seed_max_mb = float(keep_seed_max_mb)
        self.pardiso_min_eq = PARDISO_MIN_EQ if pardiso_min_eq is None else int(pardiso_min_eq)
        self._pardiso = backend == "pardiso" or (backend == "auto" and pardiso_available())
        self.max_krylov = int(max_krylov)
        self.stale_iterations = int(stale_iterations)
        self._factor_cost = factor_cost_iterations
        self.diag_pivot_thresh = float(diag_pivot_thresh)
        self.single_min_eq = SINGLE_MIN_EQ if single_min_eq is None else int(single_min_eq)
        self._order = _Ordering()
        self._lu = None
        self._n = -1
        self._seed = None
        self._stale = False
        self._excess_its = 0             # GMRES iterations beyond the baseline since the LU was made
        self._baseline_its = None        # GMRES iterations of the fresh LU's solve (a seed's: its first)
        self.n_factor = 0
        self.n_krylov = 0
        self.n_krylov_iterations = 0     # preconditioned GMRES iterations, all solves
        self.last_iterations = 0
        self.last_backend = "none"       # factorisation of the last LU: pardiso_ldl or superlu
        self.last_dtype = "float64"
        self._double_sizes = set()       # sizes whose float32 factors failed to precondition

    def uses_pardiso(self, n_eq: int) -> bool:
        """Whether a tangent of ``n_eq`` equations is factored by PARDISO (else SuperLU)."""
        return self._pardiso and (self.backend == "pardiso" or n_eq >= self.pardiso_min_eq)

    @property
    def factor_cost_iterations(self) -> int:
        """A factorisation's cost in preconditioned GMRES iterations (the rent-or-buy price):
        given, or 20 with PARDISO factors, 60 with SuperLU's (12 s / 0.2 s on the 'source'
        bundle). With PARDISO's float32 factors a refactorisation (analysis reused) costs
        ~1.5 s and a GMRES iteration ~0.043 s on the 'source' bundle, a ratio of ~35, but
        a price of 40 instead of 20 gave the same clamp times (p = 0.1: 35.6 vs 35.5 s,
        p = 0.2: 21.0 vs 20.7 s), so the smaller price (fewer GMRES iterations) stays."""
        if self._factor_cost is not None:
            return int(self._factor_cost)
        return 20 if self.uses_pardiso(max(self._n, 0)) else 60

    def _factor(self, K, near_null=None, dtype=None):
        old, self._lu = self._lu, None           # free the old factors first (peak memory) ...
        if self._seed is not None and self._seed.lu is old:
            if self._keeps_seed():               # ... but a seed's, which stays for the next release
                old = None
            else:                                # ... including a seed's (its owner refactors)
                self._drop_seed()
        if dtype is None:
            single = K.shape[0] >= self.single_min_eq and K.shape[0] not in self._double_sizes
            dtype = np.float32 if single else np.float64
        reuse, old = (old if isinstance(old, PardisoLDL) else None), None
        # a kept seed's analysis serves the new factors too (one ordering and symbolic factorisation)
        share = self._seed.lu if self._seed is not None and isinstance(self._seed.lu, PardisoLDL) else None
        if self.uses_pardiso(K.shape[0]):
            try:                                 # PARDISO takes over the old analysis, or frees it
                self._lu = PardisoLDL(K, dtype, reuse=reuse, share=share)
            except PardisoError as e:            # e.g. a singular tangent: SuperLU decides
                warnings.warn(f"lu_reuse: {e}; factoring with SuperLU instead", RuntimeWarning, stacklevel=2)
        if reuse is not None:
            reuse.free()                         # (a no-op when PARDISO took it over)
        reuse = None
        if self._lu is None:
            self._lu = symmetric_lu(K, self.diag_pivot_thresh, self._order(K, near_null), dtype)
        self.last_backend = "pardiso_ldl" if isinstance(self._lu, PardisoLDL) else "superlu"
        self.last_dtype = np.dtype(dtype).name
        self._n = K.shape[0]
        self.n_factor += 1
        self._excess_its = 0
        self._baseline_its = None

    def _krylov(self, K, b, tol):
        """Flexible GMRES (:func:`fgmres`) preconditioned by the stored LU; returns (x, converged)."""
        x, its = fgmres(lambda v: matvec(K, v), self._lu.solve, b, tol, self.max_krylov)
        self.last_iterations = its
        self.n_krylov_iterations += its
        ok = bool(np.all(np.isfinite(x)) and np.linalg.norm(matvec(K, x) - b) <= 1.01 * tol * np.linalg.norm(b))
        return x, ok

    def _drop_seed(self) -> None:
        """Forget the current seed and mark it dropped (``lu`` None: its owner recomputes it)."""
        if self._seed is not None:
            self._seed.lu = None
            self._seed = None

    def _keeps_seed(self) -> bool:
        """Whether refactoring keeps the current seed's factors: ``keep_seed``, and the factors take
        at most ``keep_seed_max_mb`` (float entries, MB; keeping the 4x bundle's raised a single
        clamp's peak, for a next release that may never come, to 6720 from 4559 MiB)."""
        if not self.keep_seed or self._seed is None or self._seed.lu is None:
            return False
        lu = self._seed.lu
        return lu.nnz * np.dtype(lu.dtype).itemsize <= self.keep_seed_max_mb * 1e6

    def _drifted(self) -> bool:
        """Should the next solve refactor? Yes when the last solve needed more than
        ``stale_iterations``, or (rent or buy) when the iterations beyond the baseline have
        added up to ``factor_cost_iterations`` (twice that for a seed that refactoring would
        drop, see :meth:`_keeps_seed`: the next release would have to recompute it): a tangent
        that has drifted from the factored one (e.g. slow fibres whose SE went slack after a
        light-load release) then costs at most about twice the best choice made in hindsight.
        The baseline is the solve with the fresh factors (what a refactorisation would bring the
        count back to), at least 2; a seed's, factored without a solve, is its first solve.
        (With the first solve after the fresh one as the baseline, a p = 0.05 release, which
        refactors in its first, strongly nonlinear step, kept that LU for the whole clamp at
        6-15 iterations per solve: baseline 11.)"""
        its = self.last_iterations
        if self._baseline_its is None:
            self._baseline_its = max(2, its)
        self._excess_its += max(0, its - self._baseline_its)
        # refactoring a seed it drops costs twice: the next release has to recompute the seed
        dropped = self._seed is not None and self._lu is self._seed.lu and not self._keeps_seed()
        price = self.factor_cost_iterations * (2 if dropped else 1)
        return its > self.stale_iterations or self._excess_its > price

    def solve(self, K, b, tol, near_null=None):
        n = K.shape[0]
        if not np.linalg.norm(b) > 0.0:
            return np.zeros(n)
        tol = max(float(tol), 1e-14)
        if self._lu is not None and self._n == n and not self._stale:
            x, ok = self._krylov(K, b, tol)
            if ok:
                self.n_krylov += 1
                self._stale = self._drifted()
                return x
        self._stale = False
        self._factor(K, near_null)
        # the fresh LU (small pivot threshold) is checked too and refined by GMRES if needed;
        # float32 factors that cannot reach the tolerance (an ill-conditioned tangent: a slender
        # body's soft modes) are redone in float64, from then on for this size; if even that
        # falls short, GMRES restarts on the true residual (a residual at its roundoff floor,
        # within ROUNDOFF_FLOOR_FACTOR of the tolerance, is accepted); beyond that (unsuitable
        # diagonal pivots) the robust direct solve decides
        x, ok = self._krylov(K, b, tol)
        if not ok and self.last_dtype == "float32":
            self._double_sizes.add(n)
            self._factor(K, near_null, np.float64)
            x, ok = self._krylov(K, b, tol)
        if not ok and np.all(np.isfinite(x)):
            x, ok = self._restarted(K, b, x, tol)
        if ok:
            self._baseline_its = max(2, self.last_iterations)     # the fresh factors' count
            return x
        self._lu = None
        return SuperLUSolver().solve(K, b, tol, near_null)

    def _restarted(self, K, b, x, tol, cycles: int = REFINE_CYCLES):
        """Up to ``cycles`` more GMRES cycles on the true residual of ``x`` (restarted GMRES,
        on the fresh factors), before the robust direct solve. Converged when the true residual
        meets ``tol``, or comes within :data:`ROUNDOFF_FLOOR_FACTOR` of it: at an accurate
        tolerance (1e-10, Newton's accurate retry) an ill-conditioned tangent's true residual
        stops at its roundoff floor just above it. Measured on the 20 x 20 x 200 passive block's
        first step: fresh float32 factors 1.87e-10, float64 1.38e-10, restarted 1.18e-10, and
        the SuperLU solve that followed 3.44e-10, in 90 s of the step's 156-167 s. Returns
        (x, converged)."""
        nb = float(np.linalg.norm(b))
        r = b - matvec(K, x)                   # the true residual, one product per cycle
        nr = float(np.linalg.norm(r))
        for _ in range(cycles):
            if not nr > 1.01 * tol * nb:
                return x, True
            dx, its = fgmres(lambda v: matvec(K, v), self._lu.solve, r, min(0.5, tol * nb / nr), self.max_krylov)
            self.last_iterations += its
            self.n_krylov_iterations += its
            if not np.all(np.isfinite(dx)):
                break
            x = x + dx
            r = b - matvec(K, x)
            nr = float(np.linalg.norm(r))
        return x, bool(nr <= 1.01 * ROUNDOFF_FLOOR_FACTOR * tol * nb)


LINEAR_SOLVERS = {"superlu": SuperLUSolver, "superlu_sym": SuperLUSolver, "lu_reuse": ReusedLUSolver, "amg": AMGSolver, "pardiso": PardisoSolver, "auto": AutoSolver}
DEFAULT_LINEAR_SOLVER = "auto"


def make_linear_solver(name: str = DEFAULT_LINEAR_SOLVER):
    """A :class:`LinearSolver` by name (a key of :data:`LINEAR_SOLVERS`), or ``name`` itself if
    it is already one."""
    if isinstance(name, LinearSolver):
        return name
    if not isinstance(name, str):
        raise LinearSolverError(f"linear_solver must be a name ({sorted(LINEAR_SOLVERS)}) or a "
                                f"fullfem.solve.linear.LinearSolver, got {type(name).__name__}")
    try:
        return LINEAR_SOLVERS[name]()
    except KeyError:
        raise LinearSolverError(f"unknown linear solver '{name}'; known: {sorted(LINEAR_SOLVERS)}") from None


def rigid_body_modes(x: np.ndarray) -> np.ndarray:
    """(3 n, 6) translations and rotations about the centroid at points ``x`` (n, 3), node-major."""
    x = x - x.mean(axis=0)
    n = x.shape[0]
    B = np.zeros((n, 3, 6))
    for i in range(3):
        B[:, i, i] = 1.0
    B[:, 0, 3], B[:, 1, 3] = -x[:, 1], x[:, 0]      # about z
    B[:, 1, 4], B[:, 2, 4] = -x[:, 2], x[:, 1]      # about x
    B[:, 0, 5], B[:, 2, 5] = x[:, 2], -x[:, 0]      # about y
    return B.reshape(3 * n, 6)
