"""Scalar observables from protocol time series (docs/theory.md section 5).

Every function takes a protocol trace as a :class:`pandas.DataFrame` with at least
the columns ``time_s``, ``length_L0`` (fibre length / L0) and ``stress_kPa``
(nominal end stress). ``t = 0`` is the release / start of the protocol phase;
``t < 0`` is the isometric activation phase. Rows need not be uniformly spaced
but must be sorted by time (they are sorted here if they are not).

The extractors:

- :func:`isometric_P0` -- steady isometric stress at the end of the t < 0 phase.
- :func:`load_clamp_velocity` -- steady shortening velocity after a release to a
  constant load (window method below).
- :func:`isovelocity_tension` -- steady tension during an imposed constant-velocity
  shortening.
- :func:`slack_recovery_time` -- time to redevelop tension after a rapid shortening.
- :func:`slack_line_fit` -- linear fit dL = SE extension + V0 dt.

Window method shared by the steady-state extractors
---------------------------------------------------
Local slope: for every sample ``t_i`` a straight line is least-squares fitted to
the samples with ``|t - t_i| <= h`` (``h`` = ``settle_halfwidth_s``; by default
1/40 of the provisional window, at least 2.5 sample spacings). The noise level
is estimated from second differences of the raw samples, so seeded noise does
not keep a trace "unsettled".

- Load clamp: the length rate is *settled* at ``t_i`` when the local velocity
  changes over ``h`` by at most ``settle_rtol * |V|`` plus three standard errors,
  and the stress is within ``stress_rtol`` of its clamp value.
- Isovelocity: the tension is settled when its local slope equals the late-ramp
  slope (the f_l drift) within noise, or so nearly that the difference would
  change the stress by at most ``settle_rtol * |P|`` over the rest of the ramp.

The window starts at the first ``t_i >= t_skip_s`` from which the signal stays
settled for ``2 h``. It ends at the earliest of: a shortening budget (fibre
shortening since the window start, in L0), a duration, an explicit ``t_end_s``,
or the end of the trace / ramp. Within the window a straight line is fitted by
least squares; the *drift* is the relative difference of the slopes (or means)
of the window's first and second halves. Every result records the window
(``t_start_s``, ``t_end_s``, ``n_points``) and why it starts/ends.

Examples
--------
>>> import numpy as np, pandas as pd
>>> t = np.linspace(-0.05, 0.1, 1501)
>>> L = np.where(t < 0, 1.0, 1.0 - 0.02 * (1 - np.exp(-t / 1e-3)) - 0.5 * t)
>>> P = np.where(t < 0, 100.0, 30.0)
>>> df = pd.DataFrame({"time_s": t, "length_L0": L, "stress_kPa": P})
>>> round(isometric_P0(df).P0_kPa, 6)
100.0
>>> res = load_clamp_velocity(df, P0_kPa=100.0)
>>> round(res.V_L0_per_s, 4), round(res.load_fraction, 3)
(0.5, 0.3)
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np
import pandas as pd

__all__ = [
    "TraceError",
    "window_velocity",
    "local_linear",
    "NoSlackError",
    "IsometricResult",
    "LoadClampWindow",
    "LoadClampVelocity",
    "IsovelocityWindow",
    "IsovelocityTension",
    "SlackRecovery",
    "SlackLineFit",
    "isometric_P0",
    "load_clamp_velocity",
    "isovelocity_tension",
    "slack_recovery_time",
    "slack_line_fit",
]


class TraceError(ValueError):
    """A protocol trace lacks the columns, phase or points an extractor needs."""


class NoSlackError(TraceError):
    """A slack test whose tension never dropped below the threshold (step too small)."""


class _Result:
    """Mixin: ``to_dict()`` for plain result dataclasses."""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


# --------------------------------------------------------------------------- helpers
def _columns(df: pd.DataFrame, what: str, needed: tuple[str, ...]) -> pd.DataFrame:
    if not isinstance(df, pd.DataFrame):
        raise TraceError(f"{what}: expected a pandas DataFrame, got {type(df).__name__}")
    missing = [c for c in needed if c not in df.columns]
    if missing:
        raise TraceError(f"{what}: trace lacks column(s) {missing}; it has {list(df.columns)}")
    out = df[list(needed)].astype(float)
    bad = ~np.isfinite(out.to_numpy()).all(axis=1)
    if bad.any():
        raise TraceError(f"{what}: {int(bad.sum())} row(s) with non-finite values in {list(needed)}")
    if len(out) == 0:
        raise TraceError(f"{what}: trace is empty")
    t = out["time_s"].to_numpy()
    if np.any(np.diff(t) < 0):
        out = out.sort_values("time_s", kind="stable")
    if np.any(np.diff(out["time_s"].to_numpy()) == 0):
        out = out.drop_duplicates("time_s", keep="last")
    return out.reset_index(drop=True)


def _eps(x: float) -> float:
    """Slack for comparing a user time with sampled times (round-off of time grids)."""
    return 1e-9 * max(abs(float(x)), 1e-3)


def _phase(t: np.ndarray, what: str, t_min: float) -> np.ndarray:
    idx = np.nonzero(t >= t_min)[0]
    if idx.size == 0:
        raise TraceError(f"{what}: trace has no data at t >= {t_min:g} s (last time {t[-1]:g} s)")
    return idx


def _linfit(t: np.ndarray, y: np.ndarray) -> tuple[float, float, float, float]:
    """Least-squares line y = a + b t: returns (a, b, se_b, r_squared); t is centred."""
    n = t.size
    tm, ym = t.mean(), y.mean()
    tc, yc = t - tm, y - ym
    stt = float(tc @ tc)
    if n < 2 or stt <= 0.0:
        raise TraceError(f"line fit needs at least two distinct times, got {n} point(s)")
    b = float(tc @ yc) / stt
    a = ym - b * tm
    res = yc - b * tc
    ssr = float(res @ res)
    sst = float(yc @ yc)
    r2 = 1.0 - ssr / sst if sst > 0.0 else 1.0
    se_b = math.sqrt(ssr / (n - 2) / stt) if n > 2 else math.nan
    return a, b, se_b, r2


def local_linear(t: np.ndarray, y: np.ndarray, h: float):
    """Local least-squares line over |t - t_i| <= h: (slope, mean, n, S_tt) per sample.

    ``t`` sorted; ``mean`` is relative to ``y[0]``, ``S_tt`` the centred sum of squared
    times of each local window (the slope's standard error is sigma / sqrt(S_tt)).
    Used by the window extractors here and by :mod:`homogenize.window_study`.

    >>> t = np.linspace(0.0, 1.0, 11)
    >>> [round(float(s), 12) for s in local_linear(t, 3.0 * t + 1.0, 0.15)[0][:3]]
    [3.0, 3.0, 3.0]
    """
    t = t - t[0]
    y = y - y[0]
    lo = np.searchsorted(t, t - h * (1 + 1e-12), side="left")
    hi = np.searchsorted(t, t + h * (1 + 1e-12), side="right")
    z = np.zeros(1)
    cs = lambda a: np.concatenate([z, np.cumsum(a)])  # noqa: E731
    c1, ct, cy, ctt, cty = cs(np.ones_like(t)), cs(t), cs(y), cs(t * t), cs(t * y)
    n = c1[hi] - c1[lo]
    st, sy = ct[hi] - ct[lo], cy[hi] - cy[lo]
    stt = (ctt[hi] - ctt[lo]) - st * st / n
    sty = (cty[hi] - cty[lo]) - st * sy / n
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = np.where(stt > 0, sty / stt, np.nan)
    return slope, sy / n, n, stt


def _noise_sigma(y: np.ndarray) -> float:
    """Sample noise from second differences (robust MAD estimate); 0 for smooth data."""
    if y.size < 5:
        return 0.0
    d2 = np.diff(y, 2)
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


def _default_h(t: np.ndarray, duration: float, h: float | None) -> float:
    if h is not None:
        if not h > 0:
            raise ValueError(f"settle_halfwidth_s must be > 0, got {h}")
        return float(h)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    return max(duration / 40.0, 2.5 * dt)


def _first_stable(t, ok, h, i_min, i_max) -> int:
    """First index in [i_min, i_max] from which ``ok`` holds for all samples within 2 h."""
    ok = ok.copy()
    ok[: i_min] = False
    bad = np.concatenate([[0], np.cumsum(~ok)])
    end = np.searchsorted(t, t + 2.0 * h, side="right")
    for i in range(i_min, i_max + 1):
        if ok[i] and bad[end[i]] - bad[i] == 0:
            return i
    return -1


def _settle_index(t, value, se, h, tol_abs, i_min, i_max) -> int:
    """First index in [i_min, i_max] from which ``value`` changes over h by at most
    ``tol_abs`` + 3 standard errors, for 2 h."""
    j = np.searchsorted(t, t + h, side="left")
    j = np.minimum(j, t.size - 1)
    change = np.abs(value[j] - value)
    thresh = tol_abs + 3.0 * np.sqrt(se ** 2 + se[j] ** 2)
    ok = (change <= thresh) | (j == np.arange(t.size))
    ok &= np.isfinite(value)
    return _first_stable(t, ok, h, i_min, i_max)


def _as_window(cls, window):
    if window is None:
        return cls()
    if isinstance(window, cls):
        return window
    if isinstance(window, Mapping):
        unknown = set(window) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise TypeError(f"{cls.__name__}: unknown window option(s) {sorted(unknown)}")
        return cls(**window)
    raise TypeError(f"window must be a {cls.__name__}, a dict or None, got {type(window).__name__}")


# --------------------------------------------------------------------------- isometric
@dataclass(frozen=True)
class IsometricResult(_Result):
    """Steady isometric stress at the end of the t < 0 phase.

    ``rel_std`` = std / mean of the stress in the window; ``rel_drift`` = fitted
    stress slope x window duration / mean (how much it still changed);
    ``steady`` = both within ``steady_rtol``.
    """

    P0_kPa: float
    t_start_s: float
    t_end_s: float
    n_points: int
    rel_std: float
    rel_drift: float
    steady: bool


def isometric_P0(df: pd.DataFrame, last_fraction: float = 0.1, duration_s: float | None = None,
                 steady_rtol: float = 1e-3, min_points: int = 3) -> IsometricResult:
    """Steady isometric stress: mean over the last part of the t < 0 phase.

    Parameters
    ----------
    df : DataFrame with ``time_s`` and ``stress_kPa``.
    last_fraction : the window is the last ``last_fraction`` of the t < 0 phase
        (by time) ...
    duration_s : ... or, if given, the last ``duration_s`` seconds before t = 0.
    steady_rtol : tolerance on ``rel_std`` and ``|rel_drift|`` for ``steady``.
    min_points : fewest samples accepted in the window.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> t = np.linspace(-0.5, 0.0, 501)
    >>> df = pd.DataFrame({"time_s": t, "stress_kPa": 140 * (1 - np.exp(-50 * (t + 0.5)))})
    >>> r = isometric_P0(df)
    >>> round(r.P0_kPa, 3), r.steady
    (140.0, True)
    """
    what = "isometric_P0"
    d = _columns(df, what, ("time_s", "stress_kPa"))
    t, p = d["time_s"].to_numpy(), d["stress_kPa"].to_numpy()
    iso = np.nonzero(t < 0)[0]
    if iso.size == 0:
        raise TraceError(f"{what}: trace has no isometric (t < 0) data; first time {t[0]:g} s")
    t0, t1 = t[iso[0]], t[iso[-1]]
    if duration_s is not None:
        if not duration_s > 0:
            raise ValueError(f"{what}: duration_s must be > 0, got {duration_s}")
        ts = t1 - duration_s
    else:
        if not 0 < last_fraction <= 1:
            raise ValueError(f"{what}: last_fraction must be in (0, 1], got {last_fraction}")
        ts = t1 - last_fraction * (t1 - t0)
    w = iso[t[iso] >= ts - 1e-12 * max(1.0, abs(ts))]
    if w.size < min_points:
        raise TraceError(f"{what}: window [{ts:g}, {t1:g}] s holds {w.size} point(s), "
                         f"need at least {min_points}")
    pw = p[w]
    mean = float(pw.mean())
    rel_std = float(pw.std() / abs(mean)) if mean != 0 else math.inf
    if w.size >= 2 and t[w[-1]] > t[w[0]]:
        _, b, _, _ = _linfit(t[w], pw)
        rel_drift = float(b * (t[w[-1]] - t[w[0]]) / abs(mean)) if mean != 0 else math.inf
    else:
        rel_drift = 0.0
    steady = bool(rel_std <= steady_rtol and abs(rel_drift) <= steady_rtol)
    return IsometricResult(P0_kPa=mean, t_start_s=float(t[w[0]]), t_end_s=float(t[w[-1]]),
                           n_points=int(w.size), rel_std=rel_std, rel_drift=rel_drift, steady=steady)


# --------------------------------------------------------------------------- load clamp

def window_velocity(df: pd.DataFrame, t_start_s: float, t_end_s: float) -> float:
    """Shortening velocity (L0/s): least-squares slope of ``length_L0`` over a fixed window.

    The plain counterpart of :func:`load_clamp_velocity` for comparing two models over
    the same, given window (samples with t_start_s <= t <= t_end_s, 1e-12 s slack).
    """
    t = df["time_s"].to_numpy(float)
    L = df["length_L0"].to_numpy(float)
    w = (t >= t_start_s - 1e-12) & (t <= t_end_s + 1e-12)
    if w.sum() < 2:
        raise TraceError(f"window_velocity: fewer than 2 samples in [{t_start_s}, {t_end_s}] s")
    return float(-np.polyfit(t[w], L[w], 1)[0])


@dataclass(frozen=True)
class LoadClampWindow:
    """Window options of :func:`load_clamp_velocity` (times in s after release).

    Attributes
    ----------
    t_skip_s : the window never starts before this (skips the release itself).
    t_start_s : explicit window start; disables the settling detection.
    t_end_s : explicit latest window end.
    duration_s : window length limit.
    shortening_budget_L0 : window ends once the fibre has shortened this much
        (in L0) since the window start; 0.03 L0 is ~3.9 % CE shortening with
        k = 0.3, over which f_l falls by ~1.5 % (docs/theory.md section 5). None: no budget.
    settle_rtol : velocity counts as settled when its local value changes by at
        most ``settle_rtol * V`` (plus noise) over ``settle_halfwidth_s``.
    settle_halfwidth_s : half-width h of the local fits (None: automatic).
    stress_rtol : the window also starts only once the stress is within
        ``stress_rtol`` (plus 3 noise sigmas) of its median clamp value.
    min_points : fewest samples accepted in the window.
    """

    t_skip_s: float = 0.002
    t_start_s: float | None = None
    t_end_s: float | None = None
    duration_s: float | None = None
    shortening_budget_L0: float | None = 0.03
    settle_rtol: float = 0.005
    settle_halfwidth_s: float | None = None
    stress_rtol: float = 0.01
    min_points: int = 10


@dataclass(frozen=True)
class LoadClampVelocity(_Result):
    """Steady shortening velocity of a load clamp.

    ``V_L0_per_s`` > 0 when shortening (minus the fitted slope of length_L0);
    ``V_first_half`` / ``V_second_half`` are the slopes of the window halves and
    ``drift_rel = (V_second_half - V_first_half) / V``; ``shortening_L0`` is the
    fitted shortening across the window; ``load_fraction`` = stress_mean / P0
    (NaN without P0).
    """

    V_L0_per_s: float
    V_se_L0_per_s: float
    t_start_s: float
    t_end_s: float
    n_points: int
    r_squared: float
    V_first_half_L0_per_s: float
    V_second_half_L0_per_s: float
    drift_rel: float
    stress_mean_kPa: float
    stress_rel_std: float
    shortening_L0: float
    load_fraction: float
    start_reason: str
    end_reason: str


def _window_end(t, L, i0, i_last, win, what, budget_sign=1.0):
    """Index of the window end and its reason (budget, duration, t_end, trace_end)."""
    cands = []
    if win.t_end_s is not None:
        k = int(np.searchsorted(t, win.t_end_s + _eps(win.t_end_s), side="right")) - 1
        cands.append((k, "t_end"))
    if win.duration_s is not None:
        if not win.duration_s > 0:
            raise ValueError(f"{what}: duration_s must be > 0, got {win.duration_s}")
        te = t[i0] + win.duration_s
        k = int(np.searchsorted(t, te + _eps(te), side="right")) - 1
        cands.append((k, "duration"))
    budget = getattr(win, "shortening_budget_L0", None)
    if budget is not None:
        if not budget > 0:
            raise ValueError(f"{what}: shortening_budget_L0 must be > 0, got {budget}")
        short = budget_sign * (L[i0] - L[i0:i_last + 1])
        hit = np.nonzero(short >= budget)[0]
        if hit.size:
            cands.append((i0 + int(hit[0]), "budget"))
    cands.append((i_last, "trace_end"))  # last: a tie keeps the more specific reason
    k, why = min(cands, key=lambda c: c[0])
    return k, why


def load_clamp_velocity(df: pd.DataFrame, window: LoadClampWindow | Mapping | None = None,
                        P0_kPa: float | None = None) -> LoadClampVelocity:
    """Steady shortening velocity V (L0/s, > 0 shortening) after the SE recoil.

    Method (see the module docstring): the window starts at
    ``t_a = max(t_skip_s, stress settled, velocity settled)``, the velocity being the
    local least-squares slope of ``length_L0``; it ends at the first of the
    shortening budget (default 0.03 L0 since ``t_a``), ``duration_s``, ``t_end_s``
    or the trace end. V is minus the slope of a least-squares line through
    ``length_L0(t)`` in the window (for a slowly drifting velocity it is the
    velocity at the window's mid-time).

    Parameters
    ----------
    df : trace with ``time_s``, ``length_L0`` and ``stress_kPa``.
    window : :class:`LoadClampWindow` or dict of its fields.
    P0_kPa : isometric stress, only used to report ``load_fraction``.

    Raises
    ------
    TraceError : no t >= t_skip data, the velocity never settles, or the window
        has fewer than ``min_points`` samples.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> t = np.arange(-0.01, 0.2, 1e-4)
    >>> L = np.where(t < 0, 1.0, 0.97 - 0.2 * t)
    >>> df = pd.DataFrame({"time_s": t, "length_L0": L, "stress_kPa": 50.0})
    >>> r = load_clamp_velocity(df, {"duration_s": 0.05})
    >>> round(r.V_L0_per_s, 6), r.end_reason
    (0.2, 'duration')
    """
    what = "load_clamp_velocity"
    tr = _window_trace(df, what, LoadClampWindow, window)
    win, t, L, P, i_first, i_last = tr.win, tr.t, tr.L, tr.P, tr.i_first, tr.i_last

    if win.t_start_s is not None:
        i0 = int(np.searchsorted(t, win.t_start_s - _eps(win.t_start_s), side="left"))
        if i0 > i_last:
            raise TraceError(f"{what}: t_start_s = {win.t_start_s:g} s is after the last usable "
                             f"time {t[i_last]:g} s")
        start_reason = "t_start"
    else:
        # provisional window from t_skip gives the scale of the local fits
        k_prov, _ = _window_end(t, L, i_first, i_last, win, what)
        h = _default_h(t[i_first:], t[k_prov] - t[i_first], win.settle_halfwidth_s)
        sl = slice(i_first, i_last + 1)
        ts, Ls, Ps = t[sl], L[sl], P[sl]
        i_start_max = ts.size - win.min_points
        slope, pmean, n, stt = local_linear(ts, Ls, h)
        v = -slope
        sigL = _noise_sigma(Ls)
        with np.errstate(divide="ignore", invalid="ignore"):
            se_v = np.where(stt > 0, sigL / np.sqrt(stt), np.inf)
        v_ref = float(np.nanmedian(v))
        iv = _settle_index(ts, v, se_v, h, win.settle_rtol * abs(v_ref), 0, i_start_max)
        # stress: within stress_rtol of the median clamp stress
        p_ref = float(np.median(Ps))
        sigP = _noise_sigma(Ps)
        ok = np.abs(Ps - p_ref) <= win.stress_rtol * abs(p_ref) + 3.0 * sigP
        bad_after = np.nonzero(~ok[: i_start_max + 1])[0]
        ip = int(bad_after[-1]) + 1 if bad_after.size else 0
        if iv < 0:
            raise TraceError(f"{what}: length rate never settles (settle_rtol={win.settle_rtol}, "
                             f"h={h:g} s) in [{ts[0]:g}, {ts[-1]:g}] s; pass window t_start_s")
        if ip > i_start_max:
            raise TraceError(f"{what}: stress never settles within stress_rtol={win.stress_rtol} "
                             f"of {p_ref:g} kPa; pass window t_start_s")
        i0 = i_first + max(iv, ip)
        start_reason = ("t_skip" if max(iv, ip) == 0 else
                        "velocity_settled" if iv >= ip else "stress_settled")
    i1, end_reason = _window_end(t, L, i0, i_last, win, what)
    n_w = i1 - i0 + 1
    if n_w < win.min_points:
        raise TraceError(f"{what}: window [{t[i0]:g}, {t[i1]:g}] s holds {n_w} point(s), need at "
                         f"least {win.min_points} (end: {end_reason}); sample more densely or "
                         f"relax the window")
    tw, Lw, Pw = t[i0:i1 + 1], L[i0:i1 + 1], P[i0:i1 + 1]
    _, b, se_b, r2 = _linfit(tw, Lw)
    V = -b
    half = 0.5 * (tw[0] + tw[-1])
    m1, m2 = tw <= half, tw >= half
    V1 = -_linfit(tw[m1], Lw[m1])[1] if m1.sum() >= 2 else math.nan
    V2 = -_linfit(tw[m2], Lw[m2])[1] if m2.sum() >= 2 else math.nan
    drift = (V2 - V1) / abs(V) if V != 0 else math.nan
    pm = float(Pw.mean())
    prs = float(Pw.std() / abs(pm)) if pm != 0 else math.inf
    lf = pm / P0_kPa if P0_kPa else math.nan
    return LoadClampVelocity(
        V_L0_per_s=float(V), V_se_L0_per_s=float(se_b), t_start_s=float(tw[0]),
        t_end_s=float(tw[-1]), n_points=int(n_w), r_squared=float(r2),
        V_first_half_L0_per_s=float(V1), V_second_half_L0_per_s=float(V2),
        drift_rel=float(drift), stress_mean_kPa=pm, stress_rel_std=prs,
        shortening_L0=float(V * (tw[-1] - tw[0])), load_fraction=float(lf),
        start_reason=start_reason, end_reason=end_reason)


# --------------------------------------------------------------------------- isovelocity
@dataclass(frozen=True)
class IsovelocityWindow:
    """Window options of :func:`isovelocity_tension` (times in s after t = 0).

    Attributes
    ----------
    t_skip_s, t_start_s, t_end_s, duration_s, min_points, settle_halfwidth_s :
        as in :class:`LoadClampWindow`.
    shortening_budget_L0 : optional limit on the shortening within the window.
    settle_rtol : the tension counts as settled at t when its local slope differs
        from the late-ramp slope (median over the ramp's last quarter, the f_l
        drift) by at most 3 noise standard errors, or by so little that over the
        rest of the ramp the difference would change the stress by at most
        ``settle_rtol * |P|``. A slow exponential transient that lasts the whole
        ramp is indistinguishable from drift: check ``tension_drift_rel``.
    max_start_fraction : the window must start within this fraction of the ramp,
        else the ramp is too short to reach a steady state (TraceError).
    skip_shortening_L0 : optional: the window starts no earlier than the fibre
        has shortened this much since t = 0 (the SE transient of an isovelocity
        ramp lasts a shortening of the order of the SE extension at P0, ~0.075
        L0, longer at low force where the exponential SE is compliant); the
        settling test then runs from there.
    ramp_rtol : the ramp (imposed shortening) ends where the local velocity first
        falls below ``(1 - ramp_rtol)`` times the ramp velocity (the median local
        velocity of samples above half the peak); the window then ends h earlier.
    """

    t_skip_s: float = 0.002
    t_start_s: float | None = None
    t_end_s: float | None = None
    duration_s: float | None = None
    shortening_budget_L0: float | None = None
    settle_rtol: float = 0.005
    settle_halfwidth_s: float | None = None
    ramp_rtol: float = 0.5
    max_start_fraction: float = 0.8
    skip_shortening_L0: float | None = None
    min_points: int = 10


@dataclass(frozen=True)
class _ClampTrace:
    """What both window extractors start from: the window options, the trace's columns and
    the usable sample range ``[i_first, i_last]`` (t >= t_skip_s, up to t_end_s)."""

    win: LoadClampWindow | IsovelocityWindow
    t: np.ndarray
    L: np.ndarray
    P: np.ndarray
    i_first: int
    i_last: int


def _window_trace(df: pd.DataFrame, what: str, cls, window) -> _ClampTrace:
    """The shared preamble of :func:`load_clamp_velocity` and :func:`isovelocity_tension`:
    window options of type ``cls``, the columns time/length/stress, data at t >= 0 and after
    ``t_skip_s``, the end capped at ``t_end_s``, and at least ``min_points`` samples."""
    win = _as_window(cls, window)
    d = _columns(df, what, ("time_s", "length_L0", "stress_kPa"))
    t, L, P = (d[c].to_numpy() for c in ("time_s", "length_L0", "stress_kPa"))
    _phase(t, what, 0.0)
    post = _phase(t, what + " (after t_skip_s)", max(win.t_skip_s, 0.0))
    i_first, i_last = int(post[0]), int(t.size - 1)
    if win.t_end_s is not None:
        i_last = min(i_last, int(np.searchsorted(t, win.t_end_s + _eps(win.t_end_s),
                                                 side="right")) - 1)
    if i_last - i_first + 1 < win.min_points:
        raise TraceError(f"{what}: only {max(i_last - i_first + 1, 0)} point(s) in "
                         f"[{t[i_first]:g}, {t[max(i_last, 0)]:g}] s after t_skip_s, need at least "
                         f"{win.min_points}")
    return _ClampTrace(win=win, t=t, L=L, P=P, i_first=i_first, i_last=i_last)


@dataclass(frozen=True)
class IsovelocityTension(_Result):
    """Steady tension during constant-velocity shortening.

    ``tension_kPa`` is the mean stress in the window, ``tension_rel_std`` its
    std / mean, ``tension_drift_rel`` = (mean of second half - mean of first half)
    / mean; ``velocity_L0_per_s`` (> 0 shortening) and ``velocity_r_squared`` come
    from a line fitted to the length in the window.
    """

    tension_kPa: float
    tension_rel_std: float
    tension_drift_rel: float
    velocity_L0_per_s: float
    velocity_r_squared: float
    t_start_s: float
    t_end_s: float
    n_points: int
    load_fraction: float
    start_reason: str
    end_reason: str


def isovelocity_tension(df: pd.DataFrame, window: IsovelocityWindow | Mapping | None = None,
                        P0_kPa: float | None = None) -> IsovelocityTension:
    """Steady tension during an imposed constant-velocity shortening (t >= 0).

    The ramp is located from the local velocity (see :class:`IsovelocityWindow`);
    the window starts once the local stress slope has settled to the late-ramp
    (drift) slope (see ``settle_rtol``) and ends h before the ramp end (or at
    ``duration_s`` / ``t_end_s`` / budget).

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> t = np.arange(-0.01, 0.2, 1e-4)
    >>> L = np.where(t < 0, 1.0, np.maximum(1.0 - 0.3 * t, 0.97))   # ramp ends at 0.1 s
    >>> P = np.where(t < 0, 100.0, 40.0 + 60.0 * np.exp(-np.maximum(t, 0) / 2e-3))
    >>> df = pd.DataFrame({"time_s": t, "length_L0": L, "stress_kPa": P})
    >>> r = isovelocity_tension(df, P0_kPa=100.0)
    >>> round(r.tension_kPa, 2), round(r.velocity_L0_per_s, 4), r.end_reason
    (40.0, 0.3, 'ramp_end')
    """
    what = "isovelocity_tension"
    tr = _window_trace(df, what, IsovelocityWindow, window)
    win, t, L, P, i_first, i_last = tr.win, tr.t, tr.L, tr.P, tr.i_first, tr.i_last
    sl = slice(i_first, i_last + 1)
    ts, Ls, Ps = t[sl], L[sl], P[sl]
    dt = float(np.median(np.diff(ts)))
    # locate the ramp with a short local fit
    h0 = max(2.5 * dt, (ts[-1] - ts[0]) / 200.0)
    v0 = -local_linear(ts, Ls, h0)[0]
    vpk = float(np.nanmax(v0))
    if not vpk > 0:
        raise TraceError(f"{what}: no shortening ramp after t = 0 (length never decreases)")
    v_ramp = float(np.nanmedian(v0[v0 >= 0.5 * vpk]))
    low = np.nonzero(~(v0 >= (1.0 - win.ramp_rtol) * v_ramp))[0]
    # the ramp must have started: first sample above the ramp level
    started = int(np.nonzero(v0 >= (1.0 - win.ramp_rtol) * v_ramp)[0][0])
    after = low[low > started]
    i_ramp_end = int(after[0]) - 1 if after.size else ts.size - 1
    t_ramp_end = ts[i_ramp_end] - (h0 if after.size else 0.0)
    i_ramp_end = int(np.searchsorted(ts, t_ramp_end, side="right")) - 1
    if i_ramp_end - started + 1 < win.min_points:
        raise TraceError(f"{what}: ramp [{ts[started]:g}, {ts[max(i_ramp_end, 0)]:g}] s holds "
                         f"too few points (need {win.min_points})")
    ramp_end_reason = "ramp_end" if after.size else "trace_end"

    if win.skip_shortening_L0 is not None:
        if not win.skip_shortening_L0 >= 0:
            raise ValueError(f"{what}: skip_shortening_L0 must be >= 0, got {win.skip_shortening_L0}")
        L_ref = L[i_first - 1] if i_first > 0 else Ls[0]
        far = np.nonzero(L_ref - Ls[: i_ramp_end + 1] >= win.skip_shortening_L0)[0]
        if far.size == 0:
            raise TraceError(f"{what}: the ramp never shortens by skip_shortening_L0 = "
                             f"{win.skip_shortening_L0:g} L0 (total "
                             f"{L_ref - Ls[i_ramp_end]:g} L0)")
        started = max(started, int(far[0]))
    if win.t_start_s is not None:
        i0 = int(np.searchsorted(ts, win.t_start_s - _eps(win.t_start_s), side="left"))
        start_reason = "t_start"
    else:
        T_ramp = ts[i_ramp_end] - ts[started]
        h = _default_h(ts, T_ramp, win.settle_halfwidth_s)
        slope, _, _, stt = local_linear(ts, Ps, h)
        with np.errstate(divide="ignore", invalid="ignore"):
            se_s = np.where(stt > 0, _noise_sigma(Ps) / np.sqrt(stt), np.inf)
        late = (ts >= ts[i_ramp_end] - 0.25 * T_ramp) & (np.arange(ts.size) <= i_ramp_end)
        s_late = float(np.nanmedian(slope[late]))
        p_ref = float(np.median(Ps[late]))
        remaining = np.maximum(ts[i_ramp_end] - ts, 0.0)
        ok = (np.abs(slope - s_late) <= 3.0 * se_s) | \
            (np.abs(slope - s_late) * remaining <= win.settle_rtol * abs(p_ref))
        ok &= np.isfinite(slope)
        i_max = min(i_ramp_end - win.min_points + 1,
                    int(np.searchsorted(ts, ts[started] + win.max_start_fraction * T_ramp,
                                        side="right")) - 1)
        i0 = _first_stable(ts, ok, h, started, max(i_max, started)) if i_max >= started else -1
        if i0 < 0:
            raise TraceError(f"{what}: tension not steady before {win.max_start_fraction:g} of the "
                             f"ramp [{ts[started]:g}, {ts[i_ramp_end]:g}] s (settle_rtol="
                             f"{win.settle_rtol}); the ramp may be too short for the SE "
                             f"transient: shorten for longer, or pass window skip_shortening_L0 "
                             f"or t_start_s")
        start_reason = "stress_settled" if i0 > started else (
            "skip_shortening" if win.skip_shortening_L0 is not None else "t_skip")
    if i0 > i_ramp_end:
        raise TraceError(f"{what}: window start {ts[min(i0, ts.size - 1)]:g} s is after the ramp end "
                         f"{ts[i_ramp_end]:g} s")

    class _W:  # budget/duration from the window start, ramp end as the hard end
        t_end_s = None
        duration_s = win.duration_s
        shortening_budget_L0 = win.shortening_budget_L0

    i1, end_reason = _window_end(ts, Ls, i0, i_ramp_end, _W, what)
    if end_reason == "trace_end":
        end_reason = ramp_end_reason
        if win.t_end_s is not None and i_last < t.size - 1 and i1 == ts.size - 1:
            end_reason = "t_end"
    n_w = i1 - i0 + 1
    if n_w < win.min_points:
        raise TraceError(f"{what}: window [{ts[i0]:g}, {ts[i1]:g}] s holds {n_w} point(s), need "
                         f"at least {win.min_points}")
    tw, Lw, Pw = ts[i0:i1 + 1], Ls[i0:i1 + 1], Ps[i0:i1 + 1]
    pm = float(Pw.mean())
    half = 0.5 * (tw[0] + tw[-1])
    drift = (Pw[tw >= half].mean() - Pw[tw <= half].mean()) / abs(pm) if pm != 0 else math.nan
    _, b, _, r2 = _linfit(tw, Lw)
    lf = pm / P0_kPa if P0_kPa else math.nan
    return IsovelocityTension(
        tension_kPa=pm, tension_rel_std=float(Pw.std() / abs(pm)) if pm != 0 else math.inf,
        tension_drift_rel=float(drift), velocity_L0_per_s=float(-b),
        velocity_r_squared=float(r2), t_start_s=float(tw[0]), t_end_s=float(tw[-1]),
        n_points=int(n_w), load_fraction=float(lf), start_reason=start_reason,
        end_reason=end_reason)


# --------------------------------------------------------------------------- slack test
@dataclass(frozen=True)
class SlackRecovery(_Result):
    """Tension recovery after a slack step.

    ``recovery_time_s`` is measured from ``reference`` ("step_end": the end of the
    rapid shortening, or "release": t = 0) to ``t_recovered_s``, the interpolated
    time when the stress comes back above ``threshold_kPa``. ``step_end_s`` is the
    first time the length is within ``step_tol`` of the step from the hold length;
    ``dL_fraction`` the measured step (L0 fraction); ``t_slack_s`` the first time
    the stress fell below the threshold.
    """

    recovery_time_s: float
    t_recovered_s: float
    step_end_s: float
    t_slack_s: float
    dL_fraction: float
    threshold_kPa: float
    reference: str


def slack_recovery_time(df: pd.DataFrame, P0: float, threshold: float = 0.01,
                        reference: str = "step_end", step_tol: float = 0.01) -> SlackRecovery:
    """Time until the tension is back above ``threshold * P0`` after a slack step.

    Method: L_start = length at the last t <= 0 sample; L_hold = length at the
    recovery crossing; the step ends at the first t >= 0 with
    ``L - L_hold <= step_tol (L_start - L_hold)``. The stress must first fall below
    the threshold after t = 0 (else :class:`NoSlackError`); the recovery is the
    first upward crossing after that, linearly interpolated between the two
    samples around it.

    Parameters
    ----------
    df : trace with ``time_s``, ``length_L0``, ``stress_kPa``.
    P0 : isometric stress in kPa (e.g. ``isometric_P0(df).P0_kPa``).
    threshold : fraction of P0 (docs/theory.md section 5: 1 %).
    reference : "step_end" (default) or "release" (t = 0).
    step_tol : tolerance defining the end of the rapid shortening.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> t = np.arange(-0.01, 0.1, 1e-4)
    >>> L = np.where(t < 0, 1.0, np.maximum(1.0 - 100 * t, 0.9))            # step ends at 1 ms
    >>> P = np.where(t < 0.001, 100.0 * (t < 0), np.maximum(0.0, 2000 * (t - 0.05)))
    >>> r = slack_recovery_time(pd.DataFrame({"time_s": t, "length_L0": L, "stress_kPa": P}), 100.0)
    >>> round(r.t_recovered_s, 6), round(r.recovery_time_s, 6), round(r.dL_fraction, 6)
    (0.0505, 0.0495, 0.1)
    """
    what = "slack_recovery_time"
    if reference not in ("step_end", "release"):
        raise ValueError(f"{what}: reference must be 'step_end' or 'release', got {reference!r}")
    if not (P0 > 0 and math.isfinite(P0)):
        raise ValueError(f"{what}: P0 must be a positive number of kPa, got {P0}")
    d = _columns(df, what, ("time_s", "length_L0", "stress_kPa"))
    t, L, P = (d[c].to_numpy() for c in ("time_s", "length_L0", "stress_kPa"))
    post = _phase(t, what, 0.0)
    thr = threshold * P0
    i_start = int(post[0]) - 1 if post[0] > 0 else int(post[0])
    L_start = L[i_start]
    below = post[P[post] < thr]
    if below.size == 0:
        raise NoSlackError(f"{what}: stress never fell below {threshold:g} P0 = {thr:g} kPa after "
                           f"t = 0 (min {P[post].min():g} kPa): the step did not take up the SE slack")
    i_slack = int(below[0])
    above = np.nonzero(P[i_slack:] >= thr)[0]
    if above.size == 0:
        raise TraceError(f"{what}: stress did not recover above {thr:g} kPa by the trace end "
                         f"t = {t[-1]:g} s; run longer")
    j = i_slack + int(above[0])
    t_rec = t[j - 1] + (thr - P[j - 1]) * (t[j] - t[j - 1]) / (P[j] - P[j - 1])
    L_hold = float(np.interp(t_rec, t, L))
    dL = L_start - L_hold
    if not dL > 0:
        raise TraceError(f"{what}: no shortening step found (length at t=0 {L_start:g}, at "
                         f"recovery {L_hold:g})")
    done = post[L[post] - L_hold <= step_tol * dL]
    step_end = float(t[done[0]]) if done.size else float(t_rec)
    if step_end > t_rec:
        step_end = float(t_rec)
    t_ref = step_end if reference == "step_end" else 0.0
    return SlackRecovery(recovery_time_s=float(t_rec - t_ref), t_recovered_s=float(t_rec),
                         step_end_s=step_end, t_slack_s=float(t[i_slack]), dL_fraction=float(dL),
                         threshold_kPa=float(thr), reference=reference)


@dataclass(frozen=True)
class SlackLineFit(_Result):
    """Line dL = SE_extension_L0 + V0 dt of the slack test (ordinary least squares)."""

    SE_extension_L0: float
    SE_extension_L0_se: float
    V0_L0_per_s: float
    V0_L0_per_s_se: float
    r_squared: float
    n_points: int
    residual_std_L0: float


def slack_line_fit(dL_fractions, recovery_times) -> SlackLineFit:
    """Fit dL = intercept + V0 dt: intercept = SE extension (L0), slope = V0 (L0/s).

    Parameters
    ----------
    dL_fractions : step sizes as fractions of L0 (0.07 for 7 %).
    recovery_times : recovery times in s (same order); standard errors need at least
        three points (NaN otherwise).

    Examples
    --------
    >>> f = slack_line_fit([0.09, 0.11, 0.13], [0.01, 0.02, 0.03])
    >>> round(f.SE_extension_L0, 9), round(f.V0_L0_per_s, 9)
    (0.07, 2.0)
    """
    x = np.asarray(recovery_times, dtype=float).ravel()
    y = np.asarray(dL_fractions, dtype=float).ravel()
    if x.size != y.size:
        raise ValueError(f"slack_line_fit: {y.size} dL values but {x.size} recovery times")
    if x.size < 2:
        raise ValueError(f"slack_line_fit: need at least 2 points for a line, got {x.size}")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("slack_line_fit: non-finite dL or recovery time")
    if np.ptp(x) == 0:
        raise ValueError("slack_line_fit: all recovery times are equal; slope undefined")
    n = x.size
    xm = x.mean()
    sxx = float(((x - xm) ** 2).sum())
    a, b, se_b, r2 = _linfit(x, y)
    res = y - (a + b * x)
    if n > 2:
        s2 = float(res @ res) / (n - 2)
        se_a = math.sqrt(s2 * (1.0 / n + xm * xm / sxx))
        rs = math.sqrt(s2)
    else:
        se_a = rs = math.nan
    return SlackLineFit(SE_extension_L0=float(a), SE_extension_L0_se=se_a, V0_L0_per_s=float(b),
                        V0_L0_per_s_se=float(se_b), r_squared=float(r2), n_points=int(n),
                        residual_std_L0=rs)
