"""Compliant fibre interfaces (issue 16 item 5): the endomysium layer's shear factor."""
import numpy as np
import pytest

from fullfem.fe.material import mooney_rivlin
from fullfem.mesh.bundle import BUNDLE_PRESETS, bundle_mesh
from fullfem.mesh.section import load_synthetic_section
from fullfem.specimen.bundle import bundle_specimen, interface_elements
from homogenize import load_clamp_velocity

WINDOW = {"t_start_s": 0.01, "t_end_s": 0.03, "shortening_budget_L0": None}


def test_interface_layer_is_where_two_fibres_meet():
    bm = bundle_mesh(load_synthetic_section(), **BUNDLE_PRESETS["coarse"])
    ie = interface_elements(bm)
    assert 0.5 < ie.mean() < 0.7                        # coarse pixels: 61.7 % of the elements
    fine = bundle_mesh(load_synthetic_section(), **BUNDLE_PRESETS["medium"])
    assert interface_elements(fine).mean() < ie.mean()   # thinner on finer meshes (49.8 %)


def test_perfect_bonding_is_the_stiff_limit_and_compliance_speeds_light_clamps():
    """Factor 1 is the source's perfect bonding, bit for bit; softer interfaces leave the
    isometric state (F = I) alone and let the fibres shear past each other in a clamp, which
    moves the bundle towards the 1D model (measured at p = 0.1: 0.2641 -> 0.2697 L0/s at 0.3)."""
    base = bundle_specimen()
    same = bundle_specimen(interface_shear_factor=1.0)
    soft = bundle_specimen(interface_shear_factor=0.3)
    P = base.isometric_state()
    assert same.isometric_state() == P and soft.isometric_state() == pytest.approx(P, rel=1e-12)
    a = base.load_clamp(0.1, duration_s=0.03)
    b = same.load_clamp(0.1, duration_s=0.03)
    assert np.array_equal(a["length_L0"].to_numpy(), b["length_L0"].to_numpy())
    c = soft.load_clamp(0.1, duration_s=0.03)
    Va, Vc = (load_clamp_velocity(d, WINDOW, P0_kPa=P).V_L0_per_s for d in (a, c))
    assert Vc / Va - 1 > 0.01, (Va, Vc)


def test_bad_interface_factor():
    with pytest.raises(ValueError, match="interface_shear_factor = 0.0 violates rule > 0"):
        bundle_specimen(interface_shear_factor=0.0)
    with pytest.raises(ValueError, match="needs the shipped matrix law"):
        bundle_specimen(interface_shear_factor=0.5, matrix=mooney_rivlin(1.0, 0.0, 1000.0))
