"""Fit of Hill's force-velocity hyperbola and the power-velocity maximum (docs/theory.md section 5).

Model, with V >= 0 the shortening velocity in L0/s and P the nominal stress in kPa::

    P / P0 = (1 - V/Vmax) / (1 + k_c V/Vmax)            (stress space)
    V / Vmax = (1 - P/P0) / (1 + k_c P/P0)              (velocity space, the inverse)

(Hill's a/P0 = 1/k_c and b = Vmax/k_c.) :func:`fit_hill` least-squares fits P0,
Vmax and k_c (any subset free) with lmfit, minimising residuals either in stress
(``space="stress"``: P_model(V_i) - P_i) or in velocity (``space="velocity"``:
V_model(P_i) - V_i), with optional per-point weights multiplying the residuals.
Start values come from Hill's equation written linearly,
``P V = -a V - b P + (P0 + a) b``, which is exact for noiseless data.

Power maximum
-------------
With u = V/Vmax the normalised power (P/P0) u = u (1 - u) / (1 + k_c u) peaks where
``1 - 2u - k_c u^2 = 0``, i.e. with s = sqrt(1 + k_c)::

    u_opt = 1 / (1 + s),   P_opt/P0 = 1 / (1 + s),   max (P/P0)(V/Vmax) = 1 / (1 + s)^2

so ``Vopt = Vmax / (1 + s)`` (L0/s) and ``Pmax_norm = max_V (P/P0) V = Vmax / (1 + s)^2``
(L0/s). Both are also estimated from the data points (:func:`power_from_points`:
parabola through the largest sampled power and its two neighbours).

Examples
--------
>>> import numpy as np
>>> V = np.linspace(0.05, 0.9, 8)
>>> P = hill_stress(V, 145.0, 1.0, 8.53)
>>> fit = fit_hill(V, P)
>>> [round(x, 6) for x in (fit.P0_kPa, fit.Vmax_L0_per_s, fit.kc)]
[145.0, 1.0, 8.53]
>>> round(fit.Vopt_L0_per_s, 6), round(fit.Pmax_norm, 6)
(0.244674, 0.059865)
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from surrogate.hill import hill_hyperbola

__all__ = [
    "FitError",
    "HillFit",
    "PowerPoints",
    "hill_stress",
    "hill_velocity",
    "hill_power_optimum",
    "fit_hill",
    "power_from_points",
]

PARAMS = ("P0", "Vmax", "kc")


class FitError(ValueError):
    """A force-velocity fit cannot be set up or did not produce a result."""


def hill_stress(V_L0_per_s, P0_kPa: float, Vmax_L0_per_s: float, kc: float):
    """Stress (kPa) of the Hill hyperbola at shortening velocity V (L0/s).

    >>> float(hill_stress(0.0, 100.0, 2.0, 4.0)), float(hill_stress(2.0, 100.0, 2.0, 4.0))
    (100.0, 0.0)
    """
    u = np.asarray(V_L0_per_s, dtype=float) / Vmax_L0_per_s
    return P0_kPa * hill_hyperbola(u, float(kc))


def hill_velocity(P_kPa, P0_kPa: float, Vmax_L0_per_s: float, kc: float):
    """Shortening velocity (L0/s) of the Hill hyperbola at stress P (kPa), the inverse.

    >>> float(hill_velocity(hill_stress(0.3, 100.0, 2.0, 4.0), 100.0, 2.0, 4.0))
    0.3
    """
    p = np.asarray(P_kPa, dtype=float) / P0_kPa
    return Vmax_L0_per_s * hill_hyperbola(p, float(kc))


def hill_power_optimum(Vmax_L0_per_s: float, kc: float) -> tuple[float, float, float]:
    """Closed-form power maximum: (Vopt in L0/s, P_opt/P0, Pmax_norm in L0/s).

    >>> [round(x, 12) for x in hill_power_optimum(1.0, 3.0)]   # s = 2
    [0.333333333333, 0.333333333333, 0.111111111111]
    """
    s = math.sqrt(1.0 + kc)
    return Vmax_L0_per_s / (1.0 + s), 1.0 / (1.0 + s), Vmax_L0_per_s / (1.0 + s) ** 2


@dataclass(frozen=True)
class PowerPoints:
    """Power maximum of sampled force-velocity points.

    ``power_norm = (P/P0) V`` in L0/s; ``method`` is "parabolic" (vertex of the
    parabola through the largest sample and its neighbours) or "edge" (largest
    sample at the end of the sampled range: the maximum is not bracketed).
    """

    Vopt_L0_per_s: float
    Pmax_norm: float
    method: str

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def power_from_points(V_L0_per_s, P_kPa, P0_kPa: float) -> PowerPoints:
    """Optimal velocity and peak normalised power from data points.

    Examples
    --------
    >>> V = np.linspace(0.0, 1.0, 11)
    >>> r = power_from_points(V, 100.0 * (1 - V), 100.0)     # (1-V) V peaks at 0.5
    >>> round(r.Vopt_L0_per_s, 12), round(r.Pmax_norm, 12), r.method
    (0.5, 0.25, 'parabolic')
    """
    V = np.asarray(V_L0_per_s, dtype=float).ravel()
    P = np.asarray(P_kPa, dtype=float).ravel()
    if V.size != P.size or V.size == 0:
        raise FitError(f"power_from_points: need equal, non-zero numbers of V and P, got "
                       f"{V.size} and {P.size}")
    order = np.argsort(V, kind="stable")
    V, P = V[order], P[order]
    w = (P / P0_kPa) * V
    i = int(np.argmax(w))
    if i == 0 or i == V.size - 1:
        return PowerPoints(Vopt_L0_per_s=float(V[i]), Pmax_norm=float(w[i]), method="edge")
    c2, c1, c0 = np.polyfit(V[i - 1:i + 2] - V[i], w[i - 1:i + 2], 2)
    if not c2 < 0:
        return PowerPoints(Vopt_L0_per_s=float(V[i]), Pmax_norm=float(w[i]), method="edge")
    x = -c1 / (2 * c2)
    return PowerPoints(Vopt_L0_per_s=float(V[i] + x), Pmax_norm=float(c0 + c1 * x + c2 * x * x),
                       method="parabolic")


@dataclass(frozen=True)
class HillFit:
    """Result of :func:`fit_hill`; all values are plain floats / strings.

    Fixed parameters have ``_se`` 0 and their confidence limits equal to the value.
    ``ci_method`` is "conf_interval" (lmfit profile-likelihood intervals),
    "stderr_t" (stderr x Student t quantile) or "none". ``Vopt``/``Pmax_norm`` are the
    closed-form power maximum of the fitted curve (stderrs by the delta method);
    ``*_data`` the data-point estimate (normalised by the fitted P0).
    """

    P0_kPa: float
    P0_kPa_se: float
    P0_kPa_ci_low: float
    P0_kPa_ci_high: float
    Vmax_L0_per_s: float
    Vmax_L0_per_s_se: float
    Vmax_L0_per_s_ci_low: float
    Vmax_L0_per_s_ci_high: float
    kc: float
    kc_se: float
    kc_ci_low: float
    kc_ci_high: float
    Vopt_L0_per_s: float
    Vopt_L0_per_s_se: float
    Pmax_norm: float
    Pmax_norm_se: float
    Popt_over_P0: float
    Vopt_data_L0_per_s: float
    Pmax_norm_data: float
    power_data_method: str
    fit_space: str
    free_params: str
    weighted: bool
    n_points: int
    n_free: int
    dof: int
    chi_square: float
    redchi: float
    r_squared: float
    rmse: float
    conf_level: float
    ci_method: str
    success: bool
    message: str
    report: str = field(default="", repr=False, compare=False)

    def to_dict(self, report: bool = False) -> dict:
        """Flat dict for tables (the text ``report`` only if asked)."""
        d = dataclasses.asdict(self)
        if not report:
            d.pop("report")
        return d

    def stress(self, V_L0_per_s):
        """Fitted stress (kPa) at velocity V."""
        return hill_stress(V_L0_per_s, self.P0_kPa, self.Vmax_L0_per_s, self.kc)

    def velocity(self, P_kPa):
        """Fitted velocity (L0/s) at stress P."""
        return hill_velocity(P_kPa, self.P0_kPa, self.Vmax_L0_per_s, self.kc)


def _start_values(V, P, P0_fixed):
    """Start values from Hill's equation (P + a)(V + b) = (P0 + a) b, which is linear
    in the unknowns when written as P V = -a V - b P + P0 b (a = P0/k_c, b = Vmax/k_c)."""
    y = P * V
    if P0_fixed is None:
        A = np.column_stack([-V, -P, np.ones_like(V)])
        (a, b, c), *_ = np.linalg.lstsq(A, y, rcond=None)
        P0 = c / b if b != 0 else math.nan
    else:
        P0 = P0_fixed
        A = np.column_stack([-V, P0 - P])
        (a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
    kc = P0 / a if a != 0 else math.nan
    Vmax = b * kc
    return P0, Vmax, kc


def fit_hill(V_L0_per_s, P_kPa, *, P0_kPa: float | None = None, fixed=(), space: str = "stress",
             weights=None, kc_init: float | None = None, Vmax_init: float | None = None,
             conf_level: float = 0.95, conf_interval: bool = True,
             bounds: dict | None = None) -> HillFit:
    """Least-squares fit of the Hill hyperbola to force-velocity points.

    Parameters
    ----------
    V_L0_per_s : shortening velocities (L0/s, >= 0).
    P_kPa : stresses (kPa) of the same points (e.g. load_fraction * P0).
    P0_kPa : start value of P0, or its value when "P0" is in ``fixed`` (e.g. the
        measured isometric stress). Default: from the linearised Hill equation.
    fixed : names among ("P0", "Vmax", "kc") held fixed; start values for fixed
        Vmax / kc come from ``Vmax_init`` / ``kc_init`` (required then).
    space : "stress" (residual in P, kPa) or "velocity" (residual in V, L0/s).
    weights : optional per-point weights multiplying the residuals (e.g. 1/sigma).
    conf_level : probability of the confidence intervals.
    conf_interval : try lmfit's ``conf_interval``; falls back to stderr x t.
    bounds : optional {name: (min, max)}; defaults P0, Vmax > 0, 0 < kc < 1e4.

    Raises
    ------
    FitError : fewer points than free parameters, unknown names, bad inputs.

    Examples
    --------
    >>> V = np.array([0.0, 0.1, 0.2, 0.4, 0.6])
    >>> P = hill_stress(V, 130.0, 0.4, 16.0)
    >>> f = fit_hill(V[1:], P[1:], P0_kPa=130.0, fixed=["P0"], space="velocity")
    >>> round(f.Vmax_L0_per_s, 6), round(f.kc, 6), f.free_params
    (0.4, 16.0, 'Vmax+kc')
    """
    import lmfit

    if space not in ("stress", "velocity"):
        raise FitError(f"fit_hill: space must be 'stress' or 'velocity', got {space!r}")
    fixed = tuple(fixed)
    unknown = set(fixed) - set(PARAMS)
    if unknown:
        raise FitError(f"fit_hill: unknown fixed parameter(s) {sorted(unknown)}; use {PARAMS}")
    free = [p for p in PARAMS if p not in fixed]
    V = np.asarray(V_L0_per_s, dtype=float).ravel()
    P = np.asarray(P_kPa, dtype=float).ravel()
    if V.size != P.size:
        raise FitError(f"fit_hill: {V.size} velocities but {P.size} stresses")
    if not (np.isfinite(V).all() and np.isfinite(P).all()):
        raise FitError("fit_hill: non-finite velocity or stress")
    if V.size < len(free):
        raise FitError(f"fit_hill: {V.size} point(s) cannot determine {len(free)} free "
                       f"parameter(s) {free}")
    w = None
    if weights is not None:
        w = np.asarray(weights, dtype=float).ravel()
        if w.size != V.size or not np.isfinite(w).all() or (w < 0).any():
            raise FitError(f"fit_hill: weights must be {V.size} finite non-negative numbers")
    if "P0" in fixed and P0_kPa is None:
        raise FitError("fit_hill: P0 is fixed but P0_kPa was not given")
    for name, val in (("Vmax", Vmax_init), ("kc", kc_init)):
        if name in fixed and val is None:
            raise FitError(f"fit_hill: {name} is fixed but {name}_init was not given")

    with np.errstate(all="ignore"):
        try:
            s0 = _start_values(V, P, P0_kPa if "P0" in fixed else None)
        except np.linalg.LinAlgError:
            s0 = (math.nan,) * 3
    P0_0 = P0_kPa if P0_kPa is not None else s0[0]
    if not (np.isfinite(P0_0) and P0_0 > 0):
        P0_0 = 1.05 * float(np.max(P))
    Vm_0 = Vmax_init if Vmax_init is not None else s0[1]
    if not (np.isfinite(Vm_0) and Vm_0 > 0):
        Vm_0 = 1.5 * float(np.max(V)) if np.max(V) > 0 else 1.0
    kc_0 = kc_init if kc_init is not None else s0[2]
    if not (np.isfinite(kc_0) and 0 < kc_0 < 1e4):
        kc_0 = 4.0

    lim = {"P0": (1e-12, np.inf), "Vmax": (1e-12, np.inf), "kc": (1e-9, 1e4)}
    if bounds:
        bad = set(bounds) - set(PARAMS)
        if bad:
            raise FitError(f"fit_hill: unknown bound name(s) {sorted(bad)}")
        lim.update(bounds)
    pars = lmfit.Parameters()
    for name, val in (("P0", P0_0), ("Vmax", Vm_0), ("kc", kc_0)):
        lo, hi = lim[name]
        pars.add(name, value=float(min(max(val, lo), hi)), min=lo, max=hi, vary=name in free)

    def residual(p):
        P0v, Vmv, kcv = p["P0"].value, p["Vmax"].value, p["kc"].value
        if space == "stress":
            r = hill_stress(V, P0v, Vmv, kcv) - P
        else:
            r = hill_velocity(P, P0v, Vmv, kcv) - V
        return r * w if w is not None else r

    mini = lmfit.Minimizer(residual, pars, nan_policy="raise")
    res = mini.minimize(method="leastsq", xtol=1e-15, ftol=1e-15, max_nfev=20000)
    vals = {n: float(res.params[n].value) for n in PARAMS}
    n, nfree = V.size, len(free)
    dof = n - nfree
    resid = np.asarray(res.residual, dtype=float)
    chi2 = float(resid @ resid)
    redchi = chi2 / dof if dof > 0 else math.nan
    obs = P if space == "stress" else V
    ww = np.ones_like(obs) if w is None else w
    obs_mean = float(np.sum(ww ** 2 * obs) / np.sum(ww ** 2)) if np.sum(ww ** 2) > 0 else 0.0
    sst = float(np.sum(ww ** 2 * (obs - obs_mean) ** 2))
    r2 = 1.0 - chi2 / sst if sst > 0 else 1.0
    rmse = math.sqrt(chi2 / n)

    se = {}
    for nm in PARAMS:
        if nm not in free:
            se[nm] = 0.0
        elif dof <= 0:
            se[nm] = math.nan
        else:
            s = res.params[nm].stderr
            se[nm] = float(s) if s is not None and np.isfinite(s) else (0.0 if chi2 == 0 else math.nan)

    ci = {nm: (vals[nm], vals[nm]) for nm in PARAMS}
    ci_method = "none"
    if dof > 0 and free:
        got = False
        if conf_interval and chi2 > 1e-24 * max(1.0, float(obs @ obs)) and \
                all(np.isfinite(se[nm]) and se[nm] > 0 for nm in free):
            try:
                import warnings
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    cis = lmfit.conf_interval(mini, res, sigmas=[conf_level], maxiter=200)
                for nm in free:
                    lo_hi = [v for (_, v) in cis[nm]]
                    lo, hi = min(lo_hi), max(lo_hi)
                    if not (np.isfinite(lo) and np.isfinite(hi)):
                        raise ValueError("non-finite interval")
                    ci[nm] = (float(lo), float(hi))
                got = True
                ci_method = "conf_interval"
            except Exception:  # lmfit raises many kinds here; fall back below
                got = False
        if not got and all(np.isfinite(se[nm]) for nm in free):
            from scipy.stats import t as student_t
            q = float(student_t.ppf(0.5 + 0.5 * conf_level, dof))
            for nm in free:
                ci[nm] = (vals[nm] - q * se[nm], vals[nm] + q * se[nm])
            ci_method = "stderr_t"

    Vopt, popt, pmax = hill_power_optimum(vals["Vmax"], vals["kc"])
    # delta method on (Vmax, kc)
    s_ = math.sqrt(1.0 + vals["kc"])
    gV = np.array([1.0 / (1 + s_), -vals["Vmax"] / (1 + s_) ** 2 / (2 * s_)])
    gP = np.array([1.0 / (1 + s_) ** 2, -vals["Vmax"] / ((1 + s_) ** 3 * s_)])
    cov = np.zeros((2, 2))
    idx = {nm: i for i, nm in enumerate(res.var_names)}
    if any(nm in free for nm in ("Vmax", "kc")):
        if res.covar is not None and dof > 0:
            for a_i, a in enumerate(("Vmax", "kc")):
                for b_i, b in enumerate(("Vmax", "kc")):
                    if a in idx and b in idx:
                        cov[a_i, b_i] = res.covar[idx[a], idx[b]]
        elif chi2 > 0 or dof <= 0:
            cov[:] = math.nan
    Vopt_se = float(math.sqrt(max(gV @ cov @ gV, 0.0))) if np.isfinite(cov).all() else math.nan
    pmax_se = float(math.sqrt(max(gP @ cov @ gP, 0.0))) if np.isfinite(cov).all() else math.nan

    pw = power_from_points(V, P, vals["P0"])
    report = lmfit.fit_report(res)
    return HillFit(
        P0_kPa=vals["P0"], P0_kPa_se=se["P0"],
        P0_kPa_ci_low=ci["P0"][0], P0_kPa_ci_high=ci["P0"][1],
        Vmax_L0_per_s=vals["Vmax"], Vmax_L0_per_s_se=se["Vmax"],
        Vmax_L0_per_s_ci_low=ci["Vmax"][0], Vmax_L0_per_s_ci_high=ci["Vmax"][1],
        kc=vals["kc"], kc_se=se["kc"], kc_ci_low=ci["kc"][0], kc_ci_high=ci["kc"][1],
        Vopt_L0_per_s=float(Vopt), Vopt_L0_per_s_se=Vopt_se, Pmax_norm=float(pmax),
        Pmax_norm_se=pmax_se, Popt_over_P0=float(popt),
        Vopt_data_L0_per_s=pw.Vopt_L0_per_s, Pmax_norm_data=pw.Pmax_norm,
        power_data_method=pw.method,
        fit_space=space, free_params="+".join(free) if free else "none", weighted=w is not None,
        n_points=int(n), n_free=int(nfree), dof=int(dof),
        chi_square=chi2, redchi=float(redchi), r_squared=float(r2), rmse=float(rmse),
        conf_level=float(conf_level), ci_method=ci_method,
        success=bool(res.success), message=str(res.message), report=report)
