"""Whole-muscle parameters at body temperature: the FE's intrinsic curve, the 1D law, every route.

At 12, 25 and 37 C and slow area fractions 0, 0.25, 0.5, 0.75 and 1 (both fibre types fully
active; the quick preset's bundle: 532 hexahedra; the intrinsic ramps with lateral-free grips,
the protocol clamps with clamped ones) this script runs the FE bundle's intrinsic ramps and its
protocol load clamps (``workflows.studies.sweep_points``, the maps' own sweep; cases cached in
``OUT/cases``) and prints, per temperature, the table of the
issue that asked for it, now with both quantities named apart:

- ``typing``: the shipped map's intrinsic Vmax / k_c at the point (what ``fibre_type_model``,
  the MJCF typing, the one-muscle export's unit and ``MuscleBatch.from_map`` carry; the routes'
  largest relative spread, :func:`surrogate.musculoskeletal.routes.route_curves`, is printed);
- ``FE intrinsic``: this run's FE ramps through L0 (:mod:`surrogate.intrinsic`), fitted;
- ``1D steady``: the law's steady curve with the same Q10-scaled parameters
  (``HillBundle.steady_velocity``, f_l held at the isometric CE stretch), fitted the same way
  (P0 fixed, least squares in velocity, loads 0.05-0.8);
- ``1D ramps``: the 1D model with the same physics (matrix in parallel) through the same ramps;
- ``protocol``: the FE's 20-50 ms window of the load clamps (the paper's quantity).

Checks (printed, and in the JSON): FE intrinsic Vmax within 5 % and k_c within 10 % of the 1D
steady curve; FE intrinsic Vmax strictly falling with the slow fraction; the routes within 1e-6.

Run: ``python benchmarks/intrinsic_consistency.py [--out DIR] [--workers 2]``; writes
``OUT/intrinsic_consistency.csv`` and ``OUT/intrinsic_consistency.json`` (default
``benchmarks/out``).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
TEMPERATURES = (12.0, 25.0, 37.0)
FRACTIONS = (0.0, 0.25, 0.5, 0.75, 1.0)


def steady_fit(s: float, T: float):
    from homogenize.intrinsic import fit_intrinsic
    from surrogate import load_parameter_set
    from surrogate.bundle import HillBundle
    from surrogate.intrinsic import INTRINSIC_LOADS
    from surrogate.temperature import at_temperature
    ps = at_temperature(load_parameter_set(), T)
    hb = HillBundle.from_types(ps, {t: f for t, f in (("fast", 1 - s), ("slow", s)) if f > 0})
    P_iso = hb.isometric_stress()
    P = np.array(INTRINSIC_LOADS) * P_iso
    return fit_intrinsic([hb.steady_velocity(x) for x in P], P, P_iso)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "out"))
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    from surrogate.maps import BundleMap
    from surrogate.musculoskeletal.routes import route_curves
    from workflows.cli import setup_logging
    from workflows.studies import _map_point, sweep_points
    setup_logging(0, False)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    points = [_map_point(s, 1.0, 1.0, T, "check") for T in TEMPERATURES for s in FRACTIONS]
    t0 = time.perf_counter()
    table, _, sweep, _ = sweep_points(points, out / "intrinsic_consistency", a.workers, False, "consistency",
                                      intrinsic=True)
    wall = time.perf_counter() - t0
    bmap = BundleMap()
    rows = []
    for p in points:
        s = p["config"]["bundle"]["slow_area_fraction"]
        T = p["config"]["physiology"]["temperature_C"]
        sel = table[table.point == p["label"]]
        get = lambda model, qt, q: float(sel[(sel.model == model) & (sel.quantity == qt)][q].iloc[0])
        st = steady_fit(s, T)
        m = bmap(s, 1.0, 1.0, T)
        rows.append({"temperature_C": T, "slow_area_fraction": s,
                     "typing_Vmax": float(m["Vmax_L0_per_s"][0]), "typing_kc": float(m["kc"][0]),
                     "fe_intrinsic_Vmax": get("fe", "intrinsic", "Vmax_L0_per_s"),
                     "fe_intrinsic_Vmax_se": get("fe", "intrinsic", "Vmax_L0_per_s_se"),
                     "fe_intrinsic_kc": get("fe", "intrinsic", "kc"), "fe_intrinsic_kc_se": get("fe", "intrinsic", "kc_se"),
                     "steady_1d_Vmax": st.Vmax_L0_per_s, "steady_1d_kc": st.kc,
                     "ramps_1d_Vmax": get("multi_hill_matrix", "intrinsic", "Vmax_L0_per_s"),
                     "ramps_1d_kc": get("multi_hill_matrix", "intrinsic", "kc"),
                     "protocol_fe_Vmax": get("fe", "protocol", "Vmax_L0_per_s"),
                     "protocol_fe_kc": get("fe", "protocol", "kc")})
    df = pd.DataFrame(rows)
    df["fe_vs_steady_Vmax"] = df.fe_intrinsic_Vmax / df.steady_1d_Vmax - 1
    df["fe_vs_steady_kc"] = df.fe_intrinsic_kc / df.steady_1d_kc - 1
    df["fe_vs_ramps_Vmax"] = df.fe_intrinsic_Vmax / df.ramps_1d_Vmax - 1
    df["typing_vs_fe_Vmax"] = df.typing_Vmax / df.fe_intrinsic_Vmax - 1
    spreads = {}
    for T in TEMPERATURES:
        rc = route_curves(FRACTIONS, T, workdir=out / "intrinsic_consistency" / f"routes_{T:g}C")
        spreads[T] = float(max(rc.groupby("slow_area_fraction")[q].agg(lambda v: v.max() / v.min() - 1).max()
                               for q in ("P0_kPa", "Vmax_L0_per_s", "kc")))
    monotone = {T: bool(np.all(np.diff(df[df.temperature_C == T].fe_intrinsic_Vmax) < 0)) for T in TEMPERATURES}
    steady_monotone = {T: bool(np.all(np.diff(df[df.temperature_C == T].steady_1d_Vmax) < 0)) for T in TEMPERATURES}
    ok_vmax = bool((df.fe_vs_steady_Vmax.abs() <= 0.05).all())
    ok_kc = bool((df.fe_vs_steady_kc.abs() <= 0.10).all())
    for T in TEMPERATURES:
        g = df[df.temperature_C == T]
        print(f"\n{T:g} C (quick preset's bundle, 532 hexahedra; intrinsic: ramps through L0, lateral-free "
              f"grips; protocol: clamped grips; Vmax L0/s, k_c)")
        print("| slow fraction | typing Vmax | FE intrinsic Vmax | 1D steady Vmax | FE/1D - 1 | typing k_c | "
              "FE intrinsic k_c | 1D steady k_c | FE/1D - 1 | protocol (20-50 ms) Vmax / k_c |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for r in g.itertuples():
            print(f"| {r.slow_area_fraction:g} | {r.typing_Vmax:.3f} | {r.fe_intrinsic_Vmax:.3f} | {r.steady_1d_Vmax:.3f} | "
                  f"{100 * r.fe_vs_steady_Vmax:+.1f} % | {r.typing_kc:.2f} | {r.fe_intrinsic_kc:.2f} | {r.steady_1d_kc:.2f} | "
                  f"{100 * r.fe_vs_steady_kc:+.1f} % | {r.protocol_fe_Vmax:.3f} / {r.protocol_fe_kc:.2f} |")
        print(f"FE intrinsic Vmax strictly falling with the slow fraction: {monotone[T]} (1D steady: "
              f"{steady_monotone[T]}); routes' largest spread {spreads[T]:.1e}")
    print(f"\nFE intrinsic vs 1D steady: Vmax {100 * df.fe_vs_steady_Vmax.abs().max():.2f} % at most (5 %: {ok_vmax}), "
          f"k_c {100 * df.fe_vs_steady_kc.abs().max():.2f} % (10 %: {ok_kc}); FE vs the 1D model's own ramps: Vmax "
          f"{100 * df.fe_vs_ramps_Vmax.abs().max():.2f} %; typing vs this run's FE: {100 * df.typing_vs_fe_Vmax.abs().max():.2f} %"
          f"; FE {len(sweep.computed)} run / {len(sweep.skipped)} reused, {wall:.0f} s")
    df.to_csv(out / "intrinsic_consistency.csv", index=False, float_format="%.8g")
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    except OSError:
        commit = ""
    (out / "intrinsic_consistency.json").write_text(json.dumps({
        "what": "FE intrinsic curve (quick bundle, lateral-free grips) vs the 1D steady curve, routes, protocol",
        "commit": commit, "wall_s": wall, "fe_within_5pct_vmax": ok_vmax, "fe_within_10pct_kc": ok_kc,
        "fe_vmax_strictly_falling": {f"{T:g}": v for T, v in monotone.items()},
        "steady_1d_vmax_strictly_falling": {f"{T:g}": v for T, v in steady_monotone.items()},
        "routes_max_spread": {f"{T:g}": v for T, v in spreads.items()},
        "rows": df.to_dict(orient="records")}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
