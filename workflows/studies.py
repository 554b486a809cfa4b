"""Physiology studies beyond the source (docs/guide/studies.md): sweeps of the bundle, FE against surrogate.

``python -m workflows.studies STUDY [--out DIR] [--workers N]`` runs one study, a list of
configurations of the bundle that differ from the quick preset's in one or two respects:

- ``composition``: slow area fraction 0, 0.25, 0.519 (the source bundle's), 0.75, 1, intermingled and clustered
  (``bundle.slow_area_fraction``, ``bundle.arrangement``);
- ``activation``: fast / slow activation 1/1, 0.5/1, 1/0.5, 0.5/0.5, 0/1, 1/0
  (``physiology.activation``);
- ``temperature``: 12, 25, 37 C (``physiology.temperature_C``);
- ``weakness``: 30 % loss of fast-fibre P0, of fast-fibre area, and of both
  (``physiology.P0_scale``, ``physiology.area_scale``);
- ``interfaces``: endomysium shear factor 1 (perfect bonding), 0.3, 0.1, 0.03
  (``bundle.interface_shear_factor``);
- ``maps``: the grid of ``data/studies/maps.toml`` (slow area fraction x fast and slow activation
  x temperature) -> ``bundle_maps.csv`` for :class:`surrogate.maps.BundleMap`, checked at the
  file's held-out points against direct FE runs (``crossval.csv``, ``model_b = map``; the fits
  of every grid and held-out point, FE and 1D model, with standard errors in ``study_maps.csv``);
- ``rve``: how many fibres make a representative bundle: compact bundles of 7, 19, 37, 61 and 100
  fibres (``region.n_fibres``) cut from one seeded 169-fibre synthetic section of the source bundle's slow area
  fraction (``region.synthetic_fibres``), FE against the 1D model at each bundle's own area
  fractions -> ``rve_study.csv``, ``rve_within_1pct.csv`` (per quantity the fibre count from which
  every bundle is within 1 % of the largest), ``crossval.csv``, ``figures/rve_study.png``.

At every point: the FE bundle's load clamps (the quick preset's coarse bundle, loads and
20-50 ms window; FE cases cached in ``DIR/cases`` and resumed like the pipeline's: a damaged
case is recomputed, with a warning line, and counted in the study's last log line and in
``DIR/manifest.json``, which ``python -m workflows.pipeline --verify DIR`` checks), the 1D model
with the same physics (``multi_hill_matrix``: the units at the FE mesh's area fractions with the
matrix in parallel, the same activation and parameters) and the *calibrated surrogate* (the 1D
model with the ``vmax`` factors calibrated to the study's first point, the reference, applied
unchanged to every point: a prediction) through the same clamps and window, and a Hill fit of
each (P0, Vmax, k_c, Vopt, Pmax). Writes ``study_<name>.csv`` (one row per point
and model), ``crossval.csv`` (FE against the 1D model and against the calibrated surrogate per
point and load, schema ``crossval``, ``level`` = the point's label) and ``figures/study_<name>.png``. The configurations
are in ``data/studies/<name>.toml`` (the list of points: edit to change a study).
"""
from __future__ import annotations

import argparse
import copy
import logging
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from homogenize import FitError, fit_hill, load_clamp_velocity, write_table
from homogenize.intrinsic import fit_intrinsic, model_points
from homogenize.tables import crossval_from_fv_points
from surrogate.intrinsic import INTRINSIC_GRIPS, design_ramps
from surrogate.params import DATA_DIR, read_toml

from .config import ConfigError, check_out_dir, load_config
from .integrity import read_manifest, write_manifest_file
from .runner import CaseStore, run_cases, sweep_counts
from .stages import bundle_cases, fe_results, intrinsic_cases, load_params, validate_inputs

log = logging.getLogger("workflows")

STUDIES_DIR = DATA_DIR / "studies"
STUDIES = ("composition", "activation", "temperature", "weakness", "interfaces")


