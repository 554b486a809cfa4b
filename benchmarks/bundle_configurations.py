"""The 3D bundle against the lumped multi-Hill surrogate, split by grips and fibre stretch.

For each mesh preset, fibre-stretch definition (the source's isochoric, or the full stretch) and
grip condition (clamped: the source configuration; free: lateral motion free at both ends,
the body then deforms homogeneously) it prints and writes (JSON, default
``benchmarks/out/bundle_configurations.json``) the bundle's isometric stress against the
area-weighted 1D law, and the load-clamp velocity (window 20-50 ms) against the lumped
multi-Hill surrogate alone (``fullfem.specimen.bundle.bundle_surrogate``) and with the matrix in
parallel (``HillBundle.with_matrix``, the exact 1D counterpart of the homogeneous
configuration: full stretch, free grips).

Usage::

    python benchmarks/bundle_configurations.py [--presets coarse medium] [--loads 0.05 0.3]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from fullfem.specimen.bundle import bundle_specimen, bundle_surrogate  # noqa: E402
from fullfem.specimen.protocols import Specimen  # noqa: E402
from homogenize.extract import window_velocity  # noqa: E402
from surrogate import load_parameter_set  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--presets", nargs="+", default=["coarse", "medium"])
    ap.add_argument("--loads", nargs="+", type=float, default=[0.05, 0.3])
    ap.add_argument("--duration", type=float, default=0.05, help="clamp duration, s (window ends there)")
    ap.add_argument("--window", nargs=2, type=float, default=[0.02, 0.05], metavar=("T_A", "T_B"))
    ap.add_argument("--out", default=str(HERE / "out" / "bundle_configurations.json"))
    a = ap.parse_args(argv)
    ps = load_parameter_set()
    t_a, t_b = a.window
    rows = []
    for preset in a.presets:
        ref = bundle_specimen(preset=preset, linear_solver="lu_reuse")
        hill = bundle_surrogate(ref)
        hill_matrix = hill.with_matrix(ps.matrix)
        V1 = {p: window_velocity(hill.load_clamp(p, duration_s=a.duration, dt_s=1e-4), t_a, t_b) for p in a.loads}
        V1m = {p: window_velocity(hill_matrix.load_clamp(p, duration_s=a.duration, dt_s=1e-4), t_a, t_b)
               for p in a.loads}
        for stretch in ("isochoric", "full"):
            for grips in ("clamped", "free"):
                t0 = time.perf_counter()
                sp = Specimen(ref.mesh, ref.fibre_params, fibre_of=ref.problem.fib_of, group_of=ref.group_of,
                              fibre_stretch=stretch, grips=grips, linear_solver="lu_reuse")
                P = sp.isometric_state()
                row = {"preset": preset, "n_hexes": ref.mesh.n_elements, "fibre_stretch": stretch, "grips": grips,
                       "P_iso_kPa": P, "P_iso_1d_kPa": hill.isometric_stress(),
                       "P_iso_rel_error": P / hill.isometric_stress() - 1, "loads": []}
                for p in a.loads:
                    V = window_velocity(sp.load_clamp(p, duration_s=a.duration), t_a, t_b)
                    row["loads"].append({"p": p, "V_fe_L0_per_s": V, "V_multi_hill_L0_per_s": V1[p],
                                         "V_multi_hill_matrix_L0_per_s": V1m[p],
                                         "rel_error_vs_multi_hill": V / V1[p] - 1,
                                         "rel_error_vs_multi_hill_matrix": V / V1m[p] - 1})
                row["wall_s"] = time.perf_counter() - t0
                rows.append(row)
                Path(a.out).parent.mkdir(parents=True, exist_ok=True)
                Path(a.out).write_text(json.dumps(rows, indent=2))      # after every configuration
                errs = ", ".join(f"p={x['p']}: {100 * x['rel_error_vs_multi_hill']:+.2f} % "
                                 f"(with matrix {100 * x['rel_error_vs_multi_hill_matrix']:+.2f} %)"
                                 for x in row["loads"])
                print(f"{preset:6s} {stretch:9s} {grips:7s} P_iso {100 * row['P_iso_rel_error']:+.2f} %; V vs "
                      f"multi-Hill {errs} ({row['wall_s']:.0f} s)", flush=True)
    print(f"written to {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
