"""The pipeline end to end on a tiny configuration (serial), rerun, and a 2-worker Dask run."""
import importlib.util
import json
import math
import shutil
import subprocess
import sys

import pandas as pd
import pytest

from workflows_tiny import ROOT, TINY, env, run_module, write_config

TABLES = ["hill_params", "fv_points", "crossval", "slack", "slack_fit", "calibration", "bundle_window_study",
          "fit_sensitivity", "musculoskeletal_fit", "musculoskeletal_params"]
HAVE_TOOLS = importlib.util.find_spec("opensim") is not None or importlib.util.find_spec("mujoco") is not None


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("serial")
    cfg = write_config(d)
    out = d / "run"
    r = run_module("workflows.pipeline", "--config", cfg, "--out", out, "--workers", "0", "--no-progress")
    assert r.returncode == 0, r.stderr
    return cfg, out, r


def test_pipeline_writes_every_output(serial_run):
    from homogenize import read_table
    cfg, out, r = serial_run
    for t in TABLES:
        assert (out / f"{t}.csv").is_file(), t
    assert (out / "tables_schema.md").is_file() and (out / "tables_schema.json").is_file()
    fv = read_table("fv_points", out)
    levels = {"fibre_fast", "fibre_slow", "bundle"}
    assert set(fv.level) == levels
    assert set(fv.model) == {"fe", "hill_input", "multi_hill", "multi_hill_matrix", "single_hill_eq",
                             "surrogate", "surrogate_cv"}
    fe = fv[fv.model == "fe"]
    assert len(fe) == 9 and (fe.velocity_L0_per_s > 0).all()
    # faster shortening at lower load, fast fibres faster than slow ones
    for lev, g in fe.groupby("level"):
        assert g.sort_values("load_fraction").velocity_L0_per_s.is_monotonic_decreasing, lev
    v = fe.set_index(["level", "load_fraction"]).velocity_L0_per_s
    assert v["fibre_fast", 0.2] > v["bundle", 0.2] > v["fibre_slow", 0.2]
    hp = read_table("hill_params", out)
    bfe = hp[(hp.level == "bundle") & (hp.model == "fe")].iloc[0]
    assert 100 < bfe.P0_kPa < 150 and bfe.P0_kPa_se > 0 and bfe.kc > 0 and bfe.Vmax_L0_per_s > 0
    cv = read_table("crossval", out)
    assert set(cv.model_a) == {"fe"} and set(cv.model_b) == {"hill_input", "multi_hill", "multi_hill_matrix",
                                                             "single_hill_eq", "surrogate", "surrogate_cv"}
    vel = cv[cv.quantity == "velocity_L0_per_s"]
    assert len(vel) == 3 * 6 * 3
    # the exported surrogate calibrated to the FE, and its held-out (leave-one-load-out) check
    for lev in levels:
        assert vel[(vel.level == lev) & (vel.model_b == "surrogate")].rel_error.abs().max() < 0.01, lev
        assert vel[(vel.level == lev) & (vel.model_b == "surrogate_cv")].rel_error.abs().max() < 0.015, lev
    us = cv[cv.quantity.str.startswith("stress_kPa[")]
    assert set(us.quantity) == {"stress_kPa[fast]", "stress_kPa[slow]"} and len(us) == 2 * 3
    assert (us.value_a > 0).all() and (us.abs_error.abs() < 0.02 * 137).all()   # within 2 % of P0
    assert set(hp.model) == {"fe", "multi_hill", "surrogate"}
    cal = read_table("calibration", out)
    assert set(cal.level) == levels and set(cal.candidate) == {"vmax", "vmax+kc"}
    assert cal.groupby("level").chosen.max().eq(1).all() and (cal.stderr > 0).all()
    assert set(cv[cv.model_b == "multi_hill_matrix"].level) == levels
    fib = cv[(cv.level == "fibre_fast") & (cv.model_b == "multi_hill")]
    assert fib.rel_error.abs().max() < 0.15          # the FE fibre follows its own Hill law
    sl = read_table("slack", out)
    assert set(sl.level) == {"fibre_fast", "fibre_slow"} and (sl.recovery_time_s > 0).all()
    sf = read_table("slack_fit", out)
    assert set(sf.model) == {"fe", "multi_hill"}
    # figures, VTU of the middle-load clamps, cases
    for f in ("load_clamp_traces", "force_velocity", "power_velocity", "slack_test"):
        assert (out / "figures" / f"{f}.png").stat().st_size > 1000, f
    vtu = sorted(p.name for p in (out / "vtu").iterdir())
    assert len(vtu) == 3 and all("p0.5" in n for n in vtu)
    assert all(list((out / "vtu" / n).glob("*.vtu")) and list((out / "vtu" / n).glob("*.pvd")) for n in vtu)
    assert len(list((out / "cases").glob("*.json"))) == 3 + 3 + 2 + 3 + 2 + 3
    # the window study: its own 0.06 s bundle clamps, FE and 1D models, fixed windows + after_transient
    ws = read_table("bundle_window_study", out)
    assert set(ws.model) == {"fe", "multi_hill_matrix", "surrogate"}
    assert set(ws.window) == {"10-30 ms", "30-60 ms", "after_transient"}
    fixed = ws[ws.window != "after_transient"]
    assert (fixed.n_points == 4).all() and (fixed.kc > 0).all() and (fixed.Vmax_L0_per_s_se > 0).all()
    fe_ws = fixed[fixed.model == "fe"].set_index("window")
    su_ws = fixed[fixed.model == "surrogate"].set_index("window")
    assert (abs(su_ws.Vmax_L0_per_s / fe_ws.Vmax_L0_per_s - 1) < 0.02).all()
    assert (out / "figures" / "window_study.png").stat().st_size > 1000
    assert "FE fits P0 kPa/Vmax L0/s/k_c" in r.stdout and str(out) in r.stdout
    assert r.stdout.strip().count("\n") == 0          # one summary line
    # the bundle surrogate as OpenSim and MuJoCo muscles, with their fit and in-tool check
    osim_models = {"Thelen2003Muscle", "DeGrooteFregly2016Muscle"} | (
        {"Millard2012EquilibriumMuscle"} if importlib.util.find_spec("opensim") else set())
    assert {p.name for p in (out / "opensim").iterdir()} == {f"bundle_{m}.osim" for m in osim_models}
    assert (out / "mujoco" / "bundle.xml").is_file()
    mf = read_table("musculoskeletal_fit", out)
    assert set(mf.muscle_model) == osim_models | {"muscle"}
    assert (mf.max_abs_error > 0).all() and (mf.max_abs_error < 0.5).all()
    if HAVE_TOOLS:
        mc = read_table("musculoskeletal_check", out)
        assert {"force_length", "force_velocity", "release_velocity"} <= set(mc.quantity)


