"""Fibre-typed whole models (issue 30): the composition table, the .osim and MJCF edits, their
bad inputs, and (where opensim imports) the check in OpenSim on the shipped models
arm26 (Thelen2003) and gait10dof18musc (Millard2012), with forward simulations."""
import math
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from surrogate import ParameterError, load_parameter_set
from surrogate.maps import BundleMap
from surrogate.musculoskeletal import tool_check as tc
from surrogate.musculoskeletal.composition import GROUPS, MODELS_DIR, load_composition, slow_area_fraction
from surrogate.musculoskeletal.fibre_typing import (REFERENCE_SLOW_FRACTION, SUPPORTED, fibre_type_mujoco,
                                                    fibre_type_opensim)

ROOT = Path(__file__).resolve().parents[2]
MODELS = MODELS_DIR
ARM, GAIT = MODELS / "arm26.osim", MODELS / "gait10dof18musc.osim"
HAVE = tc.available()
needs_opensim = pytest.mark.skipif(not HAVE["opensim"], reason="opensim is not installed")
needs_mujoco = pytest.mark.skipif(not HAVE["mujoco"], reason="mujoco is not installed")
PS = load_parameter_set()
COLS = "muscle,model_names,type_I_number_fraction,surface_fraction,deep_fraction,combine,source,read_in\n"


def _table(tmp_path, rows, name="comp.csv"):
    p = tmp_path / name
    p.write_text(COLS + "".join(f"{m},{alias},{f},,,one value,test input (not data),none\n" for m, alias, f in rows))
    return p


def _map(s, a=1.0, T=37.0):
    r = BundleMap()(s, a, a, T)
    return {k: float(v[0]) for k, v in r.items()}


def _lopt_L0(s):
    """The CE's optimal length in L0 of the law, lambda_opt / (1 + k), area-weighted."""
    lam = (1 - s) * PS["fast"].lambda_opt + s * PS["slow"].lambda_opt
    k = (1 - s) * PS["fast"].k + s * PS["slow"].k
    return lam / (1 + k)


def _muscle_leaves(path):
    """{(muscle, property path): text} of every leaf under every muscle."""
    root = ET.parse(path).getroot()
    out = {}
    for el in root.iter():
        if el.get("name") and el.find("max_isometric_force") is not None:
            for sub in el.iter():
                if len(sub) == 0 and isinstance(sub.tag, str):
                    out[(el.get("name"), sub.tag, sub.get("name"))] = (sub.text or "").strip()
    return out


# ---------------------------------------------------------------------------- composition table
def test_shipped_composition_rows_are_sourced_and_in_range():
    t = load_composition()
    rows = t.rows
    assert len(rows) >= 10
    assert rows["type_I_number_fraction"].between(0, 1).all()
    assert rows["source"].str.len().gt(10).all() and rows["read_in"].str.len().gt(10).all()
    both = rows.dropna(subset=["surface_fraction", "deep_fraction"])
    assert len(both) >= 1          # the surface/deep rows hold their stated mean
    assert np.allclose(both["type_I_number_fraction"], 0.5 * (both["surface_fraction"] + both["deep_fraction"]),
                       atol=5e-4)


def test_group_rule_and_side_suffix():
    t = load_composition()
    frac = lambda m: t.area_fraction(t.rows.index[t.rows["muscle"] == m][0])
    s, members, rule = t.lookup("vasti_r")
    have = [m for m in GROUPS["vasti"] if m in set(t.rows["muscle"])]
    assert members == have and math.isclose(s, np.mean([frac(m) for m in have]))
    assert t.lookup("soleus_l")[0] == t.lookup("SOLEUS_R")[0] == frac("soleus")
    assert t.lookup("no_such_muscle_r") is None


def test_number_to_area_fraction():
    assert slow_area_fraction(0.3) == 0.3                       # the shipped ratio 1
    n, r = 0.4, 1.3
    assert math.isclose(slow_area_fraction(n, r), n / (n + (1 - n) * r))


def test_composition_bad_input(tmp_path):
    with pytest.raises(ParameterError, match=r"muscle 'x'.*type_I_number_fraction = 1.2.*outside \[0, 1\]"):
        load_composition(_table(tmp_path, [("x", "x", 1.2)]))
    p = tmp_path / "bad.csv"
    p.write_text("muscle,fraction\nx,0.5\n")
    with pytest.raises(ParameterError, match="missing column"):
        load_composition(p)


