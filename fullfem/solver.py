"""Newton-Raphson with backtracking line search, and pluggable linear solvers.

Linear solvers (``make_linear_solver(name)``):

- ``superlu``: scipy ``splu`` with ``permc_spec="MMD_AT_PLUS_A"`` (direct).
- ``amg``: pyamg smoothed aggregation with the six rigid-body modes as
  near-null space, as a preconditioner of CG; the CG tolerance follows the
  Newton residual (inexact Newton, see :func:`linear_tolerance`).
- ``pardiso``: pypardiso (MKL PARDISO) if importable, else :class:`LinearSolverError`.
- ``auto``: superlu below ``AUTO_AMG_MIN_EQ`` free equations, amg above
  (measured with ``benchmarks/fe_assembly.py``).

Examples
--------
>>> import numpy as np, scipy.sparse as sp
>>> K = sp.csr_matrix(np.array([[4.0, 1.0], [1.0, 3.0]]))
>>> x = make_linear_solver("superlu").solve(K, np.array([1.0, 2.0]), 1e-10)
>>> np.allclose(K @ x, [1.0, 2.0])
True
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

AUTO_AMG_MIN_EQ = 30000


class ConvergenceError(RuntimeError):
    """Newton did not converge; ``info`` holds where/when (step, time, iterations, residuals)."""

    def __init__(self, message: str, info: dict):
        super().__init__(message)
        self.info = info


class LinearSolverError(RuntimeError):
    """A linear solver is unavailable or failed."""


class SuperLUSolver:
    """Sparse LU (scipy SuperLU) with MMD ordering on A^T + A."""

    name = "superlu"

    def solve(self, K, b, tol, near_null=None):
        lu = spla.splu(K.tocsc(), permc_spec="MMD_AT_PLUS_A")
        return lu.solve(b)


class AMGSolver:
    """pyamg smoothed aggregation (rigid-body near-null space) preconditioned CG."""

    name = "amg"

    def __init__(self, max_iter: int = 500):
        import pyamg  # noqa: F401  (fail early if missing)
        self.max_iter = max_iter
        self.last_iterations = 0

    def solve(self, K, b, tol, near_null=None):
        import pyamg
        ml = pyamg.smoothed_aggregation_solver(K, B=near_null, symmetry="symmetric",
                                               strength=("symmetric", {"theta": 0.0}),
                                               smooth="jacobi", max_coarse=500)
        res = []
        x = ml.solve(b, tol=tol, accel="cg", maxiter=self.max_iter, residuals=res)
        self.last_iterations = len(res) - 1
        if res[-1] > tol * max(res[0], 1e-300) * 10.0:
            raise LinearSolverError(f"amg+cg did not reach rel. tol {tol:.1e} in {self.max_iter}"
                                    f" iterations (rel. residual {res[-1] / res[0]:.2e})")
        return x


class PardisoSolver:
    """MKL PARDISO through pypardiso."""

    name = "pardiso"

    def __init__(self):
        try:
            import pypardiso
        except ImportError:
            raise LinearSolverError("linear solver 'pardiso' needs the pypardiso package"
                                    " (pip install pypardiso); use 'superlu' or 'amg'") from None
        self._pp = pypardiso

    def solve(self, K, b, tol, near_null=None):
        return self._pp.spsolve(sp.csr_matrix(K), b)


class AutoSolver:
    """superlu for small systems, amg for large ones."""

    name = "auto"

    def __init__(self):
        self._lu = SuperLUSolver()
        self._amg = None

    def solve(self, K, b, tol, near_null=None):
        if K.shape[0] < AUTO_AMG_MIN_EQ:
            return self._lu.solve(K, b, tol)
        if self._amg is None:
            self._amg = AMGSolver()
        return self._amg.solve(K, b, tol, near_null)


LINEAR_SOLVERS = {"superlu": SuperLUSolver, "amg": AMGSolver, "pardiso": PardisoSolver, "auto": AutoSolver}
DEFAULT_LINEAR_SOLVER = "auto"


def make_linear_solver(name: str = DEFAULT_LINEAR_SOLVER):
    """A linear solver object by name: superlu | amg | pardiso | auto."""
    if not isinstance(name, str):
        return name                        # already a solver object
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


def linear_tolerance(res: float, ref: float, rtol: float) -> float:
    """Relative tolerance of an iterative solve at Newton residual ``res`` (reference ``ref``).

    The loosest tolerance that keeps Newton quadratic (0.1 res/ref) or finishes the
    step (0.1 rtol ref/res), capped at 1e-2.
    """
    r = res / max(ref, 1e-300)
    return float(min(1e-2, max(0.1 * r, 0.1 * rtol / max(r, 1e-300), 1e-14)))


@dataclass
class NewtonRecord:
    """Iteration record of one Newton solve (residual norms in nN, increments in um)."""

    residuals: list = field(default_factory=list)       # ||R_free|| per iterate
    increments: list = field(default_factory=list)      # ||du|| per iteration
    steps: list = field(default_factory=list)           # accepted line-search factors
    reference: float = 0.0
    iterations: int = 0
    converged: bool = False
    t_assembly: float = 0.0
    t_solve: float = 0.0
    t_total: float = 0.0

    @property
    def relative_residuals(self) -> np.ndarray:
        return np.asarray(self.residuals) / max(self.reference, 1e-300)


def newton(evaluate, U0, free, linear_solver, *, dU_presc=None, presc=None, rtol=1e-8, utol=1e-4,
           atol=1e-12, max_iter=25, max_backtracks=6, near_null=None, where=""):
    """Solve R(U) = 0 on the free equations by Newton-Raphson with backtracking.

    Parameters
    ----------
    evaluate : callable ``evaluate(U, want_K) -> (R, K, Kfp, ref, ok)`` with R the
        residual on the free equations (nN), K the free-free tangent (CSR) or None,
        Kfp the free-prescribed block (CSR) or None, ref a force scale (nN) for the
        relative criterion, ok False if the state is inadmissible (inverted element,
        failed CE update).
    U0 : initial equation vector (an equilibrium state, e.g. the last committed one);
        not modified.
    free : integer indices of the free equations.
    dU_presc, presc : increments (um) of the prescribed equations ``presc``; the first
        iteration applies them with the linearised response of the free equations,
        ``K_ff du_f = -(R + K_fp dU_presc)`` (a consistent Dirichlet predictor).
    rtol, utol : converged when ||R|| <= rtol max(ref, ||R_1||) (or <= atol) and the
        last increment ||du|| <= utol max(||U||, 1 um).

    Returns
    -------
    U, record : solution and :class:`NewtonRecord`.

    Raises
    ------
    ConvergenceError if not converged in ``max_iter`` iterations or the line
    search fails; ``info`` holds ``where`` and the residual sequence.
    """
    t0 = time.perf_counter()
    rec = NewtonRecord()
    U = U0.copy()
    ta = time.perf_counter()
    R, K, Kfp, ref, ok = evaluate(U, True)
    rec.t_assembly += time.perf_counter() - ta
    if not ok:
        raise ConvergenceError(f"{where}: inadmissible initial state (inverted element or CE failure)",
                               {"where": where, "iterations": 0, "residuals": []})
    rnorm = float(np.linalg.norm(R))
    jump = dU_presc is not None and presc is not None and presc.size and np.any(dU_presc != 0)
    rhs_extra = (Kfp @ dU_presc) if jump else None
    r0 = rnorm if not jump else float(np.linalg.norm(R + rhs_extra))
    rec.reference = max(ref, r0)
    rec.residuals.append(r0)
    du_ok = True

    def fail(msg):
        rec.t_total = time.perf_counter() - t0
        raise ConvergenceError(f"{where}: {msg}; relative residuals "
                               f"{np.array2string(rec.relative_residuals, precision=2)}",
                               {"where": where, "iterations": rec.iterations,
                                "residuals": list(rec.residuals), "record": rec})

    while True:
        if not jump:
            rec.reference = max(rec.reference, ref)
            if (rnorm <= rtol * rec.reference or rnorm <= atol) and du_ok:
                rec.converged = True
                break
        if rec.iterations >= max_iter:
            fail(f"Newton did not converge in {max_iter} iterations")
        rec.iterations += 1
        ts = time.perf_counter()
        b = -R if not jump else -(R + rhs_extra)
        bnorm = float(np.linalg.norm(b))
        tol = linear_tolerance(bnorm, rec.reference, rtol)
        try:
            du = linear_solver.solve(K, b, tol, near_null)
        except (LinearSolverError, RuntimeError) as exc:
            fail(f"linear solve failed ({exc})")
        rec.t_solve += time.perf_counter() - ts
        eta = 1.0
        for bt in range(max_backtracks + 1):
            Ut = U.copy()
            Ut[free] += eta * du
            if jump:
                Ut[presc] += dU_presc
            ta = time.perf_counter()
            Rt, Kt, Kfpt, reft, okt = evaluate(Ut, True)
            rec.t_assembly += time.perf_counter() - ta
            rt = float(np.linalg.norm(Rt)) if okt else np.inf
            if jump and okt:                      # the predictor is taken as it is
                break
            if rt <= (1.0 - 1e-4 * eta) * bnorm or (okt and rt <= rtol * rec.reference):
                break
            if bt == max_backtracks:
                if okt and rt < 10.0 * bnorm:       # accept a non-decreasing step rather than stall
                    break
                fail(f"line search failed at iteration {rec.iterations}")
            if jump:                               # inadmissible predictor: scale the free part
                eta *= 0.5
                continue
            eta *= 0.5 if not okt else max(0.1, min(0.5, 0.5 * bnorm ** 2 / (rt ** 2 + bnorm ** 2)))
        jump = False
        U, R, K, Kfp, ref, rnorm = Ut, Rt, Kt, Kfpt, reft, rt
        dn = eta * float(np.linalg.norm(du))
        rec.increments.append(dn)
        rec.steps.append(eta)
        rec.residuals.append(rnorm)
        du_ok = dn <= utol * max(float(np.linalg.norm(U[free])), 1.0)
    rec.t_total = time.perf_counter() - t0
    return U, rec
