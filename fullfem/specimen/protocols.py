"""Experimental protocols of docs/theory.md section 5 on a 3D specimen (single fibre or bundle).

A :class:`Specimen` is a prismatic body along z between a clamped end (z = 0, all
displacements fixed) and a rigid grip (z = L0: one axial dof, lateral motion fixed),
driven by a prescribed grip displacement or a prescribed total force. Every protocol
marches in time with adaptive steps (grow when Newton is easy, cut back on failure);
a step that still fails raises :class:`ProtocolError` naming where and when, with the
history computed so far in ``.partial`` and the last converged state kept.

Releases (load clamp, isovelocity, slack test) start from the isometric steady state
at L0 (:meth:`Specimen.isometric_state`), computed once per specimen and reused;
:meth:`Specimen.isometric` simulates the activation from rest itself.

Every protocol returns a pandas DataFrame: ``time_s, length_um, length_L0, force_nN,
stress_kPa`` (nominal: force / undeformed cross-section area), ``activation``,
``dt_s``, ``newton_iterations``, ``newton_accurate_retry`` (1 where Newton stagnated with
inexact linear solves and solved the step again accurately, :func:`fullfem.solve.newton.newton`),
``J_min``, ``J_max``, ``t_assembly_s``, ``t_solve_s``
(wall time of the step's assembly and linear solves) and, per fibre group (fibre id
of a bundle), ``stress_kPa[<id>]``: the group's share of the grip force over its own
undeformed area (mean axial nominal stress at the grip).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from surrogate import hill
from surrogate.params import FibreParams

from fullfem.fe.dofs import DofMap
from fullfem.fe.element import DEFAULT_VOLUMETRIC
from fullfem.fe.material import DEFAULT_FIBRE_STRETCH
from fullfem.fe.problem import Problem
from fullfem.mesh.hexmesh import Mesh
from fullfem.solve.newton import ConvergenceError
from fullfem.specimen.vtu import VTUSeries


class ProtocolError(RuntimeError):
    """A protocol step failed after all time-step cut-backs.

    Attributes: ``partial`` (DataFrame of the converged history), ``info`` (dict).
    """

    def __init__(self, message, partial: pd.DataFrame, info: dict):
        super().__init__(message)
        self.partial = partial
        self.info = info


# Growth of the isometric-state steps (from 1 ms to 1e4 s); see Specimen.isometric_state.
ISOMETRIC_DT_GROWTH = 30.0


@dataclass
class StepControl:
    """Adaptive time stepping: dt starts at ``dt0_s``, grows by ``grow`` when Newton took at
    most ``easy_iterations``, never exceeds ``dt_max_s``; a failed step is retried with dt
    divided by ``cut`` up to ``max_cuts`` times. With ``extrapolate`` Newton starts from the
    polynomial extrapolation of the last states (within one control mode and between
    breakpoints): of degree ``extrapolation_order`` (1 linear, 2 quadratic through the last
    three states) once that many steps are available; the converged solution does not
    depend on the start, to ``rtol``."""

    dt0_s: float = 1e-4
    dt_max_s: float = 2e-3
    grow: float = 1.5
    easy_iterations: int = 5
    cut: float = 4.0
    max_cuts: int = 6
    rtol: float = 1e-8
    extrapolate: bool = True
    extrapolation_order: int = 2


class Specimen:
    """A prismatic fibre or bundle along z with a clamped end and a rigid grip.

    Parameters
    ----------
    mesh : the body, z from 0 to L0 (um)
    fibre_params : parameters of each fibre type (index = the mesh's ``fibre_type``)
    fibre_of : per-element fibre type index (default: mesh ``fibre_type`` or 0)
    group_of : per-element group (e.g. mesh ``fibre_id``) for per-group stresses
    matrix : matrix :class:`fullfem.fe.material.Material` (default shipped matrix law), or a list of them
        with ``material_of`` (per-element index into the list, e.g. an endomysium layer)
    linear_solver : see :mod:`fullfem.solve.linear`
    fibre_stretch : 'full' (docs/theory.md section 3, |F n0|, default) or 'isochoric' (see :mod:`fullfem.fe.material`)
    volumetric : 'mean_dilatation' (Q1/P0, default) or 'full_integration' (see :class:`fullfem.fe.problem.Problem`)
    grips : 'clamped' (default, as in the source: lateral motion fixed at both end
        sections) or 'free' (lateral motion free at both ends, only the rigid-body
        modes removed: a prismatic body then deforms homogeneously, which isolates the
        end effects of the clamps)
    activation : level in [0, 1] of every protocol's held activation (the isometric state,
        releases, isovelocity, slack tests): a scalar (default 1, maximal), a mapping
        fibre-type name -> level (types not named: 0, passive), a sequence per fibre type,
        or an array per element (fibre-selective and submaximal activation, docs/guide/studies.md)
    """

    def __init__(self, mesh: Mesh, fibre_params: Sequence[FibreParams] | FibreParams, fibre_of=None,
                 group_of=None, matrix=None, linear_solver: str = "auto", name: str = "specimen",
                 fibre_stretch: str = DEFAULT_FIBRE_STRETCH, grips: str = "clamped",
                 volumetric: str = DEFAULT_VOLUMETRIC, activation=1.0, material_of=0):
        if isinstance(fibre_params, FibreParams):
            fibre_params = [fibre_params]
        self.fibre_params = list(fibre_params)
        self.mesh = mesh
        self.name = name
        z = mesh.nodes[:, 2]
        self.L0_um = float(z.max() - z.min())
        if abs(z.min()) > 1e-9 * self.L0_um:
            raise ValueError(f"specimen '{name}': the mesh must start at z = 0 (z_min = {z.min()})")
        bc = DofMap(mesh.n_nodes)
        self.face_z0 = mesh.nodes_where(2, 0.0)
        self.face_zL = mesh.nodes_where(2, self.L0_um)
        if grips == "clamped":
            bc.fix(self.face_z0)
        elif grips == "free":
            bc.fix(self.face_z0, comps=(2,))
            centre, on_x = _axis_nodes(mesh.nodes[self.face_z0])
            bc.fix(self.face_z0[[centre]], comps=(0, 1))
            bc.fix(self.face_z0[[on_x]], comps=(1,))
        else:
            raise ValueError(f"specimen '{name}': grips = {grips!r}: choose 'clamped' or 'free'")
        self.grips = grips
        self.grip = bc.rigid_section(self.face_zL, axis=2, fix_lateral=(grips == "clamped"))
        if fibre_of is None:
            fibre_of = mesh.cell_data.get("fibre_type", 0)
        self.problem = Problem(mesh, bc, matrix=matrix, material_of=material_of, fibre_params=self.fibre_params,
                               fibre_of=fibre_of, linear_solver=linear_solver,
                               fibre_stretch=fibre_stretch, volumetric=volumetric)
        vol = mesh.element_volumes()
        self.area_um2 = float(vol.sum() / self.L0_um)
        g = mesh.cell_data.get("fibre_id") if group_of is None else group_of
        self.group_of = np.zeros(mesh.n_elements, np.int64) if g is None else np.asarray(g, np.int64)
        self.group_ids, self._group_index = np.unique(self.group_of, return_inverse=True)
        self.group_area_um2 = np.bincount(self._group_index, vol) / self.L0_um
        on_grip = np.zeros(mesh.n_nodes, bool)
        on_grip[self.face_zL] = True
        self._grip_mask = on_grip[mesh.hexes]                   # (m, 8)
        fib_of = self.problem.fib_of
        self._fibre_volume = np.where(fib_of >= 0, vol, 0.0)      # um^3, for mean activations
        self.activation = self._activation_levels(activation)
        a_el = self.element_activation()
        lm_el = np.ones(mesh.n_elements)
        s_el = np.zeros(mesh.n_elements)
        for j, p in enumerate(self.fibre_params):
            sel = fib_of == j
            for a in np.unique(a_el[sel]):
                lm, st = hill.isometric_equilibrium(p.packed(), 1.0, float(a))
                lm_el[sel & (a_el == a)], s_el[sel & (a_el == a)] = lm, st
        self.lm_iso = lm_el
        self.P_iso_1d_kPa = float(s_el @ vol / vol.sum())
        self._iso = {}                  # length (L0) -> (isometric state, P_iso kPa)
        self._seeds = {}
        self._rest = self.problem.snapshot()            # undeformed, SE slack (lm = 1), no forces

    # ------------------------------------------------------------ activation
    def _activation_levels(self, activation) -> np.ndarray:
        """Activation as given to :class:`Problem`: (n_types,) per fibre type, or (m,) per element.

        ``activation``: a scalar (every fibre), a mapping fibre-type name -> level (types not
        named: 0, passive), a sequence per fibre type, or an array per element. Levels in [0, 1].
        """
        names = [f.name for f in self.fibre_params]
        m = self.mesh.n_elements
        if isinstance(activation, dict):
            unknown = set(activation) - set(names)
            if unknown:
                raise ValueError(f"specimen '{self.name}': activation names unknown fibre type(s) "
                                 f"{sorted(unknown)}; types: {names}")
            a = np.array([float(activation.get(n, 0.0)) for n in names])
        else:
            a = np.asarray(activation, dtype=float)
            if a.ndim == 0:
                a = np.full(len(names), float(a))
            elif a.shape not in ((len(names),), (m,)):
                raise ValueError(f"specimen '{self.name}': activation has shape {a.shape}; rule: a scalar, "
                                 f"({len(names)},) per fibre type or ({m},) per element")
        bad = ~(np.isfinite(a) & (a >= 0) & (a <= 1))
        if bad.any():
            i = int(np.argmax(bad))
            what = names[i] if a.shape == (len(names),) and len(names) != m else f"element {i}"
            raise ValueError(f"specimen '{self.name}': activation[{what}] = {float(a[i])!r} violates rule 0 <= a <= 1")
        return a.copy()

    def element_activation(self) -> np.ndarray:
        """Activation of every element (m,) (0 where there is no fibre)."""
        return self._per_element(self.activation)

    def _per_element(self, a) -> np.ndarray:
        """(m,) levels of an activation given as for :class:`Problem` (scalar, per fibre type or
        per element), 0 where there is no fibre."""
        fib_of = self.problem.fib_of
        a = np.asarray(a, float)
        if a.ndim == 0:
            el = np.full(fib_of.shape, float(a))
        elif a.shape[0] == self.mesh.n_elements and a.shape[0] != len(self.fibre_params):
            el = a
        else:
            el = a[np.maximum(fib_of, 0)]
        return np.where(fib_of >= 0, el, 0.0)

    def _mean_activation(self, a) -> float:
        """Fibre-volume-weighted mean of an activation given as for :class:`Problem`."""
        return float(self._per_element(a) @ self._fibre_volume / self._fibre_volume.sum())

    def eccentric_capacity_kPa(self) -> float:
        """Largest nominal stress the CEs can ever hold: the fibre elements' volume-weighted
        a P0 f_len (kPa), a the specimen's activation."""
        vol = self.mesh.element_volumes()
        cap = self._per_element([p.P0_kPa * p.fv_ecc_max for p in self.fibre_params])
        return float(cap * self.element_activation() @ vol / vol.sum())

    # ---------------------------------------------------------------- state
    def isometric_state(self, tol: float = 1e-10, length_L0: float = 1.0):
        """Set the isometric steady state at ``length_L0`` (default L0: grip at u = 0; the
        specimen's activation).

        Returns the FE isometric nominal stress P_iso (kPa). The state is reached by
        backward-Euler steps of geometrically growing dt (1 ms, x ``ISOMETRIC_DT_GROWTH``
        per step, to 1e4 s; L-stable, so the long steps damp the slow isometric transient;
        a step that fails is cut back) of the activation from rest, until the grip force
        changes by less than ``tol`` (relative). Growth x30 instead of x3: 'medium' bundle
        48 -> 31 s, 'source' fibre 2.2 -> 1.2 s, same P_iso to 1e-8. With the full fibre stretch
        (default) a fibre's isometric state is F = I; with the optional isochoric stretch the
        body is not undeformed at this state: the deviatoric fibre stress dilates the nearly
        incompressible matrix (J ~ 1 + P/(6 k_mv)). Computed once (at L0) and reused by every
        release. Away from L0 (not kept) the first step stretches the resting body to its length by
        continuation (as a release that Newton cannot take at once); the releases and ramps start from these states.
        """
        L = float(length_L0)
        if not (np.isfinite(L) and L > 0):
            raise ValueError(f"{self.name}: isometric state length_L0 = {length_L0!r} violates rule > 0")
        u_grip = (L - 1.0) * self.L0_um
        if L not in self._iso:
            p = self.problem
            p.reset_solver()
            first = [u_grip != 0.0]

            def step(dt, t):
                for cut in range(7):
                    try:
                        if first[0]:            # the stretch from rest, walked up to its length
                            self._continued_step("u", u_grip, dt, self.activation, StepControl(), n_sub=16)
                            first[0] = False
                        else:
                            p.step(dt, self.activation)
                        return dt
                    except ConvergenceError as e:
                        if cut == 6:
                            raise ProtocolError(f"{self.name}: isometric state: step at t = {t:.6g} s"
                                                f" failed after 6 cut-backs: {e}", pd.DataFrame(),
                                                {"t_s": t}) from e
                        dt /= 4.0

            # From rest (CE at lm = 1, SE slack): every step starts at an equilibrium whose
            # tangent is positive definite. Starting instead at the 1D isometric CE stretch
            # puts the full isochoric fibre prestress on the undeformed body, whose tangent is
            # indefinite there (smallest eigenvalue -50 nN/um on the bundle meshes): Newton
            # then needed 20 damped iterations on 'medium' and stalled on 'source'.
            self.problem.restore(self._rest)
            p.set_displacement(self.grip, 0.0 if first[0] else u_grip)
            dt, F_old, t = 1e-3, None, 0.0
            while True:
                dt = step(dt, t)
                t += dt
                F = p.reaction(self.grip)
                if F_old is not None and abs(F - F_old) <= tol * abs(F) and dt >= 10.0:
                    break
                if t > 1e7:
                    raise ProtocolError(f"{self.name}: no isometric steady state after {t:.3g} s",
                                        pd.DataFrame(), {"force_nN": F})
                F_old = F
                dt = min(ISOMETRIC_DT_GROWTH * dt, 1e4)   # L-stable: long steps jump to the steady state
            p.reset_time(0.0)
            self._iso[L] = (self.problem.snapshot(), F / self.area_um2)
        state, P = self._iso[L] if L == 1.0 else self._iso.pop(L)     # kept for L0 only
        self.problem.restore(state)
        self.problem.set_displacement(self.grip, u_grip)
        return P

    def _solver_seed(self, mode: str, dt_s: float):
        """Factorisation of the isometric-state tangent under grip control ``mode`` ('u' or
        'F'), computed once per specimen and mode and handed to the linear solver at the start
        of every release (None if the solver keeps no factorisation). It saves one
        factorisation per release (on the 'source' bundle 22 s with SuperLU, 1.2-1.8 s with
        PARDISO's float32 factors on 2 cores) and keeps every release
        independent of the ones before it. A release that has to refactor keeps the seed
        beside its own factors (``ReusedLUSolver.keep_seed``); with a solver that drops it,
        the next release recomputes it. One seed at a time: a new mode or dt replaces it."""
        p = self.problem
        if not p.linear_solver.keeps_factors:
            return None
        key = (mode, float(dt_s))
        seed = self._seeds.get(key)               # None also where the solver keeps no factors
        dropped = seed is not None and seed.lu is None          # by a refactorisation
        if key not in self._seeds or dropped:
            P_iso = self.isometric_state()
            self._seeds.clear()            # one seed at a time (memory)
            if mode == "F":
                p.set_force(self.grip, P_iso * self.area_um2)
            self._seeds[key] = p.factor_tangent(dt_s, self.activation)
            p.set_displacement(self.grip, 0.0)
        return self._seeds[key]

    def min_tangent_eigenvalue(self, dt_s: float = 1e-3, activation=None) -> float:
        """Smallest eigenvalue (nN/um) of the free-free tangent at the committed state.

        Negative means the quasi-static equilibrium found is unstable (e.g. a
        compressed fibre that would buckle). Shift-invert Lanczos (eigsh) around 0.
        """
        from scipy.sparse.linalg import eigsh
        K, _ = self.problem.tangent(dt_s, self.activation if activation is None else activation)
        K = 0.5 * (K + K.T)
        scale = float(abs(K.diagonal()).mean())
        vals = eigsh(K, k=1, sigma=-1e-3 * scale, which="LM", return_eigenvectors=False)
        return float(vals[0])

    # -------------------------------------------------------------- records
    def _row(self, t, act, dt, iters, rec=None) -> dict:
        p = self.problem
        F = p.reaction(self.grip)
        u = p.section_displacement(self.grip)
        J = p.gauss_J()
        fe = p.element_forces()[:, :, 2]                       # internal axial forces, nN
        group_force = np.bincount(self._group_index, (fe * self._grip_mask).sum(axis=1),
                                  minlength=self.group_ids.size)
        row = {"time_s": t, "length_um": self.L0_um + u, "length_L0": 1.0 + u / self.L0_um,
               "force_nN": F, "stress_kPa": F / self.area_um2, "activation": self._mean_activation(act),
               "dt_s": dt,
               "newton_iterations": iters,
               "newton_accurate_retry": int(rec is not None and rec.accurate_retry),
               "J_min": float(J.min()), "J_max": float(J.max()),
               "t_assembly_s": rec.t_assembly if rec is not None else 0.0,
               "t_solve_s": rec.t_solve if rec is not None else 0.0}
        act = np.asarray(act, float)
        if act.shape == (len(self.fibre_params),) and len(self.fibre_params) > 1 and np.ptp(act) > 0:
            for fp, a in zip(self.fibre_params, act):
                row[f"activation[{fp.name}]"] = float(a)
        if self.group_ids.size > 1:
            for gid, f, a in zip(self.group_ids, group_force, self.group_area_um2):
                row[f"stress_kPa[{gid}]"] = f / a
        return row

    # ------------------------------------------------------------- marching
    def _march(self, t_end: float, drive: Callable[[float], tuple], act: Callable[[float], float],
               ctrl: StepControl, breakpoints=(), what="protocol", vtu=None, vtu_every=10,
               on_breakpoint=None, seed: bool = False) -> pd.DataFrame:
        """Step from t = 0 to t_end; ``drive(t)`` gives ('u', um) or ('F', nN) at time t.

        ``on_breakpoint(t)`` is called when a breakpoint is reached (state committed).
        ``seed``: the march starts from the isometric state (see :meth:`_solver_seed`).
        """
        p = self.problem
        # results must not depend on earlier protocols: the solver starts afresh, or from the
        # seed factorisation of the isometric state that every release of this specimen shares
        p.reset_solver(self._solver_seed(drive(0.0)[0], ctrl.dt_max_s) if seed else None)
        rows = [self._row(0.0, act(0.0), 0.0, 0)]
        vtu = None if vtu is None else VTUSeries(vtu, what.split()[0])
        if vtu is not None:
            vtu.write(p, 0, 0.0)
        stops = sorted({b for b in breakpoints if 0 < b < t_end} | {t_end})
        t, dt, n = 0.0, ctrl.dt0_s, 0
        hist = []                       # (U, dt, mode) of the steps before (newest last), for the predictor
        seg_steps = 0                   # steps since the start or the last breakpoint
        while t < t_end * (1 - 1e-12):
            nxt = next(b for b in stops if b > t * (1 + 1e-12) + 1e-15)
            h = min(dt, nxt - t)
            if nxt - t - h < 1e-3 * h:
                h = nxt - t
            U_old = p.U.copy()
            for cut in range(ctrl.max_cuts + 1):
                mode, val = drive(t + h)
                (p.set_displacement if mode == "u" else p.set_force)(self.grip, val)
                # predictor: linear extrapolation of the last step (same control mode, no
                # breakpoint in between); it cuts Newton to ~1 iteration per step on smooth
                # stretches. If Newton fails from it, the step is retried from U_old first.
                guesses = [None]
                if ctrl.extrapolate and hist and hist[-1][2] == mode:
                    same = hist if all(x[2] == mode for x in hist) else hist[-1:]
                    guesses.insert(0, _extrapolate(U_old, same, h, ctrl.extrapolation_order))
                res = None
                for guess in guesses:
                    try:
                        res = p.step(h, act(t + h), rtol=ctrl.rtol, U_guess=guess)
                        break
                    except ConvergenceError as e:
                        err = e
                if res is None and not seg_steps:
                    # a jump (release, ramp start) Newton cannot take at once: a smaller dt does
                    # not shrink the jump of the drive, so walk the drive up to it first
                    try:
                        res = self._continued_step(mode, val, h, act(t + h), ctrl)
                    except ConvergenceError as e:
                        err = e
                if res is not None:
                    break
                h /= ctrl.cut
            else:
                raise ProtocolError(
                    f"{self.name}: {what}: step from t = {t:.6g} s failed after {ctrl.max_cuts}"
                    f" cut-backs (last dt = {h * ctrl.cut:.3g} s): {err}; the last converged state"
                    f" is at t = {t:.6g} s", pd.DataFrame(rows), {"t_s": t, "error": str(err)})
            at_stop = abs(t + h - nxt) <= 1e-12 * max(nxt, 1.0)
            # the first step of a segment is a jump (release, ramp start): not extrapolated from
            hist = [] if at_stop or not seg_steps else (hist + [(U_old, h, mode)])[-max(1, ctrl.extrapolation_order):]
            seg_steps = 0 if at_stop else seg_steps + 1
            t += h
            n += 1
            it = res.record.iterations
            rows.append(self._row(t, act(t), h, it, res.record))
            if vtu is not None and (n % vtu_every == 0 or t >= t_end * (1 - 1e-12)):
                vtu.write(p, n, t)
            dt = min(h * ctrl.grow, ctrl.dt_max_s) if it <= ctrl.easy_iterations else h
            if on_breakpoint is not None and abs(t - nxt) <= 1e-12 * max(nxt, 1.0) and nxt < t_end:
                on_breakpoint(t)
        return pd.DataFrame(rows)

    def _continued_step(self, mode, val, h, a, ctrl, n_sub: int = 8):
        """One step to the grip target ``val`` (mode 'u' um or 'F' nN) by continuation: the
        same step (dt ``h``, activation ``a``, from the committed CE state) solved for targets
        walking from the committed grip value to ``val`` in ``n_sub`` equal parts, each
        solution the next one's start; only the last is committed. The solution does not depend
        on the path (the step's equations hold only at the final target), so this changes how
        Newton gets there, not the result."""
        p = self.problem
        setter = p.set_displacement if mode == "u" else p.set_force
        v0 = p.section_displacement(self.grip) if mode == "u" else p.reaction(self.grip)
        U = None
        for k in range(1, n_sub):
            setter(self.grip, v0 + (val - v0) * k / n_sub)
            U = p.step(h, a, commit=False, rtol=ctrl.rtol, U_guess=U).U
        setter(self.grip, val)
        return p.step(h, a, rtol=ctrl.rtol, U_guess=U)

    # ------------------------------------------------------------ protocols
    def isometric(self, duration_s: float = 5.0, activation=None, ctrl: StepControl | None = None,
                  vtu_dir=None, onset_s=0.0) -> pd.DataFrame:
        """Isometric activation from rest (SE slack, CE at lm = 1): each fibre type's f_a rises
        from its onset (``onset_s``: seconds, a scalar or a mapping type -> onset) towards its
        level (``activation``, as for the constructor; default the specimen's)."""
        ctrl = ctrl or StepControl(dt0_s=1e-3, dt_max_s=0.05)
        self.problem.restore(self._rest)
        S = float(np.mean([f.S_per_s for f in self.fibre_params]))
        level = self.activation if activation is None else self._activation_levels(activation)
        names = [f.name for f in self.fibre_params]
        if isinstance(onset_s, dict):
            unknown = set(onset_s) - set(names)
            if unknown:
                raise ValueError(f"specimen '{self.name}': onset_s names unknown fibre type(s) {sorted(unknown)}")
            on = np.array([float(onset_s.get(n, 0.0)) for n in names])
        else:
            on = np.full(len(names), float(onset_s))
        if not np.all(np.isfinite(on) & (on >= 0)):
            raise ValueError(f"specimen '{self.name}': onset_s = {onset_s!r} violates rule >= 0 (s)")
        if level.shape[0] == len(names):
            a = lambda t: np.array([hill.activation(t, o, math.inf, S, 0.0, x) for o, x in zip(on, level)])
        else:                                   # per element: one onset for all
            a = lambda t: level * hill.activation(t, float(on.min()), math.inf, S, 0.0, 1.0)
        breaks = sorted({float(o) for o in on if 0 < o < duration_s})
        df = self._march(duration_s, lambda t: ("u", 0.0), a, ctrl, breakpoints=breaks, what="isometric",
                         vtu=vtu_dir)
        df.attrs.update(protocol="isometric", area_um2=self.area_um2, L0_um=self.L0_um)
        return df

    def load_clamp(self, load_fraction: float, duration_s: float = 0.1,
                   ctrl: StepControl | None = None, vtu_dir=None) -> pd.DataFrame:
        """Release at t = 0 from the isometric state to the stress p P_iso, held."""
        if not (0 < load_fraction):
            raise ValueError(f"load_fraction = {load_fraction} violates rule > 0")
        P_iso = self.isometric_state()
        cap = self.eccentric_capacity_kPa()
        if load_fraction * P_iso >= cap:
            raise ValueError(
                f"{self.name}: load {load_fraction} P_iso = {load_fraction * P_iso:.4g} kPa is not reachable:"
                f" it exceeds the CE's eccentric capacity sum(phi P0 f_len) = {cap:.4g} kPa; only the"
                f" passive PE could hold it, after a large, instantaneous stretch")
        F = load_fraction * P_iso * self.area_um2
        df = self._march(duration_s, lambda t: ("F", F), lambda t: self.activation, ctrl or StepControl(),
                         what=f"load_clamp p={load_fraction}", vtu=vtu_dir, seed=True)
        df.attrs.update(protocol="load_clamp", load_fraction=load_fraction, P_iso_kPa=P_iso,
                        area_um2=self.area_um2, L0_um=self.L0_um)
        return df

    def isovelocity(self, V_L0_per_s: float, duration_s: float = 0.05,
                    ctrl: StepControl | None = None, vtu_dir=None) -> pd.DataFrame:
        """Shortening at constant velocity V (L0/s) from the isometric state at t = 0."""
        P_iso = self.isometric_state()
        L0 = self.L0_um
        df = self._march(duration_s, lambda t: ("u", -V_L0_per_s * L0 * t), lambda t: self.activation,
                         ctrl or StepControl(), what=f"isovelocity V={V_L0_per_s}", vtu=vtu_dir, seed=True)
        df.attrs.update(protocol="isovelocity", V_L0_per_s=V_L0_per_s, P_iso_kPa=P_iso,
                        area_um2=self.area_um2, L0_um=self.L0_um)
        return df

    def ramp(self, V_L0_per_s: float, start_length_L0: float, duration_s: float,
             ctrl: StepControl | None = None, vtu_dir=None) -> pd.DataFrame:
        """The intrinsic protocol's isovelocity ramp (:mod:`surrogate.intrinsic`): shortening at V
        (L0/s) from the isometric state at ``start_length_L0`` (> 1) for ``duration_s``; the
        tension as the specimen passes L0 is :func:`surrogate.intrinsic.read_at_L0` of the trace.
        ``attrs['P_iso_kPa']`` is the isometric stress at L0 (the curve's P0)."""
        if not (np.isfinite(V_L0_per_s) and V_L0_per_s > 0):
            raise ValueError(f"{self.name}: ramp V = {V_L0_per_s!r} L0/s violates rule > 0")
        if not (np.isfinite(start_length_L0) and start_length_L0 > 1.0):
            raise ValueError(f"{self.name}: ramp start_length_L0 = {start_length_L0!r} violates rule > 1 "
                             f"(the ramp runs through L0)")
        if not start_length_L0 - V_L0_per_s * duration_s < 1.0:
            raise ValueError(f"{self.name}: a ramp of {duration_s!r} s at {V_L0_per_s!r} L0/s from "
                             f"{start_length_L0!r} L0 does not reach L0")
        P_iso = self.isometric_state()
        self.isometric_state(length_L0=start_length_L0)
        L0 = self.L0_um
        u0 = (start_length_L0 - 1.0) * L0
        df = self._march(duration_s, lambda t: ("u", u0 - V_L0_per_s * L0 * t), lambda t: self.activation,
                         ctrl or StepControl(), what=f"ramp V={V_L0_per_s}", vtu=vtu_dir)
        df.attrs.update(protocol="intrinsic_ramp", V_L0_per_s=V_L0_per_s, start_length_L0=start_length_L0,
                        P_iso_kPa=P_iso, area_um2=self.area_um2, L0_um=self.L0_um)
        return df

    def slack_test(self, dL_fraction: float, ramp_s: float = 1e-3, hold_s: float = 0.3,
                   ctrl: StepControl | None = None, vtu_dir=None,
                   check_stability: bool = True) -> pd.DataFrame:
        """Shortening by dL_fraction L0, linear within ``ramp_s``, then hold.

        Loss of stability: once the SE is slack only the soft matrix resists the
        compression and a slender cylinder can buckle. The march follows the
        symmetric (unbuckled) quasi-static path, which the symmetric mesh and loading
        keep; with ``check_stability`` the smallest eigenvalue of the tangent at the
        end of the ramp (the most compressed state) is stored in
        ``df.attrs['min_tangent_eigenvalue_nN_per_um']`` and ``df.attrs['stable']``
        says whether that path is stable there. A negative value means a real fibre
        would buckle sideways; the recovery time along the symmetric path is then
        the unbuckled one.
        """
        if not (0 < dL_fraction < 1):
            raise ValueError(f"dL_fraction = {dL_fraction} violates rule 0 < dL < 1")
        P_iso = self.isometric_state()
        L0 = self.L0_um
        ctrl = ctrl or StepControl(dt0_s=ramp_s / 10, dt_max_s=1e-3)
        drive = lambda t: ("u", -dL_fraction * L0 * min(t / ramp_s, 1.0))
        eig = {}
        check = (lambda t: eig.setdefault("value", self.min_tangent_eigenvalue())) if check_stability else None
        df = self._march(ramp_s + hold_s, drive, lambda t: self.activation, ctrl, breakpoints=[ramp_s],
                         what=f"slack_test dL={dL_fraction}", vtu=vtu_dir, on_breakpoint=check, seed=True)
        df.attrs.update(protocol="slack_test", dL_fraction=dL_fraction, ramp_s=ramp_s, P_iso_kPa=P_iso,
                        area_um2=self.area_um2, L0_um=self.L0_um)
        if "value" in eig:
            df.attrs.update(min_tangent_eigenvalue_nN_per_um=eig["value"], stable=eig["value"] > 0)
        return df


