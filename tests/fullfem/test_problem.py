"""Problems solved end to end: patch test, uniaxial stretch vs closed form, Newton, BCs,
errors."""
import numpy as np
import pytest
from scipy.optimize import brentq

from fe_cases import FAST, PS, uniaxial_problem
from fullfem.fe.dofs import DofMap
from fullfem.fe.material import neo_hookean, spec_matrix
from fullfem.fe.problem import Problem, ProblemError
from fullfem.mesh.hexmesh import Mesh, block_mesh
from fullfem.solve.linear import LinearSolverError, make_linear_solver
from fullfem.solve.newton import ConvergenceError


def distorted_cube(n=3, amp=0.12, seed=0):
    m = block_mesh(1.0, 1.0, 1.0, n, n, n)
    x = m.nodes.copy()
    inner = np.flatnonzero(((x > 1e-9) & (x < 1 - 1e-9)).all(axis=1))
    x[inner] += np.random.default_rng(seed).uniform(-amp, amp, (inner.size, 3)) / n
    return Mesh(x, m.hexes), inner


@pytest.mark.parametrize("volumetric", ["mean_dilatation", "full_integration"])
@pytest.mark.parametrize("material", ["spec+fibre", "spec+fibre-isochoric", "neo-hookean"])
def test_patch_test_affine_field_is_exact(material, volumetric):
    mesh, inner = distorted_cube()
    H = np.array([[0.04, 0.01, -0.02], [0.0, -0.03, 0.015], [0.02, 0.01, 0.08]])
    x = mesh.nodes
    bnd = np.setdiff1d(np.arange(mesh.n_nodes), inner)
    bc = DofMap(mesh.n_nodes)
    bc.fix(bnd, (0, 1, 2), (x[bnd] @ H.T))
    n0 = np.array([0.2, 0.1, 1.0])
    stretch = "isochoric" if material.endswith("isochoric") else "full"
    kw = (dict(matrix=spec_matrix(), fibre_params=[FAST], n0=n0, fibre_stretch=stretch)
          if material.startswith("spec+fibre") else dict(matrix=neo_hookean(2.5, 100.0)))
    prob = Problem(mesh, bc, linear_solver="superlu", volumetric=volumetric, **kw)
    prob.step(dt=1.0, activation=0.0, rtol=1e-12)
    u = prob.node_displacements()
    np.testing.assert_allclose(u[inner], x[inner] @ H.T, atol=1e-10)
    F = np.eye(3) + H
    J = prob.gauss_J()
    np.testing.assert_allclose(J, np.linalg.det(F), rtol=1e-11)       # constant stress state
    np.testing.assert_allclose(prob.theta, np.linalg.det(F), rtol=1e-11)
    if material.startswith("spec+fibre"):
        n = n0 / np.linalg.norm(n0)
        lf = np.linalg.det(F) ** (-1 / 3 if stretch == "isochoric" else 0.0) * np.linalg.norm(F @ n)
        P = prob.fibre_stress()
        np.testing.assert_allclose(P, 4 * FAST.P0_kPa * (lf - 1) ** 2, rtol=1e-9)
    assert np.abs(prob.f_node[inner]).max() < 1e-10


def uniaxial_closed_form(lam, mp=PS.matrix, fib=FAST, pfib=None, stretch="full"):
    """Nominal axial stress (kPa) and lateral stretch of the shipped matrix law + PE, lateral faces free.

    W(l1, l2, l3) = a1 exp[a2 (I1~ - 3)] + k/2 (J^2 - 1 - 2 ln J) + psi_PE(lambda_f),
    lambda_f = l3 (``stretch="full"``) or J^(-1/3) l3 (``"isochoric"``),
    psi_PE' = 4 P0 (lambda_f - 1)^2; P_i = dW / dl_i.
    ``pfib(lambda_f)`` replaces psi' (e.g. the steady active fibre stress).
    """
    a1, a2, k, P0 = mp.alpha_m1_kPa, mp.alpha_m2, mp.k_mv_kPa, fib.P0_kPa
    if pfib is None:
        def pfib(lf):
            return 4 * P0 * (lf - 1) ** 2 if lf > 1 else 0.0

    def stresses(lt):
        l = np.array([lt, lt, lam])
        J = l.prod()
        I1 = (l ** 2).sum()
        dI1t = J ** (-2 / 3) * (2 * l - 2 / 3 * I1 / l)
        e = a1 * a2 * np.exp(a2 * (J ** (-2 / 3) * I1 - 3))
        if stretch == "full":
            lf, dlf = lam, np.array([0.0, 0.0, 1.0])
        else:
            lf = J ** (-1 / 3) * lam
            dlf = np.array([-lf / (3 * lt), -lf / (3 * lt), 2 / 3 * J ** (-1 / 3)])
        return e * dI1t + k * (J - 1 / J) * J / l + pfib(lf) * dlf

    lt = brentq(lambda t: stresses(t)[0], 0.5, 1.5, xtol=1e-15)
    return stresses(lt)[2], lt


