"""Mixture elements: an element that straddles fibre and ECM carries both (fullfem.mesh.bundle,
fullfem.specimen.bundle), so the ECM keeps its image area at any mesh pixel, and the FE stays the
1D model with the same physics."""
import io

import numpy as np
import pytest

from fullfem.mesh.bundle import ECM_ID, bundle_mesh, mixture_shares
from fullfem.mesh.section import load_section, load_synthetic_section
from fullfem.mesh.synthetic_segmentation import make_segmentation
from fullfem.specimen.bundle import bundle_specimen, bundle_surrogate
from homogenize.extract import window_velocity
from surrogate import load_parameter_set

PS = load_parameter_set()


@pytest.fixture(scope="module")
def lined():
    """A segmentation in the style of a real one: irregular fibres, 1-3 px boundary lines (ECM)."""
    masks, _, types = make_segmentation(n_rows=160, n_cols=160, seed=3)
    text = "fibre_id,fibre_type\n" + "".join(f"{k},{v}\n" for k, v in types.items())
    return load_section(masks, io.StringIO(text), 0.93, PS)


@pytest.mark.parametrize("mesh_pixel_um", [0.93, 1.86, 4.0])
def test_meshed_ecm_fraction_is_the_images(lined, mesh_pixel_um):
    """Within 0.5 % of the bundle area at every mesh pixel (measured 0.05-0.18 %); the majority
    vote alone lost most of the lines' ECM (3.0 % of 5.6 % at 4 um)."""
    s = lined
    assert 0.04 < s.ecm_area_fraction < 0.08
    m = bundle_mesh(s, mesh_pixel_um=mesh_pixel_um, n_axial=1, length_um=20.0)
    assert abs(m.ecm_area_fraction - s.ecm_area_fraction) < 5e-3
    # the fibre parts add up, type by type, to the mesh's fibre area
    assert sum(m.area_by_type_um2().values()) == pytest.approx(m.area_um2 - m.ecm_area_um2, rel=1e-12)
    if mesh_pixel_um > 1.0:
        vote = bundle_mesh(s, mesh_pixel_um=mesh_pixel_um, n_axial=1, length_um=20.0, ecm_mixture=False)
        assert vote.ecm_area_fraction < m.ecm_area_fraction - 5e-3
        assert np.array_equal(vote.fibre_id, m.fibre_id) and np.array_equal(vote.nodes_um, m.nodes_um)


def test_mixture_shares_of_each_element(lined):
    m = bundle_mesh(lined, mesh_pixel_um=4.0, n_axial=2, length_um=20.0)
    share, main = mixture_shares(lined, 4.0)
    phi, mix = m.fibre_fraction, m.mixture_fibre_id
    assert phi.shape == (m.n_elements,) and np.all((phi >= 0) & (phi <= 1))
    fibre = m.fibre_id != ECM_ID
    assert np.array_equal(mix[fibre], m.fibre_id[fibre])                  # a fibre element: its own fibre
    assert np.all(mix[~fibre & (phi > 0)] > 0) and np.all(mix[phi == 0] == 0)
    assert (phi[fibre] < 1).mean() > 0.1                                  # the lines cross many (18 %)
    assert set(np.round(share.ravel(), 12)) >= set(np.round(phi, 12))


def test_sections_without_ecm_are_unchanged():
    s = load_synthetic_section()
    a, b = bundle_mesh(s, mesh_pixel_um=10.0, n_axial=2), bundle_mesh(s, mesh_pixel_um=10.0, n_axial=2, ecm_mixture=False)
    assert not a.has_mixture and np.all(a.fibre_fraction == 1.0)
    assert np.array_equal(a.fibre_area_um2, b.fibre_area_um2) and a.ecm_area_um2 == 0.0
    sp = bundle_specimen(s, mesh_pixel_um=10.0, n_axial=2)
    assert len(sp.fibre_params) == 2 and len(sp.problem.materials) == 1


def test_fe_with_mixture_elements_is_the_1d_model(lined):
    """Free grips (homogeneous deformation): the mixture elements' stress is their parts' sum,
    so the FE equals the 1D model with the matrix in parallel and the ECM's share, per the same
    total area: isometric to 1e-12, a load clamp within 0.5 %."""
    sp = bundle_specimen(lined, mesh_pixel_um=4.0, n_axial=2, length_um=50.0, grips="free", ecm_shear_factor=0.5)
    hb = bundle_surrogate(sp, per="type").with_matrix(PS.matrix)
    assert sp.ecm_area_fraction == pytest.approx(sp.bundle_mesh.ecm_area_fraction, rel=1e-12)
    assert hb.ecm_area_fraction == pytest.approx(sp.ecm_area_fraction, rel=1e-12)
    assert len(sp.fibre_params) > 2 and len(sp.problem.materials) > 2        # the mixtures' own sets
    P = sp.isometric_state()
    assert P == pytest.approx(hb.isometric_stress(), rel=1e-12)
    v3 = window_velocity(sp.load_clamp(0.3, duration_s=0.05), 0.02, 0.05)
    v1 = window_velocity(hb.load_clamp(0.3, duration_s=0.05, dt_s=1e-4), 0.02, 0.05)
    assert v3 == pytest.approx(v1, rel=5e-3)


def test_per_fibre_activation_reaches_the_fibre_parts_of_ecm_elements(lined):
    sp = bundle_specimen(lined, mesh_pixel_um=4.0, n_axial=1, length_um=20.0,
                         activation={"fast": 0.0, "slow": 0.0, 1: 1.0})
    a = sp.element_activation()
    assert np.all(a[sp.bundle_mesh.mixture_fibre_id == 1] == 1.0) and np.all(a[sp.bundle_mesh.mixture_fibre_id != 1] == 0.0)
