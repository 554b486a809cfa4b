"""Shared tiny configuration of the workflows tests (seconds per FE case)."""
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

TINY = """\
[fibre]
mesh = {n_core = 2, n_ring = 1, n_axial = 2}
loads = [0.2, 0.5, 0.8]
clamp_duration_s = 0.02
slack_dL = [0.1, 0.12]
slack_hold_s = {fast = 0.07, slow = 0.15}

[bundle]
mesh = {mesh_pixel_um = 20.0, n_axial = 2}
loads = [0.2, 0.5, 0.8]
clamp_duration_s = 0.02

[analysis]
clamp_window = {t_start_s = 0.005, t_end_s = 0.02}

[window_study]
duration_s = 0.06
windows = [[0.01, 0.03], [0.03, 0.06]]

[intrinsic]
enabled = false

[output]
vtu = true
"""

#: fast fibre only (for the resume / failure tests)
TINY_FAST = TINY.replace("[fibre]\n", '[fibre]\ntypes = ["fast"]\n').replace(
    "slack_hold_s = {fast = 0.07, slow = 0.15}", "slack_hold_s = 0.06")


def write_config(tmp_path, text=TINY, name="tiny.toml") -> Path:
    p = Path(tmp_path) / name
    p.write_text(text)
    return p


def env() -> dict:
    e = dict(os.environ)
    e.setdefault("OPENBLAS_NUM_THREADS", "1")
    e.setdefault("MPLBACKEND", "Agg")
    e["PYTHONPATH"] = str(ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    return e


def run_module(module, *args, timeout=300, **kw):
    return subprocess.run([sys.executable, "-m", module, *map(str, args)], cwd=ROOT, env=env(),
                          capture_output=True, text=True, timeout=timeout, **kw)
