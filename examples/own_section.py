"""Your own segmented section, from Python: read, clean, type, crop and mesh it.

The shipped example segmentation (``data/segmented_example_cp_masks.png``, Cellpose-style masks
with 1-3 px boundary lines, 0.93 um pixels, border fibres, a speck and a hole; and its MHC I
stain ``data/segmented_example_mhc1.png``) stands for your own files. Run::

    python examples/own_section.py [--n-fibres 19] [--out DIR]

It prints what the cleaning did (the rows of ``section_report.csv``), the stain's typing, the
extracellular matrix's share, and the coarse bundle mesh of the N whole fibres nearest the
section's centre, and writes ``DIR/section_report.csv`` and ``DIR/fibre_table.csv`` (default
``results/examples/own_section`` in the working folder). The same from the command line: ``python -m workflows.pipeline --config
data/studies/segmented_example.toml``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from fullfem.mesh.bundle import bundle_mesh
from fullfem.mesh.region import mesh_pixel_um, pick_fibres
from fullfem.mesh.section import load_section
from fullfem.mesh.section_stain import write_fibre_table
from surrogate.params import DATA_DIR


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n-fibres", type=int, default=19, help="whole fibres to mesh (default 19)")
    ap.add_argument("--out", default=str(Path("results") / "examples" / "own_section"))
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)

    section = load_section(DATA_DIR / "segmented_example_cp_masks.png", pixel_size_um=0.93,
                           stain=DATA_DIR / "segmented_example_mhc1.png",       # no table: typed by the stain
                           gaps="ecm", border_fibres="drop", min_fibre_area_um2=20.0)
    report = pd.DataFrame(list(section.report))
    report.to_csv(out / "section_report.csv", index=False)
    write_fibre_table(section, out / "fibre_table.csv")
    print(f"{section.n_fibres} fibres kept; {len(report)} dropped or changed:")
    print(report.groupby(["action", "reason"]).size().to_string())
    print(f"stain threshold {section.stain_threshold:.1f}: "
          + ", ".join(f"{len(section.ids_of_type(t))} {t}" for t in section.types))
    print(f"ECM {100 * section.ecm_area_fraction:.1f} % of the bundle's {section.bundle_area_um2:.0f} um^2")

    region = pick_fibres(section, a.n_fibres)             # compact, around the centre of the fibres
    px = mesh_pixel_um(region, 0.234)                     # 0.234 median fibre diameters per mesh pixel
    mesh = bundle_mesh(region, mesh_pixel_um=px, n_axial=4, length_um=500.0)
    print(f"{region.n_fibres} fibres around the centre: ECM {100 * region.ecm_area_fraction:.1f} % of their "
          f"{region.bundle_area_um2:.0f} um^2; mesh pixel {px:.2f} um, {len(mesh.hexes)} hexahedra (mixture elements "
          f"where fibre and ECM share one), ECM {100 * mesh.ecm_area_fraction:.1f} % of the mesh's area")
    return 0


if __name__ == "__main__":
    sys.exit(main())
