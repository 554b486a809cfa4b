"""``python -m workflows.bundle [options]``: the fibre bundle in 3D FE (load clamps at every load);
see :mod:`workflows.cli`.
"""
from __future__ import annotations

import sys

from .cli import run_stage


def main(argv=None) -> int:
    return run_stage("bundle", argv)


if __name__ == "__main__":
    sys.exit(main())
