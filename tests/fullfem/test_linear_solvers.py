"""Linear solvers: the LinearSolver interface, reused (float32) LU factors and their
refactorisation rules."""
import numpy as np
import pytest

from fe_cases import block_tangent, uniaxial_problem
from fullfem.fe.problem import ProblemError
from fullfem.solve.linear import LinearSolverError, make_linear_solver


def test_single_precision_lu_preconditions_to_double_accuracy():
    from fullfem.solve.linear import ReusedLUSolver, symmetric_lu
    K, nn = block_tangent()
    b = np.random.default_rng(5).standard_normal(K.shape[0])
    lu32 = symmetric_lu(K, 0.0, None, np.float32)
    x32 = lu32.solve(b)
    assert x32.dtype == np.float64 and np.linalg.norm(K @ x32 - b) > 1e-9 * np.linalg.norm(b)
    r = ReusedLUSolver(single_min_eq=1)                        # float32 factors at any size
    x = r.solve(K, b, 1e-10, nn)
    assert r._lu.dtype == np.float32
    assert np.linalg.norm(K @ x - b) <= 1.01e-10 * np.linalg.norm(b)


def test_reused_lu_refactors_once_drift_has_cost_a_factorisation(monkeypatch):
    """Rent or buy: GMRES iterations beyond the baseline (the solve with the fresh factors, or
    for a seed the first solve), summed since the LU was made,
    trigger a refactorisation when they exceed the factorisation's cost in iterations; a
    single solve above ``stale_iterations`` does at once. Counts only: deterministic."""
    from fullfem.solve.linear import ReusedLUSolver
    K, nn = block_tangent()
    b = np.random.default_rng(6).standard_normal(K.shape[0])

    def run(seq, seed=False, **kw):
        r = ReusedLUSolver(**kw)
        if seed:
            r.reset(r.factor(K, nn))
        else:
            r.solve(K, b, 1e-10, nn)
        its = iter(seq)

        def fake_krylov(K_, b_, tol):
            r.last_iterations = next(its)
            return np.zeros_like(b_), True
        monkeypatch.setattr(r, "_krylov", fake_krylov)
        stale = []
        for _ in seq[:-1]:
            r.solve(K, b, 1e-8, nn)
            stale.append(r._stale)
        n = r.n_factor
        r.solve(K, b, 1e-8, nn)                    # after a stale flag: refactors, count reset
        assert r.n_factor == n + stale[-1] and (not stale[-1] or r._excess_its == 0)
        return stale
    # baseline 2 (the fresh solve's 1 iteration, at least 2), then 1, 11, 21, 31, 41 > 35
    assert run([3, 13, 13, 13, 13, 3], factor_cost_iterations=35) == [False] * 4 + [True]
    assert run([3, 21, 3], stale_iterations=20) == [False, True]
    # solves no worse than the fresh one never refactor, even if a factorisation were free
    assert run([2, 2, 2, 2, 2], factor_cost_iterations=0) == [False] * 4
    # a kept seed costs what any factorisation does: 10 ... 40 > 35
    assert run([3] + [13] * 4 + [3], seed=True, factor_cost_iterations=35) == [False] * 4 + [True]
    # a seed that refactoring drops costs twice (the next release would recompute it): 10 ... 80 > 70
    assert run([3] + [13] * 8 + [3], seed=True, factor_cost_iterations=35, keep_seed=False) == [False] * 8 + [True]


@pytest.mark.parametrize("keep, max_mb", [(True, 512.0), (False, 512.0), (True, 0.0)])
def test_a_kept_seed_survives_refactorisation(keep, max_mb):
    """With ``keep_seed`` (default) a refactorisation leaves the seed's factors alone, so the next
    release starts from them again; without it, or with factors above ``keep_seed_max_mb``, they
    are freed and the seed is marked dropped."""
    from fullfem.solve.linear import ReusedLUSolver
    K, nn = block_tangent()
    b = np.random.default_rng(7).standard_normal(K.shape[0])
    r = ReusedLUSolver(keep_seed=keep, keep_seed_max_mb=max_mb)
    keep = keep and max_mb > 0
    seed = r.factor(K, nn)
    r.reset(seed)
    x0 = seed.lu.solve(b)
    r._stale = True                                # the next solve refactors
    x = r.solve(K, b, 1e-10, nn)
    assert r.n_factor == 2 and r._lu is not seed.lu
    assert np.linalg.norm(K @ x - b) <= 1.01e-10 * np.linalg.norm(b)
    if keep:
        assert np.array_equal(seed.lu.solve(b), x0)          # still the seed's own factors
        r.reset(seed)
        assert r._lu is seed.lu
    else:
        assert seed.lu is None
    new = r.factor(K, nn)                         # a new seed replaces (and drops) the old one
    assert seed.lu is None and new.lu is not None