# ---------------------------------------------------------------------------- OpenSim edit (no opensim)
def test_arm26_thelen_mapping_and_anatomy_unchanged(tmp_path):
    comp = _table(tmp_path, [("biceps_long", "BIClong", 0.25), ("brachialis", "BRA", 0.75)])
    r = fibre_type_opensim(ARM, comp, 30.0, out_dir=tmp_path / "out")
    assert r.changed_muscles == ["BIClong", "BRA"]
    assert r.unchanged_muscles == ["BICshort", "TRIlat", "TRIlong", "TRImed"]
    old, new = _muscle_leaves(ARM), _muscle_leaves(r.path)
    changed = {k for k in old if old[k] != new[k]}
    assert changed == {(m, p, None) for m in ("BIClong", "BRA") for p in ("max_contraction_velocity", "Af")}
    for m, s in (("BIClong", 0.25), ("BRA", 0.75)):
        mp = _map(s, T=30.0)
        assert math.isclose(float(new[(m, "Af", None)]), 1 / mp["kc"], rel_tol=1e-8)
        assert math.isclose(float(new[(m, "max_contraction_velocity", None)]),
                            mp["Vmax_L0_per_s"] / _lopt_L0(s), rel_tol=1e-8)
    ch = pd.read_csv(tmp_path / "out" / "changes.csv")
    rows = ch[ch["property"] == "Af"].set_index("muscle")
    assert rows.loc["BIClong", "old"] == 0.3 and math.isclose(rows.loc["BIClong", "slow_area_fraction"], 0.25)
    assert set(ch.loc[ch["property"] == "(unchanged)", "muscle"]) == {"BICshort", "TRIlat", "TRIlong", "TRImed"}
    cred_old = ET.parse(ARM).getroot().find(".//credits").text
    cred_new = ET.parse(r.path).getroot().find(".//credits").text
    assert cred_new.startswith(cred_old.rstrip()) and cred_new.count("\n") == cred_old.count("\n") + 1


def test_specific_tension_scales_max_isometric_force(tmp_path):
    comp = _table(tmp_path, [("brachialis", "BRA", 0.9)])
    r = fibre_type_opensim(ARM, comp, out_dir=tmp_path, specific_tension=True)
    f_old = float(_muscle_leaves(ARM)[("BRA", "max_isometric_force", None)])
    f_new = float(_muscle_leaves(r.path)[("BRA", "max_isometric_force", None)])
    assert math.isclose(f_new / f_old, _map(0.9)["P0_kPa"] / _map(REFERENCE_SLOW_FRACTION)["P0_kPa"], rel_tol=1e-9)


def test_opensim_bad_inputs(tmp_path):
    comp = _table(tmp_path, [("brachialis", "BRA", 0.5), ("calf", "calf", 0.5), ("neck", "neck", 0.4)])
    with pytest.warns(UserWarning, match=r"no muscle for composition-table muscle\(s\) \['calf', 'neck'\]"):
        fibre_type_opensim(ARM, comp, out_dir=tmp_path)
    mj = tmp_path / "m.xml"
    mj.write_text("<mujoco/>")
    with pytest.raises(ParameterError, match=r"m.xml is not an OpenSim model.*<mujoco>"):
        fibre_type_opensim(mj, comp, out_dir=tmp_path)
    txt = tmp_path / "m.osim"
    txt.write_text("not xml")
    with pytest.raises(ParameterError, match="m.osim is not an OpenSim model .*parse error"):
        fibre_type_opensim(txt, comp, out_dir=tmp_path)
    tree = ET.parse(ARM)
    next(el for el in tree.getroot().iter() if el.get("name") == "BRA").tag = "RigidTendonMuscle"
    tree.write(tmp_path / "rigid.osim")
    with pytest.raises(ParameterError, match=r"BRA \(RigidTendonMuscle\).*supported: \['Thelen2003Muscle'"):
        fibre_type_opensim(tmp_path / "rigid.osim", comp, out_dir=tmp_path)
    with pytest.raises(ParameterError, match="temperature 40.0 C is outside"):
        fibre_type_opensim(ARM, comp, 40.0, out_dir=tmp_path)
    for s in SUPPORTED:
        assert s.endswith("Muscle")


def test_cli_writes_files_and_refuses_bad_input(tmp_path, capsys):
    from workflows.musculoskeletal import main
    comp = _table(tmp_path, [("brachialis", "BRA", 0.5)])
    assert main([str(ARM), "--composition", str(comp), "--out", str(tmp_path / "o")]) == 0
    assert (tmp_path / "o" / "arm26_fibre_typed.osim").exists() and (tmp_path / "o" / "changes.csv").exists()
    assert main([str(ARM), "--temperature", "5", "--out", str(tmp_path / "o")]) == 2
    assert "temperature 5.0 C is outside" in capsys.readouterr().err


