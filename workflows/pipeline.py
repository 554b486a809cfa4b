"""The project's main job: ``python -m workflows.pipeline [--preset quick|paper] [--out DIR]``.

Stages run so far: the lumped multi-Hill surrogate level (fast fibre, slow fibre,
and the 19-fibre bundle's fast/slow area fractions of SPEC section 4): steady
force-velocity curves solved directly, time-domain load clamps, slack tests. The
FE stages are added to this command as they land.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from surrogate import ParameterError, load_parameter_set
from surrogate.bundle import HillBundle

# SPEC section 4: total fibre areas of the source bundle, um^2.
FAST_AREA_UM2, SLOW_AREA_UM2 = 12752.3, 13765.0
PRESETS = {
    "quick": {"loads": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95], "clamp_s": 0.1,
              "dt_s": 2e-4, "slack": [0.07, 0.09, 0.11, 0.13, 0.15]},
    "paper": {"loads": [0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95],
              "clamp_s": 0.1, "dt_s": 5e-5, "slack": [0.07, 0.09, 0.11, 0.13, 0.15]},
}


def parse_args(argv=None):
    ap = argparse.ArgumentParser(prog="python -m workflows.pipeline", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", choices=sorted(PRESETS), default="quick",
                    help="quick: coarse, minutes on 2 cores (default); paper: source resolutions")
    ap.add_argument("--params", metavar="FILE", default=None,
                    help="fibre parameter file (TOML, same keys as data/fibre_params.toml)")
    ap.add_argument("--out", metavar="DIR", default="results", help="run folder (default: results/)")
    return ap.parse_args(argv)


def surrogate_stage(ps, preset) -> dict:
    total = FAST_AREA_UM2 + SLOW_AREA_UM2
    models = {
        "fast": HillBundle([ps["fast"]], [1.0]),
        "slow": HillBundle([ps["slow"]], [1.0]),
        "bundle": HillBundle([ps["fast"], ps["slow"]], [FAST_AREA_UM2 / total, SLOW_AREA_UM2 / total],
                             names=["fast", "slow"]),
    }
    fv_rows, clamp_rows, slack_rows = [], [], []
    for level, m in models.items():
        P_iso = m.isometric_stress()
        fv = m.fv_curve(preset["loads"])
        for _, r in fv.iterrows():
            fv_rows.append({"level": level, "model": "multi-hill steady", "load_fraction": r.load_fraction,
                            "velocity_L0_per_s": r.velocity_L0_per_s, "P_iso_kPa": P_iso})
        for p in preset["loads"]:
            df = m.load_clamp(p, duration_s=preset["clamp_s"], dt_s=preset["dt_s"])
            t, L = df.time_s.to_numpy(), df.length_L0.to_numpy()
            w = (t >= 0.5 * preset["clamp_s"])
            clamp_rows.append({"level": level, "model": "multi-hill time domain", "load_fraction": p,
                               "velocity_L0_per_s": -np.polyfit(t[w], L[w], 1)[0],
                               "window_s": f"{0.5 * preset['clamp_s']:g}-{preset['clamp_s']:g}"})
        for dL in preset["slack"]:
            df = m.slack_test(dL)
            s = df.stress_kPa.to_numpy()
            low = np.flatnonzero(s < 0.01 * P_iso)
            rec = float(df.time_s.iloc[low[-1] + 1] - 1e-3) if low.size else 0.0
            slack_rows.append({"level": level, "model": "multi-hill", "dL_fraction": dL,
                               "recovery_time_s": rec})
    return {"fv_points": pd.DataFrame(fv_rows + clamp_rows), "slack": pd.DataFrame(slack_rows),
            "P_iso_kPa": {k: m.isometric_stress() for k, m in models.items()}}


def main(argv=None) -> int:
    args = parse_args(argv)
    out = Path(args.out)
    try:
        ps = load_parameter_set(args.params)
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write_test"
        probe.write_text("")
        probe.unlink()
    except ParameterError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"error: output folder {out} is not writable: {e}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    res = surrogate_stage(ps, PRESETS[args.preset])
    res["fv_points"].to_csv(out / "fv_points.csv", index=False)
    res["slack"].to_csv(out / "slack.csv", index=False)
    wall = time.perf_counter() - t0
    (out / "manifest.json").write_text(json.dumps(
        {"preset": args.preset, "params": str(args.params or "data/fibre_params.toml"),
         "stages_wall_s": {"surrogate": wall}}, indent=2))
    fv = res["fv_points"]
    v = fv[(fv.model == "multi-hill steady") & (fv.load_fraction == 0.3)].set_index("level").velocity_L0_per_s
    print(f"done in {wall:.1f} s: results in {out}/ | V(0.3 P0) L0/s: fast {v['fast']:.3f},"
          f" slow {v['slow']:.3f}, bundle {v['bundle']:.3f} | P_iso kPa: "
          + ", ".join(f"{k} {x:.1f}" for k, x in res["P_iso_kPa"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
