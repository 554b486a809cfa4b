"""3D single fibre against exact 1D counterparts (docs/theory.md section 3 and section 7).

With lateral-free grips a prismatic fibre deforms homogeneously, and with the full fibre
stretch (the default) its exact 1D counterpart is the Hill law plus the matrix's uniaxial
stress in parallel (``multi_hill_matrix``: ``HillBundle(..., matrix=...)``). That isolates
the FE implementation (element, fibre coupling, CE state, time integration). Tolerances of
the fidelity issue: isometric stress 0.1 %, load-clamp velocity 0.5 % at every load from
p = 0.05 to 0.95, isovelocity tension 0.5 %, slack intercept 0.5 % of L0 of docs/theory.md section 7's
formula, J within 1e-3 of 1 in the isometric state; the measured errors are far smaller and
the assertions below are as tight as they hold (coarse mesh, window 20-50 ms). The source
configuration (clamped grips) differs from the 1D law by a real 3D end effect; the optional
isochoric stretch adds the matrix's dilation. Those figures are tested as documented
regression bounds and reported by benchmarks/fibre_verification.py.
"""
import numpy as np
import pytest

from fullfem.specimen.protocols import fibre_specimen
from homogenize.extract import slack_recovery_time, window_velocity
from surrogate import load_parameter_set
from surrogate.bundle import HillBundle
from surrogate.hill import isometric_equilibrium

PS = load_parameter_set()
LOADS = [0.05, 0.1, 0.3, 0.5, 0.7, 0.9, 0.95]


def velocity(df, t_a=0.02, t_b=0.05):
    return window_velocity(df, t_a, t_b)


@pytest.fixture(scope="module", params=["fast", "slow"])
def homogeneous(request):
    f = PS[request.param]
    sp = fibre_specimen(f, preset="coarse", grips="free", fibre_stretch="full")
    return f, sp, HillBundle([f], [1.0], matrix=PS.matrix)


def test_isometric_stress_equals_the_1d_law(homogeneous):
    f, sp, one_d = homogeneous
    P3 = sp.isometric_state()
    assert P3 == pytest.approx(one_d.isometric_stress(), rel=1e-10)        # issue: 1e-3
    assert P3 / f.P0_kPa == pytest.approx(0.998, abs=5e-4)                 # docs/theory.md section 2
    assert sp.problem.lm == pytest.approx(isometric_equilibrium(f.packed())[0], abs=1e-10)
    assert np.abs(sp.problem.gauss_J() - 1.0).max() < 1e-9                 # issue: 1e-3


def test_isovelocity_tension_equals_the_1d_model(homogeneous):
    f, sp, one_d = homogeneous
    for V in (0.25 * f.Vmax_L0_per_s, 0.6 * f.Vmax_L0_per_s):
        df = sp.isovelocity(V, duration_s=0.04)
        d1 = one_d.isovelocity(V, duration_s=0.04, dt_s=1e-4)
        for t in (0.01, 0.02, 0.04):                                       # issue: 5e-3
            assert np.interp(t, df.time_s, df.stress_kPa) == pytest.approx(
                np.interp(t, d1.time_s, d1.stress_kPa), rel=2e-3), (V, t)


def test_load_clamp_velocity_equals_the_1d_model_at_every_load(homogeneous):
    f, sp, one_d = homogeneous
    for p in LOADS:
        df = sp.load_clamp(p, duration_s=0.05)
        d1 = one_d.load_clamp(p, duration_s=0.05, dt_s=1e-4)
        assert velocity(df) == pytest.approx(velocity(d1), rel=1e-3), p    # issue: 5e-3
        # same length history, and J stays within 1e-3 of 1 in the body
        assert np.interp(0.03, df.time_s, df.length_L0) == pytest.approx(
            np.interp(0.03, d1.time_s, d1.length_L0), rel=1e-5)
        assert df.J_min.min() > 1 - 1e-3 and df.J_max.max() < 1 + 1e-3


def test_slack_test_intercept_equals_the_se_extension(homogeneous):
    f, sp, one_d = homogeneous
    P_iso = sp.isometric_state()
    dLs, rec = [0.09, 0.12, 0.15], []
    for dL in dLs:
        df = sp.slack_test(dL, hold_s=0.25, check_stability=False)
        rec.append(slack_recovery_time(df, P_iso, 0.01, reference="release").t_recovered_s - 1e-3)
    slope, intercept = np.polyfit(rec, dLs, 1)
    # docs/theory.md section 2: SE strain ln(1 + P/beta)/alpha at the isometric tension P, of a
    # fraction k/(1+k) of the fibre; equal to (1 - lambda_m,iso)/(1+k) at lambda_f = 1
    P1 = one_d.isometric_stress()
    se_ext = np.log1p(P1 / f.beta_kPa) / f.alpha * f.k / (1 + f.k)
    assert se_ext == pytest.approx((1 - isometric_equilibrium(f.packed())[0]) / (1 + f.k), rel=5e-3)
    assert intercept == pytest.approx(se_ext, abs=2e-3)                     # issue: 5e-3
    assert slope == pytest.approx(f.Vmax_L0_per_s, rel=0.03)


def test_isochoric_stretch_documented_deviations():
    """Clamped grips and the optional isochoric fibre stretch (the defaults before docs/theory.md
    section 3 chose the full stretch): the deviatoric fibre stress dilates the matrix
    (J ~ 1 + P/(6 k_mv)) and the clamps restrain the ends; measured: isometric -1.2 %,
    load-clamp velocity -0.7 ... -2 % (fast)."""
    f = PS["fast"]
    sp = fibre_specimen(f, preset="coarse", fibre_stretch="isochoric")
    one_d = HillBundle([f], [1.0])
    P3 = sp.isometric_state()
    assert P3 / one_d.isometric_stress() - 1 == pytest.approx(-0.0125, abs=0.003)
    J = sp.problem.gauss_J()
    assert 1.005 < J.min() and J.max() < 1.05
    for p in (0.1, 0.5, 0.9):
        err = velocity(sp.load_clamp(p, duration_s=0.05)) / velocity(one_d.load_clamp(p, 0.05, 1e-4)) - 1
        assert -0.03 < err < 0.0, (p, err)


@pytest.mark.parametrize("typ", ["fast", "slow"])
def test_clamped_grips_full_stretch_isometric_equals_the_1d_law(typ):
    """With the full fibre stretch the undeformed fibre is the isometric equilibrium even
    with the source's clamped grips: the isometric stress is the 1D law's to solver
    precision (with the source's isochoric stretch it is ~1 % lower, see the test above)."""
    f = PS[typ]
    sp = fibre_specimen(f, preset="coarse", fibre_stretch="full")
    assert sp.isometric_state() == pytest.approx(HillBundle([f], [1.0]).isometric_stress(), rel=1e-7)
    J = sp.problem.gauss_J()
    assert np.abs(J - 1.0).max() < 1e-6