# ---------------------------------------------------------------------------- MuJoCo
MJCF = """<mujoco model="two">
  <option timestep="1e-4" gravity="0 0 0"/>
  <default><muscle vmax="3"/></default>
  <worldbody><body name="b"><joint name="x" type="slide" axis="1 0 0"/>
    <inertial pos="0 0 0" mass="1" diaginertia="1e-3 1e-3 1e-3"/></body></worldbody>
  <actuator>
    <muscle name="soleus_r" joint="x" lengthrange="0.05 0.15" force="100"/>
    <muscle name="other" joint="x" lengthrange="0.05 0.15" force="100" vmax="2"/>
  </actuator>
</mujoco>
"""


@needs_mujoco
def test_mujoco_vmax_fitted_to_the_map_checked_with_mj_forward(tmp_path):
    """MuJoCo's fixed curve shape: vmax is the least-squares fit to the map's intrinsic hyperbola
    (surrogate.musculoskeletal.mujoco_fv.fit_vmax), and mj_forward's force is the twin's with it."""
    import mujoco
    from surrogate.musculoskeletal.mujoco_fv import fit_vmax
    from surrogate.musculoskeletal.tool_models import MuJoCoMuscle
    src = tmp_path / "two.xml"
    src.write_text(MJCF)
    comp = _table(tmp_path, [("soleus", "soleus", 0.6)])
    r = fibre_type_mujoco(src, comp, 25.0, out_dir=tmp_path / "o")
    mp = _map(0.6, T=25.0)
    ratio, emax, _ = fit_vmax(mp["kc"])
    vmax = ratio * mp["Vmax_L0_per_s"]
    ch = r.changes.set_index("muscle")
    assert ch.loc["soleus_r", "old"] == 3.0 and math.isclose(ch.loc["soleus_r", "new"], vmax, rel_tol=1e-12)
    assert math.isclose(ch.loc["soleus_r", "fv_fit_max_abs_error"], emax) and emax > 0.05
    assert ch.loc["other", "property"] == "(unchanged)"
    m = mujoco.MjModel.from_xml_path(str(r.path))
    d = mujoco.MjData(m)
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "soleus_r")
    assert math.isclose(m.actuator_gainprm[i, 6], vmax, rel_tol=1e-9)
    assert m.actuator_gainprm[1, 6] == 2.0
    # force at half of vmax shortening, peak length: MuJoCo's own against the twin
    L0 = (0.15 - 0.05) / (m.actuator_gainprm[i, 1] - m.actuator_gainprm[i, 0])
    lopt = 0.05 + (1.0 - m.actuator_gainprm[i, 0]) * L0              # length of normalised 1
    d.qpos[0], d.qvel[0] = lopt, -0.5 * vmax * L0
    d.act[:] = [1.0, 0.0]
    mujoco.mj_forward(m, d)
    twin = MuJoCoMuscle(lopt_L0=1.0, lmin=0.5, lmax=1.6, vmax=vmax, fpmax=1.3, fvmax=1.2)
    expect = 100.0 * float(twin.steady_force(1.0, 1.0, -0.5 * vmax))
    assert math.isclose(-d.actuator_force[i], expect, rel_tol=1e-6)


