"""The FE case lists of the single-fibre and bundle stages, and what is read from them.

Levels: ``fibre_<type>`` (one straight fibre per type of ``fibre.types``) and
``bundle``. Models in the tables: ``fe`` (3D FE), ``hill_input`` (the input Hill
law(s) in steady state: each fibre's own law, for the bundle its fibre types in
parallel with the FE mesh's area fractions, solved directly), ``multi_hill`` (the
lumped multi-Hill surrogate in the time domain, same protocol and velocity window
as the FE), ``multi_hill_matrix`` (the same with the matrix's uniaxial stress in
parallel: the exact 1D counterpart of a homogeneously deforming 3D body, i.e. lateral-free
grips (``fe.grips = "free"``) and the full fibre stretch (the default); the source
configuration's clamped ends differ from it by a genuine 3D effect), ``single_hill_eq`` (one Hill unit with the level's fitted P0, Vmax, k_c
and area-weighted other parameters, time domain).

Velocity window (docs/theory.md section 5: "constant velocity" is an approximation): every load
clamp, FE or surrogate, goes through :func:`homogenize.extract.load_clamp_velocity` with
the run's ``analysis.clamp_window``: in both presets the fixed window 20-50 ms after the
release, for every level and load (why: the window study, docs/guide/pipeline.md "Velocity window"; a
config may give the adaptive window of :class:`homogenize.extract.LoadClampWindow` instead). If a
trace is too short for the window, the window is the trace's second half
(``window_end_reason`` and ``window_start_s`` in fv_points tell which).
"""
from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from fullfem.mesh.bundle import MeshResolutionError, bundle_mesh
from fullfem.mesh.cylinder import cylinder_mesh
from fullfem.mesh.region import region_and_mesh
from fullfem.mesh.section import SectionError, load_synthetic_section, synthetic_section
from fullfem.mesh.section import load_section as load_section_files
from homogenize import NoSlackError, TraceError, load_clamp_velocity, slack_recovery_time
from homogenize.intrinsic import intrinsic_point
from homogenize.tables import fv_point_row, slack_row
from surrogate import load_parameter_set
from surrogate.temperature import REFERENCE_TEMPERATURE_C, at_temperature

from .config import ConfigError, RunConfig
from .integrity import CaseDamaged
from .runner import CaseStore, FECase, case_name, code_digest

log = logging.getLogger("workflows")


# ----------------------------------------------------------------------------- parameters
def params_doc(ps, types=None) -> dict:
    """A ParameterSet (or some of its fibre types) as the dict of its TOML file."""
    fibres = {n: {k: v for k, v in dataclasses.asdict(f).items() if k != "name"}
              for n, f in ps.fibres.items() if types is None or n in types}
    m = {k: v for k, v in dataclasses.asdict(ps.matrix).items() if k != "name"}
    return {"fibre": fibres, "matrix": m}


def load_params(cfg: RunConfig):
    """The run's parameter set: the file's, with ``physiology.P0_scale`` (weakness) and the
    Q10 scaling to ``physiology.temperature_C`` applied (FE and surrogate alike)."""
    ps = load_parameter_set(cfg.params_file)
    if cfg.P0_scale:
        ps = dataclasses.replace(ps, fibres={n: f.replace(P0_kPa=f.P0_kPa * cfg.P0_scale.get(n, 1.0))
                                             for n, f in ps.fibres.items()})
    if cfg.temperature_C != REFERENCE_TEMPERATURE_C:
        ps = at_temperature(ps, cfg.temperature_C)
    return ps


#: pixel edge of the synthetic sections built for a composition (that of the shipped one)
SYNTHETIC_PIXEL_UM = 0.5
#: pixel edge of synthetic sections of more than 19 fibres (``region.synthetic_fibres``): the
#: generator's memory grows with pixels x fibres (169 fibres at 1 um: 1.1 GB peak, ~45 s of CPU)
LARGE_SYNTHETIC_PIXEL_UM = 1.0


def synthetic_pixel_um(comp: dict) -> float:
    """Pixel edge of the synthetic section of recipe ``comp`` (RunConfig.synthetic_composition), um."""
    return SYNTHETIC_PIXEL_UM if comp.get("n_fibres", 19) <= 19 else LARGE_SYNTHETIC_PIXEL_UM


def load_section(cfg: RunConfig, ps):
    if cfg.section_image is not None:
        return load_section_files(cfg.section_image, cfg.section_table, cfg.section_pixel_um, ps,
                                  stain=cfg.section_stain_image, **cfg.section_options)
    comp = cfg.synthetic_composition
    if comp is not None:
        return synthetic_section(**comp, pixel_size_um=synthetic_pixel_um(comp), params=ps)
    return load_synthetic_section(ps)


