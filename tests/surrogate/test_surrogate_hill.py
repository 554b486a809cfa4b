"""The Hill law kernels against the law's formulas (docs/theory.md section 1) written out independently here."""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from surrogate import hill, load_parameter_set
from surrogate.verify import ce_update_property_check, random_inputs

PS = load_parameter_set()
TYPES = ["fast", "slow"]


def spec_fl(lm, f):
    """f_l exactly as docs/theory.md section 1 writes it."""
    lo, lmin = f.lambda_opt, f.lambda_min
    if lm <= lmin:
        return 0.0
    return (lm - lmin) / (lo - lmin) * math.exp((2 * lmin - lm - lo) * (lm - lo) / (2 * (lmin - lo) ** 2))


def spec_pse(ls, f):
    return f.beta_kPa * (math.exp(f.alpha * (ls - 1)) - 1) if ls > 1 else 0.0


@pytest.mark.parametrize("t", TYPES)
def test_f_l_is_the_spec_formula(t):
    f = PS[t]
    p = f.packed()
    for lm in np.linspace(0.2, 1.8, 161):
        assert hill.f_l(lm, p)[0] == pytest.approx(spec_fl(lm, f), rel=1e-13, abs=1e-15)
    assert hill.f_l(f.lambda_opt, p)[0] == pytest.approx(1.0, rel=1e-15)
    # derivative against central differences
    for lm in np.linspace(0.45, 1.6, 40):
        h = 1e-6
        fd = (hill.f_l(lm + h, p)[0] - hill.f_l(lm - h, p)[0]) / (2 * h)
        assert hill.f_l(lm, p)[1] == pytest.approx(fd, rel=1e-7, abs=1e-9)


@pytest.mark.parametrize("t", TYPES)
def test_f_v_branches(t):
    f = PS[t]
    p = f.packed()
    rmax, kc = f.rmax_per_s, f.k_c
    for r in np.linspace(rmax * 0.999, 0, 50):
        u = r / rmax
        assert hill.f_v(r, p)[0] == pytest.approx((1 - u) / (1 + kc * u), rel=1e-14)
    assert hill.f_v(rmax, p)[0] == 0.0 and hill.f_v(2 * rmax, p)[0] == 0.0
    assert hill.f_v(0.0, p)[0] == 1.0 and hill.f_v(1e-12, p)[0] == pytest.approx(1.0, abs=1e-9)
    assert hill.f_v(1e9, p)[0] == pytest.approx(f.fv_ecc_max, rel=1e-6)
    # eccentric slope at 0+ is twice the concentric slope (Thelen 2003)
    assert hill.f_v(1e-300, p)[1] == pytest.approx(2 * hill.f_v(-1e-300, p)[1], rel=1e-12)
    rs = np.linspace(rmax * 1.5, 20 * abs(rmax), 400)
    vals = [hill.f_v(r, p)[0] for r in rs]
    assert np.all(np.diff(vals)[rs[1:] > rmax] > 0)   # strictly increasing above rmax
    for r in np.r_[np.linspace(rmax * 0.99, -1e-3, 20), np.linspace(1e-3, 50, 20)]:
        fv, dfv = hill.f_v(r, p)
        assert hill.f_v_inverse(fv, p) == pytest.approx(r, rel=1e-10)
        h = 1e-5 * max(1.0, abs(r))
        assert dfv == pytest.approx((hill.f_v(r + h, p)[0] - hill.f_v(r - h, p)[0]) / (2 * h), rel=1e-6)


