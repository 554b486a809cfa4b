"""One muscle, every route: the intrinsic curve each whole-muscle route gives a muscle.

A muscle of slow area fraction s at temperature T can reach a user by four routes; all of them
take the bundle map's intrinsic curve (:mod:`surrogate.intrinsic`), and :func:`route_curves`
reads back what each one carries:

- ``map``: :class:`surrogate.maps.BundleMap` at (s, 1, 1, T), the source;
- ``opensim_typed``: a Thelen2003Muscle of an OpenSim model fibre-typed by
  :func:`.fibre_typing.fibre_type_opensim`, read back from the written file: Vmax =
  ``max_contraction_velocity`` x the twin's optimal length in L0, k_c = 1 / ``Af`` (Thelen's
  concentric curve is the hyperbola); P0 from ``changes.csv``;
- ``mujoco_typed``: a ``<muscle>`` of an MJCF model typed by :func:`.fibre_typing.fibre_type_mujoco`:
  the curve its ``changes.csv`` says its ``vmax`` stands for;
- ``export``: the Hill unit :meth:`BundleMap.muscle` that
  :func:`.export.export_musculoskeletal` writes as one-muscle tool models (its fit errors are the
  export's own report);
- ``batch``: the unit of :meth:`surrogate.batch.MuscleBatch.from_map`: its Vmax, k_c and
  isometric stress at L0.

Examples
--------
>>> import tempfile
>>> df = route_curves([0.3], 37.0, workdir=tempfile.mkdtemp())
>>> sorted(df.route.unique())
['batch', 'export', 'map', 'mujoco_typed', 'opensim_typed']
>>> float(df.groupby("slow_area_fraction")["Vmax_L0_per_s"].agg(lambda v: v.max() / v.min() - 1).max()) < 1e-9
True
"""
from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd

from ..batch import MuscleBatch
from ..bundle import HillBundle
from ..maps import BundleMap
from ..params import load_parameter_set
from .composition import CompositionTable
from .export import fit_tool_model, write_mujoco_model, write_opensim_model
from .fibre_typing import fibre_type_mujoco, fibre_type_opensim, map_inputs

__all__ = ["ROUTES", "route_curves"]

ROUTES = ("map", "opensim_typed", "mujoco_typed", "export", "batch")


def _table(fractions) -> CompositionTable:
    rows = pd.DataFrame({"muscle": [f"m{i}" for i in range(len(fractions))], "model_names": "",
                         "type_I_number_fraction": list(fractions), "surface_fraction": np.nan,
                         "deep_fraction": np.nan, "source": "route check", "read_in": "route check"})
    return CompositionTable(rows, "route_check.csv", 1.0)


def _models(fractions, workdir: Path) -> tuple[Path, Path]:
    """An OpenSim model of Thelen2003 muscles and an MJCF model of ``<muscle>`` actuators, one
    per fraction, named m0, m1, ... (fitted to a fast/slow bundle; only their names matter)."""
    hb = HillBundle.from_types(load_parameter_set(), {"fast": 0.5, "slow": 0.5}, area_um2=1e6)
    osim = write_opensim_model(workdir / "routes.osim", [fit_tool_model("Thelen2003Muscle", hb, name=f"m{i}")
                                                         for i in range(len(fractions))])
    mjcf = write_mujoco_model(workdir / "routes.xml", [fit_tool_model("muscle", hb, name=f"m{i}")
                                                       for i in range(len(fractions))])
    return osim, mjcf


def route_curves(slow_area_fractions, temperature_C: float = 37.0, workdir=None,
                 bundle_map: BundleMap | None = None) -> pd.DataFrame:
    """Rows ``route, muscle, slow_area_fraction, P0_kPa, Vmax_L0_per_s, kc``: the intrinsic
    curve every route of the module doc gives muscles of ``slow_area_fractions`` at
    ``temperature_C`` (the shipped map unless ``bundle_map``). Writes its models to ``workdir``
    (default a temporary folder)."""
    s = [float(x) for x in np.atleast_1d(slow_area_fractions)]
    bmap = bundle_map or BundleMap()
    work = Path(workdir or tempfile.mkdtemp(prefix="routes_"))
    work.mkdir(parents=True, exist_ok=True)
    table = _table(s)
    osim, mjcf = _models(s, work)
    rows = []

    def add(route, i, P0, V, kc):
        rows.append({"route": route, "muscle": f"m{i}", "slow_area_fraction": s[i], "P0_kPa": float(P0),
                     "Vmax_L0_per_s": float(V), "kc": float(kc)})

    mp = map_inputs(s, temperature_C, bundle_map=bmap)
    for i, r in mp.iterrows():
        add("map", i, r.intrinsic_P0_kPa, r.intrinsic_Vmax_L0_per_s, r.intrinsic_kc)
    typed = fibre_type_opensim(osim, table, temperature_C, out_dir=work / "opensim", bundle_map=bmap)
    root = ET.parse(typed.path).getroot()
    lopt = map_inputs(s, temperature_C, bundle_map=bmap)["lopt_L0"]
    for i in range(len(s)):
        el = next(e for e in root.iter("Thelen2003Muscle") if e.get("name") == f"m{i}")
        P0 = typed.inputs[f"m{i}"]["intrinsic_P0_kPa"]
        add("opensim_typed", i, P0, float(el.find("max_contraction_velocity").text) * lopt[i],
            1.0 / float(el.find("Af").text))
    typed = fibre_type_mujoco(mjcf, table, temperature_C, out_dir=work / "mujoco", bundle_map=bmap)
    for i in range(len(s)):
        c = typed.changes[(typed.changes.muscle == f"m{i}") & (typed.changes.property == "vmax")].iloc[0]
        add("mujoco_typed", i, c.intrinsic_P0_kPa, c.intrinsic_Vmax_L0_per_s, c.intrinsic_kc)
    for i, x in enumerate(s):
        u = bmap.muscle(x, temperature_C)
        add("export", i, u.isometric_stress(), u.units[0].Vmax_L0_per_s, u.units[0].k_c)
    batch = MuscleBatch.from_map(s, temperature_C, bundle_map=bmap)
    for i in range(len(s)):
        j = int(np.argmax(batch.phi[i]))
        hb = HillBundle([batch.units[j]], [1.0])
        add("batch", i, hb.isometric_stress(), batch.units[j].Vmax_L0_per_s, batch.units[j].k_c)
    return pd.DataFrame(rows)