def study_points(name: str, path: Path | None = None) -> tuple[list[dict], str]:
    """The points of study ``name`` and its x-axis label: ``[{"label", "x", "series", "config"}]``
    from ``data/studies/<name>.toml`` or ``path`` (``[[point]]`` tables with ``label``, ``x`` (the
    value plotted), optional ``series`` (one line per series) and config overrides ``bundle`` /
    ``physiology`` / ``region`` / ``fe``)."""
    if path is None:
        path = STUDIES_DIR / f"{name}.toml"
        if name not in STUDIES + ("rve",) or not path.is_file():
            raise ConfigError(f"unknown study {name!r}; studies: {list(STUDIES + ('rve',))}")
    elif not Path(path).is_file():
        raise ConfigError(f"study file not found: {path}")
    doc = read_toml(path, "study file")
    pts = doc.get("point", [])
    if not pts:
        raise ConfigError(f"{path}: no [[point]] tables")
    out = []
    for i, p in enumerate(pts):
        unknown = set(p) - {"label", "x", "series", "bundle", "physiology", "region", "fe"}
        if unknown or "label" not in p or "x" not in p:
            raise ConfigError(f"{path} point {i}: needs 'label' and 'x', may have 'series', 'bundle', "
                              f"'physiology', 'region', 'fe'; unknown: {sorted(unknown)}")
        out.append({"label": str(p["label"]), "x": float(p["x"]), "series": str(p.get("series", "")),
                    "config": {k: p[k] for k in ("bundle", "physiology", "region", "fe") if k in p}})
    return out, doc.get("x_label", "x")


def _point_config(point: dict):
    """The RunConfig of one point: the quick preset with the point's overrides, no window study."""
    over = copy.deepcopy(point["config"])
    over.setdefault("window_study", {})["enabled"] = False
    return load_config("quick", overrides=over)


def _fit_row(label, x, series, model, V, P, P_iso, quantity: str = "protocol") -> dict:
    """One fit of a study table: ``quantity`` "protocol" (load clamps over the 20-50 ms window:
    the Hill fit with P0 free, the isometric point included) or "intrinsic" (ramps through L0:
    :func:`homogenize.intrinsic.fit_intrinsic`)."""
    row = {"point": label, "x": x, "series": series, "model": model, "quantity": quantity, "P_iso_kPa": P_iso}
    try:
        if quantity == "intrinsic":
            f = fit_intrinsic(V, P, P_iso)
        else:
            f = fit_hill(np.r_[0.0, V], np.r_[P_iso, P], conf_interval=False)
        row.update(P0_kPa=f.P0_kPa, P0_kPa_se=f.P0_kPa_se, Vmax_L0_per_s=f.Vmax_L0_per_s,
                   Vmax_L0_per_s_se=f.Vmax_L0_per_s_se, kc=f.kc, kc_se=f.kc_se, Vopt_L0_per_s=f.Vopt_L0_per_s,
                   Vopt_L0_per_s_se=f.Vopt_L0_per_s_se, Pmax_norm=f.Pmax_norm, Pmax_norm_se=f.Pmax_norm_se,
                   note="")
    except FitError as e:
        row["note"] = str(e)
    return row