def test_reused_lu_drift_is_counted_from_the_solve_with_fresh_factors(monkeypatch):
    """After a refactorisation the baseline is the iteration count of the solve with the fresh
    factors (the best this LU does), not that of the next solve: a light-load release refactors
    while Newton's tangent still changes fast, and later solves that each need several
    iterations more than the fresh one must add up to a refactorisation (at p = 0.05 the
    baseline of the next solve, 11, had kept one LU for the whole clamp at 6-15 iterations
    per solve)."""
    from fullfem.solve.linear import ReusedLUSolver
    K, nn = block_tangent()
    b = np.random.default_rng(7).standard_normal(K.shape[0])
    r = ReusedLUSolver(factor_cost_iterations=20)
    its = iter([2, 11, 10, 8, 2])

    def fake_krylov(K_, b_, tol):
        r.last_iterations = next(its)
        return np.zeros_like(b_), True
    monkeypatch.setattr(r, "_krylov", fake_krylov)
    r.solve(K, b, 1e-8, nn)                        # factors, then the fresh solve: 2 iterations
    assert r.n_factor == 1 and r._baseline_its == 2
    stale = []
    for _ in range(3):                             # excess 9, 17, 23 > 20
        r.solve(K, b, 1e-8, nn)
        stale.append(r._stale)
    assert stale == [False, False, True]
    r.solve(K, b, 1e-8, nn)
    assert r.n_factor == 2


def test_float32_factors_that_cannot_precondition_are_redone_in_float64(monkeypatch):
    """Float32 factors of an ill-conditioned tangent (a slender block's soft modes) may not
    reach the tolerance (here simulated): lu_reuse refactors in float64, and keeps float64 for
    that size from then on, instead of falling back to a direct SuperLU solve."""
    from fullfem.solve.linear import ReusedLUSolver
    K, nn = block_tangent()
    b = np.random.default_rng(9).standard_normal(K.shape[0])
    r = ReusedLUSolver(single_min_eq=10, backend="superlu")
    real = ReusedLUSolver._krylov

    def krylov(self, K_, b_, tol):
        x, ok = real(self, K_, b_, tol)
        return x, ok and self.last_dtype == "float64"        # float32 factors "fail"
    monkeypatch.setattr(ReusedLUSolver, "_krylov", krylov)
    x = r.solve(K, b, 1e-10, nn)
    assert np.linalg.norm(K @ x - b) <= 1.01e-10 * np.linalg.norm(b)
    assert r.last_dtype == "float64" and r.n_factor == 2 and K.shape[0] in r._double_sizes
    r.reset()
    r.solve(K, b, 1e-10, nn)                                  # the next factorisation: float64 at once
    assert r.n_factor == 3 and r.last_dtype == "float64"


def test_linear_solver_interface_and_problem_solver_methods():
    """Every named solver implements LinearSolver; Problem seeds, resets and clocks through
    its own methods; a non-solver object is refused with an error naming what was given."""
    from fullfem.solve.linear import LINEAR_SOLVERS, LinearSolver
    for name in LINEAR_SOLVERS:
        if name == "pardiso":
            continue                                    # needs pypardiso
        s = make_linear_solver(name)
        assert isinstance(s, LinearSolver) and s.name in (name, "superlu")
        assert make_linear_solver(s) is s
    with pytest.raises(LinearSolverError, match="got dict"):
        make_linear_solver({"solve": None})
    mesh, prob, grip = uniaxial_problem(n=(2, 2, 4), solver="lu_reuse")
    seed = prob.factor_tangent(1e-3, 0.0)
    assert seed is not None and prob.linear_solver.n_factor == 1
    prob.reset_solver(seed)
    prob.set_displacement(grip, 1.0)
    prob.step(dt=1.0, rtol=1e-10)
    assert prob.linear_solver.n_factor == 1                     # the seed preconditioned the step
    prob.reset_time(0.0)
    assert prob.time == 0.0
    with pytest.raises(ProblemError, match="must be finite"):
        prob.reset_time(float("nan"))
    mesh, prob2, _ = uniaxial_problem(n=(2, 2, 4), solver="superlu")
    assert prob2.factor_tangent(1e-3) is None                   # keeps no factors


