"""Project metadata: the licence the pyproject names is shipped, and the version is stated once
(pyproject.toml) and repeated only where a format needs it (CITATION.cff), equal."""
import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _pyproject():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def test_license_file_is_the_license_pyproject_names():
    assert _pyproject()["license"]["text"] == "BSD-3-Clause"
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("BSD 3-Clause License")
    assert "Neither the name of the copyright holder" in text      # clause 3, which BSD-2 lacks


def test_citation_version_is_the_package_version():
    cff = (ROOT / "CITATION.cff").read_text()
    m = re.search(r'^version:\s*"?([^"\n]+)"?\s*$', cff, re.M)
    assert m, "CITATION.cff has no version line"
    assert m.group(1) == _pyproject()["version"]
    assert re.search(r"^license:\s*BSD-3-Clause\s*$", cff, re.M)


def test_changelog_has_the_current_version():
    assert f"## [{_pyproject()['version']}]" in (ROOT / "CHANGELOG.md").read_text()


def test_nothing_points_outside_the_repository():
    """A user's clone has no ../shared: what the README, examples, benchmarks and tests use ships
    in the repository (the two OpenSim models under data/models, with their credits)."""
    import subprocess
    try:
        out = subprocess.run(["git", "grep", "-n", "-I", "../shared", "--", "."], cwd=ROOT, capture_output=True,
                             text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        out = None
    if out is not None and out.returncode in (0, 1):
        hits = [ln for ln in out.stdout.splitlines() if not ln.startswith("tests/test_project_files.py")]
    else:                                            # not a git checkout: read the files
        hits = [f"{p.relative_to(ROOT)}" for p in ROOT.rglob("*") if p.is_file() and ".venv" not in p.parts
                and ".git" not in p.parts and p.suffix in (".py", ".md", ".toml", ".csv", ".cff", ".yml")
                and p.name != "test_project_files.py" and "../shared" in p.read_text(errors="ignore")]
    assert not hits, hits
    models = ROOT / "data" / "models"
    for name in ("arm26.osim", "gait10dof18musc.osim"):
        assert "<credits>" in (models / name).read_text()
    assert "CC BY 3.0" in (models / "README.md").read_text()


def test_no_citation_of_a_document_outside_the_repository():
    """The decisions are the project's own pages (docs/theory.md): no code, doc or data file cites
    "SPEC n" or "SPEC section n", a document a user's clone does not have."""
    pat = re.compile(r"(?<![A-Za-z_])SPEC(?:(?: sections?)? ?\d|'s|:)")
    hits = [f"{p.relative_to(ROOT)}:{i + 1}" for p in ROOT.rglob("*") if p.is_file()
            and not {".venv", ".git", "site", "results", "build"} & set(p.parts) and not p.name.endswith(".egg-info")
            and p.suffix in (".py", ".md", ".toml", ".cff", ".yml") and p.name != "test_project_files.py"
            and "benchmarks/out" not in str(p)
            for i, line in enumerate(p.read_text(errors="ignore").splitlines()) if pat.search(line)]
    assert not hits, hits