def sweep_points(points: list[dict], out: Path, workers, progress: bool, desc: str, intrinsic: bool = False):
    """FE bundle clamps of every point (validated first, cached in ``out/cases``) and the 1D model
    with the same physics: (fit table, crossval frames FE against 1D, sweep report). With
    ``intrinsic`` also the intrinsic ramps (:mod:`surrogate.intrinsic`, designed with the point's
    1D model) and their fits (rows with ``quantity = "intrinsic"``)."""
    from .analysis import surrogate_models
    cfgs = {}
    for p in points:                          # validate every point before any FE work
        cfg = _point_config(p)
        ps = load_params(cfg)
        bm, sec = validate_inputs(cfg, ps)
        hb = surrogate_models(cfg, ps, bm, sec)["bundle"].with_matrix(ps.matrix)
        cfgs[p["label"]] = (cfg, ps, hb)
    store = CaseStore(out)
    cases = {lab: bundle_cases(cfg, ps) for lab, (cfg, ps, _) in cfgs.items()}
    ramps = {}
    if intrinsic:
        t0 = time.perf_counter()
        for lab, (cfg, ps, hb) in cfgs.items():
            ramps[lab] = design_ramps(hb)
            cases[lab] = cases[lab] + intrinsic_cases(cases[lab][0], ramps[lab])
        log.info("%s: intrinsic ramps of %d points designed with the 1D model, %.0f s", desc, len(cfgs),
                 time.perf_counter() - t0)
    sweep = run_cases([c for cs in cases.values() for c in cs], store, workers=workers, progress=progress,
                      desc=desc)
    rows, cv, runs = [], [], {}
    for p in points:
        cfg, ps, hb = cfgs[p["label"]]
        fe = fe_results(cases[p["label"]], store, cfg)
        if "bundle" not in fe.info:
            log.warning("%s: point %s has no FE results", desc, p["label"])
            continue
        fv = pd.DataFrame(fe.fv_rows)
        fv["level"] = p["label"]
        P_iso = fe.info["bundle"]["P_iso_kPa"]
        rows.append(_fit_row(p["label"], p["x"], p["series"], "fe", fv.velocity_L0_per_s, fv.stress_kPa, P_iso))
        one = _model_points(hb, fv, cfg, p["label"], "multi_hill_matrix")
        rows.append(_fit_row(p["label"], p["x"], p["series"], "multi_hill_matrix", one.velocity_L0_per_s,
                             one.stress_kPa, hb.isometric_stress()))
        cv.append(crossval_from_fv_points(pd.concat([fv, one], ignore_index=True), "fe", "multi_hill_matrix"))
        if intrinsic:
            ip = pd.DataFrame(fe.intrinsic_rows)
            m1 = model_points(hb, ramps[p["label"]])
            if not ip.empty:
                rows.append(_fit_row(p["label"], p["x"], p["series"], "fe", ip.V_L0_per_s, ip.stress_kPa, P_iso,
                                     "intrinsic"))
            rows.append(_fit_row(p["label"], p["x"], p["series"], "multi_hill_matrix", m1.V_L0_per_s,
                                 m1.stress_kPa, hb.isometric_stress(), "intrinsic"))
        runs[p["label"]] = (fe, fv, hb, cfg)
    return pd.DataFrame(rows), cv, sweep, runs


def _model_points(hb, fv: pd.DataFrame, cfg, label: str, model: str) -> pd.DataFrame:
    """``hb``'s load clamps at the FE points' loads, measured over the FE's windows."""
    out, P1 = [], hb.isometric_stress()
    for r in fv.itertuples():
        d = hb.load_clamp(r.load_fraction, duration_s=cfg.bundle_clamp_duration_s, dt_s=cfg.surrogate_dt_s)
        w = {"t_start_s": r.window_start_s, "t_end_s": r.window_end_s, "shortening_budget_L0": None}
        v = load_clamp_velocity(d, w, P0_kPa=P1)
        out.append({"level": label, "model": model, "load_fraction": r.load_fraction,
                    "velocity_L0_per_s": v.V_L0_per_s, "stress_kPa": v.stress_mean_kPa})
    return pd.DataFrame(out)


def _calibrated_rows(points, runs) -> tuple[list, list, dict]:
    """The surrogate calibrated to the first point's FE clamps (``vmax``: one rmax factor per
    fibre type), applied unchanged to every point: its fits and FE-against-surrogate rows."""
    from homogenize.calibrate import calibrate, calibrated_model
    fe0, fv0, hb0, cfg0 = runs[points[0]["label"]]
    windows = {float(r.load_fraction): (float(r.window_start_s), float(r.window_end_s)) for r in fv0.itertuples()}
    res = calibrate(hb0, fe0.traces["bundle"], "vmax", dt_s=cfg0.surrogate_dt_s, windows=windows)
    factors = dict(zip(hb0.names, res.values))
    rows, cv = [], []
    for p in points:
        if p["label"] not in runs:
            continue
        fe, fv, hb, cfg = runs[p["label"]]
        model = calibrated_model(hb, "vmax", [factors.get(n, 1.0) for n in hb.names])
        sur = _model_points(model, fv, cfg, p["label"], "surrogate")
        rows.append(_fit_row(p["label"], p["x"], p["series"], "surrogate", sur.velocity_L0_per_s, sur.stress_kPa,
                             model.isometric_stress()))
        cv.append(crossval_from_fv_points(pd.concat([fv, sur], ignore_index=True), "fe", "surrogate"))
    return rows, cv, factors


