"""Cold-start cost: numba compilation of the FE kernels, and the README's main job from empty caches.

Each measurement runs in a fresh process with a fresh, empty ``NUMBA_CACHE_DIR`` (so nothing is
loaded from a cache: what every new install, CI run and first Dask worker pays):

- ``kernels``: import the FE package (the kernels with explicit signatures compile there),
  build a small block problem (shipped matrix, fast fibres, full stretch, mean dilatation, rigid
  grip) and evaluate its residual and its tangent once (what any FE run needs first); the wall
  time of the imports and that first evaluation, and numba's compile time per function
  (``numba:compile`` events: exclusive of the functions it compiled from inside, largest first);
  then the same again from the cache the first process filled (``warm``: loading, not compiling);
- ``main``: ``python -m workflows.pipeline --out TMP`` (the quick preset, the README's main job),
  wall time, with the worker cache (``NUMBA_CACHE_DIR``) empty too.

Medians over ``--repeats`` runs; figures printed and written to ``--out`` (JSON).

Example::

    python benchmarks/compile_time.py --what kernels --repeats 3
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_CHILD = r"""
import json, sys, time
from numba.core import event as ev
rec_cm = ev.install_recorder("numba:compile")
rec = rec_cm.__enter__()
t_start = time.perf_counter()
import numpy as np
from fullfem.fe.dofs import DofMap
from fullfem.fe.material import spec_matrix
from fullfem.mesh.hexmesh import block_mesh
from fullfem.fe.problem import Problem
from surrogate.params import load_parameter_set
t_import = time.perf_counter() - t_start        # includes the kernels compiled at import (explicit signatures)
ps = load_parameter_set()
mesh = block_mesh(20.0, 20.0, 100.0, 2, 2, 6)
bc = DofMap(mesh.n_nodes)
bc.fix(mesh.nodes_where(2, 0.0))
grip = bc.rigid_section(mesh.nodes_where(2, 100.0))
t0 = time.perf_counter()
prob = Problem(mesh, bc, matrix=spec_matrix(ps.matrix), fibre_params=[ps.fibres["fast"]])
act = np.ones(mesh.n_elements)
prob.assemble(prob.U, 1e-3, act, want_K=False)
t_resid = time.perf_counter() - t0
prob.assemble(prob.U, 1e-3, act, want_K=True)
t_total = time.perf_counter() - t0
t_all = time.perf_counter() - t_start
rec_cm.__exit__(None, None, None)
# exclusive compile time per function: a compile's span minus the spans of those nested in it
stack, excl = [], {}
for t, e in rec.buffer:
    name = getattr(e.data.get("dispatcher"), "__qualname__", "?")
    if e.is_start:
        stack.append([name, t, 0.0])
    else:
        nm, t1, inner = stack.pop()
        span = t - t1
        excl[nm] = excl.get(nm, 0.0) + span - inner
        if stack:
            stack[-1][2] += span
print(json.dumps({"import_s": t_import, "first_residual_s": t_resid, "first_residual_and_tangent_s": t_total,
                  "import_and_first_residual_and_tangent_s": t_all,
                  "compile_s": dict(sorted(excl.items(), key=lambda kv: -kv[1]))}))
"""


def _env(cache: str) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, OPENBLAS_NUM_THREADS="1",
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return env


def kernels_once() -> dict:
    """One cold and one warm (same cache) kernel run, each in a fresh process."""
    with tempfile.TemporaryDirectory(prefix="numba_cold_") as cache:
        out = {}
        for label in ("cold", "warm"):
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-c", _CHILD], env=_env(cache), capture_output=True, text=True,
                               cwd=ROOT)
            if r.returncode != 0:
                raise SystemExit(f"the {label} kernel run failed (exit {r.returncode}):\n{r.stderr[-3000:]}")
            out[label] = json.loads(r.stdout.strip().splitlines()[-1])
            out[label]["process_s"] = time.perf_counter() - t0
        return out


def main_once() -> dict:
    """The README's main job (quick preset) from empty caches, wall time of the whole process."""
    with tempfile.TemporaryDirectory(prefix="numba_cold_") as cache, \
            tempfile.TemporaryDirectory(prefix="quick_run_") as out_dir:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "workflows.pipeline", "--out", out_dir], env=_env(cache),
                       capture_output=True, text=True, check=True, cwd=ROOT)
        return {"process_s": time.perf_counter() - t0}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--what", choices=["kernels", "main", "both"], default="both")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "out" / "compile_time.json"))
    args = ap.parse_args(argv)
    res = {"repeats": args.repeats}
    if args.what in ("kernels", "both"):
        runs = [kernels_once() for _ in range(args.repeats)]
        res["kernels_runs"] = runs
        med = {k: statistics.median(r["cold"][k] for r in runs)
               for k in ("import_s", "first_residual_s", "first_residual_and_tangent_s",
                         "import_and_first_residual_and_tangent_s", "process_s")}
        med["warm_process_s"] = statistics.median(r["warm"]["process_s"] for r in runs)
        names = runs[0]["cold"]["compile_s"]
        top = {n: statistics.median(r["cold"]["compile_s"].get(n, 0.0) for r in runs) for n in names}
        res["kernels_median"] = med
        res["kernels_compile_median_s"] = top
        print(f"FE kernels from an empty cache (medians of {args.repeats}): imports (with the kernels compiled "
              f"there) and first residual + tangent {med['import_and_first_residual_and_tangent_s']:.1f} s "
              f"(imports {med['import_s']:.1f} s, then residual {med['first_residual_s']:.1f} s, residual + "
              f"tangent {med['first_residual_and_tangent_s']:.1f} s), whole process {med['process_s']:.1f} s; "
              f"from the cache it filled: whole process {med['warm_process_s']:.1f} s")
        for n, s in list(top.items())[:12]:
            print(f"  {s:7.2f} s  {n}")
    if args.what in ("main", "both"):
        runs = [main_once() for _ in range(args.repeats)]
        res["main_runs"] = runs
        res["main_median_s"] = statistics.median(r["process_s"] for r in runs)
        print(f"README main job (quick preset) from empty caches: median {res['main_median_s']:.1f} s "
              f"({', '.join('%.1f' % r['process_s'] for r in runs)})")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=1))
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
