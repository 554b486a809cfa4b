"""The run figures (workflows.figures) on small synthetic inputs: each figure writes a
non-trivial PNG without warnings, and a failing figure never sinks all_figures."""
import io
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from workflows import figures

pytestmark = pytest.mark.filterwarnings("error")

LEVELS = ("fibre_fast", "fibre_slow", "bundle")
HILL = {"fibre_fast": (145.0, 0.83, 8.0), "fibre_slow": (130.0, 0.34, 14.4), "bundle": (137.0, 0.52, 8.3)}
LOADS = (0.1, 0.4, 0.7)


def _hill_V(p, Vmax, kc):
    """Hill velocity at load fraction p (a = P0/kc form)."""
    return Vmax * (1 - p) / (1 + kc * p)


def _fv_rows(level, model, scale=1.0, t0=0.02):
    P0, Vmax, kc = HILL[level]
    return [{"level": level, "model": model, "load_fraction": p, "stress_kPa": p * P0,
             "velocity_L0_per_s": scale * _hill_V(p, Vmax, kc), "window_start_s": t0 + 0.002 * i,
             "window_end_s": 0.05} for i, p in enumerate(LOADS)]


def _trace(p, V, ids=()):
    t = np.linspace(0.0, 0.05, 26)
    df = pd.DataFrame({"time_s": t, "length_L0": 1 - 0.05 * (1 - p) - V * t, "stress_kPa": 137 * p})
    for i in ids:
        df[f"stress_kPa[{i}]"] = 137 * p * (1.1 if i % 2 else 0.9)
    return df


@pytest.fixture(scope="module")
def inputs():
    from homogenize import fit_hill
    rows = [r for lev in LEVELS for m, s in (("fe", 1.0), ("surrogate", 1.01)) for r in _fv_rows(lev, m, s)]
    fv = pd.DataFrame(rows)
    fits, traces, P_iso = {}, {}, {}
    for lev in LEVELS:
        for m in ("fe", "surrogate"):
            sel = fv[(fv.level == lev) & (fv.model == m)]
            fits[(lev, m)] = fit_hill(np.r_[0.0, sel.velocity_L0_per_s], np.r_[HILL[lev][0], sel.stress_kPa],
                                      space="stress")
            ids = (1, 2, 3, 4) if (lev, m) == ("bundle", "fe") else ()
            traces[(lev, m)] = [(p, _trace(p, v, ids)) for p, v in zip(sel.load_fraction, sel.velocity_L0_per_s)]
            P_iso[(lev, m)] = HILL[lev][0]
    models = {lev: None for lev in LEVELS}
    models["bundle"] = SimpleNamespace(names=("fast", "slow"), phi=np.array([0.48, 0.52]),
                                        ecm_area_fraction=0.0)
    sl = pd.DataFrame({"level": ["fibre_fast"] * 2, "model": ["fe"] * 2, "dL_fraction": [0.09, 0.11],
                       "recovery_time_s": [0.01, 0.02]})
    slack_fit = [{"level": "fibre_fast", "model": "fe", "V0_L0_per_s": 2.0, "SE_extension_L0": 0.07}]
    ws = pd.DataFrame([{"model": m, "window": f"{a}-{b} ms", "window_start_s": a / 1e3, "window_end_s": b / 1e3,
                        "kc": 8 + k, "kc_se": 0.1, "Vmax_L0_per_s": 0.52, "Vmax_L0_per_s_se": 0.01}
                       for m in ("fe", "surrogate") for k, (a, b) in enumerate(((20, 50), (50, 100)))])
    ref = {lev: "fe" for lev in LEVELS}
    return fv, fits, traces, sl, slack_fit, models, ref, P_iso, ws


@pytest.fixture(scope="module")
def section():
    from fullfem.mesh.section import load_section
    lab = np.zeros((24, 24), dtype=int)
    lab[2:12, 2:12], lab[2:12, 12:22], lab[12:22, 2:12], lab[12:22, 12:22] = 1, 2, 3, 4
    table = io.StringIO("fibre_id,fibre_type\n1,fast\n2,slow\n3,slow\n4,fast\n")
    return load_section(lab, table, pixel_size_um=5.0)


def _ok(path):
    assert path.is_file() and path.stat().st_size > 1000, path


def test_each_figure_writes_a_png(tmp_path, inputs, section):
    fv, fits, traces, sl, slack_fit, models, ref, P_iso, ws = inputs
    _ok(figures.force_velocity(tmp_path / "fv.png", fv, fits, models, ref, P_iso))
    _ok(figures.power_velocity(tmp_path / "pv.png", fv, fits, models, ref))
    _ok(figures.load_clamp_traces(tmp_path / "lc.png", traces, list(LEVELS), fv, ref))
    _ok(figures.bundle_stress_map(tmp_path / "map.png", traces, fv, section))
    _ok(figures.slack(tmp_path / "slack.png", sl, slack_fit))
    _ok(figures.window_study(tmp_path / "ws.png", ws))


def test_all_figures(tmp_path, inputs, section):
    fv, fits, traces, sl, slack_fit, models, ref, P_iso, ws = inputs
    out = figures.all_figures(tmp_path, fv, fits, traces, sl, slack_fit, models, ref, P_iso, ws, section=section)
    names = {p.name for p in out}
    assert names == {"load_clamp_traces.png", "force_velocity.png", "power_velocity.png", "slack_test.png",
                     "window_study.png", "bundle_stress_map.png"}
    for p in out:
        _ok(p)
    # without a section: no stress map, the rest as before
    out = figures.all_figures(tmp_path / "b", fv, fits, traces, sl, slack_fit, models, ref, P_iso, ws)
    assert "bundle_stress_map.png" not in {p.name for p in out} and len(out) == 5


def test_without_fe_and_surrogate(tmp_path, inputs):
    """--no-fe runs: the multi-Hill model is the reference, no surrogate, no windows."""
    fv, fits, traces, sl, slack_fit, models, ref, P_iso, ws = inputs
    fv2 = fv[fv.model == "fe"].assign(model="multi_hill").drop(columns=["window_start_s", "window_end_s"])
    fits2 = {(lev, "multi_hill"): f for (lev, m), f in fits.items() if m == "fe"}
    tr2 = {(lev, "multi_hill"): t for (lev, m), t in traces.items() if m == "fe"}
    P2 = {(lev, "multi_hill"): v for (lev, m), v in P_iso.items() if m == "fe"}
    ref2 = {lev: "multi_hill" for lev in LEVELS}
    out = figures.all_figures(tmp_path, fv2, fits2, tr2, pd.DataFrame(), [], models, ref2, P2, None)
    assert {p.name for p in out} == {"load_clamp_traces.png", "force_velocity.png", "power_velocity.png"}
    for p in out:
        _ok(p)


def test_a_failing_figure_is_logged_not_raised(tmp_path, inputs, caplog):
    fv, fits, traces, sl, slack_fit, models, ref, P_iso, ws = inputs
    broken = {k: [(p, df.drop(columns="length_L0")) for p, df in v] for k, v in traces.items()}
    out = figures.all_figures(tmp_path, fv, fits, broken, sl, slack_fit, models, ref, P_iso, ws)
    assert "load_clamp_traces.png" not in {p.name for p in out} and len(out) == 4
    assert "figure load_clamp_traces.png failed" in caplog.text
