"""MJCF models as the MuJoCo community writes them (surrogate.musculoskeletal.mjcf, fibre_typing,
mujoco_fv, mjcf_check): every muscle spelling, nested class defaults, includes with a relative
meshdir, unnamed actuators, missing includes; both reading routes agree; the typed model loads,
steps and carries the fitted (or exact) intrinsic curve; names as models spell them; the summary."""
import math
import shutil
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from surrogate import ParameterError
from surrogate.hill import hill_hyperbola
from surrogate.maps import BundleMap
from surrogate.musculoskeletal import tool_check as tc
from surrogate.musculoskeletal.composition import load_composition
from surrogate.musculoskeletal.fibre_typing import fibre_type_mujoco
from surrogate.musculoskeletal.mjcf import read_spec, read_xml
from surrogate.musculoskeletal.mujoco_fv import exact_fv, fit_vmax, mujoco_fv

ROOT = Path(__file__).resolve().parents[2]
LEG = ROOT / "examples" / "mjcf_leg" / "leg.xml"
needs_mujoco = pytest.mark.skipif(not tc.available()["mujoco"], reason="mujoco is not installed")

#: a model with every construct: three-level class nesting, both spellings, a <muscle> default,
#: partial vectors, an unnamed muscle, a non-muscle actuator, an include of an include
MAIN = """<mujoco model="fixture">
  <compiler meshdir="meshes"/>
  <asset><mesh name="box" file="box.obj"/></asset>
  <default>
    <default class="a">
      <general dyntype="muscle" gaintype="muscle" biastype="muscle"
               gainprm="0.7 1.1 -1 200 0.5 1.6 9 1.3 1.25" biasprm="0.7 1.1 -1 200 0.5 1.6 9 1.3 1.25"/>
      <default class="b">
        <general gainprm="0.7 1.1 -1 200 0.5 1.6 7"/>
        <default class="c"><general dynprm="0.02 0.05 0"/></default>
      </default>
    </default>
    <default class="m"><muscle vmax="4" lmin="0.4"/>
      <default class="m2"><muscle fpmax="1.5"/></default>
    </default>
  </default>
  <include file="inc/world.xml"/>
</mujoco>
"""
WORLD = """<mujoco>
  <worldbody><body name="b" pos="0 0 1"><joint name="j" type="hinge" axis="0 1 0" range="-1 1"/>
    <geom type="mesh" mesh="box" mass="1"/><site name="s1" pos="0.05 0 -0.1"/></body>
    <site name="s0" pos="0.05 0 1.2"/></worldbody>
  <tendon><spatial name="t"><site site="s0"/><site site="s1"/></spatial></tendon>
  <include file="inc/acts.xml"/>
</mujoco>
"""
ACTS = """<mujoco><actuator>
  <general name="soleus_r" class="c" tendon="t"/>
  <general name="tibant_l" class="b" joint="j"/>
  <general name="vaslat_r" joint="j" dyntype="muscle" gaintype="muscle" biastype="muscle"
           gainprm="0.75 1.05 -1 200 0.5 1.6 6 1.3 1.2" biasprm="0.75 1.05 -1 200 0.5 1.6 6 1.3 1.2"/>
  <muscle name="glmax1_r" class="m2" joint="j"/>
  <muscle name="glmax2_r" class="m" joint="j" vmax="2"/>
  <general name="bflh_r" class="m" joint="j" gainprm="0.7 1.1"/>
  <muscle joint="j"/>
  <motor name="motor" joint="j"/>
  <muscle name="mystery_r" joint="j"/>
</actuator></mujoco>
"""


def _box(path):
    path.write_text("v -0.05 -0.05 0\nv 0.05 -0.05 0\nv 0.05 0.05 0\nv -0.05 0.05 0\nv 0 0 -0.2\n"
                    "f 1 2 3\nf 1 3 4\nf 1 2 5\nf 2 3 5\nf 3 4 5\nf 4 1 5\n")


@pytest.fixture()
def fixture_model(tmp_path):
    d = tmp_path / "model"
    (d / "inc").mkdir(parents=True)
    (d / "meshes").mkdir()
    (d / "fixture.xml").write_text(MAIN)
    (d / "inc" / "world.xml").write_text(WORLD)
    (d / "inc" / "acts.xml").write_text(ACTS)
    _box(d / "meshes" / "box.obj")
    return d / "fixture.xml"


