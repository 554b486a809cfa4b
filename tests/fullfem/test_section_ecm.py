"""ECM between fibres, gap closing, holes, the bundle's closing (fullfem.mesh.section{,_clean}),
and the ECM region in the mesh and the FE specimen."""
import dataclasses
import io

import numpy as np
import pytest

from fullfem.mesh.bundle import ECM_ID, MeshResolutionError, bundle_mesh
from fullfem.mesh.section import SectionError, load_section, load_synthetic_section
from fullfem.specimen.bundle import bundle_specimen
from surrogate.params import load_parameter_set

PARAMS = load_parameter_set()


def table_of(ids, types=("fast", "slow")):
    return io.StringIO("fibre_id,fibre_type\n" + "".join(f"{f},{types[f % 2]}\n" for f in ids))


def grid(n=2, size=5, line=1, margin=1):
    """n x n square fibres of ``size`` px separated by ``line`` px background lines."""
    side = n * size + (n - 1) * line + 2 * margin
    lab = np.zeros((side, side), int)
    for i in range(n):
        for j in range(n):
            r, c = margin + i * (size + line), margin + j * (size + line)
            lab[r:r + size, c:c + size] = 1 + i * n + j
    return lab


def carve_lines(lab):
    """Boundary lines: every fibre pixel whose right or lower 4-neighbour is another fibre -> 0."""
    out = lab.copy()
    right = (lab[:, :-1] != lab[:, 1:]) & (lab[:, :-1] > 0) & (lab[:, 1:] > 0)
    down = (lab[:-1] != lab[1:]) & (lab[:-1] > 0) & (lab[1:] > 0)
    out[:, :-1][right] = 0
    out[:-1][down] = 0
    return out


def test_gaps_become_ecm_and_its_fraction_is_reported():
    lab = grid(n=3, size=6, line=1)
    s = load_section(lab, table_of(range(1, 10)), 1.0, PARAMS)           # gaps="ecm" by default
    assert s.gaps == "ecm" and s.ecm.shape == s.labels.shape and not s.ecm.flags.writeable
    # the 1 px lines between the fibres are ECM: 2 lines each way, 20 px long, crossing at 4 pixels,
    # but the last pixel where each line opens onto the outside (the closing's disc, radius 2 px,
    # rounds the outline there); the margin outside is not
    assert int(s.ecm.sum()) == 4 * 20 - 4 - 4 * 2
    assert not s.ecm[0].any() and not s.ecm[:, 0].any()
    assert s.ecm_area_fraction == pytest.approx(s.ecm.sum() / (s.ecm.sum() + (lab > 0).sum()))
    assert s.total_area_um2 == (lab > 0).sum() and s.bundle_area_um2 == s.total_area_um2 + s.ecm_area_um2


def test_gap_wider_than_the_width_is_refused_naming_the_width():
    lab = grid(n=2, size=6, line=5)
    with pytest.raises(SectionError, match=r"touch no other fibre.*gap_width_um = 4 um"):
        load_section(lab, table_of(range(1, 5)), 1.0, PARAMS)
    s = load_section(lab, table_of(range(1, 5)), 1.0, PARAMS, gap_width_um=8.0)
    assert s.ecm.any()


def test_gaps_close_gives_the_nearest_fibre():
    lab = grid(n=2, size=6, line=2)
    s = load_section(lab, table_of(range(1, 5)), 1.0, PARAMS, gaps="close")
    ecm = load_section(lab, table_of(range(1, 5)), 1.0, PARAMS).ecm
    assert not s.ecm.any() and ecm.sum() > 40
    assert np.array_equal(s.labels > 0, (lab > 0) | ecm)          # the ECM pixels went to fibres
    # every ECM pixel went to a fibre at least as near as any other
    from scipy import ndimage
    for f in range(1, 5):
        d_own = ndimage.distance_transform_edt(lab != f)
        d_any = ndimage.distance_transform_edt(lab == 0)
        assert np.all(d_own[ecm & (s.labels == f)] <= d_any[ecm & (s.labels == f)] + 1e-12)
    assert s.contacts().tolist() == [[1, 2], [1, 3], [2, 4], [3, 4]]
    assert {r["fibre_id"] for r in s.report} == {1, 2, 3, 4}
    assert all(r["action"] == "changed" and "closed" in r["reason"] for r in s.report)


def test_hole_inside_one_fibre_is_filled_and_reported():
    lab = grid(n=2, size=8, line=0)
    lab[3:6, 3:6] = 0                    # a 3 x 3 hole inside fibre 1
    lab[7:10, 7:10] = 0                  # a hole where the four fibres meet: ECM, not a fibre's hole
    s = load_section(lab, table_of(range(1, 5)), 2.0, PARAMS)
    assert (s.labels[3:6, 3:6] == 1).all()
    assert [(r["fibre_id"], r["action"]) for r in s.report] == [(1, "changed")]
    r = s.report[0]
    assert r["area_after_um2"] - r["area_before_um2"] == pytest.approx(9 * 4.0) and "hole" in r["reason"]
    assert s.ecm[7:10, 7:10].all() and s.ecm.sum() == 9


