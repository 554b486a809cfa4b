"""Homogenisation, surrogate and cross-validation of one run (the analysis after the FE).

From the FE force-velocity points and slack recoveries (:mod:`workflows.stages`)
this fits the Hill hyperbola (P0, Vmax, k_c with uncertainties) per level, builds
the lumped multi-Hill surrogate (fibre types in parallel with the FE bundle's area
fractions) and the single-Hill equivalent of the fitted bundle, runs them through
the same protocols, and writes the result tables, the surrogate's parameter files
and the figures.

Fits: stress-space least squares of all three parameters (``fit_space`` stress,
``free_params`` P0+Vmax+kc) to the load-clamp points plus the isometric point
(V = 0, P = P_iso). Without FE results (``--no-fe``) the lumped surrogate is the
reference model.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from fullfem.specimen.bundle import bundle_surrogate
from homogenize import FitError, fit_hill, load_clamp_velocity, slack_line_fit, write_table
from homogenize.calibrate import CalibrationError, max_abs_cv_error, select_calibration
from homogenize.sensitivity import fit_sensitivity
from homogenize.tables import crossval_from_fv_points, fv_point_row, hill_params_row, slack_fit_row, slack_row
from homogenize.window_study import window_study
from surrogate.musculoskeletal import tool_check
from surrogate.bundle import HillBundle
from surrogate.export import export_musculoskeletal, load_bundle_model, write_bundle_file, write_parameter_file
from surrogate.musculoskeletal import fit_rows, parameter_rows

from . import figures
from .config import RunConfig
from .stages import FEResults, clamp_velocity, slack_recovery

log = logging.getLogger("workflows")

EQUIVALENT_NAME = "bundle_equivalent"


def _steady_rows(level, model, hb, loads) -> list[dict]:
    fv = hb.fv_curve(loads)
    P_iso = hb.isometric_stress()
    return [{"level": level, "model": model, "load_fraction": float(r.load_fraction),
             "velocity_L0_per_s": float(r.velocity_L0_per_s), "stress_kPa": float(r.stress_kPa),
             "P0_kPa": P_iso, "measured_load_fraction": float(r.stress_kPa) / P_iso,
             "protocol": "steady"} for r in fv.itertuples()]


def _clamp_rows(level, model, hb, loads, duration, cfg, bar=None):
    rows, traces = [], []
    for p in loads:
        df = hb.load_clamp(p, duration_s=duration, dt_s=cfg.surrogate_dt_s)
        P_iso = float(df.attrs["P_iso_kPa"])
        r = clamp_velocity(df, P_iso, cfg.clamp_window)
        rows.append(fv_point_row(level, model, p, r, P_iso))
        traces.append((p, df))
        if bar is not None:
            bar.update(1)
    return rows, traces


def _fit(level, model, fv: pd.DataFrame, P_iso: float):
    sel = fv[(fv.level == level) & (fv.model == model)]
    V = np.r_[0.0, sel.velocity_L0_per_s.to_numpy(float)]
    P = np.r_[P_iso, sel.stress_kPa.to_numpy(float)]
    try:
        return fit_hill(V, P, space="stress")
    except FitError as e:
        log.warning("%s/%s: Hill fit failed: %s", level, model, e)
        return None


def surrogate_models(cfg: RunConfig, ps, bm, sec) -> dict:
    """Lumped multi-Hill surrogate of every level: one unit per fibre, the bundle's
    fibre types in parallel with the FE mesh's area fractions (and, for a section with ECM,
    the mesh's ECM area fraction and ``bundle.ecm_shear_factor``: the FE's total area)."""
    models = {f"fibre_{t}": HillBundle([ps[t]], [1.0], names=[t], activation=cfg.activation_of(t))
              for t in cfg.fibre_types}
    b = bundle_surrogate(bm, per="type", section=sec, ecm_shear_factor=cfg.ecm_shear_factor)
    models["bundle"] = b.replace(activation=[cfg.activation_of(n) for n in b.names])
    return models


@dataclass
class Runs:
    """What the analysis has so far, model by model: fv_points and slack rows, load-clamp
    traces and isometric stresses (by ``(level, model)``), Hill fits and their table rows."""

    fv_rows: list[dict]
    slack_rows: list[dict]
    traces: dict = field(default_factory=dict)
    P_iso: dict = field(default_factory=dict)
    fits: dict = field(default_factory=dict)
    hill_rows: list[dict] = field(default_factory=list)

    def fv(self) -> pd.DataFrame:
        return pd.DataFrame(self.fv_rows)

    def add_clamps(self, level: str, model: str, rows_traces) -> None:
        rows, tr = rows_traces
        self.fv_rows += rows
        self.traces[(level, model)] = tr

    def add_fit(self, level: str, model: str, fv: pd.DataFrame) -> None:
        f = _fit(level, model, fv, self.P_iso[(level, model)])
        if f is not None:
            self.fits[(level, model)] = f
            self.hill_rows.append(hill_params_row(level, model, f))


@dataclass(frozen=True)
class Levels:
    """The levels of the run (``fibre_<type>``, ``bundle``): their lumped surrogates, loads,
    clamp durations and reference model (``fe`` where FE results exist, else ``multi_hill``)."""

    models: dict
    loads: dict
    duration: dict
    ref: dict

    @classmethod
    def of(cls, cfg: RunConfig, models: dict, fe: FEResults) -> "Levels":
        bundle = {lev: lev == "bundle" for lev in models}
        return cls(models=models,
                   loads={lev: cfg.bundle_loads if b else cfg.fibre_loads for lev, b in bundle.items()},
                   duration={lev: cfg.bundle_clamp_duration_s if b else cfg.fibre_clamp_duration_s
                             for lev, b in bundle.items()},
                   ref={lev: "fe" if lev in fe.info else "multi_hill" for lev in models})


def run_surrogates(cfg: RunConfig, ps, lv: Levels, runs: Runs, bar) -> None:
    """The input Hill law (steady), the lumped multi-Hill surrogate and the same with the
    matrix in parallel (time domain) at every load, and the fibres' slack tests."""
    for lev, hb in lv.models.items():
        runs.fv_rows += _steady_rows(lev, "hill_input", hb, lv.loads[lev])
        runs.add_clamps(lev, "multi_hill", _clamp_rows(lev, "multi_hill", hb, lv.loads[lev], lv.duration[lev],
                                                       cfg, bar))
        runs.P_iso[(lev, "multi_hill")] = hb.isometric_stress()
        # the same with the matrix in parallel: the 1D counterpart of a homogeneously deforming
        # 3D body (lateral-free grips, full fibre stretch), which the FE matches to ~2e-3
        hm = hb.with_matrix(ps.matrix)
        runs.add_clamps(lev, "multi_hill_matrix", _clamp_rows(lev, "multi_hill_matrix", hm, lv.loads[lev],
                                                              lv.duration[lev], cfg, bar))
    for t in cfg.fibre_types:
        hb = lv.models[f"fibre_{t}"]
        for dL in cfg.slack_dL:
            df = hb.slack_test(dL, ramp_s=cfg.slack_ramp_s, hold_s=cfg.slack_hold_s[t],
                               dt_ramp_s=cfg.slack_ramp_s / 20, dt_hold_s=cfg.surrogate_dt_s)
            r = slack_recovery(df, hb.isometric_stress(), cfg.slack_threshold,
                               f"fibre_{t}/multi_hill slack dL = {dL:g}")
            if r is not None:
                runs.slack_rows.append(slack_row(f"fibre_{t}", "multi_hill", dL, r, hb.isometric_stress()))
            bar.update(1)


