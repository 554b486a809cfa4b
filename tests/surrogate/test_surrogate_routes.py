"""Every whole-muscle route gives a muscle the same intrinsic curve (docs/theory.md, "What a
whole-muscle model receives"): typed OpenSim and MJCF muscles, the one-muscle export's unit and
the batch surrogate's unit agree with the shipped map to 1e-6; the map's intrinsic curve agrees
with the 1D law's steady curve and falls with the slow fraction where the law's does."""
import numpy as np
import pytest

from homogenize.intrinsic import fit_intrinsic
from surrogate import load_parameter_set
from surrogate.bundle import HillBundle
from surrogate.intrinsic import INTRINSIC_LOADS
from surrogate.maps import BundleMap
from surrogate.musculoskeletal.routes import ROUTES, route_curves
from surrogate.temperature import at_temperature

FRACTIONS = (0.0, 0.25, 0.5, 0.75, 1.0)


@pytest.mark.parametrize("T", [12.0, 25.0, 37.0])
def test_every_route_carries_the_map_curve(T, tmp_path):
    df = route_curves(FRACTIONS, T, workdir=tmp_path)
    assert set(df.route) == set(ROUTES) and len(df) == len(ROUTES) * len(FRACTIONS)
    for q in ("P0_kPa", "Vmax_L0_per_s", "kc"):
        spread = df.groupby("slow_area_fraction")[q].agg(lambda v: v.max() / v.min() - 1.0)
        assert float(spread.max()) < 1e-6, (q, spread.to_dict())


def _steady_fit(s, T):
    """The 1D law's steady curve (f_l held at the isometric CE stretch) fitted as the intrinsic."""
    ps = at_temperature(load_parameter_set(), T)
    hb = HillBundle.from_types(ps, {t: f for t, f in (("fast", 1 - s), ("slow", s)) if f > 0})
    P_iso = hb.isometric_stress()
    P = np.array(INTRINSIC_LOADS) * P_iso
    return fit_intrinsic([hb.steady_velocity(x) for x in P], P, P_iso)


@pytest.mark.parametrize("T", [12.0, 25.0, 37.0])
def test_shipped_map_agrees_with_the_1d_steady_curve(T):
    """The shipped map (FE, quick preset's bundle, clamped grips) against the law's steady curve with
    the same Q10-scaled parameters: Vmax within 5 %, k_c within 10 % (the intrinsic curve is read
    at L0, where the matrix carries nothing: no matrix share to account for)."""
    m = BundleMap()
    for s in FRACTIONS:
        r = m(s, 1.0, 1.0, T)
        f = _steady_fit(s, T)
        assert float(r["Vmax_L0_per_s"][0]) == pytest.approx(f.Vmax_L0_per_s, rel=0.05), s
        assert float(r["kc"][0]) == pytest.approx(f.kc, rel=0.10), s


def test_shipped_map_intrinsic_vmax_falls_with_the_slow_fraction_at_37C():
    """At 37 C the map's intrinsic Vmax falls strictly with the slow fraction (the law's steady
    curve does too: 12.67, 12.53, 11.20, 9.42, 6.27 L0/s), unlike the protocol window's."""
    m = BundleMap()
    V = [float(m(s, 1.0, 1.0, 37.0)["Vmax_L0_per_s"][0]) for s in FRACTIONS]
    assert np.all(np.diff(V) < 0), V
    steady = [_steady_fit(s, 37.0).Vmax_L0_per_s for s in FRACTIONS]
    assert np.all(np.diff(steady) < 0), steady


def test_the_protocol_quantity_stays_in_the_map_named_apart():
    """The 20-50 ms window is kept beside the intrinsic curve (for the paper and experiments). At
    37 C it reports every composition's Vmax far below the intrinsic one (measured 0.45-0.71 of
    it); at 12 C the pure fibre types are within 10 % (0.94, 0.90: the window's force-length drift)
    while mixed bundles are still sharing out their load (0.65-0.76)."""
    i, p = BundleMap(), BundleMap(quantity="protocol")
    ratio = lambda s, T: float(p(s, 1, 1, T)["Vmax_L0_per_s"][0] / i(s, 1, 1, T)["Vmax_L0_per_s"][0])
    assert max(ratio(s, 37.0) for s in FRACTIONS) < 0.75
    assert min(ratio(0.0, 12.0), ratio(1.0, 12.0)) > 0.88
    assert max(ratio(s, 12.0) for s in (0.25, 0.5, 0.75)) < 0.8