# ---------------------------------------------------------------------------- OpenSim checks
@pytest.fixture(scope="module")
def gait_typed(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fibre_type_opensim(GAIT, out_dir=tmp_path_factory.mktemp("gait"))


@needs_opensim
def test_gait_millard_force_velocity_in_opensim(gait_typed):
    from surrogate.musculoskeletal.fibre_check import force_velocity_check
    assert gait_typed.unchanged_muscles == ["iliopsoas_l", "iliopsoas_r"]     # no sourced iliopsoas
    assert len(gait_typed.changed_muscles) == 16
    c = force_velocity_check(gait_typed, GAIT, activations=(1.0,), n_points=7)
    e = c.pivot_table(index="muscle", columns="model_file", values="max_abs_error")
    # the fitted curve follows the map's; what is left is Millard's fibre damping (0.1 x v)
    assert (e["fibre_typed"] < e["original"]).all()
    assert (e["fibre_typed"] < 0.1).all()


@needs_opensim
def test_gait_fibre_typed_runs_forward(gait_typed):
    from surrogate.musculoskeletal.fibre_check import simulate
    d = simulate(gait_typed.path, duration_s=0.5, coordinate="pelvis_ty", accuracy=1e-2)
    assert math.isclose(d["time_s"].iloc[-1], 0.5) and np.isfinite(d["pelvis_ty"]).all()


@needs_opensim
def test_arm26_in_opensim_check_and_burst(tmp_path):
    from workflows.musculoskeletal import run
    comp = ROOT / "examples" / "arm26_composition_illustrative.csv"
    res = run(ARM, comp, out_dir=tmp_path, check=True, simulate=True, excite=("BIClong", "BICshort", "BRA"),
              lock=("r_shoulder_elev",), coordinate="r_elbow_flex")
    c = res["check"].set_index(["model_file", "activation"])
    # Thelen at full activation is the map's hyperbola exactly (Af = 1/kc, vmax = Vmax / lopt)
    assert c.loc[("fibre_typed", 1.0), "max_abs_error"].max() < 1e-3
    # at half activation Thelen's top speed falls to 0.625 vmax: the lost part, measured
    assert c.loc[("fibre_typed", 0.5), "max_abs_error"].min() > 0.05
    mo = res["motion"]
    assert (tmp_path / "motion.png").exists() and (tmp_path / "model_check.csv").exists()
    # slower, more curved flexors (vmax 10 -> ~8.5 lopt/s, Af 0.3 -> ~0.19) flex the elbow less
    assert mo["fibre_typed"].iloc[-1] < mo["original"].iloc[-1] - 0.1


@needs_opensim
def test_degroote_gets_vmax_only_and_keeps_its_shape(tmp_path):
    from surrogate.musculoskeletal.fibre_check import as_degroote, force_velocity_check
    dg = as_degroote(ARM, tmp_path / "arm26_dg.osim")
    comp = _table(tmp_path, [("biceps_long", "BIClong", 0.3)])
    r = fibre_type_opensim(dg, comp, out_dir=tmp_path / "o")
    ch = r.changes[r.changes["muscle"] == "BIClong"]
    assert list(ch["property"]) == ["max_contraction_velocity"] and "shape fixed" in ch["note"].iloc[0]
    c = force_velocity_check(r, dg, activations=(1.0,), n_points=7).set_index("model_file")["max_abs_error"]
    # vmax fitted to the map's hyperbola, the fixed curve shape stays: the lost part, measured
    assert c["fibre_typed"] < c["original"] and c["fibre_typed"] > 0.05
    # OpenSim's curve is the one the fit used: its residual over the fit's points is the reported one
    full = force_velocity_check(r, dg, activations=(1.0,), n_points=101, u_max=1.0).set_index("model_file")
    assert full.loc["fibre_typed", "rms_error"] == pytest.approx(ch["fv_fit_rms_error"].iloc[0], rel=0.03)
    assert full.loc["fibre_typed", "rms_error"] < full.loc["original", "rms_error"]


def test_opensim_section_override_default_fraction_and_summary(tmp_path):
    """OpenSim alike: --section takes a muscle's composition from a typed cross-section (the FE
    stage's loader), --default-slow-fraction types the muscles no table names, and the summary
    lists what happened."""
    from workflows.musculoskeletal import main, section_fraction
    s, credit = section_fraction(ROOT / "data" / "studies" / "segmented_example.toml")
    assert 0.3 < s < 0.7 and "31 fibres" in credit
    comp = _table(tmp_path, [("brachialis", "BRA", 0.5)])
    r = fibre_type_opensim(ARM, comp, out_dir=tmp_path / "o", overrides={"BIClong": (s, credit)},
                           default_slow_fraction=0.4)
    ch = r.changes[r.changes.property == "Af"].set_index("muscle")
    assert ch.loc["BIClong", "rule"] == f"section ({credit})" and math.isclose(ch.loc["BIClong", "slow_area_fraction"], s)
    assert ch.loc["BRA", "rule"] == "name" and ch.loc["TRIlong", "rule"].startswith("default")
    assert r.summary["typed"] == 6 and sorted(r.summary["defaulted"]) == ["BICshort", "TRIlat", "TRIlong", "TRImed"]
    assert main([str(ARM), "--composition", str(comp), "--out", str(tmp_path / "c"), "--section",
                 f"BIClong={ROOT / 'data' / 'studies' / 'segmented_example.toml'}"]) == 0
    assert main([str(ARM), "--out", str(tmp_path / "d")]) == 1          # the shipped table names no arm muscle
