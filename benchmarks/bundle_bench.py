"""Bundle FE benchmark: load clamps and a force-velocity curve at a given mesh resolution.

Each configuration runs in its own subprocess so that its peak resident memory
(the process's high-water mark, ``workflows.runner.peak_rss_mib``, which counts
numpy/scipy/SuperLU/PARDISO allocations, unlike tracemalloc) is its own. Per configuration: mesh build, the
isometric steady state (computed once, reused by every clamp of the curve), then
one load clamp per load, each timed (the isometric state and the factorisation of
its tangent, which seeds the linear solver of every clamp, are shared); with
``--factor-compare`` also one factorisation of the tangent per ordering.

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/bundle_bench.py                 # source mesh, full run
    python benchmarks/bundle_bench.py --preset coarse --loads 0.3 --solvers ''
    python benchmarks/bundle_bench.py --preset medium --loads '' --factor-compare
    # the paper preset's conditions (one thread per worker, 1 ms steps), with and without
    # the modified-Newton start on the last tangent (Problem reuse_tangent)
    python benchmarks/bundle_bench.py --solvers '' --threads 1 --dt-max 1e-3 --loads 0.05,0.1,0.3,0.6 [--no-reuse-tangent]

Targets (2 cores): issue 4, one load clamp <= 60 s, the curve (>= 10 loads) <= 5 min, peak
memory <= 2 GB (met: 5.6-25 s, 133 s, 1.24 GB with PARDISO); issue 13, the curve <= 2 min (since
the seed's PARDISO analysis is shared: 102.3-126.2 s in six runs, median 118.4 s, 1.53 GB, 2 cores;
a session later 101.7-107.0 s in four runs, a54a974 and 852da25, 1.53-1.58 GB).
Output: ``benchmarks/out/bundle_bench.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

CURVE_LOADS = (0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)   # >= 10 loads; p <= 0.05: see the note

from workflows.runner import peak_rss_mib as peak_rss_mb  # noqa: E402


def run_config(preset: str, solver: str, loads, duration_s: float, dt_max_s: float, factor_orderings,
               time_budget_s: float, progress_file: str | None = None, reuse_tangent: bool = True) -> dict:
    """One configuration in this process (called in the subprocess).

    After every phase the results so far are written to ``progress_file`` (JSON), so a
    configuration killed at its time limit still reports what it measured.
    """
    import numpy as np
    import scipy.sparse.linalg as spla

    from fullfem.specimen.bundle import bundle_specimen, bundle_surrogate
    from fullfem.specimen.protocols import ProtocolError, StepControl
    from homogenize.extract import TraceError, window_velocity

    import numba
    out = {"preset": preset, "solver": solver, "duration_s": duration_s, "dt_max_s": dt_max_s,
           "reuse_tangent": reuse_tangent, "numba_threads": numba.get_num_threads(),
           "MKL_NUM_THREADS": os.environ.get("MKL_NUM_THREADS")}

    def save():
        from fullfem.solve.linear import solver_info
        out["peak_rss_mb"] = peak_rss_mb()
        out["solver_info"] = solver_info(spec.problem.linear_solver)     # which factorisation ran
        out["t_elapsed_s"] = time.perf_counter() - t0
        if progress_file:
            Path(progress_file).write_text(json.dumps(out))

    t0 = time.perf_counter()
    spec = bundle_specimen(preset=preset, linear_solver=solver)
    spec.problem.reuse_tangent = reuse_tangent
    out.update(n_hexes=spec.mesh.n_elements, n_nodes=spec.mesh.n_nodes, n_eq=int(spec.problem.dofs.n_eq),
               t_build_s=time.perf_counter() - t0)
    steps = out.setdefault("steps_log", [])           # every Newton step: phase, dt, iterations, wall s
    phase = ["isometric"]

    tangents = [0]                                    # tangent evaluations of the current phase

    def log_step(dt, record, wall_s):
        tangents[0] += 0 if record is None else record.tangents
        steps.append([phase[0], dt, -1 if record is None else record.iterations, wall_s])
        if len(steps) % 5 == 0:
            save()

    spec.problem.step_hooks.append(log_step)
    save()
    if factor_orderings:
        from fullfem.solve.ordering import nested_dissection
        from fullfem.solve.linear import symmetric_lu
        p = spec.problem
        p.set_ce_state(spec.lm_iso[:, None])       # the tangent with the 1D isometric CE stretch
        K, nn = p.tangent(1e-3, 1.0)
        K = K.tocsc()
        ft = out.setdefault("factorisation", {})
        for name in factor_orderings:
            if name == "superlu_partial" and K.shape[0] > 30000:
                ft[name] = "skipped (> 30k equations: minutes and several GB, see coarse figures)"
                continue
            ta = time.perf_counter()
            if name == "superlu_sym_nd":
                perm = nested_dissection(K, nn.coords)
                t_order = time.perf_counter() - ta
                lu = symmetric_lu(K, 1e-3, perm)
            elif name == "superlu_sym_mmd":
                t_order = 0.0
                lu = symmetric_lu(K, 1e-3)
            else:
                t_order = 0.0
                lu = spla.splu(K, permc_spec="MMD_AT_PLUS_A")
            ft[name] = {"t_order_s": t_order, "t_factor_s": time.perf_counter() - ta - t_order,
                        "lu_nnz": int(lu.nnz), "peak_rss_mb_so_far": peak_rss_mb()}
            del lu
            save()
        del K
    if not loads:                    # a factorisation-only configuration
        out["t_total_s"] = time.perf_counter() - t0
        save()
        return out
    t = time.perf_counter()
    P_iso = spec.isometric_state()
    out.update(P_iso_kPa=P_iso, P_iso_1d_kPa=spec.P_iso_1d_kPa, t_isometric_s=time.perf_counter() - t)
    surrogate = bundle_surrogate(spec)
    # the same with the shipped matrix in parallel: the exact 1D counterpart of a homogeneous bundle
    from surrogate import load_parameter_set
    surrogate_m = surrogate.with_matrix(load_parameter_set().matrix)
    clamps = out.setdefault("clamps", [])
    save()
    t_curve = time.perf_counter()
    for load in loads:
        if clamps and time.perf_counter() - t0 > time_budget_s:      # the first clamp always runs
            clamps.append({"load_fraction": load, "skipped": "time budget"})
            continue
        ls = spec.problem.linear_solver
        counts0 = [getattr(ls, c, 0) for c in ("n_factor", "n_krylov", "n_krylov_iterations")]
        t = time.perf_counter()
        phase[0] = f"clamp {load}"
        tangents[0] = 0
        try:
            df = spec.load_clamp(load, duration_s=duration_s, ctrl=StepControl(dt_max_s=dt_max_s))
            err = None
        except ProtocolError as e:
            df, err = e.partial, str(e)
        tt = time.perf_counter() - t
        L = df.length_L0.to_numpy()
        tm = df.time_s.to_numpy()
        m = tm >= 0.4 * duration_s
        V = float(-np.polyfit(tm[m], L[m], 1)[0]) if m.sum() >= 2 else float("nan")
        # against the lumped multi-Hill surrogate (same fibres and area fractions), same window
        win = (0.02, min(0.05, duration_s))
        su = surrogate.load_clamp(load, duration_s=duration_s)
        su_m = surrogate_m.load_clamp(load, duration_s=duration_s)
        try:
            V_fe, V_su, V_sm = window_velocity(df, *win), window_velocity(su, *win), window_velocity(su_m, *win)
        except TraceError:
            V_fe = V_su = V_sm = float("nan")
        counts = [getattr(ls, c, 0) - c0 for c, c0 in zip(("n_factor", "n_krylov", "n_krylov_iterations"), counts0)]
        clamps.append({"load_fraction": load, "t_wall_s": tt, "steps": int(len(df) - 1),
                       "newton_iterations": int(df.newton_iterations.sum()), "tangents": tangents[0],
                       "t_assembly_s": float(df.t_assembly_s.sum()), "t_solve_s": float(df.t_solve_s.sum()),
                       "V_L0_per_s_late_window": V, "window_s": list(win), "V_fe_window_L0_per_s": V_fe,
                       "V_multi_hill_window_L0_per_s": V_su, "V_rel_error_vs_multi_hill": V_fe / V_su - 1.0,
                       "V_multi_hill_matrix_window_L0_per_s": V_sm, "V_rel_error_vs_multi_hill_matrix": V_fe / V_sm - 1.0,
                       "error": err,
                       "factorisations": counts[0], "krylov_only_solves": counts[1],
                       "krylov_iterations": counts[2]})
        print(f"[{solver}] p={load}: {tt:.1f} s, {len(df) - 1} steps, {int(df.newton_iterations.sum())} Newton"
              f" its, {tangents[0]} tangents, {counts[0]} factorisations, {counts[2]} GMRES its, V={V:.4f},"
              f" vs multi-Hill {100 * (V_fe / V_su - 1):+.2f} % (with matrix {100 * (V_fe / V_sm - 1):+.2f} %)",
              file=sys.stderr, flush=True)
        save()
    done = [c for c in clamps if "t_wall_s" in c]
    out["t_curve_s"] = time.perf_counter() - t_curve
    out["t_curve_incl_isometric_s"] = out["t_curve_s"] + out["t_isometric_s"]
    out["t_clamp_mean_s"] = float(np.mean([c["t_wall_s"] for c in done])) if done else None
    out["t_total_s"] = time.perf_counter() - t0
    save()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="source", help="bundle mesh preset (coarse, medium, source)")
    ap.add_argument("--solver", default="lu_reuse", help="linear solver of the force-velocity curve")
    ap.add_argument("--loads", default=",".join(map(str, CURVE_LOADS)), help="curve loads, fractions of P_iso")
    ap.add_argument("--solvers", default="amg,superlu_sym",
                    help="solvers compared on one clamp (p = --compare-load); '' for none")
    ap.add_argument("--compare-load", type=float, default=0.3)
    ap.add_argument("--duration", type=float, default=0.1, help="clamp duration, s")
    ap.add_argument("--compare-duration", type=float, default=0.02, help="clamp duration of the solver comparison, s")
    ap.add_argument("--dt-max", type=float, default=5e-3,
                    help="StepControl.dt_max_s of the clamps (coarse bundle: V within 0.18 %% of dt 1 ms)")
    ap.add_argument("--budget", type=float, default=600.0,
                    help="time budget of the curve, s (no new clamp after it; killed 120 s later)")
    ap.add_argument("--compare-budget", type=float, default=300.0, help="time budget of each solver comparison, s")
    ap.add_argument("--factor-compare", action="store_true",
                    help="also time one factorisation of the tangent (1D isometric CE state) with nested dissection,"
                         " SuperLU's MMD and (below 30k eqs) partial pivoting, in a separate process")
    ap.add_argument("--no-reuse-tangent", action="store_true",
                    help="evaluate the tangent at every step's start (Problem reuse_tangent=False)")
    ap.add_argument("--threads", type=int, default=None,
                    help="numba and MKL threads of the runs (default: all cores; the paper preset's"
                         " Dask workers run 1 each)")
    ap.add_argument("--out", default=str(HERE / "out" / "bundle_bench.json"))
    ap.add_argument("--_child", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a._child:
        cfg = json.loads(a._child)
        print(json.dumps(run_config(**cfg)))
        return 0
    configs = [dict(preset=a.preset, solver=a.solver, loads=[float(x) for x in a.loads.split(",") if x],
                    duration_s=a.duration, dt_max_s=a.dt_max, factor_orderings=[], time_budget_s=a.budget,
                    reuse_tangent=not a.no_reuse_tangent)]
    if a.factor_compare:            # own subprocess: the MMD factors would set the curve's peak memory
        configs.append(dict(preset=a.preset, solver=a.solver, loads=[], duration_s=a.duration, dt_max_s=a.dt_max,
                            factor_orderings=["superlu_sym_nd", "superlu_sym_mmd", "superlu_partial"],
                            time_budget_s=a.budget))
    for s in [s for s in a.solvers.split(",") if s and s != a.solver]:
        configs.append(dict(preset=a.preset, solver=s, loads=[a.compare_load], duration_s=a.compare_duration,
                            dt_max_s=a.dt_max, factor_orderings=[], time_budget_s=a.compare_budget))
    results = []
    env = {**os.environ, "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1")}
    if a.threads:
        env.update(NUMBA_NUM_THREADS=str(a.threads), MKL_NUM_THREADS=str(a.threads))
    for i, cfg in enumerate(configs):
        t = time.perf_counter()
        cfg["progress_file"] = str(Path(a.out).with_suffix(f".part{i}.json"))
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        try:
            r = subprocess.run([sys.executable, __file__, "--_child", json.dumps(cfg)], capture_output=True,
                               text=True, env=env, timeout=cfg["time_budget_s"] + 120)
            res = json.loads(r.stdout.strip().splitlines()[-1]) if r.returncode == 0 else {
                **cfg, "error": r.stderr[-2000:]}
        except subprocess.TimeoutExpired:
            res = {**cfg, "error": f"timeout after {cfg['time_budget_s'] + 120:.0f} s (partial results)"}
        pf = Path(cfg["progress_file"])
        if "clamps" not in res and pf.is_file():
            res = {**json.loads(pf.read_text()), **res}
        pf.unlink(missing_ok=True)
        res["t_subprocess_s"] = time.perf_counter() - t
        results.append(res)
        print(json.dumps({k: v for k, v in res.items() if k not in ("clamps", "steps_log")}), flush=True)
    doc = {"benchmark": "bundle_bench", "python": platform.python_version(), "machine": platform.machine(),
           "cpus": os.cpu_count(), "OPENBLAS_NUM_THREADS": env["OPENBLAS_NUM_THREADS"],
           "targets": {"one_clamp_s": 60, "curve_s": 300, "peak_memory_mb": 2048}, "results": results}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(doc, indent=2))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
