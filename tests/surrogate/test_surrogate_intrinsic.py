"""The intrinsic curve's protocol in 1D (surrogate.intrinsic): ramps through L0 scaled with the
kinetics, their reading and fit, against the law's own steady curves."""
import math

import numpy as np
import pandas as pd
import pytest

from homogenize.intrinsic import fit_intrinsic, model_points
from homogenize import fit_hill
from surrogate import load_parameter_set
from surrogate.bundle import HillBundle
from surrogate.intrinsic import INTRINSIC_LOADS, OVERRUN, design_ramps, read_at_L0
from surrogate.params import ParameterError
from surrogate.temperature import at_temperature

PS = load_parameter_set()


def _bundle(s, T, matrix=True):
    ps = at_temperature(PS, T)
    frac = {t: f for t, f in (("fast", 1 - s), ("slow", s)) if f > 0}
    hb = HillBundle.from_types(ps, frac)
    return hb.with_matrix(ps.matrix) if matrix else hb


def test_read_at_L0_interpolates_the_last_downward_crossing():
    df = pd.DataFrame({"length_L0": [1.02, 1.01, 0.99, 0.98], "stress_kPa": [90.0, 80.0, 60.0, 50.0]})
    assert read_at_L0(df) == pytest.approx(70.0)
    assert math.isnan(read_at_L0(df.iloc[:2]))           # never reaches L0


def test_steady_stress_at_L0_is_the_batch_curve_at_length_one():
    from surrogate.batch import MuscleBatch
    hb = _bundle(0.4, 25.0, matrix=False)
    V = np.array([0.0, 0.5, 1.5, 3.0])
    batch = MuscleBatch.from_bundle(hb, np.broadcast_to(hb.phi, (V.size, 2)))
    np.testing.assert_allclose(hb.steady_stress_at_L0(V), batch.steady_stress(np.ones(V.size), -V, 1.0), rtol=1e-11)
    P = 0.3 * hb.isometric_stress()
    assert hb.steady_stress_at_L0(hb.steady_velocity_at_L0(P)) == pytest.approx(P, rel=1e-12)


@pytest.mark.parametrize("s,T", [(0.0, 12.0), (0.5, 37.0), (1.0, 25.0)])
def test_ramps_are_settled_and_scaled_with_the_kinetics(s, T):
    """Every ramp starts above L0 and, at twice its settling time, reads the same to 2e-4 of
    the isometric stress (its design tolerance is 1e-4 before the 1.2 margin)."""
    hb = _bundle(s, T)
    P_iso = hb.isometric_stress()
    for r in design_ramps(hb, loads=(0.05, 0.4, 0.8)):
        assert r.start_length_L0 > 1.0 and r.start_length_L0 - r.V_L0_per_s * r.duration_s < 1.0
        assert r.duration_s == pytest.approx((1 + OVERRUN) * r.settle_s)
        n = 4000
        once = read_at_L0(hb.ramp(r.V_L0_per_s, r.start_length_L0, r.duration_s, r.duration_s / n))
        T2 = 2 * r.settle_s
        twice = read_at_L0(hb.ramp(r.V_L0_per_s, 1 + r.V_L0_per_s * T2, (1 + OVERRUN) * T2, (1 + OVERRUN) * T2 / n))
        assert abs(once - twice) <= 2e-4 * P_iso, (r, once, twice)


def test_settling_times_scale_with_the_rates():
    """At 37 C the rates are Q10-scaled by ~14 (fast) and the ramps are that much shorter, at
    about the same start lengths."""
    cold, warm = (design_ramps(_bundle(0.0, T), loads=(0.3,))[0] for T in (12.0, 37.0))
    ratio = at_temperature(PS, 37.0)["fast"].rmax_per_s / PS["fast"].rmax_per_s
    assert cold.settle_s / warm.settle_s == pytest.approx(ratio, rel=0.35)
    assert warm.start_length_L0 == pytest.approx(cold.start_length_L0, abs=0.15)


@pytest.mark.parametrize("T", [12.0, 37.0])
def test_single_type_intrinsic_fit_is_the_law_within_the_force_length_term(T):
    """A single fibre type: the intrinsic fit (ramps through L0) recovers the law's Vmax within
    1.5 % and k_c within 2.5 % (the force-length term at L0), the same fit of the law's own
    steady curve (f_l held) recovers them to 1e-6."""
    for t in ("fast", "slow"):
        hb = _bundle(0.0 if t == "fast" else 1.0, T)
        u = hb.units[0]
        pts = model_points(hb, design_ramps(hb))
        f = fit_intrinsic(pts.V_L0_per_s, pts.stress_kPa, hb.isometric_stress())
        assert f.Vmax_L0_per_s == pytest.approx(u.Vmax_L0_per_s, rel=0.015)
        assert f.kc == pytest.approx(u.k_c, rel=0.025)
        P = np.array(INTRINSIC_LOADS) * hb.isometric_stress()
        V = [hb.steady_velocity(x) for x in P]
        g = fit_intrinsic(V, P, hb.isometric_stress())
        assert g.Vmax_L0_per_s == pytest.approx(u.Vmax_L0_per_s, rel=1e-6) and g.kc == pytest.approx(u.k_c, rel=1e-6)


def test_mixed_bundle_protocol_window_is_far_from_the_intrinsic_curve_at_37C():
    """The issue this protocol fixes: at 37 C the 20-50 ms window of a load clamp reports a
    Vmax far below the intrinsic one (1D, mixed bundle), the intrinsic within 2 % of the
    law's steady curve."""
    hb = _bundle(0.5, 37.0)
    P_iso = hb.isometric_stress()
    pts = model_points(hb, design_ramps(hb))
    intrinsic = fit_intrinsic(pts.V_L0_per_s, pts.stress_kPa, P_iso)
    loads = np.array([0.1, 0.25, 0.4, 0.55, 0.7, 0.85])
    V = []
    for p in loads:
        df = hb.load_clamp(p, duration_s=0.05)
        w = df[(df.time_s >= 0.02) & (df.time_s <= 0.05)]
        V.append(-np.polyfit(w.time_s, w.length_L0, 1)[0])
    window = fit_hill(np.r_[0.0, V], np.r_[P_iso, loads * P_iso], conf_interval=False)
    P = np.array(INTRINSIC_LOADS) * P_iso
    steady = fit_intrinsic([hb.steady_velocity(x) for x in P], P, P_iso)
    assert window.Vmax_L0_per_s < 0.6 * intrinsic.Vmax_L0_per_s
    assert intrinsic.Vmax_L0_per_s == pytest.approx(steady.Vmax_L0_per_s, rel=0.02)


def test_bad_loads_and_ramps_are_named():
    hb = _bundle(0.0, 12.0)
    with pytest.raises(ParameterError, match="intrinsic load fraction"):
        design_ramps(hb, loads=(1.2,))
    with pytest.raises(ParameterError, match="start_length_L0"):
        hb.ramp(0.1, -1.0, 1.0)