def _extrapolate(U, hist, h, order):
    """Predictor for the state a step ``h`` after ``U``: the polynomial through ``U`` and the
    states of ``hist`` (``(U_start, dt, mode)`` of the steps before, newest last, same mode)
    of degree ``min(order, len(hist))``, evaluated at t + h (Lagrange, uneven steps).

    Examples
    --------
    >>> U = np.array([4.0]); hist = [(np.array([0.0]), 1.0, "F"), (np.array([1.0]), 1.0, "F")]
    >>> float(_extrapolate(U, hist, 1.0, 1)[0]), float(_extrapolate(U, hist, 2.0, 2)[0])
    (7.0, 16.0)
    """
    k = min(int(order), len(hist))
    pts = [(0.0, U)]                        # (time relative to U's, state)
    t = 0.0
    for Ub, dtb, _ in reversed(hist[-k:]):
        t -= dtb
        pts.append((t, Ub))
    out = np.zeros_like(U)
    for i, (ti, Ui) in enumerate(pts):
        w = 1.0
        for j, (tj, _) in enumerate(pts):
            if j != i:
                w *= (h - tj) / (ti - tj)
        out += w * Ui
    return out


def _axis_nodes(xyz):
    """Two end-face nodes whose in-plane supports remove only the rigid-body modes.

    Node A (nearest the centroid) gets u_x = u_y = 0, node B (the farthest from A on the
    line y = y_A) u_y = 0: a statically determinate support that leaves any uniform
    lateral contraction or expansion about A free.
    """
    c = xyz[:, :2].mean(axis=0)
    d = np.linalg.norm(xyz[:, :2] - c, axis=1)
    centre = int(np.argmin(d))
    tol = 1e-9 * max(1.0, float(d.max()))
    on_line = np.flatnonzero(np.abs(xyz[:, 1] - xyz[centre, 1]) <= tol)
    on_line = on_line[on_line != centre]
    if on_line.size == 0:
        raise ValueError("grips='free' needs a second end-face node on the line y = y_centre")
    return centre, int(on_line[np.argmax(np.abs(xyz[on_line, 0] - xyz[centre, 0]))])


def fibre_specimen(fibre: FibreParams, diameter_um: float = 80.0, preset: str = "medium",
                   matrix=None, linear_solver: str = "auto", fibre_stretch: str = DEFAULT_FIBRE_STRETCH,
                   grips: str = "clamped", volumetric: str = DEFAULT_VOLUMETRIC, activation: float = 1.0,
                   **mesh_kw) -> Specimen:
    """A single straight fibre (O-grid cylinder, L0 = 500 um) as a :class:`Specimen` at
    ``activation`` (0-1, the level of every protocol)."""
    from fullfem.mesh.cylinder import CYLINDER_PRESETS, cylinder_mesh
    kw = {**CYLINDER_PRESETS[preset], **mesh_kw}
    cm = cylinder_mesh(diameter_um, **kw)
    return Specimen(cm.to_mesh(), [fibre], fibre_of=0, matrix=matrix, linear_solver=linear_solver,
                    name=f"{fibre.name} fibre d={diameter_um:g}um {preset}", fibre_stretch=fibre_stretch,
                    grips=grips, volumetric=volumetric, activation=activation)
