"""Fibre-typed whole models checked in OpenSim: force-velocity curves and forward simulations.

Needs ``opensim`` (imported inside the functions).

- :func:`force_velocity_check`: every changed muscle of a fibre-typed model (and the same
  muscle of the original model, for comparison) is copied into a one-muscle slider model
  (:func:`surrogate.musculoskeletal.export.slider_document`) with its class, max contraction
  velocity, force-velocity properties, damping and activation handling as written, but
  pennation 0 and the tendon slack length cut to 0.1 % of the optimal fibre length: the fibre
  then stays at its optimal length and moves at the slider's speed, so OpenSim's steady force
  (:mod:`surrogate.musculoskeletal.tool_check`'s fibre-state solve) at shortening speed
  u x the map's Vmax, less the passive fibre force of that state, over the same at u = 0, is the
  muscle's active force-velocity curve alone (the passive force is not the curve's: DeGroote-
  Fregly's passive curve starts at 0.2 optimal lengths and carries 1.8 % of the maximum isometric
  force at the optimal length; Thelen's and Millard's carry none there; fibre damping stays in). It
  is compared with the map's hyperbola (1 - u)/(1 + k_c u) at the same composition, temperature
  and activation (both types at ``a``); rows of ``model_check.csv`` (:data:`CHECK_COLUMNS`).
- :func:`simulate`: a forward simulation of a model with constant excitations of named muscles
  (the others at their minimum), coordinates optionally locked; the time course of one
  coordinate.
"""
from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd

from ..hill import hill_hyperbola
from ..maps import BundleMap
from .export import slider_document, slider_path_xml
from .fibre_typing import FibreTypedModel, map_inputs

__all__ = ["CHECK_COLUMNS", "force_velocity_check", "simulate", "coordinate_path", "as_degroote"]

CHECK_COLUMNS = ["muscle", "muscle_class", "model_file", "activation", "slow_area_fraction", "temperature_C",
                 "intrinsic_Vmax_L0_per_s", "intrinsic_kc", "max_abs_error", "rms_error", "n_points"]
_TENDON_CUT = 1e-3          # slider tendon slack length / optimal fibre length
_TENDON_STRAIN_DEFAULT = {"Thelen2003Muscle": 0.033, "Millard2012EquilibriumMuscle": 0.049,
                          "DeGrooteFregly2016Muscle": 0.049}


def _muscle_elements(path) -> dict:
    root = ET.parse(path).getroot()
    return {el.get("name"): el for el in root.iter()
            if el.get("name") and el.find("max_isometric_force") is not None
            and el.find("optimal_fiber_length") is not None}


def _slider_muscle(el: ET.Element, workdir: Path, tag: str) -> tuple[Path, float, float]:
    """Write the one-muscle slider model of ``el``; (path, optimal fibre length m, L0 m)."""
    m = copy.deepcopy(el)
    for child in list(m):
        if child.tag in ("GeometryPath", "path") or child.tag.endswith("Path"):
            m.remove(child)
    m.append(ET.fromstring(slider_path_xml("")))
    lopt = float(m.find("optimal_fiber_length").text)
    m.find("pennation_angle_at_optimal").text = "0"
    m.find("tendon_slack_length").text = repr(_TENDON_CUT * lopt)
    strain = _TENDON_STRAIN_DEFAULT.get(m.tag, 0.049)
    for tag_ in ("FmaxTendonStrain", "tendon_strain_at_one_norm_force", "TendonForceLengthCurve/strain_at_one_norm_force"):
        x = m.find(tag_)
        if x is not None:
            strain = float(x.text)
    L0 = lopt + _TENDON_CUT * lopt * (1.0 + strain)
    path = workdir / f"{tag}_{m.get('name')}.osim"
    path.write_text(slider_document(ET.tostring(m, encoding="unicode") + "\n", L0,
                                    f"{m.get('name')}: one-muscle check model (pennation 0, tendon cut)"))
    return path, lopt, L0


