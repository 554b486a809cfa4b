"""Lumped multi-Hill bundle: steady relation, time-domain protocols, equivalents."""
import numpy as np
import pytest

from surrogate import load_parameter_set
from surrogate.bundle import HillBundle, ProtocolError
from surrogate.params import ParameterError

PS = load_parameter_set()
LOADS = [0.1, 0.3, 0.5, 0.7, 0.9]


def mixed():
    return HillBundle([PS["fast"], PS["slow"]], [12752.3 / 26517.3, 13765.0 / 26517.3])


@pytest.mark.parametrize("t", ["fast", "slow"])
def test_steady_velocity_is_inverse_hyperbola(t):
    f = PS[t]
    b = HillBundle([f], [1.0])
    P_iso = b.isometric_stress()
    for p in LOADS:
        V = b.steady_velocity(p * P_iso)
        assert V == pytest.approx(f.Vmax_L0_per_s * (1 - p) / (1 + f.k_c * p), rel=1e-10)
    assert b.steady_stress(f.Vmax_L0_per_s)[0] == pytest.approx(0.0, abs=1e-9)
    assert b.steady_stress(0.0)[0] == pytest.approx(P_iso, rel=1e-13)


@pytest.mark.parametrize("t", ["fast", "slow"])
def test_time_domain_load_clamp_velocity(t):
    """Velocity over an early window equals the hyperbola; each step equals the steady
    relation at the step's CE stretch (single unit: the SE stretch is constant)."""
    f = PS[t]
    b = HillBundle([f], [1.0])
    P_iso = b.isometric_stress()
    for p in LOADS:
        df = b.load_clamp(p, duration_s=0.02, dt_s=1e-4)
        assert df.stress_kPa.iloc[1:].to_numpy() == pytest.approx(p * P_iso, rel=1e-11)
        t_, L = df.time_s.to_numpy(), df.length_L0.to_numpy()
        w = (t_ >= 2e-3) & (t_ <= 1e-2)
        V = -np.polyfit(t_[w], L[w], 1)[0]
        Vh = f.Vmax_L0_per_s * (1 - p) / (1 + f.k_c * p)
        assert V == pytest.approx(Vh, rel=5e-3)
        lm = df[f"lambda_m[{t}]"].to_numpy()
        v_step = -np.diff(L) / np.diff(t_)
        for i in (5, 50, 150):
            assert v_step[i] == pytest.approx(b.steady_velocity(p * P_iso, lm=[lm[i + 1]]), rel=1e-9)


def test_mixed_bundle_clamp_converges_to_steady_relation():
    """After release fast and slow units share the load in proportions far from the
    steady ones; load moves to the fast units over hundreds of ms (CE viscosity
    against SE stiffness), and the velocity approaches the steady relation taken at
    the current CE stretches."""
    b = mixed()
    P_iso = b.isometric_stress()
    df = b.load_clamp(0.3, duration_s=0.6, dt_s=2e-4)
    t_, L = df.time_s.to_numpy(), df.length_L0.to_numpy()
    errs = []
    for T in (0.01, 0.1, 0.3, 0.6):
        i = int(np.searchsorted(t_, T - 1e-9))
        v = -(L[i] - L[i - 1]) / (t_[i] - t_[i - 1])
        lm = [df[f"lambda_m[{n}]"].iloc[i] for n in b.names]
        errs.append(abs(v / b.steady_velocity(0.3 * P_iso, lm=lm) - 1))
    assert np.all(np.diff(errs) < 0), errs
    assert errs[0] > 0.05 and errs[-1] < 5e-3, errs


def test_steady_bundle_is_area_weighted_sum_at_every_velocity():
    b = mixed()
    single = [HillBundle([u], [1.0]) for u in b.units]
    V = np.linspace(-0.5, 1.0, 61)
    lm = b.isometric_state()[0]
    expect = sum(phi * s.steady_stress(V, lm=[l]) for phi, s, l in zip(b.phi, single, lm))
    assert b.steady_stress(V) == pytest.approx(expect, rel=1e-14, abs=1e-12)
    # slow fibres carry nothing once the bundle outruns their Vmax
    us = b.unit_steady_stresses([0.5])[0]
    assert us[1] == 0.0 and us[0] > 0


def test_time_domain_bundle_is_area_weighted_sum():
    b = mixed()
    runs = [HillBundle([u], [1.0]).isovelocity(0.2, duration_s=0.02) for u in b.units]
    df = b.isovelocity(0.2, duration_s=0.02)
    expect = sum(phi * r.stress_kPa.to_numpy() for phi, r in zip(b.phi, runs))
    assert df.stress_kPa.to_numpy() == pytest.approx(expect, rel=1e-12, abs=1e-10)
    for n, r in zip(b.names, runs):
        assert df[f"stress_kPa[{n}]"].to_numpy() == pytest.approx(r.stress_kPa.to_numpy(), rel=1e-12, abs=1e-10)


