"""MKL PARDISO LDL^T factors (fullfem.solve.pardiso) in lu_reuse and auto, and the
fall-back to SuperLU."""
import numpy as np
import pytest

from fe_cases import block_tangent


def test_pardiso_factors_precondition_and_match_superlu():
    """MKL PARDISO LDL^T factors (optional pypardiso) in the reused-LU solver: exact on the
    factored tangent, a preconditioner on the next, same solution as SuperLU; seeds work."""
    from fullfem.solve.pardiso import PardisoLDL
    from fullfem.solve.linear import ReusedLUSolver, pardiso_available
    if not pardiso_available():
        pytest.skip("pypardiso not installed")
    K, nn = block_tangent()
    b = np.random.default_rng(7).standard_normal(K.shape[0])
    ldl = PardisoLDL(K)
    assert np.linalg.norm(K @ ldl.solve(b) - b) <= 1e-10 * np.linalg.norm(b)
    ref = ReusedLUSolver(backend="superlu")
    r = ReusedLUSolver(backend="pardiso")
    assert r.uses_pardiso(K.shape[0]) and not ref.uses_pardiso(K.shape[0])
    assert r.factor_cost_iterations == 20 and ref.factor_cost_iterations == 60
    seed = r.factor(K, nn)
    for Kt in (K, K * 1.01 + sp_diag(K, 1e-3)):
        x = r.solve(Kt, b, 1e-10, nn)
        assert np.linalg.norm(Kt @ x - b) <= 1.01e-10 * np.linalg.norm(b)
        np.testing.assert_allclose(x, ref.solve(Kt, b, 1e-10, nn), rtol=0, atol=1e-7 * np.abs(x).max())
    assert r.n_factor == 1 and r.n_krylov == 2 and isinstance(seed.lu, PardisoLDL)
    r.reset(seed)
    assert r._lu is seed.lu


def test_pardiso_ldl_precisions_reused_analysis_and_errors():
    """The direct PARDISO wrapper: float64 factors exact, float32 ones accurate to ~1e-5
    (a preconditioner), no refinement steps; a later factorisation of the same sparsity
    pattern takes over the analysis (the earlier factors can no longer solve), another
    pattern is analysed afresh; lu_reuse refactors on the old analysis; bad input is named."""
    from fullfem.solve.pardiso import PardisoError, PardisoLDL
    from fullfem.solve.linear import ReusedLUSolver, pardiso_available
    if not pardiso_available():
        pytest.skip("pypardiso not installed")
    K, nn = block_tangent()
    b = np.random.default_rng(9).standard_normal(K.shape[0])
    rel = lambda A, x: np.linalg.norm(A @ x - b) / np.linalg.norm(b)   # noqa: E731
    f64 = PardisoLDL(K)
    assert rel(K, f64.solve(b)) < 1e-10 and f64.refinement_steps == 0 and f64.analysed
    f32 = PardisoLDL(K, np.float32)
    assert 1e-9 < rel(K, f32.solve(b)) < 1e-3 and f32.solve(b).dtype == np.float64
    K2 = K.copy()                                        # same pattern, other values
    K2.data *= 1.01
    K2.setdiag(1.001 * K2.diagonal())
    g = PardisoLDL(K2, reuse=f64)
    assert not g.analysed and rel(K2, g.solve(b)) < 1e-10
    with pytest.raises(PardisoError, match="freed or handed"):
        f64.solve(b)
    K3 = K2.tolil()
    K3[0, 7] = K3[7, 0] = 1e-3                            # another pattern: analysed afresh
    K3 = K3.tocsr()
    h = PardisoLDL(K3, reuse=g)
    assert h.analysed and rel(K3, h.solve(b)) < 1e-10
    with pytest.raises(PardisoError):
        g.solve(b)
    with pytest.raises(ValueError, match="dtype"):
        PardisoLDL(K, np.float16)
    with pytest.raises(ValueError, match="shape"):
        h.solve(b[:-1])
    r = ReusedLUSolver(backend="pardiso", stale_iterations=0)
    r.solve(K, b, 1e-10, nn)
    r.solve(K2, b, 1e-10, nn)                             # stale after > 0 iterations: refactors
    r.solve(K, b, 1e-10, nn)
    assert r.n_factor >= 2 and isinstance(r._lu, PardisoLDL) and not r._lu.analysed
    # float32 factors inside lu_reuse: GMRES refines the solve to float64 accuracy
    r32 = ReusedLUSolver(backend="pardiso", single_min_eq=0)
    for Kt in (K, K2):
        x = r32.solve(Kt, b, 1e-12, nn)
        assert rel(Kt, x) <= 1.01e-12
    assert r32._lu.dtype == np.float32 and r32.n_factor == 1 and r32.last_iterations >= 2