# ----------------------------------------------------------------------------- cases
def _label_load(p: float) -> str:
    return f"clamp-p{p:.4g}"


def fibre_cases(cfg: RunConfig, ps, run_dir: Path | None = None) -> list[FECase]:
    """Load clamps (every load) and slack tests (every step) of every fibre type."""
    out = []
    for t in cfg.fibre_types:
        spec = {"type": "fibre", "fibre_type": t, "params": params_doc(ps, [t]), "code": code_digest(),
                "diameter_um": cfg.diameter_um, "mesh": dict(cfg.fibre_mesh),
                "fibre_stretch": cfg.fibre_stretch, "grips": cfg.grips}
        if cfg.activation_of(t) != 1.0:                 # absent at 1: earlier runs' keys stay valid
            spec["activation"] = cfg.activation_of(t)
        mid = cfg.fibre_loads[len(cfg.fibre_loads) // 2]
        for p in cfg.fibre_loads:
            c = FECase(level=f"fibre_{t}", label=_label_load(p), kind="load_clamp", specimen=spec,
                       protocol={"load_fraction": p, "duration_s": cfg.fibre_clamp_duration_s,
                                 "dt_max_s": cfg.fibre_clamp_dt_max_s})
            out.append(_with_vtu(c, cfg, run_dir) if p == mid else c)
        for dL in cfg.slack_dL:
            out.append(FECase(level=f"fibre_{t}", label=f"slack-dL{dL:.4g}", kind="slack_test",
                              specimen=spec,
                              protocol={"dL_fraction": dL, "ramp_s": cfg.slack_ramp_s,
                                        "hold_s": cfg.slack_hold_s[t]}))
    return out


def _with_vtu(case: FECase, cfg: RunConfig, run_dir: Path | None) -> FECase:
    """The case writing its FE fields to ``<run>/vtu/<case name>`` (``output.vtu``)."""
    if not cfg.vtu or run_dir is None:
        return case
    return case.replace(vtu_dir=str(Path(run_dir) / "vtu" / case_name(case)))


def bundle_cases(cfg: RunConfig, ps, run_dir: Path | None = None) -> list[FECase]:
    """Load clamps of the bundle at every bundle load."""
    files = cfg.inputs()
    if cfg.section_image is None:
        sec = {"image_sha256": files["section_image"]["sha256"], "table_sha256": files["section_table"]["sha256"],
               "pixel_um": cfg.section_pixel_um}
    else:                 # a user's segmentation: how it is read and cleaned
        sec = {"image_sha256": files["section_image"]["sha256"], "pixel_um": cfg.section_pixel_um,
               "options": {k: list(v) if isinstance(v, tuple) else v for k, v in cfg.section_options.items()}}
        for key in ("section_table", "section_stain_image"):
            if key in files:
                sec[key.replace("section_", "") + "_sha256"] = files[key]["sha256"]
    if cfg.synthetic_composition is not None:        # built in the worker from its recipe
        comp = cfg.synthetic_composition
        sec = {"synthetic": {**comp, "pixel_um": synthetic_pixel_um(comp)}}
    spec = {"type": "bundle", "params": params_doc(ps), "section": sec, "mesh": dict(cfg.bundle_mesh),
            "code": code_digest(), "fibre_stretch": cfg.fibre_stretch, "grips": cfg.grips}
    region = {k: v for k, v in cfg.region.items() if k != "synthetic_fibres"}
    if region:                                        # absent without one: earlier runs' keys stay valid
        spec["region"] = region
    if cfg.interface_shear_factor != 1.0:             # absent at 1: the keys of earlier runs stay valid
        spec["interface_shear_factor"] = cfg.interface_shear_factor
    if cfg.ecm_shear_factor != 1.0:
        spec["ecm_shear_factor"] = cfg.ecm_shear_factor
    if any(a != 1.0 for a in cfg.activation.values()):
        spec["activation"] = {t: cfg.activation_of(t) for t in ps.fibres}
    paths = ({k: str(getattr(cfg, k)) for k in ("section_image", "section_table", "section_stain_image")
              if getattr(cfg, k) is not None} if cfg.section_image is not None else {})
    out = []
    mid = cfg.bundle_loads[len(cfg.bundle_loads) // 2]
    for p in cfg.bundle_loads:
        c = FECase(level="bundle", label=_label_load(p), kind="load_clamp", specimen=spec, paths=paths,
                   protocol={"load_fraction": p, "duration_s": cfg.bundle_clamp_duration_s,
                             "dt_max_s": cfg.bundle_clamp_dt_max_s})
        out.append(_with_vtu(c, cfg, run_dir) if p == mid else c)
    return out


def intrinsic_cases(base: FECase, ramps, grips: str | None = None) -> list[FECase]:
    """The intrinsic protocol's ramps (:func:`surrogate.intrinsic.design_ramps` of the level's 1D
    model) on the specimen of ``base`` (a case of the level, e.g. ``bundle_cases(...)[0]``) with
    lateral-free grips (:data:`surrogate.intrinsic.INTRINSIC_GRIPS`): kind ``intrinsic_ramp``,
    label ``ramp-p<load>``, the ramp's fields as protocol arguments (``grips``: other grips, for
    comparison)."""
    from surrogate.intrinsic import INTRINSIC_GRIPS
    spec = {**base.specimen, "grips": grips or INTRINSIC_GRIPS}
    return [base.replace(label=f"ramp-p{r.load_fraction:.4g}", kind="intrinsic_ramp", vtu_dir=None,
                         specimen=spec, protocol=r.to_dict()) for r in ramps]


def intrinsic_level_cases(cfg: RunConfig, ps, models: dict, cases: list[FECase]) -> tuple[list[FECase], dict]:
    """The intrinsic curve's ramps (``intrinsic.loads``) of every level with cases in ``cases``,
    each designed with the level's 1D model with the same physics (``models[level]``, the
    analysis' lumped model, with the matrix in parallel) and run on the level's specimen:
    ``(cases, {level: ramps})``; none when ``intrinsic.enabled`` is false."""
    from surrogate.intrinsic import design_ramps
    if not cfg.intrinsic:
        return [], {}
    out, ramps = [], {}
    for c in cases:
        if c.level in ramps or c.level not in models or c.study:
            continue
        ramps[c.level] = design_ramps(models[c.level].with_matrix(ps.matrix), loads=cfg.intrinsic_loads)
        out += intrinsic_cases(c, ramps[c.level])
    return out, ramps


def window_cases(cfg: RunConfig, ps) -> list[FECase]:
    """The window study's bundle load clamps (``window_study.duration_s`` long), if enabled."""
    if not cfg.window_study:
        return []
    base = bundle_cases(cfg, ps)[0]
    return [base.replace(label=f"window-{_label_load(p)}", study="window", vtu_dir=None,
                         protocol={"load_fraction": p, "duration_s": cfg.window_duration_s,
                                   "dt_max_s": cfg.window_dt_max_s})
            for p in cfg.window_loads]


def finished_cases(cases: list[FECase], store: CaseStore):
    """``(case, trace, JSON dict)`` of the finished, intact ``cases``. A damaged one (changed
    after the sweep checked it, or never recomputed) is left out with one warning line."""
    for c in cases:
        try:
            df, meta = store.load(c)
        except FileNotFoundError:
            continue
        except CaseDamaged as e:
            log.warning("case %s is damaged, left out of the analysis (rerun to recompute it): %s",
                        e.name, e.reason)
            continue
        yield c, df, meta


def window_traces(cases: list[FECase], store: CaseStore):
    """``([(load_fraction, DataFrame)], P_iso_kPa)`` of the finished window-study cases."""
    traces, P_iso = [], None
    for c, df, meta in finished_cases(cases, store):
        traces.append((c.protocol["load_fraction"], df))
        P_iso = float(meta["attrs"]["P_iso_kPa"])
    return traces, P_iso


# ----------------------------------------------------------------------------- extraction
def clamp_velocity(df: pd.DataFrame, P_iso: float, window: dict):
    """:func:`homogenize.extract.load_clamp_velocity` with the run's window; falls back to the
    trace's second half when the velocity never settles (short traces)."""
    try:
        return load_clamp_velocity(df, window or None, P0_kPa=P_iso)
    except TraceError as e:
        t_end = float(df["time_s"].max())
        w = {**(window or {}), "t_start_s": 0.5 * t_end, "min_points": min(10, max(3, len(df) // 3))}
        log.debug("velocity window fallback (second half): %s", e)
        return load_clamp_velocity(df, w, P0_kPa=P_iso)


def slack_recovery(df: pd.DataFrame, P_iso: float, threshold: float, what: str = "slack test"):
    """Recovery of a slack test, or None (logged) when the step did not take up the SE
    slack or the tension did not recover within the hold."""
    try:
        return slack_recovery_time(df, P_iso, threshold=threshold)
    except NoSlackError:
        log.info("%s: the step did not take up the SE slack (no drop below %g P0); left out of "
                 "the slack line", what, threshold)
    except TraceError as e:
        log.warning("%s: %s (increase fibre.slack_hold_s); left out of the slack line", what, e)
    return None


@dataclass
class FEResults:
    """What the analysis reads from the finished FE cases (:func:`fe_results`).

    ``fv_rows`` / ``slack_rows``: ``fv_points`` / ``slack`` rows (model ``fe``); ``intrinsic_rows``:
    the intrinsic ramps' points (``level``, ``model``, ``V_L0_per_s``, ``stress_kPa``,
    ``load_fraction``, and the ramp's design);
    ``traces[level]``: ``(load_fraction, DataFrame)`` of the load clamps; ``info[level]``:
    ``P_iso_kPa``, area, mesh size and, for the bundle, the FE area fractions by type.
    Empty for a run without FE (``--no-fe``).
    """

    fv_rows: list[dict] = field(default_factory=list)
    slack_rows: list[dict] = field(default_factory=list)
    intrinsic_rows: list[dict] = field(default_factory=list)
    traces: dict[str, list] = field(default_factory=dict)
    info: dict[str, dict] = field(default_factory=dict)


def _read_load_clamp(res: FEResults, case: FECase, df: pd.DataFrame, P_iso: float, cfg: RunConfig):
    p = case.protocol["load_fraction"]
    r = clamp_velocity(df, P_iso, cfg.clamp_window)
    res.fv_rows.append(fv_point_row(case.level, "fe", p, r, P_iso))
    res.traces.setdefault(case.level, []).append((p, df))


def _read_slack_test(res: FEResults, case: FECase, df: pd.DataFrame, P_iso: float, cfg: RunConfig):
    dL = case.protocol["dL_fraction"]
    r = slack_recovery(df, P_iso, cfg.slack_threshold, f"{case.level}/fe slack dL = {dL:g}")
    if r is not None:
        res.slack_rows.append(slack_row(case.level, "fe", dL, r, P_iso))


def _read_intrinsic_ramp(res: FEResults, case: FECase, df: pd.DataFrame, P_iso: float, cfg: RunConfig):
    try:
        pt = intrinsic_point(df, P_iso, case.protocol["V_L0_per_s"])
    except TraceError as e:
        log.warning("%s: %s; left out of the intrinsic curve", case.level, e)
        return
    pr = case.protocol
    res.intrinsic_rows.append({"level": case.level, "model": "fe", **pt, "design_load_fraction": pr["load_fraction"],
                               "start_length_L0": pr["start_length_L0"], "settle_s": pr["settle_s"],
                               "P_iso_kPa": P_iso})


#: case ``kind`` -> what :func:`fe_results` reads from a finished case of that kind
RESULT_READERS = {"load_clamp": _read_load_clamp, "slack_test": _read_slack_test,
                  "intrinsic_ramp": _read_intrinsic_ramp}


def fe_results(cases: list[FECase], store: CaseStore, cfg: RunConfig) -> FEResults:
    """fv_points / slack rows, traces and level info of the finished FE cases (not the
    window study's)."""
    res = FEResults()
    for c, df, meta in finished_cases([c for c in cases if not c.study], store):
        a = meta["attrs"]
        P_iso = float(a["P_iso_kPa"])
        res.info.setdefault(c.level, {"P_iso_kPa": P_iso, "area_um2": a.get("area_um2"),
                                      "n_elements": a.get("n_elements"), "n_nodes": a.get("n_nodes")})
        res.info[c.level].update({k: v for k, v in a.items() if k.startswith("area_fraction[")})
        RESULT_READERS[c.kind](res, c, df, P_iso, cfg)
    return res


def bundle_mesh_of(cfg: RunConfig, ps):
    """The FE bundle mesh (cheap: section + pixel mesh) and its section (the ``[region]`` of it)."""
    sec, mesh_kw = region_and_mesh(load_section(cfg, ps), cfg.region, cfg.bundle_mesh)
    return bundle_mesh(sec, **mesh_kw), sec


def validate_inputs(cfg: RunConfig, ps, fe: bool = True):
    """Everything that can fail before the long work: the section and its meshes."""
    try:
        bm, sec = bundle_mesh_of(cfg, ps)
    except MeshResolutionError as e:
        raise ConfigError(f"bundle.mesh: {e}") from None
    except SectionError as e:
        raise ConfigError(f"bundle section: {e}") from None
    if fe:
        try:
            cylinder_mesh(cfg.diameter_um, **cfg.fibre_mesh)
        except (ValueError, TypeError) as e:
            raise ConfigError(f"fibre.mesh: {e}") from None
    return bm, sec
