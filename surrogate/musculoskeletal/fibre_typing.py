"""Fibre-typed whole models: a muscle's composition and temperature, through the bundle map,
into the muscles of an OpenSim (``.osim``) or MuJoCo (MJCF) model.

Every muscle of the model that the composition table names (:mod:`.composition`) gets, from
the bundle map's intrinsic curve (:class:`surrogate.maps.BundleMap`, the shipped map unless
given; :mod:`surrogate.intrinsic`: steady shortening through L0, never the 20-50 ms window of the
12 C protocol) at its slow area fraction, full activation of both types and the temperature,
its top speed and force-velocity shape; nothing else changes (optimal fibre length, tendon slack length,
pennation, paths, and max isometric force unless ``specific_tension``):

- **max contraction velocity** (all classes), the export's mapping
  (:func:`surrogate.musculoskeletal.export.mapped_parameters`): the map's Vmax is in bundle
  lengths L0 per second; the tool's is in its own length unit, ``Vmax_L0_per_s / lopt_L0``
  with ``lopt_L0`` the twin's optimal length in L0 (OpenSim: lambda_opt / (1 + k), the CE of
  the three-element law, about 0.71; MuJoCo: 1, its rigid-tendon muscle is the whole bundle);
- ``Thelen2003Muscle``: ``Af = 1 / k_c``: Thelen's concentric curve ``Af (1 + w)/(Af - w)``
  is the Hill hyperbola with k_c = 1/Af; ``FmaxTendonStrain`` and ``Flen`` untouched. Its top
  speed scales as (0.25 + 0.75 a) with activation, the map's does not (the check measures it);
- ``Millard2012EquilibriumMuscle``: its ``ForceVelocityCurve``'s concentric properties
  (``concentric_slope_at_vmax``, ``concentric_slope_near_vmax``, ``isometric_slope``,
  ``concentric_curviness``) least-squares fitted to the map's hyperbola over normalised
  velocities -1..0 with OpenSim's own curve object (this needs ``opensim``); the eccentric
  properties stay (the isometric slope is shared by both sides, so the eccentric branch near
  0 changes with it); the model's fibre damping stays;
- ``DeGrooteFregly2016Muscle``: max contraction velocity only, **fitted** as for MuJoCo: its
  force-velocity curve has a fixed shape (no k_c), so ``max_contraction_velocity = r(k_c) Vmax``
  least-squares fitted to the hyperbola over the shortening range
  (:func:`.mujoco_fv.fit_vmax` with ``curve="DeGrooteFregly2016Muscle"``), its residual in
  ``changes.csv``;
- MuJoCo muscles (every spelling: ``<muscle>``, ``<general>`` with muscle gain, or a class
  default that makes one; :mod:`.mjcf` reads them with ``mujoco.MjSpec`` where it imports, else
  by the same rules from the XML): ``vmax`` **fitted**, not copied: MuJoCo's curve has a fixed
  shape, ``(1 + V)^2`` in shortening, so ``vmax = r(k_c) Vmax`` least-squares fitted to the
  hyperbola over the shortening range (:func:`.mujoco_fv.fit_vmax`), its residual (largest and
  rms, in units of the isometric force) in ``changes.csv``; ``fvmax`` kept (the map has no
  lengthening data). With ``exact_fv`` the muscle gets a user gain that is the hyperbola
  (:mod:`.mujoco_fv`: ``gaintype="user"``, ``gainprm[9] = k_c``) instead. The typed model is one
  self-contained file (includes inlined, mesh and texture folders rewritten to resolve from the
  output folder, the source's comments kept).

**Which muscles.** A model muscle takes its slow area fraction, in this order, from ``overrides``
(``{muscle name: (fraction, credit)}``, e.g. a typed cross-section the user supplied:
``python -m workflows.musculoskeletal --section``), from the composition table by name
(:meth:`.composition.CompositionTable.lookup`: side suffixes, the alias list, numbered heads,
groups), else from ``default_slow_fraction`` if given; every other muscle is left as it is and
listed with the reason (:attr:`FibreTypedModel.summary`).

With ``specific_tension`` the max isometric force is multiplied by P0(s) / P0(0.5), the map's
isometric stress at the muscle's slow fraction over that of a half-slow muscle
(:data:`REFERENCE_SLOW_FRACTION`) at the same temperature: the model's own force is read as
that of a mixed muscle.

Examples
--------
>>> m = map_inputs([0.2, 0.8], 37.0)
>>> bool((m["intrinsic_Vmax_L0_per_s"] > 0).all()), bool(m["intrinsic_kc"].iloc[1] > m["intrinsic_kc"].iloc[0])
(True, True)
>>> round(float(m["vmax_lopt_per_s"].iloc[0] * m["lopt_L0"].iloc[0] / m["intrinsic_Vmax_L0_per_s"].iloc[0]), 12)
1.0
"""
from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd

