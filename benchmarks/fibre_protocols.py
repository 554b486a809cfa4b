"""Single-fibre protocols at source resolution: wall time, Newton iterations, assembly and solve.

Run: ``python benchmarks/fibre_protocols.py [--preset source] [--solver auto] [--repeats 3]
[--out FILE]``. For each protocol (isometric state, load clamp 0.1 s at p = 0.3,
isovelocity 0.05 s, slack test 11 %) it prints and writes (JSON, default
benchmarks/out/fibre_protocols.json) the median wall time over the repeats (warm:
after one untimed run), steps, Newton iterations per step, and assembly and linear
solve time per Newton iteration. Targets: a load clamp <= 2 s warm (issue 3), <= 0.3 s (issue 13;
0.30-0.35 s at 7b0e503; with the element kernel's shipped-model path 0.27-0.335 s in six runs,
median 0.287 s, 2 cores; with its exact zeros left out, a54a974, 0.26-0.28 s in three runs).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from fullfem.specimen.protocols import fibre_specimen
from surrogate import load_parameter_set


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="source")
    ap.add_argument("--type", default="fast")
    ap.add_argument("--solver", default="auto")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(Path(__file__).parent / "out" / "fibre_protocols.json"))
    a = ap.parse_args(argv)
    sp = fibre_specimen(load_parameter_set()[a.type], preset=a.preset, linear_solver=a.solver)
    t0 = time.perf_counter()
    sp.isometric_state()
    res = {"preset": a.preset, "n_elements": sp.mesh.n_elements, "n_nodes": sp.mesh.n_nodes,
           "solver": a.solver, "isometric_state_s": time.perf_counter() - t0, "protocols": {}}
    runs = {"load_clamp p=0.3, 0.1 s": lambda: sp.load_clamp(0.3, duration_s=0.1),
            "isovelocity 0.2 L0/s, 0.05 s": lambda: sp.isovelocity(0.2, duration_s=0.05),
            "slack test 11 %, hold 0.1 s": lambda: sp.slack_test(0.11, hold_s=0.1, check_stability=False)}
    for name, run in runs.items():
        run()                                          # warm
        walls, df = [], None
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            df = run()
            walls.append(time.perf_counter() - t0)
        its = df.newton_iterations.iloc[1:].to_numpy()
        n_it = max(int(its.sum()), 1)
        r = {"wall_s_median": float(np.median(walls)), "steps": int(len(df) - 1),
             "newton_per_step": float(its.mean()),
             "assembly_s_per_iteration": float(df.t_assembly_s.sum() / n_it),
             "solve_s_per_iteration": float(df.t_solve_s.sum() / n_it)}
        res["protocols"][name] = r
        print(f"{name:32s} {r['wall_s_median']:6.2f} s  {r['steps']} steps  {r['newton_per_step']:.2f} it/step"
              f"  assembly {1e3 * r['assembly_s_per_iteration']:.1f} ms/it  solve"
              f" {1e3 * r['solve_s_per_iteration']:.1f} ms/it", flush=True)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=2))
    print(f"isometric state {res['isometric_state_s']:.2f} s; written to {a.out}")


if __name__ == "__main__":
    main()
