"""Mesh convergence of the source configuration: load-clamp velocity of the fibre and the bundle.

Run: ``python benchmarks/mesh_convergence.py [--what fibre bundle] [--presets coarse medium
source fine] [--types fast slow] [--loads-fibre 0.05 0.1 0.3 0.5 0.7 0.9]
[--loads-bundle 0.1 0.3 0.5 0.7 0.9] [--duration 0.05] [--window 0.02 0.05]
[--diameter-um 80] [--fibre-mesh NAME=N_CORE,N_RING,N_AXIAL[,GRADING] ...]
[--bundle-mesh NAME=PIXEL_UM,N_AXIAL[,GRADING] ...] [--out FILE] [--resume]``.

``--fibre-mesh`` / ``--bundle-mesh`` add custom levels (run after the presets; the optional
last value is the axial grading, thickest / thinnest layer, default uniform), e.g. the
uniformly refined cylinder family of the table in docs/guide/fe.md ``--presets source fine --fibre-mesh
half=2,1,8,32 double=16,8,64,32`` (ratio 2 in every direction with the presets' grading 32:
(2, 1, 8) -> source (4, 2, 16) -> fine (8, 4, 32) -> (16, 8, 64)). ``--volumetric
full_integration`` runs the plain displacement hex8 instead of Q1/P0 (it converges from the
stiff side).

Source configuration: full fibre stretch |F n0| and clamped grips (the FE defaults),
``linear_solver='auto'``. For every mesh level (a preset of
:data:`fullfem.mesh.cylinder.CYLINDER_PRESETS` for the fibre, ``fibre_specimen(params,
diameter_um=80, preset=...)``, fast and slow; of :data:`fullfem.mesh.bundle.BUNDLE_PRESETS`
for the 19-fibre bundle, ``bundle_specimen(preset=...)``) it records

- n_elements, n_nodes, the representative size h = (volume / n_elements)^(1/3) (um), the FE
  cross-section area (volume / L0; bundle: per fibre type, the pixel staircase changes it
  between levels) and the wall time (mesh + isometric state, each clamp) and the process's
  peak resident memory so far;
- the isometric stress ``specimen.isometric_state()`` (kPa);
- per load p the load-clamp velocity V = ``window_velocity(df, t_a, t_b)`` of
  ``specimen.load_clamp(p, duration_s=DURATION)`` (L0/s): the least-squares slope of the
  length over the window t in [t_a, t_b] after the release (default 20-50 ms);
- for reference, the same-window velocity of the 1D multi-Hill law with the shipped matrix in
  parallel and this level's FE area fractions (the exact counterpart of a homogeneous
  specimen; V / V_1d - 1 is the clamped-grip 3D effect at this mesh, free of the area change).

Then per load, from the three finest levels run (:func:`homogenize.convergence.richardson`,
Celik et al. 2008): observed order, Richardson-extrapolated V, its error estimates (fine-grid
GCI and the extrapolated relative error of the finest level), the relative deviation of the
'source' level from the extrapolated value and a flag where it exceeds 0.5 %; the same for
the isometric stress and for V / V_1d.

JSON (default benchmarks/out/mesh_convergence.json) is written after every clamp and level,
so an interrupted run keeps what it computed; sections of the file not run now (e.g. the
fibre when running ``--what bundle``) are kept. ``--resume`` also keeps the completed levels
of the sections being run when their loads, duration and window match, and runs only the
missing ones (of an interrupted level: the isometric state again, then the missing clamps;
the level's wall times then count only this run).

Notes: the cylinder presets do not refine uniformly (coarse -> medium refines the section
and the axis, medium -> source only the axis, source -> fine both; coarse has uniform
layers, the others are graded), so use the family above for the fibre; the bundle presets
medium -> source -> fine refine by about 1.4 in-plane and axially with the same grading,
but the pixel grids are not nested.
"""
from __future__ import annotations

