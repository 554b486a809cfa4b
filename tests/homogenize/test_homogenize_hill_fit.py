"""homogenize.hill_fit: hyperbola fits and the power maximum."""
import math

import numpy as np
import pytest

from homogenize.hill_fit import (FitError, fit_hill, hill_power_optimum, hill_stress,
                                 hill_velocity, power_from_points)

# (P0 kPa, Vmax L0/s, kc): fast and slow fibres of docs/theory.md section 2 (Vmax = |rmax|/(1+k))
CASES = [(145.0, 1.16 / 1.3, 8.53), (130.0, 0.49 / 1.3, 16.02)]
FRACTIONS = np.array([0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9])


@pytest.mark.parametrize("P0,Vmax,kc", CASES)
@pytest.mark.parametrize("space", ["stress", "velocity"])
@pytest.mark.parametrize("fixed", [(), ("P0",)])
def test_noiseless_recovery(P0, Vmax, kc, space, fixed):
    P = FRACTIONS * P0
    V = hill_velocity(P, P0, Vmax, kc)
    # start P0 away from the truth unless it is fixed
    f = fit_hill(V, P, P0_kPa=P0 if fixed else 0.9 * P0, fixed=fixed, space=space)
    assert f.P0_kPa == pytest.approx(P0, rel=1e-6)
    assert f.Vmax_L0_per_s == pytest.approx(Vmax, rel=1e-6)
    assert f.kc == pytest.approx(kc, rel=1e-6)
    assert f.fit_space == space and f.n_points == FRACTIONS.size
    assert f.free_params == ("Vmax+kc" if fixed else "P0+Vmax+kc")
    if fixed:
        assert f.P0_kPa_se == 0.0 and f.P0_kPa_ci_low == f.P0_kPa_ci_high == P0
    assert f.r_squared == pytest.approx(1.0, abs=1e-10)


def test_noiseless_recovery_weighted_and_fixed_kc():
    P0, Vmax, kc = CASES[0]
    V = np.linspace(0.02, 0.8, 9)
    P = hill_stress(V, P0, Vmax, kc)
    f = fit_hill(V, P, weights=1.0 / (1.0 + V))
    assert (f.P0_kPa, f.Vmax_L0_per_s, f.kc) == pytest.approx((P0, Vmax, kc), rel=1e-6)
    assert f.weighted
    f2 = fit_hill(V, P, fixed=["kc"], kc_init=kc)
    assert f2.Vmax_L0_per_s == pytest.approx(Vmax, rel=1e-6) and f2.kc_se == 0.0


@pytest.mark.parametrize("Vmax,kc", [(1.0, 8.53), (0.377, 16.02), (2.0, 0.5), (1.0, 100.0)])
def test_power_maximum_closed_form_equals_dense_maximum(Vmax, kc):
    Vopt, popt, pmax = hill_power_optimum(Vmax, kc)
    V = np.linspace(0.0, Vmax, 200001)
    w = (hill_stress(V, 1.0, Vmax, kc)) * V
    i = int(np.argmax(w))
    assert Vopt == pytest.approx(V[i], abs=2 * Vmax / 200000)
    assert pmax == pytest.approx(w[i], rel=1e-9)
    assert popt == pytest.approx(float(hill_stress(Vopt, 1.0, Vmax, kc)), rel=1e-12)


def test_fit_power_fields_and_data_estimate():
    P0, Vmax, kc = CASES[0]
    V = np.linspace(0.05, 0.85, 17)
    f = fit_hill(V, hill_stress(V, P0, Vmax, kc))
    Vopt, _, pmax = hill_power_optimum(Vmax, kc)
    assert f.Vopt_L0_per_s == pytest.approx(Vopt, rel=1e-6)
    assert f.Pmax_norm == pytest.approx(pmax, rel=1e-6)
    # parabolic interpolation of 17 points: close to the curve's maximum
    assert f.power_data_method == "parabolic"
    assert f.Vopt_data_L0_per_s == pytest.approx(Vopt, rel=0.02)
    assert f.Pmax_norm_data == pytest.approx(pmax, rel=3e-3)
    d = f.to_dict()
    assert "report" not in d and {"P0_kPa", "Vmax_L0_per_s_se", "kc_ci_high", "Vopt_L0_per_s",
                                  "Pmax_norm", "fit_space", "n_points"} <= set(d)
    assert "[[Variables]]" in f.report
    assert f.stress(0.0) == pytest.approx(P0) and f.velocity(P0) == pytest.approx(0.0, abs=1e-12)


def test_power_from_points_edge():
    V = np.array([0.1, 0.2, 0.3])
    r = power_from_points(V, 100.0 * (1 - 0.1 * V), 100.0)     # increasing power
    assert r.method == "edge" and r.Vopt_L0_per_s == 0.3


def test_noisy_fit_uncertainties_cover_truth():
    P0, Vmax, kc = CASES[0]
    rng = np.random.default_rng(42)
    V = hill_velocity(FRACTIONS * P0, P0, Vmax, kc)
    P = hill_stress(V, P0, Vmax, kc) + rng.normal(0.0, 1.0, V.size)
    f = fit_hill(V, P)
    assert f.ci_method in ("conf_interval", "stderr_t")
    for name, truth in (("P0_kPa", P0), ("Vmax_L0_per_s", Vmax), ("kc", kc)):
        val, se = getattr(f, name), getattr(f, name + "_se")
        lo, hi = getattr(f, name + "_ci_low"), getattr(f, name + "_ci_high")
        assert 0 < se < 0.2 * abs(val)
        assert lo < val < hi
        assert abs(val - truth) < 4 * se
    assert f.Vopt_L0_per_s_se > 0 and f.Pmax_norm_se > 0
    fv = fit_hill(V, P, space="velocity", conf_interval=False)
    assert fv.ci_method == "stderr_t"
    assert fv.Vmax_L0_per_s == pytest.approx(Vmax, rel=0.1)


def test_fit_errors():
    V, P = [0.1, 0.2], [50.0, 30.0]
    with pytest.raises(FitError, match="2 point.*3 free"):
        fit_hill(V, P)
    with pytest.raises(FitError, match="unknown fixed"):
        fit_hill(V, P, fixed=["Pmax"])
    with pytest.raises(FitError, match="P0_kPa was not given"):
        fit_hill(V, P, fixed=["P0"])
    with pytest.raises(FitError, match="space"):
        fit_hill(V, P, space="power")
    with pytest.raises(FitError, match="3 velocities but 2"):
        fit_hill([0.1, 0.2, 0.3], P)
    # exactly determined: fits, but no uncertainties
    f = fit_hill(V, P, P0_kPa=70.0, fixed=["P0"])
    assert f.dof == 0 and math.isnan(f.Vmax_L0_per_s_se) and f.ci_method == "none"
