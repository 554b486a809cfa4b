"""How the fitted bundle Hill parameters depend on the velocity window (docs/guide/studies.md).

A mixed bundle is not in steady state right after a load-clamp release: the fast and
slow fibres first share the load in the proportions their series elements (SE) leave
them, then the load moves to the fast fibres while the slow fibres' SE unload (docs/theory.md section 5).
The length rate changes meanwhile, so a velocity measured in an early window is not the
one of a late window, and the fitted V_max and k_c depend on the window.

The end of that transient, from the trace alone (:func:`redistribution_end`): the load
redistribution rate r(t) = max over fibre groups of |d stress_g / dt| (the grip stress
of each fibre, ``stress_kPa[<id>]`` columns, from local least-squares lines over
``halfwidth_s``) decays like the remaining amplitude of an exponential relaxation, so the
transient counts as over at the first time after which r stays at or below ``fraction``
(default 5 %) of its largest value after ``t_skip_s`` (an exponential relaxation is then
95 % complete). A trace with one group (a single fibre, or a 1D model with one unit)
uses the length rate's rate of change |dV/dt| in the same way. If r never falls that far
within the trace, the transient is not over by its end (NaN).

:func:`window_study` fits the Hill hyperbola (stress space, the isometric point included,
as the pipeline's headline fits) to the velocities of fixed windows (default 20-50, 50-100,
100-200 and 200-300 ms) and of the window after the transient (from the latest
transient end over the loads to the trace end), for every model given.

Examples
--------
>>> import numpy as np, pandas as pd
>>> t = np.linspace(0.0, 0.3, 3001)
>>> s_slow = 10 + 20 * np.exp(-t / 0.02)          # slow fibres unload with tau = 20 ms
>>> df = pd.DataFrame({"time_s": t, "length_L0": 1 - 0.1 * t, "stress_kPa": 30.0,
...                    "stress_kPa[1]": 60 - s_slow, "stress_kPa[2]": s_slow})
>>> round(redistribution_end(df), 3)     # 95 % relaxed: ln(20) tau = 0.060 s after t_skip
0.063
"""
from __future__ import annotations

import math
import re
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from .extract import local_linear, window_velocity
from .hill_fit import FitError, fit_hill

__all__ = ["FIXED_WINDOWS_S", "redistribution_end", "window_velocity_points", "window_study"]

#: fixed velocity windows of the study, s after the release
FIXED_WINDOWS_S = ((0.02, 0.05), (0.05, 0.1), (0.1, 0.2), (0.2, 0.3))
_GROUP = re.compile(r"^stress_kPa\[(.+)\]$")


def redistribution_end(df: pd.DataFrame, fraction: float = 0.05, t_skip_s: float = 0.002,
                       halfwidth_s: float = 0.002) -> float:
    """End (s after release) of the load-redistribution transient of a load clamp, or NaN.

    See the module docstring. ``df`` needs ``time_s`` and ``length_L0``; group stresses
    ``stress_kPa[<id>]`` (two or more) make it the per-fibre criterion.
    """
    if not 0 < fraction < 1:
        raise ValueError(f"redistribution_end: fraction = {fraction} must lie in (0, 1)")
    t = df["time_s"].to_numpy(float)
    sel = t >= t_skip_s - 1e-12
    t = t[sel]
    if t.size < 5:
        return math.nan
    groups = [c for c in df.columns if _GROUP.match(str(c))]
    if len(groups) >= 2:
        rate = np.zeros(t.size)
        for c in groups:
            slope = local_linear(t, df[c].to_numpy(float)[sel], halfwidth_s)[0]
            rate = np.maximum(rate, np.abs(np.nan_to_num(slope)))
    else:
        v = -local_linear(t, df["length_L0"].to_numpy(float)[sel], halfwidth_s)[0]
        rate = np.abs(np.nan_to_num(local_linear(t, np.nan_to_num(v), halfwidth_s)[0]))
    peak = float(rate.max())
    if not peak > 0:
        return float(t[0])
    above = np.nonzero(rate > fraction * peak)[0]
    if above.size == 0:
        return float(t[0])
    k = int(above[-1]) + 1
    return float(t[k]) if k < t.size else math.nan