from ..bundle import HillBundle
from ..hill import hill_hyperbola
from ..maps import BundleMap
from ..params import ParameterError, load_parameter_set
from ..temperature import scale_factor
from .composition import CompositionTable, load_composition
from .export import fit_opensim_curve, mapped_parameters
from .mjcf import read_mjcf, write_typed
from .mujoco_fv import exact_gain_prm, fit_vmax
from .tool_models import MILLARD_CURVES

__all__ = ["SUPPORTED", "REFERENCE_SLOW_FRACTION", "CHANGE_COLUMNS", "FibreTypedModel", "map_inputs",
           "assign_fractions", "fit_millard_force_velocity", "clear_fit_cache", "fibre_type_opensim",
           "fibre_type_mujoco", "fibre_type_model"]

#: OpenSim muscle classes the mapping supports
SUPPORTED = ("Thelen2003Muscle", "Millard2012EquilibriumMuscle", "DeGrooteFregly2016Muscle")
#: slow area fraction whose isometric stress the specific-tension ratio is taken against
REFERENCE_SLOW_FRACTION = 0.5
#: OpenSim 4.6 defaults of the properties written, where a model file leaves them out
OPENSIM_DEFAULTS = {"max_contraction_velocity": 10.0, "Af": 0.25,
                    "ForceVelocityCurve": {"concentric_slope_at_vmax": 0.0, "concentric_slope_near_vmax": 0.25,
                                           "isometric_slope": 5.0, "eccentric_slope_at_vmax": 0.0,
                                           "eccentric_slope_near_vmax": 0.15,
                                           "max_eccentric_velocity_force_multiplier": 1.4,
                                           "concentric_curviness": 0.6, "eccentric_curviness": 0.9}}
MILLARD_FV_FITTED = ("concentric_slope_at_vmax", "concentric_slope_near_vmax", "isometric_slope",
                     "concentric_curviness")
#: the intrinsic curve's columns (:mod:`surrogate.intrinsic`) of map_inputs and changes.csv
INTRINSIC_COLUMNS = ("intrinsic_P0_kPa", "intrinsic_Vmax_L0_per_s", "intrinsic_kc")
CHANGE_COLUMNS = ["muscle", "muscle_class", "property", "old", "new", "table_muscles", "rule",
                  "slow_area_fraction", "temperature_C", "activation", *INTRINSIC_COLUMNS, "lopt_L0",
                  "fv_fit_max_abs_error", "fv_fit_rms_error", "note"]
_FV_GRID = np.linspace(0.0, 1.0, 41)            # u = shortening speed / vmax of the Millard fit


def _check_temperature(T_C: float, bmap: BundleMap) -> None:
    for q, t in (("rmax", "fast"), ("rmax", "slow"), ("P0", "default")):
        scale_factor(q, t, T_C)                 # raises, naming the Q10 table's range
    lo, hi = bmap.axes[3][0], bmap.axes[3][-1]
    if not lo <= T_C <= hi:
        raise ParameterError(f"temperature {T_C!r} C is outside the bundle map ({lo:g}-{hi:g} C)")