@pytest.mark.parametrize("stretch, volumetric", [("full", "mean_dilatation"), ("isochoric", "mean_dilatation"),
                                                 ("full", "full_integration")])
def test_uniaxial_passive_stretch_matches_closed_form(stretch, volumetric):
    mesh, prob, grip = uniaxial_problem(stretch=stretch, volumetric=volumetric)
    L, A = 40.0, 400.0
    for lam in (1.05, 1.1, 1.15):
        prob.set_displacement(grip, (lam - 1) * L)
        res = prob.step(dt=1.0, activation=0.0, rtol=1e-12)
        P, lt = uniaxial_closed_form(lam, stretch=stretch)
        assert prob.reaction(grip) == pytest.approx(P * A, rel=1e-8)
        assert res.reactions[0] == pytest.approx(P * A, rel=1e-8)
        side = mesh.nodes_where(0, 20.0)
        np.testing.assert_allclose(1 + prob.node_displacements()[side, 0] / 20.0, lt, rtol=1e-9)
        assert abs(lt - lam ** -0.5) < 2e-3                        # near incompressible
        # clamped face carries the opposite force
        assert prob.reaction(mesh.nodes_where(2, 0.0), 2) == pytest.approx(-P * A, rel=1e-8)
    assert P > 4 * FAST.P0_kPa * (1.15 - 1) ** 2 * 0.9         # PE dominates at 15 %


def test_newton_converges_quadratically():
    mesh, prob, grip = uniaxial_problem(n=(2, 2, 3))
    prob.set_displacement(grip, 0.1 * 40.0)
    rec = prob.step(dt=1.0, activation=0.0, rtol=1e-14).record
    r = rec.relative_residuals
    assert rec.converged and rec.iterations <= 6
    # in the asymptotic range the number of correct digits at least ~doubles
    pairs = [(a, b) for a, b in zip(r[1:-1], r[2:]) if 1e-11 < b and a < 1e-2]
    assert pairs, r
    for a, b in pairs:
        assert np.log(b) / np.log(a) > 1.7, r


def test_theta_stays_near_one_and_force_control_reaction():
    mesh = block_mesh(20.0, 20.0, 100.0, 2, 2, 10)
    bc = DofMap(mesh.n_nodes)
    bc.fix(mesh.nodes_where(2, 0.0))
    grip = bc.rigid_section(mesh.nodes_where(2, 100.0), axis=2, fix_lateral=True)
    prob = Problem(mesh, bc, matrix=spec_matrix(), fibre_params=[FAST], linear_solver="superlu")
    for d in (2.5, 5.0):
        prob.set_displacement(grip, d)
        prob.step(dt=1.0)
    assert np.abs(prob.theta - 1).max() < 1e-3                  # element dilatation, 5 % stretch
    F = prob.reaction(grip)
    clamp = mesh.nodes_where(2, 0.0)
    assert prob.reaction(clamp, 2) == pytest.approx(-F, rel=1e-9)
    # switch the same grip to force control at 1.2 F: the reaction equals the applied force
    prob.set_force(grip, 1.2 * F)
    res = prob.step(dt=1.0)
    assert res.record.converged
    assert prob.reaction(grip) == pytest.approx(1.2 * F, rel=1e-8)
    assert prob.reaction(clamp, 2) == pytest.approx(-1.2 * F, rel=1e-8)
    assert prob.section_displacement(grip) > 5.0
    assert abs(prob.time - 3.0) < 1e-12