def window_velocity_points(traces: Sequence, window) -> tuple[np.ndarray, np.ndarray, int]:
    """Per load, the velocity (L0/s, least-squares slope of length) and mean stress (kPa)
    over ``window`` = (t_a, t_b) s; loads whose trace ends before t_b are left out.
    Returns ``(V, P, n_loads)``."""
    V, P = [], []
    for _, df in traces:
        t = df["time_s"].to_numpy(float)
        if t[-1] < window[1] - 1e-9:
            continue
        w = (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)
        if w.sum() < 3:
            continue
        V.append(window_velocity(df, *window))
        P.append(float(df["stress_kPa"].to_numpy(float)[w].mean()))
    return np.array(V), np.array(P), len(V)


def _row(level, model, label, window, P_iso, traces) -> dict:
    V, P, n = window_velocity_points(traces, window)
    row = {"level": level, "model": model, "window": label, "window_start_s": float(window[0]),
           "window_end_s": float(window[1]), "n_points": n}
    keys = ("P0_kPa", "Vmax_L0_per_s", "Vmax_L0_per_s_se", "kc", "kc_se", "Vopt_L0_per_s", "Pmax_norm")
    try:
        if n < 3:
            raise FitError(f"{n} load(s) reach the window's end")
        f = fit_hill(np.r_[0.0, V], np.r_[P_iso, P], space="stress")
        row.update({k: float(getattr(f, k)) for k in keys})
        row["n_points"] = n + 1
    except FitError as e:
        row.update({k: math.nan for k in keys})
        row["note"] = str(e)
    return row


def window_study(traces: Mapping[str, Sequence], P_iso: Mapping[str, float], level: str = "bundle",
                 windows: Sequence = FIXED_WINDOWS_S, fraction: float = 0.05) -> pd.DataFrame:
    """Hill fits per model and window (the ``bundle_window_study`` table).

    Parameters
    ----------
    traces : ``{model: [(load_fraction, DataFrame)]}`` load clamps of each model
    P_iso : ``{model: isometric stress (kPa)}``
    windows : fixed windows (t_a, t_b), s after the release
    fraction : threshold of :func:`redistribution_end`

    Returns
    -------
    DataFrame
        One row per model and window: ``level, model, window, window_start_s,
        window_end_s, P0_kPa, Vmax_L0_per_s, Vmax_L0_per_s_se, kc, kc_se, Vopt_L0_per_s,
        Pmax_norm, n_points`` (the fitted points, the isometric one included; NaN fit where fewer
        than three loads reach the window's end) and ``transient_end_max_s`` (the latest
        transient end over the model's loads, NaN where one is not over within its trace).
    """
    rows = []
    for model, trs in traces.items():
        trs = sorted(trs, key=lambda x: x[0])
        ends = [redistribution_end(df, fraction) for _, df in trs]
        t_end = min(float(df["time_s"].iloc[-1]) for _, df in trs)
        t_tr = max(ends) if all(math.isfinite(e) for e in ends) else math.nan
        for w in windows:
            rows.append(_row(level, model, f"{1e3 * w[0]:.0f}-{1e3 * w[1]:.0f} ms", w, P_iso[model], trs))
        if math.isfinite(t_tr) and t_tr < t_end:
            rows.append(_row(level, model, "after_transient", (t_tr, t_end), P_iso[model], trs))
        else:
            rows.append({**_row(level, model, "after_transient", (t_end, t_end), P_iso[model], []),
                         "note": "the transient is not over within the traces"})
        for r in rows[-len(windows) - 1:]:
            r["transient_end_max_s"] = t_tr
    return pd.DataFrame(rows)
