"""Solver and step policies of a light-load release (issue 32, item 4): the source bundle's
p = 0.05 load clamp under the paper preset's conditions (one numba and MKL thread, as in its Dask
workers; steps up to 2 ms; 0.05 s), once per policy, each in its own process.

Policies (``--policies``, comma-separated; default all):

- ``baseline``: the shipped defaults (``lu_reuse`` with PARDISO's float32 LDL^T, tangent reuse);
- ``no_reuse_tangent``: every step evaluates its tangent first (``Problem.reuse_tangent=False``);
- ``stale30``: GMRES may take 30 iterations before the factors count as stale (default 20);
- ``price2x``: a refactorisation costs 40 GMRES iterations in the rent-or-buy rule (default 20),
  so the factors are reused across more steps;
- ``front_steps``: smaller steps only while the slack front moves: after a step in which the set
  of Gauss points with a slack SE (lambda_s <= 1) changed, the next step is at most half as long
  (not below 0.25 ms), otherwise the usual growth;
- ``bunch_kaufman``: PARDISO's factorisation with Bunch-Kaufman 1x1 and 2x2 pivots
  (``iparm[20] = 1``, the default before) instead of 1x1 diagonal pivots
  (:data:`fullfem.solve.pardiso.PIVOTING`).

For each it prints and writes (JSON, default ``benchmarks/out/release_policy.json``) the clamp's
wall time (medians over ``--repeats``; the policies alternate within a repeat), steps, Newton
iterations, factorisations, GMRES iterations, assembly and solve time (JSON), the first
step's wall time and iterations, the slack Gauss points at the end and the steps where their set
changed, the window velocity (0.02-0.05 s, L0/s) and its change against ``baseline``.

Usage::

    python benchmarks/release_policy.py --repeats 2
    python benchmarks/release_policy.py --policies baseline,front_steps --load 0.1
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

POLICIES = ("baseline", "no_reuse_tangent", "stale30", "price2x", "front_steps", "bunch_kaufman")
FRONT_DT_MIN_S = 2.5e-4


def run_policy(policy: str, load: float, duration_s: float, dt_max_s: float) -> dict:
    """One clamp under ``policy`` in this process (called in the subprocess)."""
    from fullfem.solve import pardiso
    from fullfem.specimen.bundle import bundle_specimen
    from fullfem.specimen.protocols import StepControl
    from homogenize.extract import window_velocity
    from surrogate.hill import K as K_SE

    if policy not in POLICIES:
        raise ValueError(f"policy {policy!r}: choose from {POLICIES}")
    if policy == "bunch_kaufman":
        pardiso.PIVOTING = 1
    spec = bundle_specimen(preset="source")
    p = spec.problem
    spec.isometric_state()
    lu = getattr(p.linear_solver, "_lu", p.linear_solver)
    if policy == "no_reuse_tangent":
        p.reuse_tangent = False
    elif policy == "stale30":
        lu.stale_iterations = 30
    elif policy == "price2x":
        lu._factor_cost = 40

    class FrontControl(StepControl):
        """StepControl whose dt_max_s is capped while the slack front moves."""
        cap = None

        @property
        def dt_max_s(self):
            return self._dt_max if self.cap is None else min(self._dt_max, self.cap)

        @dt_max_s.setter
        def dt_max_s(self, value):
            self._dt_max = value

    ctrl = FrontControl(dt_max_s=dt_max_s)
    fib = p.fib_of >= 0
    k = p.fib_par[p.fib_of[fib], K_SE][:, None]
    seen = {"slack": None}
    steps = []

    def hook(dt, rec, wall_s):
        if rec is None:
            steps.append({"dt_s": dt, "failed": True, "wall_s": wall_s})
            return
        lam_s = ((1.0 + k) * p._gp_trial[fib][:, :, 1] - p._lm_trial[fib]) / k
        slack = lam_s <= 1.0
        changed = 0 if seen["slack"] is None else int((slack != seen["slack"]).sum())
        seen["slack"] = slack
        if policy == "front_steps":
            ctrl.cap = max(dt / 2.0, FRONT_DT_MIN_S) if changed else None
        steps.append({"dt_s": dt, "iterations": rec.iterations, "wall_s": wall_s,
                      "slack_gauss_points": int(slack.sum()), "slack_changed": changed,
                      "factorisations": int(lu.n_factor), "gmres_iterations": int(lu.n_krylov_iterations)})

    p.step_hooks.append(hook)
    f0, i0 = lu.n_factor, lu.n_krylov_iterations
    t = time.perf_counter()
    df = spec.load_clamp(load, duration_s=duration_s, ctrl=ctrl)
    wall = time.perf_counter() - t
    return {"policy": policy, "t_clamp_s": wall, "steps": int(len(df) - 1),
            "newton_iterations": int(df.newton_iterations.sum()),
            "factorisations": int(lu.n_factor - f0), "gmres_iterations": int(lu.n_krylov_iterations - i0),
            "t_assembly_s": float(df.t_assembly_s.sum()), "t_solve_s": float(df.t_solve_s.sum()),
            "first_step_s": steps[0]["wall_s"], "first_step_iterations": steps[0]["iterations"],
            "slack_gauss_points_end": steps[-1]["slack_gauss_points"], "fibre_gauss_points": int(k.size * 8),
            "steps_slack_changed": [i for i, s in enumerate(steps) if s.get("slack_changed")],
            "V_window_L0_per_s": float(window_velocity(df, 0.02, min(0.05, duration_s))),
            "length_end_L0": float(df.length_L0.iloc[-1]), "steps_log": steps}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policies", default=",".join(POLICIES))
    ap.add_argument("--load", type=float, default=0.05, help="clamp load, fraction of P_iso")
    ap.add_argument("--duration", type=float, default=0.05, help="clamp duration, s")
    ap.add_argument("--dt-max", type=float, default=2e-3, help="StepControl.dt_max_s, s (the paper preset's)")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1, help="numba and MKL threads (paper preset workers: 1)")
    ap.add_argument("--out", default=str(HERE / "out" / "release_policy.json"))
    ap.add_argument("--_child", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a._child:
        print(json.dumps(run_policy(**json.loads(a._child))))
        return 0
    policies = [s for s in a.policies.split(",") if s]
    bad = [s for s in policies if s not in POLICIES]
    if bad:
        ap.error(f"unknown policies {bad}; choose from {list(POLICIES)}")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "NUMBA_NUM_THREADS": str(a.threads),
           "MKL_NUM_THREADS": str(a.threads)}
    runs = {s: [] for s in policies}
    for _ in range(a.repeats):
        for s in policies:
            cfg = dict(policy=s, load=a.load, duration_s=a.duration, dt_max_s=a.dt_max)
            r = subprocess.run([sys.executable, __file__, "--_child", json.dumps(cfg)], capture_output=True,
                               text=True, env=env)
            if r.returncode != 0:
                res = {"policy": s, "error": r.stderr[-2000:]}
            else:
                res = json.loads(r.stdout.strip().splitlines()[-1])
            runs[s].append(res)
            print(json.dumps({k: v for k, v in res.items() if k != "steps_log"}), flush=True)
    import numpy as np
    summary = {}
    for s, rs in runs.items():
        ok = [r for r in rs if "error" not in r]
        if not ok:
            summary[s] = {"error": rs[-1].get("error")}
            continue
        summary[s] = {"t_clamp_s_median": float(np.median([r["t_clamp_s"] for r in ok])),
                      "t_clamp_s": [r["t_clamp_s"] for r in ok],
                      **{k: ok[-1][k] for k in ("steps", "newton_iterations", "factorisations", "gmres_iterations",
                                                "first_step_iterations", "slack_gauss_points_end",
                                                "fibre_gauss_points", "steps_slack_changed",
                                                "V_window_L0_per_s", "length_end_L0")}}
    base = summary.get("baseline", {}).get("V_window_L0_per_s")
    print(f"\np = {a.load}, {a.duration} s clamp, dt <= {a.dt_max * 1e3:g} ms, {a.threads} thread(s),"
          f" medians of {a.repeats}:")
    for s, r in summary.items():
        if "error" in r:
            print(f"  {s:17s} failed: {r['error'][-300:]}")
            continue
        if base:
            r["V_change_vs_baseline"] = r["V_window_L0_per_s"] / base - 1.0
        dv = f"{r['V_change_vs_baseline']:+.1e}" if base else "-"
        print(f"  {s:17s} {r['t_clamp_s_median']:6.1f} s  steps {r['steps']:3d}  Newton {r['newton_iterations']:3d}"
              f"  factorisations {r['factorisations']:2d}  GMRES its {r['gmres_iterations']:4d}"
              f"  V {r['V_window_L0_per_s']:.6f} L0/s ({dv})")
    doc = {"benchmark": "release_policy", "python": platform.python_version(), "machine": platform.machine(),
           "cpus": os.cpu_count(), "threads": a.threads, "load_fraction": a.load, "duration_s": a.duration,
           "dt_max_s": a.dt_max, "repeats": a.repeats, "summary": summary, "runs": runs}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(doc, indent=1))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