def run_study(name: str, out: Path, workers: int | None = None, progress: bool = True,
              study_file: Path | None = None) -> pd.DataFrame:
    """Run study ``name`` into ``out`` (see the module docstring); returns its table."""
    points, x_label = study_points(name, study_file)
    out = check_out_dir(out)
    t0 = time.perf_counter()
    table, cv, sweep, runs = sweep_points(points, out, workers, progress, f"study {name}")
    cal_rows, cal_cv, factors = _calibrated_rows(points, runs)
    log.info("study %s: surrogate calibrated at point %s: %s", name, points[0]["label"],
             ", ".join(f"vmax_scale[{n}] {v:.4f}" for n, v in factors.items()))
    table = pd.concat([table, pd.DataFrame(cal_rows)], ignore_index=True)
    cv += cal_cv
    table.to_csv(out / f"study_{name}.csv", index=False, float_format="%.10g")
    if cv:
        write_table("crossval", pd.concat(cv, ignore_index=True), out)
    _figure(table, name, x_label, out / "figures" / f"study_{name}.png")
    _record(out, name, sweep)
    log.info("study %s: %d points, FE %s, %.0f s", name, len(points), sweep_counts(sweep),
             time.perf_counter() - t0)
    return table


def _record(out: Path, name: str, sweep) -> None:
    """Merge the study's record into ``out/manifest.json``: ``studies.<name>`` (its FE case counts),
    the sha256 of its cases' traces (``case_sha256``) and of every output file (``outputs``), so
    ``python -m workflows.pipeline --verify out`` checks the study's folder."""
    old = read_manifest(out)
    studies = {**old.get("studies", {}), name: {"finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
                                                "fe_cases": sweep.to_dict()}}
    cases = {**old.get("case_sha256", {}), **sweep.case_sha256}
    write_manifest_file(out, {**old, "studies": studies, "case_sha256": dict(sorted(cases.items()))})


def _map_point(s, af, asl, T, prefix: str) -> dict:
    label = f"{prefix}-s{s:g}-f{af:g}-l{asl:g}-T{T:g}"
    return {"label": label, "x": s, "series": prefix,
            "config": {"bundle": {"slow_area_fraction": float(s)},
                       "physiology": {"activation": {"fast": float(af), "slow": float(asl)},
                                      "temperature_C": float(T)}}}


def map_points(spec: dict | None = None) -> tuple[list[dict], list[dict]]:
    """The grid and held-out points of ``data/studies/maps.toml`` (or ``spec``, its dict)."""
    spec = read_toml(STUDIES_DIR / "maps.toml", "map file") if spec is None else spec
    grid = [_map_point(s, af, asl, T, "grid") for s in spec["slow_area_fraction"] for af in spec["activation_fast"]
            for asl in spec["activation_slow"] for T in spec["temperature_C"]]
    held = [_map_point(*h, "held_out") for h in spec.get("held_out", [])]
    return grid, held


def map_table(table: pd.DataFrame, points: list[dict]) -> pd.DataFrame:
    """``bundle_maps.csv`` of a map sweep's fit table: per point its coordinates, the FE's
    ``protocol_<q>`` and ``intrinsic_<q>`` (with ``_se``) of every map quantity, the protocol's
    window (``protocol_window_start_s``, ``protocol_window_end_s``) and each quantity's FE grips
    (``protocol_grips``: the run's, clamped; ``intrinsic_grips``: lateral-free)."""
    from surrogate.maps import COORDS, QUANTITIES
    cols = list(QUANTITIES) + [f"{q}_se" for q in QUANTITIES]
    fe = {qt: table[(table.model == "fe") & (table.quantity == qt)].set_index("point") for qt in MAP_QUANTITIES}
    rows = []
    for p in points:
        c = p["config"]
        cfg = _point_config(p)
        row = dict(zip(COORDS, (c["bundle"]["slow_area_fraction"], c["physiology"]["activation"]["fast"],
                                c["physiology"]["activation"]["slow"], c["physiology"]["temperature_C"])))
        for qt in MAP_QUANTITIES:
            row.update({f"{qt}_{k}": fe[qt].at[p["label"], k] if p["label"] in fe[qt].index else np.nan
                        for k in cols})
        w = cfg.clamp_window or {}
        row.update(protocol_window_start_s=w.get("t_start_s", np.nan), protocol_window_end_s=w.get("t_end_s", np.nan),
                   protocol_grips=cfg.grips, intrinsic_grips=INTRINSIC_GRIPS)
        rows.append(row)
    return pd.DataFrame(rows)


#: the two quantities a map holds (:mod:`surrogate.intrinsic`)
MAP_QUANTITIES = ("protocol", "intrinsic")


