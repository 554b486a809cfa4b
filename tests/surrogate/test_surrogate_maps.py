"""surrogate.maps.BundleMap: multilinear (log for P0, Vmax, Vopt, Pmax) interpolation of a map."""
import numpy as np
import pandas as pd
import pytest

from surrogate import ParameterError
from surrogate.maps import COORDS, QUANTITIES, BundleMap


def grid_table(f):
    axes = ([0.0, 0.5, 1.0], [0.5, 1.0], [0.5, 1.0], [12.0, 25.0, 37.0])
    rows = [dict(zip(COORDS, x)) for x in np.array(np.meshgrid(*axes, indexing="ij")).reshape(4, -1).T]
    df = pd.DataFrame(rows)
    for q in QUANTITIES:
        df["intrinsic_" + q] = f(df)
        df["protocol_" + q] = 2.0 * f(df)
    return df


def test_exact_on_functions_it_represents():
    # log-linear in T and multilinear in the rest: exp(a + b s + c T) is reproduced exactly
    m = BundleMap(grid_table(lambda d: np.exp(0.1 + 0.5 * d.slow_area_fraction + 0.05 * d.temperature_C)))
    s, T = np.array([0.2, 0.7]), np.array([15.0, 33.0])
    got = m(s, 0.8, 0.6, T)["Vmax_L0_per_s"]
    assert np.allclose(got, np.exp(0.1 + 0.5 * s + 0.05 * T), rtol=1e-12)
    assert m(0.5, 1.0, 1.0, 25.0)["kc"].shape == (1,)
    p = BundleMap(grid_table(lambda d: np.exp(0.1 + 0.5 * d.slow_area_fraction)), quantity="protocol")
    assert np.allclose(p(s, 0.8, 0.6, T)["Vmax_L0_per_s"], 2.0 * np.exp(0.1 + 0.5 * s), rtol=1e-12)


def test_grid_and_range_checks(tmp_path):
    df = grid_table(lambda d: 1.0 + d.slow_area_fraction)
    with pytest.raises(ParameterError, match="do not fill the regular grid"):
        BundleMap(df.iloc[1:])
    with pytest.raises(ParameterError, match=r"lacks column\(s\) \['intrinsic_kc'\]"):
        BundleMap(df.drop(columns="intrinsic_kc"))
    BundleMap(df.drop(columns="intrinsic_kc"), quantity="protocol")      # the other quantity is whole
    old = df[list(COORDS)].assign(**{q: df["protocol_" + q] for q in QUANTITIES})
    with pytest.raises(ParameterError, match="earlier format"):
        BundleMap(old)
    with pytest.raises(ParameterError, match="quantity"):
        BundleMap(df, quantity="window")
    m = BundleMap(df)
    with pytest.raises(ParameterError, match=r"temperature_C\[1\] = 40.0 is outside the map \(12-37 C\)|outside the map"):
        m(0.5, 1.0, 1.0, [20.0, 40.0])
    df.to_csv(tmp_path / "bundle_maps.csv", index=False)
    assert BundleMap(tmp_path / "bundle_maps.csv")(0.5, 1.0, 1.0, 25.0)["kc"][0] == pytest.approx(1.5)


def test_shipped_map():
    """data/studies/bundle_maps.csv: the full grid, exact at its nodes, and the physics' trends."""
    from surrogate.maps import SHIPPED_MAP
    df = pd.read_csv(SHIPPED_MAP)
    m = BundleMap()
    assert tuple(a.size for a in m.axes) == (9, 3, 3, 8)
    row = df.iloc[137]
    got = m(*(row[c] for c in COORDS))
    for q in QUANTITIES:
        assert got[q][0] == pytest.approx(row["intrinsic_" + q], rel=1e-12)
    got = BundleMap(quantity="protocol")(*(row[c] for c in COORDS))
    for q in QUANTITIES:
        assert got[q][0] == pytest.approx(row["protocol_" + q], rel=1e-12)
    s = np.linspace(0.0, 1.0, 11)
    P0 = m(s, 1.0, 1.0, 12.0)["P0_kPa"]
    assert np.all(np.diff(P0) < 0)                 # slow fibres are weaker (docs/theory.md: 129.7 < 144.7 kPa)
    V = m(0.519, 1.0, 1.0, [12.0, 25.0, 37.0])["Vmax_L0_per_s"]
    assert np.all(np.diff(V) > 0)                  # Q10 > 1
    assert set(df.intrinsic_grips) == {"free"} and set(df.protocol_grips) == {"clamped"}
