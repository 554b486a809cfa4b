"""The default linear solver converges wherever a direct solve does (issue: solver stall).

The passive Mooney-Rivlin block of ``benchmarks/passive_block.py`` (50 x 50 x 500 um,
stretched 10 % in 10 steps) stalled with ``--solver auto`` and free lateral grips: the
inexact GMRES solves of ``lu_reuse`` put a small residual into the slender block's soft
modes (lateral bending and torsion of the free end, tangent eigenvalues ~5e-3 nN/um
against ~1e2 axially), the displacement error that follows is large and geometrically
nonlinear, and even exact Newton steps from there are cut to ~0.01 by the line search
(relative residual stuck at 1.09e-6 from step 9). Newton now detects the stagnation and
solves the step again with accurate linear solves (:func:`fullfem.solve.newton.newton`).

Whether this block stalls depends on the preconditioner's round-off. It stalled with PARDISO's
Bunch-Kaufman pivots, the shipped ones until the 1x1 pivots (``fullfem.solve.pardiso.PIVOTING``);
with the 1x1 pivots its steps take at most 3 Newton iterations with or without the retry
(measured on the 5 x 5 x 50 block). So the stall case runs with Bunch-Kaufman pivots
(``PIVOTING = 1``, monkeypatched), which reproduces it where pypardiso is installed.
"""
import numpy as np
import pytest

from fullfem.fe.dofs import DofMap
from fullfem.fe.material import mooney_rivlin
from fullfem.mesh.hexmesh import block_mesh
from fullfem.fe.problem import Problem
from fullfem.solve.linear import LinearSolver, make_linear_solver
from fullfem.solve.newton import ACCURATE_LINEAR_RTOL, newton

# final-step forces (nN) of the 10 x 10 x 100 block with a direct solve per Newton iteration
# (pypardiso, ``python benchmarks/passive_block.py --material mooney-rivlin --nx 10 --ny 10
# --nz 100 --grip free|rigid --solver pardiso``; SuperLU gives the same to 1e-10, and
# ``stretch_block`` with "pardiso" at rtol 1e-10 the same to 2e-13)
DIRECT_10x10x100 = {"free": 1724.6020318905776, "rigid": 1741.4108306289472}


def stretch_block(n, grip, solver, steps=10, stretch=1.1, retry=True, rtol=1e-8):
    """Stretch the block to ``stretch`` in ``steps`` steps; returns (forces nN, records)."""
    nx, nz = n
    L = 500.0
    mesh = block_mesh(50.0, 50.0, L, nx, nx, nz)
    bc = DofMap(mesh.n_nodes)
    bc.fix(mesh.nodes_where(2, 0.0))
    top = mesh.nodes_where(2, L)
    sec = bc.rigid_section(top, axis=2, fix_lateral=True) if grip == "rigid" else None
    if sec is None:
        bc.fix(top, 2, 0.0)
    prob = Problem(mesh, bc, matrix=mooney_rivlin(1.25, 0.0, 1000.0), linear_solver=solver)
    if not retry:
        prob.linear_solver.iterative = False       # what Newton did before: no stagnation check
    forces, records = [], []
    for k in range(1, steps + 1):
        d = L * (stretch - 1.0) * k / steps
        if sec is None:
            prob.dofs.set_values(top, 2, d)
        else:
            prob.set_displacement(sec, d)
        records.append(prob.step(dt=1.0, activation=0.0, rtol=rtol).record)
        forces.append(prob.reaction(top, 2))
    return np.array(forces), records


@pytest.mark.parametrize("grip", ["free", "rigid"])
@pytest.mark.parametrize("n", [(3, 30), (5, 50)])
def test_auto_solver_converges_like_a_direct_solve(n, grip, monkeypatch):
    """Newton's default tolerance (rtol 1e-8 of the Dirichlet predictor's residual, ~2e-3 nN
    here) leaves up to ~5e-6 of the force free along the soft modes, so the two solvers are
    compared at rtol 1e-10 (measured: 2e-8 apart); the stall case runs at the default."""
    f_auto, recs = stretch_block(n, grip, "auto")
    assert all(r.converged for r in recs)
    assert max(r.iterations for r in recs) <= 6
    if (n, grip) == ((5, 50), "free"):
        # the case of the issue: some steps stagnate first and are solved again accurately
        from fullfem.solve import pardiso
        with monkeypatch.context() as m:            # Bunch-Kaufman pivots: the stall's conditions
            m.setattr(pardiso, "PIVOTING", 1)
            _, recs_bk = stretch_block(n, grip, "auto")
        assert all(r.converged for r in recs_bk) and max(r.iterations for r in recs_bk) <= 6
        assert any(r.accurate_retry for r in recs_bk)
    f_auto, recs = stretch_block(n, grip, "auto", rtol=1e-10)
    f_direct, _ = stretch_block(n, grip, "superlu", rtol=1e-10)
    np.testing.assert_allclose(f_auto, f_direct, rtol=1e-7)