def run_maps(out: Path, workers: int | None = None, progress: bool = True, spec: dict | None = None) -> pd.DataFrame:
    """The map sweep of ``data/studies/maps.toml`` (or ``spec``): ``bundle_maps.csv`` (the FE fits
    on the grid, protocol and intrinsic quantities: :func:`map_table`), ``study_maps.csv`` (every
    fit of every point, FE and the 1D model, with standard errors) and the map against direct FE
    runs at the held-out points (``crossval.csv``, ``model_b = map``, quantity
    ``<protocol|intrinsic>_<q>``)."""
    from surrogate.maps import COORDS, QUANTITIES, BundleMap
    grid, held = map_points(spec)
    out = check_out_dir(out)
    t0 = time.perf_counter()
    table, cv, sweep, _ = sweep_points(grid + held, out, workers, progress, "maps", intrinsic=True)
    maps = map_table(table, grid)
    maps.to_csv(out / "bundle_maps.csv", index=False, float_format="%.10g")
    table.to_csv(out / "study_maps.csv", index=False, float_format="%.10g")
    rows = []
    if held:
        observed = map_table(table, held)
        for qt in MAP_QUANTITIES:
            bm = BundleMap(maps, quantity=qt)
            for p, (_, obs) in zip(held, observed.iterrows()):
                pred = bm(*[obs[c] for c in COORDS])
                for q in QUANTITIES:
                    a, b = float(obs[f"{qt}_{q}"]), float(pred[q][0])
                    rows.append({"level": p["label"], "model_a": "fe", "model_b": "map", "quantity": f"{qt}_{q}",
                                 "load_fraction": float("nan"), "value_a": a, "value_b": b, "abs_error": b - a,
                                 "rel_error": (b - a) / abs(a)})
    write_table("crossval", pd.concat(cv + [pd.DataFrame(rows)], ignore_index=True), out)
    if held:
        maps_summary(out, spec)
    _record(out, "maps", sweep)
    log.info("maps: %d grid + %d held-out points, FE %s, %.0f s", len(grid), len(held),
             sweep_counts(sweep), time.perf_counter() - t0)
    return pd.DataFrame(rows)


def maps_summary(out: Path, spec: dict | None = None, rtol: float = 0.02) -> pd.DataFrame:
    """The map's accuracy as docs/guide/studies.md reports it, from a finished map run's folder
    ``out`` (``crossval.csv``, ``bundle_maps.csv``, ``study_maps.csv``): per quantity (protocol, intrinsic) and map
    quantity, the relative error of the map at each chosen held-out point (the first three of
    ``maps.toml``'s ``held_out``), the largest absolute relative error over the random ones and
    how many are within ``rtol``, the grid's median relative standard error of the FE fits, and
    the largest and median relative difference of the 1D model with the same physics from the FE
    over the grid (``study_maps.csv``). Written as ``maps_summary.csv``; ``python -m workflows.studies maps --summary --out DIR``."""
    from surrogate.maps import QUANTITIES as MQ
    out = Path(out)
    spec = read_toml(STUDIES_DIR / "maps.toml", "map file") if spec is None else spec
    _, held = map_points(spec)
    n_chosen = int(spec.get("held_out_chosen", 3))
    cv = pd.read_csv(out / "crossval.csv")
    cv = cv[cv.model_b == "map"]
    grid = pd.read_csv(out / "bundle_maps.csv")
    fits = pd.read_csv(out / "study_maps.csv")
    fits = fits[fits.series == "grid"]
    chosen = [p["label"] for p in held[:n_chosen]]
    random_ = [p["label"] for p in held[n_chosen:]]
    rows = []
    for qt in MAP_QUANTITIES:
        for q in MQ:
            e = cv[cv.quantity == f"{qt}_{q}"].set_index("level")["rel_error"]
            row = {"quantity": qt, "map_quantity": q}
            for k, lab in enumerate(chosen):
                row[f"chosen_{k + 1}_rel_error"] = float(e.get(lab, np.nan))
            r = e.reindex(random_).to_numpy(float)
            row.update(n_random=int(np.isfinite(r).sum()), random_max_abs_rel_error=float(np.nanmax(np.abs(r)))
                       if np.isfinite(r).any() else np.nan, random_within=int(np.sum(np.abs(r) <= rtol)), rtol=rtol,
                       grid_median_rel_se=float(np.nanmedian(grid[f"{qt}_{q}_se"] / grid[f"{qt}_{q}"].abs())))
            f = {m: fits[(fits.model == m) & (fits.quantity == qt)].set_index("point")[q] for m in ("fe", "multi_hill_matrix")}
            d = np.abs(f["multi_hill_matrix"].reindex(f["fe"].index) / f["fe"] - 1.0).to_numpy(float)
            row.update(fe_vs_1d_max_abs_rel=float(np.nanmax(d)) if np.isfinite(d).any() else np.nan,
                       fe_vs_1d_median_abs_rel=float(np.nanmedian(d)) if np.isfinite(d).any() else np.nan)
            rows.append(row)
    df = pd.DataFrame(rows)
    df.to_csv(out / "maps_summary.csv", index=False, float_format="%.6g")
    return df