def _lopt_L0(s: float, muscle_model: str = "Thelen2003Muscle") -> float:
    """The twin's optimal length in L0 of a fast/slow mixture (export.mapped_parameters)."""
    ps = load_parameter_set()
    frac = {t: f for t, f in (("fast", 1.0 - s), ("slow", s)) if f > 0}
    return mapped_parameters(muscle_model, HillBundle.from_types(ps, frac)).lopt_L0


def map_inputs(slow_area_fractions, temperature_C: float, *, activation: float = 1.0,
               bundle_map: BundleMap | None = None, muscle_model: str = "Thelen2003Muscle") -> pd.DataFrame:
    """The map's intrinsic curve (:mod:`surrogate.intrinsic`: steady shortening through L0) at
    each slow area fraction (activation of both types ``activation``) and its tool mapping:
    ``intrinsic_P0_kPa, intrinsic_Vmax_L0_per_s, intrinsic_kc, lopt_L0, vmax_lopt_per_s`` (the
    tool's max contraction velocity) and ``specific_tension_ratio``."""
    bmap = bundle_map or BundleMap()
    T = float(temperature_C)
    _check_temperature(T, bmap)
    s = np.asarray(slow_area_fractions, float).ravel()
    bad = ~((s >= 0) & (s <= 1))
    if bad.any():
        raise ParameterError(f"slow area fraction {float(s[bad][0]):g} is outside [0, 1]")
    r = bmap(s, activation, activation, T)
    ref = bmap(REFERENCE_SLOW_FRACTION, 1.0, 1.0, T)["P0_kPa"][0]
    lopt = np.array([_lopt_L0(x, muscle_model) for x in s])
    return pd.DataFrame({"slow_area_fraction": s, "temperature_C": T, "activation": activation,
                         "intrinsic_P0_kPa": r["P0_kPa"], "intrinsic_Vmax_L0_per_s": r["Vmax_L0_per_s"],
                         "intrinsic_kc": r["kc"],
                         "lopt_L0": lopt, "vmax_lopt_per_s": r["Vmax_L0_per_s"] / lopt,
                         "specific_tension_ratio": r["P0_kPa"] / ref})


@lru_cache(maxsize=256)
def _millard_fit_cached(kc: float, fixed: tuple) -> tuple:
    props = dict(fixed)
    target = hill_hyperbola(_FV_GRID, kc)
    x0 = [0.5 / (1.0 + kc), 0.25, 1.0 + kc, 0.5]
    lo, hi = [1e-3, 0.011, 1.01, 0.0], [0.5, 0.99, 50.0, 1.0]
    x0 = list(np.clip(x0, np.array(lo) + 1e-6, np.array(hi) - 1e-6))
    fit = fit_opensim_curve("ForceVelocityCurve", props, MILLARD_FV_FITTED, x0, lo, hi, -_FV_GRID, target)
    return tuple((n, fit[n]) for n in MILLARD_FV_FITTED)


def clear_fit_cache() -> None:
    """Forget the cached Millard force-velocity fits (one per k_c and fixed properties)."""
    _millard_fit_cached.cache_clear()


def fit_millard_force_velocity(kc: float, curve: dict | None = None) -> dict:
    """Millard's concentric ``ForceVelocityCurve`` properties fitted to the hyperbola
    (1 - u)/(1 + k_c u) at u = -normalised velocity in 0..1; ``curve`` gives the other
    properties (default OpenSim's). Needs ``opensim``."""
    props = {**OPENSIM_DEFAULTS["ForceVelocityCurve"], **(curve or {})}
    fixed = tuple(sorted((k, float(v)) for k, v in props.items() if k not in MILLARD_FV_FITTED))
    return dict(_millard_fit_cached(round(float(kc), 12), fixed + tuple(
        (k, float(props[k])) for k in MILLARD_FV_FITTED)))