def test_xml_route_finds_every_spelling_and_class(fixture_model):
    m = read_xml(fixture_model)
    mus = {a.name: a for a in m.muscles}
    assert set(mus) == {"soleus_r", "tibant_l", "vaslat_r", "glmax1_r", "glmax2_r", "bflh_r", "", "mystery_r"}
    assert "motor" not in mus
    assert mus["soleus_r"].spelling == "general, class c" and mus["vaslat_r"].spelling == "general"
    assert mus["glmax1_r"].spelling == "muscle"
    # three levels: a -> b (vmax 7, the rest of a's vector kept) -> c (its dynprm)
    assert mus["soleus_r"].vmax == 7.0 and mus["soleus_r"].fvmax == 1.25 and list(mus["soleus_r"].dynprm[:2]) == [0.02, 0.05]
    assert mus["glmax1_r"].vmax == 4.0 and mus["glmax1_r"].gainprm[7] == 1.5 and mus["glmax1_r"].gainprm[4] == 0.4
    assert mus["glmax2_r"].vmax == 2.0 and mus[""].vmax == 1.5                  # MuJoCo's default
    assert list(mus["bflh_r"].gainprm[:2]) == [0.7, 1.1] and list(mus["bflh_r"].biasprm[:2]) == [0.75, 1.05]
    assert m.spellings == {"general, class <name>": 3, "general": 1, "muscle": 4}


@needs_mujoco
def test_both_routes_agree_on_every_muscle(fixture_model):
    for f in (fixture_model, LEG):
        x, s = read_xml(f), read_spec(f)
        assert [a.name for a in x.actuators] == [a.name for a in s.actuators]
        for a, b in zip(x.actuators, s.actuators):
            assert a.is_muscle == b.is_muscle, a.name
            if a.is_muscle:
                np.testing.assert_array_equal(a.gainprm, b.gainprm, err_msg=a.name)
                np.testing.assert_array_equal(a.biasprm, b.biasprm, err_msg=a.name)
                np.testing.assert_array_equal(a.dynprm[:3], b.dynprm[:3], err_msg=a.name)


def test_missing_include_and_unknown_class_are_named(tmp_path, fixture_model):
    (fixture_model.parent / "inc" / "acts.xml").unlink()
    with pytest.raises(ParameterError, match=r"<include file='inc/acts.xml'> not found .*relative to the main model"):
        read_xml(fixture_model)
    bad = tmp_path / "bad.xml"
    bad.write_text('<mujoco><actuator><general name="x" class="nope" joint="j"/></actuator></mujoco>')
    with pytest.raises(ParameterError, match="names default class 'nope'"):
        read_xml(bad)
    notmj = tmp_path / "n.xml"
    notmj.write_text("<OpenSimDocument/>")
    with pytest.raises(ParameterError, match="not an MJCF model"):
        read_xml(notmj)


def test_fit_dont_copy():
    """MuJoCo's fixed shape against the hyperbola: the least-squares vmax and its residual."""
    u = np.linspace(0, 1, 101)
    for kc in (3.0, 8.53, 16.0):
        r, emax, erms = fit_vmax(kc)
        target = np.array([hill_hyperbola(float(x), kc) for x in u])
        d = mujoco_fv(-u / r) - target
        assert emax == pytest.approx(np.abs(d).max()) and erms == pytest.approx(np.sqrt(np.mean(d ** 2)))
        for q in (0.98 * r, 1.02 * r):           # a minimum: either side is worse
            assert np.sum((mujoco_fv(-u / q) - target) ** 2) > np.sum(d ** 2)
        assert 0.05 < emax < 0.25                # measured 0.09-0.16: what MuJoCo's curve cannot follow
    assert fit_vmax(16.0)[0] < fit_vmax(3.0)[0]    # more curvature, a lower fitted top speed
    assert float(exact_fv(-0.3, 8.53)) == pytest.approx(hill_hyperbola(0.3, 8.53))


@pytest.mark.parametrize("route", ["xml", "mjspec"])
def test_typed_model_loads_from_another_folder_and_carries_the_fit(fixture_model, tmp_path, route):
    if route == "mjspec" and not tc.available()["mujoco"]:
        pytest.skip("mujoco is not installed")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = fibre_type_mujoco(fixture_model, None, 37.0, out_dir=tmp_path / "typed" / "deep", route=route)
    s = r.summary
    assert s["muscles"] == 8 and s["by_spelling"] == {"general, class <name>": 3, "general": 1, "muscle": 4}
    assert s["untouched"]["no name to match (unnamed actuators)"] == ["#6"]
    assert s["untouched"]["not in the composition table (--default-slow-fraction types them)"] == ["mystery_r"]
    rules = {m: g.rule.iloc[0] for m, g in r.changes[r.changes.property == "vmax"].groupby("muscle")}
    assert rules["soleus_r"] == rules["tibant_l"] == rules["vaslat_r"] == "name"
    assert rules["glmax1_r"] == "name" and rules["bflh_r"].startswith("alias 'bflh'")
    bmap = BundleMap()
    comp = load_composition()
    for m, g in r.changes[r.changes.property == "vmax"].groupby("muscle"):
        row = g.iloc[0]
        V = float(bmap(comp.lookup(m)[0], 1, 1, 37.0)["Vmax_L0_per_s"][0])
        kc = float(row.intrinsic_kc)
        assert float(row.intrinsic_Vmax_L0_per_s) == pytest.approx(V, rel=1e-12)
        assert float(row.new) == pytest.approx(fit_vmax(kc)[0] * V, rel=1e-12)
        assert float(row.fv_fit_max_abs_error) == pytest.approx(fit_vmax(kc)[1], rel=1e-12)
    text = r.path.read_text()
    assert "<include" not in text and "Fibre-typed by fibre-fem-hill" in text
    if tc.available()["mujoco"]:
        import mujoco
        m = mujoco.MjModel.from_xml_path(str(r.path))          # the mesh resolves from the new folder
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "soleus_r")
        row = r.changes[(r.changes.muscle == "soleus_r") & (r.changes.property == "vmax")].iloc[0]
        assert m.actuator_gainprm[i, 6] == pytest.approx(float(row.new), rel=1e-9)
        assert m.actuator_gainprm[i, 8] == 1.25                                     # fvmax kept
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "mystery_r")
        assert m.actuator_gainprm[j, 6] == 1.5                                      # untouched


