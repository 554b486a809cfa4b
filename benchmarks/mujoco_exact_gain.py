"""Cost per MuJoCo step of the exact force-velocity route against plain MuJoCo muscles.

The exact route (:mod:`surrogate.musculoskeletal.mujoco_fv`) gives each typed muscle a user gain
that is the intrinsic hyperbola, evaluated by a Python callback (``mujoco.set_mjcb_act_gain``)
once per muscle and step; the fitted route keeps MuJoCo's own muscle gain with a fitted ``vmax``.
This script types one model both ways (``--muscles`` muscle actuators on a two-joint leg, all
soleus at 37 C; default 80, MyoLeg's count), steps each ``--steps`` times with every control at
0.5, and reports the median wall time per step over ``--repeats`` alternating runs, and the extra
cost per muscle and step.

Run: ``python benchmarks/mujoco_exact_gain.py [--muscles 80] [--steps 2000] [--repeats 5]
[--out FILE]`` (default ``benchmarks/out/mujoco_exact_gain.json``).
"""
from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def model_text(n: int) -> str:
    acts = "\n".join(f'    <muscle name="soleus{i}_r" joint="{"hip" if i % 2 else "knee"}" force="500"/>'
                     for i in range(n))
    return f"""<mujoco model="bench_leg">
  <option timestep="0.001"/>
  <worldbody><body name="thigh" pos="0 0 1"><joint name="hip" type="hinge" axis="0 1 0" range="-1 1"/>
    <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.05" mass="6"/>
    <body name="shank" pos="0 0 -0.42"><joint name="knee" type="hinge" axis="0 1 0" range="-2 0"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.04" mass="3"/></body></body></worldbody>
  <actuator>
{acts}
  </actuator>
</mujoco>
"""


def time_steps(path: Path, steps: int, exact: bool) -> float:
    import mujoco
    from surrogate.musculoskeletal.mujoco_fv import install_exact_gain, uninstall_exact_gain
    m = mujoco.MjModel.from_xml_path(str(path))
    if exact:
        install_exact_gain()
    try:
        d = mujoco.MjData(m)
        d.ctrl[:] = 0.5
        mujoco.mj_step(m, d)
        t0 = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(m, d)
        return (time.perf_counter() - t0) / steps
    finally:
        if exact:
            uninstall_exact_gain()


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--muscles", type=int, default=80)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "out" / "mujoco_exact_gain.json"))
    a = ap.parse_args(argv)
    from surrogate.musculoskeletal.fibre_typing import fibre_type_mujoco
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        src = Path(tmp) / "bench_leg.xml"
        src.write_text(model_text(a.muscles))
        fitted = fibre_type_mujoco(src, None, 37.0, out_dir=Path(tmp) / "fitted").path
        exact = fibre_type_mujoco(src, None, 37.0, out_dir=Path(tmp) / "exact", exact_fv=True).path
        runs = {"fitted": [], "exact": []}
        for _ in range(a.repeats):                      # alternating, so drift hits both alike
            runs["fitted"].append(time_steps(fitted, a.steps, False))
            runs["exact"].append(time_steps(exact, a.steps, True))
    med = {k: statistics.median(v) for k, v in runs.items()}
    extra = (med["exact"] - med["fitted"]) / a.muscles
    print(f"{a.muscles} muscles, {a.steps} steps, medians of {a.repeats} alternating runs:")
    print(f"  plain MuJoCo muscles (fitted vmax): {1e6 * med['fitted']:.1f} us per step")
    print(f"  exact route (user gain, Python callback): {1e6 * med['exact']:.1f} us per step "
          f"({med['exact'] / med['fitted']:.1f}x), {1e6 * extra:.2f} us more per muscle and step")
    out = {"muscles": a.muscles, "steps": a.steps, "repeats": a.repeats,
           "s_per_step": med, "runs_s_per_step": runs, "extra_s_per_muscle_step": extra,
           "ratio": med["exact"] / med["fitted"], "note": "medians of alternating runs; machine shared"}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
