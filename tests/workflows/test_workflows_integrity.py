"""A damaged FE case is never reused (issue 31): the case store's checks, without the FE.

The end-to-end reruns to the reference tables and ``--verify`` on a run folder are in
test_workflows_pipeline.py (they share its tiny pipeline run).
"""
import json
import logging

import numpy as np
import pandas as pd
import pytest

from workflows.integrity import CaseDamaged, file_sha256, read_case, verify_run
from workflows.runner import CaseStore, FECase, case_key, run_cases


def _case(label="clamp-p0.5", code="abc") -> FECase:
    return FECase(level="fibre_fast", label=label, kind="load_clamp",
                  specimen={"type": "fibre", "fibre_type": "fast", "code": code, "mesh": {"n_core": 2}},
                  protocol={"load_fraction": 0.5, "duration_s": 0.02, "dt_max_s": 0.0005})


def _result(seed=0) -> dict:
    t = np.linspace(0.0, 0.02, 41)
    rng = np.random.default_rng(seed)
    df = pd.DataFrame({"time_s": t, "length_um": 1000.0 - 400.0 * t, "length_L0": 1.0 - 0.4 * t,
                       "force_nN": 7e5 + rng.normal(0, 1, t.size), "stress_kPa": 140.0 - t,
                       "stress_kPa[1]": 120.0 + t, "newton_iterations": 3})
    return {"ok": True, "frame": df, "attrs": {"P_iso_kPa": 145.0, "area_um2": 5000.0}, "wall_s": 0.5}


@pytest.fixture
def store(tmp_path):
    s = CaseStore(tmp_path / "run")
    s.save(_case(), _result())
    return s


def _cut_mid_line(path):
    """Cut a file to about half its length, in the middle of a line (a full disk, a copy cut short)."""
    b = path.read_bytes()
    k = len(b) // 2
    while b[k - 1:k] == b"\n" or b[k:k + 1] == b"\n":
        k += 1
    path.write_bytes(b[:k])


def _change_one_digit(path):
    """One digit of one number changed; same length, still parses."""
    lines = path.read_text().splitlines(keepends=True)
    line = lines[10]
    i = next(j for j, ch in enumerate(line) if ch.isdigit() and j > line.index(",") + 2)
    lines[10] = line[:i] + str((int(line[i]) + 1) % 10) + line[i + 1:]
    path.write_text("".join(lines))


def _other_code_version(store, case):
    """The JSON of the same case computed by another code version, under this case's file name."""
    csv, meta, _ = store.paths(case)
    other = case.replace(specimen={**case.specimen, "code": "another version"})
    assert case_key(other) != case_key(case) and other.name != case.name
    doc = json.loads(meta.read_text())
    meta.write_text(json.dumps({**doc, "key": case_key(other), "case": other.to_dict()}))


DAMAGE = {
    "truncated": (lambda s, c: _cut_mid_line(s.paths(c)[0]), "does not match its sha256"),
    "one number changed": (lambda s, c: _change_one_digit(s.paths(c)[0]), "does not match its sha256"),
    "deleted JSON": (lambda s, c: s.paths(c)[1].unlink(), ".json is missing"),
    "deleted CSV": (lambda s, c: s.paths(c)[0].unlink(), ".csv is missing"),
    "JSON cut short": (lambda s, c: _cut_mid_line(s.paths(c)[1]), ".json does not parse"),
    "another code version": (_other_code_version, "another code version"),
}


def test_saved_case_records_the_sha256_of_its_trace(store):
    csv, meta, _ = store.paths(_case())
    doc = json.loads(meta.read_text())
    assert doc["csv_sha256"] == file_sha256(csv) and doc["key"] == case_key(_case())
    assert store.check(_case())[0] == "ok" and store.done(_case())
    df, m = store.load(_case())
    pd.testing.assert_frame_equal(df, _result()["frame"])
    assert df.attrs["P_iso_kPa"] == 145.0
    assert store.check(_case("clamp-p0.2"))[:2] == ("missing", None)


