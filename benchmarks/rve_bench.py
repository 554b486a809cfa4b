"""Benchmark of the RVE study's largest bundle: the 100-fibre compact bundle's isometric state and
one load clamp (issue 29 item 5).

The bundle is that of ``data/studies/rve.toml``'s last point: 100 fibres picked around the centre
of the seeded 169-fibre synthetic section (the source bundle's slow area fraction, 1 um pixels), meshed with a
:data:`fullfem.mesh.bundle.BUNDLE_PRESETS` preset (default ``coarse``: 10 um pixels, 8 layers;
``--n-axial 2`` gives the study's quick-preset mesh). The section is built once here and written
to a temporary folder; each repeat runs in its own subprocess so that its peak resident memory
(``workflows.runner.peak_rss_mib``, the process's high-water mark) is its own. Per repeat: mesh and
specimen build, the isometric state, one load clamp (``--load``, 50 ms, dt <= 2 ms, the quick
preset's). Prints the medians and writes every repeat to ``benchmarks/out/rve_bench.json``.

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/rve_bench.py [--repeats 3] [--preset coarse] [--n-axial N]
"""
from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

N_SECTION, N_BUNDLE = 169, 100


def write_bundle_section(folder: Path) -> tuple[Path, Path]:
    """The 100-fibre bundle's labels (.npy) and fibre table (with its pixel size) in ``folder``."""
    import numpy as np

    from fullfem.mesh.region import pick_fibres
    from fullfem.mesh.section import synthetic_section
    from workflows.stages import LARGE_SYNTHETIC_PIXEL_UM
    sec = pick_fibres(synthetic_section(n_fibres=N_SECTION, pixel_size_um=LARGE_SYNTHETIC_PIXEL_UM), N_BUNDLE)
    labels, table = folder / "labels.npy", folder / "fibres.csv"
    np.save(labels, np.asarray(sec.labels))
    table.write_text(f"# pixel_size_um = {sec.pixel_size_um}\nfibre_id,fibre_type\n"
                     + "".join(f"{int(f)},{sec.fibre_types[int(f)]}\n" for f in sec.fibre_ids))
    return labels, table


def run_once(labels: str, table: str, preset: str, n_axial: int | None, load: float) -> dict:
    """One repeat in this process (called in the subprocess)."""
    from fullfem.mesh.section import load_section
    from fullfem.specimen.bundle import bundle_specimen
    from fullfem.specimen.protocols import StepControl
    from workflows.runner import peak_rss_mib
    t0 = time.perf_counter()
    sec = load_section(labels, table)
    sp = bundle_specimen(sec, preset=preset, **({"n_axial": n_axial} if n_axial else {}))
    out = {"n_fibres": sec.n_fibres, "n_hexes": int(sp.mesh.n_elements), "n_nodes": int(sp.mesh.n_nodes),
           "n_eq": int(sp.problem.dofs.n_eq), "t_build_s": time.perf_counter() - t0}
    t = time.perf_counter()
    out["P_iso_kPa"] = float(sp.isometric_state())
    out["t_isometric_s"] = time.perf_counter() - t
    out["peak_rss_mib_after_isometric"] = peak_rss_mib()
    t = time.perf_counter()
    df = sp.load_clamp(load, duration_s=0.05, ctrl=StepControl(dt_max_s=2e-3))
    out.update(t_clamp_s=time.perf_counter() - t, clamp_steps=int(len(df) - 1),
               newton_iterations=int(df.newton_iterations.sum()), peak_rss_mib=peak_rss_mib(),
               t_total_s=time.perf_counter() - t0)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--preset", default="coarse", help="bundle mesh preset (fullfem.mesh.bundle.BUNDLE_PRESETS)")
    ap.add_argument("--n-axial", type=int, default=None, help="element layers (default: the preset's)")
    ap.add_argument("--load", type=float, default=0.3, help="load of the clamp, fraction of P_iso")
    ap.add_argument("--out", default=str(HERE / "out" / "rve_bench.json"))
    ap.add_argument("--_child", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a._child:
        print(json.dumps(run_once(*a._child, a.preset, a.n_axial, a.load)))
        return 0
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        labels, table = write_bundle_section(Path(tmp))
        t_section = time.perf_counter() - t
        for i in range(a.repeats):
            cmd = [sys.executable, __file__, "--preset", a.preset, "--load", str(a.load), "--_child", str(labels),
                   str(table)] + (["--n-axial", str(a.n_axial)] if a.n_axial else [])
            r = subprocess.run(cmd, capture_output=True, text=True, check=True)
            runs.append(json.loads(r.stdout.strip().splitlines()[-1]))
            print(f"repeat {i + 1}: isometric {runs[-1]['t_isometric_s']:.1f} s, clamp {runs[-1]['t_clamp_s']:.1f} s, "
                  f"peak {runs[-1]['peak_rss_mib']:.0f} MiB", flush=True)
    med = {k: statistics.median(r[k] for r in runs)
           for k in ("t_build_s", "t_isometric_s", "t_clamp_s", "peak_rss_mib", "peak_rss_mib_after_isometric")}
    res = {"benchmark": "rve_bench", "preset": a.preset, "n_axial": a.n_axial, "load_fraction": a.load,
           "section_fibres": N_SECTION, "bundle_fibres": N_BUNDLE, "t_section_build_s": t_section,
           "mesh": {k: runs[0][k] for k in ("n_hexes", "n_nodes", "n_eq")}, "median": med, "runs": runs,
           "machine": {"python": platform.python_version(), "platform": platform.platform()}}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=2))
    m = res["mesh"]
    print(f"100-fibre bundle, {a.preset} mesh ({m['n_hexes']:,} hexahedra, {m['n_eq']:,} equations), median of "
          f"{len(runs)}: build {med['t_build_s']:.1f} s, isometric state {med['t_isometric_s']:.1f} s, load clamp "
          f"p = {a.load:g} {med['t_clamp_s']:.1f} s, peak memory {med['peak_rss_mib']:.0f} MiB "
          f"(section generator {t_section:.0f} s, once) -> {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
