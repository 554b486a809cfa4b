"""Checksums of a run folder: its FE case files and the outputs its manifest lists.

A finished case's JSON records ``csv_sha256``, the sha256 of its trace file; a case is
reused only when its JSON parses, its key is the case's, its CSV is there, matches the
checksum and reads as a trace (:data:`TRACE_COLUMNS` present, every value a finite
number, at least one row). Anything else is damage (:class:`CaseDamaged`, with the reason).

``manifest.json`` records ``outputs``: the sha256 of every file of the run folder but
``cases/`` (checked through the case JSONs), ``vtu/`` (FE fields), nested run folders and
the manifest itself, and ``inputs``: the path and sha256 of every input file of the run as
used (parameter file, config file, section image, fibre table, stain image).
:func:`verify_run` checks all three (``python -m workflows.pipeline --verify DIR``): a changed
or missing input is a problem line naming it, as a damaged output is.

This module imports no FE code (the standard library; numpy and pandas only to parse a
trace), so a verification takes a second, not a numba compile.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

#: the columns every protocol trace has (:mod:`fullfem.specimen.protocols`)
TRACE_COLUMNS = ("time_s", "length_um", "length_L0", "force_nN", "stress_kPa")
#: folders of a run folder that the manifest's ``outputs`` leave out
UNLISTED_DIRS = ("cases", "vtu")
MANIFEST = "manifest.json"


class CaseDamaged(Exception):
    """A finished FE case whose files cannot be trusted; ``reason`` says why."""

    def __init__(self, name: str, reason: str):
        super().__init__(f"case {name}: {reason}")
        self.name = name
        self.reason = reason


def file_sha256(path) -> str:
    """sha256 (hex) of a file's bytes.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "a.txt"
    >>> _ = p.write_bytes(b"abc")
    >>> file_sha256(p)[:16]
    'ba7816bf8f01cfea'
    """
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_trace(csv: Path, name: str):
    """The trace DataFrame of case ``name`` from ``csv``; :class:`CaseDamaged` when it does not
    parse, lacks a column of :data:`TRACE_COLUMNS`, holds a non-numeric or non-finite value or
    has no row."""
    import numpy as np                     # here, not at the top: --verify of checksummed cases
    import pandas as pd                    # needs neither (a fresh process starts faster)
    try:
        df = pd.read_csv(csv)
    except (ValueError, UnicodeDecodeError, OSError) as e:      # ParserError, EmptyDataError are ValueErrors
        raise CaseDamaged(name, f"{csv.name} does not parse ({type(e).__name__}: "
                                f"{str(e).strip().splitlines()[-1] if str(e).strip() else ''})") from None
    missing = [c for c in TRACE_COLUMNS if c not in df.columns]
    if missing:
        raise CaseDamaged(name, f"{csv.name} lacks column(s) {missing}")
    if len(df) == 0:
        raise CaseDamaged(name, f"{csv.name} has no rows")
    try:
        values = df.to_numpy(dtype=float)
    except (ValueError, TypeError):
        bad = [c for c in df.columns if not pd.api.types.is_numeric_dtype(df[c])]
        raise CaseDamaged(name, f"{csv.name} has non-numeric values in column(s) {bad}") from None
    rows = ~np.isfinite(values).all(axis=1)
    if rows.any():
        cols = [c for c, ok in zip(df.columns, np.isfinite(values).all(axis=0)) if not ok]
        raise CaseDamaged(name, f"{csv.name} has {int(rows.sum())} row(s) with missing or non-finite "
                                f"values (column(s) {cols})")
    return df


def check_case_files(csv: Path, meta_path: Path, key: str | None = None) -> dict:
    """The JSON dict of a finished case once its JSON parses, holds ``key`` (None: not checked),
    and its CSV is there and matches ``csv_sha256``; the trace itself is not parsed (a match
    means it is the trace as written). Raises as :func:`read_case`."""
    name = meta_path.name.removesuffix(".json")
    if not meta_path.is_file():
        if csv.is_file():
            raise CaseDamaged(name, f"{meta_path.name} is missing (deleted, or its write was cut short)")
        raise FileNotFoundError(meta_path)
    try:
        meta = json.loads(meta_path.read_text())
        if not isinstance(meta, dict) or not isinstance(meta.get("attrs"), dict) or "key" not in meta:
            raise ValueError("no 'key' or 'attrs'")
    except (ValueError, UnicodeDecodeError, OSError) as e:
        raise CaseDamaged(name, f"{meta_path.name} does not parse ({e})") from None
    if key is not None and meta["key"] != key:
        raise CaseDamaged(name, f"{meta_path.name} holds key {str(meta['key'])[:16]}..., not this case's "
                                f"{key[:16]}... (other inputs or another code version)")
    if not csv.is_file():
        raise CaseDamaged(name, f"{csv.name} is missing")
    want = meta.get("csv_sha256")
    if want is not None and file_sha256(csv) != want:
        raise CaseDamaged(name, f"{csv.name} does not match its sha256 in {meta_path.name} "
                                f"(changed or cut short)")
    return meta


def read_case(csv: Path, meta_path: Path, key: str | None = None):
    """``(trace DataFrame, JSON dict)`` of a finished case (its ``<name>.csv`` and ``<name>.json``).

    ``key``: the key the case must have (None: the one in the JSON is not checked). A JSON
    without ``csv_sha256`` (written before checksums) passes on the trace check alone; the
    caller sees it by the key's absence. Raises :class:`FileNotFoundError` when neither file
    exists (the case is not finished), :class:`CaseDamaged` otherwise when anything is wrong.
    """
    meta = check_case_files(csv, meta_path, key)
    df = read_trace(csv, meta_path.name.removesuffix(".json"))
    df.attrs.update(meta["attrs"])
    return df, meta


# ----------------------------------------------------------------------------- run folder
def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path`` and move it into place (``os.replace``):
    a reader sees the old file or the new one, never a part."""
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def read_manifest(run_dir) -> dict:
    """The run folder's ``manifest.json`` as a dict; ``{}`` when it is missing or does not parse."""
    path = Path(run_dir) / MANIFEST
    try:
        doc = json.loads(path.read_text()) if path.is_file() else {}
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


