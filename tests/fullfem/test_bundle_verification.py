"""The 3D bundle against its exact 1D counterpart (docs/theory.md section 7).

With lateral-free grips and the full fibre stretch (the default) the bonded 19-fibre bundle
deforms homogeneously and equals the lumped multi-Hill model plus the matrix in parallel
(``multi_hill_matrix``). Fidelity-issue tolerances: isometric stress 0.1 %, load-clamp
velocity 0.5 % at every load from p = 0.05 to 0.95, isovelocity tension 0.5 %, J within
1e-3 of 1 in the isometric state (coarse mesh, window 20-50 ms). The source configuration
(clamped grips) differs by the clamps' 3D effect (tests/fullfem/test_bundle_protocols.py).
"""
import numpy as np
import pytest

from fullfem.specimen.bundle import bundle_specimen, bundle_surrogate
from homogenize.extract import window_velocity
from surrogate import load_parameter_set

LOADS = (0.05, 0.1, 0.2, 0.4, 0.6, 0.8, 0.95)


def velocity(df, t_a=0.02, t_b=0.05):
    return window_velocity(df, t_a, t_b)


@pytest.fixture(scope="module")
def homogeneous():
    ps = load_parameter_set()
    sp = bundle_specimen(preset="coarse", grips="free")
    one_d = bundle_surrogate(sp, per="type").with_matrix(ps.matrix)
    return sp, one_d


def test_free_grip_bundle_isometric_state_is_the_1d_one(homogeneous):
    sp, one_d = homogeneous
    assert sp.isometric_state() == pytest.approx(one_d.isometric_stress(), rel=1e-9)   # issue: 1e-3
    assert np.abs(sp.problem.gauss_J() - 1.0).max() < 1e-9                            # issue: 1e-3


@pytest.mark.parametrize("p", LOADS)
def test_free_grip_bundle_load_clamp_equals_multi_hill_with_matrix(homogeneous, p):
    sp, one_d = homogeneous
    v3 = velocity(sp.load_clamp(p, duration_s=0.05))
    v1 = velocity(one_d.load_clamp(p, duration_s=0.05, dt_s=1e-4))
    assert v3 == pytest.approx(v1, rel=5e-3), p


def test_default_solver_on_the_bundle_matches_a_direct_solve(homogeneous):
    """The auto solver (reused factorisations + GMRES, accurate retry on stagnation) gives the
    bundle trace of a direct solve at every Newton iteration (free grips, lightest load)."""
    from fullfem.specimen.bundle import bundle_specimen as make
    sp, _ = homogeneous
    auto = sp.load_clamp(0.05, duration_s=0.02)
    direct = make(preset="coarse", grips="free", linear_solver="superlu").load_clamp(0.05, duration_s=0.02)
    assert len(auto) == len(direct) and auto.newton_iterations.max() <= 8
    np.testing.assert_allclose(auto.length_L0, direct.length_L0, rtol=1e-7)


def test_free_grip_bundle_isovelocity_tension_equals_multi_hill_with_matrix(homogeneous):
    sp, one_d = homogeneous
    for V in (0.1, 0.3):
        df = sp.isovelocity(V, duration_s=0.04)
        d1 = one_d.isovelocity(V, duration_s=0.04, dt_s=1e-4)
        for t in (0.01, 0.02, 0.04):
            assert np.interp(t, df.time_s, df.stress_kPa) == pytest.approx(
                np.interp(t, d1.time_s, d1.stress_kPa), rel=5e-3), (V, t)
