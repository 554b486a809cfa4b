"""A quasi-static FE problem: mesh + materials + fibres + boundary data + CE state.

Typical use (units: um, kPa, s, nN)::

    mesh = block_mesh(50, 50, 500, 5, 5, 50)
    bc = DofMap(mesh.n_nodes)
    bc.fix(mesh.nodes_where(2, 0.0))                          # clamp z = 0
    grip = bc.rigid_section(mesh.nodes_where(2, 500.0))       # rigid end z = L
    prob = Problem(mesh, bc, matrix=spec_matrix(), fibre_params=[fast], fibre_of=0)
    prob.set_displacement(grip, 5.0)                          # or prob.set_force(grip, F_nN)
    res = prob.step(dt=1e-3, activation=1.0)                  # Newton; commits CE state
    prob.reaction(grip)                                       # nN, internal force on the grip

:meth:`Problem.step` raises :class:`fullfem.solve.newton.ConvergenceError` on failure and
leaves the committed state untouched, so the caller can retry with a smaller dt.

Examples
--------
>>> from fullfem.mesh.hexmesh import block_mesh
>>> m = block_mesh(1.0, 1.0, 1.0, 1, 1, 1)
>>> bc = DofMap(m.n_nodes)
>>> bc.fix(m.nodes_where(2, 0.0), 2); bc.fix(m.nodes_where(0, 0.0), 0); bc.fix(m.nodes_where(1, 0.0), 1)
>>> grip = bc.rigid_section(m.nodes_where(2, 1.0), fix_lateral=False)
>>> prob = Problem(m, bc, matrix=neo_hookean(1.0, 100.0))
>>> prob.set_force(grip, 0.1)
>>> r = prob.step(dt=1.0)
>>> round(prob.reaction(grip), 10), r.record.converged
(0.1, True)
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numba
import numpy as np

from fullfem.fe.assembly import SparsityPattern, residual_chunks, scatter_chunks, scatter_vector, zero_fill
from fullfem.fe.dofs import DofMap, RigidSection
from fullfem.fe.element import DEFAULT_VOLUMETRIC, LANES, N_GP_OUT, VOLUMETRIC, element_scatter_loop
from fullfem.fe.material import DEFAULT_FIBRE_STRETCH, FIBRE_STRETCH, Material, neo_hookean, spec_matrix  # noqa: F401
from fullfem.mesh.hex8 import DN_GAUSS
from fullfem.mesh.hexmesh import Mesh
from fullfem.solve.linear import NearNull, make_linear_solver, rigid_body_modes
from fullfem.solve.newton import ConvergenceError, NewtonRecord, newton

# tangent buffers kept for reuse by :meth:`Problem.assemble` (at most; each n_ff + n_fp + 1 floats)
TANGENT_POOL = 3
REUSE_SAFETY = 0.1       # reuse the last tangent when last predictor residual x last ratio <= this x rtol


@dataclass
class ProblemState:
    """A committed state of a :class:`Problem` (see :meth:`Problem.snapshot`)."""

    U: np.ndarray            # equation vector, um
    f_eq: np.ndarray         # internal forces on the equations, nN
    lm: np.ndarray           # (m, 8) CE stretch
    gp: np.ndarray           # Gauss-point outputs (J, fibre stretch, fibre stress ...)
    theta: np.ndarray        # (m,) mean dilatation
    f_node: np.ndarray       # (n, 3) nodal internal forces, nN
    f_elem: np.ndarray       # (m, 24) element internal forces, nN
    time: float              # s


class ProblemError(ValueError):
    """Inconsistent problem data (array shapes, ids, activation)."""


@dataclass
class StepResult:
    """Outcome of one converged load step."""

    record: NewtonRecord
    time: float                  # s, time at the end of the step
    reactions: list              # nN, internal force on each rigid section (dofmap.sections order)
    ce_iterations_failed: int    # Gauss points whose CE update failed (0 when converged)
    U: np.ndarray | None = None  # equation vector of the solution, um (a guess for another solve)


def _per_element(x, m, name, dtype):
    a = np.asarray(x, dtype=dtype)
    if a.ndim == 0:
        return np.full(m, a, dtype=dtype)
    if a.shape != (m,):
        raise ProblemError(f"{name} must be a scalar or have shape ({m},), got {a.shape}")
    return np.ascontiguousarray(a)


class Problem:
    """Total-Lagrangian hex8 Q1/P0 problem with Hill fibres.

    Parameters
    ----------
    mesh : :class:`fullfem.mesh.hexmesh.Mesh`
    dofmap : :class:`fullfem.fe.dofs.DofMap` with its constraints (finalized here)
    matrix : a :class:`Material` or a list of them (default: shipped matrix)
    material_of : (m,) index into ``matrix`` (default 0)
    fibre_params : None (no fibres), or a list of :class:`surrogate.params.FibreParams`
        or an (n_types, 9) packed array (:func:`surrogate.params.pack`)
    fibre_of : (m,) fibre type index per element, -1 for no fibre; default the
        mesh's ``fibre_type`` cell data if present, else 0 everywhere. For
        parameters per element pass an (m, 9) array and ``fibre_of=np.arange(m)``.
    n0 : (3,) or (m, 3) reference fibre direction (normalised here), default e_z
    lm0 : initial CE stretch, scalar or (m, 8) (default 1.0: SE slack at lambda_f = 1)
    linear_solver : 'superlu' | 'lu_reuse' | 'amg' | 'pardiso' | 'auto' (see :mod:`fullfem.solve.linear`) or a
        :class:`fullfem.solve.linear.LinearSolver`
    fibre_stretch : 'full' (docs/theory.md section 3, |F n0| = sqrt(n0.C n0), default, like FEBio's
        coupled fibres) or 'isochoric' (sqrt(n0.C~n0), see :mod:`fullfem.fe.material`)
    volumetric : 'mean_dilatation' (Q1/P0, Simo-Taylor-Pister; default, like FEBio's three-field
        hex8 and Abaqus C3D8H) or 'full_integration' (U(J) at the 8 Gauss points: the plain
        displacement hex8, free of the Q1/P0 pressure modes but stiffer, it locks as k_mv/mu grows)
    reuse_tangent : start a load step without a Dirichlet jump (a load clamp, a hold) with one
        modified-Newton iteration on the last tangent of the committed steps, where the last
        predictor residual times the residual ratio that tangent last achieved promises to
        meet ``REUSE_SAFETY * rtol`` (``newton``'s ``K_start``); such a step evaluates no
        tangent when it converges there. Default True. The stored tangent is dropped by
        :meth:`restore`, :meth:`set_ce_state` and :meth:`reset_solver`, so a protocol that
        starts with them does not depend on what ran before. States then end just below the
        Newton tolerance rather than far below it (the paper preset's bundle length traces
        moved by up to 6e-9, its Hill fits by up to 8e-7).
        Measured on the source bundle (``python benchmarks/bundle_bench.py --solvers ''
        [--no-reuse-tangent]``): the force-velocity curve (5 ms steps, 2 cores) 133 against
        150 s; with ``--threads 1 --dt-max 1e-3 --duration 0.05`` (the paper preset's workers)
        p = 0.6 24.9 against 32.6 s, p = 0.3 27.4 against 30.2 s, but p = 0.05 74.3 against
        68.1 s (its slow fibres' slackening makes most tries fail)
    """

    def __init__(self, mesh: Mesh, dofmap: DofMap, matrix=None, material_of=0, fibre_params=None,
                 fibre_of=None, n0=(0.0, 0.0, 1.0), lm0=1.0, linear_solver="auto",
                 fibre_stretch=DEFAULT_FIBRE_STRETCH, volumetric=DEFAULT_VOLUMETRIC, reuse_tangent: bool = True):
        self.mesh = mesh
        self.reuse_tangent = bool(reuse_tangent)
        m = mesh.n_elements
        if fibre_stretch not in FIBRE_STRETCH:
            raise ProblemError(f"fibre_stretch = {fibre_stretch!r}: choose one of {sorted(FIBRE_STRETCH)}")
        self.fibre_stretch = fibre_stretch
        self._fib_mode = FIBRE_STRETCH[fibre_stretch]
        if volumetric not in VOLUMETRIC:
            raise ProblemError(f"volumetric = {volumetric!r}: choose one of {sorted(VOLUMETRIC)}")
        self.volumetric = volumetric
        self._vol_mode = VOLUMETRIC[volumetric]
        if dofmap.n_nodes != mesh.n_nodes:
            raise ProblemError(f"dof map is for {dofmap.n_nodes} nodes, mesh has {mesh.n_nodes}")
        dofmap.finalize()
        self.dofs = dofmap
        mats = [spec_matrix()] if matrix is None else (matrix if isinstance(matrix, (list, tuple)) else [matrix])
        if not all(isinstance(x, Material) for x in mats):
            raise ProblemError("matrix must be a Material or a list of Materials")
        self.materials = list(mats)
        self.mat_law = np.array([x.law for x in mats], np.int64)
        self.mat_par = np.ascontiguousarray(np.stack([x.params for x in mats]))
        self.mat_of = _per_element(material_of, m, "material_of", np.int64)
        if self.mat_of.min() < 0 or self.mat_of.max() >= len(mats):
            raise ProblemError(f"material_of must lie in [0, {len(mats) - 1}]")
        if fibre_params is None:
            self.fib_par = np.zeros((1, 9))
            self.fib_of = np.full(m, -1, np.int64)
        else:
            if isinstance(fibre_params, np.ndarray):
                fp = np.atleast_2d(np.asarray(fibre_params, np.float64))
            else:
                fp = np.stack([f.packed() for f in fibre_params])
            if fp.ndim != 2 or fp.shape[1] != 9:
                raise ProblemError(f"packed fibre parameters must have shape (n_types, 9), got {fp.shape}")
            self.fib_par = np.ascontiguousarray(fp)
            if fibre_of is None:
                fibre_of = mesh.cell_data.get("fibre_type", 0)
            self.fib_of = _per_element(fibre_of, m, "fibre_of", np.int64)
            if self.fib_of.max() >= fp.shape[0] or self.fib_of.min() < -1:
                raise ProblemError(f"fibre_of must lie in [-1, {fp.shape[0] - 1}], got range"
                                   f" [{self.fib_of.min()}, {self.fib_of.max()}]")
        n0 = np.broadcast_to(np.asarray(n0, np.float64), (m, 3))
        nrm = np.linalg.norm(n0, axis=1)
        if not (nrm > 0).all():
            raise ProblemError("fibre direction n0 has zero length in some element")
        self.n0 = np.ascontiguousarray(n0 / nrm[:, None])
        self.lm = np.ascontiguousarray(np.broadcast_to(np.asarray(lm0, np.float64), (m, 8))).copy()
        self.time = 0.0
        self.linear_solver = make_linear_solver(linear_solver)
        ta = time.perf_counter()
        self.pattern = SparsityPattern(mesh.hexes, dofmap.nd2eq, dofmap.n_eq)
        self.t_pattern = time.perf_counter() - ta
        self._rbm = rigid_body_modes(mesh.nodes)
        self._partition = None
        self._forget_tangent()                 # _K_prev: (partition, K_ff) last tangent of the committed steps
        # committed state
        self.U = np.zeros(dofmap.n_eq)
        self.f_node = np.zeros((mesh.n_nodes, 3))
        self.f_eq = np.zeros(dofmap.n_eq)
        self.gp = np.zeros((m, 8, N_GP_OUT))
        self.gp[:, :, 0] = 1.0
        self.gp[:, :, 1] = 1.0
        self.theta = np.ones(m)
        self.f_elem = np.zeros((m, 24))        # element internal nodal forces, nN
        # work buffers
        self._fe = np.zeros((m, 24))
        self._no_slot = np.zeros((0, 24, 24), np.int32)   # residual-only kernel calls scatter no matrix
        self._no_data = np.zeros(0)
        self._tangent_pool: list = []          # tangent buffers for reuse (:meth:`_tangent_buffer`)
        self._lm_trial = self.lm.copy()
        self._lm_rate = np.zeros((m, 8))     # CE stretch rate of the last committed step, 1/s
        #: callables ``hook(dt_s, record, wall_s)`` run after every step attempt (``record``: its
        #: :class:`fullfem.solve.newton.NewtonRecord`, None if Newton failed), e.g. a benchmark's log
        self.step_hooks: list = []
        self.last_assembly_s = {"element_kernel": 0.0, "scatter": 0.0}
        self._gp_trial = self.gp.copy()
        self._status = np.zeros(m, np.int64)
        self._theta_trial = np.ones(m)
        self._f_node_trial = np.zeros((mesh.n_nodes, 3))
        self._trial = None

    # -- boundary data -------------------------------------------------------
    @property
    def sections(self) -> list[RigidSection]:
        return self.dofs.sections

    def set_displacement(self, section, value_um: float) -> None:
        """Prescribe the axial displacement (um) of a rigid section for the next steps."""
        self.dofs.set_displacement(section, value_um)

    def set_force(self, section, force_nN: float) -> None:
        """Prescribe the total axial force (nN) on a rigid section for the next steps."""
        self.dofs.set_force(section, force_nN)

    def set_ce_state(self, lm) -> None:
        """Overwrite the committed CE stretch, scalar or (m, 8)."""
        self.lm[:] = np.broadcast_to(np.asarray(lm, np.float64), self.lm.shape)
        self._lm_rate[:] = 0.0
        self._forget_tangent()

    # -- evaluation ----------------------------------------------------------------
    def _activation(self, activation):
        a = np.asarray(activation, np.float64)
        m = self.mesh.n_elements
        if a.ndim == 0:
            out = np.full(m, float(a))
        elif a.shape == (self.fib_par.shape[0],) and a.shape != (m,):
            out = a[np.maximum(self.fib_of, 0)]
        elif a.shape == (m,):
            out = a.copy()
        else:
            raise ProblemError(f"activation must be a scalar, per fibre type ({self.fib_par.shape[0]},)"
                               f" or per element ({m},), got shape {a.shape}")
        if not (np.isfinite(out).all() and (out >= 0).all() and (out <= 1).all()):
            raise ProblemError("activation must lie in [0, 1]")
        return out

    def node_displacements(self, U=None) -> np.ndarray:
        """(n, 3) nodal displacements (um) of equation vector U (default: committed)."""
        U = self.U if U is None else U
        return U[self.dofs.nd2eq].reshape(-1, 3)

    def assemble(self, U, dt, act, want_K=True):
        """Internal forces and tangent at U with the committed CE state.

        Returns ``(f_eq (n_eq,) nN, data nN/um or None, ok)``; ``data`` is a fresh tangent
        buffer in the layout of the current free partition: the free-free block's CSR data,
        then the free-prescribed block's, then one slot that collects the prescribed rows (the
        element kernel adds the element matrices straight into it, chunk by chunk). Trial CE state, Gauss-point
        data and nodal forces are kept in the trial buffers; ``last_assembly_s`` holds the
        call's wall time split into the element kernel (with the matrix scatter) and the
        (serial) scatter of the nodal forces, s.
        """
        u = np.ascontiguousarray(self.node_displacements(U))
        args = (self.mat_of, self.mat_law, self.mat_par, self.fib_of, self.fib_par, self.n0, act, self.lm,
                float(dt))
        trial = (self._fe, self._lm_trial, self._gp_trial, self._status, self._theta_trial)
        t0 = time.perf_counter()
        if want_K:
            slot, n_ff, n_fp, chunk_ptr, chunks, colour_ptr = self._free_partition()[5]
            data = self._tangent_buffer(n_ff + n_fp + 1)   # [free-free | free-prescribed | the rest]
        else:                                      # contiguous chunks, two per thread, one colour
            slot, data = self._no_slot, self._no_data
            chunk_ptr, chunks, colour_ptr = residual_chunks(self.mesh.n_elements, 2 * numba.get_num_threads(), LANES)
        element_scatter_loop(self.mesh.nodes, self.mesh.hexes, u, DN_GAUSS, chunk_ptr, chunks, colour_ptr,
                             *args, *trial, self._fib_mode, self._vol_mode, slot, data, bool(want_K))
        t1 = time.perf_counter()
        scatter_vector(self._fe, self.mesh.hexes, self._f_node_trial)
        self.last_assembly_s = {"element_kernel": t1 - t0, "scatter": time.perf_counter() - t1}
        f_eq = np.bincount(self.dofs.nd2eq, self._f_node_trial.ravel(), minlength=self.dofs.n_eq)
        ok = not self._status.any()
        return f_eq, (data if want_K else None), ok

    def _tangent_buffer(self, n):
        """A zeroed tangent buffer of ``n`` floats: one of the last :data:`TANGENT_POOL` that
        nothing references any more (no CSR view of it alive: a kept tangent keeps its buffer),
        else a new one. Reusing mapped memory matters: the pages of a fresh ``np.zeros`` (47 MB for
        the source bundle) are mapped one by one as the parallel kernel first writes them, and
        those page faults made the bundle's two-thread element kernel take 157-174 ms (median of
        9) instead of 90-92 ms (``benchmarks/fe_assembly.py`` times whole assemblies)."""
        for buf in self._tangent_pool:
            if buf.size == n and sys.getrefcount(buf) <= 3:    # the list, ``buf``, the argument
                zero_fill(buf)
                return buf
        buf = np.zeros(n)
        keep = [b for b in self._tangent_pool if b.size == n]
        self._tangent_pool = keep[max(0, len(keep) + 1 - TANGENT_POOL):] + [buf]
        return buf

    def _free_partition(self):
        key = self.dofs.is_prescribed.tobytes()
        if self._partition is None or self._partition[0] != key:
            free = np.flatnonzero(~self.dofs.is_prescribed)
            pres = np.flatnonzero(self.dofs.is_prescribed)
            ff = self.pattern.submatrix_map(free)
            fp = self.pattern.submatrix_map(free, pres)
            B = np.zeros((self.dofs.n_eq, 6))
            B[self.dofs.nd2eq] = self._rbm
            rep = self.dofs.eq_rep_dof[free]
            nodes, rank = np.unique(rep // 3, return_inverse=True)
            nn = NearNull(np.ascontiguousarray(B[free]), 3 * rank + rep % 3, 3 * nodes.size,
                          np.ascontiguousarray(self.mesh.nodes[rep // 3]))
            # element entry -> its slot in the tangent buffer [K_ff data | K_fp data | one slot
            # collecting the prescribed rows], so the element kernel fills both blocks directly
            slot = np.full(self.pattern.nnz, ff[2].size + fp[2].size, np.int32)
            slot[ff[2]] = np.arange(ff[2].size, dtype=np.int32)
            slot[fp[2]] = ff[2].size + np.arange(fp[2].size, dtype=np.int32)
            # element chunks that run in parallel share no node and no free equation of several
            # nodes (a force-controlled rigid section's); enough chunks for every thread
            eq_of = self.dofs.nd2eq.reshape(-1, 3)[self.mesh.hexes].reshape(self.mesh.n_elements, -1)
            shared = (np.bincount(self.dofs.nd2eq, minlength=self.dofs.n_eq) > 1) & ~self.dofs.is_prescribed
            groups = scatter_chunks(self.mesh.hexes, self.mesh.n_nodes, np.where(shared[eq_of], eq_of, -1),
                                    n_chunks=max(16, 8 * numba.config.NUMBA_NUM_THREADS))
            self._partition = (key, free, pres, ff, fp, nn,
                               (slot[self.pattern.elem_map], ff[2].size, fp[2].size, *groups))
        return self._partition[1:]

    def _tangent_blocks(self, data):
        """The free-free and free-prescribed tangent blocks (CSR, nN/um) of an :meth:`assemble`
        buffer: views of it, no copies."""
        import scipy.sparse as sp
        free, presc, ff, fp, _, (_, n_ff, *_) = self._free_partition()
        return (sp.csr_matrix((data[:n_ff], ff[1], ff[0]), shape=(free.size, free.size)),
                sp.csr_matrix((data[n_ff:-1], fp[1], fp[0]), shape=(free.size, presc.size)))

    # -- load step -------------------------------------------------------------------
    def step(self, dt: float, activation=0.0, *, commit: bool = True, rtol: float = 1e-8,
             utol: float = 1e-4, max_iter: int = 25, U_guess=None) -> StepResult:
        """Solve one load step to the current boundary data; the CE update uses ``dt`` (s).

        Parameters
        ----------
        dt : time step, s (> 0), for the backward-Euler CE update
        activation : f_a at the end of the step: scalar, per fibre type or per element
        commit : commit the converged state (CE stretch, displacements, forces)
        rtol, utol, max_iter : Newton controls (see :func:`fullfem.solve.newton.newton`)
        U_guess : optional initial equation vector (prescribed entries are overwritten)

        Raises
        ------
        ConvergenceError : Newton failed; the committed state is unchanged.
        """
        if not (np.isfinite(dt) and dt > 0):
            raise ProblemError(f"dt = {dt!r} s must be positive")
        act = self._activation(activation)
        free, presc, _, _, B, _ = self._free_partition()
        bc = self.dofs
        U0 = (self.U if U_guess is None else np.asarray(U_guess, np.float64)).copy()
        dU_presc = bc.value[presc] - U0[presc]
        self._guess_ce_state(dt)
        nf = free.size
        partition = self._partition
        K_start = None
        if self.reuse_tangent and self._K_prev is not None and self._K_prev[0] is partition:
            if self._reuse_rho is None or self._r0_rel * self._reuse_rho <= REUSE_SAFETY * rtol:
                K_start = self._K_prev[1]
            else:
                self._reuse_rho *= 0.5             # retried after a while even when it failed
        K_last = [None]

        def evaluate(U, want_K):
            f_eq, data, ok = self.assemble(U, dt, act, want_K)
            R = f_eq[free] - bc.f_ext[free]
            K = Kfp = None
            if want_K:
                K, Kfp = self._tangent_blocks(data)
                K_last[0] = K
            with np.errstate(over="ignore", invalid="ignore"):   # a wild line-search trial
                ref = float(np.linalg.norm(f_eq[presc])) + float(np.linalg.norm(bc.f_ext[free]))
                ok = ok and bool(np.isfinite(ref) and np.isfinite(np.linalg.norm(R)))
            self._trial = (U, f_eq)
            return R, K, Kfp, ref, ok

        where = f"step at t = {self.time + dt:.6g} s (dt = {dt:.3g} s)"
        t_start = time.perf_counter()
        if nf == 0:
            U = U0
            U[presc] += dU_presc
            evaluate(U, False)
            rec = NewtonRecord(converged=True)
        else:
            try:
                U, rec = newton(evaluate, U0, free, self.linear_solver, dU_presc=dU_presc, presc=presc,
                                rtol=rtol, utol=utol, max_iter=max_iter, near_null=B, where=where,
                                K_start=K_start)
            except ConvergenceError:
                self._trial = None
                self._reuse_outcome(K_start, None)
                for hook in self.step_hooks:
                    hook(dt, None, time.perf_counter() - t_start)
                raise
        for hook in self.step_hooks:
            hook(dt, rec, time.perf_counter() - t_start)
        self._trial_dt = dt
        self._reuse_outcome(K_start, rec)
        reactions = [float(self._trial[1][e]) for e in bc.section_eq]
        if commit:
            self.commit()
            if K_last[0] is not None:
                self._K_prev = (partition, K_last[0])
        return StepResult(rec, self.time if commit else self.time + dt, reactions,
                          int((self._status == 2).sum()), U.copy())

    def _forget_tangent(self) -> None:
        """Drop the stored tangent of the last steps (what follows must not depend on them)."""
        self._K_prev = None
        self._reuse_rho = None                 # residual ratio of the last modified-Newton iteration
        self._r0_rel = 0.0                     # relative residual at the last step's predictor

    def _reuse_outcome(self, K_start, rec) -> None:
        """Record what the next step's choice of tangent reuse goes by: the predictor's relative
        residual, and (after a try) the residual ratio the reused tangent achieved (1 if it was
        rejected or Newton failed)."""
        if rec is None:                        # Newton failed
            if K_start is not None:
                self._reuse_rho = 1.0
            return
        self._r0_rel = rec.residuals[0] / max(rec.reference, 1e-300)
        if K_start is not None and rec.iterations > 0:     # (converged at the predictor: no ratio)
            kept = rec.reused_tangent == "kept"
            self._reuse_rho = rec.residuals[1] / max(rec.residuals[0], 1e-300) if kept else 1.0

    def _guess_ce_state(self, dt: float) -> None:
        """Start the trial CE state of a step from the committed one, extrapolated at the last
        committed step's rate: the CE update of the first evaluation starts from it (and each
        later evaluation from the previous one), so results depend only on the committed state."""
        np.multiply(self._lm_rate, dt, out=self._lm_trial)
        self._lm_trial += self.lm

    def commit(self) -> None:
        """Accept the last converged step: CE stretch, displacements, forces, time."""
        if self._trial is None:
            raise ProblemError("nothing to commit: no step was solved since the last commit")
        self.U, self.f_eq = self._trial[0].copy(), self._trial[1].copy()
        np.subtract(self._lm_trial, self.lm, out=self._lm_rate)
        self._lm_rate /= self._trial_dt
        self.lm[:] = self._lm_trial
        self.gp[:] = self._gp_trial
        self.theta[:] = self._theta_trial
        self.f_node[:] = self._f_node_trial
        self.f_elem[:] = self._fe
        self.time += self._trial_dt
        self._trial = None

    # -- state ---------------------------------------------------------------------------
    def snapshot(self) -> ProblemState:
        """A copy of the committed state (restore it with :meth:`restore`)."""
        return ProblemState(self.U.copy(), self.f_eq.copy(), self.lm.copy(), self.gp.copy(),
                            self.theta.copy(), self.f_node.copy(), self.f_elem.copy(), float(self.time))

    def restore(self, state: ProblemState) -> None:
        """Make ``state`` (from :meth:`snapshot` of this problem) the committed state."""
        if state.U.shape != self.U.shape or state.lm.shape != self.lm.shape:
            raise ProblemError("restore: the state was taken from a different problem")
        self.U, self.f_eq = state.U.copy(), state.f_eq.copy()
        self.lm[:], self.gp[:], self.theta[:] = state.lm, state.gp, state.theta
        self._lm_rate[:] = 0.0
        self.f_node[:], self.f_elem[:] = state.f_node, state.f_elem
        self.time = state.time
        self._trial = None
        self._forget_tangent()

    def tangent(self, dt: float, activation=1.0):
        """Free-free tangent at the committed state under the current boundary data.

        Returns ``(K, near_null)``: K (CSR, nN/um) on the free equations with the CE
        update of step ``dt`` (s) at ``activation``, and the :class:`fullfem.solve.linear.NearNull`
        (rigid-body modes, node blocking, coordinates) the linear solvers take. The
        committed state is not changed.
        """
        nn = self._free_partition()[4]
        self._guess_ce_state(dt)
        _, data, _ = self.assemble(self.U, dt, self._activation(activation))
        return self._tangent_blocks(data)[0], nn

    # -- solver and clock ----------------------------------------------------------------
    def factor_tangent(self, dt: float, activation=1.0):
        """Factor the tangent at the committed state (:meth:`tangent`) for the solves that
        follow; returns the linear solver's seed for :meth:`reset_solver` (None if the solver
        keeps no factors, ``linear_solver.keeps_factors``)."""
        if not self.linear_solver.keeps_factors:
            return None
        return self.linear_solver.factor(*self.tangent(dt, activation))

    def reset_solver(self, seed=None) -> None:
        """Drop the linear solver's reusable state (so what follows does not depend on the past),
        or start it from ``seed`` (from :meth:`factor_tangent`)."""
        self.linear_solver.reset(seed)
        self._forget_tangent()

    def reset_time(self, t_s: float = 0.0) -> None:
        """Set the clock of the committed state (s), e.g. to 0 at the start of a protocol."""
        if not np.isfinite(t_s):
            raise ProblemError(f"reset_time: t = {t_s!r} s must be finite")
        self.time = float(t_s)

    # -- results -----------------------------------------------------------------------
    def reaction(self, where, comp: int | None = None) -> float:
        """Internal force (nN) of the committed state on a rigid section, or on ``comp`` of a node set.

        Equal to the force the support exerts on the body; for a force-controlled
        section it equals the applied force to Newton tolerance.
        """
        if isinstance(where, RigidSection):
            return float(self.f_eq[self.dofs.eq(where)])
        if comp is None:
            raise ProblemError("reaction on a node set needs comp (0, 1 or 2)")
        return float(self.f_node[np.asarray(where, np.int64), int(comp)].sum())

    def section_displacement(self, section) -> float:
        """Committed axial displacement (um) of a rigid section."""
        return float(self.U[self.dofs.eq(section)])

    def fibre_stress(self) -> np.ndarray:
        """(m, 8) committed nominal fibre stress P_fib at the Gauss points, kPa."""
        return self.gp[:, :, 2].copy()

    def element_forces(self) -> np.ndarray:
        """(m, 8, 3) committed internal nodal forces of every element, nN (node order of ``hexes``)."""
        return self.f_elem.reshape(-1, 8, 3).copy()

    def gauss_J(self) -> np.ndarray:
        """(m, 8) committed det F at the Gauss points."""
        return self.gp[:, :, 0].copy()