def write_manifest_file(run_dir, doc: dict) -> Path:
    """Write ``doc`` as the run folder's ``manifest.json`` (atomically), with ``outputs``:
    the sha256 of every output file now in the folder (:func:`output_checksums`)."""
    path = Path(run_dir) / MANIFEST
    doc = {**doc, "outputs": output_checksums(run_dir)}
    atomic_write_text(path, json.dumps(doc, indent=2, default=str) + "\n")
    return path


def output_files(run_dir) -> list[Path]:
    """The files of a run folder the manifest lists, sorted: all but the manifest, hidden
    (temporary) files and folders, ``cases/`` and ``vtu/``, and any subfolder with its own
    ``manifest.json`` (another run folder inside, e.g. ``results/studies/<study>``)."""
    run_dir = Path(run_dir)
    out = []
    for root, dirs, files in os.walk(run_dir):
        here = Path(root)
        dirs[:] = sorted(d for d in dirs if not d.startswith(".") and d not in UNLISTED_DIRS
                         and not (here / d / MANIFEST).is_file())
        out += [here / f for f in files if not f.startswith(".") and not (here == run_dir and f == MANIFEST)]
    return sorted(out)


def output_checksums(run_dir) -> dict[str, str]:
    """``{path relative to the run folder: sha256}`` of :func:`output_files` (manifest ``outputs``)."""
    run_dir = Path(run_dir)
    return {p.relative_to(run_dir).as_posix(): file_sha256(p) for p in output_files(run_dir)}


def verify_cases(run_dir) -> tuple[dict[str, str], int, int]:
    """Check every case in ``run_dir/cases``: ``({case name: what is wrong}, cases checked,
    cases without a checksum)``. A case JSON without ``csv_sha256`` (written before
    checksums) is checked by its trace alone and counted, not reported."""
    cases = Path(run_dir) / "cases"
    problems, n, legacy = {}, 0, 0
    if not cases.is_dir():
        return problems, n, legacy
    stems = {p.name.removesuffix(".json") for p in cases.glob("*.json") if not p.name.endswith(".error.json")}
    stems |= {p.name.removesuffix(".csv") for p in cases.glob("*.csv")}
    for stem in sorted(s for s in stems if not s.startswith(".")):
        n += 1
        csv, meta = cases / f"{stem}.csv", cases / f"{stem}.json"
        try:
            m = check_case_files(csv, meta)
            if "csv_sha256" not in m:
                read_trace(csv, stem)
            if not stem.endswith(str(m["key"])[:16]):
                raise CaseDamaged(stem, f"{meta.name} holds key {str(m['key'])[:16]}..., not the one "
                                        f"in its name")
            legacy += "csv_sha256" not in m
        except CaseDamaged as e:
            problems[stem] = e.reason
    return problems, n, legacy


