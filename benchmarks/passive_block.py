"""Passive stretch of a 50 x 50 x 500 um block (fibre axis z) to 1.1 L in equal steps.

Face z = 0 clamped (u = 0); face z = L pulled: ``--grip free`` prescribes only
u_z there, ``--grip rigid`` also fixes u_x = u_y = 0 (a rigid end section).
Materials: ``spec`` (shipped matrix + fast-fibre PE term, zero activation),
``mooney-rivlin`` (c1 = 1.25 kPa, c2 = 0, k = 1000 kPa), ``neo-hookean``
(mu = 2.5 kPa, lambda = 1000 - 2 mu / 3 kPa, i.e. bulk modulus 1000 kPa).

Example::

    OPENBLAS_NUM_THREADS=1 NUMBA_CACHE_DIR=/tmp/numba_fe python benchmarks/passive_block.py \\
        --nx 5 --ny 5 --nz 50 --grip rigid --material spec --solver superlu
"""
from __future__ import annotations

import argparse
import json
import warnings
import os
import sys
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fullfem.fe.dofs import DofMap  # noqa: E402
from fullfem.fe.material import mooney_rivlin, neo_hookean, spec_matrix  # noqa: E402
from fullfem.mesh.hexmesh import block_mesh  # noqa: E402
from fullfem.fe.problem import Problem  # noqa: E402
from fullfem.solve.linear import solver_info  # noqa: E402

MU_NH, K_BULK = 2.5, 1000.0


def build(args):
    L = args.lz
    mesh = block_mesh(args.lx, args.ly, L, args.nx, args.ny, args.nz)
    bc = DofMap(mesh.n_nodes)
    bc.fix(mesh.nodes_where(2, 0.0))
    top = mesh.nodes_where(2, L)
    grip = None
    if args.grip == "rigid":
        grip = bc.rigid_section(top, axis=2, fix_lateral=True)
    else:
        bc.fix(top, 2, 0.0)
    fib = None
    if args.material == "spec":
        from surrogate.params import load_parameter_set
        ps = load_parameter_set()
        mat, fib = spec_matrix(ps.matrix), [ps.fibres["fast"]]
    elif args.material == "mooney-rivlin":
        mat = mooney_rivlin(1.25, 0.0, K_BULK)
    else:
        mat = neo_hookean(MU_NH, K_BULK - 2.0 * MU_NH / 3.0)
    prob = Problem(mesh, bc, matrix=mat, fibre_params=fib, linear_solver=args.solver)
    return mesh, prob, top, grip


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--nx", type=int, default=5)
    ap.add_argument("--ny", type=int, default=5)
    ap.add_argument("--nz", type=int, default=50)
    ap.add_argument("--lx", type=float, default=50.0, help="um")
    ap.add_argument("--ly", type=float, default=50.0, help="um")
    ap.add_argument("--lz", type=float, default=500.0, help="um")
    ap.add_argument("--stretch", type=float, default=1.1)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--grip", choices=["free", "rigid"], default="rigid")
    ap.add_argument("--material", choices=["spec", "mooney-rivlin", "neo-hookean"], default="spec")
    ap.add_argument("--solver", default="auto", help="superlu | amg | pardiso | auto")
    ap.add_argument("--rtol", type=float, default=1e-8)
    ap.add_argument("--only-steps", type=int, default=None,
                    help="stop after this many of the --steps load steps (quick checks of big meshes)")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "out" / "passive_block.json"))
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore", module="pyamg")

    t0 = time.perf_counter()
    mesh, prob, top, grip = build(args)
    t_setup = time.perf_counter() - t0
    print(f"mesh {args.nx}x{args.ny}x{args.nz}: {mesh.n_nodes} nodes, {mesh.n_elements} hexes,"
          f" {prob.dofs.n_eq} equations, nnz {prob.pattern.nnz}; setup {t_setup:.2f} s"
          f" (pattern {prob.t_pattern:.2f} s); material {args.material}, grip {args.grip},"
          f" solver {args.solver}")
    steps = []
    tot = dict(assembly=0.0, solve=0.0, wall=0.0)
    n_run = args.steps if args.only_steps is None else min(args.only_steps, args.steps)
    for k in range(1, n_run + 1):
        d = args.lz * (args.stretch - 1.0) * k / args.steps
        if grip is not None:
            prob.set_displacement(grip, d)
        else:
            prob.dofs.set_values(top, 2, d)
        ts = time.perf_counter()
        res = prob.step(dt=1.0, activation=0.0, rtol=args.rtol)
        wall = time.perf_counter() - ts
        rec = res.record
        force = prob.reaction(top, 2)
        J = prob.gauss_J()
        th = prob.theta
        steps.append(dict(step=k, displacement_um=d, stretch=1.0 + d / args.lz, force_nN=force,
                          nominal_stress_kPa=force / (args.lx * args.ly), iterations=rec.iterations,
                          accurate_retry=rec.accurate_retry, first_attempt_iterations=rec.first_attempt_iterations,
                          relative_residuals=rec.relative_residuals.tolist(),
                          t_assembly_s=rec.t_assembly, t_solve_s=rec.t_solve, t_wall_s=wall,
                          J_gauss_min=float(J.min()), J_gauss_max=float(J.max()),
                          theta_min=float(th.min()), theta_max=float(th.max())))
        tot["assembly"] += rec.t_assembly
        tot["solve"] += rec.t_solve
        tot["wall"] += wall
        print(f"step {k:2d}  lambda {1 + d / args.lz:.3f}  F(z=L) {force:12.4f} nN"
              f"  P {force / (args.lx * args.ly):8.4f} kPa  iters {rec.iterations}"
              f"{f' (after {rec.first_attempt_iterations} stalled)' if rec.accurate_retry else ''}"
              f"  res {' '.join(f'{r:.1e}' for r in rec.relative_residuals)}"
              f"  theta [{th.min():.5f}, {th.max():.5f}]  t {wall:.2f} s")
    n_it = sum(s["iterations"] for s in steps)
    rest = tot["wall"] - tot["assembly"] - tot["solve"]
    print(f"total: {n_it} Newton iterations, wall {tot['wall']:.2f} s = assembly {tot['assembly']:.2f} s"
          f" ({tot['assembly'] / max(n_it + len(steps), 1):.3f} s per assembly) + linear solve"
          f" {tot['solve']:.2f} s + rest {rest:.2f} s; setup {t_setup:.2f} s")
    out = dict(args=vars(args), n_nodes=mesh.n_nodes, n_elements=mesh.n_elements, n_eq=prob.dofs.n_eq,
               nnz=prob.pattern.nnz, t_setup_s=t_setup, t_pattern_s=prob.t_pattern, steps=steps,
               total=dict(iterations=n_it, t_wall_s=tot["wall"], t_assembly_s=tot["assembly"],
                          t_solve_s=tot["solve"], t_rest_s=rest),
               threads=int(os.environ.get("NUMBA_NUM_THREADS", os.cpu_count() or 1)),
               solver=solver_info(prob.linear_solver))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}")
    return out


if __name__ == "__main__":
    main()
