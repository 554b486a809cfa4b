"""Run configuration: presets, TOML overrides, strict validation.

A run is described by a :class:`RunConfig`, built from a preset (``quick`` or
``paper``) and optionally a TOML file overriding some of its values. Every value
is validated before any long work starts; a violation raises :class:`ConfigError`
with a one-line message naming the key, the value and the rule.

Config file (all keys optional; relative paths are relative to the file)::

    preset = "quick"                 # base preset (the --preset option wins if given)
    params_file = "my_params.toml"   # fibre parameters (format of data/fibre_params.toml)

    [fibre]
    types = ["fast", "slow"]         # fibre types of the parameter file to simulate
    diameter_um = 80.0
    mesh = "coarse"                  # fullfem.mesh.cylinder.CYLINDER_PRESETS name, or
                                     # {n_core = 2, n_ring = 1, n_axial = 4}
    loads = [0.1, 0.3, 0.5, 0.7, 0.9]   # load-clamp loads, fractions of P_iso in (0, 1)
    clamp_duration_s = 0.05
    clamp_dt_max_s = 0.002           # largest FE time step of a load clamp
    slack_dL = [0.09, 0.11, 0.13]    # slack-test steps, fractions of L0 in (0, 1)
    slack_hold_s = {fast = 0.1, slow = 0.25}   # or one number for all types
    slack_ramp_s = 0.001

    [bundle]
    mesh = {mesh_pixel_um = 10.0, n_axial = 2}  # or a BUNDLE_PRESETS name
    loads = [0.1, 0.3, 0.5, 0.7, 0.9]
    clamp_duration_s = 0.05
    clamp_dt_max_s = 0.002
    section_image = "labels.png"     # segmented section (default: shipped synthetic one)
    section_table = "fibres.csv"
    section_pixel_um = 0.5           # default: the table's '# pixel_size_um' comment, then TIFF tags
    section_kind = "labels"          # or "boundaries": binary lines between fibres (MyoSAT, SMASH)
    section_gaps = "ecm"             # background between fibres: "ecm" (matrix-only extracellular
                                     # matrix) or "close" (to the nearest fibre: bonded fibres)
    section_gap_width_um = 4.0       # widest gap bridged into the bundle (wider: outside)
    section_border_fibres = "drop"   # or "keep" the fibres cut by the image border
    section_min_fibre_area_um2 = 20.0  # specks below this area are removed
    section_stain_image = "mhc1.tif" # co-registered stain typing the fibres when no section_table
    section_stain_threshold = 900.0  # mean intensity >= it: the stained type (default: Otsu's)
    section_stain_types = ["slow", "fast"]  # (stained type, other type), e.g. MHC I: slow
    ecm_shear_factor = 1.0           # ECM matrix's shear / the shipped matrix's (1: the shipped matrix)

    slow_area_fraction = 0.25        # a seeded synthetic section of this composition instead of
                                     # the shipped one (fullfem.mesh.section.synthetic_section)
    arrangement = "intermingled"     # or "clustered" (with slow_area_fraction or area_scale)
    interface_shear_factor = 1.0     # endomysium layer's shear / the matrix's (1: perfect bonding)

    [region]                         # the part of the section to mesh (fullfem.mesh.region)
    centre_um = [250.0, 240.0]       # x, y in the section's coordinates (default: the fibres' centroid)
    radius_um = 120.0                # keep the whole fibres within this distance of the centre
    n_fibres = 37                    # of those, this many picked compactly around the centre
    mesh_pixel_per_fibre_diameter = 0.24   # bundle mesh pixel = this x the median fibre diameter
                                     # (replaces bundle.mesh's mesh_pixel_um)
    synthetic_fibres = 169           # the seeded synthetic section has this many fibres (a centred
                                     # hexagonal number; default 19, the shipped section's count)

    [physiology]                     # docs/guide/studies.md (applied to FE and surrogate alike)
    temperature_C = 12.0             # Q10 scaling of rmax and P0 (data/temperature.toml; --temperature)
    P0_scale = {fast = 0.7}          # weakness: P0 of a fibre type times the factor
    area_scale = {fast = 0.7}        # atrophy: that type's area in the synthetic section
    activation = {fast = 0.5}        # held activation per fibre type (types not named: 1,
                                     # maximal) in every FE protocol and the surrogate

    [fe]
    fibre_stretch = "full"           # fibre stretch of the 3D law: "full" |F n0| (docs/theory.md section 3)
                                     # or "isochoric" sqrt(n0.C~n0) (for comparison)
    grips = "clamped"                # end sections: "clamped" (the source: rigid, laterally
                                     # fixed) or "free" (lateral motion free: homogeneous body)

    [window_study]                   # bundle_window_study.csv: Hill fits per velocity window
    enabled = true                   # quick: true; paper: false (preset paper_window: true)
    duration_s = 0.3                 # its own bundle load clamps, long enough for the slow
    dt_max_s = 0.002                 # fibres to unload (docs/theory.md section 5)
    loads = [0.1, 0.25, 0.4]         # default: the bundle loads
    windows = [[0.02, 0.05], [0.05, 0.1], [0.1, 0.2], [0.2, 0.3]]   # s after the release

    [intrinsic]                      # intrinsic_points.csv, intrinsic_params.csv: the curve a
    enabled = true                   # whole-muscle model receives (surrogate.intrinsic: ramps
                                     # through L0, scaled with the kinetics); quick: true; paper:
                                     # false (the source bundle's ramps cost ~20x the preset)
    loads = [0.05, 0.1, 0.2, 0.4, 0.6, 0.8]  # loads (of P_iso) whose steady velocities it samples

    [analysis]
    surrogate_dt_s = 1e-4            # time step of the lumped surrogate's protocols
    clamp_window = {t_start_s = 0.02, t_end_s = 0.05}   # homogenize.LoadClampWindow fields
                                     # (presets: 20-50 ms, no shortening budget; a table
                                     # given here replaces the preset's window)
    slack_threshold = 0.01           # recovery threshold, fraction of P0

    [output]
    vtu = true                       # VTU series of the middle-load clamps
    figures = true
    musculoskeletal = true           # opensim/*.osim, mujoco/bundle.xml, musculoskeletal_fit.csv
                                     # (+ musculoskeletal_check.csv where opensim/mujoco import)
    musculoskeletal_per_unit = false # also one muscle per fibre type (unit) in those files
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from surrogate.params import ParameterError, read_toml

__all__ = ["ConfigError", "PRESETS", "RunConfig", "load_config", "sha256_file", "check_out_dir"]


class ConfigError(ValueError):
    """The run configuration or an input file is invalid (one-line message)."""


_QUICK_LOADS = [0.1, 0.25, 0.4, 0.55, 0.7, 0.85]
_WINDOWS = [[0.02, 0.05], [0.05, 0.1], [0.1, 0.2], [0.2, 0.3]]
# velocity window of the headline tables: 20-50 ms after the release for every level and load
# (the window study's first window; docs/guide/pipeline.md "Velocity window")
_HEADLINE_WINDOW = {"t_start_s": 0.02, "t_end_s": 0.05, "shortening_budget_L0": None}
_REGION = {"centre_um": None, "radius_um": None, "n_fibres": None, "mesh_pixel_per_fibre_diameter": None,
           "synthetic_fibres": 19}
_PAPER_LOADS = [0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95]
# loads of a run's intrinsic curve (surrogate.intrinsic): six of the maps' ten, over the same range
_INTRINSIC_LOADS = (0.05, 0.1, 0.2, 0.4, 0.6, 0.8)

#: the [bundle] keys of a segmented section's cleaning and typing (fullfem.mesh.section.load_section)
_SECTION_DEFAULTS = {"section_kind": "labels", "section_gaps": "ecm", "section_gap_width_um": 4.0,
                     "section_border_fibres": "drop", "section_min_fibre_area_um2": 20.0,
                     "section_stain_image": None, "section_stain_threshold": None,
                     "section_stain_types": ["slow", "fast"], "ecm_shear_factor": 1.0}

PRESETS: dict[str, dict] = {
    "quick": {
        "params_file": None,
        "fibre": {"types": ["fast", "slow"], "diameter_um": 80.0, "mesh": "coarse",
                  "loads": _QUICK_LOADS, "clamp_duration_s": 0.05, "clamp_dt_max_s": 2e-3,
                  "slack_dL": [0.09, 0.11, 0.13], "slack_hold_s": {"fast": 0.1, "slow": 0.25},
                  "slack_ramp_s": 1e-3},
        "bundle": {"mesh": {"mesh_pixel_um": 10.0, "n_axial": 2}, "loads": _QUICK_LOADS,
                   "clamp_duration_s": 0.05, "clamp_dt_max_s": 2e-3, "section_image": None,
                   "section_table": None, "section_pixel_um": None,
                   "slow_area_fraction": None, "arrangement": "intermingled", "interface_shear_factor": 1.0,
                   **_SECTION_DEFAULTS},
        "fe": {"fibre_stretch": "full", "grips": "clamped"},
        "window_study": {"enabled": True, "duration_s": 0.3, "dt_max_s": 2e-3, "loads": None,
                         "windows": _WINDOWS},
        "intrinsic": {"enabled": True, "loads": list(_INTRINSIC_LOADS)},
        "analysis": {"surrogate_dt_s": 1e-4, "clamp_window": _HEADLINE_WINDOW, "slack_threshold": 0.01},
        "output": {"vtu": True, "figures": True, "musculoskeletal": True, "musculoskeletal_per_unit": False},
        "physiology": {"temperature_C": 12.0, "P0_scale": {}, "area_scale": {}, "activation": {}},
        "region": dict(_REGION),
    },
    "paper": {
        "params_file": None,
        "fibre": {"types": ["fast", "slow"], "diameter_um": 80.0, "mesh": "source",
                  "loads": _PAPER_LOADS, "clamp_duration_s": 0.05, "clamp_dt_max_s": 2e-3,
                  "slack_dL": [0.07, 0.09, 0.11, 0.13, 0.15],
                  "slack_hold_s": {"fast": 0.15, "slow": 0.4}, "slack_ramp_s": 1e-3},
        "bundle": {"mesh": "source", "loads": _PAPER_LOADS, "clamp_duration_s": 0.05,
                   "clamp_dt_max_s": 2e-3, "section_image": None, "section_table": None,
                   "section_pixel_um": None,
                   "slow_area_fraction": None, "arrangement": "intermingled", "interface_shear_factor": 1.0,
                   **_SECTION_DEFAULTS},
        "fe": {"fibre_stretch": "full", "grips": "clamped"},
        "window_study": {"enabled": False, "duration_s": 0.3, "dt_max_s": 1e-3, "loads": None,
                         "windows": _WINDOWS},
        "intrinsic": {"enabled": False, "loads": list(_INTRINSIC_LOADS)},
        "analysis": {"surrogate_dt_s": 5e-5, "clamp_window": _HEADLINE_WINDOW, "slack_threshold": 0.01},
        "output": {"vtu": True, "figures": True, "musculoskeletal": True, "musculoskeletal_per_unit": False},
        "physiology": {"temperature_C": 12.0, "P0_scale": {}, "area_scale": {}, "activation": {}},
        "region": dict(_REGION),
    },
}
# the paper preset with the window study (its 0.3 s source-resolution bundle clamps cost more
# than the rest of the paper preset; kept apart so both times stay measurable)
PRESETS["paper_window"] = copy.deepcopy(PRESETS["paper"])
PRESETS["paper_window"]["window_study"]["enabled"] = True
for _level in ("fibre", "bundle"):      # paper_window keeps the long clamps and calibrates on them
    PRESETS["paper_window"][_level].update(clamp_duration_s=0.1, clamp_dt_max_s=1e-3)

#: How each preset's resolution was chosen (written to the manifest as ``resolution.rule``).
#: docs/theory.md section 8: a preset's clamps end with the headline window (0.05 s) and its time step is
#: the coarsest that moves no headline quantity (P0, Vmax, k_c, Vopt, Pmax of fast, slow and
#: bundle) by more than 0.2 % against half the step, measured by
#: ``benchmarks/time_step_convergence.py``: for the paper preset 4 ms against 2 ms moved them by
#: up to 0.34 % (bundle Pmax), 2 ms against 1 ms by up to 0.10 % (bundle Pmax), so 2 ms.
RESOLUTION_RULES = {
    "quick": "coarse meshes, 2 ms steps, 0.05 s clamps: a smoke-test resolution, not converged",
    "paper": ("docs/theory.md section 8: clamps end with the headline window (0.05 s); 2 ms steps, the coarsest that "
              "moves no headline quantity by more than 0.2 % against half the step (4 ms: 0.34 %, "
              "2 ms: 0.10 %, benchmarks/time_step_convergence.py); source meshes (within 0.2 % "
              "fibre, 0.05 % bundle of the next finer)"),
    "paper_window": ("the paper preset's meshes with 0.1 s clamps and 1 ms steps, calibrated on "
                     "them, plus the window study's 0.3 s clamps (docs/theory.md section 8: the long windows)"),
}

_SECTIONS = {"fibre", "bundle", "fe", "window_study", "intrinsic", "analysis", "output", "physiology", "region"}
_TOP = {"preset", "params_file"} | _SECTIONS


# ----------------------------------------------------------------------------- helpers
def sha256_file(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _where(section: str | None, key: str) -> str:
    return f"{section}.{key}" if section else key


def _num(where: str, v, *, positive=True, integer=False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"config: '{where}' = {v!r} must be a number")
    if integer and not (isinstance(v, int) or float(v).is_integer()):
        raise ConfigError(f"config: '{where}' = {v!r} must be an integer")
    if not math.isfinite(v):
        raise ConfigError(f"config: '{where}' = {v!r} must be finite")
    if positive and not v > 0:
        raise ConfigError(f"config: '{where}' = {v!r} must be > 0")
    return int(v) if integer else float(v)


def _fractions(where: str, v, min_len: int) -> list[float]:
    if not isinstance(v, list) or not v:
        raise ConfigError(f"config: '{where}' = {v!r} must be a non-empty list of numbers")
    out = []
    for i, x in enumerate(v):
        x = _num(f"{where}[{i}]", x, positive=False)
        if not 0.0 < x < 1.0:
            raise ConfigError(f"config: '{where}[{i}]' = {x!r} must lie in the open interval (0, 1)")
        out.append(x)
    if len(set(out)) != len(out):
        raise ConfigError(f"config: '{where}' = {v!r} has repeated values")
    if len(out) < min_len:
        raise ConfigError(f"config: '{where}' needs at least {min_len} values, got {len(out)}")
    return sorted(out)


def _path(where: str, v, base: Path) -> Path | None:
    if v is None:
        return None
    if not isinstance(v, str) or not v:
        raise ConfigError(f"config: '{where}' = {v!r} must be a file path (string)")
    p = Path(v).expanduser()
    if not p.is_absolute():
        p = base / p
    if not p.is_file():
        raise ConfigError(f"config: '{where}': file not found: {p}")
    return p.resolve()


def _check_keys(where: str, table, allowed) -> None:
    if not isinstance(table, dict):
        raise ConfigError(f"config: '{where}' must be a table, got {table!r}")
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ConfigError(f"config: unknown key(s) {unknown} in {where or 'top level'}; "
                          f"allowed: {sorted(allowed)}")


def _merge(base: dict, over: dict, where: str = "") -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        w = _where(where, k) if where else k
        if k in _SECTIONS and not where:
            _check_keys(w, v, base[k])
            out[k] = _merge(base[k], v, k)
        else:
            out[k] = copy.deepcopy(v)
    return out


# ----------------------------------------------------------------------------- config
@dataclass(frozen=True)
class RunConfig:
    """A validated run configuration (see the module docstring for the keys)."""

    preset: str
    params_file: Path
    fibre_types: tuple
    diameter_um: float
    fibre_mesh_name: str
    fibre_mesh: dict
    fibre_loads: tuple
    fibre_clamp_duration_s: float
    fibre_clamp_dt_max_s: float
    slack_dL: tuple
    slack_hold_s: dict
    slack_ramp_s: float
    bundle_mesh_name: str
    bundle_mesh: dict
    bundle_loads: tuple
    bundle_clamp_duration_s: float
    bundle_clamp_dt_max_s: float
    section_image: Path | None
    section_table: Path | None
    section_pixel_um: float | None
    fibre_stretch: str
    grips: str
    window_study: bool
    window_duration_s: float
    window_dt_max_s: float
    window_loads: tuple
    windows: tuple
    intrinsic: bool
    intrinsic_loads: tuple
    surrogate_dt_s: float
    clamp_window: dict
    slack_threshold: float
    vtu: bool
    figures: bool
    musculoskeletal: bool = True
    musculoskeletal_per_unit: bool = False
    temperature_C: float = 12.0
    P0_scale: dict = field(default_factory=dict)
    area_scale: dict = field(default_factory=dict)
    slow_area_fraction: float | None = None
    arrangement: str = "intermingled"
    interface_shear_factor: float = 1.0
    section_options: dict = field(default_factory=dict)
    section_stain_image: Path | None = None
    ecm_shear_factor: float = 1.0
    activation: dict = field(default_factory=dict)
    region: dict = field(default_factory=dict)
    config_file: Path | None = None
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    def activation_of(self, fibre_type: str) -> float:
        """Held activation of ``fibre_type`` (``physiology.activation``; 1 if not named)."""
        return float(self.activation.get(fibre_type, 1.0))

    @property
    def synthetic_composition(self) -> dict | None:
        """The synthetic section's recipe when the run asks for one other than the shipped."""
        n = self.region.get("synthetic_fibres", 19)
        if self.section_image is not None or (self.slow_area_fraction is None and not self.area_scale
                                              and self.arrangement == "intermingled" and n == 19):
            return None
        out = {"slow_area_fraction": self.slow_area_fraction, "arrangement": self.arrangement,
               "area_scale": dict(self.area_scale)}
        if n != 19:                        # absent at 19: the case keys of earlier runs stay valid
            out["n_fibres"] = n
        return out

    def inputs(self) -> dict:
        """Input files with their sha256 (for the manifest)."""
        files = {"params_file": self.params_file, "config_file": self.config_file,
                 "section_image": self.section_image, "section_table": self.section_table,
                 "section_stain_image": self.section_stain_image}
        if self.section_image is None:
            from fullfem.mesh.section import SYNTHETIC_LABELS_FILE, SYNTHETIC_TABLE_FILE
            files["section_image"], files["section_table"] = SYNTHETIC_LABELS_FILE, SYNTHETIC_TABLE_FILE
        return {k: {"path": str(p), "sha256": sha256_file(p)} for k, p in files.items() if p is not None}

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("raw")
        return {k: (str(v) if isinstance(v, Path) else list(v) if isinstance(v, tuple) else v)
                for k, v in d.items()}


