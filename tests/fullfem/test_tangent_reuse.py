"""Tangent reuse: Newton's modified first iteration on an earlier tangent (``K_start``) and
the Problem's choice of when to take it (``reuse_tangent``)."""
import numpy as np
import pytest
import scipy.sparse as sp

from fullfem.solve.linear import make_linear_solver
from fullfem.solve.newton import newton
from fullfem.specimen.protocols import fibre_specimen
from surrogate import load_parameter_set

K0 = np.array([[4.0, -1.0, 0.0], [-1.0, 4.0, -1.0], [0.0, -1.0, 3.0]])
F_EXT = np.array([1.0, 2.0, 0.5])
N_TANGENT = []


def _evaluate(U, want_K):
    """R(U) = K0 U + 0.2 U^3 - f, a mildly nonlinear 3-equation problem."""
    R = K0 @ U + 0.2 * U ** 3 - F_EXT
    K = sp.csr_matrix(K0 + np.diag(0.6 * U ** 2)) if want_K else None
    N_TANGENT.append(want_K)
    return R, K, None, float(np.linalg.norm(F_EXT)), True


def _solve(U0, K_start):
    N_TANGENT.clear()
    U, rec = newton(_evaluate, U0, np.arange(3), make_linear_solver("superlu"), rtol=1e-12, K_start=K_start)
    return U, rec, sum(N_TANGENT)


def test_newton_keeps_a_close_earlier_tangent_and_rejects_a_wrong_one():
    exact, rec, _ = _solve(np.zeros(3), None)
    assert rec.converged and rec.reused_tangent == "" and rec.tangents >= 3
    guess = exact + np.array([2e-3, -1e-3, 1e-3])                   # a good predictor
    _, plain, n_plain = _solve(guess, None)
    K_near = sp.csr_matrix(K0 + np.diag(0.6 * (exact - 0.01) ** 2))  # the tangent of an earlier state
    U, rec, n = _solve(guess, K_near)
    assert rec.converged and rec.reused_tangent == "kept"
    assert rec.tangents == n < n_plain == plain.tangents
    np.testing.assert_allclose(U, exact, rtol=0, atol=1e-11)
    # a tangent pointing the wrong way raises the residual: its increment is discarded, and
    # Newton goes on from the guess with the tangent evaluated there
    U, rec, n = _solve(guess, sp.csr_matrix(-K0))
    assert rec.converged and rec.reused_tangent == "rejected" and rec.tangents == n >= 1
    assert rec.residuals[0] == pytest.approx(plain.residuals[0], rel=1e-15)
    np.testing.assert_allclose(U, exact, rtol=0, atol=1e-11)


def test_newton_ignores_the_earlier_tangent_in_a_dirichlet_jump():
    """With prescribed increments the first iteration needs K_fp at the start: it is evaluated."""
    calls = []

    def evaluate(U, want_K):
        calls.append(want_K)
        R = np.array([2.0 * U[0] - U[1]])
        K = sp.csr_matrix([[2.0]]) if want_K else None
        Kfp = sp.csr_matrix([[-1.0]]) if want_K else None
        return R, K, Kfp, 1.0, True

    U, rec = newton(evaluate, np.zeros(2), np.array([0]), make_linear_solver("superlu"),
                    dU_presc=np.array([1.0]), presc=np.array([1]), K_start=sp.csr_matrix([[5.0]]))
    assert calls[0] is True and rec.reused_tangent == "" and U == pytest.approx([0.5, 1.0])


def _clamp(reuse: bool):
    spec = fibre_specimen(load_parameter_set()["fast"], preset="coarse")
    spec.problem.reuse_tangent = reuse
    recs = []
    spec.problem.step_hooks.append(lambda dt, rec, t: recs.append(rec))
    spec.isometric_state()
    del recs[:]
    df = spec.load_clamp(0.3, duration_s=0.02)
    return spec, df, recs


def test_load_clamp_with_tangent_reuse_equals_it_without_and_evaluates_fewer_tangents():
    spec, reused, recs = _clamp(True)
    _, plain, recs_plain = _clamp(False)
    assert len(reused) == len(plain)
    np.testing.assert_allclose(reused.length_L0, plain.length_L0, rtol=1e-7)
    np.testing.assert_allclose(reused.stress_kPa, plain.stress_kPa, rtol=1e-7)
    assert any(r.reused_tangent == "kept" for r in recs)
    assert not any(r.reused_tangent for r in recs_plain)
    assert sum(r.tangents for r in recs) < 0.7 * sum(r.tangents for r in recs_plain)
    # a release starts without a stored tangent: it does not depend on what ran before
    spec.isovelocity(0.2, duration_s=0.004)
    again = spec.load_clamp(0.3, duration_s=0.02)
    assert np.array_equal(again.length_L0.to_numpy(), reused.length_L0.to_numpy())


def test_isovelocity_steps_never_reuse_a_tangent():
    spec = fibre_specimen(load_parameter_set()["fast"], preset="coarse")
    recs = []
    spec.isometric_state()
    spec.problem.step_hooks.append(lambda dt, rec, t: recs.append(rec))
    spec.isovelocity(0.2, duration_s=0.004)
    assert recs and all(r.reused_tangent == "" and r.tangents >= 1 for r in recs)