@pytest.mark.parametrize("stretch", ["full", "isochoric"])
def test_active_isometric_steady_state_matches_closed_form(stretch):
    """Maximal activation at fixed length, lateral faces free: homogeneous steady state.

    With the isochoric fibre stretch the active tension dilates the body (bulk modulus
    2 k_mv = 2000 kPa, J ~ 1.02) and lambda_f settles below 1; with the full stretch the
    body stays undeformed (J = 1). The reaction must match the closed form with the steady
    Hill stress P_fib(lambda_f) = surrogate.hill.steady_unit(lambda_f, 0, 1).
    """
    from surrogate.hill import steady_unit
    mesh, prob, grip = uniaxial_problem(n=(1, 1, 2), stretch=stretch)
    lm0 = prob.lm.copy()
    res = prob.step(dt=0.01, activation=1.0, commit=False)
    np.testing.assert_array_equal(prob.lm, lm0)                 # trial state not committed yet
    prob.commit()
    assert (prob.lm < lm0).all()                                # CE shortened against the SE
    for _ in range(40):
        res = prob.step(dt=0.5, activation=1.0)
    assert res.record.converged
    p = FAST.packed()
    P, lt = uniaxial_closed_form(1.0, pfib=lambda lf: steady_unit(lf, 0.0, 1.0, p)[0], stretch=stretch)
    assert prob.reaction(grip) == pytest.approx(P * 400.0, rel=1e-6)
    assert 0.95 * FAST.P0_kPa < P < FAST.P0_kPa
    if stretch == "isochoric":
        assert prob.gauss_J().mean() > 1.01
    else:
        assert np.abs(prob.gauss_J() - 1.0).max() < 1e-6


def test_solver_errors_and_linear_solvers_agree():
    mesh, prob, grip = uniaxial_problem(n=(2, 2, 4), solver="amg")
    prob.set_displacement(grip, 2.0)
    prob.step(dt=1.0, rtol=1e-10)
    f_amg = prob.reaction(grip)
    mesh, prob2, grip2 = uniaxial_problem(n=(2, 2, 4), solver="superlu")
    prob2.set_displacement(grip2, 2.0)
    prob2.step(dt=1.0, rtol=1e-10)
    assert f_amg == pytest.approx(prob2.reaction(grip2), rel=1e-8)
    with pytest.raises(LinearSolverError, match="unknown linear solver"):
        make_linear_solver("cholmod")
    try:
        import pypardiso  # noqa: F401
    except ImportError:
        with pytest.raises(LinearSolverError, match="pypardiso"):
            make_linear_solver("pardiso")
    # a step that cannot converge in one iteration raises with where/when info
    prob2.set_displacement(grip2, 6.0)
    with pytest.raises(ConvergenceError, match=r"t = 2 s") as ei:
        prob2.step(dt=1.0, max_iter=1)
    assert ei.value.info["iterations"] == 1 and len(ei.value.info["residuals"]) == 2
    assert prob2.section_displacement(grip2) == pytest.approx(2.0)   # committed state kept
    with pytest.raises(ProblemError, match="activation"):
        prob2.step(dt=1.0, activation=2.0)
    with pytest.raises(ProblemError, match="volumetric = 'q1p1'"):
        uniaxial_problem(volumetric="q1p1")


@pytest.mark.parametrize("fix_lateral", [True, False])
def test_chunked_tangent_scatter_equals_element_sum_and_ignores_thread_count(fix_lateral):
    """Problem.assemble adds the element matrices straight into the CSR data, chunks of one colour
    in parallel (the grip's axial equation is shared by every element on it). The result equals
    the sum of the element matrices of element_loop scattered one by one, and it is bit for bit
    the same on one and on two threads (every entry is summed in the same order)."""
    import numba
    from fullfem.fe.element import element_loop
    from fullfem.mesh.hex8 import DN_GAUSS
    mesh = distorted_cube(4, seed=3)[0]

    def problem():                              # fresh: its first assembly starts the CE update at lm
        bc = DofMap(mesh.n_nodes)
        bc.fix(mesh.nodes_where(2, 0.0))
        top = mesh.nodes[:, 2].max()
        grip = bc.rigid_section(np.flatnonzero(mesh.nodes[:, 2] >= top - 1e-9), axis=2, fix_lateral=fix_lateral)
        prob = Problem(mesh, bc, matrix=spec_matrix(PS.matrix), fibre_params=[FAST])
        prob.set_force(grip, 10.0)
        return prob, bc

    U = np.random.default_rng(5).uniform(-0.02, 0.02, problem()[1].n_eq)
    n_threads = numba.get_num_threads()
    try:
        runs = []
        for nt in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(nt)
            prob, bc = problem()
            f_eq, data, ok = prob.assemble(U, 1e-3, np.ones(mesh.n_elements))
            assert ok
            runs.append(data[:-1])             # the last slot collects the prescribed rows
    finally:
        numba.set_num_threads(n_threads)
    assert np.array_equal(runs[0], runs[-1])
    # reference: element_loop's (m, 24, 24) element matrices, scattered serially
    m = mesh.n_elements
    fe, Ke = np.zeros((m, 24)), np.zeros((m, 24, 24))
    lm, gp, st, th = prob.lm.copy(), np.zeros((m, 8, 3)), np.zeros(m, np.int64), np.zeros(m)
    element_loop(mesh.nodes, mesh.hexes, np.ascontiguousarray(prob.node_displacements(U)), DN_GAUSS, 0, m,
                 prob.mat_of, prob.mat_law, prob.mat_par, prob.fib_of, prob.fib_par, prob.n0, np.ones(m), prob.lm,
                 1e-3, True, fe, Ke, lm, gp, st, th, prob._fib_mode, prob._vol_mode)
    full = np.zeros(prob.pattern.nnz)
    np.add.at(full, prob.pattern.elem_map.ravel(), Ke.ravel())
    free = np.flatnonzero(~bc.is_prescribed)
    presc = np.flatnonzero(bc.is_prescribed)
    ref = np.concatenate([full[prob.pattern.submatrix_map(free)[2]],
                          full[prob.pattern.submatrix_map(free, presc)[2]]])
    np.testing.assert_allclose(runs[0], ref, rtol=0, atol=1e-13 * np.abs(ref).max())


