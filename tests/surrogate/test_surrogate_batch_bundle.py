"""MuscleBatch is the calibrated surrogate: built from a run's surrogate_bundle.toml it carries
the matrix and reproduces the bundle's load clamps, isovelocity stresses and steady curves."""
import doctest
import re
from pathlib import Path

import numpy as np
import pytest
from quick_bundle_file import write_quick_run_files

from surrogate import hill, load_parameter_set
from surrogate.batch import MuscleBatch
from surrogate.export import load_bundle_model
from surrogate.matrix1d import matrix_uniaxial
from surrogate.musculoskeletal import FitGrid, surrogate_steady_stress
from surrogate.params import ParameterError

ROOT = Path(__file__).resolve().parents[2]
PS = load_parameter_set()
DT = 1e-4


@pytest.fixture(scope="module")
def bundle_file(tmp_path_factory):
    return write_quick_run_files(tmp_path_factory.mktemp("run") / "results")


@pytest.fixture(scope="module", params=["bonded", "ecm"])
def any_bundle_file(request, tmp_path_factory):
    """The calibrated surrogate's file of a bonded section and of one with 15 % ECM (shear x0.5)."""
    if request.param == "bonded":
        return request.getfixturevalue("bundle_file")
    f = write_quick_run_files(tmp_path_factory.mktemp("run_ecm") / "results", ecm_area_fraction=0.15,
                              ecm_shear_factor=0.5)
    hb = load_bundle_model(f).multi_hill
    assert (hb.ecm_area_fraction, hb.ecm_shear_factor) == (0.15, 0.5)     # the written surrogate keeps the ECM
    return f


def clamp_lengths(m: MuscleBatch, loads, n_steps: int, activation=1.0):
    """Length traces (n_steps + 1, B) of load clamps of every bundle of ``m`` from the isometric state."""
    lm = m.isometric_lambda_m(activation)
    target = np.asarray(loads) * m.steady_stress(1.0, 0.0, activation)
    L = [np.ones(m.n_bundles)]
    for _ in range(n_steps):
        lf, lm = m.stress_step(lm, L[-1], DT, activation, target)
        L.append(lf)
    return np.array(L)


def window_velocity(L, t0_s=0.02, t1_s=0.05):
    """Shortening velocity (L0/s): minus the least-squares slope of the lengths over [t0, t1]."""
    t = np.arange(L.shape[0]) * DT
    w = (t >= t0_s - 1e-12) & (t <= t1_s + 1e-12)
    return -np.polyfit(t[w], L[w], 1)[0]


def test_file_gives_the_calibrated_bundle_with_the_matrix(bundle_file):
    hb = load_bundle_model(bundle_file).multi_hill
    m = MuscleBatch.from_bundle_file(bundle_file)
    assert m.matrix == PS.matrix == hb.matrix
    assert m.units == hb.units and m.phi.tolist() == [hb.phi.tolist()]
    assert m.units[0].rmax_per_s != PS["fast"].rmax_per_s           # calibrated, not the input types
    assert m.default_activation.tolist() == [1.0, 1.0]


def test_bundle_file_batch_reproduces_load_clamps(any_bundle_file):
    """Each load a bundle of one batch: lengths and window velocities equal HillBundle.load_clamp's."""
    hb = load_bundle_model(any_bundle_file).multi_hill
    loads = np.array([0.1, 0.3, 0.6])
    m = MuscleBatch.from_bundle_file(any_bundle_file, fractions=np.tile(hb.phi, (loads.size, 1)))
    L = clamp_lengths(m, loads, 500)
    V = window_velocity(L)
    for i, p in enumerate(loads):
        ref = hb.load_clamp(p, duration_s=0.05, dt_s=DT).length_L0.to_numpy()
        assert np.max(np.abs(L[:, i] - ref)) < 1e-9
        assert V[i] == pytest.approx(window_velocity(ref[:, None])[0], rel=1e-6)
    # without the matrix the clamps are measurably faster (the bug this guards against)
    V_free = window_velocity(clamp_lengths(MuscleBatch(m.units, m.phi), loads, 500))
    assert np.all(V_free / V - 1 > 5e-3)


def test_bundle_file_batch_reproduces_isovelocity_stress(any_bundle_file):
    hb = load_bundle_model(any_bundle_file).multi_hill
    m = MuscleBatch.from_bundle_file(any_bundle_file)
    df = hb.isovelocity(0.2, duration_s=0.02, dt_s=DT)
    lm = m.isometric_lambda_m()
    for L, s_ref in zip(df.length_L0.to_numpy()[1:], df.stress_kPa.to_numpy()[1:]):
        lm, s, _ = m.ce_step(lm, L, DT, 1.0)
        assert s[0] == pytest.approx(s_ref, rel=1e-9)


