"""A fibre-typed copy of a whole OpenSim model: each muscle's top speed and force-velocity shape
from its fibre-type composition and the temperature.

The gait model shipped in ``data/models/`` (18 Millard2012EquilibriumMuscle muscles; Ajay Seth,
CC BY 3.0, its credits kept and one line added) and the shipped composition table
``data/muscle_composition.csv`` (published type I fibre proportions, each with its source) stand
for your own model and table. Run::

    python examples/fibre_typed_model.py [MODEL.osim] [--temperature 37] [--out DIR]

It writes ``DIR/<model>_fibre_typed.osim`` and ``DIR/changes.csv`` (default
``results/examples/fibre_typed`` in the working folder) and prints, per changed muscle, the slow area fraction it was
given and its max contraction velocity before and after. The same from the command line:
``python -m workflows.musculoskeletal MODEL.osim``. The Millard2012 force-velocity curve is
fitted through OpenSim's own curve object, so this needs ``opensim`` (the test extra).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from surrogate.musculoskeletal.composition import SHIPPED_MODELS
from surrogate.musculoskeletal.fibre_typing import fibre_type_model

ROOT = Path(__file__).resolve().parents[1]
GAIT_MODEL = SHIPPED_MODELS["gait10dof18musc"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model", nargs="?", default=str(GAIT_MODEL), help="OpenSim model (default: the gait model)")
    ap.add_argument("--temperature", type=float, default=37.0, help="muscle temperature, C")
    ap.add_argument("--out", default=str(Path("results") / "examples" / "fibre_typed"))
    a = ap.parse_args(argv)
    typed = fibre_type_model(a.model, None, a.temperature, out_dir=a.out)
    ch = typed.changes
    v = ch[ch["property"] == "max_contraction_velocity"]
    print(f"wrote {typed.path}: {len(typed.changed_muscles)} muscles fibre-typed, "
          f"{len(typed.unchanged_muscles)} unchanged")
    for _, r in v.iterrows():
        print(f"  {r.muscle:14s} slow area {r.slow_area_fraction:.2f}: max contraction velocity "
              f"{float(r.old):.2f} -> {float(r.new):.2f} optimal fibre lengths/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
