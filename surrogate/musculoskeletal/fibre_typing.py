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
- ``DeGrooteFregly2016Muscle``: max contraction velocity only: its force-velocity curve has a
  fixed shape (no k_c);
- MuJoCo ``<muscle>``: ``vmax`` only: its force-velocity curve is ``(1 + V)^2`` in shortening,
  a fixed shape, and ``fvmax`` (the eccentric plateau) has no counterpart in the map.

MJCF: only ``<muscle>`` actuators are typed (a ``<general>`` actuator with muscle dynamics is
left as it is and not listed); the ``vmax`` an actuator inherits is read from its own class's
``<default>`` or the main one (nested classes are not followed), else MuJoCo's 1.5.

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
from .tool_models import MILLARD_CURVES

__all__ = ["SUPPORTED", "REFERENCE_SLOW_FRACTION", "CHANGE_COLUMNS", "FibreTypedModel", "map_inputs",
           "fit_millard_force_velocity", "clear_fit_cache", "fibre_type_opensim", "fibre_type_mujoco", "fibre_type_model"]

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
MUJOCO_DEFAULT_VMAX = 1.5            #: MuJoCo's default ``vmax`` of ``<muscle>``
MILLARD_FV_FITTED = ("concentric_slope_at_vmax", "concentric_slope_near_vmax", "isometric_slope",
                     "concentric_curviness")