def test_parallel_csr_matvec_equals_scipy_bit_for_bit():
    """fullfem.solve.csr.matvec (rows in parallel above PARALLEL_MIN_NNZ entries) sums each row
    in scipy's order: the same product bit for bit, empty rows included, and scipy's below."""
    import scipy.sparse as sp
    from fullfem.solve.csr import PARALLEL_MIN_NNZ, matvec
    rng = np.random.default_rng(3)
    K = sp.random(3000, 3000, density=0.04, format="csr", random_state=4)
    K = sp.diags(np.where(rng.random(3000) < 0.05, 0.0, 1.0)) @ K        # some empty rows
    K = K.tocsr()
    assert K.nnz >= PARALLEL_MIN_NNZ and (np.diff(K.indptr) == 0).any()
    x = rng.standard_normal(3000)
    assert np.array_equal(matvec(K, x), K @ x)
    small = K[:200, :200].tocsr()
    assert small.nnz < PARALLEL_MIN_NNZ and np.array_equal(matvec(small, x[:200]), small @ x[:200])


def test_a_fresh_lu_short_of_the_tolerance_restarts_gmres_before_the_direct_fallback(monkeypatch):
    """When GMRES on fresh factors stops short of the tolerance on the true residual (its own
    estimate met it: an ill-conditioned tangent at Newton's accurate tolerance), the solver
    restarts GMRES on the true residual before falling back to the direct SuperLU solve (which
    took 90 s on the 20 x 20 x 200 passive block, for a residual 3x worse than GMRES's); a solve
    that stays far from the tolerance still falls back."""
    import fullfem.solve.linear as L
    K, nn = block_tangent()
    b = np.random.default_rng(7).standard_normal(K.shape[0])
    r = L.ReusedLUSolver(single_min_eq=10 ** 9)              # float64 factors
    first = L.ReusedLUSolver._krylov

    def short(self, K_, b_, tol):                              # one cycle that stops short
        x, ok = first(self, K_, b_, 1e3 * tol)
        return x, False

    monkeypatch.setattr(L.ReusedLUSolver, "_krylov", short)
    monkeypatch.setattr(L.SuperLUSolver, "solve", lambda *a, **k: pytest.fail("direct fallback used"))
    x = r.solve(K, b, 1e-10, nn)
    assert np.linalg.norm(K @ x - b) <= 1.01e-10 * np.linalg.norm(b)
    assert r._lu is not None                                   # the factors are kept for the next solves

    calls = []
    monkeypatch.setattr(L.ReusedLUSolver, "_restarted", lambda self, K_, b_, x_, tol: (x_, False))
    monkeypatch.setattr(L.SuperLUSolver, "solve", lambda self, K_, b_, tol, nn_=None: calls.append(1) or b_ * 0.0)
    L.ReusedLUSolver(single_min_eq=10 ** 9).solve(K, b, 1e-10, nn)
    assert calls == [1]                                        # no refinement: the direct solve decides


def test_a_residual_at_the_roundoff_floor_just_above_the_tolerance_is_accepted():
    """After its restarts a solve within ROUNDOFF_FLOOR_FACTOR of the tolerance is converged (an
    ill-conditioned tangent's floor: the direct solve did no better there); further off it is
    not, and the direct solve decides."""
    import fullfem.solve.linear as L
    from fullfem.solve.csr import matvec
    K, nn = block_tangent()
    rng = np.random.default_rng(8)
    b = rng.standard_normal(K.shape[0])
    x_exact = L.SuperLUSolver().solve(K, b, 1e-14, nn)
    r = L.ReusedLUSolver(single_min_eq=10 ** 9)
    r.solve(K, b, 1e-10, nn)                                  # factors to restart on
    e = rng.standard_normal(K.shape[0])
    e *= 1e-10 * np.linalg.norm(b) / np.linalg.norm(matvec(K, e))
    for scale, accepted in ((5.0, True), (50.0, False)):
        x = x_exact + scale * e                                # true residual about scale x tol
        _, ok = r._restarted(K, b, x, 1e-10, cycles=0)
        assert ok is accepted, scale
