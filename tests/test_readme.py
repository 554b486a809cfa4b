"""The README's commands and the examples of the README and the documentation pages stay true."""
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def test_readme_has_the_two_setup_commands_and_ci_runs_the_test_one():
    blocks = re.findall(r"```bash\n(.*?)```", README, re.S)
    cmds = [b.strip() for b in blocks]
    assert any("pip install -e ." in c and "python -m workflows.pipeline" in c for c in cmds)
    test_cmd = next(c for c in cmds if 'pip install -e ".[test]"' in c)
    assert "pytest" in test_cmd
    ci = (ROOT / ".ci" / "run").read_text()
    assert "grep -m1 -F 'pip install -e \".[test]\"' README.md" in ci


PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def test_readme_and_docs_python_examples_run():
    n = 0
    for page in PAGES:
        for block in re.findall(r"```python\n(.*?)```", page.read_text(), re.S):
            out = subprocess.run([sys.executable, "-c", block], cwd=ROOT, capture_output=True, text=True,
                                 timeout=300)
            assert out.returncode == 0, f"{page.relative_to(ROOT)}: {out.stderr}"
            n += 1
    assert n >= 4, "the documentation lost its runnable examples"


def test_readme_is_a_front_door():
    """At most about 250 lines, no commit ids (history goes to benchmarks/HISTORY.md), and every
    relative link points at a file of the repository."""
    assert len(README.splitlines()) <= 260
    ids = [t for t in re.findall(r"\b[0-9a-f]{7,40}\b", README) if re.search("[a-f]", t) and re.search("[0-9]", t)]
    assert not ids, ids
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README):
        if "://" not in target:
            assert (ROOT / target).exists(), f"README links to {target}, which is not there"


def test_readme_shell_commands_run(tmp_path):
    """A newcomer's first hour: every ``python -m workflows.*`` command of the README's shell blocks
    (optional ``[...]`` arguments left out, ``--out`` sent to a temporary folder) runs from the
    repository with nothing outside it (the set-up commands are CI's own)."""
    cmds = []
    for block in re.findall(r"```bash\n(.*?)```", README, re.S):
        for line in block.splitlines():
            line = line.strip()
            if line.startswith("python -m workflows."):
                cmds.append(re.sub(r"\s*\[[^\]]*\]", "", line))
    assert len(cmds) >= 2, cmds
    for i, cmd in enumerate(cmds):
        args = cmd.split()[1:]
        if "--out" in args:
            args[args.index("--out") + 1] = str(tmp_path / f"run{i}")
        else:
            args += ["--out", str(tmp_path / f"run{i}")]
        if args[1] == "workflows.pipeline":
            args += ["--no-progress", "-q"]
        out = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=900)
        assert out.returncode == 0, f"{cmd}:\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}"