def test_every_table_is_documented(serial_run):
    """Every table has a schema, every column and every model name is defined in tables_schema.md,
    and no number is written with more than 10 significant digits."""
    import re
    from homogenize.schemas import MODELS, SCHEMAS
    _, out, _ = serial_run
    md = (out / "tables_schema.md").read_text()
    for t in TABLES + (["musculoskeletal_check"] if HAVE_TOOLS else []):
        df = pd.read_csv(out / f"{t}.csv")
        assert [c.name for c in SCHEMAS[t].columns if c.name in df.columns] == list(df.columns), t
        for col in ("model", "model_a", "model_b"):
            for m in (df[col].dropna().unique() if col in df else []):
                assert m in MODELS and f"| {m} |" in md, (t, m)
        for num in re.findall(r"(?<![\w.])-?\d+\.\d+(?:e[-+]?\d+)?", (out / f"{t}.csv").read_text()):
            digits = num.lstrip("-").split("e")[0].replace(".", "").lstrip("0")
            assert len(digits) <= 10, (t, num)


def test_surrogate_files_load(serial_run):
    from surrogate import load_parameter_set
    from surrogate.export import load_bundle_model
    from homogenize import read_table
    _, out, _ = serial_run
    ps = load_parameter_set(out / "surrogate_params.toml")
    assert {"fast", "slow", "fast_fibre", "slow_fibre", "bundle_equivalent"} <= set(ps.fibres)
    m = load_bundle_model(out / "surrogate_bundle.toml")
    assert m.multi_hill.names == ("fast", "slow")
    assert 0.4 < m.area_fractions["slow"] < 0.65
    # loading the files gives the calibrated surrogate: matrix in parallel, the fitted factors,
    # and the velocities of fv_points' 'surrogate' rows
    from homogenize import load_clamp_velocity
    assert m.multi_hill.matrix == ps.matrix
    base = load_parameter_set()
    cal = read_table("calibration", out)
    chosen = cal[(cal.level == "bundle") & (cal.chosen == 1)].set_index("parameter").value
    assert math.isclose(m.multi_hill.units[0].rmax_per_s / base["fast"].rmax_per_s,
                        chosen["vmax_scale[fast]"], rel_tol=1e-9)       # tables hold 10 digits
    fv = read_table("fv_points", out)
    row = fv[(fv.level == "bundle") & (fv.model == "surrogate")].iloc[1]
    d = m.multi_hill.load_clamp(row.load_fraction, duration_s=0.02, dt_s=1e-4)
    w = {"t_start_s": row.window_start_s, "t_end_s": row.window_end_s, "shortening_budget_L0": None}
    assert math.isclose(load_clamp_velocity(d, w).V_L0_per_s, row.velocity_L0_per_s, rel_tol=1e-9)
    hp = read_table("hill_params", out)
    bfe = hp[(hp.level == "bundle") & (hp.model == "fe")].iloc[0]
    eq = m.single_hill
    assert math.isclose(eq.isometric_stress(), bfe.P0_kPa, rel_tol=1e-9)
    assert math.isclose(eq.units[0].Vmax_L0_per_s, bfe.Vmax_L0_per_s, rel_tol=1e-9)
    assert math.isclose(eq.units[0].k_c, bfe.kc, rel_tol=1e-9)


