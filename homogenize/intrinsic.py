"""The intrinsic force-velocity curve from ramp runs: its points and its Hill fit.

The protocol (isovelocity ramps through L0, scaled with the kinetics) and why it is the
quantity a whole-muscle model receives: :mod:`surrogate.intrinsic`. Here: the points of a set
of ramp traces, FE or 1D (:func:`intrinsic_points`), the 1D model's own ramps at the same
velocities (:func:`model_points`), and the fit (:func:`fit_intrinsic`: P0 fixed at the
isometric stress at L0, least squares in velocity, :data:`surrogate.intrinsic.INTRINSIC_FIT`).

Examples
--------
>>> from surrogate import load_parameter_set
>>> from surrogate.bundle import HillBundle
>>> from surrogate.intrinsic import design_ramps
>>> hb = HillBundle.from_types(load_parameter_set(), {"fast": 1.0})
>>> pts = model_points(hb, design_ramps(hb, loads=(0.1, 0.3, 0.6)))
>>> f = fit_intrinsic(pts.V_L0_per_s, pts.stress_kPa, hb.isometric_stress())
>>> round(f.Vmax_L0_per_s, 3), round(f.kc, 2)          # the law's own: 0.892, 8.53
(0.884, 8.59)
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from surrogate.intrinsic import INTRINSIC_FIT, read_at_L0

from .extract import TraceError
from .hill_fit import HillFit, fit_hill

__all__ = ["intrinsic_point", "intrinsic_points", "model_points", "fit_intrinsic"]


def intrinsic_point(df: pd.DataFrame, P_iso_kPa: float, V_L0_per_s: float | None = None) -> dict:
    """One ramp trace's point: ``V_L0_per_s`` (default the trace's ``attrs``), ``stress_kPa`` as it
    passes L0 and ``load_fraction`` = that stress / ``P_iso_kPa``; :class:`TraceError` if it does
    not pass L0 (too short, or it starts below L0)."""
    V = float(df.attrs["V_L0_per_s"] if V_L0_per_s is None else V_L0_per_s)
    P = read_at_L0(df)
    if not np.isfinite(P):
        raise TraceError(f"ramp at V = {V:g} L0/s: the trace does not pass L0 (lengths "
                         f"{df['length_L0'].max():.4g}-{df['length_L0'].min():.4g} L0)")
    return {"V_L0_per_s": V, "stress_kPa": P, "load_fraction": P / P_iso_kPa}


def intrinsic_points(traces, P_iso_kPa: float) -> pd.DataFrame:
    """The points of ramp traces (an iterable of DataFrames), in their order."""
    rows = [intrinsic_point(df, P_iso_kPa) for df in traces]
    return pd.DataFrame(rows, columns=["V_L0_per_s", "stress_kPa", "load_fraction"])


def model_points(bundle, ramps, n_steps: int = 4000, activation=None) -> pd.DataFrame:
    """The 1D model's own ramps (:meth:`surrogate.bundle.HillBundle.ramp`, ``n_steps`` equal
    steps each) at ``ramps`` (:class:`surrogate.intrinsic.Ramp`), read as the FE's are."""
    traces = [bundle.ramp(r.V_L0_per_s, r.start_length_L0, r.duration_s, r.duration_s / n_steps, activation)
              for r in ramps]
    return intrinsic_points(traces, bundle.isometric_stress(activation))


def fit_intrinsic(V_L0_per_s, P_kPa, P_iso_kPa: float, conf_interval: bool = False) -> HillFit:
    """The intrinsic Hill fit of points (V, P): P0 fixed at ``P_iso_kPa``, residuals in velocity."""
    return fit_hill(np.asarray(V_L0_per_s, float), np.asarray(P_kPa, float), P0_kPa=float(P_iso_kPa),
                    conf_interval=conf_interval, **INTRINSIC_FIT)
