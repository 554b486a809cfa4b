"""The intrinsic protocol on the FE (Specimen.ramp): isometric states away from L0, ramps through
L0 against the 1D model with the same physics (matrix in parallel), and bad ramps."""
import numpy as np
import pytest

from fullfem.specimen.bundle import bundle_specimen, bundle_surrogate
from fullfem.specimen.protocols import StepControl, fibre_specimen
from homogenize.intrinsic import fit_intrinsic, intrinsic_point, model_points
from surrogate import load_parameter_set
from surrogate.bundle import HillBundle
from surrogate.intrinsic import INTRINSIC_GRIPS, design_ramps, read_at_L0
from surrogate.temperature import at_temperature

PS = load_parameter_set()


@pytest.fixture(scope="module")
def free_fast():
    """A homogeneously deforming fast fibre at 37 C (lateral-free grips): its exact 1D twin is
    the Hill law with the matrix's uniaxial stress in parallel."""
    ps = at_temperature(PS, 37.0)
    return fibre_specimen(ps["fast"], preset="coarse", grips="free"), HillBundle([ps["fast"]], [1.0]).with_matrix(ps.matrix)


def test_isometric_state_away_from_L0_is_the_1d_one(free_fast):
    sp, hb = free_fast
    P1 = sp.isometric_state(length_L0=1.2)
    L = sp.problem.section_displacement(sp.grip) / sp.L0_um + 1.0
    one = hb.ramp(1e-9, 1.2, 1e-6, 1e-6).stress_kPa.iloc[0]          # the isometric state at 1.2, matrix in
    assert L == pytest.approx(1.2, rel=1e-12)
    assert P1 == pytest.approx(one, rel=2e-5)          # measured 8e-6 (the matrix at 20 % stretch)
    assert sp.isometric_state() == pytest.approx(hb.isometric_stress(), rel=1e-9)   # L0 kept, unchanged


def test_homogeneous_ramp_reads_the_1d_model(free_fast):
    """Ramps through L0 on the homogeneous fibre: the FE's tension at L0 is the 1D model's to
    1e-3 (both backward Euler, the FE on its own adaptive steps)."""
    sp, hb = free_fast
    P_iso = sp.isometric_state()
    ramps = design_ramps(hb, loads=(0.1, 0.5))
    one = model_points(hb, ramps)
    for r, (_, o) in zip(ramps, one.iterrows()):
        df = sp.ramp(r.V_L0_per_s, r.start_length_L0, r.duration_s, StepControl(dt_max_s=r.dt_max_s))
        pt = intrinsic_point(df, P_iso)
        assert df.length_L0.iloc[0] == pytest.approx(r.start_length_L0, rel=1e-12)
        assert np.diff(df.length_L0.to_numpy()) == pytest.approx(-r.V_L0_per_s * df.dt_s.to_numpy()[1:], rel=1e-9)
        assert pt["stress_kPa"] == pytest.approx(o.stress_kPa, rel=1e-3)


def test_mixed_bundle_with_free_grips_reads_the_1d_model():
    """The quick preset's bundle (fast and slow fibres bonded) at 37 C with the intrinsic protocol's
    lateral-free grips: homogeneous, so each ramp's tension at L0 is the 1D model's to 1e-3 and
    the three points' fit to 3e-3."""
    ps = at_temperature(PS, 37.0)
    sp = bundle_specimen(params=ps, preset="coarse", mesh_pixel_um=10.0, n_axial=2, grips=INTRINSIC_GRIPS)
    hb = bundle_surrogate(sp, per="type").with_matrix(ps.matrix)
    P_iso = sp.isometric_state()
    assert P_iso == pytest.approx(hb.isometric_stress(), rel=1e-9)
    ramps = design_ramps(hb, loads=(0.1, 0.3, 0.6))
    fe = [intrinsic_point(sp.ramp(r.V_L0_per_s, r.start_length_L0, r.duration_s,
                                  StepControl(dt_max_s=r.dt_max_s)), P_iso)["stress_kPa"] for r in ramps]
    one = model_points(hb, ramps)
    np.testing.assert_allclose(fe, one.stress_kPa, rtol=1e-3)
    V = [r.V_L0_per_s for r in ramps]
    f_fe, f_1d = fit_intrinsic(V, fe, P_iso), fit_intrinsic(V, one.stress_kPa, hb.isometric_stress())
    assert f_fe.Vmax_L0_per_s == pytest.approx(f_1d.Vmax_L0_per_s, rel=3e-3)   # three points: 1.7e-3


def test_clamped_ends_bias_the_reading_why_the_protocol_frees_them():
    """With the source's clamped ends the long stretched start (1.19 L0 here) leaves the ends and
    the middle at different stretches as the fibre passes L0: at a light load the reading is far
    above the homogeneous one (+17 % measured on the coarse slow fibre), a property of the holding."""
    hb = HillBundle([PS["slow"]], [1.0]).with_matrix(PS.matrix)
    r = design_ramps(hb, loads=(0.05,))[0]
    one = model_points(hb, [r]).stress_kPa.iloc[0]
    read = {}
    for grips in ("clamped", "free"):
        sp = fibre_specimen(PS["slow"], preset="coarse", grips=grips)
        P_iso = sp.isometric_state()
        read[grips] = intrinsic_point(sp.ramp(r.V_L0_per_s, r.start_length_L0, r.duration_s,
                                              StepControl(dt_max_s=r.dt_max_s)), P_iso)["stress_kPa"]
    assert read["free"] == pytest.approx(one, rel=1e-3)
    assert read["clamped"] > 1.1 * one


def test_bad_ramps_are_named(free_fast):
    sp, _ = free_fast
    with pytest.raises(ValueError, match="V = "):
        sp.ramp(0.0, 1.1, 0.1)
    with pytest.raises(ValueError, match="start_length_L0"):
        sp.ramp(1.0, 0.95, 0.1)
    with pytest.raises(ValueError, match="does not reach L0"):
        sp.ramp(1.0, 1.2, 0.1)
    with pytest.raises(ValueError, match="length_L0"):
        sp.isometric_state(length_L0=-1.0)


def test_read_at_L0_of_an_fe_trace_that_stops_short_is_nan(free_fast):
    sp, _ = free_fast
    df = sp.ramp(1.0, 1.05, 0.06, StepControl(dt_max_s=0.01))
    assert np.isfinite(read_at_L0(df))
    assert np.isnan(read_at_L0(df[df.length_L0 > 1.0]))