def test_manifest(serial_run):
    cfg, out, _ = serial_run
    m = json.loads((out / "manifest.json").read_text())
    assert m["preset"] == "quick"
    assert set(m["inputs"]) >= {"params_file", "config_file", "section_image", "section_table"}
    assert all(len(v["sha256"]) == 64 for v in m["inputs"].values())
    assert m["versions"]["numpy"] and m["versions"]["dask"]
    assert isinstance(m["versions"]["pardiso_usable"], bool)
    assert {"fe_sweep", "homogenise_surrogate_crossval", "pipeline_total"} <= set(m["stages_wall_s"])
    assert m["fe_cases"]["computed"] == 16 and m["fe_cases"]["failed"] == {}
    peaks = m["fe_cases"]["case_peak_rss_MiB"]
    assert len(peaks) == 16 and all(20 < x < 4000 for x in peaks.values())
    assert m["fe_cases"]["peak_rss_MiB_largest_case"] == max(peaks.values())
    # every case records which linear solver and factorisation it used (tiny meshes: SuperLU)
    attrs = [json.loads(p.read_text())["attrs"] for p in (out / "cases").glob("*.json")]
    assert all(a["linear_solver"] == "auto" and a["factorisation"] == "superlu" for a in attrs)
    assert set(m["fe_cases"]["case_solver"].values()) == {"auto/superlu/float64"}
    assert m["config"]["fibre_loads"] == [0.2, 0.5, 0.8]


def _stage(capsys, stage, *args):
    from workflows.cli import run_stage
    rc = run_stage(stage, [str(a) for a in args])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    return cap.out


