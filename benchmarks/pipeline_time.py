"""Wall time of a whole pipeline run (default the ``paper`` preset), from an empty and a warm numba cache.

Each repeat runs ``python -m workflows.pipeline --preset PRESET --out TMP`` twice in fresh
processes sharing one new ``NUMBA_CACHE_DIR``: first with the cache empty (``cold``: the compile
every new install, CI run and first Dask worker pays), then with the cache that run filled
(``warm``). Each run starts in a new, empty run folder (no case is resumed). Reported: the
process's wall time and the stage times the run's ``manifest.json`` records (FE sweep; analysis =
homogenisation, surrogate and cross-validation); medians over ``--repeats``, printed and
written to ``--out`` (JSON).

Targets (issue on performance, docs/theory.md section 8): the paper preset within 5 min warm and 6 min
cold on 2 cores.

Example::

    python benchmarks/pipeline_time.py --preset paper --repeats 3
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


def run_once(preset: str, cache: str, extra: list[str]) -> dict:
    """One pipeline run in a fresh process and a new run folder; wall time and manifest stage times."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, OPENBLAS_NUM_THREADS="1",
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    with tempfile.TemporaryDirectory(prefix=f"{preset}_run_") as out_dir:
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "workflows.pipeline", "--preset", preset, "--out", out_dir,
                            "--no-progress", *extra], env=env, capture_output=True, text=True, cwd=ROOT)
        wall = time.perf_counter() - t0
        if r.returncode != 0:
            raise SystemExit(f"pipeline --preset {preset} failed (exit {r.returncode}):\n{r.stderr[-3000:]}")
        man = json.loads((Path(out_dir) / "manifest.json").read_text())
    walls = man.get("stages_wall_s", {})
    return {"process_s": wall, "stages_s": walls}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=None, help="JSON file (default benchmarks/out/pipeline_time_PRESET.json)")
    ap.add_argument("extra", nargs="*", help="further pipeline options, after --")
    args = ap.parse_args(argv)
    out = Path(args.out or ROOT / "benchmarks" / "out" / f"pipeline_time_{args.preset}.json")
    runs = []
    for i in range(args.repeats):
        with tempfile.TemporaryDirectory(prefix="numba_cold_") as cache:
            rep = {label: run_once(args.preset, cache, args.extra) for label in ("cold", "warm")}
        runs.append(rep)
        print(f"repeat {i + 1}: cold {rep['cold']['process_s']:.1f} s, warm {rep['warm']['process_s']:.1f} s",
              flush=True)
    res = {"preset": args.preset, "repeats": args.repeats, "cpu_count": os.cpu_count(), "runs": runs}
    for label in ("cold", "warm"):
        res[f"{label}_median_s"] = statistics.median(r[label]["process_s"] for r in runs)
        names = runs[0][label]["stages_s"]
        res[f"{label}_stages_median_s"] = {n: statistics.median(r[label]["stages_s"].get(n, float("nan"))
                                                                for r in runs) for n in names}
        st = ", ".join(f"{n} {s:.0f} s" for n, s in res[f"{label}_stages_median_s"].items())
        print(f"--preset {args.preset}, {label} numba cache: median {res[f'{label}_median_s']:.1f} s "
              f"({', '.join('%.1f' % r[label]['process_s'] for r in runs)}); stages: {st}")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1))
    print(f"written {out}")


if __name__ == "__main__":
    main()