def test_shipped_section_is_unchanged_by_the_ecm_default():
    s = load_synthetic_section()
    assert not s.ecm.any() and s.report == () and s.ecm_area_fraction == 0.0


@pytest.fixture(scope="module")
def carved():
    """The shipped section with 1 px (0.5 um) boundary lines between its fibres."""
    s = load_synthetic_section()
    lab = carve_lines(np.asarray(s.labels))
    text = "fibre_id,fibre_type\n" + "".join(f"{f},{s.fibre_types[f]}\n" for f in s.fibre_ids.tolist())
    return s, lab, text


def test_gapped_section_with_gaps_close_meshes_like_the_bonded_one(carved):
    bonded, lab, text = carved
    s = load_section(lab, io.StringIO(text), bonded.pixel_size_um, PARAMS, gaps="close")
    agree = (np.asarray(s.labels) == np.asarray(bonded.labels)).mean()
    assert agree > 0.995
    a, b = bundle_mesh(bonded), bundle_mesh(s)
    assert a.hexes.shape == b.hexes.shape and np.array_equal(a.nodes_um, b.nodes_um)
    assert (a.mesh_labels == b.mesh_labels).mean() > 0.98
    assert np.allclose(b.fibre_area_um2, a.fibre_area_um2, rtol=0.1)


def test_lines_thinner_than_the_mesh_pixel_keep_one_body(carved):
    bonded, lab, text = carved
    s = load_section(lab, io.StringIO(text), bonded.pixel_size_um, PARAMS)        # gaps = "ecm"
    assert 0.02 < s.ecm_area_fraction < 0.1
    m = bundle_mesh(s, ecm_mixture=False)    # coarse 10 um pixels: the 0.5 um lines lose every vote
    assert m.ecm_area_um2 == 0.0 and len(m.fibre_ids) == 19
    mixed = bundle_mesh(s)                   # mixture elements (default): no ECM element, its area kept
    assert not mixed.ecm_elements.any() and len(mixed.fibre_ids) == 19 and mixed.has_mixture
    assert abs(mixed.ecm_area_fraction - s.ecm_area_fraction) < 5e-3
    fine = bundle_mesh(s, mesh_pixel_um=0.5, n_axial=1, length_um=5.0)         # the image pixel: ECM kept
    assert fine.ecm_area_um2 == pytest.approx(s.ecm_area_um2, rel=1e-9)


def test_ecm_elements_in_the_mesh():
    lab = grid(n=2, size=5, line=1)
    s = load_section(lab, table_of(range(1, 5)), 2.0, PARAMS)
    m = bundle_mesh(s, mesh_pixel_um=2.0, n_axial=2, length_um=20.0)
    q = len(m.hexes) // 2
    n_ecm = 2 * 11 - 1 - 4                      # the cross of lines but its 4 open ends
    assert q == 4 * 25 + n_ecm and int(s.ecm.sum()) == n_ecm
    assert (m.fibre_id == ECM_ID).sum() == 2 * n_ecm and (m.fibre_type[m.ecm_elements] == -1).all()
    assert m.ecm_area_um2 == pytest.approx(n_ecm * 4.0) and m.area_um2 == pytest.approx(q * 4.0)
    assert m.area_by_type_um2() == pytest.approx({"fast": 200.0, "slow": 200.0})
    assert (m.mesh_labels == -1).sum() == n_ecm


def test_a_mesh_pixel_that_loses_the_ecm_bridge_is_refused():
    # two fibres joined only by a 2 px wide, 10 px long ECM channel (a 12 um gap bridged)
    lab = np.zeros((12, 30), int)
    lab[1:11, 1:11] = 1
    lab[1:11, 21:29] = 2
    lab[1:5, 11:21] = 3          # a third fibre above the channel and one below keep it ECM
    lab[7:11, 11:21] = 4
    s = load_section(lab, table_of([1, 2, 3, 4]), 1.0, PARAMS)
    assert s.ecm[5:7, 11:21].all()
    bundle_mesh(s, mesh_pixel_um=1.0, n_axial=1, length_um=2.0)      # the image pixel: one body
    # the same channel alone between two fibres (an ECM mask as a segmentation of the ECM gives it):
    # at 6 um mesh pixels the 2 px channel loses its votes to the outside and the bundle splits
    lab2 = lab.copy()
    lab2[(lab2 == 3) | (lab2 == 4)] = 0
    channel = np.zeros(lab.shape, bool)
    channel[5:7, 11:21] = True
    s2 = dataclasses.replace(s, labels=lab2.astype(np.int32), ecm=channel, fibre_ids=np.array([1, 2]))
    bundle_mesh(s2, mesh_pixel_um=1.0, n_axial=1, length_um=2.0)
    with pytest.raises(MeshResolutionError, match=r"touch no other fibre.*ECM between them is lost"):
        bundle_mesh(s2, mesh_pixel_um=6.0, n_axial=1, length_um=2.0)