def fit_sensitivity_table(lv: Levels, fv: pd.DataFrame, P_iso: dict) -> pd.DataFrame:
    """Dependence of the fitted parameters on the loads sampled and the fit space: the
    reference model's points and, noise-free, the bundle's dense steady multi-Hill curve."""
    sens = []
    for lev in lv.models:
        sel = fv[(fv.level == lev) & (fv.model == lv.ref[lev])]
        if len(sel) >= 4:
            sens.append(fit_sensitivity(sel.velocity_L0_per_s, sel.stress_kPa, P_iso[(lev, lv.ref[lev])],
                                        lev, lv.ref[lev]))
    dense = lv.models["bundle"].fv_curve(np.linspace(0.02, 0.95, 40))
    sens.append(fit_sensitivity(dense.velocity_L0_per_s, dense.stress_kPa,
                                lv.models["bundle"].isometric_stress(), "bundle", "multi_hill_steady_dense"))
    return pd.concat(sens, ignore_index=True)


def run_equivalents(cfg: RunConfig, lv: Levels, runs: Runs, bar) -> dict:
    """The single-Hill equivalent of every level's fitted reference curve, through the load
    clamps (model ``single_hill_eq``); returns them by level."""
    equivalents = {}
    for lev, hb in lv.models.items():
        f = runs.fits.get((lev, lv.ref[lev]))
        if f is None:
            bar.update(len(lv.loads[lev]))
            continue
        try:
            eq = hb.single_hill_equivalent(f.P0_kPa, f.Vmax_L0_per_s, f.kc,
                                           name=EQUIVALENT_NAME if lev == "bundle" else f"{lev}_equivalent")
        except Exception as e:  # noqa: BLE001  (e.g. fitted values break a parameter rule)
            log.warning("%s: no single-Hill equivalent: %s", lev, e)
            bar.update(len(lv.loads[lev]))
            continue
        equivalents[lev] = eq
        runs.add_clamps(lev, "single_hill_eq", _clamp_rows(lev, "single_hill_eq", eq, lv.loads[lev],
                                                           lv.duration[lev], cfg, bar))
    return equivalents