def test_pardiso_factors_share_an_analysis():
    """Up to MAX_FACTORS factorisations of one sparsity pattern share one PARDISO analysis
    (``share``): each solves with its own factors, freeing one leaves the other intact, a third
    or another dtype is analysed afresh; lu_reuse factors beside a kept seed on the seed's
    analysis, release after release, and the seed keeps solving with its own factors."""
    from fullfem.solve.pardiso import MAX_FACTORS, PardisoLDL
    from fullfem.solve.linear import ReusedLUSolver, pardiso_available
    if not pardiso_available():
        pytest.skip("pypardiso not installed")
    K, nn = block_tangent()
    b = np.random.default_rng(11).standard_normal(K.shape[0])
    rel = lambda A, x: np.linalg.norm(A @ x - b) / np.linalg.norm(b)   # noqa: E731
    K2 = K.copy()
    K2.data *= 1.01
    K2.setdiag(1.001 * K2.diagonal())
    f = PardisoLDL(K)
    g = PardisoLDL(K2, share=f)
    assert MAX_FACTORS == 2 and f.analysed and not g.analysed and g._an is f._an and g._mnum != f._mnum
    assert rel(K, f.solve(b)) < 1e-10 and rel(K2, g.solve(b)) < 1e-10
    assert PardisoLDL(K, share=f).analysed                       # no third place: its own analysis
    assert PardisoLDL(K, np.float32, share=f).analysed           # another dtype: its own analysis
    g.free()
    assert rel(K, f.solve(b)) < 1e-10                             # f's factors survive g's release
    h = PardisoLDL(K2, share=f)                                   # g's place is free again
    assert not h.analysed and rel(K2, h.solve(b)) < 1e-10
    an = h._an
    f.free()
    assert rel(K2, h.solve(b)) < 1e-10 and an.live and an.in_use == {h._mnum}   # h's survive too
    h.free()
    assert not an.live and not an.in_use                          # the last one releases the analysis
    # lu_reuse: a refactorisation beside the kept seed runs no analysis of its own
    r = ReusedLUSolver(backend="pardiso")
    seed = r.factor(K, nn)
    x0 = seed.lu.solve(b)
    for Kt in (K2, K2 * 1.01):
        r.reset(seed)
        r._stale = True                                           # the next solve refactors
        x = r.solve(Kt, b, 1e-10, nn)
        assert r._lu is not seed.lu and not r._lu.analysed and r._lu._an is seed.lu._an
        assert rel(Kt, x) <= 1.01e-10 and np.array_equal(seed.lu.solve(b), x0)
    assert r.n_factor == 3


def sp_diag(K, scale):
    import scipy.sparse as sp
    return sp.diags(scale * K.diagonal())


def test_pardiso_failure_falls_back_to_superlu(monkeypatch):
    """A PARDISO error (here simulated) in a factorisation: lu_reuse then factors with
    SuperLU instead of failing the step."""
    import fullfem.solve.linear as solver
    from fullfem.solve.pardiso import PardisoError, PardisoLDL
    from fullfem.solve.linear import ReusedLUSolver, pardiso_available
    if not pardiso_available():
        pytest.skip("pypardiso not installed")
    K, nn = block_tangent()
    b = np.random.default_rng(8).standard_normal(K.shape[0])

    class Broken(PardisoLDL):
        def __init__(self, K_, dtype=None, reuse=None, share=None):
            raise PardisoError("PARDISO phase 22 failed: error -4 (zero pivot)")
    monkeypatch.setattr(solver, "PardisoLDL", Broken)
    r = ReusedLUSolver(backend="pardiso")
    with pytest.warns(RuntimeWarning, match="factoring with SuperLU instead"):
        x = r.solve(K, b, 1e-10, nn)
    assert np.linalg.norm(K @ x - b) <= 1.01e-10 * np.linalg.norm(b)
    assert isinstance(r._lu, solver.PermutedLU)


def test_auto_uses_pardiso_factors_above_the_amg_size(monkeypatch):
    """Above AUTO_AMG_MIN_EQ equations auto keeps the reused LDL^T factors when PARDISO is
    installed (before, a fresh unsymmetric factorisation per solve), else AMG."""
    import fullfem.solve.linear as solver
    from fullfem.solve.linear import AutoSolver, pardiso_available, solver_info
    K, nn = block_tangent()
    b = np.random.default_rng(10).standard_normal(K.shape[0])
    monkeypatch.setattr(solver, "AUTO_AMG_MIN_EQ", 10)
    a = AutoSolver()
    a._lu.pardiso_min_eq = 10
    x = a.solve(K, b, 1e-10, nn)
    assert np.linalg.norm(K @ x - b) <= 1.01e-10 * np.linalg.norm(b) or not pardiso_available()
    if pardiso_available():
        assert solver_info(a)["factorisation"] == "pardiso_ldl" and a.n_factor == 1 and a._big is None
        assert a.factor(K, nn) is not None
    else:
        assert a.n_factor == 0 and isinstance(a._big, solver.AMGSolver) and a.factor(K, nn) is None