import argparse
import gc
import json
import math
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from homogenize.convergence import representative_size, richardson  # noqa: E402

FLAG_REL = 0.005
FIBRE_LOADS = (0.05, 0.1, 0.3, 0.5, 0.7, 0.9)
BUNDLE_LOADS = (0.1, 0.3, 0.5, 0.7, 0.9)


def peak_rss_mib() -> float:
    from workflows.runner import peak_rss_mib as f
    return f()


def run_level(build, one_d, preset, loads, duration_s, window, save_cb, extra=None, done=None) -> dict:
    """One mesh level: build, isometric state, one clamp per load (results saved as they come).

    ``done``: clamp records (by load) of an interrupted run of this level, kept as they are."""
    from homogenize.extract import window_velocity
    t_a, t_b = window
    t0 = time.perf_counter()
    sp = build(preset)
    vol = float(sp.mesh.element_volumes().sum())
    rec = {"preset": preset, "n_elements": int(sp.mesh.n_elements), "n_nodes": int(sp.mesh.n_nodes),
           "n_eq": int(sp.problem.dofs.n_eq), "volume_um3": vol,
           "h_um": representative_size(vol, sp.mesh.n_elements), "area_um2": sp.area_um2,
           "loads": list(loads), "duration_s": duration_s, "window_s": list(window),
           "t_build_s": time.perf_counter() - t0, "clamps": [], "complete": False}
    if extra:
        rec.update(extra(sp))
    t = time.perf_counter()
    rec["P_iso_kPa"] = float(sp.isometric_state())
    rec["P_iso_1d_kPa"] = float(sp.P_iso_1d_kPa)
    rec["t_isometric_s"] = time.perf_counter() - t
    rec["peak_rss_mib"] = peak_rss_mib()
    save_cb(rec)
    sur = one_d(sp)
    done = done or {}
    for p in loads:
        if p in done:
            rec["clamps"].append(done[p])
            print(f"  {preset:6s} p={p:.2f}: reused from the interrupted run", flush=True)
            continue
        t = time.perf_counter()
        c = {"p": p}
        try:
            df = sp.load_clamp(p, duration_s=duration_s)
            c["V_L0_per_s"] = window_velocity(df, t_a, t_b)
            c["steps"] = int(len(df) - 1)
            c["newton_iterations"] = int(df.newton_iterations.iloc[1:].sum())
            c["J_min"] = float(df.J_min.min())
        except Exception as e:                       # keep the level going; report the failure
            c["error"] = f"{type(e).__name__}: {e}"
        c["wall_s"] = time.perf_counter() - t
        c["V_1d_matrix_L0_per_s"] = window_velocity(sur.load_clamp(p, duration_s=duration_s, dt_s=1e-4), t_a, t_b)
        if "V_L0_per_s" in c:
            c["V_over_V1d_minus_1"] = c["V_L0_per_s"] / c["V_1d_matrix_L0_per_s"] - 1.0
            print(f"  {preset:6s} p={p:.2f}: V {c['V_L0_per_s']:.6f} L0/s (1D+matrix {c['V_1d_matrix_L0_per_s']:.6f},"
                  f" {100 * c['V_over_V1d_minus_1']:+.3f} %), {c['wall_s']:.1f} s, {c['steps']} steps", flush=True)
        else:
            print(f"  {preset:6s} p={p:.2f}: FAILED {c['error']}", flush=True)
        rec["clamps"].append(c)
        rec["peak_rss_mib"] = peak_rss_mib()
        save_cb(rec)
    rec["t_total_s"] = time.perf_counter() - t0
    rec["complete"] = True
    save_cb(rec)
    del sp
    gc.collect()
    return rec


def _dev(x, ref):
    return x / ref - 1.0 if (ref is not None and math.isfinite(ref) and ref != 0) else math.nan