def _type_factors(where: str, v, ps, positive: bool = True) -> dict:
    if not isinstance(v, dict):
        raise ConfigError(f"config: '{where}' = {v!r} must be a table fibre type -> factor")
    out = {}
    for t, x in v.items():
        if t not in ps.fibres:
            raise ConfigError(f"config: '{where}' names fibre type {t!r}, not in the parameter file "
                              f"(types: {sorted(ps.fibres)})")
        out[t] = _num(f"{where}.{t}", x, positive=positive)
    return out


def _physiology(ph: dict, b: dict, ps, img, temperature_C) -> dict:
    """The [physiology] and the bundle's composition keys, validated (RunConfig fields)."""
    from surrogate.temperature import at_temperature
    T = ph["temperature_C"] if temperature_C is None else temperature_C
    where = "--temperature" if temperature_C is not None else "physiology.temperature_C"
    T = _num(where, T, positive=False)
    try:
        at_temperature(ps, T)
    except ParameterError as e:
        raise ConfigError(f"{where}: {e}") from None
    out = {"temperature_C": T, "P0_scale": _type_factors("physiology.P0_scale", ph["P0_scale"], ps),
           "area_scale": _type_factors("physiology.area_scale", ph["area_scale"], ps),
           "activation": _type_factors("physiology.activation", ph["activation"], ps, positive=False)}
    for t, a in out["activation"].items():
        if not 0.0 <= a <= 1.0:
            raise ConfigError(f"config: 'physiology.activation.{t}' = {a!r} must lie in [0, 1]")
    s = b["slow_area_fraction"]
    if s is not None:
        s = _num("bundle.slow_area_fraction", s, positive=False)
        if not 0.0 <= s <= 1.0:
            raise ConfigError(f"config: 'bundle.slow_area_fraction' = {s!r} must lie in [0, 1]")
    arr = b["arrangement"]
    if arr not in ("intermingled", "clustered"):
        raise ConfigError(f"config: 'bundle.arrangement' = {arr!r} must be 'intermingled' or 'clustered'")
    if img is not None and (s is not None or arr != "intermingled" or out["area_scale"]):
        raise ConfigError("config: 'bundle.slow_area_fraction', 'bundle.arrangement' and 'physiology.area_scale' "
                          "make a synthetic section: they cannot go with 'bundle.section_image'")
    out.update(slow_area_fraction=s, arrangement=arr,
               interface_shear_factor=_num("bundle.interface_shear_factor", b["interface_shear_factor"]))
    return out