#: the intrinsic curve's columns (:mod:`surrogate.intrinsic`) of map_inputs and changes.csv
INTRINSIC_COLUMNS = ("intrinsic_P0_kPa", "intrinsic_Vmax_L0_per_s", "intrinsic_kc")
CHANGE_COLUMNS = ["muscle", "muscle_class", "property", "old", "new", "table_muscles", "rule",
                  "slow_area_fraction", "temperature_C", "activation", *INTRINSIC_COLUMNS, "lopt_L0", "note"]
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
    one row per changed property, and one ``(unchanged)`` row per muscle left as it was), the
    table muscles the model lacks (``missing``) and the map inputs per changed muscle."""

    path: Path
    changes: pd.DataFrame
    missing: list = field(default_factory=list)
    inputs: dict = field(default_factory=dict)

    @property
    def changed_muscles(self) -> list:
        return sorted(set(self.changes.loc[self.changes["property"] != "(unchanged)", "muscle"]))

    @property
    def unchanged_muscles(self) -> list:
        return sorted(self.changes.loc[self.changes["property"] == "(unchanged)", "muscle"])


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


def fibre_type_opensim(model_path, composition=None, temperature_C: float = 37.0, *, out_dir=None,
                       specific_tension: bool = False, bundle_map: BundleMap | None = None) -> FibreTypedModel:
    """Write ``<model>_fibre_typed.osim`` (in ``out_dir``, default ``results/musculoskeletal/<model>``) and
    ``changes.csv`` (see the module doc). ``composition`` is a path or a
    :class:`~.composition.CompositionTable` (default the shipped table)."""
    src = Path(model_path)
    table, bmap = _table_and_map(composition, temperature_C, bundle_map)
    tree = _parse(src, "OpenSimDocument", "an OpenSim model (XML with root <OpenSimDocument>)")
    root = tree.getroot()
    muscles = _osim_muscles(root)
    hits = {n: table.lookup(n) for _, n, _ in muscles}
    bad = [(n, c) for _, n, c in muscles if hits[n] is not None and c not in SUPPORTED]
    if bad:
        raise ParameterError(f"{src}: muscle(s) {[f'{n} ({c})' for n, c in bad]} of unsupported class; "
                             f"supported: {list(SUPPORTED)}")
    missing = _warn_missing(table, [n for _, n, _ in muscles], src)
    typed = [(el, n, c) for el, n, c in muscles if hits[n] is not None]
    inputs = map_inputs([hits[n][0] for _, n, _ in typed], temperature_C, bundle_map=bmap) if typed else None
    rows, per_muscle = [], {}
    for k, (el, n, c) in enumerate(typed):
        inp = inputs.iloc[k]
        per_muscle[n] = inp.to_dict()
        row = lambda p, o, v, note="": rows.append(_row(n, c, p, o, v, hits[n], inp, note))
        vmax = float(inp["vmax_lopt_per_s"])
        row("max_contraction_velocity", _set(el, "max_contraction_velocity", vmax,
                                             OPENSIM_DEFAULTS["max_contraction_velocity"]), vmax,
            "Vmax_L0_per_s / lopt_L0 (optimal fibre lengths / s)")
        if c == "Thelen2003Muscle":
            af = 1.0 / float(inp["intrinsic_kc"])
            row("Af", _set(el, "Af", af, OPENSIM_DEFAULTS["Af"]), af, "1 / kc; FmaxTendonStrain, Flen untouched")
        elif c == "Millard2012EquilibriumMuscle":
            fv = el.find("ForceVelocityCurve")
            if fv is None:
                fv = ET.SubElement(el, "ForceVelocityCurve", name=f"{n}_ForceVelocityCurve")
            have = {p: float(fv.find(p).text) for p in MILLARD_CURVES["ForceVelocityCurve"] if fv.find(p) is not None}
            new = fit_millard_force_velocity(float(inp["intrinsic_kc"]), have)
            for p, v in new.items():
                row(f"ForceVelocityCurve.{p}", _set(fv, p, v, OPENSIM_DEFAULTS["ForceVelocityCurve"][p]), v,
                    "fitted to the map's hyperbola (1 - u)/(1 + kc u); eccentric properties and damping untouched")
        else:
            rows[-1]["note"] += "; DeGrooteFregly2016: force-velocity shape fixed, only Vmax mapped"
        if specific_tension:
            f0 = float(el.find("max_isometric_force").text)
            new_f0 = f0 * float(inp["specific_tension_ratio"])
            _set(el, "max_isometric_force", new_f0, f0)
            row("max_isometric_force", f0, new_f0,
                f"x P0(s) / P0({REFERENCE_SLOW_FRACTION:g}) = {float(inp['specific_tension_ratio']):.6g}")
    rows += [_row(n, c, "(unchanged)", "", "", note="not in the composition table")
             for _, n, c in muscles if hits[n] is None]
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
    changes = pd.DataFrame(rows, columns=CHANGE_COLUMNS)
    changes.to_csv(out.parent / "changes.csv", index=False)
    return FibreTypedModel(out, changes, missing, per_muscle)


# -------------------------------------------------------------------------------- MuJoCo
def _mjcf_default_vmax(root: ET.Element, cls: str | None) -> float:
    """``vmax`` a ``<muscle>`` inherits: its class's (or the main default's) ``<muscle>``."""
    for d in root.iter("default"):
        if (cls is None and d.get("class") in (None, "main")) or d.get("class") == cls:
            m = d.find("muscle")
            if m is not None and m.get("vmax") is not None:
                return float(m.get("vmax"))
    return MUJOCO_DEFAULT_VMAX


def fibre_type_mujoco(model_path, composition=None, temperature_C: float = 37.0, *, out_dir=None,
                      specific_tension: bool = False, bundle_map: BundleMap | None = None) -> FibreTypedModel:
    """The same for an MJCF model: each ``<muscle>`` actuator named in the table gets ``vmax``
    (MuJoCo's L0 is the whole bundle: ``vmax = Vmax_L0_per_s``) and, with
    ``specific_tension``, ``force`` (where set, > 0) times the ratio. Writes
    ``<model>_fibre_typed.xml`` and ``changes.csv``."""
    src = Path(model_path)
    table, bmap = _table_and_map(composition, temperature_C, bundle_map)
    tree = _parse(src, "mujoco", "an MJCF model (XML with root <mujoco>)")
    root = tree.getroot()
    acts = [(el, el.get("name")) for a in root.iter("actuator") for el in a.findall("muscle")]
    unnamed = [i for i, (_, n) in enumerate(acts) if not n]
    if unnamed:
        raise ParameterError(f"{src}: <muscle> actuator(s) number {unnamed} have no name to match the table")
    hits = {n: table.lookup(n) for _, n in acts}
    missing = _warn_missing(table, [n for _, n in acts], src)
    typed = [(el, n) for el, n in acts if hits[n] is not None]
    inputs = (map_inputs([hits[n][0] for _, n in typed], temperature_C, bundle_map=bmap, muscle_model="muscle")
              if typed else None)
    rows, per_muscle = [], {}
    for k, (el, n) in enumerate(typed):
        inp = inputs.iloc[k]
        per_muscle[n] = inp.to_dict()
        old = float(el.get("vmax")) if el.get("vmax") is not None else _mjcf_default_vmax(root, el.get("class"))
        vmax = float(inp["vmax_lopt_per_s"])
        el.set("vmax", _fmt(vmax))
        rows.append(_row(n, "muscle", "vmax", old, vmax, hits[n], inp,
                         "Vmax_L0_per_s (MuJoCo L0 = bundle L0); force-velocity shape (1 + V)^2 fixed: kc lost"))
        if specific_tension and el.get("force") is not None and float(el.get("force")) > 0:
            f0 = float(el.get("force"))
            el.set("force", _fmt(f0 * float(inp["specific_tension_ratio"])))
            rows.append(_row(n, "muscle", "force", f0, f0 * float(inp["specific_tension_ratio"]), hits[n], inp,
                             f"x P0(s) / P0({REFERENCE_SLOW_FRACTION:g})"))
    rows += [_row(n, "muscle", "(unchanged)", "", "", note="not in the composition table")
             for _, n in acts if hits[n] is None]
    root.insert(0, ET.Comment(" " + _credit_line(table, float(temperature_C), "shipped map" if bundle_map is None
                                                  else "given map") + " "))
    out = _out_path(src, out_dir, ".xml")
    tree.write(out, encoding="UTF-8", xml_declaration=False)
    changes = pd.DataFrame(rows, columns=CHANGE_COLUMNS)
    changes.to_csv(out.parent / "changes.csv", index=False)
    return FibreTypedModel(out, changes, missing, per_muscle)


def fibre_type_model(model_path, composition=None, temperature_C: float = 37.0, **kw) -> FibreTypedModel:
    """:func:`fibre_type_opensim` for ``.osim`` files, :func:`fibre_type_mujoco` for MJCF
    (``.xml`` / ``.mjcf``), chosen by the file's root element."""
    src = Path(model_path)
    try:
        tag = next(ET.iterparse(src, events=("start",)))[1].tag
    except FileNotFoundError:
        raise ParameterError(f"model file {src} not found") from None
    except ET.ParseError as e:
        raise ParameterError(f"{src} is not an OpenSim or MJCF model (XML parse error: {e})") from None
    if tag == "mujoco":
        return fibre_type_mujoco(src, composition, temperature_C, **kw)
    return fibre_type_opensim(src, composition, temperature_C, **kw)