def analyse(levels: list[dict]) -> dict:
    """Richardson / GCI per load from the three finest levels (those with a value)."""
    lv = sorted([r for r in levels if "P_iso_kPa" in r], key=lambda r: r["h_um"])
    out = {"method": "Celik et al. 2008 (ASME J Fluids Eng 130:078001), three finest levels;"
                     " h = (volume / n_elements)^(1/3)",
           "flag_threshold_rel": FLAG_REL,
           "levels": [{k: r[k] for k in ("preset", "h_um", "n_elements", "area_um2")} for r in lv],
           "isometric": None, "loads": []}

    def one(values: dict, name: str) -> dict:
        """values: preset -> f; richardson on the three finest presets available."""
        use = [r for r in lv if r["preset"] in values][:3]
        d = {"quantity": name, "by_level": {r["preset"]: values[r["preset"]] for r in lv if r["preset"] in values}}
        if len(use) < 3:
            d["status"] = f"need three levels, have {len(use)}"
            return d
        res = richardson([r["h_um"] for r in use], [values[r["preset"]] for r in use])
        d.update(levels_used=[r["preset"] for r in use], **{k: v for k, v in res.to_dict().items()
                                                             if k not in ("h", "f")})
        finest = values[use[0]["preset"]]
        # trilinear hexahedra: formal order 2; far outside [0.5, 4] the levels are not in the asymptotic range
        d["order_in_0.5_4"] = bool(0.5 <= res.order <= 4.0) if math.isfinite(res.order) else None
        if "source" in values:
            d["source_dev_from_extrapolated"] = _dev(values["source"], res.f_extrapolated)
            d["source_dev_from_finest"] = _dev(values["source"], finest)
            dev = d["source_dev_from_extrapolated"]
            d["flag_source_gt_0p5pct"] = bool(abs(dev) > FLAG_REL) if math.isfinite(dev) else None
        return d

    out["isometric"] = one({r["preset"]: r["P_iso_kPa"] for r in lv}, "P_iso_kPa")
    loads = sorted({c["p"] for r in lv for c in r["clamps"] if "V_L0_per_s" in c})
    for p in loads:
        V = {r["preset"]: c["V_L0_per_s"] for r in lv for c in r["clamps"] if c["p"] == p and "V_L0_per_s" in c}
        d = one(V, "V_L0_per_s")
        d["p"] = p
        ratio = {r["preset"]: c["V_over_V1d_minus_1"] + 1.0 for r in lv for c in r["clamps"]
                 if c["p"] == p and "V_over_V1d_minus_1" in c}
        d["V_over_V1d"] = one(ratio, "V / V_1d_matrix")
        out["loads"].append(d)
    return out


def _fmt(x, spec=".5f"):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        width = "".join(ch for ch in spec.split(".")[0] if ch.isdigit())
        return format("-" if x is None else str(x), ">" + width)
    return format(x, spec)


