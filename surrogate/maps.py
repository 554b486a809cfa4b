"""Bundle parameter maps for whole-muscle use: interpolate ``bundle_maps.csv`` (vectorised).

A map is a table on a regular grid of ``slow_area_fraction``, ``activation_fast``,
``activation_slow`` and ``temperature_C`` holding, for two quantities side by side, the
bundle's fitted ``P0_kPa``, ``Vmax_L0_per_s``, ``kc``, ``Vopt_L0_per_s`` and ``Pmax_norm`` (and
their ``_se``), as ``python -m workflows.studies maps`` writes it from FE runs:

- ``intrinsic_<q>``: the intrinsic curve (:mod:`surrogate.intrinsic`: isovelocity ramps through
  L0, scaled with the kinetics; P0 the isometric stress at L0): what a whole-muscle model
  receives, and what :class:`BundleMap` gives by default;
- ``protocol_<q>``: the load clamps' 20-50 ms window (``protocol_window_start_s``,
  ``protocol_window_end_s``) at that temperature: the paper's protocol, for comparison with
  experiments, never for a model.

:class:`BundleMap` interpolates one quantity's columns multilinearly in the four coordinates
(``scipy.interpolate.RegularGridInterpolator``), P0, Vmax, Vopt and Pmax in their logarithm over
temperature (Q10 scaling is exponential in T). Points outside the grid are refused.

``BundleMap()`` loads the shipped map, ``data/studies/bundle_maps.csv`` (:data:`SHIPPED_MAP`):
the quick preset's bundle (532 hexahedra, not mesh-converged; the intrinsic ramps with
lateral-free grips, the protocol clamps with clamped ones) on the grid of
``data/studies/maps.toml``; docs/guide/studies.md "Maps for whole-muscle use" gives its errors at
held-out points.

Examples
--------
>>> import numpy as np, pandas as pd
>>> g = [(s, af, asl, T) for s in (0.0, 1.0) for af in (0.5, 1.0) for asl in (0.5, 1.0) for T in (12.0, 37.0)]
>>> df = pd.DataFrame(g, columns=list(COORDS))
>>> for q in QUANTITIES:
...     df["intrinsic_" + q] = 1.0 + df.slow_area_fraction
>>> m = BundleMap(df)
>>> r = m(0.5, 0.75, 0.75, 20.0)
>>> r["kc"].round(6).tolist(), r["Vmax_L0_per_s"].round(6).tolist()    # Vmax: in its logarithm
([1.5], [1.414214])
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy.interpolate import RegularGridInterpolator

from .params import DATA_DIR, ParameterError

__all__ = ["COORDS", "QUANTITIES", "MAP_QUANTITIES", "SHIPPED_MAP", "BundleMap"]

#: the map made by ``python -m workflows.studies maps`` and shipped with the package
SHIPPED_MAP = DATA_DIR / "studies" / "bundle_maps.csv"

COORDS = ("slow_area_fraction", "activation_fast", "activation_slow", "temperature_C")
QUANTITIES = ("P0_kPa", "Vmax_L0_per_s", "kc", "Vopt_L0_per_s", "Pmax_norm")
_LOG = {"P0_kPa", "Vmax_L0_per_s", "Vopt_L0_per_s", "Pmax_norm"}
#: the quantities a map holds: ``intrinsic`` (for models, the default) and ``protocol``
MAP_QUANTITIES = ("intrinsic", "protocol")


class BundleMap:
    """Interpolant of one quantity of a bundle map (a DataFrame or the path of
    ``bundle_maps.csv``; default the shipped map, :data:`SHIPPED_MAP`): ``quantity``
    "intrinsic" (default, what models receive) or "protocol" (the 20-50 ms window). Calls
    return the quantity's values under their plain names (``Vmax_L0_per_s``, ...)."""

    def __init__(self, table=None, quantity: str = "intrinsic"):
        if quantity not in MAP_QUANTITIES:
            raise ParameterError(f"BundleMap: quantity = {quantity!r}, rule: one of {list(MAP_QUANTITIES)}")
        self.quantity = quantity
        self.source = str(SHIPPED_MAP if table is None else table) if isinstance(table, (str, Path, type(None))) \
            else "<table>"
        table = SHIPPED_MAP if table is None else table
        df = pd.read_csv(table) if isinstance(table, (str, Path)) else pd.DataFrame(table)
        missing = [c for c in COORDS + tuple(f"{quantity}_{q}" for q in QUANTITIES) if c not in df]
        if missing:
            old = all(q in df for q in QUANTITIES)
            raise ParameterError(f"BundleMap: the table lacks column(s) {missing}" + (
                "; it is a map of the earlier format (one unnamed quantity, the 20-50 ms window): regenerate "
                "it with python -m workflows.studies maps" if old else ""))
        self.axes = tuple(np.unique(df[c].to_numpy(float)) for c in COORDS)
        shape = tuple(a.size for a in self.axes)
        if len(df) != int(np.prod(shape)) or df.duplicated(list(COORDS)).any():
            raise ParameterError(f"BundleMap: {len(df)} rows do not fill the regular grid {shape} of {COORDS}")
        df = df.sort_values(list(COORDS))
        self._interp = {}
        for q in QUANTITIES:
            col = f"{quantity}_{q}"
            v = df[col].to_numpy(float).reshape(shape)
            if not np.isfinite(v).all():
                raise ParameterError(f"BundleMap: {col} is missing (not finite) at {int((~np.isfinite(v)).sum())} "
                                     f"grid point(s)")
            if q in _LOG:
                if np.any(v <= 0):
                    raise ParameterError(f"BundleMap: {col} must be > 0 on the grid")
                v = np.log(v)
            self._interp[q] = RegularGridInterpolator(self.axes, v, method="linear", bounds_error=True)

    def __call__(self, slow_area_fraction, activation_fast, activation_slow, temperature_C) -> dict:
        """Every quantity at the given points (arrays broadcast): ``{quantity: array}``."""
        pts = np.broadcast_arrays(*(np.atleast_1d(np.asarray(x, float)) for x in
                                    (slow_area_fraction, activation_fast, activation_slow, temperature_C)))
        X = np.stack([p.ravel() for p in pts], axis=-1)
        for i, (c, a) in enumerate(zip(COORDS, self.axes)):
            bad = (X[:, i] < a[0]) | (X[:, i] > a[-1]) | ~np.isfinite(X[:, i])
            if bad.any():
                j = int(np.argmax(bad))
                raise ParameterError(f"BundleMap: {c}[{j}] = {X[j, i]!r} is outside the map ({a[0]:g}-{a[-1]:g})")
        out = {}
        for q, f in self._interp.items():
            v = f(X)
            out[q] = (np.exp(v) if q in _LOG else v).reshape(pts[0].shape)
        return out

    def muscle(self, slow_area_fraction: float, temperature_C: float, params=None, name: str = "muscle"):
        """The whole-muscle Hill unit of a composition at full activation of both types: a
        one-unit :class:`surrogate.bundle.HillBundle` whose CE force-velocity curve is this map's
        hyperbola there (``rmax = -(1 + k) Vmax``, ``k_c = kc``) and whose isometric stress at L0
        is its P0; the other parameters (lambda_opt, lambda_min, alpha, beta, k, S, f_len) are the
        area-weighted means of the fast and slow types of ``params`` (default the shipped set)
        at the temperature (:meth:`~surrogate.bundle.HillBundle.single_hill_equivalent`). The one
        curve behind :func:`surrogate.musculoskeletal.fibre_typing.fibre_type_model`,
        :meth:`surrogate.batch.MuscleBatch.from_map` and the one-muscle export of a typed muscle.

        Examples
        --------
        >>> import numpy as np, pandas as pd
        >>> g = [(s, af, asl, T) for s in (0.0, 1.0) for af in (0.5, 1.0) for asl in (0.5, 1.0) for T in (12.0, 37.0)]
        >>> df = pd.DataFrame(g, columns=list(COORDS))
        >>> for q, v in zip(QUANTITIES, (140.0, 1.0, 10.0, 0.2, 0.05)):
        ...     df["intrinsic_" + q] = v
        >>> u = BundleMap(df).muscle(0.3, 37.0).units[0]
        >>> round(u.Vmax_L0_per_s, 12), u.k_c
        (1.0, 10.0)
        """
        from .bundle import HillBundle
        from .params import load_parameter_set
        from .temperature import at_temperature
        s = float(slow_area_fraction)
        if not 0.0 <= s <= 1.0:
            raise ParameterError(f"BundleMap.muscle: slow area fraction {s!r} is outside [0, 1]")
        r = self(s, 1.0, 1.0, temperature_C)
        ps = at_temperature(load_parameter_set() if params is None else params, float(temperature_C))
        frac = {t: f for t, f in (("fast", 1.0 - s), ("slow", s)) if f > 0}
        return HillBundle.from_types(ps, frac).single_hill_equivalent(
            float(r["P0_kPa"][0]), float(r["Vmax_L0_per_s"][0]), float(r["kc"][0]), name=name)