def force_velocity_check(typed: FibreTypedModel, original_path, *, activations=(1.0, 0.5), n_points: int = 11,
                         u_max: float = 0.95, workdir=None, bundle_map: BundleMap | None = None) -> pd.DataFrame:
    """OpenSim's steady force-velocity curve of every changed muscle, fibre-typed and original,
    against the map's hyperbola (module doc); error = OpenSim (F - F_passive)(v) / (F - F_passive)(0)
    - hyperbola(u) at
    u = 0..``u_max`` of the map's Vmax at that activation. Rows of :data:`CHECK_COLUMNS`."""
    from .tool_check import OpenSimMuscle
    bmap = bundle_map or BundleMap()
    workdir = Path(workdir or Path(typed.path).parent / "check_models")
    workdir.mkdir(parents=True, exist_ok=True)
    models = {"fibre_typed": _muscle_elements(typed.path), "original": _muscle_elements(original_path)}
    u = np.linspace(0.0, u_max, n_points)
    rows = []
    for name in typed.changed_muscles:
        inp = typed.inputs[name]
        s, T = inp["slow_area_fraction"], inp["temperature_C"]
        for which, els in models.items():
            path, lopt, L0 = _slider_muscle(els[name], workdir, which)
            m = OpenSimMuscle(path, name)
            for a in activations:
                mp = map_inputs([s], T, activation=a, bundle_map=bmap).iloc[0]
                speed = u * mp["vmax_lopt_per_s"] * lopt                  # m/s shortening
                F, Fp = np.array([m.steady_force(a, 1.0, -v / L0, passive=True) for v in speed]).T
                err = (F - Fp) / (F[0] - Fp[0]) - hill_hyperbola(u, float(mp["intrinsic_kc"]))
                rows.append({"muscle": name, "muscle_class": m.kind, "model_file": which, "activation": a,
                             "slow_area_fraction": s, "temperature_C": T,
                             "intrinsic_Vmax_L0_per_s": float(mp["intrinsic_Vmax_L0_per_s"]),
                             "intrinsic_kc": float(mp["intrinsic_kc"]),
                             "max_abs_error": float(np.max(np.abs(err))),
                             "rms_error": float(np.sqrt(np.mean(err ** 2))), "n_points": n_points})
    return pd.DataFrame(rows, columns=CHECK_COLUMNS)


def as_degroote(src, dst) -> Path:
    """A copy of the OpenSim model ``src`` at ``dst`` with its Thelen2003 muscles turned into
    DeGrooteFregly2016Muscle, the anatomy and the properties both classes share kept (neither
    shipped model uses the class: the DeGroote check runs on arm26 turned so)."""
    keep = ("appliesForce", "min_control", "max_control", "GeometryPath", "max_isometric_force",
            "optimal_fiber_length", "tendon_slack_length", "pennation_angle_at_optimal", "max_contraction_velocity")
    tree = ET.parse(src)
    for el in tree.getroot().iter():
        if el.tag == "Thelen2003Muscle":
            el.tag = "DeGrooteFregly2016Muscle"
            for c in list(el):
                if c.tag not in keep:
                    el.remove(c)
    tree.write(dst)
    return Path(dst)


def coordinate_path(model, name: str) -> str:
    """The states-table column of coordinate ``name``'s value."""
    return model.getCoordinateSet().get(name).getAbsolutePathString() + "/value"


def simulate(model_path, *, duration_s: float = 0.5, excite=(), excitation: float = 1.0, lock=(),
             coordinate: str | None = None, accuracy: float = 1e-3) -> pd.DataFrame:
    """Forward simulation from the default pose (muscles equilibrated): muscles in ``excite``
    at constant ``excitation`` from t = 0, the others at their minimum control; coordinates in
    ``lock`` locked. Returns ``time_s`` and, if ``coordinate``, its value (rad or m) over time."""
    import opensim as osim
    osim.Logger.setLevelString("error")
    model = osim.Model(str(model_path))
    muscles = model.getMuscles()
    names = [muscles.get(i).getName() for i in range(muscles.getSize())]
    unknown = [e for e in excite if e not in names]
    if unknown:
        raise ValueError(f"{model_path}: no muscle(s) {unknown} to excite; muscles: {names}")
    ctrl = osim.PrescribedController()
    for n in names:
        ctrl.addActuator(muscles.get(n))
        ctrl.prescribeControlForActuator(n, osim.Constant(excitation if n in excite else muscles.get(n).getMinControl()))
    model.addController(ctrl)
    for c in lock:
        model.getCoordinateSet().get(c).set_locked(True)
    state = model.initSystem()
    model.equilibrateMuscles(state)
    manager = osim.Manager(model)
    manager.setIntegratorAccuracy(accuracy)
    state.setTime(0.0)
    manager.initialize(state)
    state = manager.integrate(duration_s)
    table = manager.getStatesTable()
    out = {"time_s": np.array(table.getIndependentColumn())}
    if coordinate is not None:
        col = table.getDependentColumn(coordinate_path(model, coordinate))
        out[coordinate] = np.array([col[i] for i in range(col.size())])
    return pd.DataFrame(out)