def print_tables(title: str, sec: dict) -> None:
    lv, conv = sec["levels"], sec["convergence"]
    print(f"\n=== {title}: levels ===")
    print(f"{'preset':7s} {'n_el':>7s} {'h_um':>7s} {'area_um2':>10s} {'P_iso_kPa':>10s} {'t_iso_s':>8s}"
          f" {'t_clamps_s':>10s} {'t_total_s':>9s} {'rss_MiB':>8s}")
    for r in sorted(lv, key=lambda r: -r["h_um"]):
        tc = sum(c.get("wall_s", 0.0) for c in r["clamps"])
        print(f"{r['preset']:7s} {r['n_elements']:7d} {r['h_um']:7.3f} {r['area_um2']:10.1f}"
              f" {_fmt(r.get('P_iso_kPa'), '10.4f')} {_fmt(r.get('t_isometric_s'), '8.1f')} {tc:10.1f}"
              f" {_fmt(r.get('t_total_s'), '9.1f')} {_fmt(r.get('peak_rss_mib'), '8.0f')}"
              + ("" if r.get("complete") else "  (incomplete)"))
        if "area_by_type_um2" in r:
            print("        area by type: " + ", ".join(f"{k} {v:.1f} um^2 ({100 * r['area_fraction_by_type'][k]:.2f} %)"
                                                  for k, v in r["area_by_type_um2"].items()))
    iso = conv["isometric"]
    presets = [r["preset"] for r in sorted(lv, key=lambda r: -r["h_um"])]
    print(f"--- {title}: convergence (V in L0/s, window {sec['window_s'][0]:g}-{sec['window_s'][1]:g} s after release;"
          f" three finest levels) ---")
    head = f"{'p':>5s} " + " ".join(f"{p:>9s}" for p in presets) + \
        f" {'order':>6s} {'V_ext':>9s} {'GCI_fine':>8s} {'e_ext21':>8s} {'src-ext':>8s} {'flag':>4s} status"
    print("flag: ! |source - V_ext| > 0.5 % of V_ext, ? no extrapolated value; * observed order outside [0.5, 4]"
          " (formal order of hex8: 2): not in the asymptotic range, the extrapolation is unreliable")
    print(head)

    def row(label, d, fmt=".5f"):
        vals = " ".join(f"{_fmt(d['by_level'].get(p), '9' + fmt)}" for p in presets)
        flag = {True: "!", False: "", None: "?"}[d["flag_source_gt_0p5pct"]] if "flag_source_gt_0p5pct" in d else ""
        if d.get("order_in_0.5_4") is False:
            flag += "*"
        print(f"{label:>5s} {vals} {_fmt(d.get('order'), '6.2f')} {_fmt(d.get('f_extrapolated'), '9' + fmt)}"
              f" {_fmt(100 * d['gci_fine'] if 'gci_fine' in d else None, '7.3f')}%"
              f" {_fmt(100 * d['rel_error_extrapolated'] if 'rel_error_extrapolated' in d else None, '7.3f')}%"
              f" {_fmt(100 * d['source_dev_from_extrapolated'] if 'source_dev_from_extrapolated' in d else None, '+7.3f')}%"
              f" {flag:>4s} {d.get('status', '')}")

    row("Piso", iso, ".4f")
    for d in conv["loads"]:
        row(f"{d['p']:.2f}", d)
    print(f"--- {title}: V / V_1d(matrix, this level's area fractions) ---")
    print(head)
    for d in conv["loads"]:
        row(f"{d['p']:.2f}", d["V_over_V1d"], ".5f")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--what", nargs="+", default=["fibre", "bundle"], choices=["fibre", "bundle"])
    ap.add_argument("--presets", nargs="+", default=["coarse", "medium", "source", "fine"])
    ap.add_argument("--types", nargs="+", default=["fast", "slow"], help="fibre types")
    ap.add_argument("--loads-fibre", nargs="+", type=float, default=list(FIBRE_LOADS))
    ap.add_argument("--loads-bundle", nargs="+", type=float, default=list(BUNDLE_LOADS))
    ap.add_argument("--duration", type=float, default=0.05, help="load-clamp duration, s")
    ap.add_argument("--window", nargs=2, type=float, default=[0.02, 0.05], metavar=("T_A", "T_B"),
                    help="velocity window after the release, s")
    ap.add_argument("--diameter-um", type=float, default=80.0)
    ap.add_argument("--fibre-mesh", nargs="+", default=[], metavar="NAME=NC,NR,NA[,G]",
                    help="extra fibre levels: cylinder_mesh n_core, n_ring, n_axial[, axial_grading]")
    ap.add_argument("--bundle-mesh", nargs="+", default=[], metavar="NAME=PIXEL,NA[,G]",
                    help="extra bundle levels: bundle_mesh mesh_pixel_um, n_axial[, axial_grading]")
    ap.add_argument("--volumetric", default="mean_dilatation", choices=["mean_dilatation", "full_integration"],
                    help="element formulation (fullfem.fe.problem.Problem volumetric)")
    ap.add_argument("--resume", action="store_true",
                    help="reuse completed levels of the sections being run (same loads, duration, window)")
    ap.add_argument("--out", default=str(HERE / "out" / "mesh_convergence.json"))
    a = ap.parse_args(argv)
    if a.window[1] > a.duration + 1e-12 or a.window[0] >= a.window[1]:
        ap.error(f"--window {a.window} must lie within the clamp duration {a.duration} s")

    from fullfem.specimen.bundle import bundle_specimen, bundle_surrogate
    from fullfem.mesh.bundle import BUNDLE_PRESETS
    from fullfem.mesh.cylinder import CYLINDER_PRESETS
    from fullfem.fe.material import DEFAULT_FIBRE_STRETCH
    from fullfem.specimen.protocols import fibre_specimen
    from surrogate import load_parameter_set
    from surrogate.bundle import HillBundle

    ps = load_parameter_set()
    out_path = Path(a.out)
    old = json.loads(out_path.read_text()) if out_path.is_file() else {}
    doc = {"benchmark": "mesh_convergence", "python": platform.python_version(),
           "configuration": {"fibre_stretch": DEFAULT_FIBRE_STRETCH, "grips": "clamped", "linear_solver": "auto",
                             "volumetric": a.volumetric},
           "velocity": "window_velocity: least-squares slope of length_L0 over t in [t_a, t_b] after the release",
           "fibre": old.get("fibre"), "bundle": old.get("bundle")}

    def save():
        out_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = out_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(doc, indent=2))
        tmp.replace(out_path)

    def section(levels, loads, extra=None):
        return {"loads": list(loads), "duration_s": a.duration, "window_s": list(a.window), **(extra or {}),
                "levels": levels, "convergence": analyse(levels)}

    def reusable(old_sec, loads, meshes):
        """Levels of the old file with the same settings: preset -> record (complete or not)."""
        if not (a.resume and old_sec):
            return {}
        return {r["preset"]: r for r in old_sec.get("levels", [])
                if r.get("loads") == list(loads) and r.get("duration_s") == a.duration
                and r.get("window_s") == list(a.window) and r["preset"] in meshes
                and r.get("mesh_kw", meshes[r["preset"]]) == meshes[r["preset"]]}

    def custom(specs, keys, conv, what):
        """NAME=V1,V2,...[,GRADING] -> {name: mesh keywords} (the grading defaults to uniform)."""
        out = {}
        for spec in specs:
            name, _, vals = spec.partition("=")
            vals = vals.split(",")
            try:
                grading = float(vals.pop()) if len(vals) == len(keys) + 1 else 1.0
                v = [c(x) for c, x in zip(conv, vals, strict=True)]
            except ValueError:
                ap.error(f"{what} {spec!r}: expected NAME={','.join(k.upper() for k in keys)}[,GRADING]")
            out[name] = {**dict(zip(keys, v)), "axial_grading": grading}
        return out

    for what, known in (("fibre", CYLINDER_PRESETS), ("bundle", BUNDLE_PRESETS)):
        bad = [p for p in a.presets if p not in known]
        if what in a.what and bad:
            ap.error(f"unknown {what} preset(s) {bad}; known: {sorted(known)}")
    fibre_meshes = {**{p: CYLINDER_PRESETS[p] for p in a.presets if p in CYLINDER_PRESETS},
                    **custom(a.fibre_mesh, ("n_core", "n_ring", "n_axial"), (int, int, int), "--fibre-mesh")}
    bundle_meshes = {**{p: BUNDLE_PRESETS[p] for p in a.presets if p in BUNDLE_PRESETS},
                     **custom(a.bundle_mesh, ("mesh_pixel_um", "n_axial"), (float, int), "--bundle-mesh")}

    def run_system(sec, title, build, one_d, loads, old_sec, meshes, sec_extra=None, extra=None):
        """Run the levels into ``sec`` (a dict already placed in ``doc``, updated in place)."""
        keep = reusable(old_sec, loads, meshes)
        levels = []
        sec.clear()
        sec.update(section(levels, loads, sec_extra))
        for preset in meshes:
            if preset in keep and keep[preset].get("complete"):
                print(f"{title} {preset}: reused from {out_path}", flush=True)
                levels.append(keep[preset])
                continue
            print(f"{title} {preset}:", flush=True)
            levels.append(None)

            def cb(rec):
                levels[-1] = rec
                sec.update(section(levels_done(), loads, sec_extra))
                save()

            def levels_done():
                return [r for r in levels if r is not None]

            done = {c["p"]: c for c in keep.get(preset, {}).get("clamps", []) if "V_L0_per_s" in c}
            rec = run_level(build, one_d, preset, loads, a.duration, a.window, cb,
                            lambda sp, m=meshes[preset]: {"mesh_kw": dict(m), **(extra(sp) if extra else {})},
                            done)
            print(f"{title} {preset}: {rec['n_elements']} elements, h {rec['h_um']:.3f} um, area"
                  f" {rec['area_um2']:.1f} um^2, P_iso {rec['P_iso_kPa']:.4f} kPa, {rec['t_total_s']:.1f} s,"
                  f" peak RSS {rec['peak_rss_mib']:.0f} MiB", flush=True)
        sec.update(section([r for r in levels if r is not None], loads, sec_extra))
        save()
        print_tables(title, sec)

    t_start = time.perf_counter()
    if "fibre" in a.what:
        fib = dict(doc["fibre"] or {})             # types not run now are kept
        doc["fibre"] = fib
        for typ in a.types:
            f = ps[typ]
            area_exact = math.pi * a.diameter_um ** 2 / 4

            def build(preset, f=f):
                if preset in CYLINDER_PRESETS:
                    return fibre_specimen(f, diameter_um=a.diameter_um, preset=preset, volumetric=a.volumetric)
                return fibre_specimen(f, diameter_um=a.diameter_um, preset="source", volumetric=a.volumetric,
                                      **fibre_meshes[preset])

            def one_d(sp, f=f):
                return HillBundle([f], [1.0]).with_matrix(ps.matrix)

            old_sec = (old.get("fibre") or {}).get(typ)
            sec_extra = {"type": typ, "diameter_um": a.diameter_um, "area_circle_um2": area_exact}
            fib[typ] = {}
            run_system(fib[typ], f"fibre {typ} d={a.diameter_um:g} um", build, one_d, a.loads_fibre,
                       old_sec, fibre_meshes, sec_extra)
    if "bundle" in a.what:
        def build_b(preset):
            if preset in BUNDLE_PRESETS:
                return bundle_specimen(preset=preset, volumetric=a.volumetric)
            return bundle_specimen(preset="source", volumetric=a.volumetric, **bundle_meshes[preset])

        def one_d_b(sp):
            return bundle_surrogate(sp, per="type").with_matrix(ps.matrix)

        def extra_b(sp):
            s = sp.summary()
            by = {t: float(s.loc[s.fibre_type == t, "area_um2"].sum()) for t in sp.type_names}
            img = {t: float(s.loc[s.fibre_type == t, "section_area_um2"].sum()) for t in sp.type_names}
            return {"area_by_type_um2": by, "area_fraction_by_type": sp.area_fraction_by_type(),
                    "section_image_area_by_type_um2": img,
                    "mesh_pixel_um": sp.bundle_mesh.mesh_pixel_um, "n_axial": sp.bundle_mesh.n_axial,
                    "axial_grading": sp.bundle_mesh.axial_grading}

        doc["bundle"] = {}
        run_system(doc["bundle"], "bundle", build_b, one_d_b, a.loads_bundle, old.get("bundle"), bundle_meshes,
                   extra=extra_b)
    doc["t_wall_total_s"] = time.perf_counter() - t_start
    save()
    print(f"\nwritten to {out_path}")


if __name__ == "__main__":
    main()