def calibrate_levels(cfg: RunConfig, ps, lv: Levels, fe: FEResults, runs: Runs) -> tuple[dict, list]:
    """The surrogate calibrated to the FE (the exported model) and its held-out predictions, for
    every level with FE load clamps: ``({level: (result, cross_validation)}, calibration tables)``."""
    calib, tables = {}, []
    for lev, hb in lv.models.items():
        if lv.ref[lev] != "fe" or not fe.traces.get(lev):
            continue
        res = calibrate_level(cfg, lev, hb.with_matrix(ps.matrix), fe.traces[lev], runs.fv(), lv.duration[lev])
        if res is None:
            continue
        calib[lev], rows, tr, table = res
        runs.add_clamps(lev, "surrogate", (rows, tr))
        runs.P_iso[(lev, "surrogate")] = calib[lev][0].model.isometric_stress()
        tables.append(table)
    return calib, tables


def slack_lines(sl: pd.DataFrame) -> list[dict]:
    """``slack_fit`` rows: the slack line of every level and model with two recoveries or more."""
    rows = []
    if len(sl):
        for (lev, model), g in sl.groupby(["level", "model"], sort=False):
            if len(g) >= 2 and np.ptp(g.recovery_time_s.to_numpy()) > 0:
                rows.append(slack_fit_row(lev, model, slack_line_fit(g.dL_fraction, g.recovery_time_s)))
            else:
                log.info("%s/%s: fewer than two slack recoveries, no slack line", lev, model)
    return rows


def cross_validation(lv: Levels, fv: pd.DataFrame, runs: Runs, calib: dict, bm, sec) -> pd.DataFrame:
    """``crossval``: the reference model against the others, per load, and (calibrated bundle)
    the FE's mean fibre stress per type against the surrogate's unit stress."""
    cv = []
    for lev in lv.models:
        ref = lv.ref[lev]
        for other in ("hill_input", "multi_hill", "multi_hill_matrix", "single_hill_eq", "surrogate",
                      "surrogate_cv"):
            if other == ref:
                continue
            sub = fv[(fv.level == lev) & fv.model.isin([ref, other])]
            if (sub.model == other).any() and (sub.model == ref).any():
                cv.append(crossval_from_fv_points(sub, ref, other))
    if "bundle" in calib and (("bundle", "fe") in runs.traces):
        cv.append(unit_stress_crossval(lv.models["bundle"], bm, sec, runs.traces[("bundle", "fe")],
                                       runs.traces[("bundle", "surrogate")], fv))
    return pd.concat(cv, ignore_index=True) if cv else pd.DataFrame(
        columns=["level", "model_a", "model_b", "quantity", "load_fraction", "value_a", "value_b"])


