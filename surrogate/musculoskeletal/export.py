"""Export a surrogate bundle to OpenSim and MuJoCo muscle models, with the fit error.

A :class:`~surrogate.bundle.HillBundle` (the calibrated bundle, a single fibre type, or
its units one by one) becomes the parameters of a tool's muscle model:

- **mapped** from the three-element law: max isometric force F0 = sum phi_i P0_i x area;
  optimal fibre length = lambda_opt L0 / (1 + k) (the CE); tendon slack length
  = k L0 / (1 + k) (the SE); tendon strain at F0 = the strain at which the units' SEs in
  parallel carry F0 (about 0.32: the SE is very compliant);
- **fitted** (scipy ``least_squares``, forces relative to the surrogate's isometric force
  at L0): the remaining curve parameters of the tool's model to the surrogate's steady
  curves, i.e. the isometric force-length curve at full activation and at activation
  0.01 (passive) over muscle-tendon lengths 0.6-1.4 L0, and the concentric
  force-velocity curve at L0 (zero to 0.95 of the fastest unit's Vmax).

The fit is done on the numpy twins of :mod:`surrogate.musculoskeletal.tool_models` (no tool needed);
:mod:`surrogate.musculoskeletal.tool_check` then loads the written files in OpenSim and MuJoCo and
compares the tools' own forces with the surrogate. Why scipy and not lmfit: the
surrogate package depends on numpy, numba and scipy only; lmfit would add nothing but
a dependency for a bounded least-squares fit.

What the tool families cannot follow (measured in the fit table):

- the PE of the three-element law spans CE + SE (the whole fibre); in OpenSim it is in
  the fibre only, in series with the tendon; its passive curve is fitted, not mapped;
- MuJoCo's ``<muscle>`` has a rigid tendon: the SE's recoil (about 7.5 % of L0 at P0)
  is absent, and its force-length curve in muscle-tendon length is fitted instead;
- DeGroote-Fregly's force-velocity curve has a fixed shape (only Vmax is free), and
  MuJoCo's is ``(1 + V)^2``: neither can take the bundle's k_c;
- Thelen's top speed scales as (0.25 + 0.75 a) with activation, the law's does not.

Examples
--------
>>> from surrogate import load_parameter_set
>>> from surrogate.bundle import HillBundle
>>> ps = load_parameter_set()
>>> hb = HillBundle.from_types(ps, {"fast": 0.48, "slow": 0.52}, area_um2=26517.3)
>>> fit = fit_tool_model("Thelen2003Muscle", hb)
>>> bool(fit.errors["force_velocity"]["max_abs"] < 0.05)
True
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from scipy.optimize import brentq, least_squares

from ..batch import MuscleBatch
from ..bundle import HillBundle
from ..params import ParameterError
from ..hill import f_l
from .tool_models import MILLARD_CURVES, TOOL_MODELS, DeGrooteFregly2016, Millard2012, MuJoCoMuscle, Thelen2003

__all__ = ["A_PASSIVE", "FitGrid", "ToolFit", "surrogate_steady_stress", "mapped_parameters",
           "fit_tool_model", "write_opensim_model", "write_mujoco_model", "export_musculoskeletal",
           "fit_rows", "parameter_rows", "OPENSIM_MODELS"]

#: activation of the "passive" force-length curve: Thelen's minimum activation (0.01)
A_PASSIVE = 0.01
#: OpenSim muscle models written by :func:`write_opensim_model`
OPENSIM_MODELS = ("Thelen2003Muscle", "DeGrooteFregly2016Muscle", "Millard2012EquilibriumMuscle")


def surrogate_steady_stress(bundle: HillBundle, activation, length_L0, velocity_L0_per_s) -> np.ndarray:
    """Steady bundle stress (kPa): every unit at constant SE length, plus the matrix if any.

    ``velocity_L0_per_s`` is the lengthening velocity (negative in shortening); arrays
    broadcast. Each unit solves P_SE = P0 a f_l(lm) f_v((1+k) v) at fibre stretch
    ``length_L0``: :meth:`surrogate.batch.MuscleBatch.steady_stress` of the bundle
    (:meth:`~surrogate.batch.MuscleBatch.from_bundle`), one bundle per state, the same
    surrogate a musculoskeletal user evaluates.
    """
    a, L, v = np.broadcast_arrays(*(np.asarray(x, float) for x in (activation, length_L0, velocity_L0_per_s)))
    if a.size == 0:
        return np.zeros(a.shape)
    batch = MuscleBatch.from_bundle(bundle, np.broadcast_to(bundle.phi, (a.size, bundle.phi.size)))
    return batch.steady_stress(L.ravel(), v.ravel(), a.ravel()).reshape(a.shape)


@dataclass(frozen=True)
class FitGrid:
    """The states the tool models are fitted and checked at."""

    lengths_L0: np.ndarray
    velocities_L0_per_s: np.ndarray      #: lengthening velocity (<= 0: the concentric range)

    @classmethod
    def for_bundle(cls, bundle: HillBundle, n_lengths: int = 33, n_velocities: int = 25) -> "FitGrid":
        vtop = 0.95 * max(u.Vmax_L0_per_s for u in bundle.units)
        return cls(np.linspace(0.6, 1.4, n_lengths), -np.linspace(0.0, vtop, n_velocities))

    def states(self) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """(activation, length, velocity) arrays of each fitted curve."""
        L, v = self.lengths_L0, self.velocities_L0_per_s
        return {"force_length": (np.ones_like(L), L, np.zeros_like(L)),
                "force_length_passive": (np.full_like(L, A_PASSIVE), L, np.zeros_like(L)),
                "force_velocity": (np.ones_like(v), np.ones_like(v), v)}


@dataclass(frozen=True)
class ToolFit:
    """A tool muscle model fitted to a surrogate bundle.

    ``model`` is the numpy twin (forces / F0); ``F0_N``, ``L0_m`` give the SI scale;
    ``errors[curve]`` has ``max_abs`` and ``rms`` of (tool - surrogate) / F_iso, F_iso
    the surrogate's isometric force at L0 (``P_iso_kPa`` x area).
    """

    muscle_model: str
    name: str
    model: object
    F0_N: float
    L0_m: float
    P_iso_kPa: float
    P0_kPa: float
    errors: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    fitted: tuple = ()

    @property
    def F_iso_N(self) -> float:
        return self.F0_N * self.P_iso_kPa / self.P0_kPa

    def tool_force_N(self, activation, length_L0, velocity_L0_per_s) -> np.ndarray:
        return self.F0_N * self.model.steady_force(activation, length_L0, velocity_L0_per_s)


def _area_m2(bundle: HillBundle, area_m2: float | None) -> float:
    if area_m2 is None:
        if bundle.area_um2 is None:
            raise ParameterError("musculoskeletal export: the bundle has no area_um2; pass area_m2")
        area_m2 = bundle.area_um2 * 1e-12
    if not (math.isfinite(area_m2) and area_m2 > 0):
        raise ParameterError(f"musculoskeletal export: area_m2 = {area_m2!r} violates rule > 0")
    return float(area_m2)


def _tendon_strain_at_P0(bundle: HillBundle) -> float:
    """Strain at which the units' SEs in parallel carry sum phi_i P0_i."""
    P0 = float(bundle.phi @ bundle.P[:, 0])
    f = lambda e: sum(phi * u.beta_kPa * math.expm1(u.alpha * e) for phi, u in zip(bundle.phi, bundle.units)) - P0
    return brentq(f, 0.0, 10.0, xtol=1e-14)


