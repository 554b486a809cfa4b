"""Temporal convergence of the paper preset's headline quantities (docs/theory.md section 8).

docs/theory.md section 8: a preset's time step is the coarsest that moves no headline quantity (P0, Vmax, k_c,
Vopt, Pmax of the fast fibre, the slow fibre and the bundle, FE fits over the headline window)
by more than 0.2 % against half that step. This script runs the preset (default ``paper``)
with its load clamps' largest time step (``clamp_dt_max_s`` of ``[fibre]`` and ``[bundle]``)
set to each of ``--dts``, the clamps of ``--duration`` (docs/theory.md section 8: 0.05 s, the end of the
headline window), and compares each step with the next finer one.

Each step is a full pipeline run in ``OUT/dt_<ms>ms`` (resumable: a rerun computes only what
is missing). The slack tests do not depend on the clamps' step, so their cases are copied
from the previous run's store and reused (the case store keys them on their inputs). VTU,
figures and the musculoskeletal export are off: they do not touch the headline quantities.

Run: ``python benchmarks/time_step_convergence.py [--preset paper] [--dts 0.004,0.002,0.001]
[--duration 0.05] [--out DIR] [--workers 2]``; prints one table per step pair and writes
``OUT/time_step_convergence.json`` (every quantity at every step, the relative changes, the
largest change per pair, the coarsest step that passes the 0.2 % rule, wall times, commit).
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
LEVELS = ("fibre_fast", "fibre_slow", "bundle")
QUANTITIES = ("P0_kPa", "Vmax_L0_per_s", "kc", "Vopt_L0_per_s", "Pmax_norm")
TOLERANCE = 2e-3            # docs/theory.md section 8: 0.2 % against half the step


def config_text(preset: str, dt_s: float, duration_s: float) -> str:
    clamp = f"clamp_dt_max_s = {dt_s!r}\nclamp_duration_s = {duration_s!r}\n"
    return (f'preset = "{preset}"\n[fibre]\n{clamp}[bundle]\n{clamp}'
            "[output]\nvtu = false\nfigures = false\nmusculoskeletal = false\n")


def headline(run_dir: Path) -> dict:
    """{level: {quantity: value}} of the FE fits (stress space, P0+Vmax+kc) in ``hill_params.csv``."""
    df = pd.read_csv(run_dir / "hill_params.csv")
    df = df[(df.model == "fe") & (df.fit_space == "stress") & (df.free_params == "P0+Vmax+kc")]
    out = {}
    for lev in LEVELS:
        row = df[df.level == lev]
        if len(row) != 1:
            raise SystemExit(f"{run_dir / 'hill_params.csv'}: {len(row)} FE rows of level {lev!r}, expected 1")
        out[lev] = {q: float(row.iloc[0][q]) for q in QUANTITIES}
    return out


def held_out_error(run_dir: Path) -> float | None:
    """Largest held-out (cross-validated) velocity error of the chosen calibration candidates
    (``calibration.csv``, ``max_abs_cv_error`` of the rows with ``chosen`` = 1)."""
    p = run_dir / "calibration.csv"
    if not p.is_file():
        return None
    df = pd.read_csv(p)
    return float(df.loc[df.chosen == 1, "max_abs_cv_error"].abs().max())


def run_one(preset: str, dt_s: float, duration_s: float, out: Path, workers: int | None,
            seed_from: Path | None) -> float:
    out.mkdir(parents=True, exist_ok=True)
    cfg = out / "config.toml"
    cfg.write_text(config_text(preset, dt_s, duration_s))
    if seed_from is not None and (seed_from / "cases").is_dir():
        (out / "cases").mkdir(exist_ok=True)
        for f in (seed_from / "cases").glob("*slack*"):
            if not (out / "cases" / f.name).exists():
                shutil.copy2(f, out / "cases" / f.name)
    cmd = [sys.executable, "-m", "workflows.pipeline", "--config", str(cfg), "--out", str(out), "--no-progress"]
    if workers is not None:
        cmd += ["--workers", str(workers)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--dts", default="0.004,0.002,0.001", help="clamp time steps, s, coarse to fine")
    ap.add_argument("--duration", type=float, default=0.05, help="load-clamp duration, s")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "out" / "time_step_convergence"))
    a = ap.parse_args(argv)
    dts = sorted((float(x) for x in a.dts.split(",")), reverse=True)
    out = Path(a.out)
    runs, prev = {}, None
    for dt in dts:
        d = out / f"dt_{dt * 1e3:g}ms"
        wall = run_one(a.preset, dt, a.duration, d, a.workers, prev)
        runs[dt] = {"dir": str(d), "wall_s": wall, "headline": headline(d), "held_out_error": held_out_error(d)}
        print(f"dt = {dt * 1e3:g} ms: {wall:.0f} s", flush=True)
        prev = d
    pairs, passing = [], []
    for coarse, fine in zip(dts, dts[1:]):
        hc, hf = runs[coarse]["headline"], runs[fine]["headline"]
        change = {lev: {q: hc[lev][q] / hf[lev][q] - 1.0 for q in QUANTITIES} for lev in LEVELS}
        worst = max(abs(v) for lev in change.values() for v in lev.values())
        pairs.append({"dt_s": coarse, "half_dt_s": fine, "rel_change": change, "max_abs_rel_change": worst,
                      "passes": worst <= TOLERANCE})
        print(f"\n{coarse * 1e3:g} ms against {fine * 1e3:g} ms (relative change, %):")
        print(pd.DataFrame(change).T.mul(100).round(4).to_string())
        print(f"largest {worst * 100:.4f} % -> {'passes' if worst <= TOLERANCE else 'fails'} the 0.2 % rule")
        if worst <= TOLERANCE:
            passing.append(coarse)
    chosen = max(passing) if passing else None
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    res = {"preset": a.preset, "clamp_duration_s": a.duration, "tolerance": TOLERANCE, "commit": commit,
           "runs": {f"{dt:g}": r for dt, r in runs.items()}, "pairs": pairs, "coarsest_passing_dt_s": chosen}
    (out / "time_step_convergence.json").write_text(json.dumps(res, indent=2))
    print(f"\ncoarsest passing step: {chosen if chosen is None else f'{chosen * 1e3:g} ms'}"
          f"; written {out / 'time_step_convergence.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
