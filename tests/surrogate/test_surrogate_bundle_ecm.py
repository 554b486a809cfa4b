"""HillBundle with an extracellular matrix (ECM): stress per total area, (1 - phi_e) [units +
matrix] + phi_e ECM matrix; phi_e = 0 is the bundle without ECM bit for bit."""
import math

import numpy as np
import pytest

from surrogate import load_parameter_set, timestep
from surrogate.batch import MuscleBatch
from surrogate.bundle import HillBundle
from surrogate.export import load_bundle_model, write_bundle_file
from surrogate.params import ParameterError

PS = load_parameter_set()
PHI_E, FACTOR = 0.2, 0.5


def spec_matrix_stress(lf, alpha_m1_kPa, alpha_m2):
    """shipped matrix in incompressible uniaxial stretch, written out (not the package's kernel)."""
    i1 = lf ** 2 + 2.0 / lf
    return 2.0 * alpha_m1_kPa * alpha_m2 * math.exp(alpha_m2 * (i1 - 3.0)) * (lf - lf ** -2)


def bundles(phi_e=PHI_E, factor=FACTOR):
    base = HillBundle.from_types(PS, {"fast": 0.48, "slow": 0.52}, area_um2=2.0e4).with_matrix(PS.matrix)
    return base, base.replace(ecm_area_fraction=phi_e, ecm_shear_factor=factor)


def test_isometric_stress_is_diluted_fibres_plus_ecm_matrix():
    b0, be = bundles()
    assert be.isometric_stress() == pytest.approx((1 - PHI_E) * b0.isometric_stress(), rel=1e-14)
    assert be.P0_param_kPa == pytest.approx((1 - PHI_E) * b0.P0_param_kPa, rel=1e-14)
    # stretched to 1.1 L0: the matrix carries stress; time-domain isometric to its steady state
    L = 1.1
    s0 = b0.isometric(duration_s=40.0, dt_s=1e-2, length_L0=L).stress_kPa.to_numpy()
    se = be.isometric(duration_s=40.0, dt_s=1e-2, length_L0=L).stress_kPa.to_numpy()
    ecm = spec_matrix_stress(L, FACTOR * PS.matrix.alpha_m1_kPa, PS.matrix.alpha_m2)
    assert ecm > 0.3                                          # not negligible against the tolerance
    np.testing.assert_allclose(se, (1 - PHI_E) * s0 + PHI_E * ecm, rtol=1e-10)
    assert se[-1] == pytest.approx((1 - PHI_E) * (b0.isometric_stress(length_L0=L)
                                                  + spec_matrix_stress(L, PS.matrix.alpha_m1_kPa, PS.matrix.alpha_m2))
                                   + PHI_E * ecm, rel=1e-6)
    assert be.ecm_matrix.alpha_m1_kPa == FACTOR * PS.matrix.alpha_m1_kPa
    assert be.ecm_matrix.k_mv_kPa == PS.matrix.k_mv_kPa          # bulk modulus kept, as in the FE


def test_steady_relations_and_force_are_per_total_area():
    b0, be = bundles()
    fv0, fve = b0.fv_curve([0.3, 0.6]), be.fv_curve([0.3, 0.6])
    # the same load fractions give the same velocities; the stresses are diluted
    np.testing.assert_allclose(fve.velocity_L0_per_s, fv0.velocity_L0_per_s, rtol=1e-10)
    np.testing.assert_allclose(fve.stress_kPa, (1 - PHI_E) * fv0.stress_kPa, rtol=1e-12)
    d = be.load_clamp(0.4, duration_s=0.01)
    assert np.allclose(d.force_nN, d.stress_kPa * 2.0e4)
    assert d.attrs["P_iso_kPa"] == pytest.approx((1 - PHI_E) * b0.isometric_stress(), rel=1e-14)


def test_zero_ecm_is_the_bundle_without_ecm_bit_for_bit():
    b0, _ = bundles()
    bz = b0.replace(ecm_area_fraction=0.0, ecm_shear_factor=0.3)    # factor irrelevant without ECM
    assert np.array_equal(bz.phi_total, b0.phi) and bz.isometric_stress() == b0.isometric_stress()
    # the kernels' former call: area fractions and the 3-value matrix (alpha_m1, alpha_m2, on)
    t = np.arange(0.0, 0.02 + 5e-5, 1e-4)
    n = t.size
    lm0, P_iso = bz.isometric_state()[0], bz.isometric_stress()
    old = timestep.run(t, np.full(n, timestep.MODE_STRESS), np.full(n, 0.3 * P_iso), np.ones((n, 2)), 1.0, lm0,
                       b0.P, b0.phi, np.array([PS.matrix.alpha_m1_kPa, PS.matrix.alpha_m2, 1.0]))
    new = bz.load_clamp(0.3, duration_s=0.02)
    assert np.array_equal(new.length_L0.to_numpy(), old[0]) and np.array_equal(new.stress_kPa.to_numpy(), old[1])
    v0 = b0.isovelocity(0.2, duration_s=0.01).stress_kPa.to_numpy()
    assert np.array_equal(bz.isovelocity(0.2, duration_s=0.01).stress_kPa.to_numpy(), v0)
    assert bz.fv_curve([0.5]).equals(b0.fv_curve([0.5]))


