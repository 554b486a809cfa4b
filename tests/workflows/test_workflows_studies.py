"""workflows.studies: the physiology sweeps, FE against the 1D model with the same physics."""
import json

import numpy as np
import pandas as pd
import pytest

from workflows.config import ConfigError
from workflows.studies import STUDIES, run_study, study_points


def test_every_study_file_loads_and_validates(tmp_path):
    from workflows.studies import _point_config
    for name in STUDIES:
        points, x_label = study_points(name)
        assert len(points) >= 3 and x_label
        for p in points:
            _point_config(p)               # a valid run configuration


def test_unknown_study():
    with pytest.raises(ConfigError, match="unknown study 'age'"):
        study_points("age")


def test_temperature_study_fe_against_1d(tmp_path):
    t = run_study("temperature", tmp_path, workers=0, progress=False)
    assert set(t.point) == {"T12", "T25", "T37"} and set(t.model) == {"fe", "multi_hill_matrix", "surrogate"}
    fe = t[t.model == "fe"].set_index("point")
    one = t[t.model == "multi_hill_matrix"].set_index("point")
    assert fe.Vmax_L0_per_s["T12"] < fe.Vmax_L0_per_s["T25"] < fe.Vmax_L0_per_s["T37"]
    assert (abs(fe.Vmax_L0_per_s / one.Vmax_L0_per_s - 1) < 0.04).all()      # measured <= 2.4 %
    assert (abs(fe.P_iso_kPa / one.P_iso_kPa - 1) < 1e-8).all()              # isometric: F = I
    cv = pd.read_csv(tmp_path / "crossval.csv")
    assert set(cv.level) == {"T12", "T25", "T37"} and set(cv.model_b) == {"multi_hill_matrix", "surrogate"}
    # the surrogate calibrated at 12 C predicts the warm bundles' clamps (measured max 2.7 %)
    sur = cv[(cv.model_b == "surrogate") & (cv.quantity == "velocity_L0_per_s")]
    assert sur[sur.level == "T12"].rel_error.abs().max() < 0.01
    assert sur.rel_error.abs().max() < 0.05
    assert (tmp_path / "figures" / "study_temperature.png").stat().st_size > 10_000
    from workflows.integrity import verify_run
    assert verify_run(tmp_path)[0] == []                                     # the study's folder verifies
    case = sorted((tmp_path / "cases").glob("bundle-clamp-*.csv"))[0]
    case.write_bytes(case.read_bytes()[:len(case.read_bytes()) // 2])         # damaged: recomputed, not reused
    assert len(verify_run(tmp_path)[0]) == 1
    again = run_study("temperature", tmp_path, workers=0, progress=False)    # resumes: only that case recomputed
    pd.testing.assert_frame_equal(again, t)
    fe_cases = json.loads((tmp_path / "manifest.json").read_text())["studies"]["temperature"]["fe_cases"]
    assert fe_cases["computed"] == 1 and list(fe_cases["damaged"]) == [case.stem]
    assert verify_run(tmp_path)[0] == []


def test_map_grid_points_are_valid_configurations(tmp_path):
    from surrogate.params import read_toml
    from workflows.studies import STUDIES_DIR, _map_point, _point_config
    spec = read_toml(STUDIES_DIR / "maps.toml")
    p = _map_point(0.0, 0.5, 1.0, 37.0, "grid")
    cfg = _point_config(p)
    assert cfg.slow_area_fraction == 0.0 and cfg.activation == {"fast": 0.5, "slow": 1.0}
    assert cfg.temperature_C == 37.0
    # the shipped map (data/studies/bundle_maps.csv) is the sweep of this file's grid
    from surrogate.maps import COORDS, BundleMap
    axes = BundleMap().axes
    for c, a in zip(COORDS, axes):
        np.testing.assert_array_equal(a, spec[c], err_msg=c)
    assert len(spec["held_out"]) == 23 and all(len(h) == 4 for h in spec["held_out"])


def test_maps_summary_of_a_finished_run(tmp_path):
    """maps_summary reads crossval.csv and bundle_maps.csv of a run folder: chosen points, the
    random points' largest error and count within 2 %, the grid's median relative se."""
    from surrogate.maps import COORDS, QUANTITIES
    from workflows.studies import maps_summary
    spec = {"slow_area_fraction": [0.0, 1.0], "activation_fast": [1.0], "activation_slow": [1.0],
            "temperature_C": [12.0, 37.0], "held_out": [[0.5, 1.0, 1.0, 20.0], [0.2, 1.0, 1.0, 30.0],
                                                        [0.9, 1.0, 1.0, 14.0], [0.4, 1.0, 1.0, 25.0]],
            "held_out_chosen": 2}
    grid = pd.DataFrame([dict(zip(COORDS, (s, 1.0, 1.0, T))) for s in (0.0, 1.0) for T in (12.0, 37.0)])
    for qt in ("protocol", "intrinsic"):
        for q in QUANTITIES:
            grid[f"{qt}_{q}"] = 10.0
            grid[f"{qt}_{q}_se"] = [0.1, 0.2, 0.3, 0.4]
    grid.to_csv(tmp_path / "bundle_maps.csv", index=False)
    labels = ["held_out-s0.5-f1-l1-T20", "held_out-s0.2-f1-l1-T30", "held_out-s0.9-f1-l1-T14",
              "held_out-s0.4-f1-l1-T25"]
    errs = [0.001, -0.01, 0.03, -0.015]
    rows = [{"level": lab, "model_a": "fe", "model_b": "map", "quantity": f"{qt}_{q}", "rel_error": e}
            for qt in ("protocol", "intrinsic") for q in QUANTITIES for lab, e in zip(labels, errs)]
    rows.append({"level": labels[2], "model_a": "fe", "model_b": "multi_hill_matrix", "quantity": "protocol_kc",
                 "rel_error": 0.9})                                      # not the map's: ignored
    pd.DataFrame(rows).to_csv(tmp_path / "crossval.csv", index=False)
    fits = [{"point": f"grid-{k}", "series": "grid", "model": m, "quantity": qt, **{q: v for q in QUANTITIES}}
            for k, (a, b) in enumerate(((10.0, 10.1), (20.0, 19.9), (5.0, 5.0))) for qt in ("protocol", "intrinsic")
            for m, v in (("fe", a), ("multi_hill_matrix", b))]
    fits.append({"point": "held_out-x", "series": "held_out", "model": "multi_hill_matrix", "quantity": "intrinsic",
                 **{q: 99.0 for q in QUANTITIES}})
    pd.DataFrame(fits).to_csv(tmp_path / "study_maps.csv", index=False)
    t = maps_summary(tmp_path, spec).set_index(["quantity", "map_quantity"])
    r = t.loc[("intrinsic", "kc")]
    assert r.chosen_1_rel_error == 0.001 and r.chosen_2_rel_error == -0.01
    assert r.n_random == 2 and r.random_max_abs_rel_error == 0.03 and r.random_within == 1
    assert r.grid_median_rel_se == pytest.approx(0.025)
    assert r.fe_vs_1d_max_abs_rel == pytest.approx(0.01) and r.fe_vs_1d_median_abs_rel == pytest.approx(0.005)
    assert (tmp_path / "maps_summary.csv").exists() and len(t) == 10
