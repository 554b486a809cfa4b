"""The schemas of the project's result tables: columns, units, keys and tolerances.

Tables are CSV files, one per name, with the unit in every column name that has
one (``_kPa``, ``_L0_per_s``, ``_s``, ``_L0``, ``_fraction``: fraction of L0).
The schema of each table lives in :data:`SCHEMAS` and is written beside the
tables by :func:`write_schema` (``tables_schema.md`` and ``tables_schema.json``).

=============  =====================================  =====================================
table          key columns (identify a row)           content
=============  =====================================  =====================================
hill_params    level, model, fit_space, free_params   fitted hyperbola + power maximum
fv_points      level, model, load_fraction            one force-velocity point per run
crossval       level, model_a, model_b, quantity,     one quantity of two models side by side
               load_fraction                          (model_a is the reference)
slack          level, model, dL_fraction              one slack-test recovery per step size
slack_fit      level, model                           the slack line dL = SE ext. + V0 dt
=============  =====================================  =====================================

``level`` names the structural level (e.g. "fibre_fast", "fibre_slow",
"bundle"); ``model`` the model that produced the numbers, one of :data:`MODELS`
(``fe``, ``hill_input``, ``multi_hill``, ``multi_hill_matrix``, ``single_hill_eq``,
``surrogate``, ``surrogate_cv``, ``multi_hill_steady_dense``), each defined there and
in ``tables_schema.md``.

Writing and reading the tables: :mod:`homogenize.tables`; comparing two table
directories: :mod:`homogenize.comparison` (CLI ``python -m homogenize.compare``).

Examples
--------
>>> get_schema("slack_fit").keys
['level', 'model']
>>> key_text(0.30000000000000004), key_text("bundle")
('0.3', 'bundle')
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "ColumnSpec",
    "TableSchema",
    "SCHEMAS",
    "MODELS",
    "TableError",
    "get_schema",
    "key_text",
    "schema_markdown",
    "write_schema",
    "DEFAULT_RTOL",
    "DEFAULT_ATOL",
]

DEFAULT_RTOL = 1e-6
DEFAULT_ATOL = 1e-12
SCHEMA_MD = "tables_schema.md"
SCHEMA_JSON = "tables_schema.json"


class TableError(ValueError):
    """A table is unknown, lacks required columns, or has undocumented ones."""


@dataclass(frozen=True)
class ColumnSpec:
    """One documented column.

    ``kind``: "key" (identifies a row), "value" (numeric, compared within
    tolerance) or "label" (text, compared exactly). ``rtol``/``atol``: default
    comparison tolerance of the column (None: the comparison's default).
    """

    name: str
    description: str
    unit: str = ""
    kind: str = "value"
    required: bool = False
    rtol: float | None = None
    atol: float | None = None


@dataclass(frozen=True)
class TableSchema:
    name: str
    description: str
    columns: tuple[ColumnSpec, ...]

    @property
    def filename(self) -> str:
        return f"{self.name}.csv"

    @property
    def keys(self) -> list[str]:
        return [c.name for c in self.columns if c.kind == "key"]

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.columns]

    def column(self, name: str) -> ColumnSpec | None:
        for c in self.columns:
            if c.name == name:
                return c
        return None



def _k(name, desc, unit=""):
    return ColumnSpec(name=name, description=desc, unit=unit, kind="key", required=True)


def _v(name, desc, unit="", required=False, **tol):
    return ColumnSpec(name=name, description=desc, unit=unit, kind="value", required=required, **tol)


def _l(name, desc):
    return ColumnSpec(name=name, description=desc, unit="", kind="label", required=False)


_LEVEL = _k("level", "structural level, e.g. fibre_fast, fibre_slow, bundle")
_MODEL = _k("model", "model that produced the numbers: one of the names under 'Models'")

# key columns of the musculoskeletal tables
_TOOL = _k("tool", "opensim or mujoco")
_MUSCLE_MODEL = _k("muscle_model", "Thelen2003Muscle, DeGrooteFregly2016Muscle, Millard2012EquilibriumMuscle "
                   "(OpenSim) or muscle (MuJoCo)")
_MUSCLE = _k("muscle", "muscle name in the file: bundle, or a unit (fibre type)")

#: Every value of the ``model`` / ``model_a`` / ``model_b`` columns, defined.
MODELS: dict[str, str] = {
    "fe": "the 3D finite-element model (fullfem): a fibre cylinder or the bundle; rigid clamped ends "
          "unless fe.grips = 'free'",
    "hill_input": "the input Hill law(s) in steady state, solved directly (no time stepping): a "
                  "fibre's own law; for the bundle its fibre types in parallel with the FE mesh's "
                  "area fractions",
    "multi_hill": "the lumped multi-Hill model (one Hill unit per fibre type, in parallel) in the "
                  "time domain, same protocol and velocity window as the FE",
    "multi_hill_matrix": "multi_hill with the matrix's uniaxial stress in parallel: the exact 1D "
                         "counterpart of a homogeneously deforming 3D body (lateral-free grips)",
    "single_hill_eq": "one Hill unit with the level's fitted P0, Vmax, k_c and area-weighted other "
                      "parameters, time domain",
    "surrogate": "the exported surrogate: multi_hill_matrix calibrated to the FE load clamps "
                 "(calibration.csv), as written to surrogate_params.toml / surrogate_bundle.toml",
    "surrogate_cv": "the surrogate's held-out prediction: each load predicted by a calibration "
                    "made without that load",
    "multi_hill_steady_dense": "multi_hill's steady force-velocity curve at 40 loads (0.02-0.95 P0), "
                               "for the fit-sensitivity study",
}



# uncertainties and fit statistics reproduce less tightly than the values themselves
_UNC = {"rtol": 1e-3}


#: Vmax, k_c, their standard errors and the power maximum of a hyperbola fit (short tables)
_FIT_SUMMARY = (
    _v("Vmax_L0_per_s", "fitted maximum shortening velocity", "L0/s"),
    _v("Vmax_L0_per_s_se", "standard error of Vmax", "L0/s", **_UNC),
    _v("kc", "fitted Hill curvature", "1"),
    _v("kc_se", "standard error of kc", "1", **_UNC),
    _v("Vopt_L0_per_s", "velocity of maximum power of the fit", "L0/s"),
    _v("Pmax_norm", "maximum (P/P0) V of the fit", "L0/s"),
)


def _param_cols(base, unit, desc):
    return (
        _v(base, desc, unit, required=True),
        _v(f"{base}_se", f"standard error of {base}", unit, **_UNC),
        _v(f"{base}_ci_low", f"lower confidence limit of {base} (level conf_level)", unit, **_UNC),
        _v(f"{base}_ci_high", f"upper confidence limit of {base} (level conf_level)", unit,
           **_UNC),
    )


_HILL_COLUMNS = (
        _LEVEL, _MODEL,
        _k("fit_space", "residual space of the fit: stress (kPa) or velocity (L0/s)"),
        _k("free_params", "free parameters joined by '+', e.g. P0+Vmax+kc or Vmax+kc"),
        *_param_cols("P0_kPa", "kPa", "isometric stress of the hyperbola"),
        *_param_cols("Vmax_L0_per_s", "L0/s", "maximum shortening velocity"),
        *_param_cols("kc", "1", "Hill curvature k_c = P0/a"),
        _v("Vopt_L0_per_s", "velocity of maximum power, fitted curve: Vmax/(1+sqrt(1+kc))",
           "L0/s"),
        _v("Vopt_L0_per_s_se", "standard error of Vopt (delta method)", "L0/s", **_UNC),
        _v("Pmax_norm", "maximum of (P/P0) V over V, fitted curve: Vmax/(1+sqrt(1+kc))^2",
           "L0/s"),
        _v("Pmax_norm_se", "standard error of Pmax_norm (delta method)", "L0/s", **_UNC),
        _v("Popt_over_P0", "P/P0 at the power maximum: 1/(1+sqrt(1+kc))", "1"),
        _v("Vopt_data_L0_per_s", "velocity of maximum power from the data points (parabolic)",
           "L0/s"),
        _v("Pmax_norm_data", "maximum (P/P0) V from the data points, P0 = fitted P0", "L0/s"),
        _l("power_data_method", "parabolic, or edge when the data maximum is not bracketed"),
        _v("n_points", "number of fitted points", "1"),
        _v("n_free", "number of free parameters", "1"),
        _v("dof", "degrees of freedom n_points - n_free", "1"),
        _v("chi_square", "sum of squared (weighted) residuals, in kPa^2 (stress space) or "
           "(L0/s)^2 (velocity space)", "fit space units^2", **_UNC),
        _v("redchi", "chi_square / dof", "fit space units^2", **_UNC),
        _v("r_squared", "coefficient of determination in the fit space", "1"),
        _v("rmse", "root mean square residual", "kPa or L0/s", **_UNC),
        _v("conf_level", "probability of the confidence intervals", "1"),
        _l("ci_method", "conf_interval (lmfit profile), stderr_t (stderr x Student t) or none"),
        _v("weighted", "1 if weights were used, else 0", "1"),
        _v("success", "1 if the minimiser reported success, else 0", "1"),
)


SCHEMAS: dict[str, TableSchema] = {s.name: s for s in (
    TableSchema(name="hill_params", description="The protocol quantity: the Hill hyperbola P/P0 = (1 - V/Vmax)/"
                "(1 + kc V/Vmax) fitted to the load clamps' velocities over the run's window (fv_points: "
                "window_start_s-window_end_s, 20-50 ms in every preset) at the run's temperature, and its power "
                "maximum (homogenize.hill_fit.HillFit). For a musculoskeletal model use intrinsic_params",
                columns=_HILL_COLUMNS),
    TableSchema(name="intrinsic_params", description="The intrinsic quantity, what a whole-muscle model receives: "
                "the Hill hyperbola fitted to the steady force-velocity curve through L0 (intrinsic_points; "
                "surrogate.intrinsic), P0 fixed at the isometric stress at L0, least squares in velocity "
                "(fit_space velocity, free_params Vmax+kc); grips as the run's fe.grips",
                columns=_HILL_COLUMNS),
    TableSchema(name="intrinsic_points", description="The intrinsic curve's points: isovelocity ramps through L0 "
                "from the isometric state at start_length_L0 (a settling time settle_s before L0, scaled with "
                "the kinetics by the 1D model: surrogate.intrinsic), the tension read as the specimen passes "
                "L0", columns=(
        _LEVEL, _MODEL,
        _k("design_load_fraction", "load (of the isometric stress) whose steady velocity the ramp runs at, "
           "from the 1D model", "1"),
        _v("V_L0_per_s", "the ramp's shortening velocity", "L0/s", required=True),
        _v("stress_kPa", "tension as the specimen passes L0", "kPa", required=True),
        _v("load_fraction", "stress_kPa / P0_kPa", "1"),
        _v("P0_kPa", "isometric stress at L0 of the model", "kPa"),
        _v("start_length_L0", "length of the isometric state the ramp starts from", "L0"),
        _v("settle_s", "time from the ramp's start to L0", "s"),
    )),
    TableSchema(name="fv_points", description="Force-velocity points from load-clamp (or isovelocity) runs "
                "(homogenize.extract.LoadClampVelocity)", columns=(
        _LEVEL, _MODEL,
        _k("load_fraction", "nominal clamp load p = P/P0 of the run", "1"),
        _v("velocity_L0_per_s", "steady shortening velocity (> 0 shortening)", "L0/s",
           required=True),
        _v("velocity_se_L0_per_s", "standard error of the window's line-fit slope", "L0/s"),
        _v("stress_kPa", "mean stress in the velocity window", "kPa"),
        _v("P0_kPa", "isometric stress of the run (t < 0 phase)", "kPa"),
        _v("measured_load_fraction", "stress_kPa / P0_kPa", "1"),
        _v("stress_rel_std", "std / mean of the stress in the window", "1"),
        _v("r_squared", "R^2 of the linear fit of length vs time in the window", "1"),
        _v("drift_rel", "(V second half - V first half) / V in the window", "1"),
        _v("window_start_s", "start of the velocity window (after release)", "s"),
        _v("window_end_s", "end of the velocity window (after release)", "s"),
        _v("n_window_points", "samples in the window", "1"),
        _v("shortening_L0", "fibre shortening across the window", "L0"),
        _l("protocol", "load_clamp or isovelocity"),
        _l("window_end_reason", "budget, duration, t_end, trace_end or ramp_end"),
    )),
    TableSchema(name="crossval", description="One quantity of two models compared point by point; model_a is "
                "the reference (rel_error = (value_b - value_a) / |value_a|)", columns=(
        _LEVEL,
        _k("model_a", "reference model"),
        _k("model_b", "compared model"),
        _k("quantity", "compared column, e.g. velocity_L0_per_s (its unit applies to value_*)"),
        _k("load_fraction", "nominal clamp load p = P/P0", "1"),
        _v("value_a", "value of model_a", "unit of quantity", required=True),
        _v("value_b", "value of model_b", "unit of quantity", required=True),
        _v("abs_error", "value_b - value_a", "unit of quantity"),
        _v("rel_error", "(value_b - value_a) / |value_a|", "1"),
    )),
    TableSchema(name="calibration", description="Calibration of the exported surrogate (multi-Hill + matrix) to the "
                "FE load-clamp traces, one row per level, candidate parameter set and factor "
                "(homogenize.calibrate.select_calibration)", columns=(
        _LEVEL,
        _k("candidate", "calibration parameter set: vmax (one rmax factor per unit) or vmax+kc "
           "(rmax and k_c factors per unit)"),
        _k("parameter", "factor, e.g. vmax_scale[fast] (on rmax, so on Vmax) or kc_scale[slow]"),
        _v("value", "fitted factor", "1", required=True),
        _v("stderr", "standard error of the factor (lmfit covariance)", "1", **_UNC),
        _v("n_params", "free factors of the candidate", "1"),
        _v("rms_rel", "rms of the relative shortening residuals over all loads", "1", **_UNC),
        _v("max_abs_train_error", "largest |V_surrogate / V_fe - 1| over the loads, FE windows", "1",
           **_UNC),
        _v("max_abs_cv_error", "largest |V_heldout / V_fe - 1|, each load predicted by a calibration "
           "made without it", "1", **_UNC),
        _v("bic", "Bayesian information criterion of the fit (lmfit)", "1", **_UNC),
        _v("chosen", "1 for the candidate the exported surrogate uses, else 0", "1"),
    )),
    TableSchema(name="bundle_window_study", description="Hill fits of the bundle's load clamps per velocity window "
                "(homogenize.window_study.window_study): fixed windows and the window after the "
                "load-redistribution transient", columns=(
        _LEVEL, _MODEL,
        _k("window", "window label: '20-50 ms' ... or after_transient"),
        _v("window_start_s", "window start after the release", "s"),
        _v("window_end_s", "window end after the release", "s"),
        _v("P0_kPa", "fitted isometric stress", "kPa"),
        *_FIT_SUMMARY,
        _v("n_points", "fitted points (loads reaching the window's end, plus the isometric point)", "1"),
        _v("transient_end_max_s", "latest end of the load-redistribution transient over the loads "
           "(NaN: not over within a trace)", "s"),
        _l("note", "why a fit is missing"),
    )),
    TableSchema(name="fit_sensitivity", description="Hyperbola refits of the force-velocity points on load subsets "
                "and in both fit spaces, P0 fixed (homogenize.sensitivity.fit_sensitivity)", columns=(
        _LEVEL, _MODEL,
        _k("subset", "loads fitted: all, light (the lighter half) or heavy (the heavier half)"),
        _k("fit_space", "residual space of the fit: stress (kPa) or velocity (L0/s)"),
        _v("load_min", "lightest fitted load P/P0", "1"),
        _v("load_max", "heaviest fitted load P/P0", "1"),
        _v("n_points", "number of fitted points", "1"),
        _v("P0_kPa", "isometric stress (fixed)", "kPa"),
        *_FIT_SUMMARY,
        _l("error", "why a fit failed or ran to its k_c bound (empty: fine)"),
    )),
    TableSchema(name="musculoskeletal_fit", description="Fit of each OpenSim / MuJoCo muscle model to the surrogate "
                "bundle's steady curves (surrogate.musculoskeletal): errors of the numpy twin of the "
                "tool's curves, relative to the surrogate's isometric force at L0", columns=(
        _TOOL, _MUSCLE_MODEL, _MUSCLE,
        _k("curve", "force_length (activation 1), force_length_passive (activation 0.01), both over "
           "muscle-tendon lengths 0.6-1.4 L0; force_velocity (activation 1, L0, concentric)"),
        _v("max_abs_error", "largest |tool - surrogate| / isometric force at L0 on the curve", "1",
           required=True, **_UNC),
        _v("rms_error", "rms of (tool - surrogate) / isometric force at L0", "1", **_UNC),
    )),
    TableSchema(name="musculoskeletal_params", description="Parameters of each exported OpenSim / MuJoCo muscle: mapped "
                "from the three-element law or fitted to its steady curves (surrogate.musculoskeletal)", columns=(
        _TOOL, _MUSCLE_MODEL, _MUSCLE,
        _k("parameter", "the tool's property name (lengths as *_L0 in units of L0; the files hold m), "
           "or F0_N"),
        _v("value", "parameter value (lengths in L0, vmax in optimal fibre lengths per second, F0 in N)",
           "see parameter", required=True, rtol=1e-4),
        _l("how", "mapped (from the law's parameters) or fitted"),
    )),
    TableSchema(name="musculoskeletal_check", description="The written OpenSim / MuJoCo files evaluated in the tools "
                "themselves (surrogate.musculoskeletal.tool_check) against the surrogate bundle; written where the "
                "tools import", columns=(
        _TOOL, _MUSCLE_MODEL,
        _k("quantity", "force_length, force_length_passive, force_velocity (steady forces) or "
           "release_velocity (release at L0 against a constant load)"),
        _k("activation", "activation of the state", "1"),
        _k("velocity_L0_per_s", "shortening velocity of the state (NaN for releases)", "L0/s"),
        _k("length_L0", "muscle-tendon length of the state", "L0"),
        _v("surrogate_force_N", "surrogate force at the state (releases: the load)", "N"),
        _v("tool_force_N", "the tool's force at the state (releases: the load)", "N"),
        _v("rel_error", "forces: (tool - surrogate) / surrogate isometric force at L0; releases: "
           "(tool - surrogate) / surrogate velocity", "1", required=True, **_UNC),
        _v("surrogate_velocity_L0_per_s", "releases: the surrogate load clamp's shortening velocity "
           "in the window (20-50 ms)", "L0/s"),
        _v("tool_velocity_L0_per_s", "releases: the tool's shortening velocity in the same window", "L0/s"),
    )),
    TableSchema(name="muscle_composition", description="Human muscles' type I fibre proportions from published "
                "biopsy / autopsy data, one row per muscle (data/muscle_composition.csv; "
                "surrogate.musculoskeletal.composition): the input of the fibre-typed whole models", columns=(
        _k("muscle", "anatomical muscle name (e.g. vastus_lateralis)"),
        _l("model_names", "';'-separated names of the muscle in models, without the side suffix _r / _l"),
        _v("type_I_number_fraction", "fraction of type I fibres by number (the map is fed the area fraction "
           "n / (n + (1 - n) r), r = 1 for the shipped table)", "1", required=True),
        _v("surface_fraction", "type I number fraction at the surface, where the source separates it", "1"),
        _v("deep_fraction", "type I number fraction in the deep part, where the source separates it", "1"),
        _l("combine", "how surface and deep make type_I_number_fraction"),
        _l("source", "the publication the number comes from"),
        _l("read_in", "the text the number was read in (address, quoted words)"),
    )),
    TableSchema(name="changes", description="Every property a fibre-typed whole model changed, old and new, with "
                "the map inputs behind it; one '(unchanged)' row per muscle left as it was "
                "(surrogate.musculoskeletal.fibre_typing; written beside the fibre-typed model)", columns=(
        _k("muscle", "muscle (actuator) name in the model"),
        _k("muscle_class", "Thelen2003Muscle, Millard2012EquilibriumMuscle, DeGrooteFregly2016Muscle (OpenSim) "
           "or muscle (MuJoCo)"),
        _k("property", "property changed (ForceVelocityCurve.<name> for Millard's curve), or (unchanged)"),
        _v("old", "value in the original model (the tool's default where the file left it out)", "see property"),
        _v("new", "value written", "see property"),
        _l("table_muscles", "composition-table muscles the value comes from (';'-separated)"),
        _l("rule", "name (a table row) or group '<name>': mean of the members in the table"),
        _v("slow_area_fraction", "slow fibre area fraction fed to the map", "1"),
        _v("temperature_C", "temperature of the map", "C"),
        _v("activation", "activation of both fibre types in the map", "1"),
        _v("intrinsic_P0_kPa", "the map's intrinsic isometric stress (at L0)", "kPa"),
        _v("intrinsic_Vmax_L0_per_s", "the map's intrinsic unloaded shortening velocity (Hill fit of the steady "
           "curve through L0, surrogate.intrinsic; not the 20-50 ms window of the 12 C protocol)", "L0/s"),
        _v("intrinsic_kc", "the map's intrinsic Hill curvature (same fit)", "1"),
        _v("lopt_L0", "the tool twin's optimal length in bundle lengths (lambda_opt / (1 + k); MuJoCo 1)", "L0"),
        _l("note", "how the new value follows from the map"),
    )),
    TableSchema(name="model_check", description="OpenSim's steady force-velocity curve of every changed muscle of a "
                "fibre-typed model, and of the same muscle in the original, against the map's intrinsic hyperbola "
                "(surrogate.musculoskeletal.fibre_check)", columns=(
        _k("muscle", "muscle name in the model"),
        _k("muscle_class", "OpenSim muscle class"),
        _k("model_file", "fibre_typed or original"),
        _k("activation", "activation of the muscle and of both fibre types in the map", "1"),
        _v("slow_area_fraction", "slow fibre area fraction of the muscle", "1"),
        _v("temperature_C", "temperature of the map", "C"),
        _v("intrinsic_Vmax_L0_per_s", "the map's intrinsic Vmax at this activation", "L0/s"),
        _v("intrinsic_kc", "the map's intrinsic Hill curvature at this activation", "1"),
        _v("max_abs_error", "largest |OpenSim F(v)/F(0) - (1 - u)/(1 + kc u)| over u = 0-0.95 of the map's Vmax",
           "1", required=True, **_UNC),
        _v("rms_error", "rms of the same difference", "1", **_UNC),
        _v("n_points", "number of velocities", "1"),
    )),
    TableSchema(name="section_report", description="What the loading of a segmented section changed "
                "(fullfem.mesh.section_clean): one row per dropped or changed fibre; written for a "
                "section image (bundle.section_image), the header alone when nothing changed", columns=(
        _k("fibre_id", "fibre id in the segmentation (label image, or the boundary image's region number)"),
        _l("action", "dropped (removed from the bundle) or changed (its pixels changed)"),
        _l("reason", "what was done: speck below the area, cut by the image border, pieces removed, "
           "hole filled, gap closed; several joined by '; '"),
        _v("area_before_um2", "the fibre's area in the image as read", "um^2", required=True),
        _v("area_after_um2", "its area in the section (0 when dropped)", "um^2", required=True),
    )),
    TableSchema(name="slack", description="Slack-test recoveries (homogenize.extract.SlackRecovery)", columns=(
        _LEVEL, _MODEL,
        _k("dL_fraction", "nominal rapid shortening step dL / L0", "1"),
        _v("recovery_time_s", "time from the reference instant until stress > threshold", "s",
           required=True),
        _v("dL_measured_fraction", "measured step (length at t=0 minus hold length) / L0", "1"),
        _v("t_recovered_s", "time after release of the interpolated recovery crossing", "s"),
        _v("step_end_s", "end of the rapid shortening after release", "s"),
        _v("t_slack_s", "first time after release with stress below threshold", "s"),
        _v("threshold_kPa", "recovery threshold (threshold fraction x P0)", "kPa"),
        _v("P0_kPa", "isometric stress of the run", "kPa"),
        _l("reference", "step_end or release: instant recovery_time_s is measured from"),
    )),
    TableSchema(name="slack_fit", description="Slack line dL = SE_extension + V0 dt per level and model "
                "(homogenize.extract.SlackLineFit)", columns=(
        _LEVEL, _MODEL,
        _v("SE_extension_L0", "intercept: SE extension at P0", "L0", required=True),
        _v("SE_extension_L0_se", "standard error of the intercept", "L0"),
        _v("V0_L0_per_s", "slope: unloaded shortening velocity", "L0/s", required=True),
        _v("V0_L0_per_s_se", "standard error of the slope", "L0/s"),
        _v("r_squared", "R^2 of the line", "1"),
        _v("n_points", "number of steps in the fit", "1"),
        _v("residual_std_L0", "residual standard deviation", "L0"),
    )),
)}



def get_schema(name: str) -> TableSchema:
    """The schema of table ``name`` (:class:`TableError` if unknown)."""
    try:
        return SCHEMAS[name]
    except KeyError:
        raise TableError(f"unknown table {name!r}; known: {sorted(SCHEMAS)}") from None



def key_text(x) -> str:
    """Key text of a cell: numbers to 10 significant digits, text unchanged (how rows are
    matched by their key columns)."""
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, (int, float, np.integer, np.floating)):
        return "nan" if math.isnan(float(x)) else f"{float(x):.10g}"
    return str(x)



def schema_markdown() -> str:
    """The schemas as a Markdown document (written as ``tables_schema.md``)."""
    out = ["# Result tables", "",
           "CSV files, one per table; units are in the column names and listed below.",
           "Key columns identify a row (used to match rows when comparing tables).",
           f"Values compare within |new - ref| <= atol + rtol |ref|; default rtol = "
           f"{DEFAULT_RTOL:g}, atol = {DEFAULT_ATOL:g} unless the column lists its own.",
           "Numbers are written with 10 significant digits.", "",
           "## Models", "", "Values of the columns model, model_a and model_b:", "",
           "| model | what it is |", "|---|---|",
           *(f"| {m} | {d} |" for m, d in MODELS.items()), ""]
    for s in SCHEMAS.values():
        out += [f"## {s.filename}", "", s.description, "",
                "| column | kind | unit | description | default tolerance |",
                "|---|---|---|---|---|"]
        for c in s.columns:
            kind = c.kind + (", required" if c.required and c.kind != "key" else "")
            tol = " ".join(f"{n}={v:g}" for n, v in (("rtol", c.rtol), ("atol", c.atol))
                           if v is not None)
            out.append(f"| {c.name} | {kind} | {c.unit} | {c.description} | {tol} |")
        out.append("")
    return "\n".join(out)


def write_schema(directory) -> tuple[Path, Path]:
    """Write ``tables_schema.md`` and ``tables_schema.json`` into ``directory``."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    md, js = d / SCHEMA_MD, d / SCHEMA_JSON
    md.write_text(schema_markdown() + "\n")
    doc = {s.name: {"file": s.filename, "description": s.description, "keys": s.keys,
                    "columns": [asdict(c) for c in s.columns]} for s in SCHEMAS.values()}
    js.write_text(json.dumps(doc, indent=2) + "\n")
    return md, js