def test_ecm_elements_carry_no_fibre_stress():
    lab = grid(n=2, size=4, line=1)
    s = load_section(lab, table_of(range(1, 5)), 2.5, PARAMS)
    sp = bundle_specimen(s, mesh_pixel_um=2.5, n_axial=2, length_um=20.0)
    ecm = sp.ecm_elements
    n_ecm = 2 * 9 - 1 - 4                        # the cross of lines but its 4 open ends
    assert ecm.sum() == 2 * n_ecm and (sp.problem.fib_of[ecm] == -1).all()
    assert sp.ecm_area_fraction == pytest.approx(n_ecm / (64 + n_ecm))
    assert list(sp.fibre_ids) == [1, 2, 3, 4] and sp.fibre_area_um2.sum() == pytest.approx(64 * 6.25)
    P = sp.isometric_state()
    fs = sp.problem.fibre_stress()
    assert np.all(fs[ecm] == 0.0) and np.all(fs[~ecm] > 50.0)
    # per total (fibres + ECM) area: the ECM dilutes the fibres' stress by its area fraction
    p_fibres = np.mean([PARAMS["fast"].P0_kPa, PARAMS["slow"].P0_kPa])
    assert P < p_fibres and P == pytest.approx(sp.P_iso_1d_kPa, rel=0.05)


def test_compliant_ecm_gets_its_own_material():
    lab = grid(n=2, size=4, line=1)
    s = load_section(lab, table_of(range(1, 5)), 2.5, PARAMS)
    sp = bundle_specimen(s, mesh_pixel_um=2.5, n_axial=1, length_um=10.0, ecm_shear_factor=0.1)
    mats, mat_of = sp.problem.materials, sp.problem.mat_of
    assert set(np.unique(mat_of[sp.ecm_elements]).tolist()) == {1} and (mat_of[~sp.ecm_elements] == 0).all()
    assert mats[1].params[0] == pytest.approx(0.1 * mats[0].params[0]) and mats[1].params[2] == mats[0].params[2]
    # the default ECM is the shipped matrix itself: one material
    assert len(bundle_specimen(s, mesh_pixel_um=2.5, n_axial=1, length_um=10.0).problem.materials) == 1
    with pytest.raises(ValueError, match="ecm_shear_factor = -1"):
        bundle_specimen(s, mesh_pixel_um=2.5, n_axial=1, length_um=10.0, ecm_shear_factor=-1.0)


def test_fe_bundle_with_ecm_against_the_1d_model_over_the_same_area():
    """Free grips (homogeneous deformation): the FE bundle's stress per total area (fibres + ECM) is
    the 1D multi-Hill model with the matrix in parallel and the ECM's share, to the bonded bundle's
    tolerances (tests/fullfem/test_bundle_verification.py: isometric 1e-9, clamp velocity 5e-3);
    the 1D model over the fibres' area only misses by the ECM area fraction."""
    from homogenize.extract import window_velocity
    from fullfem.specimen.bundle import bundle_surrogate
    lab = grid(n=2, size=4, line=1)
    s = load_section(lab, table_of(range(1, 5)), 2.5, PARAMS)
    sp = bundle_specimen(s, mesh_pixel_um=2.5, n_axial=2, length_um=20.0, grips="free", ecm_shear_factor=0.5)
    one_d = bundle_surrogate(sp, per="type").with_matrix(PARAMS.matrix)
    phi_e = sp.ecm_area_fraction
    assert phi_e == pytest.approx(13 / 77) and one_d.ecm_area_fraction == pytest.approx(phi_e, rel=1e-12)
    assert one_d.area_um2 == pytest.approx(sp.area_um2, rel=1e-12) and one_d.ecm_shear_factor == 0.5
    P = sp.isometric_state()
    assert P == pytest.approx(one_d.isometric_stress(), rel=1e-9)
    old = one_d.replace(ecm_area_fraction=0.0, area_um2=float(sp.fibre_area_um2.sum()))    # per fibre area
    assert P / old.isometric_stress() - 1 == pytest.approx(-phi_e, abs=1e-9)
    v3 = window_velocity(sp.load_clamp(0.3, duration_s=0.05), 0.02, 0.05)
    v1 = window_velocity(one_d.load_clamp(0.3, duration_s=0.05, dt_s=1e-4), 0.02, 0.05)
    assert v3 == pytest.approx(v1, rel=5e-3)
    with pytest.raises(ValueError, match=r"ecm_shear_factor = 1.0 but the specimen's ECM has 0.5"):
        bundle_surrogate(sp, ecm_shear_factor=1.0)
