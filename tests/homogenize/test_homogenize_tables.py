"""homogenize.schemas, homogenize.tables, homogenize.comparison: schemas, CSV round trip, table
comparison and its CLI."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from homogenize.compare import main as compare_main
from homogenize.extract import slack_line_fit
from homogenize.hill_fit import fit_hill, hill_stress
from homogenize.comparison import compare_tables
from homogenize.schemas import SCHEMAS, TableError, write_schema
from homogenize.tables import (crossval_from_fv_points, fv_point_row, hill_params_row, read_table,
                               slack_fit_row, write_table)

REPO = Path(__file__).resolve().parents[2]


def _fv_rows():
    rows = []
    for model, scale in (("fe", 1.0), ("surrogate", 1.01)):
        for lf in (0.1, 0.3, 0.5):
            rows.append({"level": "bundle", "model": model, "load_fraction": lf,
                         "velocity_L0_per_s": scale * (1 - lf) / (1 + 8 * lf),
                         "stress_kPa": 140 * lf, "P0_kPa": 140.0, "protocol": "load_clamp"})
    return rows


def make_tables(d: Path) -> Path:
    V = np.linspace(0.05, 0.8, 8)
    fit = fit_hill(V, hill_stress(V, 140.0, 0.9, 8.5))
    write_table("hill_params", [hill_params_row("bundle", "fe", fit)], d)
    write_table("intrinsic_params", [hill_params_row("bundle", "fe", fit)], d)
    write_table("intrinsic_points", [{"level": "bundle", "model": "fe", "design_load_fraction": p,
                                      "V_L0_per_s": v, "stress_kPa": 140.0 * p, "load_fraction": p, "P0_kPa": 140.0,
                                      "start_length_L0": 1.05, "settle_s": 0.03}
                                     for p, v in ((0.1, 0.5), (0.4, 0.15))], d)
    fv = pd.DataFrame(_fv_rows())
    write_table("fv_points", fv, d)
    write_table("crossval", crossval_from_fv_points(fv, "fe", "surrogate"), d)
    dls = [0.09, 0.11, 0.13]
    write_table("slack", [{"level": "fibre_fast", "model": "fe", "dL_fraction": x,
                           "recovery_time_s": (x - 0.075) / 1.63, "reference": "step_end"}
                          for x in dls], d)
    write_table("slack_fit", [slack_fit_row("fibre_fast", "fe",
                                            slack_line_fit(dls, [(x - 0.075) / 1.63 for x in dls]))], d)
    write_table("calibration", [{"level": "bundle", "candidate": "vmax", "parameter": f"vmax_scale[{u}]",
                                 "value": v, "stderr": 1e-4, "n_params": 2, "chosen": 1}
                                for u, v in (("fast", 0.98), ("slow", 1.03))], d)
    write_table("bundle_window_study", [{"level": "bundle", "model": "fe", "window": w, "window_start_s": a,
                                         "window_end_s": b, "Vmax_L0_per_s": v, "kc": k, "n_points": 7}
                                        for w, a, b, v, k in (("20-50 ms", 0.02, 0.05, 0.53, 8.3),
                                                              ("50-100 ms", 0.05, 0.1, 0.53, 8.7))], d)
    write_table("fit_sensitivity", [{"level": "bundle", "model": "fe", "subset": s, "fit_space": "stress",
                                     "load_min": 0.1, "load_max": 0.5, "n_points": 3, "P0_kPa": 140.0,
                                     "Vmax_L0_per_s": 0.9, "kc": 8.5, "error": ""} for s in ("all", "light")], d)
    ms = {"tool": "opensim", "muscle_model": "Thelen2003Muscle"}
    write_table("musculoskeletal_fit", [{**ms, "muscle": "bundle", "curve": c, "max_abs_error": e, "rms_error": e / 3}
                                        for c, e in (("force_length", 0.27), ("force_velocity", 0.02))], d)
    write_table("musculoskeletal_params", [{**ms, "muscle": "bundle", "parameter": n, "value": v, "how": h}
                                           for n, v, h in (("Af", 0.092, "fitted"), ("F0_N", 0.0036, "mapped"))], d)
    write_table("musculoskeletal_check", [{**ms, "quantity": "force_length", "activation": 1.0,
                                           "velocity_L0_per_s": 0.0, "length_L0": L, "surrogate_force_N": 3e-3,
                                           "tool_force_N": 3.1e-3, "rel_error": 0.03} for L in (0.9, 1.0)], d)
    write_table("muscle_composition", [{"muscle": "soleus", "model_names": "soleus", "type_I_number_fraction": 0.7,
                                        "source": "a paper", "read_in": "its abstract"}], d)
    write_table("changes", [{"muscle": "soleus_r", "muscle_class": "Thelen2003Muscle", "property": p, "old": o,
                             "new": n, "slow_area_fraction": 0.7, "temperature_C": 37.0, "intrinsic_kc": 9.3}
                            for p, o, n in (("Af", 0.25, 0.107), ("max_contraction_velocity", 10.0, 8.1))], d)
    write_table("model_check", [{"muscle": "soleus_r", "muscle_class": "Thelen2003Muscle", "model_file": w,
                                 "activation": 1.0, "max_abs_error": e} for w, e in (("original", 0.2),
                                                                                     ("fibre_typed", 1e-6))], d)
    write_table("section_report", [{"fibre_id": f, "action": a, "reason": r, "area_before_um2": b,
                                    "area_after_um2": af} for f, a, r, b, af in
                                   ((3, "dropped", "cut by the image border", 1800.0, 0.0),
                                    (7, "changed", "hole of 25 um^2 filled", 2000.0, 2025.0))], d)
    return d


@pytest.fixture
def ref(tmp_path):
    return make_tables(tmp_path / "ref")


def test_round_trip_and_schema_sidecar(ref):
    hp = read_table("hill_params", ref)
    assert list(hp.columns[:4]) == ["level", "model", "fit_space", "free_params"]
    assert hp["Vmax_L0_per_s"].iloc[0] == pytest.approx(0.9, rel=1e-6)
    assert hp["level"].iloc[0] == "bundle"
    fv = read_table("fv_points", ref)
    # written with 10 significant digits (FLOAT_FORMAT)
    assert fv["velocity_L0_per_s"].to_numpy() == pytest.approx([r["velocity_L0_per_s"] for r in _fv_rows()],
                                                               rel=5e-10, abs=0)
    md = (ref / "tables_schema.md").read_text()
    for name, s in SCHEMAS.items():
        assert f"## {name}.csv" in md
        assert all(f"| {c.name} |" in md for c in s.columns)
    js = json.loads((ref / "tables_schema.json").read_text())
    assert js["crossval"]["keys"] == ["level", "model_a", "model_b", "quantity", "load_fraction"]
    cv = read_table("crossval", ref)
    assert cv["rel_error"].to_numpy() == pytest.approx(0.01, rel=1e-9)


def test_write_validation(tmp_path):
    with pytest.raises(TableError, match="lacks required column.*velocity_L0_per_s"):
        write_table("fv_points", [{"level": "b", "model": "fe", "load_fraction": 0.3}], tmp_path)
    with pytest.raises(TableError, match="undocumented column.*colour"):
        write_table("slack", [{"level": "b", "model": "fe", "dL_fraction": 0.1,
                               "recovery_time_s": 0.01, "colour": "red"}], tmp_path)
    with pytest.raises(TableError, match="unknown table"):
        write_table("hill", [], tmp_path)
    write_schema(tmp_path / "s")
    assert (tmp_path / "s" / "tables_schema.json").is_file()


def test_identical_tables_pass(ref, tmp_path):
    new = make_tables(tmp_path / "new")
    r = compare_tables(new, ref)
    assert r.ok, r.format_text()
    assert set(r.tables) == set(SCHEMAS) and r.n_values > 50
    assert "no differences" in r.format_text()


def test_perturbed_value_reported_with_row_and_column(ref, tmp_path):
    new = make_tables(tmp_path / "new")
    fv = read_table("fv_points", new)
    sel = (fv.model == "surrogate") & (fv.load_fraction == 0.3)
    fv.loc[sel, "velocity_L0_per_s"] *= 1.02
    write_table("fv_points", fv, new)
    r = compare_tables(new, ref, tolerances={"fv_points.velocity_L0_per_s": 0.01})
    assert not r.ok
    (d,) = r.differences
    assert (d.table, d.kind, d.column) == ("fv_points", "value", "velocity_L0_per_s")
    assert d.key == "level=bundle, model=surrogate, load_fraction=0.3"
    assert d.rel_diff == pytest.approx(0.02, rel=1e-6) and d.rtol == 0.01
    text = r.format_text()
    assert "velocity_L0_per_s" in text and "model=surrogate" in text and "rtol=0.01" in text
    # within a looser tolerance: passes; per-table wildcard also works
    assert compare_tables(new, ref, tolerances={"velocity_L0_per_s": 0.05}).ok
    assert compare_tables(new, ref, tolerances={"fv_points.*": (0.05, 0.0)}).ok
    assert not compare_tables(new, ref, rtol=1e-3).ok


def test_missing_row_column_and_table(ref, tmp_path):
    new = make_tables(tmp_path / "new")
    sl = read_table("slack", new)
    write_table("slack", sl[sl.dL_fraction != 0.11], new)
    hp = read_table("hill_params", new).drop(columns=["kc_se"])
    write_table("hill_params", hp, new)
    (new / "crossval.csv").unlink()
    r = compare_tables(new, ref)
    kinds = {(d.table, d.kind): d for d in r.differences}
    assert kinds[("slack", "missing_row")].key == "level=fibre_fast, model=fe, dL_fraction=0.11"
    assert kinds[("hill_params", "missing_column")].column == "kc_se"
    assert ("crossval", "missing_table") in kinds
    # the reverse direction: extra row and extra table
    r2 = compare_tables(ref, new)
    kinds2 = {(d.table, d.kind) for d in r2.differences}
    assert {("slack", "extra_row"), ("hill_params", "extra_column"),
            ("crossval", "extra_table")} <= kinds2


def test_text_columns_and_nan(ref, tmp_path):
    new = make_tables(tmp_path / "new")
    hp = read_table("hill_params", new)
    hp["ci_method"] = "none"
    write_table("hill_params", hp, new)
    r = compare_tables(new, ref, tables=["hill_params"])
    assert [d.column for d in r.differences] == ["ci_method"]
    fv = read_table("fv_points", ref)
    fv["drift_rel"] = np.nan       # NaN in both: equal
    write_table("fv_points", fv, ref)
    write_table("fv_points", fv, new)
    assert compare_tables(new, ref, tables=["fv_points"]).ok


def test_cli_exit_codes(ref, tmp_path, capsys):
    new = make_tables(tmp_path / "new")
    assert compare_main([str(new), str(ref)]) == 0
    sf = read_table("slack_fit", new)
    sf["V0_L0_per_s"] *= 1.1
    write_table("slack_fit", sf, new)
    capsys.readouterr()
    assert compare_main([str(new), str(ref), "--tol", "V0_L0_per_s=0.01"]) == 1
    out = capsys.readouterr().out
    assert "V0_L0_per_s" in out and "level=fibre_fast, model=fe" in out
    assert compare_main([str(new), str(ref), "--tol", "V0_L0_per_s=0.2:0"]) == 0
    assert compare_main([str(new), str(tmp_path / "nowhere")]) == 2
    p = subprocess.run([sys.executable, "-m", "homogenize.compare", str(new), str(ref)],
                       cwd=REPO, capture_output=True, text=True, timeout=60)
    assert p.returncode == 1 and "slack_fit" in p.stdout


def test_row_builders_from_extractors(tmp_path):
    from homogenize.extract import load_clamp_velocity, slack_recovery_time
    from homogenize.tables import slack_row
    t = np.arange(-0.01, 0.1, 1e-4)
    df = pd.DataFrame({"time_s": t, "length_L0": np.where(t < 0, 1.0, 0.97 - 0.4 * t),
                       "stress_kPa": np.where(t < 0, 140.0, 42.0)})
    lc = load_clamp_velocity(df, P0_kPa=140.0)
    row = fv_point_row("fibre_fast", "surrogate", 0.3, lc, P0_kPa=140.0)
    sl = pd.DataFrame({"time_s": t, "length_L0": np.where(t < 0, 1.0, 0.9),
                       "stress_kPa": np.where(t < 0, 140.0, np.maximum(0.0, 1e3 * (t - 0.05)))})
    srow = slack_row("fibre_fast", "surrogate", 0.1, slack_recovery_time(sl, 140.0), 140.0)
    write_table("fv_points", [row], tmp_path)
    write_table("slack", [srow], tmp_path)
    fv = read_table("fv_points", tmp_path)
    assert fv["velocity_L0_per_s"].iloc[0] == pytest.approx(0.4, rel=1e-9)
    assert fv["measured_load_fraction"].iloc[0] == pytest.approx(0.3, rel=1e-12)
    assert fv["window_end_reason"].iloc[0] == "budget"
    s = read_table("slack", tmp_path)
    assert s["t_recovered_s"].iloc[0] == pytest.approx(0.05 + 1.4e-3, abs=1e-12)
    assert s["reference"].iloc[0] == "step_end"