@pytest.mark.parametrize("t", TYPES)
def test_se_pe_activation(t):
    f = PS[t]
    p = f.packed()
    assert hill.p_se(0.9, p) == (0.0, 0.0) and hill.p_se(1.0, p)[0] == 0.0
    assert hill.p_se(1.05, p)[0] == pytest.approx(spec_pse(1.05, f), rel=1e-14)
    assert hill.p_se_inverse(hill.p_se(1.07, p)[0], p) == pytest.approx(1.07, rel=1e-14)
    assert hill.p_pe(0.95, p)[0] == 0.0
    assert hill.p_pe(1.1, p)[0] == pytest.approx(4 * f.P0_kPa * 0.01, rel=1e-14)
    S = f.S_per_s
    assert hill.activation(-1.0, 0.0, 1.0, S) == 0.0
    assert hill.activation(0.02, 0.0, 1.0, S) == pytest.approx(1 - math.exp(-S * 0.02))
    h1 = 1 - math.exp(-S * 1.0)
    assert hill.activation(1.1, 0.0, 1.0, S) == pytest.approx(h1 * math.exp(-S * 0.1))


@pytest.mark.parametrize("t, lm_expect", [("fast", 0.903), ("slow", 0.902)])
def test_isometric_equilibrium_spec7(t, lm_expect):
    """docs/theory.md section 5: P_SE(lambda_s) = P0 f_l(lambda_m) at lambda_f = 1, solved independently."""
    f = PS[t]
    k = f.k
    g = lambda lm: spec_pse(((1 + k) - lm) / k, f) - f.P0_kPa * spec_fl(lm, f)
    lm_ref = brentq(g, 0.5, 1.0, xtol=1e-15)
    lm, s = hill.isometric_equilibrium(f.packed())
    assert lm == pytest.approx(lm_ref, abs=1e-12)
    assert lm == pytest.approx(lm_expect, abs=6e-4)
    assert s / f.P0_kPa == pytest.approx(0.998, abs=5e-4)
    assert s == pytest.approx(f.P0_kPa * spec_fl(lm_ref, f), rel=1e-12)
    # SE strain and the shortening that drops tension to zero (docs/theory.md section 2: ~7.5 % / 7.6 %)
    ls = (1 + k - lm) / k
    assert ls - 1 == pytest.approx(math.log1p(s / f.beta_kPa) / f.alpha, rel=1e-12)
    assert k / (1 + k) * (ls - 1) == pytest.approx({"fast": 0.075, "slow": 0.076}[t], abs=1.5e-3)


def test_ce_update_property_random_inputs():
    """1e5 seeded random inputs: converged, residual <= 1e-10 P0, tangent = FD to 1e-6."""
    out = ce_update_property_check(100_000, seed=2026)
    assert out["not_converged"] == 0
    assert out["max_residual_over_P0"] <= 1e-10
    assert out["max_tangent_rel_error"] <= 1e-6, out
    assert out["fd_skipped_at_kinks"] <= 0.02 * out["n"]


@pytest.mark.parametrize("t", TYPES)
def test_ce_update_solution_is_unique(t):
    """The series residual changes sign exactly once on the bracket (sampled densely)."""
    p = PS[t].packed()
    k = PS[t].k
    lf, lmo, dt, a = random_inputs(300, seed=7)
    for i in range(300):
        xlo, xhi = p[3] * dt[i], (1 + k) * lf[i] - lmo[i] - k
        if xhi <= xlo:
            continue
        xs = np.linspace(xlo, xhi, 2001)[1:-1]
        res = np.array([hill._ce_residual(x, (1 + k) * lf[i] - lmo[i], lmo[i], dt[i], a[i], p)[0]
                        for x in xs])
        assert np.all(np.diff(res) <= 1e-9 * PS[t].P0_kPa), i   # non-increasing
        assert np.count_nonzero(np.diff(np.sign(res)) != 0) <= 1


