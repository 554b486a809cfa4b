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
from pathlib import Path

import numpy as np
import pandas as pd

from .config import RunConfig
from .stages import clamp_velocity, slack_recovery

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
    from homogenize.tables import fv_point_row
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
    from homogenize import FitError, fit_hill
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
    fibre types in parallel with the FE mesh's area fractions."""
    from fullfem.bundle import bundle_surrogate
    from surrogate.bundle import HillBundle
    models = {f"fibre_{t}": HillBundle([ps[t]], [1.0], names=[t]) for t in cfg.fibre_types}
    models["bundle"] = bundle_surrogate(bm, per="type", section=sec)
    return models


def analyse(cfg: RunConfig, ps, bm, sec, out: Path, fe_fv, fe_slack, fe_traces, fe_info,
            progress: bool = True) -> dict:
    """Fits, surrogate runs, tables, parameter files and figures. Returns a summary dict."""
    from tqdm import tqdm
    from homogenize import slack_line_fit, write_table
    from homogenize.tables import crossval_from_fv_points, hill_params_row, slack_fit_row, slack_row

    models = surrogate_models(cfg, ps, bm, sec)
    loads = {lev: (cfg.bundle_loads if lev == "bundle" else cfg.fibre_loads) for lev in models}
    dur = {lev: (cfg.bundle_clamp_duration_s if lev == "bundle" else cfg.fibre_clamp_duration_s)
           for lev in models}
    fv_rows, slack_rows = list(fe_fv), list(fe_slack)
    traces = {(lev, "fe"): tr for lev, tr in fe_traces.items()}
    P_iso = {(lev, "fe"): d["P_iso_kPa"] for lev, d in fe_info.items()}
    n_runs = sum(len(loads[l]) for l in models) * 3 + len(cfg.fibre_types) * len(cfg.slack_dL)
    bar = tqdm(total=n_runs, desc="surrogate", unit="run", disable=not progress, dynamic_ncols=True)

    # input Hill law (steady) and lumped multi-Hill surrogate (time domain)
    for lev, hb in models.items():
        fv_rows += _steady_rows(lev, "hill_input", hb, loads[lev])
        rows, tr = _clamp_rows(lev, "multi_hill", hb, loads[lev], dur[lev], cfg, bar)
        fv_rows += rows
        traces[(lev, "multi_hill")] = tr
        P_iso[(lev, "multi_hill")] = hb.isometric_stress()
        # the same with the matrix in parallel: the 1D counterpart of a homogeneously deforming
        # 3D body (lateral-free grips, full fibre stretch), which the FE matches to ~2e-3
        hm = hb.with_matrix(ps.matrix)
        rows, tr = _clamp_rows(lev, "multi_hill_matrix", hm, loads[lev], dur[lev], cfg, bar)
        fv_rows += rows
        traces[(lev, "multi_hill_matrix")] = tr
    for t in cfg.fibre_types:
        hb = models[f"fibre_{t}"]
        for dL in cfg.slack_dL:
            df = hb.slack_test(dL, ramp_s=cfg.slack_ramp_s, hold_s=cfg.slack_hold_s[t],
                               dt_ramp_s=cfg.slack_ramp_s / 20, dt_hold_s=cfg.surrogate_dt_s)
            r = slack_recovery(df, hb.isometric_stress(), cfg.slack_threshold,
                               f"fibre_{t}/multi_hill slack dL = {dL:g}")
            if r is not None:
                slack_rows.append(slack_row(f"fibre_{t}", "multi_hill", dL, r, hb.isometric_stress()))
            bar.update(1)
    fv = pd.DataFrame(fv_rows)

    # fits of the reference model (FE if present) and of the surrogate
    fits, hill_rows = {}, []
    ref = {lev: ("fe" if (lev, "fe") in P_iso else "multi_hill") for lev in models}
    for lev in models:
        for model in dict.fromkeys([ref[lev], "multi_hill"]):
            f = _fit(lev, model, fv, P_iso[(lev, model)])
            if f is not None:
                fits[(lev, model)] = f
                hill_rows.append(hill_params_row(lev, model, f))

    # dependence of the fitted parameters on the loads sampled and the fit space: the
    # reference model's points and, noise-free, the bundle's dense steady multi-Hill curve
    from homogenize.sensitivity import fit_sensitivity
    sens = []
    for lev in models:
        sel = fv[(fv.level == lev) & (fv.model == ref[lev])]
        if len(sel) >= 4:
            sens.append(fit_sensitivity(sel.velocity_L0_per_s, sel.stress_kPa, P_iso[(lev, ref[lev])],
                                        lev, ref[lev]))
    dense = models["bundle"].fv_curve(np.linspace(0.02, 0.95, 40))
    sens.append(fit_sensitivity(dense.velocity_L0_per_s, dense.stress_kPa,
                                models["bundle"].isometric_stress(), "bundle", "multi_hill_steady_dense"))
    pd.concat(sens, ignore_index=True).to_csv(out / "fit_sensitivity.csv", index=False)

    # single-Hill equivalent of every level's fitted reference curve
    equivalents = {}
    for lev, hb in models.items():
        f = fits.get((lev, ref[lev]))
        if f is None:
            bar.update(len(loads[lev]))
            continue
        try:
            eq = hb.single_hill_equivalent(f.P0_kPa, f.Vmax_L0_per_s, f.kc,
                                           name=EQUIVALENT_NAME if lev == "bundle" else f"{lev}_equivalent")
        except Exception as e:  # noqa: BLE001  (e.g. fitted values break a parameter rule)
            log.warning("%s: no single-Hill equivalent: %s", lev, e)
            bar.update(len(loads[lev]))
            continue
        equivalents[lev] = eq
        rows, tr = _clamp_rows(lev, "single_hill_eq", eq, loads[lev], dur[lev], cfg, bar)
        fv_rows += rows
        traces[(lev, "single_hill_eq")] = tr
    bar.close()
    fv = pd.DataFrame(fv_rows)

    # slack lines
    sl = pd.DataFrame(slack_rows)
    slack_fit_rows = []
    if len(sl):
        for (lev, model), g in sl.groupby(["level", "model"], sort=False):
            if len(g) >= 2 and np.ptp(g.recovery_time_s.to_numpy()) > 0:
                slack_fit_rows.append(slack_fit_row(lev, model, slack_line_fit(g.dL_fraction, g.recovery_time_s)))
            else:
                log.info("%s/%s: fewer than two slack recoveries, no slack line", lev, model)

    # cross-validation: reference model vs the others, per load
    cv = []
    for lev in models:
        for other in ("hill_input", "multi_hill", "multi_hill_matrix", "single_hill_eq"):
            if other == ref[lev]:
                continue
            sub = fv[(fv.level == lev) & fv.model.isin([ref[lev], other])]
            if (sub.model == other).any() and (sub.model == ref[lev]).any():
                cv.append(crossval_from_fv_points(sub, ref[lev], other))
    crossval = pd.concat(cv, ignore_index=True) if cv else pd.DataFrame(
        columns=["level", "model_a", "model_b", "quantity", "load_fraction", "value_a", "value_b"])

    write_table("fv_points", fv, out)
    write_table("hill_params", pd.DataFrame(hill_rows), out)
    write_table("crossval", crossval, out)
    if len(sl):
        write_table("slack", sl, out)
    if slack_fit_rows:
        write_table("slack_fit", pd.DataFrame(slack_fit_rows), out)

    # surrogate parameter files
    files = export_surrogate(cfg, ps, models["bundle"], equivalents.get("bundle"), fits.get(("bundle", ref["bundle"])),
                             out)
    figs = []
    if cfg.figures:
        from . import figures
        figs = figures.all_figures(out / "figures", fv, fits, traces, sl, slack_fit_rows, models, ref, P_iso)
    summary = {"levels": {}, "files": [str(p) for p in files], "figures": [str(p) for p in figs],
               "reference_model": ref}
    for lev in models:
        f = fits.get((lev, ref[lev]))
        summary["levels"][lev] = {
            "model": ref[lev], "P_iso_kPa": P_iso[(lev, ref[lev])],
            **({} if f is None else {"P0_kPa": f.P0_kPa, "P0_kPa_se": f.P0_kPa_se, "Vmax_L0_per_s": f.Vmax_L0_per_s,
                                     "Vmax_L0_per_s_se": f.Vmax_L0_per_s_se, "kc": f.kc, "kc_se": f.kc_se,
                                     "Vopt_L0_per_s": f.Vopt_L0_per_s, "Pmax_norm": f.Pmax_norm})}
    for (lev, model), f in fits.items():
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