@needs_mujoco
def test_check_loads_steps_and_measures_the_curve(tmp_path):
    from surrogate.musculoskeletal.mjcf_check import mujoco_check
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fitted = fibre_type_mujoco(LEG, None, 37.0, out_dir=tmp_path / "fit")
        exact = fibre_type_mujoco(LEG, None, 37.0, out_dir=tmp_path / "exact", exact_fv=True)
    a, b = mujoco_check(fitted), mujoco_check(exact)
    assert len(a) == len(b) == 5 and a.steps_ok.all() and b.steps_ok.all()
    assert (b.max_abs_error < 1e-8).all()                            # the user gain is the hyperbola
    residual = fitted.changes.set_index("muscle").groupby(level=0)["fv_fit_max_abs_error"].first()
    for _, row in a.iterrows():                                      # mj_forward's curve: the fit's residual
        assert 0.03 < row.max_abs_error <= float(residual[row.muscle]) + 1e-6


def test_default_fraction_and_section_override(tmp_path, fixture_model):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = fibre_type_mujoco(fixture_model, None, 37.0, out_dir=tmp_path / "d", route="xml", default_slow_fraction=0.4,
                              overrides={"vaslat_r": (0.9, "section my.toml")})
    ch = r.changes[r.changes.property == "vmax"].set_index("muscle")
    assert ch.loc["mystery_r", "rule"].startswith("default") and ch.loc["mystery_r", "slow_area_fraction"] == 0.4
    assert ch.loc["vaslat_r", "rule"] == "section (section my.toml)" and ch.loc["vaslat_r", "slow_area_fraction"] == 0.9
    assert r.summary["defaulted"] == ["mystery_r"]
    with pytest.raises(ParameterError, match="no such muscle"):
        fibre_type_mujoco(fixture_model, None, 37.0, out_dir=tmp_path / "e", route="xml", overrides={"nope": 0.5})
    with pytest.raises(ParameterError, match="default_slow_fraction = 1.5"):
        fibre_type_mujoco(fixture_model, None, 37.0, out_dir=tmp_path / "e", route="xml", default_slow_fraction=1.5)


def test_cli_summary_exit_codes_and_section(tmp_path, fixture_model, capsys):
    from workflows.musculoskeletal import main
    assert main([str(fixture_model), "--out", str(tmp_path / "o"), "--section",
                 f"vaslat_r={ROOT / 'data' / 'studies' / 'segmented_example.toml'}"]) == 0
    out = capsys.readouterr().out
    assert "8 muscle(s) found (3 general, class <name>, 1 general, 4 muscle)" in out and "untouched" in out
    ch = pd.read_csv(tmp_path / "o" / "changes.csv")
    assert ch.loc[ch.muscle == "vaslat_r", "rule"].iloc[0].startswith("section (section segmented_example.toml")
    none = tmp_path / "none.xml"
    none.write_text('<mujoco><worldbody><body><joint name="j" limited="true" range="-1 1"/><geom size="0.1" mass="1"/></body></worldbody>'
                    '<actuator><muscle name="mystery" joint="j"/></actuator></mujoco>')
    assert main([str(none), "--out", str(tmp_path / "n")]) == 1
    assert "none typed" in capsys.readouterr().err
    empty = tmp_path / "empty.xml"
    empty.write_text('<mujoco><worldbody/></mujoco>')
    assert main([str(empty), "--out", str(tmp_path / "e")]) == 1
    assert "no muscle actuator found" in capsys.readouterr().err
    assert main([str(fixture_model), "--out", str(tmp_path / "o"), "--section", "vaslat_r"]) == 2


def test_names_as_models_spell_them():
    t = load_composition()
    same = {n: t.lookup(n) for n in ("glmax1_r", "glmax2_l", "GLMAX3_R", "glut_max_r", "glmax4_r")}
    assert len({v[0] for v in same.values()}) == 1                  # one muscle, every head and side
    assert t.lookup("glmax4_r")[2].startswith("head 4 of 'glmax'")
    assert t.lookup("bflh_r")[1] == t.lookup("bifemlh_r")[1] == ["biceps_femoris_long_head"]
    assert t.lookup("r_soleus")[0] == t.lookup("soleus-L")[0] == t.lookup("Soleus_right")[0]
    assert t.lookup("mystery_r") is None
