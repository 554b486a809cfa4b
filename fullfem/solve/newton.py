"""Newton-Raphson with backtracking line search on the free equations; the linear solves
are done by a :class:`fullfem.solve.linear.LinearSolver`."""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from fullfem.solve.linear import LinearSolverError


class ConvergenceError(RuntimeError):
    """Newton did not converge; ``info`` holds where/when (step, time, iterations, residuals)."""

    def __init__(self, message: str, info: dict):
        super().__init__(message)
        self.info = info


def linear_tolerance(res: float, ref: float, rtol: float) -> float:
    """Relative tolerance of an iterative solve at Newton residual ``res`` (reference ``ref``).

    The loosest tolerance that keeps Newton quadratic (0.1 res/ref) or finishes the
    step (0.3 rtol ref/res: the linear error then leaves 0.3 rtol of residual, so one
    iteration from a good predictor converges), capped at 1e-2.
    """
    r = res / max(ref, 1e-300)
    return float(min(1e-2, max(0.1 * r, 0.3 * rtol / max(r, 1e-300), 1e-14)))


@dataclass
class NewtonRecord:
    """Iteration record of one Newton solve (residual norms in nN, increments in um)."""

    # ||R_free|| per iterate; with a Dirichlet predictor residuals[0] = ||R_0 + K_fp dU_p||
    residuals: list = field(default_factory=list)
    increments: list = field(default_factory=list)      # ||du|| per iteration
    steps: list = field(default_factory=list)           # accepted line-search factors
    reference: float = 0.0
    iterations: int = 0
    converged: bool = False
    t_assembly: float = 0.0
    t_solve: float = 0.0
    t_total: float = 0.0
    accurate_retry: bool = False       # solved again with accurate linear solves after stagnating
    first_attempt_iterations: int = 0  # iterations of the abandoned first attempt
    tangents: int = 0                  # tangent evaluations
    reused_tangent: str = ""           # K_start: "" not given, "kept" its step accepted, "rejected"

    @property
    def relative_residuals(self) -> np.ndarray:
        return np.asarray(self.residuals) / max(self.reference, 1e-300)


ACCURATE_LINEAR_RTOL = 1e-10   # relative tolerance of every linear solve in Newton's accurate retry


def newton(evaluate, U0, free, linear_solver, *, dU_presc=None, presc=None, rtol=1e-8, utol=1e-4,
           atol=1e-12, max_iter=25, max_backtracks=6, near_null=None, where="", retry_accurate=True,
           K_start=None):
    """Solve R(U) = 0 on the free equations by Newton-Raphson with backtracking.

    Linear solves are inexact where the solver is iterative (``linear_solver.iterative``,
    e.g. ``lu_reuse`` or ``amg``): their tolerance follows the residual
    (:func:`linear_tolerance`). Along soft modes of the tangent (a slender specimen's
    lateral bending and torsion with free grips: eigenvalues ~1e-5 of the axial ones) the
    linear error of such a solve becomes a large displacement error, whose geometric
    nonlinearity the next Newton steps cannot remove (the exact Newton step then overshoots
    and the line search stalls at factors ~0.01; measured on the free-grip Mooney-Rivlin
    block of ``benchmarks/passive_block.py``). So Newton *detects stagnation* (two
    consecutive line-search cuts, or two iterations that each keep more than half of the
    residual) and, with ``retry_accurate``, solves the step once more from ``U0`` with
    every linear solve to ``ACCURATE_LINEAR_RTOL`` (``record.accurate_retry`` is then True
    and ``record.first_attempt_iterations`` counts the abandoned iterations).

    Parameters
    ----------
    evaluate : callable ``evaluate(U, want_K) -> (R, K, Kfp, ref, ok)`` with R the
        residual on the free equations (nN), K the free-free tangent (CSR) or None,
        Kfp the free-prescribed block (CSR) or None, ref a force scale (nN) for the
        relative criterion, ok False if the state is inadmissible (inverted element,
        failed CE update). Trial points of the line search are evaluated with
        ``want_K=False``; the tangent is computed only where another iteration follows.
    U0 : initial equation vector (an equilibrium state, e.g. the last committed one);
        not modified.
    free : integer indices of the free equations.
    dU_presc, presc : increments (um) of the prescribed equations ``presc``; the first
        iteration applies them with the linearised response of the free equations,
        ``K_ff du_f = -(R + K_fp dU_presc)`` (a consistent Dirichlet predictor).
    rtol, utol : converged when ||R|| <= rtol max(ref, ||R_1||) (or <= atol) and the
        last increment ||du|| <= utol max(||U||, 1 um).
    K_start : optional free-free tangent of an earlier state (e.g. the previous load step's)
        for the first iteration (a modified-Newton iteration): U0 is then evaluated without
        the tangent, which a step that converges there never needs; the first increment
        solves with K_start and is kept if it decreases the residual (sufficient decrease,
        no line search), else discarded; every later iteration evaluates the tangent.
        Ignored with a Dirichlet jump (``dU_presc``) and in the accurate retry.

    Returns
    -------
    U, record : solution and :class:`NewtonRecord`.

    Raises
    ------
    ConvergenceError if not converged in ``max_iter`` iterations or the line
    search fails (also after the accurate retry); ``info`` holds ``where`` and the
    residual sequence.
    """
    kw = dict(dU_presc=dU_presc, presc=presc, rtol=rtol, utol=utol, atol=atol, max_iter=max_iter,
              max_backtracks=max_backtracks, near_null=near_null, where=where)
    inexact = bool(linear_solver.iterative)
    try:
        return _newton(evaluate, U0, free, linear_solver, tol_cap=None, detect_stagnation=inexact and retry_accurate,
                       K_start=K_start, **kw)
    except ConvergenceError as exc:
        if not (inexact and retry_accurate) or exc.info.get("reason") == "inadmissible":
            raise
        first = exc.info.get("record")
    U, rec = _newton(evaluate, U0, free, linear_solver, tol_cap=ACCURATE_LINEAR_RTOL, detect_stagnation=False,
                     K_start=None, **kw)
    rec.accurate_retry = True
    rec.first_attempt_iterations = first.iterations if first is not None else 0
    rec.t_total += first.t_total if first is not None else 0.0
    return U, rec


