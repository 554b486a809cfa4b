"""3D single fibre against its 1D references: isometric stress, load-clamp velocities, slack test.

Run: ``python benchmarks/fibre_verification.py [--presets coarse medium source]
[--loads 0.1 0.3 0.5 0.7 0.9] [--fibre-stretch isochoric full] [--grips clamped free]
[--out FILE]``.

For every mesh preset, fibre type (fast, slow), fibre-stretch definition and grip
condition (clamped: the source configuration; free: lateral motion free at both ends) it
prints and writes (JSON, default benchmarks/out/fibre_verification.json):

- the isometric stress of the 3D fibre vs the 1D law (docs/theory.md section 7), relative error;
- per load p, the load-clamp velocity of the 3D fibre vs the exact 1D reference (the Hill
  law with the matrix in parallel, ``multi_hill_matrix``) and vs the Hill law alone (the
  matrix's share), at the same load fraction of each model's own isometric stress, all
  measured by a straight line over the same window (t in [t_a, t_b], default 20-50 ms);
- the slack-test line (dL 9-15 %): intercept (SE extension) and slope (V0) of the 3D
  fibre vs the 1D model with the matrix and vs docs/theory.md section 2's SE extension;
- wall time per protocol.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from fullfem.specimen.protocols import ProtocolError, fibre_specimen
from homogenize.extract import NoSlackError, TraceError, slack_recovery_time, window_velocity
from surrogate import load_parameter_set
from surrogate.bundle import HillBundle


def recovery_time(df, P_iso, ramp_s, threshold=0.01):
    """Time after the ramp until the stress is back above threshold * P_iso (interpolated);
    0 if the step never took up the SE slack, NaN if the trace ends before the recovery."""
    try:
        r = slack_recovery_time(df, P_iso, threshold, reference="release")
    except NoSlackError:
        return 0.0
    except TraceError:
        return float("nan")
    return r.t_recovered_s - ramp_s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--presets", nargs="+", default=["coarse", "medium", "source"])
    ap.add_argument("--types", nargs="+", default=["fast", "slow"])
    ap.add_argument("--loads", nargs="+", type=float, default=[0.1, 0.3, 0.5, 0.7, 0.9])
    ap.add_argument("--slack", nargs="+", type=float, default=[0.09, 0.11, 0.13, 0.15])
    ap.add_argument("--fibre-stretch", nargs="+", default=["full"], dest="stretch")
    ap.add_argument("--grips", nargs="+", default=["clamped"], choices=["clamped", "free"])
    ap.add_argument("--diameter-um", type=float, default=80.0)
    ap.add_argument("--window", nargs=2, type=float, default=[0.02, 0.05], metavar=("T_A", "T_B"))
    ap.add_argument("--out", default=str(Path(__file__).parent / "out" / "fibre_verification.json"))
    a = ap.parse_args(argv)
    ps = load_parameter_set()
    results = []
    t_a, t_b = a.window
    configs = [(s, g, pr, ty) for s in a.stretch for g in a.grips for pr in a.presets for ty in a.types]
    for stretch, grips, preset, typ in configs:
        f = ps[typ]
        one_d = HillBundle([f], [1.0])
        one_dm = one_d.with_matrix(ps.matrix)            # the exact 1D reference (docs/theory.md section 7)
        P1 = one_d.isometric_stress()
        t0 = time.perf_counter()
        sp = fibre_specimen(f, diameter_um=a.diameter_um, preset=preset, fibre_stretch=stretch, grips=grips)
        P3 = sp.isometric_state()
        rec = {"fibre_stretch": stretch, "grips": grips, "preset": preset, "type": typ,
               "n_elements": sp.mesh.n_elements, "n_nodes": sp.mesh.n_nodes,
               "P_iso_3d_kPa": P3, "P_iso_1d_kPa": P1, "P_iso_rel_error": P3 / P1 - 1,
               "t_setup_and_isometric_s": time.perf_counter() - t0, "loads": []}
        for p in a.loads:
            t0 = time.perf_counter()
            df = sp.load_clamp(p, duration_s=t_b)
            wall = time.perf_counter() - t0
            V3 = window_velocity(df, t_a, t_b)
            V1 = window_velocity(one_d.load_clamp(p, duration_s=t_b, dt_s=1e-4), t_a, t_b)
            Vm = window_velocity(one_dm.load_clamp(p, duration_s=t_b, dt_s=1e-4), t_a, t_b)
            rec["loads"].append({"p": p, "V3d_L0_per_s": V3, "V1d_L0_per_s": V1, "V1d_matrix_L0_per_s": Vm,
                                 "rel_error": V3 / V1 - 1, "rel_error_vs_matrix": V3 / Vm - 1,
                                 "wall_s": wall, "steps": len(df) - 1,
                                 "newton_per_step": float(df.newton_iterations.iloc[1:].mean()),
                                 "J_min": float(df.J_min.min()), "J_max": float(df.J_max.max())})
            print(f"{stretch:9s} {grips:7s} {preset:6s} {typ} p={p:.2f}: V3d {V3:.5f} L0/s; vs Hill+matrix "
                  f"{Vm:.5f} {100 * (V3 / Vm - 1):+.3f} %, vs Hill alone {V1:.5f} {100 * (V3 / V1 - 1):+.2f} %"
                  f" ({wall:.2f} s, {len(df) - 1} steps)", flush=True)
        dts3, dts1 = [], []
        try:
            for dL in a.slack:
                t0 = time.perf_counter()
                d3 = sp.slack_test(dL, hold_s=0.35)
                rec.setdefault("slack_wall_s", []).append(time.perf_counter() - t0)
                dts3.append(recovery_time(d3, P3, 1e-3))
                dts1.append(recovery_time(one_dm.slack_test(dL, hold_s=0.35), P1, 1e-3))
        except ProtocolError as e:            # e.g. a lateral-free fibre buckling under the step
            rec["slack"] = {"dL": a.slack, "error": str(e)}
            print(f"{stretch:9s} {grips:7s} {preset:6s} {typ}: slack test failed: {e}", flush=True)
            results.append(rec)
            save(a.out, results)
            continue
        s3, i3 = np.polyfit(dts3, a.slack, 1)
        s1, i1 = np.polyfit(dts1, a.slack, 1)
        lm_iso = one_d.isometric_state()[0][0]      # ln(1 + P/beta)/alpha k/(1+k) at lambda_f = 1 (theory 2)
        rec["slack"] = {"dL": a.slack, "recovery_3d_s": dts3, "recovery_1d_s": dts1,
                        "intercept_3d": i3, "slope_3d_L0_per_s": s3,
                        "intercept_1d": i1, "slope_1d_L0_per_s": s1,
                        "se_extension_spec7": (1 - lm_iso) / (1 + f.k),
                        "Vmax_L0_per_s": f.Vmax_L0_per_s}
        print(f"{stretch:9s} {grips:7s} {preset:6s} {typ}: P_iso 3d {P3:.3f} 1d {P1:.3f} kPa "
              f"({100 * (P3 / P1 - 1):+.2f} %); slack intercept 3d {i3:.4f} 1d {i1:.4f} "
              f"theory {rec['slack']['se_extension_spec7']:.4f}; slope 3d {s3:.4f} 1d {s1:.4f}",
              flush=True)
        results.append(rec)
        save(a.out, results)                  # after every configuration: a killed run keeps them
    print(f"written to {a.out}")


def save(out, results) -> None:
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    Path(out).write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