def test_bundle_file_batch_steady_curves_are_the_export_source_curves(bundle_file):
    """The fitted tool models' source curves: MuscleBatch.steady_stress = the units' scalar steady
    solver plus the matrix, to 1e-6 (measured ~1e-13)."""
    hb = load_bundle_model(bundle_file).multi_hill
    m = MuscleBatch.from_bundle_file(bundle_file)
    for name, (a, L, v) in FitGrid.for_bundle(hb).states().items():
        ref = np.array([sum(f * hill.steady_unit(L[i], v[i], a[i], p)[0] for f, p in zip(hb.phi, hb.P))
                        + matrix_uniaxial(L[i], hb.packed_matrix)[0] for i in range(a.size)])
        batch = MuscleBatch(m.units, np.tile(m.phi, (a.size, 1)), matrix=m.matrix).steady_stress(L, v, a)
        scale = max(np.abs(ref).max(), 1.0)
        assert np.max(np.abs(batch - ref)) / scale < 1e-6, name
        assert np.max(np.abs(surrogate_steady_stress(hb, a, L, v) - ref)) / scale < 1e-6, name
    mat = matrix_uniaxial(1.3, m.packed_matrix)[0]
    assert mat > 1.0                                          # the matrix is not negligible at 1.3 L0
    free = MuscleBatch(m.units, m.phi)
    assert m.steady_stress(1.3, -0.1, 0.5)[0] - free.steady_stress(1.3, -0.1, 0.5)[0] == pytest.approx(mat, rel=1e-12)


def test_matrix_in_the_state_stress_not_in_the_rate():
    m = MuscleBatch([PS["fast"], PS["slow"]], [[0.4, 0.6], [0.7, 0.3]], matrix=PS.matrix)
    free = MuscleBatch(m.units, m.phi)
    lm = m.isometric_lambda_m(0.8, 1.05)
    L = np.array([1.05, 0.93])
    extra = np.array([matrix_uniaxial(x, m.packed_matrix)[0] for x in L])
    assert m.stress(lm, L) - free.stress(lm, L) == pytest.approx(extra, rel=1e-12)
    assert np.array_equal(m.ce_rate(lm, L, 0.8), free.ce_rate(lm, L, 0.8))
    _, s, ds = m.ce_step(lm, L, DT, 0.8)
    _, s0, ds0 = free.ce_step(lm, L, DT, 0.8)
    dmat = np.array([matrix_uniaxial(x, m.packed_matrix)[1] for x in L])
    assert s - s0 == pytest.approx(extra, rel=1e-12) and ds - ds0 == pytest.approx(dmat, rel=1e-12)


def test_single_unit_batch_steady_stress():
    """One unit type: a per-bundle activation is also per unit (was left unread before)."""
    m = MuscleBatch([PS["fast"]], np.ones((3, 1)))
    a = np.array([1.0, 0.5, 0.01])
    ref = [hill.steady_unit(1.1, -0.2, x, PS["fast"].packed())[0] for x in a]
    assert m.steady_stress(1.1, -0.2, a) == pytest.approx(ref, rel=1e-12)


def test_bad_matrix_and_missing_file_are_named(tmp_path):
    with pytest.raises(ParameterError, match="matrix = 'x'.*MatrixParams"):
        MuscleBatch([PS["fast"]], [[1.0]], matrix="x")
    with pytest.raises(ParameterError, match="bundle file not found: .*nope.toml"):
        MuscleBatch.from_bundle_file(tmp_path / "nope.toml")


def test_readme_use_it_in_your_model_snippet(bundle_file, monkeypatch):
    """The README's 'use it in your model' session runs in a folder holding a run's results/."""
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Use it in your model")[1].split("\n## ")[0]
    blocks = re.findall(r"```pycon\n(.*?)```", section, re.S)
    assert len(blocks) == 1 and "MuscleBatch.from_bundle_file(\"results/surrogate_bundle.toml\"" in blocks[0]
    monkeypatch.chdir(bundle_file.parent.parent)
    test = doctest.DocTestParser().get_doctest(blocks[0], {}, "README", "README.md", 0)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    runner.run(test)
    assert runner.failures == 0 and runner.tries >= 3