@pytest.mark.parametrize("t", TYPES)
def test_slack_end_bound_only_skips_where_the_residual_is_negative(t):
    """ce_increment skips evaluating R at the SE's slack end only where bounds without exp prove
    R < 0 there; wherever it skips, the exact R is negative (random inputs, passive and
    near-passive points among them), and the bound does skip at ordinary active states."""
    p = PS[t].packed()
    k = PS[t].k
    lf, lmo, dt, a = random_inputs(20_000, seed=11)
    a = np.where(np.arange(a.size) % 10 == 0, 1e-300, a)
    n_skip = 0
    for i in range(lf.size):
        c = (1 + k) * lf[i] - lmo[i]
        xhi = c - k
        if xhi <= p[3] * dt[i] or lmo[i] + xhi <= PS[t].lambda_min:
            continue
        if hill._surely_root_below_slack(xhi, c, lmo[i], dt[i], a[i], p):
            n_skip += 1
            assert hill._ce_residual(xhi, c, lmo[i], dt[i], a[i], p)[0] < 0.0, i
    assert n_skip >= 0.5 * lf.size
    lm_iso = hill.isometric_equilibrium(p)[0]
    assert hill._surely_root_below_slack(1.3 - lm_iso - k, 1.3 - lm_iso, lm_iso, 1e-3, 1.0, p)


@pytest.mark.parametrize("t", TYPES)
def test_ce_update_special_cases(t):
    f = PS[t]
    p = f.packed()
    k = f.k
    lm_iso, s_iso = hill.isometric_equilibrium(p)
    # steady isometric state is a fixed point for any dt
    for dt in (1e-9, 1e-3, 1.0, 1e3):
        lm, s, ds, it = hill.ce_update(1.0, lm_iso, dt, 1.0, p)
        assert it >= 0 and lm == pytest.approx(lm_iso, abs=1e-12) and s == pytest.approx(s_iso, rel=1e-11)
    # zero activation: passive, SE at slack length when reachable, else CE at rmax
    lm, s, ds, it = hill.ce_update(1.05, 1.0, 1e-3, 0.0, p)
    assert lm == pytest.approx((1 + k) * 1.05 - k) and s == pytest.approx(hill.p_pe(1.05, p)[0])
    lm, s, ds, it = hill.ce_update(0.9, 1.0, 1e-3, 0.0, p)
    assert lm == pytest.approx(1.0 + f.rmax_per_s * 1e-3) and s == 0.0 and ds == 0.0
    # slack SE under activation: the CE shortens at its maximal rate, no force
    lm, s, ds, it = hill.ce_update(0.8, lm_iso, 1e-3, 1.0, p)
    assert lm == pytest.approx(lm_iso + f.rmax_per_s * 1e-3, rel=1e-14) and s == 0.0
    # lambda_m near lambda_min: CE carries no force, SE just slack
    lm, s, ds, it = hill.ce_update(0.5, f.lambda_min - 0.05, 10.0, 1.0, p)
    assert it >= 0 and s == pytest.approx(0.0, abs=1e-9)
    # eccentric load beyond the eccentric force limit still solves (CE lengthens fast)
    lm, s, ds, it = hill.ce_update(1.2, lm_iso, 1e-2, 1.0, p)
    assert it >= 0 and lm > lm_iso
    fv = s / (f.P0_kPa * hill.f_l(lm, p)[0])
    assert 1.0 < (s - hill.p_pe(1.2, p)[0]) / (f.P0_kPa * hill.f_l(lm, p)[0]) < f.fv_ecc_max
    assert fv > 0


@pytest.mark.parametrize("t", TYPES)
def test_ce_rate_matches_update_for_small_dt(t):
    p = PS[t].packed()
    lm_iso, _ = hill.isometric_equilibrium(p)
    for lf in (0.97, 1.0, 1.02):
        r = hill.ce_rate(lm_iso, lf, 1.0, p)
        dt = 1e-7
        lm, *_ = hill.ce_update(lf, lm_iso, dt, 1.0, p)
        assert (lm - lm_iso) / dt == pytest.approx(r, rel=2e-3)
    assert hill.ce_rate(lm_iso, 0.8, 1.0, p) == p[3]       # slack SE: maximal shortening
    assert math.isinf(hill.ce_rate(lm_iso, 1.0, 0.0, p))   # passive CE cannot hold SE force