#: the fitted quantities of a study table, with their axis labels
QUANTITIES = [("P0_kPa", "P0 (kPa)"), ("Vmax_L0_per_s", "Vmax (L0/s)"), ("kc", "k_c"),
              ("Vopt_L0_per_s", "Vopt (L0/s)"), ("Pmax_norm", "Pmax (P0 L0/s)")]


def within_tolerance(table: pd.DataFrame, rtol: float = 0.01) -> pd.DataFrame:
    """Per model and quantity of an RVE table: the smallest fibre count from which every bundle's
    value is within ``rtol`` of the largest bundle's (``n_fibres_within``; NaN if only the largest).

    Examples
    --------
    >>> t = pd.DataFrame({"model": "fe", "n_fibres": [7, 19, 37], "P0_kPa": [140.0, 137.5, 137.0],
    ...                   "P0_kPa_se": 0.1})
    >>> within_tolerance(t)[["quantity", "n_fibres_within", "largest_value"]].values.tolist()
    [['P0_kPa', 19, 137.0]]
    """
    rows = []
    for model, g in table.groupby("model", sort=False):
        g = g.sort_values("n_fibres")
        for q, _ in QUANTITIES:
            if q not in g or g[q].isna().all():
                continue
            ref = float(g[q].iloc[-1])
            off = (g[q] / ref - 1.0).abs().to_numpy() > rtol
            last_off = np.flatnonzero(off)
            k = last_off[-1] + 1 if len(last_off) else 0
            n_ok = int(g.n_fibres.iloc[k]) if k < len(g) else float("nan")
            rows.append({"model": model, "quantity": q, "rtol": rtol, "n_fibres_within": n_ok,
                         "largest_n_fibres": int(g.n_fibres.iloc[-1]), "largest_value": ref,
                         "largest_value_se": float(g[f"{q}_se"].iloc[-1]) if f"{q}_se" in g else float("nan")})
    return pd.DataFrame(rows)


