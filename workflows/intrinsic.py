"""The intrinsic curve of a run's bundle, FE and 1D, as a reusable recipe (maps, benchmarks).

For a :class:`workflows.config.RunConfig` (a preset with overrides: composition, activation,
temperature, mesh, grips): the 1D model with the same physics (the bundle's fibre types at the
FE mesh's area fractions, the matrix in parallel), its ramps (:func:`surrogate.intrinsic.design_ramps`,
scaled with its kinetics), the FE cases of those ramps (kind ``intrinsic_ramp``, cached and
resumed as every FE case), and the fits of both (:func:`homogenize.intrinsic.fit_intrinsic`).
:func:`intrinsic_curves` runs any number of such configurations in one FE sweep.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from homogenize import FitError, HillFit
from homogenize.intrinsic import fit_intrinsic, model_points
from surrogate.intrinsic import design_ramps

from .runner import CaseStore, run_cases
from .stages import bundle_cases, fe_results, intrinsic_cases, load_params, validate_inputs

log = logging.getLogger("workflows")

__all__ = ["IntrinsicCurve", "bundle_model", "intrinsic_curves"]


def bundle_model(cfg, ps=None):
    """``(1D model, parameter set)`` of the run's bundle: its fibre types at the FE mesh's area
    fractions, with the run's activation and the matrix in parallel (the same physics as the FE)."""
    from .analysis import surrogate_models
    ps = load_params(cfg) if ps is None else ps
    bm, sec = validate_inputs(cfg, ps, fe=False)
    return surrogate_models(cfg, ps, bm, sec)["bundle"].with_matrix(ps.matrix), ps


@dataclass
class IntrinsicCurve:
    """One configuration's intrinsic curve: the ramps, the FE and 1D points (``points``: columns
    ``model``, ``V_L0_per_s``, ``stress_kPa``, ``load_fraction``), the isometric stresses and the
    fits by model (``fe``, ``multi_hill_matrix``; a model whose fit failed is missing, its reason
    in ``notes``)."""

    ramps: list
    points: pd.DataFrame
    P_iso_kPa: dict
    fits: dict = field(default_factory=dict)
    notes: dict = field(default_factory=dict)


def _fit(curve: IntrinsicCurve, model: str, pts: pd.DataFrame) -> None:
    try:
        curve.fits[model] = fit_intrinsic(pts.V_L0_per_s, pts.stress_kPa, curve.P_iso_kPa[model])
    except FitError as e:
        curve.notes[model] = str(e)


def intrinsic_curves(configs: dict, out: Path, *, workers=None, progress: bool = False, desc: str = "intrinsic",
                     design=None, grips: str | None = None) -> dict:
    """``{label: IntrinsicCurve}`` of ``configs`` (``{label: RunConfig}``): every configuration's
    ramps designed with its 1D model (``design``: keyword arguments of ``design_ramps``), their FE
    cases run in one sweep into ``out/cases`` (resumed; ``grips``: other than the intrinsic
    protocol's lateral-free ones, for comparison), then read and fitted."""
    t0 = time.perf_counter()
    models, cases, ramps = {}, {}, {}
    for lab, cfg in configs.items():
        hb, ps = bundle_model(cfg)
        models[lab] = (cfg, hb)
        ramps[lab] = design_ramps(hb, **(design or {}))
        cases[lab] = intrinsic_cases(bundle_cases(cfg, ps)[0], ramps[lab], grips)
    log.info("%s: ramps of %d configuration(s) designed with the 1D model, %.0f s", desc, len(configs),
             time.perf_counter() - t0)
    store = CaseStore(out)
    run_cases([c for cs in cases.values() for c in cs], store, workers=workers, progress=progress, desc=desc)
    result = {}
    for lab, (cfg, hb) in models.items():
        fe = fe_results(cases[lab], store, cfg)
        one = model_points(hb, ramps[lab]).assign(model="multi_hill_matrix")
        pts = [one]
        P_iso = {"multi_hill_matrix": hb.isometric_stress()}
        if fe.intrinsic_rows:
            pts.insert(0, pd.DataFrame(fe.intrinsic_rows)[["model", "V_L0_per_s", "stress_kPa", "load_fraction"]])
            P_iso["fe"] = fe.info["bundle"]["P_iso_kPa"]
        curve = IntrinsicCurve(ramps[lab], pd.concat(pts, ignore_index=True), P_iso)
        for model, g in curve.points.groupby("model", sort=False):
            _fit(curve, model, g)
        result[lab] = curve
    return result


def fit_values(fit: HillFit | None) -> dict:
    """The map quantities (and ``_se``) of a fit, NaN for a missing one."""
    from surrogate.maps import QUANTITIES
    nan = float("nan")
    out = {}
    for q in QUANTITIES:
        out[q] = getattr(fit, q) if fit is not None else nan
        out[f"{q}_se"] = getattr(fit, f"{q}_se") if fit is not None else nan
    return out
