"""The figures of docs/guide/musculoskeletal.md "Fibre-typing a whole model": checks and motions.

One source for that section's check table and the sentences around it, from the shipped map
(``data/studies/bundle_maps.csv``, intrinsic curve) at 37 C:

- OpenSim check (:func:`surrogate.musculoskeletal.fibre_check.force_velocity_check`, activations
  1 and 0.5, 11 points over 0-0.95 of the map's Vmax): arm26 with the illustrative table of
  ``examples/`` (Thelen2003), gait10dof18musc with the shipped table (Millard2012), arm26 turned
  DeGrooteFregly2016 (:func:`~surrogate.musculoskeletal.fibre_check.as_degroote`); range of the
  largest difference per muscle, fibre-typed and original;
- MuJoCo check (:func:`surrogate.musculoskeletal.mjcf_check.mujoco_check`) of
  ``examples/mjcf_leg/leg.xml``, fitted vmax and exact route;
- the map's Vmax and k_c at 37 C over the slow fraction, and what the gait muscles receive;
- motions: arm26 (shoulder locked, BIClong, BICshort, BRA at 0.2 for 0.5 s) elbow angle at the
  end, original and fibre-typed; the gait model unexcited for 0.5 s, largest pelvis height
  difference.

Run: ``python benchmarks/fibre_typing_check.py [--out FILE]`` (needs ``opensim`` and ``mujoco``:
the test extra; about a minute; default output benchmarks/out/fibre_typing_check.json).
"""
from __future__ import annotations

import argparse
import json
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]


