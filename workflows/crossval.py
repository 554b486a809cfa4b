"""``python -m workflows.crossval [options]``: homogenisation, surrogate, cross-validation tables and
figures from the FE cases in the run folder; see :mod:`workflows.cli`.
"""
from __future__ import annotations

import sys

from .cli import run_stage


def main(argv=None) -> int:
    return run_stage("crossval", argv)


if __name__ == "__main__":
    sys.exit(main())
