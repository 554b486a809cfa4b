"""Musculoskeletal API: many multi-Hill bundles evaluated at once (numba, parallel).

A :class:`MuscleBatch` holds ``B`` bundles built from the same ``n`` unit types
(e.g. fast and slow) with per-bundle area fractions ``fractions`` (B, n). Every
method is vectorised over bundles and runs in parallel over them.

Units
-----
Normalised (the default): length as stretch l/L0, velocity in L0/s (positive when
*lengthening*, the OpenSim fibre-velocity convention), stress in kPa, or divided by
P0 for a normalised force. SI: ``length_m = stretch * L0_m``, ``velocity_m_per_s =
v * L0_m``, ``force_N = stress_kPa * 1e3 * area_m2``; :meth:`MuscleBatch.force_N`
does the conversion.

Matrix: the calibrated surrogate (``surrogate_bundle.toml`` of a run, ``matrix_in_parallel =
true``) carries the matrix's uniaxial stress (:mod:`surrogate.matrix1d`) in parallel with the
units; :meth:`MuscleBatch.from_bundle_file` builds that batch in one line, and every stress
(steady, of the state, of a step) then includes it, as :class:`surrogate.bundle.HillBundle`'s
protocols do. Without a matrix (``matrix=None``, the default) it is left out. A bundle with an
extracellular matrix (``ecm_area_fraction`` phi_e, a run on a section with ECM) has every stress
per total area: the units weighted by (1 - phi_e) phi_i (:attr:`MuscleBatch.phi_total`), the
matrix by (1 - phi_e) and the ECM's matrix by phi_e, as in the bundle.

Two forms of the dynamics are offered:

- the state-derivative form ``d(lambda_m)/dt = g(lambda_m, length, activation)``
  (:meth:`ce_rate`) for the user's own ODE integrator, explicit and singular where
  the CE cannot hold the SE force (zero activation): use a minimum activation;
- the implicit step (:meth:`MuscleBatch.ce_step`), the backward-Euler update of the FE stage,
  well posed for every input including zero activation.

Examples
--------
>>> import numpy as np
>>> from surrogate import load_parameter_set
>>> from surrogate.batch import MuscleBatch
>>> ps = load_parameter_set()
>>> slow = np.linspace(0.2, 0.8, 4)
>>> m = MuscleBatch([ps["fast"], ps["slow"]], np.c_[1 - slow, slow])
>>> s = m.steady_stress(np.ones(4), np.zeros(4), np.ones(4))
>>> bool(np.all((s > 129) & (s < 145)))
True
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from numba import njit, prange

from .hill import ce_rate, ce_update, p_pe, p_se
from .matrix1d import matrix_uniaxial, packed_matrix
from .params import K, FibreParams, MatrixParams, ParameterError, check_ecm, pack
from .steady_fast import steady_stress_units
from .timestep import solve_stretch_for_stress


@njit(parallel=True, cache=True)
def _ce_rate_bundles(lm, lf, a, P, out):
    for b in prange(lm.shape[0]):
        for j in range(P.shape[0]):
            out[b, j] = ce_rate(lm[b, j], lf[b], a[b, j], P[j])
    return out


@njit(parallel=True, cache=True)
def _expand_units(lf, v, a, n, lf_u, v_u, a_u, idx_u):
    """Per-unit copies of the per-bundle inputs (flat index b n + j), in parallel; ``a`` is
    per bundle (B,) or already per unit (B n,), then left as it is (n = 1: both, copied)."""
    per_bundle = a.shape[0] == lf.shape[0]
    for b in prange(lf.shape[0]):
        for j in range(n):
            lf_u[b * n + j] = lf[b]
            v_u[b * n + j] = v[b]
            idx_u[b * n + j] = j
            if per_bundle:
                a_u[b * n + j] = a[b]


@njit(parallel=True, cache=True)
def _weighted_sum(units, phi, lf, mat, out):
    """out[b] = matrix stress at lf[b] (0 when ``mat`` is off) + sum_j phi[b, j] units[b n + j]."""
    n = phi.shape[1]
    for b in prange(phi.shape[0]):
        s = matrix_uniaxial(lf[b], mat)[0]
        for j in range(n):
            s += phi[b, j] * units[b * n + j]
        out[b] = s
    return out


@njit(parallel=True, cache=True)
def _stress_bundles(lm, lf, P, phi, mat, out):
    for b in prange(lm.shape[0]):
        s = matrix_uniaxial(lf[b], mat)[0]
        for j in range(P.shape[0]):
            k = P[j, K]
            s += phi[b, j] * (p_pe(lf[b], P[j])[0] + p_se(((1.0 + k) * lf[b] - lm[b, j]) / k, P[j])[0])
        out[b] = s
    return out


@njit(parallel=True, cache=True)
def _ce_step_bundles(lm_old, lf, dt, a, P, phi, mat, lm_new, stress, dstress, iters):
    for b in prange(lm_old.shape[0]):
        s, ds = matrix_uniaxial(lf[b], mat)
        worst = 0
        for j in range(P.shape[0]):
            lm, sj, dsj, it = ce_update(lf[b], lm_old[b, j], dt, a[b, j], P[j])
            lm_new[b, j] = lm
            s += phi[b, j] * sj
            ds += phi[b, j] * dsj
            worst = -1 if (it < 0 or worst < 0) else max(worst, it)
        stress[b] = s
        dstress[b] = ds
        iters[b] = worst


@njit(parallel=True, cache=True)
def _stress_step_bundles(target, lf_guess, lm_old, dt, a, P, phi, mat, lf_new, lm_new, iters):
    n = P.shape[0]
    for b in prange(lm_old.shape[0]):
        us = np.empty(n)
        lmb = np.empty(n)
        x, it = solve_stretch_for_stress(target[b], lf_guess[b], lm_old[b], dt, a[b], P, phi[b],
                                         lmb, us, mat)
        lf_new[b] = x
        lm_new[b] = lmb
        iters[b] = it


def _check_values(name, x, positive, nonnegative):
    """Raise :class:`ParameterError` naming the first entry of ``x`` that breaks the rule."""
    bad = ~np.isfinite(x)
    rule = "finite"
    if positive:
        bad |= ~(x > 0)
        rule = "finite and > 0"
    elif nonnegative:
        bad |= ~(x >= 0)
        rule = "finite and >= 0"
    if bad.any():
        i = np.unravel_index(int(np.argmax(bad)), x.shape)
        idx = ", ".join(map(str, i))
        raise ParameterError(f"MuscleBatch: {name}[{idx}] = {float(x[i])!r} violates rule {rule}"
                             f" ({int(bad.sum())} of {x.size} values do)")


class MuscleBatch:
    """``B`` multi-Hill bundles sharing ``n`` unit types, with fractions (B, n).

    Parameters
    ----------
    units : the n unit parameter sets (e.g. fast, slow)
    fractions : (B, n) area fractions, each row > 0 where used and summing to 1
    matrix : optional :class:`MatrixParams`: the matrix's uniaxial stress in parallel with the
        units (the calibrated surrogate; see :meth:`from_bundle_file`); None leaves it out
    ecm_area_fraction, ecm_shear_factor : the extracellular matrix of every bundle, as
        :class:`surrogate.bundle.HillBundle`'s (default 0 and 1: no ECM)
    """

    def __init__(self, units: Sequence[FibreParams], fractions, matrix: MatrixParams | None = None,
                 ecm_area_fraction: float = 0.0, ecm_shear_factor: float = 1.0):
        if matrix is not None and not isinstance(matrix, MatrixParams):
            raise ParameterError(f"MuscleBatch: matrix = {matrix!r}, rule: a surrogate.params.MatrixParams or None")
        phi_e, factor = check_ecm("MuscleBatch", ecm_area_fraction, ecm_shear_factor)
        self.units = tuple(units)
        self.matrix = matrix
        self.ecm_area_fraction, self.ecm_shear_factor = phi_e, factor
        ecm = None if matrix is None else matrix.with_shear_factor(factor, "ecm_shear_factor")
        self.packed_matrix = packed_matrix(matrix, ecm, phi_e)   #: the matrix terms for the numba kernels
        self.P = pack(self.units)
        phi = np.ascontiguousarray(np.atleast_2d(np.asarray(fractions, dtype=float)))
        if phi.shape[1] != len(self.units):
            raise ParameterError(f"MuscleBatch: fractions have {phi.shape[1]} columns for"
                                 f" {len(self.units)} unit types")
        if not np.all(np.isfinite(phi)) or np.any(phi < 0):
            b = int(np.argwhere(~np.isfinite(phi) | (phi < 0))[0, 0])
            raise ParameterError(f"MuscleBatch: fractions[{b}] = {phi[b]} violates rule >= 0")
        bad = np.abs(phi.sum(axis=1) - 1.0) > 1e-9
        if bad.any():
            b = int(np.argmax(bad))
            raise ParameterError(f"MuscleBatch: fractions[{b}] sum to {phi[b].sum():.12g}, rule: sum = 1")
        self.phi = phi
        self.phi_total = np.ascontiguousarray((1.0 - phi_e) * phi)   #: (B, n) the units' shares of the total area
        self.default_activation = np.ones(len(self.units))    #: each unit's activation in its source bundle

    @classmethod
    def from_bundle(cls, bundle, fractions=None) -> "MuscleBatch":
        """The batch of a :class:`surrogate.bundle.HillBundle`: its units, its matrix (if any), its
        ECM (area fraction and shear factor, kept for every bundle) and, unless ``fractions`` (B, n)
        are given, its area fractions as one bundle (B = 1).
        ``default_activation`` is the bundle's per-unit activation (pass it as ``activation``
        to evaluate the bundle as its protocols do)."""
        m = cls(bundle.units, bundle.phi[None] if fractions is None else fractions, matrix=bundle.matrix,
                ecm_area_fraction=bundle.ecm_area_fraction, ecm_shear_factor=bundle.ecm_shear_factor)
        m.default_activation = np.array(bundle.activation, dtype=float)
        return m

    @classmethod
    def from_bundle_file(cls, path, fractions=None) -> "MuscleBatch":
        """The batch of a bundle file, e.g. a run's ``results/surrogate_bundle.toml``: the
        calibrated multi-Hill surrogate (units, area fractions, the matrix in parallel when the
        file says ``matrix_in_parallel = true``), as :func:`surrogate.export.load_bundle_model`
        loads it; ``fractions`` (B, n) of the file's units give B bundles of other compositions.

        Examples
        --------
        >>> import tempfile, pathlib
        >>> from surrogate import load_parameter_set
        >>> from surrogate.export import write_bundle_file
        >>> d = pathlib.Path(tempfile.mkdtemp())
        >>> f = write_bundle_file(d / "b.toml", load_parameter_set().source, {"fast": 0.48, "slow": 0.52},
        ...                       matrix_in_parallel=True)
        >>> m = MuscleBatch.from_bundle_file(f)
        >>> m.n_bundles, m.matrix is not None
        (1, True)
        >>> bool(m.steady_stress(1.1, 0.0, 1.0)[0] > MuscleBatch(m.units, m.phi).steady_stress(1.1, 0.0, 1.0)[0])
        True
        """
        from .export import load_bundle_model
        return cls.from_bundle(load_bundle_model(path).multi_hill, fractions)

    @classmethod
    def from_map(cls, slow_area_fractions, temperature_C: float, bundle_map=None, params=None) -> "MuscleBatch":
        """Whole muscles at body temperature: B muscles of the given slow (type I) area fractions
        at ``temperature_C``, each one Hill unit carrying the bundle map's intrinsic curve there
        (:meth:`surrogate.maps.BundleMap.muscle`; default the shipped map), the same curve
        fibre typing gives an OpenSim or MuJoCo muscle. No matrix: the intrinsic curve is read at
        L0, where it carries nothing.

        Muscles of one fraction share a unit; the unit types are the distinct fractions and each
        muscle's ``phi`` row is one-hot, so every call evaluates B x (distinct fractions) units:
        meant for a model's muscles (tens to hundreds). For 10^6 bundles of few compositions
        build the batch from the fibre pools instead (``MuscleBatch(units, fractions)``).

        Examples
        --------
        >>> m = MuscleBatch.from_map([0.2, 0.8, 0.2], 37.0)
        >>> m.n_bundles, len(m.units)
        (3, 2)
        >>> bool(m.units[0].Vmax_L0_per_s > m.units[1].Vmax_L0_per_s)      # the slow muscle is slower
        True
        """
        from .maps import BundleMap
        bmap = bundle_map or BundleMap()
        s = np.asarray(slow_area_fractions, float).ravel()
        bad = ~(np.isfinite(s) & (s >= 0) & (s <= 1))
        if bad.any():
            i = int(np.argmax(bad))
            raise ParameterError(f"MuscleBatch.from_map: slow_area_fractions[{i}] = {float(s[i])!r} violates rule "
                                 f"0 <= s <= 1")
        levels, inv = np.unique(s, return_inverse=True)
        units = [bmap.muscle(x, temperature_C, params, name=f"s{x:.6g}").units[0] for x in levels]
        return cls(units, np.eye(len(levels))[inv])

    @property
    def n_bundles(self) -> int:
        return self.phi.shape[0]

    def _vec(self, name, x, positive: bool = False, nonnegative: bool = False):
        """``x`` broadcast to (B,), checked finite (and > 0 or >= 0): the first bad entry is named."""
        x = np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float), (self.n_bundles,)))
        _check_values(name, x, positive, nonnegative)
        return x

    def _levels_per_unit(self, a: np.ndarray) -> bool:
        """Whether activation ``a`` gives each unit type its level: (B, n), or (n,) when B != n."""
        B, n = self.phi.shape
        return a.ndim == 2 or (a.ndim == 1 and a.shape[0] == n and B != n)

    def _act(self, a, per_unit: bool = False):
        """Activation checked in [0, 1]: (B,) per bundle, or with ``per_unit`` (B, n): a scalar,
        (B,), (n,) when B != n, or (B, n) (each unit type its own level)."""
        a = np.asarray(a, dtype=float)
        B, n = self.phi.shape
        if per_unit:
            if not self._levels_per_unit(a):                   # one level per bundle
                a = np.broadcast_to(a, (B,))[:, None]
            a = np.ascontiguousarray(np.broadcast_to(a, (B, n)))
            _check_values("activation", a, False, False)
        else:
            a = self._vec("activation", a)
        bad = (a < 0) | (a > 1)
        if bad.any():
            i = np.unravel_index(int(np.argmax(bad)), a.shape)
            idx = ", ".join(map(str, i))
            raise ParameterError(f"MuscleBatch: activation[{idx}] = {float(a[i])!r} violates rule 0 <= activation <= 1")
        return a

    def _state(self, lambda_m):
        lm = np.asarray(lambda_m, dtype=float)
        if lm.size != self.phi.size:
            raise ParameterError(f"MuscleBatch: lambda_m has {lm.size} values, rule: shape (B, n) ="
                                 f" {self.phi.shape}")
        lm = np.ascontiguousarray(lm.reshape(self.phi.shape))
        _check_values("lambda_m", lm, True, False)
        return lm

    @staticmethod
    def _dt(dt_s):
        dt = float(dt_s)
        if not (math.isfinite(dt) and dt > 0):
            raise ParameterError(f"MuscleBatch: dt_s = {dt_s!r} violates rule dt_s > 0 (finite)")
        return dt

    def steady_stress(self, length_L0, velocity_L0_per_s, activation) -> np.ndarray:
        """Steady bundle stress (kPa) at stretch, lengthening velocity (L0/s) and activation
        (per bundle, or per bundle and unit type: see ``_act``): every unit at constant SE
        length, plus the matrix at that stretch if any (as
        :func:`surrogate.musculoskeletal.surrogate_steady_stress`)."""
        B, n = self.phi.shape
        lf = self._vec("length_L0", length_L0, positive=True)
        v = self._vec("velocity_L0_per_s", velocity_L0_per_s)
        act = np.asarray(activation, dtype=float)
        per_unit = self._levels_per_unit(act)
        a = self._act(act, per_unit=True).ravel() if per_unit else self._act(act)
        w = self._work_arrays()
        _expand_units(lf, v, a, n, w["lf"], w["v"], w["a"], w["idx"])
        units = steady_stress_units(w["lf"], w["v"], a if per_unit else w["a"], self.P, w["idx"], w["units"],
                                    w["redo"])
        return _weighted_sum(units, self.phi_total, lf, self.packed_matrix, np.empty(B))

    def _work_arrays(self) -> dict:
        """Per-unit work arrays, allocated once per batch: fresh 10^6-muscle arrays cost more in
        first-touch page faults than the steady solve itself (not safe for concurrent calls)."""
        w = self.__dict__.get("_work")
        if w is None:
            m = self.phi.size
            w = self._work = {"lf": np.empty(m), "v": np.empty(m), "a": np.empty(m), "idx": np.empty(m, np.int64),
                              "units": np.empty(m), "redo": np.empty(m, np.uint8)}
        return w

    def ce_rate(self, lambda_m, length_L0, activation, singular: str = "raise") -> np.ndarray:
        """d(lambda_m)/dt (1/s), shape (B, n): the explicit state-derivative form.

        Where the CE cannot hold the SE force (zero activation, or a f_l(lambda_m) = 0 with
        the SE loaded) the rate is infinite: ``singular="raise"`` (default) raises
        :class:`ParameterError` naming the first such bundle and unit; ``"inf"`` returns
        +inf there. :meth:`ce_step` is well posed everywhere.
        """
        if singular not in ("raise", "inf"):
            raise ParameterError(f"MuscleBatch.ce_rate: singular = {singular!r}, rule: 'raise' or 'inf'")
        lm = self._state(lambda_m)
        a = self._act(activation, per_unit=True)
        out = _ce_rate_bundles(lm, self._vec("length_L0", length_L0, positive=True), a, self.P,
                               np.empty_like(lm))
        inf = np.isinf(out)
        if singular == "raise" and inf.any():
            b, j = np.unravel_index(int(np.argmax(inf)), out.shape)
            raise ParameterError(
                f"MuscleBatch.ce_rate: bundle {b} unit '{self.units[j].name}' is singular (infinite rate)"
                f" at activation {float(a[b, j])!r}, lambda_m {float(lm[b, j])!r}: the CE cannot hold the SE force; rule:"
                f" activation f_l(lambda_m) > 0 where the SE is loaded ({int(inf.sum())} of {inf.size}"
                f" entries); use ce_step, a minimum activation, or singular='inf'")
        return out

    def stress(self, lambda_m, length_L0) -> np.ndarray:
        """Bundle stress (kPa) of the state: sum phi_total (P_PE(length) + P_SE(lambda_s)) plus the
        matrix terms (if any), the force that goes with :meth:`ce_rate` in an ODE (it depends on
        the state only)."""
        lm = self._state(lambda_m)
        return _stress_bundles(lm, self._vec("length_L0", length_L0, positive=True), self.P, self.phi_total,
                               self.packed_matrix, np.empty(self.n_bundles))

    def ce_step(self, lambda_m, length_L0, dt_s: float, activation):
        """Implicit (backward-Euler) step at prescribed lengths.

        Returns (lambda_m_new (B, n), stress_kPa (B,), dstress_dlength (B,)); the stress and
        its derivative include the matrix if any.
        """
        lm = self._state(lambda_m)
        B = self.n_bundles
        lm_new, s, ds, it = np.empty_like(lm), np.empty(B), np.empty(B), np.empty(B, np.int64)
        _ce_step_bundles(lm, self._vec("length_L0", length_L0, positive=True), self._dt(dt_s),
                         self._act(activation, per_unit=True),
                         self.P, self.phi_total, self.packed_matrix, lm_new, s, ds, it)
        if np.any(it < 0):
            raise RuntimeError(f"MuscleBatch.ce_step: CE update failed in bundles {np.flatnonzero(it < 0)[:10]}")
        return lm_new, s, ds

    def stress_step(self, lambda_m, length_guess_L0, dt_s: float, activation, stress_kPa):
        """Implicit step at prescribed bundle stresses: returns (length_L0 (B,), lambda_m (B, n))."""
        lm = self._state(lambda_m)
        B = self.n_bundles
        lf, lm_new, it = np.empty(B), np.empty_like(lm), np.empty(B, np.int64)
        _stress_step_bundles(self._vec("stress_kPa", stress_kPa, nonnegative=True),
                             self._vec("length_guess_L0", length_guess_L0, positive=True),
                             lm, self._dt(dt_s), self._act(activation, per_unit=True), self.P, self.phi_total,
                             self.packed_matrix, lf, lm_new, it)
        if np.any(it < 0):
            raise RuntimeError(f"MuscleBatch.stress_step: no length reaches the load in bundles"
                               f" {np.flatnonzero(it < 0)[:10]}")
        return lf, lm_new

    def isometric_lambda_m(self, activation=1.0, length_L0=1.0) -> np.ndarray:
        """CE stretches (B, n) of the isometric steady state (solved, no time stepping)."""
        from .hill import isometric_equilibrium
        a = self._act(activation, per_unit=True)
        out = np.empty_like(a)
        for j, p in enumerate(self.P):           # one solve per distinct activation of each unit type
            levels, inv = np.unique(a[:, j], return_inverse=True)
            out[:, j] = np.array([isometric_equilibrium(p, float(length_L0), float(x))[0] for x in levels])[inv]
        return np.ascontiguousarray(out)

    @staticmethod
    def force_N(stress_kPa, area_m2):
        """SI force (N) of a nominal stress in kPa over an undeformed area in m^2."""
        return np.asarray(stress_kPa) * 1e3 * np.asarray(area_m2)