def _region(r: dict, img) -> dict:
    """The [region] block, validated: only the keys given (empty: the whole section)."""
    out = {}
    c = r["centre_um"]
    if c is not None:
        if not (isinstance(c, list) and len(c) == 2):
            raise ConfigError(f"config: 'region.centre_um' = {c!r} must be [x, y] in um")
        out["centre_um"] = [_num(f"region.centre_um[{i}]", v, positive=False) for i, v in enumerate(c)]
    for k in ("radius_um", "mesh_pixel_per_fibre_diameter"):
        if r[k] is not None:
            out[k] = _num(f"region.{k}", r[k])
    if r["n_fibres"] is not None:
        out["n_fibres"] = _num("region.n_fibres", r["n_fibres"], integer=True)
    if "centre_um" in out and "radius_um" not in out and "n_fibres" not in out:
        raise ConfigError("config: 'region.centre_um' needs 'region.radius_um' or 'region.n_fibres'")
    n = _num("region.synthetic_fibres", r["synthetic_fibres"], integer=True)
    if n != 19:
        from fullfem.mesh.synthetic_section import hex_ring_count
        try:
            hex_ring_count(n)
        except ValueError as e:
            raise ConfigError(f"config: 'region.synthetic_fibres': {e}") from None
        if img is not None:
            raise ConfigError("config: 'region.synthetic_fibres' makes a synthetic section: it cannot go with "
                              "'bundle.section_image'")
        out["synthetic_fibres"] = n
    return out