def test_rerun_skips_finished_cases_and_reproduces_tables(serial_run, tmp_path, capsys):
    from homogenize import compare_tables
    cfg, out, _ = serial_run
    ref = tmp_path / "ref"
    shutil.copytree(out, ref, ignore=shutil.ignore_patterns("cases", "vtu", "figures"))
    o = _stage(capsys, "pipeline", "--config", cfg, "--out", out, "--workers", "0", "--no-progress")
    assert "0 run, 16 reused, 0 failed" in o
    res = compare_tables(out, ref, tables=TABLES, rtol=0, atol=0)
    assert res.ok, res.format_text()


def test_stages_run_alone_and_match_the_pipeline(serial_run, tmp_path, capsys):
    """single_fiber + bundle + crossval in a fresh folder = the pipeline's tables;
    the cli's subcommands run the same stages."""
    from homogenize import compare_tables
    from workflows import cli, single_fiber
    cfg, out, _ = serial_run
    d = tmp_path / "stages"
    shutil.copytree(out / "cases", d / "cases")          # reuse the FE results (keys match)
    args = ["--config", str(cfg), "--out", str(d), "--workers", "0", "--no-progress"]
    assert single_fiber.main(args) == 0
    assert "0 run, 10 reused" in capsys.readouterr().out
    assert cli.main(["bundle", *args]) == 0
    assert "0 run, 6 reused" in capsys.readouterr().out          # load clamps + window study
    case = sorted((d / "cases").glob("bundle-clamp-*.csv"))[0]     # damaged: crossval recomputes it
    case.write_bytes(case.read_bytes()[:len(case.read_bytes()) // 2])
    o = _stage(capsys, "crossval", "--config", cfg, "--out", d, "--no-progress")
    assert "FE cases: 1 run, 0 reused, 0 failed, 1 damaged and recomputed" in o
    assert run_module("workflows.pipeline", "--verify", d).returncode == 0
    res = compare_tables(d, out, tables=TABLES, rtol=0, atol=0)
    assert res.ok, res.format_text()


def test_crossval_alone_without_fe_cases_is_a_clear_error(tmp_path):
    cfg = write_config(tmp_path)
    r = run_module("workflows.crossval", "--config", cfg, "--out", tmp_path / "empty")
    assert r.returncode == 2
    assert "no finished FE cases" in r.stderr and r.stderr.strip().count("\n") == 0


def test_no_fe_runs_the_surrogate_only(tmp_path):
    from homogenize import read_table
    cfg = write_config(tmp_path)
    r = run_module("workflows.pipeline", "--config", cfg, "--out", tmp_path / "s", "--no-fe", "--no-progress")
    assert r.returncode == 0, r.stderr
    fv = read_table("fv_points", tmp_path / "s")
    assert "fe" not in set(fv.model)
    assert set(read_table("crossval", tmp_path / "s").model_a) == {"multi_hill"}
    assert "surrogate fits" in r.stdout


def test_dask_cluster_gives_the_serial_tables(serial_run, tmp_path):
    from homogenize import compare_tables
    cfg, out, _ = serial_run
    d = tmp_path / "dask"
    r = run_module("workflows.pipeline", "--config", cfg, "--out", d, "--workers", "2", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "16 run, 0 reused, 0 failed" in r.stdout
    pids = {json.loads(p.read_text())["attrs"]["worker_pid"] for p in (d / "cases").glob("*.json")}
    assert len(pids) >= 1
    res = compare_tables(d, out, tables=TABLES, rtol=0, atol=0)
    assert res.ok, res.format_text()
    assert pd.read_csv(d / "fv_points.csv").shape == pd.read_csv(out / "fv_points.csv").shape


def test_physiology_options_reach_fe_and_surrogate(tmp_path):
    """Composition, arrangement, compliant interfaces, weakness and temperature from the config:
    the FE bundle is meshed from the synthetic section of that recipe (built in the worker),
    and FE and surrogate share the scaled parameters."""
    from homogenize import read_table
    text = TINY.replace('[fibre]\n', '[fibre]\ntypes = ["fast"]\n').replace(
        "slack_hold_s = {fast = 0.07, slow = 0.15}", "slack_hold_s = 0.06").replace(
        "[bundle]\n", "[bundle]\nslow_area_fraction = 0.25\narrangement = 'clustered'\ninterface_shear_factor = 0.5\n")
    text += "\n[physiology]\ntemperature_C = 25.0\nP0_scale = {fast = 0.8}\nactivation = {slow = 0.5}\n"
    text = text.replace("[window_study]\n", "[window_study]\nenabled = false\n")
    cfg = write_config(tmp_path, text)
    out = tmp_path / "run"
    r = run_module("workflows.pipeline", "--config", cfg, "--out", out, "--workers", "0", "--no-progress", "-q")
    assert r.returncode == 0, r.stderr
    man = json.loads((out / "manifest.json").read_text())
    assert man["config"]["temperature_C"] == 25.0 and man["config"]["slow_area_fraction"] == 0.25
    case = json.loads(next((out / "cases").glob("bundle-*.json")).read_text())["case"]
    assert case["specimen"]["section"]["synthetic"]["arrangement"] == "clustered"
    assert case["specimen"]["interface_shear_factor"] == 0.5
    fv = read_table("fv_points", out)
    fe = fv[(fv.model == "fe") & (fv.level == "bundle")]
    from surrogate import hill, load_parameter_set
    from surrogate.temperature import at_temperature
    base = load_parameter_set()
    fast = at_temperature(base["fast"].replace(P0_kPa=0.8 * base["fast"].P0_kPa), 25.0)
    slow = at_temperature(base["slow"], 25.0)
    s_fast = hill.isometric_equilibrium(fast.packed())[1]
    s_slow = hill.isometric_equilibrium(slow.packed(), 1.0, 0.5)[1]          # half activated
    # the isometric state is F = I: the FE equals the 1D law of the scaled parameters
    fib = fv[(fv.model == "fe") & (fv.level == "fibre_fast")]
    assert fib.P0_kPa.iloc[0] == pytest.approx(s_fast, rel=1e-8)
    assert fe.P0_kPa.iloc[0] == pytest.approx(0.75 * s_fast + 0.25 * s_slow, rel=0.01)   # mesh fractions
    assert case["specimen"]["activation"] == {"fast": 1.0, "slow": 0.5}
    from surrogate.export import load_bundle_model
    m = load_bundle_model(out / "surrogate_bundle.toml").multi_hill
    assert m.activation.tolist() == [1.0, 0.5]
    # the calibrated surrogate, activated as the FE, follows the FE clamps
    cv = read_table("crossval", out)
    sel = cv[(cv.level == "bundle") & (cv.model_b == "surrogate") & (cv.quantity == "velocity_L0_per_s")]
    assert sel.rel_error.abs().max() < 0.02


def _damage_four_cases(d, cfg, monkeypatch):
    """A bundle case cut to half its length (mid-line), a fibre case with one number changed,
    a deleted case JSON, and the JSON of another code version under a case's name: their names."""
    from workflows import stages
    from workflows.config import load_config
    from workflows.integrity import file_sha256
    from workflows.runner import case_key
    c = load_config(None, cfg)
    ps = stages.load_params(c)
    now = {x.label + x.level: x for x in stages.fibre_cases(c, ps, d) + stages.bundle_cases(c, ps, d)}
    monkeypatch.setattr(stages, "code_digest", lambda: "0" * 64)          # another code version
    old = {x.label + x.level: x for x in stages.fibre_cases(c, ps, d) + stages.bundle_cases(c, ps, d)}
    monkeypatch.undo()
    assert all(case_key(old[k]) != case_key(now[k]) and old[k].name != now[k].name for k in now)
    cases = d / "cases"
    cut, changed, deleted, other = (now[k].name for k in ("clamp-p0.5bundle", "clamp-p0.2fibre_slow",
                                                           "clamp-p0.8bundle", "slack-dL0.1fibre_fast"))
    b = (cases / f"{cut}.csv").read_bytes()
    (cases / f"{cut}.csv").write_bytes(b[:len(b) // 2 - 3])
    lines = (cases / f"{changed}.csv").read_text().splitlines(keepends=True)
    lines[5] = lines[5].replace("1", "2", 1) if "1" in lines[5] else lines[5].replace("0", "1", 1)
    (cases / f"{changed}.csv").write_text("".join(lines))
    (cases / f"{deleted}.json").unlink()
    meta = json.loads((cases / f"{other}.json").read_text())
    o = old["slack-dL0.1fibre_fast"]
    (cases / f"{other}.json").write_text(json.dumps({**meta, "key": case_key(o), "case": o.to_dict(),
                                                     "csv_sha256": file_sha256(cases / f"{other}.csv")}))
    # and that version's own file of the case (its own name): never read by this version
    shutil.copy(cases / f"{other}.csv", cases / f"{o.name}.csv")
    (cases / f"{o.name}.json").write_text((cases / f"{other}.json").read_text())
    return {cut: "does not match its sha256", changed: "does not match its sha256",
            deleted: ".json is missing", other: "another code version"}


def test_damaged_cases_are_recomputed_to_the_reference_tables(serial_run, tmp_path, capsys, monkeypatch):
    """Issue 31: a truncated case file, one with a number changed, a deleted JSON and a case file
    from another code version are each recomputed (one warning line each, counted), and the
    rerun ends in the reference tables, byte for byte."""
    cfg, out, _ = serial_run
    d = tmp_path / "run"
    shutil.copytree(out, d)
    damaged = _damage_four_cases(d, cfg, monkeypatch)
    o = _stage(capsys, "pipeline", "--config", cfg, "--out", d, "--workers", "0", "--no-progress")
    assert "4 run, 12 reused, 0 failed, 4 damaged and recomputed" in o
    man = json.loads((d / "manifest.json").read_text())
    assert set(man["fe_cases"]["damaged"]) == set(damaged)
    for name, why in damaged.items():
        assert why in man["fe_cases"]["damaged"][name], (name, man["fe_cases"]["damaged"][name])
    for t in TABLES:
        assert (d / f"{t}.csv").read_bytes() == (out / f"{t}.csv").read_bytes(), t


def test_damaged_case_lines_name_the_case_and_why(serial_run, tmp_path, capsys, monkeypatch):
    """The single fibre stage alone: one warning line per damaged case, naming it and why."""
    cfg, out, _ = serial_run
    d = tmp_path / "run"
    shutil.copytree(out / "cases", d / "cases")
    damaged = _damage_four_cases(d, cfg, monkeypatch)
    from workflows.cli import run_stage
    assert run_stage("single_fiber", ["--config", str(cfg), "--out", str(d), "--workers", "0",
                                      "--no-progress"]) == 0
    cap = capsys.readouterr()
    assert "2 run, 8 reused, 0 failed, 2 damaged and recomputed" in cap.out
    lines = [ln for ln in cap.err.splitlines() if "is damaged" in ln]
    fibre = {n: w for n, w in damaged.items() if n.startswith("fibre")}
    assert len(lines) == len(fibre) == 2
    for name, why in fibre.items():
        assert sum(name in ln and why in ln for ln in lines) == 1, (name, lines)


def test_verify_a_clean_and_a_damaged_run_folder(serial_run, tmp_path):
    """``--verify DIR``: exit 0 on the finished run, one line per damaged file and exit 1 after
    damage, without importing the FE."""
    _, out, _ = serial_run
    d = tmp_path / "run"
    shutil.copytree(out, d)
    probe = ("import sys; from workflows.cli import run_stage; rc = run_stage('pipeline', ['--verify', sys.argv[1]]); "
             "assert not {'fullfem', 'numba', 'homogenize', 'pandas'} & set(sys.modules), 'FE or pandas imported'; sys.exit(rc)")
    r = subprocess.run([sys.executable, "-c", probe, str(d)], cwd=ROOT, env=env(), capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "all match" in r.stdout and "16 FE case(s) checked" in r.stdout
    man = json.loads((d / "manifest.json").read_text())
    assert {"fv_points.csv", "hill_params.csv", "surrogate_params.toml", "surrogate_bundle.toml",
            "tables_schema.md"} <= set(man["outputs"])
    assert len(man["case_sha256"]) == 16
    fv = (d / "fv_points.csv").read_text()
    (d / "fv_points.csv").write_text(fv.replace("0.", "0.9", 1))            # a changed number
    (d / "surrogate_bundle.toml").unlink()                                  # a deleted parameter file
    case = sorted((d / "cases").glob("bundle-*.csv"))[0]
    case.write_bytes(case.read_bytes()[:100])                               # a truncated case
    gone = sorted((d / "cases").glob("fibre_fast-*.csv"))[0]
    gone.unlink()
    gone.with_suffix(".json").unlink()                                      # a case deleted whole
    r = run_module("workflows.pipeline", "--verify", d)
    assert r.returncode == 1
    lines = r.stdout.splitlines()
    assert len(lines) == 4, lines
    assert "damaged: fv_points.csv does not match its sha256 in manifest.json" in lines
    assert "missing: surrogate_bundle.toml" in lines
    assert f"damaged: cases/{case.stem}: {case.name} does not match its sha256 in {case.stem}.json" \
           " (changed or cut short)" in lines
    assert f"missing: cases/{gone.name}" in lines
    assert "4 damaged or missing file(s)" in r.stderr
    assert run_module("workflows.pipeline", "--verify", tmp_path / "nowhere").returncode == 2


def test_intrinsic_stage_tables(tmp_path):
    """The `[intrinsic]` stage on the tiny configuration: its ramps run as FE cases (lateral-free
    grips) and land in intrinsic_points.csv and intrinsic_params.csv, FE against the 1D model with
    the same physics (to 1e-3) and the input law's steady curve; the protocol's hill_params.csv is
    the same as without the stage."""
    from homogenize import read_table
    from workflows_tiny import TINY_FAST
    text = TINY_FAST.replace("[intrinsic]\nenabled = false\n", "[intrinsic]\nenabled = true\nloads = [0.1, 0.4, 0.8]\n")
    cfg = write_config(tmp_path, text)
    out = tmp_path / "run"
    r = run_module("workflows.pipeline", "--config", cfg, "--out", out, "--workers", "0", "--no-progress")
    assert r.returncode == 0, r.stderr
    pts, fits = read_table("intrinsic_points", out), read_table("intrinsic_params", out)
    assert set(pts.level) == {"fibre_fast", "bundle"} and set(pts.model) == {"fe", "multi_hill_matrix", "hill_input"}
    assert (pts.groupby(["level", "model"]).size() == 3).all()
    assert (pts.start_length_L0 > 1.0).all() and (pts.settle_s > 0).all()
    a = pts[pts.model == "fe"].set_index(["level", "design_load_fraction"]).stress_kPa
    b = pts[pts.model == "multi_hill_matrix"].set_index(["level", "design_load_fraction"]).stress_kPa
    assert ((a / b - 1).abs() < 1e-3).all(), (a / b - 1)
    assert set(fits.fit_space) == {"velocity"} and set(fits.free_params) == {"Vmax+kc"}
    assert len(fits) == 6 and (fits.Vmax_L0_per_s > 0).all()
    man = json.loads((out / "manifest.json").read_text())
    assert man["stages_wall_s"]["intrinsic_fe_cases_s"] > 0
    cases = [json.loads(p.read_text()) for p in (out / "cases").glob("*ramp*.json")]
    assert len(cases) == 6 and {c["case"]["specimen"]["grips"] for c in cases} == {"free"}
    assert all(c["case"]["kind"] == "intrinsic_ramp" for c in cases)