def write_section_tables(cfg: RunConfig, sec, bm, out: Path) -> list[Path]:
    """For a segmented section (``bundle.section_image``): ``section_report.csv`` (one row per
    dropped or changed fibre) and, when the fibres were typed from a stain, ``fibre_table.csv``
    for the user to check (given back as ``bundle.section_table``, it wins over the stain)."""
    if cfg.section_image is None:
        return []
    from fullfem.mesh.section_clean import REPORT_COLUMNS
    from fullfem.mesh.section_stain import write_fibre_table
    files = [write_table("section_report", pd.DataFrame(list(sec.report), columns=list(REPORT_COLUMNS)), out)]
    n_drop = sum(r["action"] == "dropped" for r in sec.report)
    log.info("section %s: %d fibres (%d dropped, %d changed: %s), ECM %.1f %% of the bundle area"
             " (%.1f %% in the mesh, gaps = %s)", cfg.section_image.name, sec.n_fibres, n_drop,
             len(sec.report) - n_drop, files[0].name, 100 * sec.ecm_area_fraction, 100 * bm.ecm_area_fraction,
             sec.gaps)
    if sec.stain_mean is not None:
        files.append(write_fibre_table(sec, Path(out) / "fibre_table.csv"))
        counts = {t: len(sec.ids_of_type(t)) for t in sec.types}
        log.info("fibres typed from the stain %s (threshold %g): %s; check %s and pass it as"
                 " bundle.section_table to correct it", cfg.section_stain_image.name, sec.stain_threshold,
                 counts, files[-1])
    return files


def write_tables(out: Path, fv: pd.DataFrame, runs: Runs, crossval: pd.DataFrame, sl: pd.DataFrame,
                 slack_fit_rows: list, calib_tables: list, wstudy: pd.DataFrame | None) -> None:
    """The result tables of the analysis (those with rows)."""
    write_table("fv_points", fv, out)
    write_table("hill_params", pd.DataFrame(runs.hill_rows), out)
    write_table("crossval", crossval, out)
    if len(sl):
        write_table("slack", sl, out)
    if slack_fit_rows:
        write_table("slack_fit", pd.DataFrame(slack_fit_rows), out)
    if calib_tables:
        write_table("calibration", pd.concat(calib_tables, ignore_index=True), out)
    if wstudy is not None:
        write_table("bundle_window_study", wstudy, out)


def summarise(lv: Levels, runs: Runs, calib: dict, slack_fit_rows: list, crossval: pd.DataFrame,
              files: list, figs: list, out: Path) -> dict:
    """The summary dict of the analysis (manifest ``summary``), and its log lines."""
    summary = {"levels": {}, "files": [str(p) for p in files], "figures": [str(p) for p in figs],
               "reference_model": lv.ref}
    for lev in lv.models:
        f = runs.fits.get((lev, lv.ref[lev]))
        summary["levels"][lev] = {
            "model": lv.ref[lev], "P_iso_kPa": runs.P_iso[(lev, lv.ref[lev])],
            **({} if f is None else {"P0_kPa": f.P0_kPa, "P0_kPa_se": f.P0_kPa_se, "Vmax_L0_per_s": f.Vmax_L0_per_s,
                                     "Vmax_L0_per_s_se": f.Vmax_L0_per_s_se, "kc": f.kc, "kc_se": f.kc_se,
                                     "Vopt_L0_per_s": f.Vopt_L0_per_s, "Pmax_norm": f.Pmax_norm})}
    for lev, (r, cvd) in calib.items():
        cv_err = max_abs_cv_error(cvd)
        summary["levels"][lev]["calibration"] = {
            "candidate": r.candidate, **r.as_dict(), "max_abs_train_error": r.max_abs_velocity_error,
            "max_abs_cv_error": cv_err}
        log.info("surrogate %s: calibrated (%s) %s; velocity error max %.2f %% (held-out %.2f %%)", lev,
                 r.candidate, ", ".join(f"{n} {v:.4f} +- {s:.1g}" for n, v, s in zip(r.names, r.values, r.stderr)),
                 100 * r.max_abs_velocity_error, 100 * cv_err)
    for (lev, model), f in runs.fits.items():
        log.info("fit %s/%s: P0 %.1f +- %.2g kPa, Vmax %.3f +- %.2g L0/s, k_c %.2f +- %.2g, Vopt %.3f L0/s",
                 lev, model, f.P0_kPa, f.P0_kPa_se, f.Vmax_L0_per_s, f.Vmax_L0_per_s_se, f.kc, f.kc_se,
                 f.Vopt_L0_per_s)
    for r in slack_fit_rows:
        summary["levels"][r["level"]].setdefault("slack", {})[r["model"]] = {
            "V0_L0_per_s": r["V0_L0_per_s"], "SE_extension_L0": r["SE_extension_L0"]}
        log.info("slack line %s/%s: V0 %.3f L0/s, SE extension %.2f %% L0", r["level"], r["model"],
                 r["V0_L0_per_s"], 100 * r["SE_extension_L0"])
    log.info("wrote %s, surrogate files and %d figure(s) to %s",
             ", ".join(f"{t}.csv" for t in ("hill_params", "fv_points", "crossval", "slack", "slack_fit")),
             len(figs), out)
    if len(crossval):
        summary["crossval_max_abs_rel_error"] = {
            f"{a}|{b}": float(g.rel_error.abs().max()) for (a, b), g in crossval.groupby(["model_a", "model_b"])}
    return summary


