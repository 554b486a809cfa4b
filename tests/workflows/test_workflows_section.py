"""A user's segmented section in the pipeline: [bundle] section_* keys, section_report.csv,
the stain-typed fibre_table.csv (no FE)."""
import numpy as np
import pandas as pd
import pytest
from PIL import Image

from workflows import stages as st
from workflows.analysis import write_section_tables
from workflows.config import ConfigError, load_config


def segmentation(tmp_path):
    """4 x 4 fibres of 10 px with 1 px lines; the 12 outer ones touch the image border;
    a 2 x 2 px speck (label 99) and a 3 x 3 px hole in fibre 6."""
    lab = np.zeros((43, 43), np.uint16)
    for i in range(4):
        for j in range(4):
            lab[i * 11:i * 11 + 10, j * 11:j * 11 + 10] = 1 + 4 * i + j
    lab[:, -1] = lab[:, -2]
    lab[-1] = lab[-2]
    lab[14:17, 14:17] = 0                           # hole in fibre 6
    lab[21, 21] = 0
    lab[20:22, 20:22] = 99                          # a speck in the ECM crossing
    slow = [6, 11]
    stain = np.where(np.isin(lab, slow), 180, 30).astype(np.uint8)
    Image.fromarray(lab).save(tmp_path / "labels.png")
    Image.fromarray(stain).save(tmp_path / "stain.png")
    return lab


def write_cfg(tmp_path, extra=""):
    text = ("[bundle]\nsection_image = 'labels.png'\nsection_stain_image = 'stain.png'\nsection_pixel_um = 1.0\n"
            "mesh = {mesh_pixel_um = 1.0, n_axial = 2}\n" + extra)
    (tmp_path / "run.toml").write_text(text)
    return tmp_path / "run.toml"


def test_section_report_and_fibre_table_in_the_run_folder(tmp_path):
    segmentation(tmp_path)
    cfg = load_config("quick", write_cfg(tmp_path))
    ps = st.load_params(cfg)
    bm, sec = st.validate_inputs(cfg, ps, fe=False)
    assert sec.fibre_ids.tolist() == [6, 7, 10, 11] and sec.gaps == "ecm" and sec.ecm.any()
    assert bm.ecm_area_um2 > 0
    out = tmp_path / "run"
    out.mkdir()
    files = write_section_tables(cfg, sec, bm, out)
    assert [f.name for f in files] == ["section_report.csv", "fibre_table.csv"]
    rep = pd.read_csv(out / "section_report.csv")
    assert list(rep.columns) == ["fibre_id", "action", "reason", "area_before_um2", "area_after_um2"]
    by_id = rep.set_index("fibre_id")
    assert by_id.loc[99, "action"] == "dropped" and "speck" in by_id.loc[99, "reason"]
    assert sorted(rep[rep.reason == "cut by the image border"].fibre_id) == [1, 2, 3, 4, 5, 8, 9, 12, 13, 14, 15, 16]
    assert by_id.loc[6, "action"] == "changed" and by_id.loc[6, "area_after_um2"] - by_id.loc[6, "area_before_um2"] == 9
    tab = pd.read_csv(out / "fibre_table.csv", comment="#")
    assert dict(zip(tab.fibre_id, tab.fibre_type)) == {6: "slow", 7: "fast", 10: "fast", 11: "slow"}
    # the checked table given back wins over the stain (fibre 7 corrected to slow)
    (tmp_path / "fibres.csv").write_text((out / "fibre_table.csv").read_text().replace("\n7,fast", "\n7,slow"))
    cfg2 = load_config("quick", write_cfg(tmp_path, "section_table = 'fibres.csv'\n"))
    assert st.validate_inputs(cfg2, ps, fe=False)[1].fibre_types[7] == "slow"
    # keep the border fibres, close the gaps
    cfg3 = load_config("quick", write_cfg(tmp_path, "section_border_fibres = 'keep'\nsection_gaps = 'close'\n"))
    sec3 = st.validate_inputs(cfg3, ps, fe=False)[1]
    assert sec3.n_fibres == 16 and not sec3.ecm.any()