@pytest.mark.parametrize("what", list(DAMAGE))
def test_damaged_case_is_not_reused(store, what):
    damage, reason = DAMAGE[what]
    damage(store, _case())
    state, why, _ = store.check(_case())
    assert state == "damaged" and reason in why, why
    assert not store.done(_case())
    with pytest.raises(CaseDamaged, match="fibre_fast-clamp-p0.5-"):
        store.load(_case())


def _legacy(store, case):
    """The case as a version before checksums wrote it (no csv_sha256 in its JSON)."""
    meta = store.paths(case)[1]
    doc = json.loads(meta.read_text())
    del doc["csv_sha256"]
    meta.write_text(json.dumps(doc))


def _drop_column(path, col):
    pd.read_csv(path).drop(columns=[col]).to_csv(path, index=False)


LEGACY_DAMAGE = {
    # the case: cut to half its length, the last row short -> non-finite values
    "truncated mid-line": (_cut_mid_line, "missing or non-finite values"),
    "missing column": (lambda p: _drop_column(p, "stress_kPa"), "lacks column(s) ['stress_kPa']"),
    "unparsable": (lambda p: p.write_bytes(b"\x00\xff\xfe garbage\n\"unclosed,1\n2,3,4,5\n"), "does not parse"),
    "not a number": (lambda p: p.write_text(p.read_text().replace("140.0", "1 40.0x", 1)), "non-numeric"),
    "infinite value": (lambda p: p.write_text(p.read_text().replace("140.0", "inf", 1)), "non-finite"),
    "empty": (lambda p: p.write_text(""), "does not parse"),
    "header only": (lambda p: p.write_text(p.read_text().splitlines()[0] + "\n"), "has no rows"),
}


@pytest.mark.parametrize("what", list(LEGACY_DAMAGE))
def test_case_without_checksum_is_checked_by_its_trace(store, what):
    """A case written before checksums: reused only if its trace reads as a complete table of
    finite numbers; any error while reading it is damage (never a traceback later)."""
    _legacy(store, _case())
    assert store.check(_case())[0] == "ok"
    damage, reason = LEGACY_DAMAGE[what]
    damage(store.paths(_case())[0])
    state, why, _ = store.check(_case())
    assert state == "damaged" and reason in why, why


@pytest.fixture
def warnings(monkeypatch, caplog):
    monkeypatch.setattr(logging.getLogger("workflows"), "propagate", True)   # cli.setup_logging stops it
    caplog.set_level(logging.WARNING, logger="workflows")
    return caplog


def test_run_cases_recomputes_a_damaged_case_with_one_warning(store, monkeypatch, warnings):
    import workflows.runner as runner
    ran = []
    monkeypatch.setattr(runner, "execute_case", lambda c: ran.append(c.name) or _result())
    cases = [_case(), _case("clamp-p0.2")]
    _cut_mid_line(store.paths(_case())[0])
    rep = run_cases(cases, store, workers=0, progress=False)
    assert sorted(ran) == sorted(c.name for c in cases)
    assert list(rep.damaged) == [_case().name] and "does not match its sha256" in rep.damaged[_case().name]
    assert rep.to_dict()["damaged"] == rep.damaged and rep.skipped == []
    lines = [r.getMessage() for r in warnings.records]
    assert len(lines) == 1 and _case().name in lines[0] and "recomputing" in lines[0]
    assert all(store.done(c) for c in cases)
    assert set(rep.case_sha256) == {c.name for c in cases}
    ran.clear()
    rep = run_cases(cases, store, workers=0, progress=False)          # now intact: reused
    assert ran == [] and len(rep.skipped) == 2 and not rep.damaged


def test_case_without_checksum_is_reused_and_gets_one(store, monkeypatch, warnings):
    import workflows.runner as runner
    monkeypatch.setattr(runner, "execute_case", lambda c: pytest.fail("an intact case was recomputed"))
    _legacy(store, _case())
    rep = run_cases([_case()], store, workers=0, progress=False)
    assert rep.skipped == [_case().name] and rep.checksum_added == [_case().name]
    assert "written before checksums" in warnings.records[0].getMessage()
    csv, meta, _ = store.paths(_case())
    assert json.loads(meta.read_text())["csv_sha256"] == file_sha256(csv) == rep.case_sha256[_case().name]