def intrinsic_tables(ps, lv: "Levels", fe: FEResults, ramps: dict) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``intrinsic_points`` and ``intrinsic_params`` of the levels with intrinsic ramps (``ramps``:
    level -> :class:`surrogate.intrinsic.Ramp` list): the FE's points, the 1D model's with the
    same physics through the same ramps (``multi_hill_matrix``), and the input law's steady curve
    with its CEs at their isometric stretch at the same velocities (``hill_input``,
    :meth:`HillBundle.steady_stress`), each fitted by :func:`homogenize.intrinsic.fit_intrinsic`."""
    from homogenize.intrinsic import fit_intrinsic, model_points
    pts, fits = [], []
    fe_pts = pd.DataFrame(fe.intrinsic_rows)
    for lev, rs in ramps.items():
        hb = lv.models[lev]
        design = {"design_load_fraction": [r.load_fraction for r in rs],
                  "start_length_L0": [r.start_length_L0 for r in rs], "settle_s": [r.settle_s for r in rs]}
        P_iso = hb.isometric_stress()
        V = np.array([r.V_L0_per_s for r in rs])
        steady = pd.DataFrame({"V_L0_per_s": V, "stress_kPa": hb.steady_stress(V)})
        frames = {"multi_hill_matrix": (model_points(hb.with_matrix(ps.matrix), rs), P_iso),
                  "hill_input": (steady.assign(load_fraction=steady.stress_kPa / P_iso), P_iso)}
        if not fe_pts.empty and (fe_pts.level == lev).any():
            g = fe_pts[fe_pts.level == lev].sort_values("design_load_fraction")
            frames = {"fe": (g, float(g.P_iso_kPa.iloc[0])), **frames}
        for model, (df, P0) in frames.items():
            cols = {"level": lev, "model": model, "P0_kPa": P0}
            if model != "fe":
                df = df.assign(**design)
            pts.append(df.assign(**cols)[["level", "model", "design_load_fraction", "V_L0_per_s", "stress_kPa",
                                          "load_fraction", "P0_kPa", "start_length_L0", "settle_s"]])
            try:
                fits.append(hill_params_row(lev, model, fit_intrinsic(df.V_L0_per_s, df.stress_kPa, P0,
                                                                      conf_interval=True)))
            except FitError as e:
                log.warning("intrinsic fit %s/%s failed: %s", lev, model, e)
    return (pd.concat(pts, ignore_index=True) if pts else pd.DataFrame()), pd.DataFrame(fits)


def analyse(cfg: RunConfig, ps, bm, sec, out: Path, fe: FEResults, progress: bool = True,
            window_fe=None, intrinsic_ramps: dict | None = None) -> dict:
    """Fits, surrogate runs, tables, parameter files and figures. Returns a summary dict.

    ``fe``: the FE results (:func:`workflows.stages.fe_results`; empty without FE).
    ``window_fe``: ``([(load_fraction, DataFrame)], P_iso_kPa)`` of the window study's FE
    bundle clamps (``window_study.enabled``), or None. ``intrinsic_ramps``: level -> the
    intrinsic curve's ramps (:func:`workflows.stages.intrinsic_level_cases`), or None."""
    lv = Levels.of(cfg, surrogate_models(cfg, ps, bm, sec), fe)
    runs = Runs(fv_rows=list(fe.fv_rows), slack_rows=list(fe.slack_rows),
                traces={(lev, "fe"): tr for lev, tr in fe.traces.items()},
                P_iso={(lev, "fe"): d["P_iso_kPa"] for lev, d in fe.info.items()})
    n_runs = sum(len(lv.loads[lev]) for lev in lv.models) * 3 + len(cfg.fibre_types) * len(cfg.slack_dL)
    bar = tqdm(total=n_runs, desc="surrogate", unit="run", disable=not progress, dynamic_ncols=True)
    run_surrogates(cfg, ps, lv, runs, bar)
    fv = runs.fv()
    # fits of the reference model (FE if present) and of the surrogate
    for lev in lv.models:
        for model in dict.fromkeys([lv.ref[lev], "multi_hill"]):
            runs.add_fit(lev, model, fv)
    write_table("fit_sensitivity", fit_sensitivity_table(lv, fv, runs.P_iso), out)
    equivalents = run_equivalents(cfg, lv, runs, bar)
    bar.close()
    calib, calib_tables = calibrate_levels(cfg, ps, lv, fe, runs)
    fv = runs.fv()
    for lev in calib:
        runs.add_fit(lev, "surrogate", fv)
    # window study: Hill fits per velocity window of the FE and the 1D models (long clamps)
    wstudy = None
    if cfg.window_study:
        wstudy = bundle_window_study(cfg, ps, lv.models["bundle"], window_fe, calib.get("bundle"))
    sl = pd.DataFrame(runs.slack_rows)
    slack_fit_rows = slack_lines(sl)
    crossval = cross_validation(lv, fv, runs, calib, bm, sec)
    write_tables(out, fv, runs, crossval, sl, slack_fit_rows, calib_tables, wstudy)
    intrinsic = None
    if intrinsic_ramps:
        ipts, ifits = intrinsic_tables(ps, lv, fe, intrinsic_ramps)
        write_table("intrinsic_points", ipts, out)
        write_table("intrinsic_params", ifits, out)
        intrinsic = ifits
    # surrogate parameter files, and the bundle as OpenSim / MuJoCo muscles
    files = export_surrogate(cfg, ps, lv.models["bundle"], equivalents.get("bundle"),
                             runs.fits.get(("bundle", lv.ref["bundle"])), out,
                             {lev: c[0] for lev, c in calib.items()})
    if cfg.musculoskeletal:
        files += export_musculoskeletal_files(cfg, files[1], out)
    figs = []
    if cfg.figures:
        figs = figures.all_figures(out / "figures", fv, runs.fits, runs.traces, sl, slack_fit_rows, lv.models,
                                   lv.ref, runs.P_iso, wstudy, section=sec)
    summary = summarise(lv, runs, calib, slack_fit_rows, crossval, files, figs, out)
    if intrinsic is not None and len(intrinsic):
        for r in intrinsic.itertuples():
            summary["levels"].setdefault(r.level, {}).setdefault("intrinsic", {})[r.model] = {
                "P0_kPa": r.P0_kPa, "Vmax_L0_per_s": r.Vmax_L0_per_s, "Vmax_L0_per_s_se": r.Vmax_L0_per_s_se,
                "kc": r.kc, "kc_se": r.kc_se}
            log.info("intrinsic %s/%s: Vmax %.3f +- %.2g L0/s, k_c %.2f +- %.2g", r.level,
                     r.model, r.Vmax_L0_per_s, r.Vmax_L0_per_s_se, r.kc, r.kc_se)
    return summary


