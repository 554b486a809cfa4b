"""``python -m workflows.pipeline [options]``: the project's main job: single fibres and the bundle in 3D FE,
homogenisation, lumped surrogate, cross-validation, figures (see :mod:`workflows.cli`).

Without options: the quick preset on the shipped data, results in ``results/``.
"""
from __future__ import annotations

import sys

from .cli import run_stage


def main(argv=None) -> int:
    return run_stage("pipeline", argv)


if __name__ == "__main__":
    sys.exit(main())