def _section_options(b: dict, ps) -> dict:
    """The [bundle] section_* keys as :func:`fullfem.mesh.section.load_section` keywords."""
    from fullfem.mesh.section import BORDER_FIBRE_MODES, GAP_MODES, IMAGE_KINDS
    for key, allowed in (("section_kind", IMAGE_KINDS), ("section_gaps", GAP_MODES),
                         ("section_border_fibres", BORDER_FIBRE_MODES)):
        if b[key] not in allowed:
            raise ConfigError(f"config: 'bundle.{key}' = {b[key]!r} must be one of {list(allowed)}")
    types = b["section_stain_types"]
    if not (isinstance(types, list) and len(types) == 2 and all(isinstance(t, str) for t in types)
            and types[0] != types[1]):
        raise ConfigError(f"config: 'bundle.section_stain_types' = {types!r} must be two different type names"
                          " [stained, other]")
    unknown = [t for t in types if t not in ps.fibres]
    if unknown:
        raise ConfigError(f"config: 'bundle.section_stain_types' names unknown fibre type(s) {unknown};"
                          f" known: {sorted(ps.fibres)}")
    thr = b["section_stain_threshold"]
    for key in ("section_gap_width_um", "section_min_fibre_area_um2"):
        v = _num(f"bundle.{key}", b[key], positive=False)
        if v < 0:
            raise ConfigError(f"config: 'bundle.{key}' = {v!r} must be >= 0")
    return {"image_kind": b["section_kind"], "gaps": b["section_gaps"],
            "gap_width_um": _num("bundle.section_gap_width_um", b["section_gap_width_um"], positive=False),
            "border_fibres": b["section_border_fibres"],
            "min_fibre_area_um2": _num("bundle.section_min_fibre_area_um2", b["section_min_fibre_area_um2"],
                                       positive=False),
            "stain_threshold": None if thr is None else _num("bundle.section_stain_threshold", thr, positive=False),
            "stain_types": tuple(types)}