def bundle_window_study(cfg, ps, hb, window_fe, calibrated) -> pd.DataFrame:
    """The ``bundle_window_study`` table: the FE window-study clamps (if run), the multi-Hill
    model with the matrix in parallel and the calibrated surrogate (if any), each through
    load clamps of ``window_study.duration_s`` at ``window_study.loads``."""
    traces, P_iso = {}, {}
    if window_fe and window_fe[0]:
        traces["fe"], P_iso["fe"] = window_fe
    models = {"multi_hill_matrix": hb.with_matrix(ps.matrix)}
    if calibrated is not None:
        models["surrogate"] = calibrated[0].model
    for name, m in models.items():
        traces[name] = [(p, m.load_clamp(p, duration_s=cfg.window_duration_s, dt_s=cfg.surrogate_dt_s))
                        for p in cfg.window_loads]
        P_iso[name] = m.isometric_stress()
    ws = window_study(traces, P_iso, "bundle", cfg.windows)
    for r in ws.itertuples():
        if math.isfinite(r.Vmax_L0_per_s):
            log.info("window study %s %s: Vmax %.4f +- %.2g L0/s, k_c %.2f +- %.2g (%d points)", r.model, r.window,
                     r.Vmax_L0_per_s, r.Vmax_L0_per_s_se, r.kc, r.kc_se, r.n_points)
        else:                        # not an error: the window lies beyond the traces or holds too few points
            log.info("window study %s %s: no fit (%d points in the window; a fit needs 3)", r.model, r.window,
                     r.n_points)
    return ws