def _manifest_case_problems(run_dir: Path, listed: dict, reported: dict) -> list[str]:
    """Cases the manifest lists (``case_sha256``) that are gone or differ from it (those
    :func:`verify_cases` did not already report)."""
    out = []
    for stem, want in sorted(listed.items()):
        csv = run_dir / "cases" / f"{stem}.csv"
        if stem in reported:
            continue
        if not csv.is_file():
            out.append(f"missing: cases/{stem}.csv")
        elif file_sha256(csv) != want:
            out.append(f"damaged: cases/{stem}.csv does not match its sha256 in {MANIFEST}")
    return out


def _input_problems(inputs) -> list[str]:
    """Input files the manifest records (``inputs``: name -> ``{"path", "sha256"}``) that are
    gone or differ from their recorded sha256.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "labels.png"
    >>> _ = p.write_bytes(b"abc")
    >>> rec = {"section_image": {"path": str(p), "sha256": file_sha256(p)}}
    >>> _input_problems(rec)
    []
    >>> _ = p.write_bytes(b"abd")
    >>> _input_problems(rec)[0].startswith("damaged: input section_image ")
    True
    """
    out = []
    if not isinstance(inputs, dict):
        return [f"damaged: {MANIFEST} 'inputs' is not a table"]
    for name, rec in sorted(inputs.items()):
        if not (isinstance(rec, dict) and isinstance(rec.get("path"), str) and isinstance(rec.get("sha256"), str)):
            out.append(f"damaged: {MANIFEST} 'inputs.{name}' has no path and sha256")
            continue
        p = Path(rec["path"])
        if not p.is_file():
            out.append(f"missing: input {name} {p} (moved or deleted since the run)")
        elif file_sha256(p) != rec["sha256"]:
            out.append(f"damaged: input {name} {p} does not match its sha256 in {MANIFEST} (changed since the run)")
    return out


def verify_run(run_dir) -> tuple[list[str], list[str]]:
    """Check a run folder against its manifest and its cases: ``(problem lines, note lines)``.

    One problem line per damaged or missing file: an output the manifest lists (``outputs``),
    an input file it records (``inputs``, e.g. the section image), a case it lists
    (``case_sha256``), or any case in ``cases/`` (:func:`verify_cases`). No problem lines:
    every file matches.
    """
    run_dir = Path(run_dir)
    path = run_dir / MANIFEST
    if not path.is_file():
        return [f"missing: {MANIFEST} (not a run folder, or no run finished in it)"], []
    try:
        man = json.loads(path.read_text())
        outputs = man["outputs"]
        if not isinstance(outputs, dict):
            raise TypeError("'outputs' is not a table")
    except (ValueError, UnicodeDecodeError, OSError) as e:
        return [f"damaged: {MANIFEST} does not parse ({e})"], []
    except (KeyError, TypeError):
        return [f"damaged: {MANIFEST} has no 'outputs' checksums (written by a version before "
                f"checksums: rerun the same command to record them)"], []
    problems = []
    for rel, want in sorted(outputs.items()):
        p = run_dir / rel
        if not p.is_file():
            problems.append(f"missing: {rel}")
        elif file_sha256(p) != want:
            problems.append(f"damaged: {rel} does not match its sha256 in {MANIFEST}")
    reported, n, legacy = verify_cases(run_dir)
    problems += [f"damaged: cases/{stem}: {why}" for stem, why in reported.items()]
    problems += _manifest_case_problems(run_dir, man.get("case_sha256") or {}, reported)
    inputs = man.get("inputs", {})
    problems += _input_problems(inputs)
    notes = [f"{len(outputs)} output file(s), {len(inputs) if isinstance(inputs, dict) else 0} input file(s) "
             f"and {n} FE case(s) checked"]
    if legacy:
        notes.append(f"{legacy} case(s) have no checksum (written before checksums): their traces "
                     f"read as complete, finite tables; a rerun records their checksums")
    return problems, notes
