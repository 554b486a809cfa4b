"""Calibration of the lumped multi-Hill surrogate to FE load-clamp traces (time domain).

The surrogate a musculoskeletal user imports is the lumped multi-Hill model with the
matrix's uniaxial stress in parallel (:meth:`surrogate.bundle.HillBundle.with_matrix`, the
exact 1D counterpart of a homogeneously deforming 3D body). The source configuration's
clamped ends make the 3D specimen slower than that model (a genuine 3D effect,
docs/theory.md section 7), so the exported model is calibrated to the FE: per unit, scale factors on the
maximum CE shortening rate (``vmax``, so on V_max = |rmax|/(1+k)) and, in the larger
candidate set, on the Hill curvature (``kc``), fitted by lmfit (Levenberg-Marquardt, with
standard errors from the covariance) to the FE length traces of all load clamps at once.

Residuals: per load p, at the FE samples t_i in [``fit_start_s``, end of trace], the
shortening since ``fit_start_s`` of the surrogate (run through the same load clamp, its
trace interpolated to t_i) minus the FE's, divided by the FE's total shortening over that
interval and by sqrt(n_p) (every load weighs the same, in relative terms). The fit thus
follows the whole trace after the release step, transient included, not only one window.

Candidate sets (:data:`CANDIDATES`) are compared by leave-one-load-out cross-validation
(:func:`select_calibration`): each load is predicted by a calibration made without it.
The chosen set is the smallest whose training error (velocity in the FE's own window) is
within ``train_tol`` and whose held-out error is within ``cv_tol`` at every load; if no set
meets both, the one with the smallest held-out error.

Examples
--------
A surrogate calibrated to traces of a slower copy of itself recovers the factor:

>>> from surrogate import load_parameter_set
>>> from surrogate.bundle import HillBundle
>>> ps = load_parameter_set()
>>> base = HillBundle([ps["fast"]], [1.0], names=["fast"], matrix=ps.matrix)
>>> slower = calibrated_model(base, "vmax", [0.97])
>>> traces = [(p, slower.load_clamp(p, 0.03, 1e-4)) for p in (0.2, 0.5)]
>>> r = calibrate(base, traces, "vmax", dt_s=1e-4)
>>> round(r.values[0], 4)
0.97
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pandas as pd

from surrogate.bundle import HillBundle

from .extract import window_velocity

__all__ = ["CANDIDATES", "CalibrationError", "CalibrationResult", "calibrate", "calibrated_model",
           "cross_validate", "select_calibration"]

#: calibration parameter kinds of each candidate set, one factor per unit and kind
CANDIDATES = {"vmax": ("vmax",), "vmax+kc": ("vmax", "kc")}
SCALE_BOUNDS = (0.5, 2.0)


class CalibrationError(ValueError):
    """Calibration input is unusable (no traces, unknown candidate, a failed fit)."""


def calibrated_model(base: HillBundle, candidate: str, values: Sequence[float]) -> HillBundle:
    """``base`` with its units scaled: ``values`` are the factors of ``CANDIDATES[candidate]``,
    kind-major (all units' ``vmax`` factors, then all units' ``kc`` factors)."""
    kinds = _kinds(candidate)
    n = len(base.units)
    v = np.asarray(values, float)
    if v.size != n * len(kinds):
        raise CalibrationError(f"calibrated_model: {candidate!r} needs {n * len(kinds)} values, got {v.size}")
    units = []
    for i, u in enumerate(base.units):
        kw = {}
        for j, kind in enumerate(kinds):
            s = float(v[j * n + i])
            if kind == "vmax":
                kw["rmax_per_s"] = u.rmax_per_s * s
            else:
                kw["k_c"] = u.k_c * s
        units.append(u.replace(**kw))
    return base.replace(units=units)


def _kinds(candidate: str) -> tuple:
    try:
        return CANDIDATES[candidate]
    except KeyError:
        raise CalibrationError(f"unknown calibration candidate {candidate!r}; known: {sorted(CANDIDATES)}") from None


def parameter_names(base: HillBundle, candidate: str) -> list[str]:
    """Names of the factors, e.g. ``vmax_scale[fast]``, in the order of ``values``."""
    return [f"{kind}_scale[{name}]" for kind in _kinds(candidate) for name in base.names]


@dataclass(frozen=True)
class CalibrationResult:
    """A calibrated surrogate: factors with standard errors, the model, fit statistics.

    ``velocity_errors[p]`` = V_model / V_fe - 1 in the FE's velocity window of load p
    (NaN where no window was given); ``rms_rel`` is the root mean square of the
    normalised residuals (relative shortening error); ``bic`` / ``aic`` are lmfit's.
    """

    candidate: str
    names: tuple
    values: tuple
    stderr: tuple
    model: HillBundle = field(repr=False)
    loads: tuple
    velocity_errors: dict
    rms_rel: float
    bic: float
    aic: float
    n_points: int
    nfev: int
    success: bool

    @property
    def max_abs_velocity_error(self) -> float:
        e = [abs(x) for x in self.velocity_errors.values() if math.isfinite(x)]
        return max(e) if e else math.nan

    def as_dict(self) -> dict:
        return {n: v for n, v in zip(self.names, self.values)} | {
            f"{n}_se": s for n, s in zip(self.names, self.stderr)}


def _fit_data(traces, fit_start_s):
    data = []
    for p, df in traces:
        t = df["time_s"].to_numpy(float)
        L = df["length_L0"].to_numpy(float)
        sel = t >= fit_start_s - 1e-12
        if sel.sum() < 3:
            raise CalibrationError(f"calibrate: load {p}: fewer than 3 FE samples after {fit_start_s} s")
        ts, Ls = t[sel], L[sel]
        dL = Ls[0] - Ls                                   # FE shortening since fit_start_s
        scale = abs(dL[-1])
        if not scale > 0:
            raise CalibrationError(f"calibrate: load {p}: the FE trace does not shorten after {fit_start_s} s")
        data.append((float(p), ts, dL, scale, float(t[-1])))
    return data


def _residual(model, data, dt_s):
    # every load on the longest trace's time grid, in parallel: a shorter trace's grid is a
    # prefix of it (np.arange), so each load's lengths are those of its own load clamp
    t, lengths = model.load_clamp_lengths([d[0] for d in data], max(d[4] for d in data), dt_s)
    out = []
    for (p, ts, dL, scale, T), Lp in zip(data, lengths):
        L = np.interp(ts, t, Lp)
        out.append((L[0] - L - dL) / (scale * math.sqrt(ts.size)))
    return np.concatenate(out)


def velocity_in_window(model: HillBundle, p: float, window, duration_s: float, dt_s: float) -> float:
    """Load-clamp velocity (L0/s) of ``model`` at load ``p``, fitted over ``window`` = (t_a, t_b) s."""
    return window_velocity(model.load_clamp(p, duration_s=duration_s, dt_s=dt_s), *window)


def max_abs_cv_error(cv: dict) -> float:
    """Largest |held-out velocity error| of a :func:`cross_validate` result."""
    return max(abs(x[2]) for x in cv.values())


def calibrate(base: HillBundle, traces: Sequence, candidate: str = "vmax+kc", *, fit_start_s: float = 0.002,
              dt_s: float = 1e-4, windows: dict | None = None, init: Sequence[float] | None = None
              ) -> CalibrationResult:
    """Fit the factors of ``candidate`` so that ``base`` follows the FE ``traces``.

    Parameters
    ----------
    base : the uncalibrated surrogate (normally with the matrix in parallel)
    traces : ``[(load_fraction, DataFrame)]`` FE load clamps (``time_s``, ``length_L0``)
    candidate : a key of :data:`CANDIDATES`
    fit_start_s : residuals start here (after the release step), s
    dt_s : time step of the surrogate's load clamps, s
    windows : ``{load_fraction: (t_a, t_b)}`` velocity windows of the FE (s) for
        ``velocity_errors``; None: not computed
    init : starting factors (default all 1)
    """
    import lmfit
    if not traces:
        raise CalibrationError("calibrate: no FE traces")
    data = _fit_data(traces, fit_start_s)
    names = parameter_names(base, candidate)
    x0 = np.ones(len(names)) if init is None else np.asarray(init, float)
    pars = lmfit.Parameters()
    for i, v in enumerate(x0):
        pars.add(f"s{i}", value=float(np.clip(v, *SCALE_BOUNDS)), min=SCALE_BOUNDS[0], max=SCALE_BOUNDS[1])

    def resid(pr):
        vals = [pr[f"s{i}"].value for i in range(len(names))]
        return _residual(calibrated_model(base, candidate, vals), data, dt_s)

    res = lmfit.minimize(resid, pars, method="leastsq", xtol=1e-10, ftol=1e-12)
    vals = tuple(float(res.params[f"s{i}"].value) for i in range(len(names)))
    se = tuple(float(res.params[f"s{i}"].stderr) if res.params[f"s{i}"].stderr is not None else math.nan
               for i in range(len(names)))
    model = calibrated_model(base, candidate, vals)
    errs = {}
    for p, df in traces:
        w = (windows or {}).get(p)
        if w is None:
            errs[float(p)] = math.nan
            continue
        T = float(df["time_s"].iloc[-1])
        errs[float(p)] = velocity_in_window(model, p, w, T, dt_s) / window_velocity(df, *w) - 1.0
    r = np.asarray(res.residual)
    return CalibrationResult(candidate=candidate, names=tuple(names), values=vals, stderr=se,
                             model=model, loads=tuple(float(p) for p, _ in traces),
                             velocity_errors=errs, rms_rel=float(np.sqrt(np.sum(r ** 2) / len(data))),
                             bic=float(res.bic), aic=float(res.aic), n_points=int(r.size),
                             nfev=int(res.nfev), success=bool(res.success))


def cross_validate(base: HillBundle, traces: Sequence, candidate: str, windows: dict, *,
                   fit_start_s: float = 0.002, dt_s: float = 1e-4, init=None) -> dict:
    """Leave-one-load-out predictions: ``{p: (V_pred, V_fe, rel_error, model)}`` with each load's
    velocity (in its FE window) predicted by a calibration made without that load."""
    out = {}
    for j, (p, df) in enumerate(traces):
        rest = [tr for k, tr in enumerate(traces) if k != j]
        r = calibrate(base, rest, candidate, fit_start_s=fit_start_s, dt_s=dt_s, init=init)
        T = float(df["time_s"].iloc[-1])
        v = velocity_in_window(r.model, p, windows[p], T, dt_s)
        v_fe = window_velocity(df, *windows[p])
        out[float(p)] = (v, v_fe, v / v_fe - 1.0, r.model)
    return out


def select_calibration(base: HillBundle, traces: Sequence, windows: dict, *, candidates=None,
                       fit_start_s: float = 0.002, dt_s: float = 1e-4, train_tol: float = 0.01,
                       cv_tol: float = 0.015, level: str = ""):
    """Calibrate every candidate set, cross-validate it, and choose (see the module docstring).

    Returns ``(chosen CalibrationResult, its cross_validate dict, table)``; the table (the
    ``calibration`` table of :mod:`homogenize.schemas`) has one row per candidate and factor:
    ``level, candidate, parameter, value, stderr, n_params, rms_rel, max_abs_train_error,
    max_abs_cv_error, bic, chosen``.
    """
    if len(traces) < 3:
        raise CalibrationError(f"select_calibration: {level or 'level'}: needs at least 3 load clamps "
                               f"for a held-out check, got {len(traces)}")
    cands = list(candidates or CANDIDATES)
    fits, cvs, rows = {}, {}, []
    for c in sorted(cands, key=lambda c: len(_kinds(c))):
        r = calibrate(base, traces, c, fit_start_s=fit_start_s, dt_s=dt_s, windows=windows)
        cv = cross_validate(base, traces, c, windows, fit_start_s=fit_start_s, dt_s=dt_s, init=r.values)
        fits[c], cvs[c] = r, cv
        rows.append({"candidate": c, "n_params": len(r.names), "rms_rel": r.rms_rel,
                     "max_abs_train_error": r.max_abs_velocity_error,
                     "max_abs_cv_error": max_abs_cv_error(cv), "bic": r.bic})
    ok = [row for row in rows if row["max_abs_train_error"] <= train_tol and row["max_abs_cv_error"] <= cv_tol]
    best = ok[0] if ok else min(rows, key=lambda row: row["max_abs_cv_error"])
    c = best["candidate"]
    table = [{"level": level, "candidate": row["candidate"], "parameter": n, "value": v, "stderr": s,
              **{k: row[k] for k in ("n_params", "rms_rel", "max_abs_train_error", "max_abs_cv_error", "bic")},
              "chosen": int(row is best)}
             for row in rows
             for n, v, s in zip(fits[row["candidate"]].names, fits[row["candidate"]].values,
                                fits[row["candidate"]].stderr)]
    return fits[c], cvs[c], pd.DataFrame(table)