@pytest.mark.parametrize("extra,match", [
    ("section_gaps = 'glue'\n", "'bundle.section_gaps' = 'glue' must be one of ['ecm', 'close']"),
    ("section_kind = 'outlines'\n", "'bundle.section_kind' = 'outlines' must be one of ['labels', 'boundaries']"),
    ("section_border_fibres = 'cut'\n", "'bundle.section_border_fibres'"),
    ("section_gap_width_um = -1.0\n", "'bundle.section_gap_width_um' = -1.0 must be >= 0"),
    ("section_stain_types = ['slow', 'slow']\n", "'bundle.section_stain_types'"),
    ("section_stain_types = ['slow', 'medium']\n", "unknown fibre type(s) ['medium']"),
    ("ecm_shear_factor = 0.0\n", "'bundle.ecm_shear_factor' = 0.0 must be > 0"),
])
def test_bad_section_keys(tmp_path, extra, match):
    segmentation(tmp_path)
    with pytest.raises(ConfigError, match=None) as e:
        load_config("quick", write_cfg(tmp_path, extra))
    assert match in str(e.value)


def test_section_image_needs_a_table_or_a_stain(tmp_path):
    segmentation(tmp_path)
    (tmp_path / "run.toml").write_text("[bundle]\nsection_image = 'labels.png'\n")
    with pytest.raises(ConfigError, match="needs 'bundle.section_table' .* or 'bundle.section_stain_image'"):
        load_config("quick", tmp_path / "run.toml")


def test_stain_of_another_shape_is_refused_before_the_fe(tmp_path):
    segmentation(tmp_path)
    Image.fromarray(np.zeros((40, 43), np.uint8)).save(tmp_path / "stain.png")
    cfg = load_config("quick", write_cfg(tmp_path))
    with pytest.raises(ConfigError, match=r"bundle section: .*stain.png: shape \(40, 43\) differs"):
        st.validate_inputs(cfg, st.load_params(cfg), fe=False)


def test_the_worker_rebuilds_the_cleaned_stain_typed_section_from_the_case(tmp_path):
    import json
    from workflows.runner import build_specimen
    segmentation(tmp_path)
    cfg = load_config("quick", write_cfg(tmp_path, "ecm_shear_factor = 0.5\n"))
    ps = st.load_params(cfg)
    case = st.bundle_cases(cfg, ps)[0]
    spec = json.loads(json.dumps(case.specimen))                  # as stored with the case
    assert spec["section"]["options"]["border_fibres"] == "drop" and spec["ecm_shear_factor"] == 0.5
    assert "stain_image_sha256" in spec["section"] and "table_sha256" not in spec["section"]
    sp = build_specimen(spec, case.paths)
    sec = st.validate_inputs(cfg, ps, fe=False)[1]
    assert sp.fibre_ids.tolist() == sec.fibre_ids.tolist() == [6, 7, 10, 11]
    assert sp.fibre_type_of == dict(sec.fibre_types) and sp.ecm_elements.any()
    assert len(sp.problem.materials) == 2


def test_the_1d_models_of_a_section_with_ecm_are_over_its_total_area(tmp_path):
    """The run's multi-Hill bundle (every FE-against-1D comparison) and the surrogate it writes
    carry the mesh's ECM share and the config's ECM shear factor (no FE)."""
    from surrogate.export import load_bundle_model
    from workflows.analysis import export_surrogate, surrogate_models
    segmentation(tmp_path)
    cfg = load_config("quick", write_cfg(tmp_path, "ecm_shear_factor = 0.5\n"))
    ps = st.load_params(cfg)
    bm, sec = st.validate_inputs(cfg, ps, fe=False)
    hb = surrogate_models(cfg, ps, bm, sec)["bundle"]
    assert 0.05 < bm.ecm_area_fraction < 0.3
    assert hb.ecm_area_fraction == pytest.approx(bm.ecm_area_fraction, rel=1e-12) and hb.ecm_shear_factor == 0.5
    assert hb.area_um2 == pytest.approx(bm.area_um2, rel=1e-12)
    fibres = hb.replace(ecm_area_fraction=0.0)
    assert hb.isometric_stress() == pytest.approx((1 - bm.ecm_area_fraction) * fibres.isometric_stress(), rel=1e-12)
    out = tmp_path / "run"
    out.mkdir()
    written = load_bundle_model(export_surrogate(cfg, ps, hb, None, None, out)[1]).multi_hill
    assert (written.ecm_area_fraction, written.ecm_shear_factor) == (hb.ecm_area_fraction, 0.5)