def _ranges(check, key="max_abs_error") -> dict:
    out = {}
    for (which, a), g in check.groupby(["model_file", "activation"]):
        out[f"a={a:g} {which}"] = [float(g[key].min()), float(g[key].max())]
    return out


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "out" / "fibre_typing_check.json"))
    a = p.parse_args(argv)
    from surrogate.maps import BundleMap
    from surrogate.musculoskeletal.composition import MODELS_DIR, load_composition
    from surrogate.musculoskeletal.fibre_check import as_degroote, force_velocity_check, simulate
    from surrogate.musculoskeletal.fibre_typing import fibre_type_model
    from surrogate.musculoskeletal.mjcf_check import mujoco_check
    arm, gait = MODELS_DIR / "arm26.osim", MODELS_DIR / "gait10dof18musc.osim"
    illus = load_composition(ROOT / "examples" / "arm26_composition_illustrative.csv")
    out: dict = {"temperature_C": 37.0, "map": "shipped (intrinsic)"}
    m = BundleMap()
    s = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    r = m(s, 1.0, 1.0, 37.0)
    out["map_at_37C"] = {"slow_area_fraction": s.tolist(), "Vmax_L0_per_s": r["Vmax_L0_per_s"].tolist(),
                         "kc": r["kc"].tolist()}
    print("map at 37 C: s", s.tolist(), "Vmax", np.round(r["Vmax_L0_per_s"], 3).tolist(),
          "kc", np.round(r["kc"], 3).tolist())
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tmp = Path(tmp)
        dg = as_degroote(arm, tmp / "arm26_degroote.osim")
        for name, model, table in (("Thelen2003Muscle (arm26)", arm, illus),
                                   ("Millard2012EquilibriumMuscle (gait10dof18musc)", gait, None),
                                   ("DeGrooteFregly2016Muscle (arm26 turned DeGroote)", dg, illus)):
            typed = fibre_type_model(model, table, 37.0, out_dir=tmp / model.stem)
            chk = force_velocity_check(typed, model, workdir=tmp / model.stem / "check")
            ch = typed.changes
            vmax = ch.loc[ch.property == "max_contraction_velocity", ["old", "new"]].astype(float)
            fit = pd.to_numeric(ch.get("fv_fit_max_abs_error", pd.Series(dtype=float)), errors="coerce").dropna()
            out[name] = {"typed": len(typed.changed_muscles), "muscles": len(typed.changed_muscles)
                         + len(typed.unchanged_muscles), "max_abs_error": _ranges(chk),
                         "rms_error": _ranges(chk, "rms_error"),
                         "slow_area_fraction": [float(chk.slow_area_fraction.min()), float(chk.slow_area_fraction.max())],
                         "intrinsic_kc": [float(chk.intrinsic_kc.min()), float(chk.intrinsic_kc.max())],
                         "vmax_old": [float(vmax.old.min()), float(vmax.old.max())],
                         "vmax_new_lopt_per_s": [float(vmax.new.min()), float(vmax.new.max())],
                         "fv_fit_max_abs_error": [float(np.min(fit)), float(np.max(fit))] if len(fit) else None}
            print(f"{name}: {out[name]['typed']} of {out[name]['muscles']} typed, s "
                  f"{out[name]['slow_area_fraction']}, kc {np.round(out[name]['intrinsic_kc'], 2).tolist()}, "
                  f"vmax {out[name]['vmax_old']} -> {np.round(out[name]['vmax_new_lopt_per_s'], 2).tolist()}")
            for k, v in out[name]["max_abs_error"].items():
                print(f"   largest difference {k}: {v[0]:.3g}-{v[1]:.3g}")
        for route, kw in (("fitted vmax", {}), ("exact", {"exact_fv": True})):
            typed = fibre_type_model(ROOT / "examples" / "mjcf_leg" / "leg.xml", None, 37.0,
                                     out_dir=tmp / f"leg_{len(kw)}", **kw)
            chk = mujoco_check(typed)
            out[f"MuJoCo leg ({route})"] = {"typed": len(typed.changed_muscles),
                                            "max_abs_error": [float(chk.max_abs_error.min()), float(chk.max_abs_error.max())],
                                            "steps_ok": bool(chk.steps_ok.all())}
            print(f"MuJoCo leg ({route}): {len(typed.changed_muscles)} typed, largest difference "
                  f"{chk.max_abs_error.min():.3g}-{chk.max_abs_error.max():.3g}, steps ok {bool(chk.steps_ok.all())}")
        typed = fibre_type_model(arm, illus, 37.0, out_dir=tmp / "arm_motion")
        ch = typed.changes.set_index(["muscle", "property"])
        ends = {}
        for which, path in (("original", arm), ("fibre_typed", typed.path)):
            d = simulate(path, duration_s=0.5, excite=("BIClong", "BICshort", "BRA"), excitation=0.2,
                         lock=("r_shoulder_elev",), coordinate="r_elbow_flex", accuracy=1e-2)
            ends[which] = float(np.degrees(d["r_elbow_flex"].iloc[-1]))
        out["arm26 motion"] = {"elbow_deg_at_0.5s": ends,
                               "BIClong_vmax": [float(ch.loc[("BIClong", "max_contraction_velocity"), "old"]),
                                                float(ch.loc[("BIClong", "max_contraction_velocity"), "new"])],
                               "BIClong_Af": [float(ch.loc[("BIClong", "Af"), "old"]),
                                              float(ch.loc[("BIClong", "Af"), "new"])]}
        print(f"arm26 motion: elbow {ends['original']:.1f} deg (original), {ends['fibre_typed']:.1f} deg "
              f"(fibre-typed); BIClong vmax {out['arm26 motion']['BIClong_vmax']}, Af {out['arm26 motion']['BIClong_Af']}")
        typed = fibre_type_model(gait, None, 37.0, out_dir=tmp / "gait_motion")
        runs = {w: simulate(p, duration_s=0.5, coordinate="pelvis_ty", accuracy=1e-2)
                for w, p in (("original", gait), ("fibre_typed", typed.path))}
        t = np.linspace(0.0, 0.5, 101)
        y = {w: np.interp(t, d["time_s"], d["pelvis_ty"]) for w, d in runs.items()}
        out["gait motion"] = {"pelvis_ty_max_difference_mm": float(1e3 * np.max(np.abs(y["original"] - y["fibre_typed"]))),
                              "pelvis_ty_drop_mm": float(1e3 * (y["original"][0] - y["original"][-1]))}
        print(f"gait model unexcited 0.5 s: pelvis drops {out['gait motion']['pelvis_ty_drop_mm']:.1f} mm, "
              f"fibre-typed within {out['gait motion']['pelvis_ty_max_difference_mm']:.2f} mm")
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
