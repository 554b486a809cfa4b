"""Lumped multi-Hill bundle: N Hill units in parallel, rigidly coupled.

Each unit is a fibre or a fibre pool with its own :class:`FibreParams` and area
fraction phi_i (sum 1). All units share one length and one velocity; the bundle's
nominal stress is sum_i phi_i P_i. Protocols of docs/theory.md section 5 run in the time
domain and return pandas DataFrames with units in the column names.

A section with an extracellular matrix (ECM, ``ecm_area_fraction`` phi_e of the total
cross-section, fibres + ECM) has its stress per total area: (1 - phi_e) [sum_i phi_i P_i +
P_matrix] + phi_e P_ecm, the ECM carrying matrix stress only, in parallel (the exact 1D
counterpart of a homogeneously stretched prism of fibres and ECM; P_ecm is the matrix's
with its shear coefficient times ``ecm_shear_factor``, as the FE's ECM elements).

Sign conventions: ``V_L0_per_s`` is a *shortening* velocity (positive when the
bundle shortens), as in force-velocity tables; ``length_L0`` is l / L0.

Examples
--------
>>> from surrogate import load_parameter_set
>>> from surrogate.bundle import HillBundle
>>> ps = load_parameter_set()
>>> b = HillBundle([ps["fast"], ps["slow"]], [0.481, 0.519])
>>> round(b.isometric_stress() / b.P0_param_kPa, 4)
0.9978
>>> df = b.load_clamp(0.3)
>>> list(df.columns[:4])
['time_s', 'length_L0', 'length_um', 'stress_kPa']
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from . import hill, timestep
from .matrix1d import packed_matrix
from .params import FibreParams, MatrixParams, ParameterError, check_ecm, pack


class ProtocolError(RuntimeError):
    """A protocol could not be integrated (step failure, unreachable load)."""


def _check_converged(what: str, t, failed: int) -> None:
    """Raise :class:`ProtocolError` if a time-stepping kernel reports a failed step (>= 0)."""
    if failed >= 0:
        raise ProtocolError(f"{what}: step {failed} (t = {t[failed]:.6g} s) did not converge;"
                            f" last converged state at t = {t[failed - 1]:.6g} s")


class HillBundle:
    """N Hill units in parallel with area fractions ``area_fractions`` (sum 1 over the fibres),
    optionally beside an extracellular matrix.

    Parameters
    ----------
    units : the fibre parameters of each unit
    area_fractions : phi_i > 0, summing to 1 (within 1e-9)
    names : unit names (default: the parameter names, numbered if repeated)
    L0_um : reference length, um (for ``length_um`` columns)
    area_um2 : cross-sectional area, um^2; if given, DataFrames get ``force_nN``
    matrix : optional :class:`MatrixParams`: the matrix's uniaxial stress in parallel
        (:mod:`surrogate.matrix1d`), the exact 1D counterpart of a homogeneously deforming
        3D fibre; used by the time-domain protocols (the steady relations leave it out)
    activation : each unit's activation when a method is not given one (default 1: maximal;
        a scalar, one per unit or a mapping, see :meth:`activation_levels`)
    ecm_area_fraction : phi_e in [0, 1): the ECM's share of the total area ``area_um2``; every
        stress (steady and time domain) is then per total area, the fibre units weighted by
        (1 - phi_e) phi_i (:attr:`phi_total`) and the ECM carrying matrix stress only
        (0, default: no ECM, the stress per fibre area)
    ecm_shear_factor : the ECM's matrix is ``matrix`` with alpha_m1 times this factor > 0, the
        bulk modulus kept (:meth:`MatrixParams.with_shear_factor`, the FE's ``ecm_shear_factor``;
        default 1: the same matrix); without ``matrix`` the ECM carries no stress either

    Examples
    --------
    >>> from surrogate import load_parameter_set
    >>> ps = load_parameter_set()
    >>> hb = HillBundle.from_types(ps, {"fast": 0.5, "slow": 0.5})
    >>> he = hb.replace(ecm_area_fraction=0.1, matrix=ps.matrix)
    >>> round(he.isometric_stress() / hb.isometric_stress(), 12), float(he.phi.sum()), float(he.phi_total.sum())
    (0.9, 1.0, 0.9)
    """

    def __init__(self, units: Sequence[FibreParams], area_fractions: Sequence[float],
                 names: Sequence[str] | None = None, L0_um: float = 500.0,
                 area_um2: float | None = None, matrix: MatrixParams | None = None, activation=1.0,
                 ecm_area_fraction: float = 0.0, ecm_shear_factor: float = 1.0):
        units = list(units)
        phi = np.asarray(area_fractions, dtype=float).ravel()
        if not units:
            raise ParameterError("HillBundle: needs at least one unit")
        if len(phi) != len(units):
            raise ParameterError(f"HillBundle: {len(units)} units but {len(phi)} area fractions")
        for i, f in enumerate(phi):
            if not (np.isfinite(f) and f > 0):
                raise ParameterError(f"HillBundle: area_fractions[{i}] = {f} violates rule > 0")
        if abs(phi.sum() - 1.0) > 1e-9:
            raise ParameterError(f"HillBundle: area_fractions sum to {phi.sum():.12g}, rule: sum = 1")
        if not (np.isfinite(L0_um) and L0_um > 0):
            raise ParameterError(f"HillBundle: L0_um = {L0_um} violates rule L0_um > 0")
        if area_um2 is not None and not (np.isfinite(area_um2) and area_um2 > 0):
            raise ParameterError(f"HillBundle: area_um2 = {area_um2} violates rule area_um2 > 0")
        phi_e, factor = check_ecm("HillBundle", ecm_area_fraction, ecm_shear_factor)
        if names is None:
            base = [u.name for u in units]
            names = [f"{n}{i}" if base.count(n) > 1 else n for i, n in enumerate(base)]
        if len(set(names)) != len(names) or len(names) != len(units):
            raise ParameterError(f"HillBundle: unit names must be unique, one per unit: {list(names)}")
        self.units = tuple(units)
        self.names = tuple(names)
        self.phi = phi
        self.P = pack(units)
        self.L0_um = float(L0_um)
        self.area_um2 = area_um2
        self.matrix = matrix
        self.ecm_area_fraction = phi_e                 #: ECM area / total area (0: no ECM)
        self.ecm_shear_factor = factor                 #: the ECM matrix's alpha_m1 / the matrix's
        #: the ECM's matrix (None without a matrix)
        self.ecm_matrix = None if matrix is None else matrix.with_shear_factor(factor, "ecm_shear_factor")
        #: each unit's share of the total area, (1 - phi_e) phi_i: the weights of every stress
        self.phi_total = (1.0 - phi_e) * phi
        #: the matrix terms for the numba kernels (zeros: none; :func:`surrogate.matrix1d.packed_matrix`)
        self.packed_matrix = packed_matrix(matrix, self.ecm_matrix, phi_e)
        self.activation = np.ones(len(units))
        self.activation = self.activation_levels(activation)   #: each unit's default activation

    @classmethod
    def from_types(cls, params, fractions: Mapping[str, float], **kw) -> "HillBundle":
        """Bundle of fibre pools by type, e.g. ``from_types(ps, {'fast': 0.48, 'slow': 0.52})``."""
        return cls([params[t] for t in fractions], list(fractions.values()),
                   names=list(fractions), **kw)

    def with_matrix(self, matrix: MatrixParams | None) -> "HillBundle":
        """The same units, fractions, names, L0 and area with ``matrix`` in parallel (None: without).

        Examples
        --------
        >>> from surrogate import load_parameter_set
        >>> ps = load_parameter_set()
        >>> hb = HillBundle.from_types(ps, {"fast": 0.5, "slow": 0.5})
        >>> hm = hb.with_matrix(ps.matrix)
        >>> hm.names == hb.names and hm.matrix is ps.matrix and hb.matrix is None
        True
        """
        return self.replace(matrix=matrix)

    def replace(self, **changes) -> "HillBundle":
        """A copy with some constructor arguments changed (``units``, ``area_fractions``,
        ``names``, ``L0_um``, ``area_um2``, ``matrix``, ``activation``, ``ecm_area_fraction``,
        ``ecm_shear_factor``), validated again.

        Examples
        --------
        >>> from surrogate import load_parameter_set
        >>> hb = HillBundle.from_types(load_parameter_set(), {"fast": 0.5, "slow": 0.5}, ecm_area_fraction=0.1)
        >>> hb.replace(activation=0.5).activation.tolist(), hb.replace(L0_um=1e3).ecm_area_fraction
        ([0.5, 0.5], 0.1)
        """
        args = {"units": self.units, "area_fractions": self.phi, "names": self.names, "L0_um": self.L0_um,
                "area_um2": self.area_um2, "matrix": self.matrix, "activation": self.activation,
                "ecm_area_fraction": self.ecm_area_fraction, "ecm_shear_factor": self.ecm_shear_factor}
        unknown = set(changes) - set(args)
        if unknown:
            raise ParameterError(f"HillBundle.replace: unknown argument(s) {sorted(unknown)}; allowed: {sorted(args)}")
        return HillBundle(**{**args, **changes})

    # ------------------------------------------------------------------ activation
    def _per_unit(self, what: str, value) -> np.ndarray:
        """(n,) from a scalar, a sequence (one per unit) or a mapping unit name -> value (0 if not named)."""
        if isinstance(value, Mapping):
            unknown = set(value) - set(self.names)
            if unknown:
                raise ParameterError(f"{what}: unknown unit(s) {sorted(unknown)}; units: {list(self.names)}")
            return np.array([float(value.get(n, 0.0)) for n in self.names])
        try:
            return np.broadcast_to(np.asarray(value, dtype=float), (len(self.units),)).copy()
        except ValueError:
            raise ParameterError(f"{what} = {value!r}: rule: a scalar, {len(self.units)} values (one per unit) "
                                 f"or a mapping unit -> value") from None

    def activation_levels(self, activation) -> np.ndarray:
        """Each unit's activation (n,) from a scalar, a sequence (one per unit) or a mapping
        unit name -> level (units not named: 0, i.e. passive); None: the bundle's own
        ``activation`` (default 1 for every unit). Every level must lie in [0, 1].

        Examples
        --------
        >>> from surrogate import load_parameter_set
        >>> hb = HillBundle.from_types(load_parameter_set(), {"fast": 0.5, "slow": 0.5})
        >>> hb.activation_levels({"fast": 0.5, "slow": 1.0}).tolist(), hb.activation_levels(1).tolist()
        ([0.5, 1.0], [1.0, 1.0])
        """
        if activation is None:
            return self.activation.copy()
        a = self._per_unit("activation", activation)
        for n, x in zip(self.names, a):
            if not (np.isfinite(x) and 0.0 <= x <= 1.0):
                raise ParameterError(f"activation[{n}] = {float(x)!r} violates rule 0 <= activation <= 1")
        return a

    # ------------------------------------------------------------------ steady
    @property
    def P0_param_kPa(self) -> float:
        """Area-weighted parameter P0 (kPa, per total area); the isometric stress is slightly
        lower (f_l < 1)."""
        return float(self.phi_total @ self.P[:, 0])

    def isometric_state(self, activation=None, length_L0: float = 1.0):
        """CE stretches (n,) and unit stresses (n,) (kPa) of the isometric steady state
        (``activation``: scalar, per unit or a mapping, see :meth:`activation_levels`)."""
        a = self.activation_levels(activation)
        out = [hill.isometric_equilibrium(p, length_L0, aj) for p, aj in zip(self.P, a)]
        return np.array([o[0] for o in out]), np.array([o[1] for o in out])

    def isometric_stress(self, activation=None, length_L0: float = 1.0) -> float:
        """Steady isometric bundle stress, kPa per total area (solves P_SE = P0 a f_l per unit;
        the matrix and the ECM left out, as in every steady relation: at L0 they carry none)."""
        return float(self.phi_total @ self.isometric_state(activation, length_L0)[1])

    def unit_steady_stresses(self, V_L0_per_s, lm=None, activation=None) -> np.ndarray:
        """Unit stresses (kPa) at steady shortening velocity V with CE stretches ``lm``.

        The steady relation is taken at the CE operating point ``lm`` (default: the
        isometric CE stretches), PE slack: P_i = P0_i a f_l(lm_i) f_v(-(1+k_i) V).
        This is what a load clamp measures right after the recoil.
        Returns an array of shape (len(V), n).
        """
        V = np.atleast_1d(np.asarray(V_L0_per_s, dtype=float))
        lm = self.isometric_state(activation)[0] if lm is None else np.asarray(lm, float)
        a = self.activation_levels(activation)
        out = np.empty((V.size, len(self.units)))
        for j, p in enumerate(self.P):
            fl = hill.f_l(lm[j], p)[0]
            for i, v in enumerate(V):
                out[i, j] = p[0] * a[j] * fl * hill.f_v(-(1.0 + p[7]) * v, p)[0]
        return out

    def steady_stress(self, V_L0_per_s, lm=None, activation=None) -> np.ndarray:
        """Bundle stress (kPa per total area) at steady shortening velocity V (see
        unit_steady_stresses)."""
        return self.unit_steady_stresses(V_L0_per_s, lm, activation) @ self.phi_total

    def steady_velocity(self, stress_kPa: float, lm=None, activation=None) -> float:
        """Steady shortening velocity (L0/s) at bundle stress ``stress_kPa`` (direct solve)."""
        lm = self.isometric_state(activation)[0] if lm is None else np.asarray(lm, float)
        vmax = max(u.Vmax_L0_per_s for u in self.units)
        f = lambda v: self.steady_stress(v, lm, activation)[0] - stress_kPa
        if stress_kPa <= 0:
            raise ProtocolError(f"steady_velocity: stress_kPa = {stress_kPa} must be > 0")
        ecc = self.steady_stress(-1e6 * vmax, lm, activation)[0]
        if stress_kPa >= ecc:
            raise ProtocolError(f"steady_velocity: stress {stress_kPa:.6g} kPa is above the eccentric"
                                f" limit {ecc:.6g} kPa: the bundle cannot hold it")
        lo = -vmax
        while f(lo) < 0:
            lo *= 4.0
        return brentq(f, lo, vmax, xtol=1e-15, rtol=1e-15, maxiter=500)

    def steady_stress_at_L0(self, V_L0_per_s, activation=None):
        """Steady bundle stress (kPa per total area) at shortening velocity V at L0, every unit's
        SE at its steady length there (P_SE = P0 a f_l(lm) f_v(-(1+k) V) at fibre stretch 1);
        the matrix and the ECM carry nothing at L0. A float for a scalar V, else an array. The
        curve of :meth:`surrogate.batch.MuscleBatch.steady_stress` at length 1, which the
        one-muscle exports are fitted to; the intrinsic curve (:mod:`surrogate.intrinsic`, the
        tension of a ramp passing L0) lies within ~1.5 % of it: along the ramp f_l still changes.

        Examples
        --------
        >>> from surrogate import load_parameter_set
        >>> hb = HillBundle.from_types(load_parameter_set(), {"fast": 0.5, "slow": 0.5})
        >>> round(hb.steady_stress_at_L0(0.0) / hb.isometric_stress(), 12)
        1.0
        """
        a = self.activation_levels(activation)
        V = np.asarray(V_L0_per_s, dtype=float)
        out = np.zeros(V.shape)
        for j, p in enumerate(self.P):
            unit = np.vectorize(lambda v, aj=a[j], pj=p: hill.steady_unit(1.0, -v, aj, pj)[0])(V)
            out = out + self.phi_total[j] * unit
        return float(out) if out.ndim == 0 else out

    def steady_velocity_at_L0(self, stress_kPa: float, activation=None) -> float:
        """Shortening velocity (L0/s) at which :meth:`steady_stress_at_L0` equals ``stress_kPa``
        (0 < stress < the isometric stress)."""
        P_iso = self.isometric_stress(activation)
        if not 0.0 < stress_kPa < P_iso:
            raise ProtocolError(f"steady_velocity_at_L0: stress {stress_kPa!r} kPa must lie in (0, {P_iso:.6g}) kPa")
        vmax = max(u.Vmax_L0_per_s for u in self.units)
        return brentq(lambda v: self.steady_stress_at_L0(v, activation) - stress_kPa, 0.0, vmax,
                      xtol=1e-14, rtol=1e-14, maxiter=500)

    def fv_curve(self, load_fractions: Sequence[float], activation=None) -> pd.DataFrame:
        """Steady force-velocity points, loads as fractions of the isometric stress."""
        lm, _ = self.isometric_state(activation)
        P_iso = self.isometric_stress(activation)
        rows = []
        for p in load_fractions:
            V = self.steady_velocity(p * P_iso, lm, activation)
            rows.append({"load_fraction": p, "stress_kPa": p * P_iso, "velocity_L0_per_s": V,
                         **{f"stress_kPa[{n}]": s for n, s in
                            zip(self.names, self.unit_steady_stresses(V, lm, activation)[0])}})
        return pd.DataFrame(rows)

    def single_hill_equivalent(self, P0_kPa: float, Vmax_L0_per_s: float, k_c: float,
                               name: str = "equivalent") -> "HillBundle":
        """A one-unit bundle with isometric stress P0_kPa and the given Vmax, k_c.

        The other parameters (lambda_opt, lambda_min, alpha, beta, k, S, f_len) are the
        area-weighted means of this bundle's units. The unit's parameter P0 is set so
        that its *isometric stress* (not its parameter) equals ``P0_kPa``. The equivalent has
        no ECM (``P0_kPa`` is already the stress per this bundle's total area, ``area_um2``).
        """
        mean = lambda attr: float(sum(f * getattr(u, attr) for f, u in zip(self.phi, self.units)))
        k = mean("k")
        unit = FibreParams(name=name, P0_kPa=P0_kPa, lambda_opt=mean("lambda_opt"),
                           lambda_min=mean("lambda_min"), rmax_per_s=-Vmax_L0_per_s * (1.0 + k),
                           k_c=k_c, alpha=mean("alpha"), beta_kPa=mean("beta_kPa"), k=k,
                           S_per_s=mean("S_per_s"), fv_ecc_max=mean("fv_ecc_max"))
        for _ in range(60):   # fixed point P0_param = P0 / f_l(lm_iso(P0_param))
            lm, s = hill.isometric_equilibrium(unit.packed())
            if abs(s - P0_kPa) <= 1e-13 * P0_kPa:
                break
            unit = unit.replace(P0_kPa=unit.P0_kPa * P0_kPa / s)
        return HillBundle([unit], [1.0], names=[name], L0_um=self.L0_um, area_um2=self.area_um2)

    # --------------------------------------------------------------- protocols
    def _frame(self, t, lf, stress, us, lm, act) -> pd.DataFrame:
        cols = {"time_s": t, "length_L0": lf, "length_um": lf * self.L0_um, "stress_kPa": stress}
        if self.area_um2 is not None:
            cols["force_nN"] = stress * self.area_um2
        cols["activation"] = act @ self.phi                 # area-weighted mean over the units
        if np.ptp(act, axis=1).max(initial=0.0) > 0.0:      # units activated differently
            for j, n in enumerate(self.names):
                cols[f"activation[{n}]"] = act[:, j]
        for j, n in enumerate(self.names):
            cols[f"stress_kPa[{n}]"] = us[:, j]
        for j, n in enumerate(self.names):
            cols[f"lambda_m[{n}]"] = lm[:, j]
        return pd.DataFrame(cols)

    def _run(self, t, mode, target, act, lf0, lm0, what: str) -> pd.DataFrame:
        t = np.ascontiguousarray(t, float)
        lf, s, us, lm, failed = timestep.run(t, np.ascontiguousarray(mode, np.int64),
                                             np.ascontiguousarray(target, float),
                                             np.ascontiguousarray(act, float), float(lf0),
                                             np.ascontiguousarray(lm0, float), self.P, self.phi_total, self.packed_matrix)
        _check_converged(what, t, failed)
        return self._frame(t, lf, s, us, lm, act)

    def _activation(self, t, onset_s, activation) -> np.ndarray:
        """(nt, n): each unit's f_a rising from 0 at its onset (the law's f_a, docs/theory.md
        section 1; the mean S of the units)."""
        S = np.array([u.S_per_s for u in self.units]).mean()
        levels = self.activation_levels(activation)
        on = self._per_unit("onset_s", onset_s)
        if not np.all(np.isfinite(on) & (on >= 0)):
            raise ParameterError(f"onset_s = {onset_s!r} violates rule >= 0 (s)")
        return np.array([[hill.activation(ti, oj, math.inf, S, 0.0, aj) for oj, aj in zip(on, levels)] for ti in t])

    def _held(self, nt: int, activation) -> np.ndarray:
        return np.tile(self.activation_levels(activation), (nt, 1))

    def isometric(self, duration_s: float = 5.0, dt_s: float = 1e-3, activation=None,
                  length_L0: float = 1.0, onset_s=0.0) -> pd.DataFrame:
        """Isometric activation from rest: f_a rises from 0 at t = ``onset_s``; length held.

        ``activation`` and ``onset_s`` may differ per unit (a sequence or a mapping unit ->
        value; see :meth:`activation_levels`): e.g. ``activation={"fast": 0.5, "slow": 1.0},
        onset_s={"slow": 0.2}``. With the shipped parameters the force rises with a time constant of
        about one second (fast) to several seconds (slow): the CE must shorten against the SE
        at its slow near-isometric rates. P0 is the steady value (:meth:`isometric_stress`).
        """
        _positive(duration_s=duration_s, dt_s=dt_s)
        t = np.arange(0.0, duration_s + 0.5 * dt_s, dt_s)
        lm0 = (1.0 + self.P[:, 7]) * length_L0 - self.P[:, 7]    # SE at its slack length
        n = t.size
        return self._run(t, np.zeros(n), np.full(n, length_L0), self._activation(t, onset_s, activation),
                         length_L0, lm0, "isometric")

    def _start(self, activation):
        """Isometric steady state (solved directly) at lf = 1, the start of every release."""
        lm, _ = self.isometric_state(activation)
        return lm, self.isometric_stress(activation)

    def _release(self, duration_s: float, dt_s: float, activation):
        """``(t, lm0, P_iso)``: the uniform time grid of a release from the isometric state (s)
        and that state's CE stretches and bundle stress (kPa)."""
        lm0, P_iso = self._start(activation)
        return np.arange(0.0, duration_s + 0.5 * dt_s, dt_s), lm0, P_iso

    def load_clamp(self, load_fraction: float, duration_s: float = 0.1, dt_s: float = 1e-4,
                   activation=None) -> pd.DataFrame:
        """Isometric-isotonic release at t = 0 to stress p P_iso, held for ``duration_s``.

        Starts from the isometric steady state at L0 (t = 0, row 0); P_iso is its
        bundle stress. Column ``load_kPa`` is the prescribed stress.
        """
        _positive(duration_s=duration_s, dt_s=dt_s, load_fraction=load_fraction)
        t, lm0, P_iso = self._release(duration_s, dt_s, activation)
        n = t.size
        target = np.full(n, load_fraction * P_iso)
        df = self._run(t, np.full(n, timestep.MODE_STRESS), target, self._held(n, activation), 1.0, lm0,
                       f"load clamp p = {load_fraction}")
        df.attrs.update(protocol="load_clamp", load_fraction=load_fraction, P_iso_kPa=P_iso)
        return df

    def load_clamp_lengths(self, load_fractions, duration_s: float = 0.1, dt_s: float = 1e-4,
                           activation=None) -> tuple[np.ndarray, np.ndarray]:
        """Length traces of :meth:`load_clamp` at several loads at once, computed in parallel
        over the loads: ``(time_s (nt,), length_L0 (m, nt))``, row i equal to
        ``load_clamp(load_fractions[i], duration_s, dt_s).length_L0`` bit for bit (the lean
        path of a calibration's residuals, which need only the lengths).

        Examples
        --------
        >>> from surrogate import load_parameter_set
        >>> hb = HillBundle([load_parameter_set()["fast"]], [1.0])
        >>> t, L = hb.load_clamp_lengths([0.3, 0.6], duration_s=0.01)
        >>> bool((L[0] == hb.load_clamp(0.3, duration_s=0.01).length_L0.to_numpy()).all())
        True
        """
        p = np.atleast_1d(np.asarray(load_fractions, float))
        _positive(duration_s=duration_s, dt_s=dt_s, load_fraction=float(p.min()) if p.size else 1.0)
        t, lm0, P_iso = self._release(duration_s, dt_s, activation)
        n = t.size
        targets = np.ascontiguousarray(np.repeat(p[:, None] * P_iso, n, axis=1))
        lf, failed = timestep.run_many(t, np.full(n, timestep.MODE_STRESS), targets,
                                       np.ascontiguousarray(self._held(n, activation), float), 1.0,
                                       np.ascontiguousarray(lm0, float), self.P, self.phi_total, self.packed_matrix)
        for pi, f in zip(p, failed):
            _check_converged(f"load clamp p = {pi}", t, f)
        return t, lf

    def isovelocity(self, V_L0_per_s: float, duration_s: float = 0.05, dt_s: float = 1e-4,
                    activation=None) -> pd.DataFrame:
        """Shortening at constant velocity V (L0/s) from the isometric steady state at t = 0."""
        _positive(duration_s=duration_s, dt_s=dt_s)
        t, lm0, P_iso = self._release(duration_s, dt_s, activation)
        n = t.size
        df = self._run(t, np.zeros(n), 1.0 - V_L0_per_s * t, self._held(n, activation), 1.0, lm0,
                       f"isovelocity V = {V_L0_per_s}")
        df.attrs.update(protocol="isovelocity", V_L0_per_s=V_L0_per_s, P_iso_kPa=P_iso)
        return df

    def ramp(self, V_L0_per_s: float, start_length_L0: float, duration_s: float, dt_s: float = 1e-4,
             activation=None) -> pd.DataFrame:
        """Isovelocity ramp of the intrinsic protocol (:mod:`surrogate.intrinsic`): shortening at
        V (L0/s) from the isometric steady state at ``start_length_L0``.

        Examples
        --------
        >>> from surrogate import load_parameter_set
        >>> from surrogate.intrinsic import design_ramps, read_at_L0
        >>> hb = HillBundle([load_parameter_set()["fast"]], [1.0])
        >>> r = design_ramps(hb, loads=(0.3,))[0]
        >>> df = hb.ramp(r.V_L0_per_s, r.start_length_L0, r.duration_s, 1e-3)
        >>> round(read_at_L0(df) / hb.steady_stress_at_L0(r.V_L0_per_s), 4)   # passing L0, f_l still rising
        0.9878
        """
        _positive(V_L0_per_s=V_L0_per_s, start_length_L0=start_length_L0, duration_s=duration_s, dt_s=dt_s)
        lm0, _ = self.isometric_state(activation, start_length_L0)
        t = np.arange(0.0, duration_s + 0.5 * dt_s, dt_s)
        n = t.size
        df = self._run(t, np.zeros(n), start_length_L0 - V_L0_per_s * t, self._held(n, activation),
                       start_length_L0, lm0, f"ramp V = {V_L0_per_s}")
        df.attrs.update(protocol="intrinsic_ramp", V_L0_per_s=V_L0_per_s, start_length_L0=start_length_L0,
                        P_iso_kPa=self.isometric_stress(activation))
        return df

    def slack_test(self, dL_fraction: float, ramp_s: float = 1e-3, hold_s: float = 0.5,
                   dt_ramp_s: float = 1e-5, dt_hold_s: float = 1e-4,
                   activation=None) -> pd.DataFrame:
        """Rapid shortening by dL_fraction L0 within ``ramp_s`` (linear), then hold."""
        _positive(dL_fraction=dL_fraction, ramp_s=ramp_s, hold_s=hold_s, dt_ramp_s=dt_ramp_s,
                  dt_hold_s=dt_hold_s)
        if dL_fraction >= 1:
            raise ParameterError(f"slack_test: dL_fraction = {dL_fraction} violates rule < 1")
        lm0, P_iso = self._start(activation)
        t1 = np.linspace(0.0, ramp_s, max(2, int(round(ramp_s / dt_ramp_s)) + 1))
        t2 = ramp_s + np.arange(dt_hold_s, hold_s + 0.5 * dt_hold_s, dt_hold_s)
        t = np.concatenate([t1, t2])
        lf = 1.0 - dL_fraction * np.clip(t / ramp_s, 0.0, 1.0)
        n = t.size
        df = self._run(t, np.zeros(n), lf, self._held(n, activation), 1.0, lm0,
                       f"slack test dL = {dL_fraction}")
        df.attrs.update(protocol="slack_test", dL_fraction=dL_fraction, ramp_s=ramp_s,
                        P_iso_kPa=P_iso)
        return df


def _positive(**values):
    for name, v in values.items():
        if not (np.isfinite(v) and v > 0):
            raise ParameterError(f"protocol parameter '{name}' = {v} violates rule > 0")
