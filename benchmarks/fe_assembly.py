"""Assembly time per Newton iteration and a linear-solver comparison on one block.

Default block: 50 x 50 x 500 um meshed 20 x 20 x 52 (23,373 nodes, 20,800 hexes,
68,796 free dofs with z = 0 clamped and a rigid grip at z = L): shipped matrix + fast
fibres, at the equilibrium of a passive 2 % stretch, assembled for an activation step
(a = 1, dt = 1 ms, CE at its isometric equilibrium stretch). Only public calls:
``Problem.assemble`` (its ``last_assembly_s`` splits element kernel and scatter) and
``Problem.tangent``.

Example::

    OPENBLAS_NUM_THREADS=1 NUMBA_CACHE_DIR=/tmp/numba_fe python benchmarks/fe_assembly.py
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import warnings

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fullfem.fe.dofs import DofMap  # noqa: E402
from fullfem.fe.material import spec_matrix  # noqa: E402
from fullfem.mesh.hexmesh import block_mesh  # noqa: E402
from fullfem.fe.problem import Problem  # noqa: E402
from fullfem.solve.linear import LinearSolverError, make_linear_solver  # noqa: E402
from surrogate.hill import isometric_equilibrium  # noqa: E402
from surrogate.params import load_parameter_set  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--nx", type=int, default=20)
    ap.add_argument("--ny", type=int, default=20)
    ap.add_argument("--nz", type=int, default=52)
    ap.add_argument("--repeat", type=int, default=5, help="assemblies to time")
    ap.add_argument("--solvers", default="amg,superlu,pardiso,lu_reuse",
                    help="comma-separated linear solvers to compare on the tangent; '' times the assembly only")
    ap.add_argument("--step-solver", default="amg", help="linear solver of the passive Newton step")
    ap.add_argument("--tol", type=float, default=1e-8, help="relative tolerance of iterative solvers")
    ap.add_argument("--superlu-max-dofs", type=float, default=30000,
                    help="skip superlu above this size (67k dofs took > 17 min and > 5 GB on 2 shared cores)")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "out" / "fe_assembly.json"))
    args = ap.parse_args(argv)
    from fullfem.solve.linear import LINEAR_SOLVERS
    args.solvers = [x.strip() for x in args.solvers.split(",") if x.strip()]
    unknown = [x for x in args.solvers if x not in LINEAR_SOLVERS]
    if unknown:
        ap.error(f"--solvers: unknown linear solver(s) {unknown}; known: {sorted(LINEAR_SOLVERS)}")
    warnings.filterwarnings("ignore", module="pyamg")

    ps = load_parameter_set()
    L = 500.0
    mesh = block_mesh(50.0, 50.0, L, args.nx, args.ny, args.nz)
    bc = DofMap(mesh.n_nodes)
    bc.fix(mesh.nodes_where(2, 0.0))
    grip = bc.rigid_section(mesh.nodes_where(2, L))
    t0 = time.perf_counter()
    prob = Problem(mesh, bc, matrix=spec_matrix(ps.matrix), fibre_params=[ps.fibres["fast"]],
                   linear_solver=args.step_solver)
    t_setup = time.perf_counter() - t0
    # equilibrium state: passive 2 % stretch (one Newton solve), then an activation
    # step's first iteration (a = 1, dt = 1 ms) from the isometric CE state
    prob.set_displacement(grip, 0.02 * L)
    t = time.perf_counter()
    rec = prob.step(dt=1.0, activation=0.0).record
    t_step = time.perf_counter() - t
    print(f"passive 2 % step: {rec.iterations} Newton iterations, {t_step:.2f} s"
          f" (assembly {rec.t_assembly:.2f} s, {args.step_solver} {rec.t_solve:.2f} s)")
    prob.set_ce_state(isometric_equilibrium(ps.fibres["fast"].packed())[0])
    U = prob.U.copy()
    rng = np.random.default_rng(0)
    act = np.ones(mesh.n_elements)
    prob.assemble(U, 1e-3, act)                     # compile / warm up
    times = []
    t_resid = time.perf_counter()
    prob.assemble(U, 1e-3, act, want_K=False)
    t_resid = time.perf_counter() - t_resid
    splits = []                                      # element kernel vs scatter of each call
    for _ in range(args.repeat):
        t = time.perf_counter()
        f_eq, data, ok = prob.assemble(U, 1e-3, act)
        times.append(time.perf_counter() - t)
        splits.append(dict(prob.last_assembly_s))
    t_kernel = float(np.median([x["element_kernel"] for x in splits]))
    t_scatter = float(np.median([x["scatter"] for x in splits]))
    m = mesh.n_elements
    print(f"block {args.nx}x{args.ny}x{args.nz}: {mesh.n_nodes} nodes, {m} hexes, {bc.n_eq} equations,"
          f" nnz {prob.pattern.nnz}; setup (pattern + maps) {t_setup:.2f} s")
    print(f"assembly (K + f) per Newton iteration: median {np.median(times):.3f} s, min {min(times):.3f} s"
          f" (element kernel {t_kernel:.3f} s = {1e6 * t_kernel / m:.2f} us per hex8 + serial scatter"
          f" {t_scatter:.3f} s); residual only {t_resid:.3f} s")

    # linear-solver comparison on the free-free tangent of the passive equilibrium (SPD)
    results, K = {}, None
    if args.solvers:
        K, B = prob.tangent(1.0, 0.0)
        b = rng.standard_normal(K.shape[0]) * np.sqrt(np.abs(K.diagonal()))
        print(f"passive-equilibrium free-free tangent: {K.shape[0]} dofs, nnz {K.nnz}")
    for name in args.solvers:
        if name == "superlu" and K.shape[0] > args.superlu_max_dofs:
            print(f"  superlu  skipped: {K.shape[0]} dofs > --superlu-max-dofs {args.superlu_max_dofs:.0f}")
            results[name] = dict(available=True, skipped=True)
            continue
        try:
            solver = make_linear_solver(name)
        except LinearSolverError as e:
            print(f"  {name:8s} unavailable: {e}")
            results[name] = dict(available=False, error=str(e))
            continue
        t = time.perf_counter()
        try:
            x = solver.solve(K, b, args.tol, B)
        except LinearSolverError as e:
            dt = time.perf_counter() - t
            print(f"  {name:8s} {dt:7.2f} s   FAILED: {e}")
            results[name] = dict(available=True, t_s=dt, error=str(e))
            continue
        dt = time.perf_counter() - t
        rel = float(np.linalg.norm(K @ x - b) / np.linalg.norm(b))
        extra = f", {solver.last_iterations} CG iterations" if name == "amg" else ""
        print(f"  {name:8s} {dt:7.2f} s   rel. residual {rel:.1e}{extra}")
        results[name] = dict(available=True, t_s=dt, rel_residual=rel,
                             iterations=getattr(solver, "last_iterations", None))
    out = dict(args=vars(args), n_nodes=mesh.n_nodes, n_elements=m, n_eq=bc.n_eq, n_free=None if K is None else int(K.shape[0]),
               nnz=prob.pattern.nnz, t_setup_s=t_setup, t_passive_step_s=t_step, passive_step_iterations=rec.iterations, t_assembly_s=times, t_assembly_median_s=float(np.median(times)),
               t_element_kernel_s=t_kernel, t_element_kernel_us_per_hex=1e6 * t_kernel / m, t_scatter_s=t_scatter, t_residual_only_s=t_resid,
               linear_solvers=results, numba_threads=int(os.environ.get("NUMBA_NUM_THREADS", os.cpu_count() or 1)))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}")
    return out


if __name__ == "__main__":
    main()