def test_pardiso_upper_triangle_of_any_csr_and_of_the_same_index_arrays():
    """PARDISO reads the upper triangle: built from K's sorted indices (equal to scipy's triu),
    from a copy for unsorted indices and duplicate entries, and gathered straight from the
    data of a later K that comes in the same index arrays (the analysis is then reused)."""
    import scipy.sparse as sp

    from fullfem.solve.linear import pardiso_available
    from fullfem.solve.pardiso import PardisoLDL, _upper_triangle
    K, _ = block_tangent()
    K = sp.csr_matrix(K)
    ia, ja, take = _upper_triangle(K)
    U = sp.triu(K, format="csr")
    U.sort_indices()
    assert np.array_equal(ia, U.indptr + 1) and np.array_equal(ja, U.indices + 1)
    assert np.array_equal(K.data[take], U.data)
    if not pardiso_available():
        pytest.skip("pypardiso not installed")
    b = np.random.default_rng(3).standard_normal(K.shape[0])
    rel = lambda A, x: np.linalg.norm(A @ x - b) / np.linalg.norm(b)   # noqa: E731
    f = PardisoLDL(K)
    K2 = sp.csr_matrix((1.01 * K.data, K.indices, K.indptr), shape=K.shape)   # same index arrays
    g = PardisoLDL(K2, reuse=f)
    assert not g.analysed and rel(K2, g.solve(b)) < 1e-10
    # each row's entries reversed, and its diagonal split into two duplicate entries
    ind, dat, ptr = [], [], [0]
    for i in range(K.shape[0]):
        sl = slice(K.indptr[i], K.indptr[i + 1])
        d = K.data[sl][::-1].copy()
        c = K.indices[sl][::-1]
        d[c == i] *= 0.5
        ind += [c, [i]]
        dat += [d, [0.5 * K[i, i]]]
        ptr.append(ptr[-1] + c.size + 1)
    M = sp.csr_matrix((np.concatenate(dat), np.concatenate(ind), np.array(ptr)), shape=K.shape)
    assert not M.has_canonical_format
    h = PardisoLDL(M, reuse=g)
    assert rel(K, h.solve(b)) < 1e-10


@pytest.mark.parametrize("pivoting", [0, 1], ids=["1x1", "bunch_kaufman"])
def test_lu_reuse_solves_indefinite_systems_with_either_pivoting(monkeypatch, pivoting):
    """The shipped 1x1 diagonal pivots (PIVOTING = 0) and Bunch-Kaufman's: a shifted tangent
    with negative eigenvalues is factored exactly, and a saddle-point system with a zero
    diagonal block (perturbed pivots) is still solved to 1e-10 by lu_reuse (GMRES refines)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla
    from fullfem.solve import pardiso
    from fullfem.solve.linear import ReusedLUSolver, pardiso_available
    if not pardiso_available():
        pytest.skip("pypardiso not installed")
    monkeypatch.setattr(pardiso, "PIVOTING", pivoting)
    K, nn = block_tangent()
    n = K.shape[0]
    lam = np.sort(np.linalg.eigvalsh(K.toarray()))
    shifted = sp.csr_matrix(K - 0.5 * (lam[2] + lam[3]) * sp.identity(n))     # three negative eigenvalues
    B = sp.random(4, n, density=0.05, random_state=3, format="csr")
    saddle = sp.csr_matrix(sp.bmat([[K, B.T], [B, sp.csr_matrix((4, 4))]]))
    rng = np.random.default_rng(11)
    for A in (shifted, saddle):
        b = rng.standard_normal(A.shape[0])
        if A is shifted:
            f = pardiso.PardisoLDL(A)
            assert f._an.iparm[20] == pivoting
            assert np.linalg.norm(A @ f.solve(b) - b) <= 1e-9 * np.linalg.norm(b)
        r = ReusedLUSolver(backend="pardiso")
        x = r.solve(A, b, 1e-10)
        assert isinstance(r._lu, pardiso.PardisoLDL)          # solved on its factors, no SuperLU fallback
        assert np.linalg.norm(A @ x - b) <= 1.01e-10 * np.linalg.norm(b)
        np.testing.assert_allclose(x, spla.spsolve(A.tocsc(), b), rtol=0, atol=1e-7 * np.abs(x).max())