def run_rve(out: Path, workers: int | None = None, progress: bool = True,
            study_file: Path | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The representative-bundle study of ``data/studies/rve.toml`` (or ``study_file``): compact
    bundles of increasing fibre count cut from one seeded synthetic section of fixed composition,
    FE against the 1D model (``multi_hill_matrix``) at each bundle's own mesh area fractions.

    Writes ``rve_study.csv`` (per bundle and model: fibre count, mesh slow area fraction,
    elements, the Hill fit with standard errors), ``rve_within_1pct.csv``
    (:func:`within_tolerance`), ``crossval.csv`` and ``figures/rve_study.png``; returns the two
    tables. FE cases are cached in ``out/cases`` and resumed."""
    from .runner import peak_rss_mib
    points, x_label = study_points("rve", study_file)
    out = check_out_dir(out)
    t0 = time.perf_counter()
    table, cv, sweep, runs = sweep_points(points, out, workers, progress, "study rve")
    extra = {}
    for lab, (fe, _, _, _) in runs.items():
        info = fe.info["bundle"]
        extra[lab] = {"slow_area_fraction": info.get("area_fraction[slow]", 0.0),
                      "n_elements": info.get("n_elements")}
    n_of = {p["label"]: int(p["config"]["region"]["n_fibres"]) for p in points}
    table.insert(2, "n_fibres", table.point.map(n_of))
    for col in ("slow_area_fraction", "n_elements"):
        table.insert(3, col, table.point.map(lambda lab, c=col: extra[lab][c]))
    table = table.drop(columns=["x", "series"])
    table.to_csv(out / "rve_study.csv", index=False, float_format="%.10g")
    within = within_tolerance(table)
    within.to_csv(out / "rve_within_1pct.csv", index=False, float_format="%.10g")
    if cv:
        write_table("crossval", pd.concat(cv, ignore_index=True), out)
    fig_table = table.assign(x=table.n_fibres, series="")
    _figure(fig_table, "rve", x_label, out / "figures" / "rve_study.png", errorbars=True, logx=True,
            title="representative bundle: compact bundles cut from one synthetic section (quick-preset FE "
                  "bundle) and the 1D model at each bundle's composition; bars: standard errors")
    largest = sweep.peak_rss_mib_largest_case
    log.info("study rve: %d bundles, FE %d run / %d reused, %.0f s, peak memory %.0f MiB (this process)%s",
             len(points), len(sweep.computed), len(sweep.skipped), time.perf_counter() - t0, peak_rss_mib(),
             f", largest case {largest:.0f} MiB" if largest else "")
    return table, within


def _figure(table: pd.DataFrame, name: str, x_label: str, path: Path, errorbars: bool = False,
            logx: bool = False, title: str | None = None) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    path.parent.mkdir(parents=True, exist_ok=True)
    qs = QUANTITIES
    fig, axs = plt.subplots(1, len(qs), figsize=(3.2 * len(qs), 3.0))
    for ax, (q, lab) in zip(axs, qs):
        for (series, model), g in table.groupby(["series", "model"], sort=False):
            if q not in g:
                continue
            g = g.sort_values("x")
            style, name_ = {"fe": ("o-", "FE"), "multi_hill_matrix": ("s--", "1D"),
                            "surrogate": ("^:", "calibrated surrogate")}[model]
            se = g[f"{q}_se"] if errorbars and f"{q}_se" in g else None
            ax.errorbar(g.x, g[q], yerr=se, fmt=style, ms=4, capsize=2,
                        label=f"{name_}{' ' + series if series else ''}")
        if logx:
            ax.set_xscale("log")
        ax.set_xlabel(x_label)
        ax.set_ylabel(lab)
    axs[0].legend(fontsize=7)
    fig.suptitle(title or f"study '{name}': quick-preset FE bundle, the 1D model with the same physics, and the "
                          f"surrogate calibrated at the first point", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _points_file(path: str | None) -> Path | None:
    return None if path is None else Path(path).expanduser()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m workflows.studies", description=__doc__.split("\n\n")[0],
                                 epilog=__doc__.split("\n\n", 1)[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("study", choices=STUDIES + ("maps", "rve"))
    ap.add_argument("--out", default=None, help="folder (default results/studies/STUDY)")
    ap.add_argument("--points", default=None, metavar="FILE",
                    help="the study's points from FILE (format of data/studies/STUDY.toml) instead (not maps)")
    ap.add_argument("--workers", type=int, default=None, help="Dask worker processes (0: serial)")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--summary", action="store_true",
                    help="maps: summarise the finished run in --out (maps_summary.csv) instead of running")
    a = ap.parse_args(argv)
    from .cli import setup_logging
    setup_logging(0, False)
    try:
        if a.study == "rve":
            t, within = run_rve(Path(a.out or "results/studies/rve"), a.workers, not a.no_progress,
                                _points_file(a.points))
            cols = ["point", "model", "n_fibres", "slow_area_fraction"] + [q for q, _ in QUANTITIES]
            print(t[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
            print(within[["model", "quantity", "n_fibres_within", "largest_value", "largest_value_se"]].to_string(
                index=False, float_format=lambda v: f"{v:.4g}"))
            return 0
        if a.study == "maps" and a.summary:
            t = maps_summary(Path(a.out or "results/studies/maps"))
            print(t.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
            return 0
        if a.study == "maps":
            t = run_maps(Path(a.out or "results/studies/maps"), a.workers, not a.no_progress)
            print(maps_summary(Path(a.out or "results/studies/maps")).to_string(
                index=False, float_format=lambda v: f"{v:.4g}"))
            print(t[["level", "quantity", "value_a", "value_b", "rel_error"]].to_string(
                index=False, float_format=lambda v: f"{v:.4g}"))
            return 0
        t = run_study(a.study, Path(a.out or f"results/studies/{a.study}"), a.workers, not a.no_progress,
                      _points_file(a.points))
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    cols = [c for c in ("point", "model", "P0_kPa", "Vmax_L0_per_s", "kc", "Vopt_L0_per_s", "Pmax_norm") if c in t]
    print(t[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