def test_assemble_reuses_only_tangent_buffers_nothing_references():
    """Problem.assemble recycles its tangent buffers (their pages are mapped already), but never
    one that a kept tangent still views: that tangent keeps its values, and a recycled buffer
    starts from zero (the same sums bit for bit)."""
    mesh = distorted_cube(3, seed=1)[0]
    bc = DofMap(mesh.n_nodes)
    bc.fix(mesh.nodes_where(2, 0.0))
    bc.fix(mesh.nodes_where(2, 1.0), 2, 0.01)
    prob = Problem(mesh, bc, matrix=spec_matrix(PS.matrix), fibre_params=[FAST])
    act = np.ones(mesh.n_elements)
    U = np.random.default_rng(2).uniform(-0.01, 0.01, bc.n_eq)

    def tangent(U):                                   # the CE update started from lm each time
        prob._guess_ce_state(1e-3)
        return prob.assemble(U, 1e-3, act)[1]

    first = tangent(U)
    ref = first.copy()
    K_kept = prob._tangent_blocks(first)[0]           # a live view: its buffer must not be reused
    address = first.ctypes.data
    del first
    second = tangent(0.5 * U)
    assert second.ctypes.data != address
    assert np.array_equal(K_kept.data, ref[:K_kept.data.size])
    del K_kept
    third = tangent(U)             # the first buffer again, refilled from zero
    assert third.ctypes.data == address
    assert np.array_equal(third[:-1], ref[:-1])       # (the last slot collects the prescribed rows)
    fourth = tangent(U)            # ``third`` is held: a fresh or other buffer
    assert fourth.ctypes.data != third.ctypes.data and np.array_equal(fourth[:-1], ref[:-1])


def test_scatter_chunks_of_one_colour_share_no_node_or_shared_equation():
    from fullfem.fe.assembly import scatter_chunks
    mesh = block_mesh(10.0, 10.0, 40.0, 3, 3, 12)
    top = np.isin(mesh.hexes, mesh.nodes_where(2, 40.0)).any(axis=1)
    shared = np.where(top, 7, -1)[:, None]       # every top element on one equation, e.g. a grip's
    for n_chunks in (5, 12, 16):
        ptr, chunks, cptr = scatter_chunks(mesh.hexes, mesh.n_nodes, shared, n_chunks)
        assert ptr[0] == 0 and ptr[-1] == mesh.n_elements and sorted(chunks.tolist()) == list(range(n_chunks))
        for g in range(cptr.size - 1):
            same = chunks[cptr[g]:cptr[g + 1]]
            for i in same:
                for j in same[same > i]:
                    ei, ej = slice(ptr[i], ptr[i + 1]), slice(ptr[j], ptr[j + 1])
                    assert np.intersect1d(mesh.hexes[ei], mesh.hexes[ej]).size == 0
                    assert not (top[ei].any() and top[ej].any())
        assert cptr.size - 1 <= 3                   # layered order: a few colours