def mapped_parameters(muscle_model: str, bundle: HillBundle):
    """The tool model with its mapped parameters and the starting values of the fitted ones."""
    phi, U = bundle.phi, bundle.units
    mean = lambda attr: float(sum(f * getattr(u, attr) for f, u in zip(phi, U)))
    k = mean("k")
    lopt = mean("lambda_opt") / (1.0 + k)
    slack = k / (1.0 + k)
    vmax = float(sum(f * abs(u.rmax_per_s) / u.lambda_opt for f, u in zip(phi, U)))   # lopt / s
    eps0 = _tendon_strain_at_P0(bundle)
    if muscle_model == "Thelen2003Muscle":
        return Thelen2003(lopt_L0=lopt, tendon_slack_L0=slack, vmax=vmax, FmaxTendonStrain=eps0,
                          KshapeActive=0.45, FmaxMuscleStrain=0.6, KshapePassive=4.0,
                          Af=1.0 / mean("k_c"), Flen=mean("fv_ecc_max"))
    if muscle_model == "DeGrooteFregly2016Muscle":
        return DeGrooteFregly2016(lopt_L0=lopt, tendon_slack_L0=slack, vmax=vmax,
                                  tendon_strain_at_one_norm_force=eps0,
                                  passive_fiber_strain_at_one_norm_force=0.6, active_force_width_scale=1.0)
    if muscle_model == "muscle":
        return MuJoCoMuscle(lopt_L0=1.0, lmin=0.5, lmax=1.6, vmax=vmax * lopt, fpmax=1.3,
                            fvmax=mean("fv_ecc_max"))
    raise ParameterError(f"unknown muscle model {muscle_model!r}; known: {sorted(TOOL_MODELS)}")