# ------------------------------------------------------------------------------ results
@dataclass
class FibreTypedModel:
    """A written fibre-typed model: its ``path``, the ``changes`` table (:data:`CHANGE_COLUMNS`;
    one row per changed property, and one ``(unchanged)`` row per muscle left as it was, its
    reason in ``note``), the table muscles the model lacks (``missing``), the map inputs per
    changed muscle and ``summary`` (:meth:`summary_lines` prints it)."""

    path: Path
    changes: pd.DataFrame
    missing: list = field(default_factory=list)
    inputs: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)

    @property
    def changed_muscles(self) -> list:
        return sorted(set(self.changes.loc[self.changes["property"] != "(unchanged)", "muscle"]))

    @property
    def unchanged_muscles(self) -> list:
        return sorted(self.changes.loc[self.changes["property"] == "(unchanged)", "muscle"])

    def summary_lines(self) -> list[str]:
        """The summary as lines: muscles found by spelling, typed by rule, defaulted, untouched and why."""
        s = self.summary
        out = [f"{s['model']}: {s['muscles']} muscle(s) found"
               + (" (" + ", ".join(f"{n} {k}" for k, n in s["by_spelling"].items()) + ")" if s["by_spelling"] else "")]
        out.append(f"  typed: {s['typed']}" + (" (" + ", ".join(f"{n} by {k}" for k, n in s["by_rule"].items()) + ")"
                                               if s["by_rule"] else ""))
        if s.get("defaulted"):
            out.append(f"  defaulted: {len(s['defaulted'])} with slow area fraction {s['default_slow_fraction']:g}: "
                       + ", ".join(s["defaulted"]))
        for why, names in s["untouched"].items():
            out.append(f"  untouched, {why}: " + ", ".join(names))
        if s.get("fv_fit_max_abs_error") is not None:
            out.append(f"  force-velocity fit to the intrinsic hyperbola: largest residual "
                       f"{s['fv_fit_max_abs_error']:.3f} of the isometric force (rms up to {s['fv_fit_rms_error']:.3f})")
        out.append(f"  written: {self.path}")
        return out


def _row(muscle, cls, prop, old, new, hit=None, inp=None, note=""):
    base = {c: "" for c in CHANGE_COLUMNS}
    base.update(muscle=muscle, muscle_class=cls, property=prop, old=old, new=new, note=note)
    if hit is not None:
        base.update(table_muscles=";".join(hit[1]), rule=hit[2])
    if inp is not None:
        base.update({k: inp[k] for k in ("slow_area_fraction", "temperature_C", "activation", *INTRINSIC_COLUMNS,
                                         "lopt_L0")})
    return base


def _warn_missing(table: CompositionTable, names, path) -> list:
    """Table muscles no model muscle took (one warning line listing them)."""
    used = set()
    for n in names:
        hit = table.lookup(n)
        if hit is not None:
            used.update(hit[1])
    missing = [m for m in table.rows["muscle"] if m not in used]
    if missing:
        warnings.warn(f"{path}: the model has no muscle for composition-table muscle(s) {missing}",
                      stacklevel=3)
    return missing


def _check_fraction(what: str, s) -> float:
    s = float(s)
    if not (np.isfinite(s) and 0.0 <= s <= 1.0):
        raise ParameterError(f"{what} = {s!r} violates rule 0 <= slow area fraction <= 1")
    return s


def assign_fractions(names, table: CompositionTable, default_slow_fraction=None, overrides=None) -> dict:
    """``{model muscle: (slow area fraction, [sources], rule) or None}``: ``overrides`` first
    (``{name: (fraction, credit)}``, by the exact name or its side-free base), then the table's
    lookup, then ``default_slow_fraction``; None: untouched."""
    from .composition import base_name
    over = {}
    for k, v in (overrides or {}).items():
        frac, credit = (v, "given") if not isinstance(v, (tuple, list)) else v
        over[str(k)] = (_check_fraction(f"override for muscle '{k}'", frac), str(credit))
    if default_slow_fraction is not None:
        default_slow_fraction = _check_fraction("default_slow_fraction", default_slow_fraction)
    out = {}
    for n in names:
        if not n:
            continue
        o = over.get(n, over.get(base_name(n)))
        if o is not None:
            out[n] = (o[0], [o[1]], f"section ({o[1]})")
            continue
        hit = table.lookup(n)
        if hit is None and default_slow_fraction is not None:
            hit = (default_slow_fraction, ["(default)"], f"default (slow area fraction {default_slow_fraction:g})")
        out[n] = hit
    unused = [k for k in over if k not in out and not any(base_name(n) == k for n in out)]
    if unused:
        raise ParameterError(f"override(s) for muscle(s) {unused}: the model has no such muscle; its muscles: "
                             f"{sorted(n for n in names if n)}")
    return out