def _newton(evaluate, U0, free, linear_solver, *, dU_presc, presc, rtol, utol, atol, max_iter,
            max_backtracks, near_null, where, tol_cap, detect_stagnation, K_start):
    """One Newton attempt of :func:`newton`; every linear tolerance is capped at ``tol_cap``
    (None: no cap), and with ``detect_stagnation`` a stalling iteration fails at once."""
    t0 = time.perf_counter()
    rec = NewtonRecord()
    U = U0.copy()
    jump = dU_presc is not None and presc is not None and presc.size and np.any(dU_presc != 0)
    K_reuse = None if jump else K_start
    ta = time.perf_counter()
    R, K, Kfp, ref, ok = evaluate(U, K_reuse is None)
    rec.tangents += K_reuse is None
    rec.t_assembly += time.perf_counter() - ta
    if not ok:
        raise ConvergenceError(f"{where}: inadmissible initial state (inverted element or CE failure)",
                               {"where": where, "iterations": 0, "residuals": [], "reason": "inadmissible"})
    rnorm = float(np.linalg.norm(R))
    rhs_extra = (Kfp @ dU_presc) if jump else None
    r0 = rnorm if not jump else float(np.linalg.norm(R + rhs_extra))
    rec.reference = max(ref, r0)
    rec.residuals.append(r0)
    du_ok = True

    def fail(msg, reason="diverged"):
        rec.t_total = time.perf_counter() - t0
        raise ConvergenceError(f"{where}: {msg}; relative residuals "
                               f"{np.array2string(rec.relative_residuals, precision=2)}",
                               {"where": where, "iterations": rec.iterations, "reason": reason,
                                "residuals": list(rec.residuals), "record": rec})

    n_stalled = 0                      # consecutive iterations that cut the step or kept > half the residual

    while True:
        if not jump:
            rec.reference = max(rec.reference, ref)
            if (rnorm <= rtol * rec.reference or rnorm <= atol) and du_ok:
                rec.converged = True
                break
        if rec.iterations >= max_iter:
            fail(f"Newton did not converge in {max_iter} iterations")
        reused = K is None and K_reuse is not None
        if reused:                     # a modified-Newton iteration with an earlier tangent
            K, K_reuse = K_reuse, None
        elif K is None:                # trial points are evaluated without the tangent (3x cheaper)
            ta = time.perf_counter()
            R, K, Kfp, ref, ok = evaluate(U, True)
            rec.tangents += 1
            rec.t_assembly += time.perf_counter() - ta
        rec.iterations += 1
        ts = time.perf_counter()
        b = -R if not jump else -(R + rhs_extra)
        bnorm = float(np.linalg.norm(b))
        # the Dirichlet predictor is solved accurately: it sets up the whole step
        tol = 1e-6 if jump else linear_tolerance(bnorm, rec.reference, rtol)
        if tol_cap is not None:
            tol = min(tol, tol_cap)
        try:
            du = linear_solver.solve(K, b, tol, near_null)
        except (LinearSolverError, RuntimeError) as exc:
            if not reused:
                fail(f"linear solve failed ({exc})")
            du = None                                  # the earlier tangent failed: evaluate it here
        rec.t_solve += time.perf_counter() - ts
        eta = 1.0
        if reused:                                     # no line search: kept or discarded whole
            rt = np.inf
            if du is not None:
                Ut = U.copy()
                Ut[free] += du
                ta = time.perf_counter()
                Rt, Kt, Kfpt, reft, okt = evaluate(Ut, False)
                rec.t_assembly += time.perf_counter() - ta
                rt = float(np.linalg.norm(Rt)) if okt else np.inf
            if not rt <= (1.0 - 1e-4) * bnorm:
                rec.reused_tangent, K = "rejected", None    # U stays; the next iteration evaluates K there
                continue
            rec.reused_tangent = "kept"
        for bt in range(0 if reused else max_backtracks + 1):
            Ut = U.copy()
            Ut[free] += eta * du
            if jump:
                Ut[presc] += dU_presc
            ta = time.perf_counter()
            Rt, Kt, Kfpt, reft, okt = evaluate(Ut, False)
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
        was_jump, jump = jump, False
        stalled = not (was_jump or reused) and (eta < 1.0 or rt > 0.5 * bnorm)
        U, R, K, Kfp, ref, rnorm = Ut, Rt, Kt, Kfpt, reft, rt
        dn = eta * float(np.linalg.norm(du))
        rec.increments.append(dn)
        rec.steps.append(eta)
        rec.residuals.append(rnorm)
        du_ok = dn <= utol * max(float(np.linalg.norm(U[free])), 1.0)
        n_stalled = n_stalled + 1 if stalled else 0
        if detect_stagnation and n_stalled >= 2 and not (rnorm <= rtol * max(rec.reference, ref) or rnorm <= atol):
            fail(f"Newton stagnated at iteration {rec.iterations}", reason="stagnated")
    rec.t_total = time.perf_counter() - t0
    return U, rec