@pytest.mark.parametrize("t", ["fast", "slow"])
def test_slack_test_recovery_consistent_with_vmax_and_se_extension(t):
    f = PS[t]
    b = HillBundle([f], [1.0])
    lm_iso, P_iso = b.isometric_state()[0][0], b.isometric_stress()
    se_ext = (1 - lm_iso) / (1 + f.k)           # shortening that takes up the SE extension
    dLs, dts = [0.09, 0.11, 0.13, 0.15], []
    for dL in dLs:
        df = b.slack_test(dL, hold_s=0.3)
        s, tt = df.stress_kPa.to_numpy(), df.time_s.to_numpy()
        assert s.min() < 0.01 * P_iso
        last_low = np.flatnonzero(s < 0.01 * P_iso)[-1]
        dts.append(tt[last_low + 1] - 1e-3)      # after the end of the 1 ms ramp
    slope, intercept = np.polyfit(dts, dLs, 1)
    assert slope == pytest.approx(f.Vmax_L0_per_s, rel=0.01)
    assert intercept == pytest.approx(se_ext, abs=2e-3)
    # 7 % does not take up the SE extension (~7.5 %): tension never drops below 1 % P0
    assert b.slack_test(0.07, hold_s=0.01).stress_kPa.min() > 0.01 * P_iso


def test_isometric_activation_rises_to_the_solved_steady_state():
    b = HillBundle([PS["fast"]], [1.0])
    df = b.isometric(duration_s=8.0, dt_s=5e-3)
    assert df.stress_kPa.iloc[0] == 0.0
    assert np.all(np.diff(df.stress_kPa.to_numpy()) >= -1e-9)
    assert df.stress_kPa.iloc[-1] == pytest.approx(b.isometric_stress(), rel=1e-4)


def test_single_hill_equivalent():
    b = mixed()
    eq = b.single_hill_equivalent(140.0, 0.6, 10.0)
    assert eq.isometric_stress() == pytest.approx(140.0, rel=1e-12)
    for p in LOADS:
        assert eq.steady_velocity(p * 140.0) == pytest.approx(0.6 * (1 - p) / (1 + 10 * p), rel=1e-10)


def test_fv_curve_and_columns():
    b = mixed()
    fv = b.fv_curve([0.2, 0.6])
    assert list(fv.columns) == ["load_fraction", "stress_kPa", "velocity_L0_per_s",
                                "stress_kPa[fast]", "stress_kPa[slow]"]
    assert np.all(np.diff(fv.velocity_L0_per_s) < 0)
    df = HillBundle([PS["fast"]], [1.0], area_um2=1000.0).load_clamp(0.5, duration_s=0.001)
    assert {"time_s", "length_L0", "length_um", "stress_kPa", "force_nN", "activation"} <= set(df.columns)
    assert df.force_nN.iloc[-1] == pytest.approx(df.stress_kPa.iloc[-1] * 1000.0)


def test_bundle_validation_errors():
    f, s = PS["fast"], PS["slow"]
    with pytest.raises(ParameterError, match="sum to"):
        HillBundle([f, s], [0.5, 0.6])
    with pytest.raises(ParameterError, match=r"area_fractions\[1\] = -0.1"):
        HillBundle([f, s], [1.1, -0.1])
    with pytest.raises(ParameterError, match="2 units but 1 area fractions"):
        HillBundle([f, s], [1.0])
    with pytest.raises(ParameterError, match="unique"):
        HillBundle([f, s], [0.5, 0.5], names=["a", "a"])
    with pytest.raises(ParameterError, match="'dt_s' = 0"):
        HillBundle([f], [1.0]).load_clamp(0.5, dt_s=0)
    b = HillBundle([f], [1.0])
    with pytest.raises(ProtocolError, match="eccentric limit"):
        b.steady_velocity(3 * f.P0_kPa)


def test_load_clamp_lengths_equal_each_load_clamp_bit_for_bit():
    """The batched, parallel length traces of a calibration's residuals are those of the
    one-load protocol, with the matrix in parallel and per-unit activation too."""
    hb = mixed().with_matrix(PS.matrix)
    loads = [0.05, 0.2, 0.45, 0.9]
    for act in (None, {"fast": 0.6, "slow": 1.0}):
        t, L = hb.load_clamp_lengths(loads, duration_s=0.02, dt_s=1e-4, activation=act)
        assert L.shape == (len(loads), t.size)
        for p, row in zip(loads, L):
            df = hb.load_clamp(p, duration_s=0.02, dt_s=1e-4, activation=act)
            assert np.array_equal(df.time_s.to_numpy(), t)
            assert np.array_equal(df.length_L0.to_numpy(), row)
    with pytest.raises(ParameterError, match="load_fraction"):
        hb.load_clamp_lengths([0.3, -0.1])