def _rule_kind(rule: str) -> str:
    return rule.split(" ")[0].split("(")[0] if rule else ""


def _summary(path, found: list, spellings: dict, hits: dict, unnamed: int, unsupported: list,
             default_slow_fraction, fits=()) -> dict:
    """The summary dict of a typing (FibreTypedModel.summary)."""
    typed = [n for n in found if hits.get(n) is not None]
    by_rule = {}
    for n in typed:
        k = _rule_kind(hits[n][2])
        by_rule[k] = by_rule.get(k, 0) + 1
    untouched = {}
    if unnamed:
        untouched["no name to match (unnamed actuators)"] = [f"#{i}" for i in unnamed]
    if unsupported:
        untouched["muscle class not supported"] = unsupported
    nomatch = [n for n in found if n and hits.get(n) is None and n not in unsupported]
    if nomatch:
        untouched["not in the composition table (--default-slow-fraction types them)"] = nomatch
    out = {"model": str(path), "muscles": len(found) + len(unnamed), "by_spelling": spellings, "typed": len(typed),
           "by_rule": by_rule, "defaulted": [n for n in typed if _rule_kind(hits[n][2]) == "default"],
           "default_slow_fraction": default_slow_fraction, "untouched": untouched}
    if fits:
        out["fv_fit_max_abs_error"] = max(f[0] for f in fits)
        out["fv_fit_rms_error"] = max(f[1] for f in fits)
    return out


def _fmt(x: float) -> str:
    return f"{x:.10g}"


# ------------------------------------------------------------------------------- OpenSim
def _parse(path: Path, root_tag: str, what: str) -> ET.ElementTree:
    try:
        tree = ET.parse(path, parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True)))
    except FileNotFoundError:
        raise ParameterError(f"model file {path} not found") from None
    except ET.ParseError as e:
        raise ParameterError(f"{path} is not {what} (XML parse error: {e})") from None
    if tree.getroot().tag != root_tag:
        raise ParameterError(f"{path} is not {what}: its root element is <{tree.getroot().tag}>, "
                             f"not <{root_tag}>")
    return tree


def _set(el: ET.Element, tag: str, value: float, default: float) -> float:
    """Set child ``tag`` of ``el`` to ``value`` (created if absent); return the old value."""
    child = el.find(tag)
    if child is None:
        child = ET.SubElement(el, tag)
        old = default
    else:
        old = float(child.text)
    child.text = _fmt(value)
    return old


def _osim_muscles(root: ET.Element):
    """(element, name, class) of every muscle in the model's ForceSet."""
    return [(el, el.get("name"), el.tag) for el in root.iter()
            if el.get("name") and el.find("max_isometric_force") is not None
            and el.find("optimal_fiber_length") is not None]


def _out_path(src: Path, out_dir, suffix: str) -> Path:
    out = Path(out_dir) if out_dir is not None else Path("results") / "musculoskeletal" / src.stem
    out.mkdir(parents=True, exist_ok=True)
    return out / f"{src.stem}_fibre_typed{suffix}"


def _credit_line(table: CompositionTable, T: float, bmap_src: str) -> str:
    return (f"Fibre-typed by fibre-fem-hill (surrogate.musculoskeletal.fibre_typing): max contraction velocity "
            f"and force-velocity shape of the muscles in {Path(table.path).name} from the bundle map's intrinsic "
            f"curve (steady shortening through L0; {bmap_src}) at {T:g} C; anatomy unchanged.")


