"""A run's ``results/surrogate_bundle.toml`` without the FE, for the tests (seconds)."""
from pathlib import Path

import pandas as pd

from surrogate import load_parameter_set
from surrogate.params import DATA_DIR

PS = load_parameter_set()
#: the synthetic section's fibre areas (um^2), fast and slow, as examples/hanging_mass.py
AREAS_UM2 = {"fast": 12752.3, "slow": 13765.0}


def write_quick_run_files(out: Path, ecm_area_fraction: float = 0.0, ecm_shear_factor: float = 1.0) -> Path:
    """``out/surrogate_bundle.toml`` as the pipeline writes it (workflows.analysis.export_surrogate),
    without the FE: the input fibre types at the synthetic section's area fractions, calibrated with
    the shipped quick run's chosen bundle factors (data/reference/calibration.csv); optionally
    beside an ECM (a section with ``gaps = "ecm"``; ``area_um2`` then the total area)."""
    from homogenize.calibrate import CalibrationResult, calibrated_model
    from surrogate.bundle import HillBundle
    from workflows.analysis import export_surrogate
    cal = pd.read_csv(DATA_DIR / "reference" / "calibration.csv")
    chosen = cal[(cal.level == "bundle") & (cal.chosen == 1)]
    total = sum(AREAS_UM2.values())
    base = HillBundle.from_types(PS, {t: a / total for t, a in AREAS_UM2.items()},
                                 area_um2=total / (1.0 - ecm_area_fraction), ecm_area_fraction=ecm_area_fraction,
                                 ecm_shear_factor=ecm_shear_factor).with_matrix(PS.matrix)
    names = tuple(chosen.parameter)
    assert names == ("vmax_scale[fast]", "vmax_scale[slow]")
    values = tuple(chosen.value)
    cb = CalibrationResult("vmax", names, values, tuple(chosen.stderr), calibrated_model(base, "vmax", values),
                           loads=(), velocity_errors={}, rms_rel=float(chosen.rms_rel.iloc[0]), bic=0.0, aic=0.0,
                           n_points=0, nfev=0, success=True)

    class Cfg:
        preset = "quick"
    out.mkdir(parents=True, exist_ok=True)
    return export_surrogate(Cfg, PS, base, None, None, out, {"bundle": cb})[1]