def test_with_matrix_keeps_the_ecm_and_derives_its_matrix():
    hb = HillBundle.from_types(PS, {"fast": 0.5, "slow": 0.5}, ecm_area_fraction=0.1, ecm_shear_factor=0.25)
    assert hb.ecm_matrix is None and hb.packed_matrix.tolist() == [0.0] * 6     # no matrix: the ECM carries none
    hm = hb.with_matrix(PS.matrix)
    assert hm.ecm_area_fraction == 0.1 and hm.ecm_shear_factor == 0.25
    assert hm.packed_matrix.tolist() == [PS.matrix.alpha_m1_kPa, PS.matrix.alpha_m2, 0.9,
                                         0.25 * PS.matrix.alpha_m1_kPa, PS.matrix.alpha_m2, 0.1]


def test_bundle_file_round_trip_keeps_the_ecm(tmp_path):
    f = write_bundle_file(tmp_path / "b.toml", PS.source, {"fast": 0.48, "slow": 0.52}, L0_um=500.0,
                          area_um2=2.0e4, matrix_in_parallel=True, ecm_area_fraction=PHI_E, ecm_shear_factor=FACTOR)
    text = f.read_text()
    assert f"ecm_area_fraction = {PHI_E!r}" in text and f"ecm_shear_factor = {FACTOR!r}" in text
    hb = load_bundle_model(f).multi_hill
    _, be = bundles()
    assert (hb.ecm_area_fraction, hb.ecm_shear_factor, hb.ecm_matrix) == (PHI_E, FACTOR, be.ecm_matrix)
    assert np.array_equal(hb.load_clamp(0.3, duration_s=0.01).length_L0, be.load_clamp(0.3, duration_s=0.01).length_L0)
    # a file without the keys (as every file before them) has no ECM
    old = write_bundle_file(tmp_path / "old.toml", PS.source, {"fast": 0.48, "slow": 0.52}, matrix_in_parallel=True)
    assert "ecm_area_fraction" not in old.read_text() and "ecm_shear_factor" not in old.read_text()
    hb0 = load_bundle_model(old).multi_hill
    assert hb0.ecm_area_fraction == 0.0 and hb0.ecm_shear_factor == 1.0
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(f"ecm_area_fraction = {PHI_E!r}", "ecm_area_fraction = 1.5"))
    with pytest.raises(ParameterError, match=r"bad.toml \[bundle\].*'ecm_area_fraction' = 1.5 violates rule"
                                             r" 0 <= ecm_area_fraction < 1"):
        load_bundle_model(bad)
    bad.write_text(text.replace(f"ecm_shear_factor = {FACTOR!r}", 'ecm_shear_factor = "soft"'))
    with pytest.raises(ParameterError, match=r"'ecm_shear_factor' must be a number, got 'soft'"):
        load_bundle_model(bad)


def test_muscle_batch_reproduces_an_ecm_bundles_load_clamp_and_steady_stress():
    _, be = bundles()
    m = MuscleBatch.from_bundle(be)
    assert (m.ecm_area_fraction, m.ecm_shear_factor) == (PHI_E, FACTOR)
    assert np.array_equal(m.packed_matrix, be.packed_matrix) and np.array_equal(m.phi, be.phi[None])
    dt, n = 1e-4, 300
    target = 0.3 * m.steady_stress(1.0, 0.0, 1.0)
    assert target[0] == pytest.approx(0.3 * be.isometric_stress(), rel=1e-12)
    lm, L = m.isometric_lambda_m(), [np.ones(1)]
    for _ in range(n):
        lf, lm = m.stress_step(lm, L[-1], dt, 1.0, target)
        L.append(lf)
    ref = be.load_clamp(0.3, duration_s=n * dt, dt_s=dt).length_L0.to_numpy()
    assert np.max(np.abs(np.ravel(L) - ref)) < 1e-6
    # the steady stress at a stretched length includes both matrix terms per total area
    free = MuscleBatch(be.units, be.phi)
    ecm = spec_matrix_stress(1.2, FACTOR * PS.matrix.alpha_m1_kPa, PS.matrix.alpha_m2)
    mat = spec_matrix_stress(1.2, PS.matrix.alpha_m1_kPa, PS.matrix.alpha_m2)
    assert m.steady_stress(1.2, -0.1, 0.7)[0] == pytest.approx(
        (1 - PHI_E) * (free.steady_stress(1.2, -0.1, 0.7)[0] + mat) + PHI_E * ecm, rel=1e-12)


@pytest.mark.parametrize("value, rule", [(-0.1, "violates rule 0 <= ecm_area_fraction < 1"),
                                         (1.0, "violates rule 0 <= ecm_area_fraction < 1"),
                                         (float("nan"), "is not finite")])
def test_bad_ecm_fraction_is_named(value, rule):
    with pytest.raises(ParameterError, match=rf"HillBundle: parameter 'ecm_area_fraction' = {value!r} {rule}"):
        HillBundle([PS["fast"]], [1.0], ecm_area_fraction=value)
    with pytest.raises(ParameterError, match=rf"MuscleBatch: parameter 'ecm_area_fraction' = {value!r} {rule}"):
        MuscleBatch([PS["fast"]], [[1.0]], ecm_area_fraction=value)


def test_bad_ecm_shear_factor_is_named():
    with pytest.raises(ParameterError, match=r"'ecm_shear_factor' = 0.0 violates rule ecm_shear_factor > 0"):
        HillBundle([PS["fast"]], [1.0], ecm_area_fraction=0.1, ecm_shear_factor=0.0)
    with pytest.raises(ParameterError, match=r"HillBundle.replace: unknown argument\(s\) \['ecm'\]"):
        HillBundle([PS["fast"]], [1.0]).replace(ecm=0.1)