def _table_and_map(composition, temperature_C: float, bundle_map):
    """The composition table (a path, a table or None: the shipped one) and the bundle map
    (default the shipped one), with the temperature checked against the map's range."""
    table = composition if isinstance(composition, CompositionTable) else load_composition(composition)
    bmap = bundle_map or BundleMap()
    _check_temperature(float(temperature_C), bmap)
    return table, bmap


def _write_changes(rows, out: Path) -> pd.DataFrame:
    changes = pd.DataFrame(rows, columns=CHANGE_COLUMNS)
    changes.to_csv(out.parent / "changes.csv", index=False)
    return changes


def fibre_type_opensim(model_path, composition=None, temperature_C: float = 37.0, *, out_dir=None,
                       specific_tension: bool = False, bundle_map: BundleMap | None = None,
                       default_slow_fraction: float | None = None, overrides: dict | None = None) -> FibreTypedModel:
    """Write ``<model>_fibre_typed.osim`` (in ``out_dir``, default ``results/musculoskeletal/<model>``) and
    ``changes.csv`` (see the module doc). ``composition`` is a path or a
    :class:`~.composition.CompositionTable` (default the shipped table)."""
    src = Path(model_path)
    table, bmap = _table_and_map(composition, temperature_C, bundle_map)
    tree = _parse(src, "OpenSimDocument", "an OpenSim model (XML with root <OpenSimDocument>)")
    root = tree.getroot()
    muscles = _osim_muscles(root)
    hits = assign_fractions([n for _, n, _ in muscles], table, default_slow_fraction, overrides)
    bad = [(n, c) for _, n, c in muscles if hits[n] is not None and c not in SUPPORTED]
    named = [(n, c) for n, c in bad if _rule_kind(hits[n][2]) != "default"]
    if named:              # a muscle the table (or an override) names, that cannot be typed
        raise ParameterError(f"{src}: muscle(s) {[f'{n} ({c})' for n, c in named]} of unsupported class; "
                             f"supported: {list(SUPPORTED)}")
    unsupported = [n for n, _ in bad]
    for n in unsupported:
        hits[n] = None
    missing = _warn_missing(table, [n for _, n, _ in muscles], src)
    typed = [(el, n, c) for el, n, c in muscles if hits[n] is not None]
    inputs = map_inputs([hits[n][0] for _, n, _ in typed], temperature_C, bundle_map=bmap) if typed else None
    rows, per_muscle = [], {}
    for k, (el, n, c) in enumerate(typed):
        inp = inputs.iloc[k]
        per_muscle[n] = inp.to_dict()
        row = lambda p, o, v, note="", **extra: rows.append({**_row(n, c, p, o, v, hits[n], inp, note), **extra})
        vmax = float(inp["vmax_lopt_per_s"])
        exact = {"fv_fit_max_abs_error": 0.0, "fv_fit_rms_error": 0.0} if c == "Thelen2003Muscle" else {}
        note = "Vmax_L0_per_s / lopt_L0 (optimal fibre lengths / s)"
        if c == "DeGrooteFregly2016Muscle":
            r, emax, erms = fit_vmax(float(inp["intrinsic_kc"]), c)
            vmax *= r
            exact = {"fv_fit_max_abs_error": emax, "fv_fit_rms_error": erms}
            note = (f"fitted: {r:.4f} x Vmax_L0_per_s / lopt_L0, DeGrooteFregly2016's fixed force-velocity shape "
                    f"least squares against the map's hyperbola over the shortening range (shape fixed, no kc)")
        row("max_contraction_velocity", _set(el, "max_contraction_velocity", vmax,
                                             OPENSIM_DEFAULTS["max_contraction_velocity"]), vmax, note, **exact)
        if c == "Thelen2003Muscle":
            af = 1.0 / float(inp["intrinsic_kc"])
            row("Af", _set(el, "Af", af, OPENSIM_DEFAULTS["Af"]), af, "1 / kc; FmaxTendonStrain, Flen untouched",
                **exact)
        elif c == "Millard2012EquilibriumMuscle":
            fv = el.find("ForceVelocityCurve")
            if fv is None:
                fv = ET.SubElement(el, "ForceVelocityCurve", name=f"{n}_ForceVelocityCurve")
            have = {p: float(fv.find(p).text) for p in MILLARD_CURVES["ForceVelocityCurve"] if fv.find(p) is not None}
            new = fit_millard_force_velocity(float(inp["intrinsic_kc"]), have)
            for p, v in new.items():
                row(f"ForceVelocityCurve.{p}", _set(fv, p, v, OPENSIM_DEFAULTS["ForceVelocityCurve"][p]), v,
                    "fitted to the map's hyperbola (1 - u)/(1 + kc u); eccentric properties and damping untouched")
        if specific_tension:
            f0 = float(el.find("max_isometric_force").text)
            new_f0 = f0 * float(inp["specific_tension_ratio"])
            _set(el, "max_isometric_force", new_f0, f0)
            row("max_isometric_force", f0, new_f0,
                f"x P0(s) / P0({REFERENCE_SLOW_FRACTION:g}) = {float(inp['specific_tension_ratio']):.6g}")
    for _, n, c in muscles:
        if hits[n] is None:
            why = "muscle class not supported" if n in unsupported else "not in the composition table"
            rows.append(_row(n, c, "(unchanged)", "", "", note=why))
    cred = root.find(".//Model/credits")
    model_el = root.find("Model")
    if cred is None and model_el is not None:
        cred = ET.SubElement(model_el, "credits")
        cred.text = ""
    if cred is not None:
        cred.text = (cred.text or "").rstrip() + "\n" + _credit_line(table, float(temperature_C), "shipped map"
                                                                     if bundle_map is None else "given map")
    out = _out_path(src, out_dir, ".osim")
    tree.write(out, encoding="UTF-8", xml_declaration=True)
    spell = {}
    for _, _, c in muscles:
        spell[c] = spell.get(c, 0) + 1
    summary = _summary(out, [n for _, n, _ in muscles], spell, hits, [], unsupported, default_slow_fraction)
    return FibreTypedModel(out, _write_changes(rows, out), missing, per_muscle, summary)