def export_surrogate(cfg, ps, bundle_hb, equivalent, fit, out: Path) -> list[Path]:
    """``surrogate_params.toml`` (load_parameter_set format: the bundle's fibre types and
    the single-Hill equivalent) and ``surrogate_bundle.toml`` (composition)."""
    from surrogate.export import write_bundle_file, write_parameter_file
    units = list(bundle_hb.units)
    if equivalent is not None:
        units.append(equivalent.units[0])
    head = (f"Surrogate of the run in {out} (preset {cfg.preset}); generated by workflows.\n"
            f"Fibre types of the bundle, and '{EQUIVALENT_NAME}': the single-Hill equivalent\n"
            f"of the bundle's fitted force-velocity curve.")
    p1 = write_parameter_file(out / "surrogate_params.toml", units, ps.matrix, dict(ps.slack_pool), head)
    info = {}
    if fit is not None:
        info = {"P0_kPa": fit.P0_kPa, "P0_kPa_se": fit.P0_kPa_se, "Vmax_L0_per_s": fit.Vmax_L0_per_s,
                "Vmax_L0_per_s_se": fit.Vmax_L0_per_s_se, "kc": fit.kc, "kc_se": fit.kc_se}
        info = {k: v for k, v in info.items() if v is not None and math.isfinite(v)}
    p2 = write_bundle_file(out / "surrogate_bundle.toml", p1.name, dict(zip(bundle_hb.names, bundle_hb.phi)),
                           equivalent=EQUIVALENT_NAME if equivalent is not None else None,
                           L0_um=bundle_hb.L0_um, area_um2=bundle_hb.area_um2, info=info,
                           header="Bundle composition from the FE mesh areas; [info]: the fit.")
    return [p1, p2]