def calibrate_level(cfg, lev, base, fe_tr, fv: pd.DataFrame, duration: float):
    """Calibrate ``base`` (multi-Hill + matrix) to the FE load clamps of ``lev``.

    Returns ``((result, cross_validation), fv_rows, traces, table)`` or None (logged) when
    the level has too few clamps or the fit fails. The fv rows are the calibrated
    surrogate's (``model = surrogate``) and the held-out predictions (``surrogate_cv``),
    with velocities over the FE's own window of each load.
    """
    sel = fv[(fv.level == lev) & (fv.model == "fe")]
    windows = {float(r.load_fraction): (float(r.window_start_s), float(r.window_end_s)) for r in sel.itertuples()}
    trs = sorted(((float(p), df) for p, df in fe_tr if float(p) in windows), key=lambda x: x[0])
    try:
        res, cvd, table = select_calibration(base, trs, windows, dt_s=cfg.surrogate_dt_s, level=lev)
    except CalibrationError as e:
        log.warning("%s: surrogate not calibrated: %s", lev, e)
        return None
    rows, traces = [], []
    for p, _ in trs:
        w = {"t_start_s": windows[p][0], "t_end_s": windows[p][1], "shortening_budget_L0": None}
        for model, hb in (("surrogate", res.model), ("surrogate_cv", cvd[p][3])):
            d = hb.load_clamp(p, duration_s=duration, dt_s=cfg.surrogate_dt_s)
            P = float(d.attrs["P_iso_kPa"])
            rows.append(fv_point_row(lev, model, p, load_clamp_velocity(d, w, P0_kPa=P), P))
            if model == "surrogate":
                traces.append((p, d))
    return (res, cvd), rows, traces, table


def unit_stress_crossval(hb_types, bm, sec, fe_tr, sur_tr, fv: pd.DataFrame) -> pd.DataFrame:
    """Per fibre type, the FE bundle's mean fibre stress (area-weighted over the type's fibres)
    against the calibrated surrogate's unit stress, at the end of each load's FE window
    (crossval rows ``quantity = stress_kPa[<type>]``)."""
    per_fibre = bundle_surrogate(bm, per="fibre", section=sec)
    types = {n: u.name for n, u in zip(per_fibre.names, per_fibre.units)}
    phi = dict(zip(per_fibre.names, per_fibre.phi))
    sur = dict(sur_tr)
    win = fv[(fv.level == "bundle") & (fv.model == "fe")].set_index("load_fraction").window_end_s
    rows = []
    for p, df in fe_tr:
        if p not in sur or p not in win.index:
            continue
        t = float(win.loc[p])
        ds = sur[p]
        for typ in hb_types.names:
            ids = [i for i, ty in types.items() if ty == typ and f"stress_kPa[{i}]" in df.columns]
            if not ids or f"stress_kPa[{typ}]" not in ds.columns:
                continue
            w = np.array([phi[i] for i in ids])
            s_fe = sum(wi * np.interp(t, df.time_s, df[f"stress_kPa[{i}]"]) for wi, i in zip(w, ids)) / w.sum()
            s_su = float(np.interp(t, ds.time_s, ds[f"stress_kPa[{typ}]"]))
            rows.append({"level": "bundle", "model_a": "fe", "model_b": "surrogate",
                         "quantity": f"stress_kPa[{typ}]", "load_fraction": float(p), "value_a": float(s_fe),
                         "value_b": s_su, "abs_error": s_su - float(s_fe),
                         "rel_error": (s_su - float(s_fe)) / abs(float(s_fe))})
    return pd.DataFrame(rows)


def export_musculoskeletal_files(cfg, bundle_file: Path, out: Path) -> list[Path]:
    """The surrogate bundle of ``bundle_file`` as OpenSim and MuJoCo muscle models
    (``opensim/``, ``mujoco/``), ``musculoskeletal_fit.csv`` and ``musculoskeletal_params.csv``,
    and, where the tools import,
    ``musculoskeletal_check.csv`` (the files evaluated in the tools)."""
    bundle = load_bundle_model(bundle_file).multi_hill
    res = export_musculoskeletal(bundle, out, per_unit=cfg.musculoskeletal_per_unit,
                                 header=f"Surrogate bundle: {bundle_file} (preset {cfg.preset}).")
    files = [*res["files"], write_table("musculoskeletal_fit", fit_rows(res["fits"]), out),
             write_table("musculoskeletal_params", parameter_rows(res["fits"]), out)]
    have = tool_check.available()
    if any(have.values()):
        files.append(write_table("musculoskeletal_check", tool_check.check_rows(bundle, res["fits"], res["files"]), out))
    for why in res["skipped"]:
        log.info("musculoskeletal: skipped %s", why)
    missing = sorted(t for t, ok in have.items() if not ok)
    if missing:
        log.info("%s not installed: the written muscle models are not checked in %s (pip install -e "
                 "\".[musculoskeletal]\" adds them)", " and ".join(missing), " and ".join(missing))
    for f in res["fits"]:
        if f.name == "bundle":
            log.info("musculoskeletal: %s fit error (max, of the isometric force) %s", f.muscle_model,
                     ", ".join(f"{c} {100 * e['max_abs']:.1f} %" for c, e in f.errors.items()))
    return files