# -------------------------------------------------------------------------------- MuJoCo
def fibre_type_mujoco(model_path, composition=None, temperature_C: float = 37.0, *, out_dir=None,
                      specific_tension: bool = False, bundle_map: BundleMap | None = None,
                      default_slow_fraction: float | None = None, overrides: dict | None = None,
                      exact_fv: bool = False, route: str = "auto") -> FibreTypedModel:
    """The same for an MJCF model (module doc): every muscle actuator, whatever its spelling, named
    in the table (or defaulted, or overridden) gets ``vmax`` fitted to the map's intrinsic
    hyperbola (MuJoCo's L0 is the whole bundle), or with ``exact_fv`` a user gain that is the
    hyperbola, and, with ``specific_tension``, ``force`` (where set, > 0) times the ratio. Writes
    ``<model>_fibre_typed.xml`` (one self-contained file) and ``changes.csv``; ``route`` "auto"
    (MjSpec where ``mujoco`` imports), "mjspec" or "xml" (:func:`.mjcf.read_mjcf`)."""
    src = Path(model_path)
    table, bmap = _table_and_map(composition, temperature_C, bundle_map)
    model = read_mjcf(src, route)
    muscles = model.muscles
    unnamed = [a.index for a in muscles if not a.name]
    named = [a for a in muscles if a.name]
    hits = assign_fractions([a.name for a in named], table, default_slow_fraction, overrides)
    missing = _warn_missing(table, [a.name for a in named], src)
    typed = [a for a in named if hits[a.name] is not None]
    inputs = (map_inputs([hits[a.name][0] for a in typed], temperature_C, bundle_map=bmap, muscle_model="muscle")
              if typed else None)
    rows, per_muscle, edits, fits = [], {}, {}, []
    for k, a in enumerate(typed):
        inp = inputs.iloc[k]
        per_muscle[a.name] = inp.to_dict()
        V, kc = float(inp["intrinsic_Vmax_L0_per_s"]), float(inp["intrinsic_kc"])
        gp, bp = a.gainprm.copy(), a.biasprm.copy()
        cls = f"muscle ({a.spelling})"
        if exact_fv:
            gp = exact_gain_prm(gp, V, kc)
            bp[6] = V
            edits[a.index] = {"gaintype": "user", "gainprm": gp, "biasprm": bp}
            rows.append(_row(a.name, cls, "gaintype", "muscle", "user", hits[a.name], inp,
                             "exact route: the user gain is the map's hyperbola (surrogate.musculoskeletal."
                             "mujoco_fv.install_exact_gain before simulating)") | {"fv_fit_max_abs_error": 0.0,
                                                                                   "fv_fit_rms_error": 0.0})
            rows.append(_row(a.name, cls, "vmax", a.vmax, V, hits[a.name], inp, "Vmax_L0_per_s (the user gain's)"))
            rows.append(_row(a.name, cls, "gainprm[9]", float(a.gainprm[9]), kc, hits[a.name], inp, "kc"))
            fits.append((0.0, 0.0))
        else:
            r, emax, erms = fit_vmax(kc)
            gp[6] = bp[6] = r * V
            edits[a.index] = {"gainprm": gp, "biasprm": bp}
            rows.append(_row(a.name, cls, "vmax", a.vmax, r * V, hits[a.name], inp,
                             f"fitted: {r:.4f} x Vmax_L0_per_s, MuJoCo's (1 + V)^2 least squares against the map's "
                             f"hyperbola over the shortening range (MuJoCo L0 = bundle L0); fvmax kept: the map has "
                             f"no lengthening data") | {"fv_fit_max_abs_error": emax, "fv_fit_rms_error": erms})
            fits.append((emax, erms))
        if specific_tension and a.force > 0:
            ratio = float(inp["specific_tension_ratio"])
            edits[a.index]["gainprm"][2] = a.force * ratio
            edits[a.index]["biasprm"][2] = a.force * ratio
            rows.append(_row(a.name, cls, "force", a.force, a.force * ratio, hits[a.name], inp,
                             f"x P0(s) / P0({REFERENCE_SLOW_FRACTION:g})"))
    for a in muscles:
        if not a.name:
            rows.append(_row(f"#{a.index}", f"muscle ({a.spelling})", "(unchanged)", "", "",
                             note="no name to match the table"))
        elif hits[a.name] is None:
            rows.append(_row(a.name, f"muscle ({a.spelling})", "(unchanged)", "", "", note="not in the composition table"))
    out = _out_path(src, out_dir, ".xml")
    credit = _credit_line(table, float(temperature_C), "shipped map" if bundle_map is None else "given map") + (
        " Exact force-velocity route: user gains (gainprm[9] = kc)." if exact_fv else "")
    write_typed(model, edits, out, credit)
    summary = _summary(out, [a.name for a in named], model.spellings, hits, unnamed, [], default_slow_fraction, fits)
    summary["route"] = model.route
    return FibreTypedModel(out, _write_changes(rows, out), missing, per_muscle, summary)


def fibre_type_model(model_path, composition=None, temperature_C: float = 37.0, **kw) -> FibreTypedModel:
    """:func:`fibre_type_opensim` for ``.osim`` files, :func:`fibre_type_mujoco` for MJCF
    (``.xml`` / ``.mjcf``), chosen by the file's root element (``exact_fv`` and ``route``: MJCF only)."""
    src = Path(model_path)
    try:
        tag = next(ET.iterparse(src, events=("start",)))[1].tag
    except FileNotFoundError:
        raise ParameterError(f"model file {src} not found") from None
    except ET.ParseError as e:
        raise ParameterError(f"{src} is not an OpenSim or MJCF model (XML parse error: {e})") from None
    if tag == "mujoco":
        return fibre_type_mujoco(src, composition, temperature_C, **kw)
    for k in ("exact_fv", "route"):
        if kw.pop(k, None) not in (None, False, "auto"):
            raise ParameterError(f"{src}: '{k}' applies to MJCF models only")
    return fibre_type_opensim(src, composition, temperature_C, **kw)