def _mesh(where: str, v, presets: dict, fields: dict) -> tuple[str, dict]:
    if isinstance(v, str):
        if v not in presets:
            raise ConfigError(f"config: '{where}' = {v!r} is not a mesh preset; known: {sorted(presets)}")
        return v, dict(presets[v])
    if isinstance(v, dict):
        _check_keys(where, v, fields)
        missing = sorted(k for k, req in fields.items() if req and k not in v)
        if missing:
            raise ConfigError(f"config: '{where}' lacks key(s) {missing}")
        out = {}
        for k, x in v.items():
            integer = k in ("n_core", "n_ring", "n_axial", "smooth_iterations")
            out[k] = _num(f"{where}.{k}", x, integer=integer, positive=(k != "smooth_iterations"))
            if k == "smooth_iterations" and out[k] < 0:
                raise ConfigError(f"config: '{where}.{k}' = {x!r} must be >= 0")
        return "custom", out
    raise ConfigError(f"config: '{where}' = {v!r} must be a preset name or a table")


def load_config(preset: str | None = None, config_file=None, params_file=None,
                temperature_C: float | None = None, overrides: Mapping | None = None) -> RunConfig:
    """Validated :class:`RunConfig` from a preset, a TOML file and a parameter-file override
    (and ``temperature_C``, the ``--temperature`` option, over ``physiology.temperature_C``).

    ``overrides``: the content of a config file as a dict, instead of ``config_file`` (relative
    paths in it are relative to the working directory)."""
    from fullfem.mesh.bundle import BUNDLE_PRESETS
    from fullfem.mesh.cylinder import CYLINDER_PRESETS
    from homogenize.extract import LoadClampWindow

    doc: dict[str, Any] = {}
    base = Path.cwd()
    cfile = None
    if overrides is not None:
        if config_file is not None:
            raise ConfigError("load_config: give a config file or overrides, not both")
        doc = copy.deepcopy(dict(overrides))
        _check_keys("", doc, _TOP)
    if config_file is not None:
        cfile = Path(config_file).expanduser()
        if not cfile.is_file():
            raise ConfigError(f"config file not found: {cfile}")
        try:
            doc = read_toml(cfile, "config file")
        except ParameterError as e:
            raise ConfigError(str(e)) from None
        cfile = cfile.resolve()
        base = cfile.parent
        _check_keys("", doc, _TOP)
    name = preset or doc.get("preset", "quick")
    if not isinstance(name, str) or name not in PRESETS:
        raise ConfigError(f"config: 'preset' = {name!r} is not a preset; known: {sorted(PRESETS)}")
    raw = _merge(PRESETS[name], {k: v for k, v in doc.items() if k != "preset"})
    f, b, a, o, fe, ws = (raw["fibre"], raw["bundle"], raw["analysis"], raw["output"], raw["fe"],
                          raw["window_study"])

    pf = params_file if params_file is not None else raw["params_file"]
    if pf is None:
        from surrogate.params import DEFAULT_PARAMS_FILE
        pfile = DEFAULT_PARAMS_FILE
    elif params_file is not None:
        pfile = Path(params_file).expanduser()
        if not pfile.is_file():
            raise ConfigError(f"--params: file not found: {pfile}")
        pfile = pfile.resolve()
    else:
        pfile = _path("params_file", pf, base)
    from surrogate import load_parameter_set
    try:
        ps = load_parameter_set(pfile)
    except ParameterError as e:
        raise ConfigError(f"--params / params_file: {e}") from None

    types = f["types"]
    if not (isinstance(types, list) and types and all(isinstance(t, str) for t in types)):
        raise ConfigError(f"config: 'fibre.types' = {types!r} must be a non-empty list of type names")
    for t in types:
        if t not in ps.fibres:
            raise ConfigError(f"config: 'fibre.types': type {t!r} is not in {pfile} "
                              f"(known: {sorted(ps.fibres)})")
    hold = f["slack_hold_s"]
    if isinstance(hold, dict):
        _check_keys("fibre.slack_hold_s", hold, types)
        missing = [t for t in types if t not in hold]
        if missing:
            raise ConfigError(f"config: 'fibre.slack_hold_s' lacks fibre type(s) {missing}")
        hold = {t: _num(f"fibre.slack_hold_s.{t}", hold[t]) for t in types}
    else:
        h = _num("fibre.slack_hold_s", hold)
        hold = {t: h for t in types}

    fm_name, fm = _mesh("fibre.mesh", f["mesh"], CYLINDER_PRESETS,
                        {"n_core": True, "n_ring": True, "n_axial": True})
    bm_name, bm = _mesh("bundle.mesh", b["mesh"], BUNDLE_PRESETS,
                        {"mesh_pixel_um": True, "n_axial": True, "smooth_iterations": False})
    img = _path("bundle.section_image", b["section_image"], base)
    tab = _path("bundle.section_table", b["section_table"], base)
    stain = _path("bundle.section_stain_image", b["section_stain_image"], base)
    if img is None and (tab is not None or stain is not None):
        raise ConfigError("config: 'bundle.section_table' and 'bundle.section_stain_image' need 'bundle.section_image'")
    if img is not None and tab is None and stain is None:
        raise ConfigError("config: 'bundle.section_image' needs 'bundle.section_table' (fibre_id,fibre_type)"
                          " or 'bundle.section_stain_image' to type the fibres")
    px = b["section_pixel_um"]
    px = None if px is None else _num("bundle.section_pixel_um", px)
    if px is not None and img is None:
        raise ConfigError("config: 'bundle.section_pixel_um' needs 'bundle.section_image'")
    section_options = _section_options(b, ps)
    phys = _physiology(raw["physiology"], b, ps, img, temperature_C)

    from fullfem.fe.material import FIBRE_STRETCH
    if fe["fibre_stretch"] not in FIBRE_STRETCH:
        raise ConfigError(f"config: 'fe.fibre_stretch' = {fe['fibre_stretch']!r} must be one of "
                          f"{sorted(FIBRE_STRETCH)}")
    if fe["grips"] not in ("clamped", "free"):
        raise ConfigError(f"config: 'fe.grips' = {fe['grips']!r} must be 'clamped' or 'free'")

    if not isinstance(ws["enabled"], bool):
        raise ConfigError(f"config: 'window_study.enabled' = {ws['enabled']!r} must be true or false")
    w_dur = _num("window_study.duration_s", ws["duration_s"])
    w_dtm = _num("window_study.dt_max_s", ws["dt_max_s"])
    w_loads = tuple(_fractions("window_study.loads", ws["loads"], 3)) if ws["loads"] is not None else None
    if not isinstance(ws["windows"], list) or not ws["windows"]:
        raise ConfigError(f"config: 'window_study.windows' = {ws['windows']!r} must be a non-empty list of [start, end]")
    windows = []
    for i, w in enumerate(ws["windows"]):
        if not (isinstance(w, list) and len(w) == 2):
            raise ConfigError(f"config: 'window_study.windows[{i}]' = {w!r} must be [start_s, end_s]")
        w0 = _num(f"window_study.windows[{i}][0]", w[0], positive=False)
        w1 = _num(f"window_study.windows[{i}][1]", w[1])
        if not 0 <= w0 < w1 <= w_dur + 1e-12:
            raise ConfigError(f"config: 'window_study.windows[{i}]' = {w!r} must satisfy 0 <= start < end <= "
                              f"window_study.duration_s = {w_dur!r}")
        windows.append((w0, w1))

    it = raw["intrinsic"]
    if not isinstance(it["enabled"], bool):
        raise ConfigError(f"config: 'intrinsic.enabled' = {it['enabled']!r} must be true or false")
    it_loads = tuple(_fractions("intrinsic.loads", it["loads"], 3))

    win = a["clamp_window"]
    wfields = {fl.name: fl for fl in dataclasses.fields(LoadClampWindow)}
    _check_keys("analysis.clamp_window", win, wfields)
    win = {k: (None if v is None else _num(f"analysis.clamp_window.{k}", v, integer=(k == "min_points")))
           for k, v in win.items()}
    thr = _num("analysis.slack_threshold", a["slack_threshold"])
    if not thr < 1:
        raise ConfigError(f"config: 'analysis.slack_threshold' = {thr!r} must lie in (0, 1)")
    for k in ("vtu", "figures", "musculoskeletal", "musculoskeletal_per_unit"):
        if not isinstance(o[k], bool):
            raise ConfigError(f"config: 'output.{k}' = {o[k]!r} must be true or false")

    cfg = RunConfig(
        preset=name, params_file=Path(pfile).resolve(), fibre_types=tuple(types),
        diameter_um=_num("fibre.diameter_um", f["diameter_um"]), fibre_mesh_name=fm_name, fibre_mesh=fm,
        fibre_loads=tuple(_fractions("fibre.loads", f["loads"], 3)),
        fibre_clamp_duration_s=_num("fibre.clamp_duration_s", f["clamp_duration_s"]),
        fibre_clamp_dt_max_s=_num("fibre.clamp_dt_max_s", f["clamp_dt_max_s"]),
        slack_dL=tuple(_fractions("fibre.slack_dL", f["slack_dL"], 2)), slack_hold_s=hold,
        slack_ramp_s=_num("fibre.slack_ramp_s", f["slack_ramp_s"]),
        bundle_mesh_name=bm_name, bundle_mesh=bm,
        bundle_loads=tuple(_fractions("bundle.loads", b["loads"], 3)),
        bundle_clamp_duration_s=_num("bundle.clamp_duration_s", b["clamp_duration_s"]),
        bundle_clamp_dt_max_s=_num("bundle.clamp_dt_max_s", b["clamp_dt_max_s"]),
        section_image=img, section_table=tab, section_pixel_um=px, section_options=section_options,
        section_stain_image=stain, ecm_shear_factor=_num("bundle.ecm_shear_factor", b["ecm_shear_factor"]),
        fibre_stretch=fe["fibre_stretch"], grips=fe["grips"], window_study=ws["enabled"],
        window_duration_s=w_dur, window_dt_max_s=w_dtm,
        window_loads=w_loads if w_loads is not None else tuple(_fractions("bundle.loads", b["loads"], 3)),
        windows=tuple(windows), intrinsic=it["enabled"], intrinsic_loads=it_loads,
        surrogate_dt_s=_num("analysis.surrogate_dt_s", a["surrogate_dt_s"]), clamp_window=win,
        slack_threshold=thr, vtu=o["vtu"], figures=o["figures"], musculoskeletal=o["musculoskeletal"],
        musculoskeletal_per_unit=o["musculoskeletal_per_unit"], config_file=cfile, raw=raw,
        region=_region(raw["region"], img), **phys)
    for what, dur, dtm in (("fibre", cfg.fibre_clamp_duration_s, cfg.fibre_clamp_dt_max_s),
                           ("bundle", cfg.bundle_clamp_duration_s, cfg.bundle_clamp_dt_max_s)):
        if dtm >= dur:
            raise ConfigError(f"config: '{what}.clamp_dt_max_s' = {dtm!r} must be below "
                              f"'{what}.clamp_duration_s' = {dur!r}")
    return cfg


def check_out_dir(out) -> Path:
    """Create the run folder and make sure files can be written into it."""
    out = Path(out).expanduser()
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: is a file, not a folder (name a folder; it is created if missing)")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write_test.{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise ConfigError(f"output folder {out} is not writable: {e.strerror or e}") from None
    return out.resolve()
