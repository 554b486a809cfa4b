"""Convergence of the FE's intrinsic curve: settling time (the ramp's "window"), time step, mesh.

The intrinsic curve (:mod:`surrogate.intrinsic`: isovelocity ramps through L0, each starting
from the isometric state a settling time before L0, scaled with the kinetics; the tension read
at L0; fitted with P0 fixed, in velocity, over loads 0.05-0.8) of the FE bundle at a few points
(slow area fraction, temperature; both types fully active), each against variants that change
one thing:

- ``settle x2``: the settling time doubled (``design_ramps(margin=2.4)``; the ramps start
  twice as far above L0): converged when nothing moves;
- ``dt / 2``: twice the steps per ramp (120, the time step halved; docs/theory.md section 8's rule: 0.2 %);
- meshes: the quick preset's bundle (10 um pixels, 2 axial layers: the maps' mesh) against the
  ``coarse`` (10 um, 8 layers) and ``medium`` (8 um, 20 graded layers) presets, with ``--source``
  also the source mesh (5.5 um, 28 layers; hours); the medium and source meshes at the
  ``--fine-points`` only (default slow fraction 0.5 at 37 C: a medium-mesh ramp takes minutes);
- the source's clamped grips instead of the intrinsic protocol's lateral-free ones, on the quick
  and the coarse mesh: what the holding does to the reading (not intrinsic).

Run: ``python benchmarks/intrinsic_convergence.py [--points 0.5:12,0.5:37,0:37]
[--fine-points 0.5:37] [--source] [--out DIR] [--workers 2]``; prints per point the quantities
(Vmax, k_c, Vopt, Pmax) of every variant and their relative change against the base, writes
``OUT/intrinsic_convergence.json`` and ``.csv`` (default ``benchmarks/out``). FE cases are cached in ``OUT/intrinsic_convergence``.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
QUANTITIES = ("Vmax_L0_per_s", "kc", "Vopt_L0_per_s", "Pmax_norm")
QUICK_MESH = {"mesh_pixel_um": 10.0, "n_axial": 2}


def variants(source: bool) -> dict:
    """name -> (bundle mesh, design_ramps keywords, grips)."""
    v = {"base (quick mesh)": (QUICK_MESH, {}, None), "settle x2": (QUICK_MESH, {"margin": 2.4}, None),
         "dt / 2": (QUICK_MESH, {"steps_per_ramp": 120}, None), "coarse mesh": ("coarse", {}, None),
         "medium mesh": ("medium", {}, None), "clamped grips, quick mesh": (QUICK_MESH, {}, "clamped"),
         "clamped grips, coarse mesh": ("coarse", {}, "clamped")}
    if source:
        v["source mesh"] = ("source", {}, None)
    return v


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", default="0.5:12,0.5:37,0:37", help="slow_fraction:temperature_C, comma-separated")
    ap.add_argument("--source", action="store_true", help="also the source mesh (long)")
    ap.add_argument("--fine-points", default="0.5:37",
                    help="the points of the medium and source mesh variants (each ramp there takes minutes)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "out"))
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    from workflows.cli import setup_logging
    from workflows.config import load_config
    from workflows.intrinsic import intrinsic_curves
    setup_logging(0, False)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    parse = lambda text: [tuple(float(x) for x in p.split(":")) for p in text.split(",") if p.strip()]
    rows, walls = [], {}
    for name, (mesh, design, grips) in variants(a.source).items():
        pts = parse(a.fine_points if mesh in ("medium", "source") else a.points)
        cfgs = {f"s{s:g}-T{T:g}": load_config("quick", overrides={
            "bundle": {"slow_area_fraction": s, "mesh": mesh}, "physiology": {"temperature_C": T},
            "window_study": {"enabled": False}}) for s, T in pts}
        t0 = time.perf_counter()
        curves = intrinsic_curves(cfgs, out / "intrinsic_convergence", workers=a.workers, desc=name, design=design,
                                  grips=grips)
        walls[name] = time.perf_counter() - t0
        for (s, T), (lab, c) in zip(pts, curves.items()):
            f = c.fits.get("fe")
            rows.append({"variant": name, "slow_area_fraction": s, "temperature_C": T,
                         "max_start_length_L0": max(r.start_length_L0 for r in c.ramps),
                         **{q: getattr(f, q) if f is not None else float("nan") for q in QUANTITIES}})
    df = pd.DataFrame(rows)
    base = df[df.variant == "base (quick mesh)"].set_index(["slow_area_fraction", "temperature_C"])
    for q in QUANTITIES:
        df[f"d_{q}"] = [r[q] / base.loc[(r.slow_area_fraction, r.temperature_C), q] - 1 for _, r in df.iterrows()]
    for (s, T), g in df.groupby(["slow_area_fraction", "temperature_C"], sort=False):
        print(f"\nslow fraction {s:g}, {T:g} C (FE intrinsic fit; change against the base)")
        print("| variant | Vmax L0/s | k_c | Vopt L0/s | Pmax P0 L0/s | longest start L0 |")
        print("|---|---|---|---|---|---|")
        for r in g.itertuples():
            cells = " | ".join(f"{getattr(r, q):.4g} ({100 * getattr(r, 'd_' + q):+.2f} %)" for q in QUANTITIES)
            print(f"| {r.variant} | {cells} | {r.max_start_length_L0:.3f} |")
    print("\nwall time per variant: " + ", ".join(f"{k} {v:.0f} s" for k, v in walls.items()))
    df.to_csv(out / "intrinsic_convergence.csv", index=False, float_format="%.8g")
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    worst = {v: float(g[[f"d_{q}" for q in QUANTITIES]].abs().max().max()) for v, g in df.groupby("variant")}
    (out / "intrinsic_convergence.json").write_text(json.dumps(
        {"what": "FE intrinsic curve against settling time, time step and mesh", "commit": commit,
         "wall_s": walls, "largest_change_vs_base": worst, "rows": df.to_dict(orient="records")}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