_BOUNDS = {"KshapeActive": (0.02, 5.0), "FmaxMuscleStrain": (0.05, 5.0), "KshapePassive": (0.5, 20.0),
           "Af": (0.01, 2.0), "vmax": (0.05, 50.0), "passive_fiber_strain_at_one_norm_force": (0.05, 5.0),
           "active_force_width_scale": (0.2, 5.0), "lopt_L0": (0.5, 1.5), "lmin": (0.05, 0.95),
           "lmax": (1.05, 3.0), "fpmax": (0.0, 20.0), "force_scale": (0.5, 1.5)}


def _errors(fit_model, bundle, grid, F_iso_rel, targets) -> dict:
    out = {}
    for name, (a, L, v) in grid.states().items():
        r = (fit_model.steady_force(a, L, v) - targets[name]) / F_iso_rel
        out[name] = {"max_abs": float(np.max(np.abs(r))), "rms": float(np.sqrt(np.mean(r * r)))}
    return out


def fit_tool_model(muscle_model: str, bundle: HillBundle, *, name: str = "bundle",
                   L0_m: float | None = None, area_m2: float | None = None,
                   grid: FitGrid | None = None) -> ToolFit:
    """Map and fit one tool muscle model (``Thelen2003Muscle``, ``DeGrooteFregly2016Muscle``,
    ``Millard2012EquilibriumMuscle`` or MuJoCo's ``muscle``) to ``bundle``'s steady curves (see
    the module docstring). Millard's curves are OpenSim's splines: its fit needs ``opensim``."""
    grid = grid or FitGrid.for_bundle(bundle)
    P0 = bundle.P0_param_kPa                       # per total area (fibres and any ECM), as area_m2
    targets = {n: surrogate_steady_stress(bundle, *s) / P0 for n, s in grid.states().items()}
    P_iso = float(surrogate_steady_stress(bundle, 1.0, 1.0, 0.0))
    L0 = bundle.L0_um * 1e-6 if L0_m is None else float(L0_m)
    F0 = P0 * 1e3 * _area_m2(bundle, area_m2)
    if muscle_model == "Millard2012EquilibriumMuscle":
        model, fitted = _fit_millard(bundle, P_iso)
        return ToolFit(muscle_model, name, model, F0, L0, P_iso, P0,
                       _errors(model, bundle, grid, P_iso / P0, targets), fitted)
    start = mapped_parameters(muscle_model, bundle)
    names = start.FITTED
    x0 = np.array([getattr(start, n) for n in names], float)
    lo, hi = (np.array([_BOUNDS[n][i] for n in names]) for i in (0, 1))
    x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)

    def resid(x):
        m = start.replace(**dict(zip(names, x)))
        return np.concatenate([(m.steady_force(*s) - targets[n]) for n, s in grid.states().items()]) * (P0 / P_iso)

    sol = least_squares(resid, x0, bounds=(lo, hi), x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    model = start.replace(**dict(zip(names, map(float, sol.x))))
    return ToolFit(muscle_model, name, model, F0, L0, P_iso, P0,
                   _errors(model, bundle, grid, P_iso / P0, targets), names)


#: Millard curve properties fitted (the others are mapped or OpenSim's defaults)
_MILLARD_FITTED = {
    "ForceVelocityCurve": ("concentric_slope_at_vmax", "concentric_slope_near_vmax", "isometric_slope",
                           "concentric_curviness"),
    "ActiveForceLengthCurve": ("min_norm_active_fiber_length", "transition_norm_fiber_length",
                               "max_norm_active_fiber_length", "shallow_ascending_slope"),
    "TendonForceLengthCurve": ("stiffness_at_one_norm_force", "norm_force_at_toe_end", "curviness"),
    "FiberForceLengthCurve": ("strain_at_one_norm_force", "stiffness_at_low_force", "stiffness_at_one_norm_force",
                              "curviness"),
}


#: starting (and unfitted) Millard curve properties: OpenSim's defaults, except the minimum
#: active force-length value (0.01 instead of 0.1: the law's f_l is 0 below lambda_min, and the
#: undamped form needs it > 0) and non-zero slopes at +-vmax (the undamped form inverts f_v)
_MILLARD_START = {
    "ActiveForceLengthCurve": {"min_norm_active_fiber_length": 0.47 - 0.0259, "transition_norm_fiber_length": 0.73,
                               "max_norm_active_fiber_length": 1.8123, "shallow_ascending_slope": 0.8616,
                               "minimum_value": 0.01},
    "ForceVelocityCurve": {"concentric_slope_at_vmax": 0.05, "concentric_slope_near_vmax": 0.25, "isometric_slope": 5.0,
                           "eccentric_slope_at_vmax": 0.075, "eccentric_slope_near_vmax": 0.15,
                           "max_eccentric_velocity_force_multiplier": 1.4, "concentric_curviness": 0.6,
                           "eccentric_curviness": 0.9},
    "FiberForceLengthCurve": {"strain_at_zero_force": 0.0, "strain_at_one_norm_force": 0.7,
                              "stiffness_at_low_force": 0.2, "stiffness_at_one_norm_force": 2.0 / 0.7, "curviness": 0.75},
    "TendonForceLengthCurve": {"strain_at_one_norm_force": 0.049, "stiffness_at_one_norm_force": 1.375 / 0.049,
                               "norm_force_at_toe_end": 2.0 / 3.0, "curviness": 0.5},
}


def fit_opensim_curve(osim_class: str, props: dict, names, x0, lo, hi, arg, target, scale=1.0):
    """Least squares of one OpenSim curve object's ``names`` (``arg`` -> value) to ``target``."""
    import opensim as osim
    order = MILLARD_CURVES[osim_class]

    def curve(x):
        p = {**props, **dict(zip(names, x))}
        return getattr(osim, osim_class)(*(float(p[n]) for n in order))

    def resid(x):
        try:
            c = curve(x)
        except RuntimeError:                       # OpenSim refused the combination: steer away
            return np.full(len(arg), 10.0)
        return np.array([c.calcValue(float(scale * u)) for u in arg]) - target

    sol = least_squares(resid, x0, bounds=(lo, hi), xtol=1e-10, ftol=1e-10)
    return {**props, **dict(zip(names, map(float, sol.x)))}


def _fit_millard(bundle: HillBundle, P_iso: float):
    """Millard2012 without damping, curve by curve against the law's elements: CE force-length
    (f_l over l / lopt), tendon (the units' SEs in parallel), PE (4 P0 (lambda_f - 1)^2 over
    the fibre's own length, lambda_f = (l~ lambda_opt + k)/(1+k): the SE is slack when the PE
    alone carries load), and the bundle's steady force-velocity curve at L0 (with vmax)."""
    import opensim as osim
    osim.Logger.setLevelString("error")
    phi, U = bundle.phi, bundle.units
    mean = lambda attr: float(sum(f * getattr(u, attr) for f, u in zip(phi, U)))
    k, lam = mean("k"), mean("lambda_opt")
    P0 = float(phi @ bundle.P[:, 0])
    eps0 = _tendon_strain_at_P0(bundle)
    d = {k_: dict(v_) for k_, v_ in _MILLARD_START.items()}
    d["ForceVelocityCurve"]["max_eccentric_velocity_force_multiplier"] = mean("fv_ecc_max")
    d["TendonForceLengthCurve"]["strain_at_one_norm_force"] = eps0
    d["FiberForceLengthCurve"]["strain_at_zero_force"] = 1.0 / lam - 1.0   # PE slack at lambda_f = 1
    # CE force-length
    ln = np.linspace(0.45, 1.9, 59)
    t_fl = sum(f * u.P0_kPa * np.array([f_l(x * lam, p)[0] for x in ln]) for f, u, p in zip(phi, U, bundle.P)) / P0
    d["ActiveForceLengthCurve"] = fit_opensim_curve("ActiveForceLengthCurve", d["ActiveForceLengthCurve"],
                                             _MILLARD_FITTED["ActiveForceLengthCurve"], [0.45, 0.75, 1.8, 0.8],
                                             [0.1, 0.46, 1.05, 0.0], [0.9, 0.99, 3.0, 0.99], ln, t_fl)
    # tendon
    eps = np.linspace(0.0, 1.2 * eps0, 40)
    t_t = sum(f * u.beta_kPa * np.expm1(u.alpha * eps) for f, u in zip(phi, U)) / P0
    d["TendonForceLengthCurve"] = fit_opensim_curve("TendonForceLengthCurve", d["TendonForceLengthCurve"],
                                             _MILLARD_FITTED["TendonForceLengthCurve"], [2.0 / eps0, 0.3, 0.5],
                                             [1.01 / eps0, 0.02, 0.0], [20.0 / eps0, 0.98, 1.0], 1.0 + eps, t_t)
    # PE over the fibre's own normalised length
    l1 = (1.5 * (1.0 + k) - k) / lam                       # 4 (lambda_f - 1)^2 = 1 at lambda_f = 1.5
    lf_ = np.linspace(1.0 / lam, (1.6 * (1.0 + k) - k) / lam, 40)
    t_pe = 4.0 * np.maximum((lf_ * lam + k) / (1.0 + k) - 1.0, 0.0) ** 2
    span = l1 - 1.0 / lam
    d["FiberForceLengthCurve"] = fit_opensim_curve("FiberForceLengthCurve", d["FiberForceLengthCurve"],
                                            _MILLARD_FITTED["FiberForceLengthCurve"],
                                            [l1 - 1.0, 0.2 / span, 2.0 / span, 0.5],
                                            [1.0 / lam - 1.0 + 0.05, 1e-3 / span, 1.01 / span, 0.0],
                                            [3.0, 0.99 / span, 20.0 / span, 1.0], lf_, t_pe)
    # force-velocity (with vmax) against the bundle's steady curve at L0
    lopt = lam / (1.0 + k)
    vtop = 0.95 * max(u.Vmax_L0_per_s for u in U)
    v = -np.linspace(0.0, vtop, 25)
    t_fv = surrogate_steady_stress(bundle, 1.0, 1.0, v) / P_iso
    vmax0 = float(sum(f * abs(u.rmax_per_s) / u.lambda_opt for f, u in zip(phi, U)))
    fvp = dict(d["ForceVelocityCurve"])
    names = ("vmax",) + _MILLARD_FITTED["ForceVelocityCurve"]
    order = MILLARD_CURVES["ForceVelocityCurve"]

    def resid(x):
        p = {**fvp, **dict(zip(names[1:], x[1:]))}
        try:
            c = osim.ForceVelocityCurve(*(float(p[n]) for n in order))
        except RuntimeError:
            return np.full(v.size, 10.0)
        return np.array([c.calcValue(float(u / (lopt * x[0]))) for u in v]) - t_fv

    sol = least_squares(resid, [vmax0, 0.05, 0.2, 5.0, 0.3], bounds=([0.05, 1e-3, 0.011, 1.01, 0.0],
                                                                        [50.0, 0.5, 0.99, 50.0, 1.0]),
                        xtol=1e-10, ftol=1e-10)
    d["ForceVelocityCurve"] = {**fvp, **dict(zip(names[1:], map(float, sol.x[1:])))}
    model = Millard2012(lopt_L0=lopt, tendon_slack_L0=k / (1.0 + k), vmax=float(sol.x[0]), curves=d)
    fitted = ("vmax",) + tuple(f"{c}.{p}" for c, ps in _MILLARD_FITTED.items() for p in ps)
    return model, fitted


# ---------------------------------------------------------------------------- writers
def _g(x: float) -> str:
    return f"{x:.10g}"


def _error_lines(fits: Sequence[ToolFit]) -> list[str]:
    out = ["Fit error, (tool - surrogate) / isometric force at L0, max |.| and rms:"]
    for f in fits:
        out.append(f"  {f.name} ({f.muscle_model}): " + "; ".join(
            f"{c} {e['max_abs']:.4f} / {e['rms']:.4f}" for c, e in f.errors.items()))
    return out


def slider_path_xml(ind: str) -> str:
    """The two-point path of a slider-model muscle (ground origin to the body ``load``)."""
    return (f"{ind}<GeometryPath name=\"path\">\n{ind}\t<PathPointSet>\n{ind}\t\t<objects>\n"
            f"{ind}\t\t\t<PathPoint name=\"origin\">\n{ind}\t\t\t\t<socket_parent_frame>/ground"
            f"</socket_parent_frame>\n{ind}\t\t\t\t<location>0 0 0</location>\n{ind}\t\t\t</PathPoint>\n"
            f"{ind}\t\t\t<PathPoint name=\"insertion\">\n{ind}\t\t\t\t<socket_parent_frame>/bodyset/load"
            f"</socket_parent_frame>\n{ind}\t\t\t\t<location>0 0 0</location>\n{ind}\t\t\t</PathPoint>\n"
            f"{ind}\t\t</objects>\n{ind}\t</PathPointSet>\n{ind}</GeometryPath>\n")


def _opensim_muscle(f: ToolFit) -> str:
    m, L0, ind = f.model, f.L0_m, "\t\t\t\t\t"
    props = {"max_isometric_force": f.F0_N, "optimal_fiber_length": m.lopt_L0 * L0,
             "tendon_slack_length": m.tendon_slack_L0 * L0, "pennation_angle_at_optimal": 0.0,
             "max_contraction_velocity": m.vmax}
    if f.muscle_model == "Thelen2003Muscle":
        props.update(FmaxTendonStrain=m.FmaxTendonStrain, FmaxMuscleStrain=m.FmaxMuscleStrain,
                     KshapeActive=m.KshapeActive, KshapePassive=m.KshapePassive, Af=m.Af, Flen=m.Flen,
                     fv_linear_extrap_threshold=m.fv_linear_extrap_threshold,
                     minimum_activation=m.minimum_activation)
        head = f"{ind[:-1]}<Thelen2003Muscle name=\"{f.name}\">\n{ind}<min_control>{A_PASSIVE}</min_control>\n"
    elif f.muscle_model == "Millard2012EquilibriumMuscle":
        props.update(fiber_damping=0.0, minimum_activation=A_PASSIVE, ignore_tendon_compliance="false")
        head = f"{ind[:-1]}<Millard2012EquilibriumMuscle name=\"{f.name}\">\n{ind}<min_control>{A_PASSIVE}</min_control>\n"
        curves = "".join(f"{ind}<{c} name=\"{f.name}_{c}\">\n" + "".join(
            f"{ind}\t<{p}>{_g(m.curves[c][p])}</{p}>\n" for p in ps) + f"{ind}</{c}>\n"
            for c, ps in MILLARD_CURVES.items())
        body = "".join(f"{ind}<{k}>{v if isinstance(v, str) else _g(v)}</{k}>\n" for k, v in props.items())
        return head + f"{ind}<max_control>1</max_control>\n" + slider_path_xml(ind) + body + curves + \
            f"{ind[:-1]}</{f.muscle_model}>\n"
    else:
        props.update(tendon_strain_at_one_norm_force=m.tendon_strain_at_one_norm_force,
                     passive_fiber_strain_at_one_norm_force=m.passive_fiber_strain_at_one_norm_force,
                     active_force_width_scale=m.active_force_width_scale, fiber_damping=0.0,
                     ignore_tendon_compliance="false", tendon_compliance_dynamics_mode="explicit")
        head = f"{ind[:-1]}<DeGrooteFregly2016Muscle name=\"{f.name}\">\n{ind}<min_control>0</min_control>\n"
    body = "".join(f"{ind}<{k}>{v if isinstance(v, str) else _g(v)}</{k}>\n" for k, v in props.items())
    return head + f"{ind}<max_control>1</max_control>\n" + slider_path_xml(ind) + body + \
        f"{ind[:-1]}</{f.muscle_model}>\n"


def slider_document(muscles_xml: str, L0_m: float, comment: str, *, body_mass_kg: float = 1e-3) -> str:
    """An OpenSim 4 model document: a body ``load`` on a slider joint (coordinate ``length``, the
    muscle-tendon length in m, default ``L0_m``, along ground x) with the muscles of
    ``muscles_xml`` (their paths from ground to ``load``: :func:`slider_path_xml`)."""
    L0 = L0_m
    comment = comment.replace("--", "- -")
    text = ("<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n<!--\n" + comment + "\n-->\n"
            "<OpenSimDocument Version=\"40600\">\n\t<Model name=\"bundle_slider\">\n"
            "\t\t<gravity>0 0 0</gravity>\n\t\t<BodySet name=\"bodyset\">\n\t\t\t<objects>\n"
            f"\t\t\t\t<Body name=\"load\">\n\t\t\t\t\t<mass>{_g(body_mass_kg)}</mass>\n"
            "\t\t\t\t\t<mass_center>0 0 0</mass_center>\n"
            f"\t\t\t\t\t<inertia>{_g(body_mass_kg * 1e-6)} {_g(body_mass_kg * 1e-6)} {_g(body_mass_kg * 1e-6)} 0 0 0"
            "</inertia>\n\t\t\t\t</Body>\n\t\t\t</objects>\n\t\t</BodySet>\n"
            "\t\t<JointSet name=\"jointset\">\n\t\t\t<objects>\n\t\t\t\t<SliderJoint name=\"slider\">\n"
            "\t\t\t\t\t<socket_parent_frame>ground_offset</socket_parent_frame>\n"
            "\t\t\t\t\t<socket_child_frame>load_offset</socket_child_frame>\n"
            "\t\t\t\t\t<coordinates>\n\t\t\t\t\t\t<Coordinate name=\"length\">\n"
            f"\t\t\t\t\t\t\t<default_value>{_g(L0)}</default_value>\n"
            f"\t\t\t\t\t\t\t<range>{_g(0.3 * L0)} {_g(2.0 * L0)}</range>\n"
            "\t\t\t\t\t\t</Coordinate>\n\t\t\t\t\t</coordinates>\n\t\t\t\t\t<frames>\n"
            + "".join(f"\t\t\t\t\t\t<PhysicalOffsetFrame name=\"{n}_offset\">\n"
                      f"\t\t\t\t\t\t\t<socket_parent>{p}</socket_parent>\n"
                      "\t\t\t\t\t\t\t<translation>0 0 0</translation>\n\t\t\t\t\t\t\t<orientation>0 0 0"
                      "</orientation>\n\t\t\t\t\t\t</PhysicalOffsetFrame>\n"
                      for n, p in (("ground", "/ground"), ("load", "/bodyset/load")))
            + "\t\t\t\t\t</frames>\n\t\t\t\t</SliderJoint>\n\t\t\t</objects>\n\t\t</JointSet>\n"
            "\t\t<ForceSet name=\"forceset\">\n\t\t\t<objects>\n"
            + muscles_xml
            + "\t\t\t</objects>\n\t\t</ForceSet>\n\t</Model>\n</OpenSimDocument>\n")
    return text


def write_opensim_model(path, fits: Sequence[ToolFit], *, body_mass_kg: float = 1e-3,
                        header: str = "") -> Path:
    """Write an OpenSim 4 model: a body ``load`` on a slider joint (coordinate ``length``, the
    muscle-tendon length in m, along ground x) pulled towards the origin by the muscles of
    ``fits`` (all of one OpenSim model type, e.g. the bundle or its units in parallel)."""
    if not fits or len({f.muscle_model for f in fits}) != 1 or fits[0].muscle_model not in OPENSIM_MODELS:
        raise ParameterError(f"write_opensim_model: needs fits of one of {OPENSIM_MODELS}")
    comment = "\n".join(["Written by surrogate.musculoskeletal (fibre-fem-hill) from the surrogate bundle.",
                         *header.splitlines(), *_error_lines(fits)])
    text = slider_document("".join(_opensim_muscle(f) for f in fits), fits[0].L0_m, comment,
                           body_mass_kg=body_mass_kg)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def write_mujoco_model(path, fits: Sequence[ToolFit], *, body_mass_kg: float = 1e-3,
                       timestep_s: float = 1e-5, header: str = "") -> Path:
    """Write an MJCF model: a body on a slide joint ``length`` (qpos = muscle-tendon length, m)
    and one ``<muscle>`` actuator per fit (joint transmission, gear -1: it pulls towards 0)."""
    if not fits or any(f.muscle_model != "muscle" for f in fits):
        raise ParameterError("write_mujoco_model: needs fits of MuJoCo's 'muscle' model")
    L0 = fits[0].L0_m
    comment = "\n".join(["Written by surrogate.musculoskeletal (fibre-fem-hill) from the surrogate bundle.",
                         "MuJoCo muscle: rigid tendon; qpos of joint 'length' is the muscle-tendon length (m).",
                         *header.splitlines(), *_error_lines(fits)]).replace("--", "- -")
    acts = []
    for f in fits:
        m = f.model
        lr = (0.5 * m.lopt_L0 * L0, 1.5 * m.lopt_L0 * L0)       # range 0.5-1.5 -> L0_mj = lopt
        acts.append(f"    <muscle name=\"{f.name}\" joint=\"length\" gear=\"1\" range=\"0.5 1.5\" "
                    f"lengthrange=\"{_g(lr[0])} {_g(lr[1])}\" force=\"{_g(f.F0_N * m.force_scale)}\" "
                    f"lmin=\"{_g(m.lmin)}\" lmax=\"{_g(m.lmax)}\" vmax=\"{_g(m.vmax)}\" "
                    f"fpmax=\"{_g(m.fpmax)}\" fvmax=\"{_g(m.fvmax)}\" ctrllimited=\"true\" ctrlrange=\"0 1\"/>")
    text = ("<!--\n" + comment + "\n-->\n<mujoco model=\"bundle_slider\">\n"
            f"  <option timestep=\"{_g(timestep_s)}\" gravity=\"0 0 0\" integrator=\"implicitfast\"/>\n"
            "  <worldbody>\n    <body name=\"load\">\n"
            f"      <joint name=\"length\" type=\"slide\" axis=\"1 0 0\" ref=\"0\" range=\"{_g(0.3 * L0)} {_g(2 * L0)}\"/>\n"
            f"      <inertial pos=\"0 0 0\" mass=\"{_g(body_mass_kg)}\" diaginertia=\"1e-9 1e-9 1e-9\"/>\n"
            "    </body>\n  </worldbody>\n  <actuator>\n" + "\n".join(acts) + "\n  </actuator>\n</mujoco>\n")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def export_musculoskeletal(bundle: HillBundle, out_dir, *, per_unit: bool = False,
                           area_m2: float | None = None, header: str = "") -> dict:
    """Fit every tool model and write ``opensim/bundle_<model>.osim`` and ``mujoco/bundle.xml``.

    With ``per_unit`` the files also hold one muscle per unit (named by the unit, its area
    its share of the bundle's total area; a bundle's ECM is in the bundle muscle only), in parallel. Millard2012EquilibriumMuscle is written where
    ``opensim`` imports (its curves are fitted through OpenSim's objects). Returns
    ``{"fits": [...], "files": [...], "skipped": [reasons]}``.
    """
    out = Path(out_dir)
    area = _area_m2(bundle, area_m2)
    parts = [("bundle", bundle, area)]
    if per_unit:
        parts += [(n, HillBundle([u], [1.0], names=[n], L0_um=bundle.L0_um, matrix=bundle.matrix), area * phi)
                  for n, u, phi in zip(bundle.names, bundle.units, bundle.phi_total)]
    fits, files, skipped = [], [], []
    import importlib.util
    have_opensim = importlib.util.find_spec("opensim") is not None
    for model in (*OPENSIM_MODELS, "muscle"):
        if model == "Millard2012EquilibriumMuscle" and not have_opensim:
            skipped.append(f"{model}: its curves are OpenSim's splines, fitted with opensim, which is not "
                           f"installed (pip install -e \".[musculoskeletal]\")")
            continue
        fs = [fit_tool_model(model, b, name=n, area_m2=a) for n, b, a in parts]
        fits += fs
        if model == "muscle":
            files.append(write_mujoco_model(out / "mujoco" / "bundle.xml", fs, header=header))
        else:
            files.append(write_opensim_model(out / "opensim" / f"bundle_{model}.osim", fs, header=header))
    return {"fits": fits, "files": files, "skipped": skipped}


def fit_rows(fits: Sequence[ToolFit]) -> list[dict]:
    """Rows of ``musculoskeletal_fit.csv``: one per fit and curve."""
    return [{"tool": _tool(f), "muscle_model": f.muscle_model, "muscle": f.name, "curve": c,
             "max_abs_error": e["max_abs"], "rms_error": e["rms"]}
            for f in fits for c, e in f.errors.items()]


def parameter_rows(fits: Sequence[ToolFit]) -> list[dict]:
    """Rows of ``musculoskeletal_params.csv``: every parameter written, mapped or fitted
    (lengths in L0 as in the twins; the files hold them in m, forces in N)."""
    rows = []
    for f in fits:
        base = {"tool": _tool(f), "muscle_model": f.muscle_model, "muscle": f.name}
        rows.append({**base, "parameter": "F0_N", "value": f.F0_N, "how": "mapped"})
        for n, v in dataclasses.asdict(f.model).items():
            items = ([(f"{c}.{p}", x) for c, ps in v.items() for p, x in ps.items()] if isinstance(v, dict)
                     else [(n, v)])
            for pn, x in items:
                rows.append({**base, "parameter": pn, "value": float(x),
                             "how": "fitted" if pn in f.fitted else "mapped"})
    return rows


def _tool(f: ToolFit) -> str:
    return "mujoco" if f.muscle_model == "muscle" else "opensim"