@pytest.mark.parametrize("grip", ["free", "rigid"])
def test_auto_solver_converges_on_the_fine_block(grip):
    """The issue's fine case converges at Newton's default tolerance; the force is checked
    at rtol 1e-10. At the default, the free residual (~2e-3 nN) allows ~1e-6 of the force,
    which is round-off dependent: a clean CI machine measured 1.1e-6 on the rigid block
    where this machine gives 5e-9. At 1e-10 this machine gives 2.5e-9 (rigid), 5e-11 (free)."""
    _, recs = stretch_block((10, 100), grip, "auto")
    assert all(r.converged for r in recs)
    assert max(r.iterations for r in recs) <= 6
    f_auto, recs = stretch_block((10, 100), grip, "auto", rtol=1e-10)
    assert all(r.converged for r in recs)
    assert f_auto[-1] == pytest.approx(DIRECT_10x10x100[grip], rel=1e-7)


def test_without_the_retry_the_free_block_stalls(monkeypatch):
    """The regression the retry fixes: same block, stagnation check off -> Newton fails, or
    crawls to convergence through the line search. Which of the two depends on round-off
    (measured: the one-element-at-a-time kernel failed at step 9; the lane kernel, whose sums
    differ by ~1e-16, needs 15 iterations at step 8 instead of 3 with the retry on one machine,
    11 instead of 4 on another, the same code: so the bound is twice the retry's count)."""
    from fullfem.solve import pardiso
    from fullfem.solve.newton import ConvergenceError
    monkeypatch.setattr(pardiso, "PIVOTING", 1)             # Bunch-Kaufman pivots: the stall's conditions
    try:
        _, recs = stretch_block((5, 50), "free", "auto", retry=False)
    except ConvergenceError as e:
        assert "did not converge" in str(e) or "line search" in str(e)
        return
    _, recs_retry = stretch_block((5, 50), "free", "auto")
    assert max(r.iterations for r in recs) >= 2 * max(r.iterations for r in recs_retry)


def test_newton_retries_accurately_after_stagnation():
    """A scripted inexact solver: each solve looser than 1e-9 leaves a fixed share of the
    right-hand side in a soft direction of a nonlinear 2-equation problem; Newton detects
    that the iterations stall and solves the step again to ACCURATE_LINEAR_RTOL."""
    tols = []

    class Sloppy(LinearSolver):
        iterative = True

        def solve(self, K, b, tol, near_null=None):
            tols.append(tol)
            x = np.linalg.solve(K.toarray(), b)
            if tol > 1e-9:                                  # inexact: pollute the soft mode
                x = x + np.array([0.0, 50.0]) * np.linalg.norm(b)
            return x

    import scipy.sparse as sp

    def evaluate(U, want_K):
        u, v = U
        R = np.array([u + 5.0 * v * v - 1.0, 1e-2 * v + u * v])   # soft in v, coupled
        K = sp.csr_matrix([[1.0, 10.0 * v], [v, 1e-2 + u]]) if want_K else None
        return R, K, None, 1.0, True

    U, rec = newton(evaluate, np.zeros(2), np.arange(2), Sloppy(), rtol=1e-12, max_iter=25)
    assert rec.converged and rec.accurate_retry and rec.first_attempt_iterations >= 2
    assert min(tols) <= ACCURATE_LINEAR_RTOL
    np.testing.assert_allclose(U, [1.0, 0.0], atol=1e-10)
    # a direct solver (not iterative) is never retried: the same failure is raised at once
    with pytest.raises(Exception):
        s = Sloppy()
        s.iterative = False
        newton(evaluate, np.zeros(2), np.arange(2), s, rtol=1e-12, max_iter=25)
    assert make_linear_solver("superlu").iterative is False


def test_solver_info_names_the_factorisation_used():
    from fullfem.solve.linear import PARDISO_MIN_EQ, pardiso_available, solver_info
    mesh = block_mesh(50.0, 50.0, 500.0, 3, 3, 30)
    bc = DofMap(mesh.n_nodes)
    bc.fix(mesh.nodes_where(2, 0.0))
    top = mesh.nodes_where(2, 500.0)
    bc.fix(top, 2, 0.0)
    for name in ("auto", "superlu", "lu_reuse"):
        prob = Problem(mesh, bc, matrix=mooney_rivlin(1.25, 0.0, 1000.0), linear_solver=name)
        n_free = int((~prob.dofs.is_prescribed).sum())              # 1424: PARDISO's LDL^T if installed
        big = pardiso_available() and n_free >= PARDISO_MIN_EQ
        fact = "superlu" if name == "superlu" or not big else "pardiso_ldl"
        assert solver_info(prob.linear_solver)["factorisation"] in ("none", "superlu")
        prob.dofs.set_values(top, 2, 5.0)
        prob.step(dt=1.0)
        info = solver_info(prob.linear_solver)
        assert info["linear_solver"] == name and info["factorisation"] == fact, info
        assert info["factor_dtype"] == "float64"          # below SINGLE_MIN_EQ equations
        if name != "superlu":
            assert info["n_factorisations"] >= 1 and info["n_krylov_iterations"] >= 1