def export_surrogate(cfg, ps, bundle_hb, equivalent, fit, out: Path, calibrated: dict | None = None) -> list[Path]:
    """``surrogate_params.toml`` (load_parameter_set format) and ``surrogate_bundle.toml``
    (composition, the matrix in parallel when calibrated).

    With a calibration (``calibrated[level]``, :class:`homogenize.calibrate.CalibrationResult`)
    the parameter file holds the bundle's units calibrated to the FE bundle (the types the
    bundle file names), each single fibre's calibration as type ``<type>_fibre``, and the
    single-Hill equivalent; without one, the input fibre types."""
    calibrated = calibrated or {}
    cb = calibrated.get("bundle")
    units = list(cb.model.units if cb is not None else bundle_hb.units)
    for lev, r in calibrated.items():
        if lev.startswith("fibre_"):
            units.append(r.model.units[0].replace(name=f"{lev[len('fibre_'):]}_fibre"))
    if equivalent is not None:
        units.append(equivalent.units[0])
    lines = [f"Surrogate of the run in {out} (preset {cfg.preset}); generated by workflows."]
    if cb is not None:
        lines.append("Bundle fibre types calibrated to the FE bundle's load clamps (homogenize.calibrate,")
        lines.append(f"candidate {cb.candidate}; use them with the matrix in parallel, surrogate_bundle.toml):")
        lines += [f"  {n} = {v:.6f} +- {s:.2g}" for n, v, s in zip(cb.names, cb.values, cb.stderr)]
    for lev, r in calibrated.items():
        if lev.startswith("fibre_"):
            lines.append(f"'{lev[len('fibre_'):]}_fibre': the single FE fibre's calibration ({r.candidate}): "
                         + ", ".join(f"{n} = {v:.6f} +- {s:.2g}" for n, v, s in zip(r.names, r.values, r.stderr)))
    lines.append(f"'{EQUIVALENT_NAME}': the single-Hill equivalent of the bundle's fitted force-velocity curve.")
    p1 = write_parameter_file(out / "surrogate_params.toml", units, ps.matrix, dict(ps.slack_pool), "\n".join(lines))
    info = {}
    if fit is not None:
        info = {"P0_kPa": fit.P0_kPa, "P0_kPa_se": fit.P0_kPa_se, "Vmax_L0_per_s": fit.Vmax_L0_per_s,
                "Vmax_L0_per_s_se": fit.Vmax_L0_per_s_se, "kc": fit.kc, "kc_se": fit.kc_se}
    if cb is not None:
        for n, v, s in zip(cb.names, cb.values, cb.stderr):
            key = n.replace("[", "_").replace("]", "")
            info[key], info[f"{key}_se"] = v, s
        info["calibration_max_abs_velocity_error"] = cb.max_abs_velocity_error
    info = {k: v for k, v in info.items() if v is not None and math.isfinite(v)}
    p2 = write_bundle_file(out / "surrogate_bundle.toml", p1.name, dict(zip(bundle_hb.names, bundle_hb.phi)),
                           equivalent=EQUIVALENT_NAME if equivalent is not None else None,
                           L0_um=bundle_hb.L0_um, area_um2=bundle_hb.area_um2, info=info,
                           matrix_in_parallel=cb is not None,
                           activation=(None if np.all(bundle_hb.activation == 1.0) else bundle_hb.activation),
                           ecm_area_fraction=bundle_hb.ecm_area_fraction, ecm_shear_factor=bundle_hb.ecm_shear_factor,
                           header="Bundle composition from the FE mesh areas; [info]: the fit"
                                  + (" and the calibration factors." if cb is not None else "."))
    return [p1, p2]