def test_the_first_finished_result_is_kept(store):
    """Two runs in one folder finishing the same case: the second keeps the first's files
    (a reader never pairs one run's JSON with the other's trace)."""
    csv, meta, _ = store.paths(_case())
    before = csv.read_bytes(), meta.read_bytes()
    assert store.save(_case(), _result(seed=1)) == file_sha256(csv)
    assert (csv.read_bytes(), meta.read_bytes()) == before
    assert store.save(_case(), {"ok": False, "error": "RuntimeError: x", "wall_s": 0.0}) is None
    assert not store.paths(_case())[2].exists() and store.done(_case())     # no stale error file
    _cut_mid_line(csv)                                       # damaged: the new result replaces it
    store.save(_case(), _result(seed=1))
    pd.testing.assert_frame_equal(store.load(_case())[0], _result(seed=1)["frame"])


def test_read_case_needs_no_key(store):
    csv, meta, _ = store.paths(_case())
    df, m = read_case(csv, meta)
    assert m["key"] == case_key(_case()) and len(df) == 41


def test_verify_without_manifest_or_with_an_old_one(tmp_path):
    assert verify_run(tmp_path)[0] == ["missing: manifest.json (not a run folder, or no run finished in it)"]
    (tmp_path / "manifest.json").write_text(json.dumps({"preset": "quick"}))
    assert "no 'outputs' checksums" in verify_run(tmp_path)[0][0]
    (tmp_path / "manifest.json").write_text('{"preset": "qu')
    assert "manifest.json does not parse" in verify_run(tmp_path)[0][0]


def test_outputs_leave_out_cases_vtu_hidden_files_and_nested_run_folders(tmp_path):
    from workflows.integrity import output_checksums
    for f in ("fv_points.csv", "figures/a.png", "opensim/b.osim", "cases/x.csv", "vtu/c/d.vtu", ".tmp.csv",
              "figures/.e.png.tmp1", "manifest.json", "studies/t/manifest.json", "studies/t/study_t.csv",
              "studies/t/cases/y.csv", "notes/cases/z.txt", "notes/readme.txt"):
        (tmp_path / f).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / f).write_text(f)
    assert list(output_checksums(tmp_path)) == ["figures/a.png", "fv_points.csv", "notes/readme.txt",
                                                "opensim/b.osim"]


def test_verify_checks_the_section_inputs_the_manifest_records(tmp_path):
    from workflows.integrity import write_manifest_file
    run, inp = tmp_path / "run", tmp_path / "inputs"
    run.mkdir()
    inp.mkdir()
    (run / "fv_points.csv").write_text("a\n1\n")
    files = {"section_image": inp / "labels.png", "section_table": inp / "fibres.csv",
             "section_stain_image": inp / "mhc1.png"}
    for p in files.values():
        p.write_bytes(p.name.encode() * 10)
    write_manifest_file(run, {"inputs": {k: {"path": str(p), "sha256": file_sha256(p)} for k, p in files.items()}})
    problems, notes = verify_run(run)
    assert problems == [] and "3 input file(s)" in notes[0]
    files["section_image"].write_bytes(b"another segmentation")              # the image changed since the run
    files["section_table"].unlink()                                          # the table moved away
    problems, _ = verify_run(run)
    assert problems == [f"damaged: input section_image {files['section_image']} does not match its sha256 in "
                        "manifest.json (changed since the run)",
                        f"missing: input section_table {files['section_table']} (moved or deleted since the run)"]
    man = json.loads((run / "manifest.json").read_text())
    man["inputs"]["section_stain_image"] = {"path": str(files["section_stain_image"])}
    (run / "manifest.json").write_text(json.dumps(man))
    assert "damaged: manifest.json 'inputs.section_stain_image' has no path and sha256" in verify_run(run)[0]
