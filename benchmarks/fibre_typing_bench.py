"""Time of fibre-typing a whole model (issue 30: at most 5 s for the 18-muscle gait model after imports).

Times :func:`surrogate.musculoskeletal.fibre_typing.fibre_type_opensim` with the shipped
composition table at 37 C on ``gait10dof18musc.osim`` (18 Millard2012 muscles, 16 in the
table: each Millard force-velocity curve fitted in OpenSim, the fit cache cleared before every
run) and on ``arm26.osim`` with the illustrative table of ``examples/`` (6 Thelen2003 muscles),
after the imports (numpy, scipy, pandas, opensim, the bundle map read once).

Run: ``python benchmarks/fibre_typing_bench.py [--repeats 5] [--models DIR] [--out FILE]``
(medians of the repeats; default models: the shipped data/models, output
benchmarks/out/fibre_typing_bench.json).
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
from surrogate.musculoskeletal.composition import MODELS_DIR  # noqa: E402


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--models", default=str(MODELS_DIR))
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "out" / "fibre_typing_bench.json"))
    a = p.parse_args(argv)
    import opensim  # noqa: F401  (an import, not part of the timed work)
    from surrogate.maps import BundleMap
    from surrogate.musculoskeletal import fibre_typing as ft
    from surrogate.musculoskeletal.composition import load_composition
    bmap = BundleMap()
    cases = {"gait10dof18musc": (Path(a.models) / "gait10dof18musc.osim", load_composition()),
             "arm26": (Path(a.models) / "arm26.osim",
                       load_composition(ROOT / "examples" / "arm26_composition_illustrative.csv"))}
    out = {"repeats": a.repeats, "note": "medians; Millard fit cache cleared before every run; machine shared"}
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, (model, table) in cases.items():
            ts = []
            for _ in range(a.repeats):
                ft.clear_fit_cache()
                t0 = time.perf_counter()
                r = ft.fibre_type_opensim(model, table, 37.0, out_dir=tmp, bundle_map=bmap)
                ts.append(time.perf_counter() - t0)
            ts.sort()
            out[name] = {"muscles": len(r.changed_muscles) + len(r.unchanged_muscles),
                         "changed": len(r.changed_muscles), "median_s": ts[len(ts) // 2],
                         "min_s": ts[0], "max_s": ts[-1]}
            print(f"{name}: {out[name]['changed']} of {out[name]['muscles']} muscles fibre-typed in "
                  f"{out[name]['median_s']:.3f} s (median of {a.repeats}; {ts[0]:.3f}-{ts[-1]:.3f} s)")
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
