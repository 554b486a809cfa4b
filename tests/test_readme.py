"""The README's commands and examples stay true."""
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


def test_readme_python_examples_run():
    for block in re.findall(r"```python\n(.*?)```", README, re.S):
        out = subprocess.run([sys.executable, "-c", block], cwd=ROOT, capture_output=True, text=True,
                             timeout=300)
        assert out.returncode == 0, out.stderr
