"""Reference tables of the quick configuration, kept in ``data/reference/``.

Refresh (after a deliberate change of results)::

    python -m workflows.reference --refresh

Check a run against them (what the test suite does)::

    python -m workflows.reference --check [RUN_DIR]

Without RUN_DIR the quick preset is run serially into a temporary folder first.
Tolerances (:data:`TOLERANCES`, each with its reason): 1e-6 relative on every number
by default, 1e-4 on standard errors and fit-quality figures, which amplify small
changes of the data, 1e-5 and an absolute floor on the cross-validation differences
(cancellation) and on threshold-crossing times. The numbers are deterministic on one
machine (serial scatter; the reused-LU solver decides by iteration counts, not time).
Across machines they can differ by floating-point contraction; where that flips a
discrete decision (a Newton iteration count that sets the next time step, the first
settled sample of a velocity window), a light-load velocity can move by up to ~1e-3
(measured: the quick run with an exact direct solve at every Newton iteration instead
of the reused LU moved the bundle's V at p = 0.1 and 0.25 by 1.4e-3, its fitted Vmax by
1.8e-3, and nothing else by more than 1e-7). Compare across machines with rtol ~2e-3.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from homogenize.comparison import compare_tables

REFERENCE_DIR = Path(__file__).resolve().parent.parent / "data" / "reference"
# The musculoskeletal tables are left out: what they hold depends on whether OpenSim / MuJoCo
# are installed (the check table, and the Millard2012 rows, which are fitted through OpenSim)
TABLES = ("hill_params", "fv_points", "crossval", "slack", "slack_fit", "calibration", "bundle_window_study",
          "fit_sensitivity", "intrinsic_points", "intrinsic_params")
TOLERANCES = {
    # primary results: the FE states are converged to a relative residual of 1e-8, and a
    # change of the solution path (linear solver, isometric step sequence) moves them by
    # ~1e-8 relative; one that changes where Newton stops (the modified-Newton iteration on
    # the last step's tangent, fullfem.fe.problem.Problem reuse_tangent, which ends steps just
    # below the tolerance instead of far below it) moved the quick run's FE velocities by up to
    # 3.4e-7, its Hill fits (Vmax, k_c) by 7e-7, the heavy-load subsets' fits by 3.5e-6 and the
    # ill-conditioned held-out calibration factors (k_c of the slow units) by 1.4e-5: such a
    # change is deliberate and refreshes the tables
    "*": (1e-6, 1e-12),
    "*_se": (1e-4, 1e-12), "*_se_L0_per_s": (1e-4, 1e-12),
    # fit quality: sums of squared residuals that are ~1e-3 of the data, so a 1e-8 relative
    # change of the data moves them by ~1e-5 relative
    "chi_square": (1e-4, 1e-12), "redchi": (1e-4, 1e-12), "rmse": (1e-4, 1e-12),
    "stress_rel_std": (1.0, 1e-6), "drift_rel": (1e-3, 1e-9), "residual_std_L0": (1e-3, 1e-9),
    "r_squared": (1e-6, 1e-9),
    # differences of two values that agree to ~1e-3: cancellation, so 1e-5 and a floor
    "abs_error": (1e-5, 1e-8), "rel_error": (1e-5, 1e-7),
    # threshold-crossing times, interpolated between time samples
    "recovery_time_s": (1e-5, 1e-12), "t_recovered_s": (1e-5, 1e-12),
    # calibration: factors from a least-squares fit (converged to xtol 1e-10); their standard
    # errors and the fit's error figures are small differences, as fit quality above
    "stderr": (1e-4, 1e-12), "rms_rel": (1e-4, 1e-12), "bic": (1e-4, 1e-9),
    # the largest training / held-out velocity errors (~1e-3): the held-out vmax+kc fits of the
    # quick bundle are poorly conditioned (slow units' k_c factor 1.0012), so a 1e-8 change
    # of the FE data (the CE update starting from another guess) moved them by 6e-7 and the
    # held-out error by 2.8e-7 absolute; an absolute floor of 1e-6 (0.0001 % of the velocity)
    "max_abs_train_error": (1e-4, 1e-6), "max_abs_cv_error": (1e-4, 1e-6),
}


def _tolerances(columns) -> dict:
    """Expand the wildcard suffix rules of TOLERANCES to the columns present."""
    out = {"*": TOLERANCES["*"]}
    for c in columns:
        for sel, tol in TOLERANCES.items():
            if sel.startswith("*") and sel != "*" and c.endswith(sel[1:]) or sel == c:
                out[c] = tol
    return out


def run_quick(out_dir: Path) -> None:
    """Run the quick preset serially into out_dir (raises on failure)."""
    cmd = [sys.executable, "-m", "workflows.pipeline", "--out", str(out_dir), "--workers", "0",
           "--no-progress", "-q"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"quick pipeline failed ({res.returncode}):\n{res.stdout}\n{res.stderr}")


def check(run_dir: Path, reference_dir: Path = REFERENCE_DIR):
    """Compare a run folder's tables with the reference; returns the ComparisonResult."""
    import pandas as pd
    cols = set()
    for t in TABLES:
        cols |= set(pd.read_csv(reference_dir / f"{t}.csv", nrows=1).columns)
    return compare_tables(run_dir, reference_dir, tolerances=_tolerances(cols), tables=TABLES)


def refresh(reference_dir: Path = REFERENCE_DIR) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        run_quick(Path(tmp))
        reference_dir.mkdir(parents=True, exist_ok=True)
        for t in TABLES:
            shutil.copyfile(Path(tmp) / f"{t}.csv", reference_dir / f"{t}.csv")
        for extra in ("tables_schema.md", "tables_schema.json"):
            if (Path(tmp) / extra).is_file():
                shutil.copyfile(Path(tmp) / extra, reference_dir / extra)
    print(f"reference tables written to {reference_dir}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m workflows.reference", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--refresh", action="store_true", help="rerun the quick preset and overwrite data/reference")
    g.add_argument("--check", nargs="?", const="", metavar="RUN_DIR",
                   help="compare RUN_DIR (default: a fresh quick run) with data/reference")
    a = ap.parse_args(argv)
    if a.refresh:
        refresh()
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(a.check) if a.check else Path(tmp)
        if not a.check:
            run_quick(run_dir)
        res = check(run_dir)
    print(res.format_text())
    return 0 if res.ok else 1


if __name__ == "__main__":
    sys.exit(main())
