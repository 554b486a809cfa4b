"""The README's use cases as scripts (examples/), run on quick settings."""
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from surrogate.musculoskeletal.composition import SHIPPED_MODELS

ROOT = Path(__file__).resolve().parents[2]
GAIT_MODEL = SHIPPED_MODELS["gait10dof18musc"]


def _example(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def test_surrogate_from_results(tmp_path, capsys):
    from quick_bundle_file import write_quick_run_files
    from surrogate.export import load_bundle_model
    f = write_quick_run_files(tmp_path / "results")
    mod = _example("surrogate_from_results")
    assert mod.main([str(f), "--load", "0.3"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 3 and all("L0/s" in line for line in out)
    V = mod.clamp_velocities(f, 0.3)
    assert V[0] > V[1] > V[2] > 0                      # more slow fibres, slower
    # at the bundle's own composition it is the calibrated bundle's load clamp over the same window
    hb = load_bundle_model(f).multi_hill
    s = float(hb.phi[[u.name for u in hb.units].index("slow")])
    d = hb.load_clamp(0.3, duration_s=0.05, dt_s=1e-4)
    t, x = d["time_s"].to_numpy(), d["length_L0"].to_numpy()
    V_ref = (x[abs(t - 0.02).argmin()] - x[abs(t - 0.05).argmin()]) / 0.03
    assert mod.clamp_velocities(f, 0.3, slow=(s,))[0] == pytest.approx(V_ref, rel=1e-6)


def test_own_section(tmp_path, capsys):
    assert _example("own_section").main(["--n-fibres", "7", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "31 fibres kept" in out and "7 fibres around the centre" in out
    rep = pd.read_csv(tmp_path / "section_report.csv")
    assert (rep.action == "dropped").sum() >= 28 and (rep.action == "changed").any()
    table = pd.read_csv(tmp_path / "fibre_table.csv", comment="#")
    assert len(table) == 31 and set(table.fibre_type) == {"fast", "slow"}


@pytest.mark.skipif(importlib.util.find_spec("opensim") is None, reason="opensim is not installed")
def test_fibre_typed_model(tmp_path, capsys):
    assert _example("fibre_typed_model").main(["--out", str(tmp_path)]) == 0
    assert "16 muscles fibre-typed" in capsys.readouterr().out
    ch = pd.read_csv(tmp_path / "changes.csv")
    typed = (tmp_path / "gait10dof18musc_fibre_typed.osim").read_text()
    assert "Ajay Seth" in typed and "Fibre-typed by fibre-fem-hill" in typed      # credits kept, a line added
    v = ch[ch.property == "max_contraction_velocity"]
    assert len(v) == 16 and (v.old.astype(float) == 10.0).all()
    # at 37 C the intrinsic top speed falls with the slow fraction, muscle by muscle
    v = v.assign(new=v.new.astype(float)).drop_duplicates("slow_area_fraction").sort_values("slow_area_fraction")
    assert len(v) >= 5 and (np.diff(v.new.to_numpy()) < 0).all()
