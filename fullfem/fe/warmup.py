"""Compile the FE kernels once per numba cache: a tiny problem, under a file lock in the cache folder.

An empty numba cache costs about half a minute of compilation for the element kernel
(:func:`fullfem.fe.element.element_lanes`). Processes that share a cache folder (the Dask
workers of one machine inherit ``NUMBA_CACHE_DIR``) would each compile it at the same time;
:func:`compile_fe_kernels` lets one of them compile it while the others wait on a lock and then
load what it wrote (about 2 s).

Examples
--------
>>> from fullfem.fe.warmup import compile_fe_kernels
>>> compile_fe_kernels() >= 0.0                      # seconds it took (cache loaded or filled)
True
"""
from __future__ import annotations

import contextlib
import os
import tempfile
import time
from pathlib import Path

__all__ = ["compile_fe_kernels", "cache_lock"]

LOCK_NAME = ".fibre_fem_hill_fe_kernels.lock"


@contextlib.contextmanager
def cache_lock():
    """An exclusive lock on a file in numba's cache folder (``NUMBA_CACHE_DIR``, else the temp
    dir); no lock where the folder cannot be written or ``fcntl`` is missing (Windows)."""
    folder = Path(os.environ.get("NUMBA_CACHE_DIR") or tempfile.gettempdir())
    try:
        import fcntl
        folder.mkdir(parents=True, exist_ok=True)
        fh = open(folder / LOCK_NAME, "a")
    except (ImportError, OSError):
        yield
        return
    try:
        fcntl.flock(fh, fcntl.LOCK_EX)
        yield
    finally:
        fh.close()                                    # releases the lock


def _tiny_step() -> None:
    """A 1 x 1 x 2 block of the shipped model (SPEC matrix, fast fibres, full stretch, mean
    dilatation, a rigid grip): one active load step, so residual and tangent are compiled in the
    types every problem passes (:data:`fullfem.fe.element.LANES_SIGNATURE`)."""
    from fullfem.fe.dofs import DofMap
    from fullfem.fe.material import spec_matrix
    from fullfem.fe.problem import Problem
    from fullfem.mesh.hexmesh import block_mesh
    from surrogate.hill import isometric_equilibrium
    from surrogate.params import load_parameter_set
    ps = load_parameter_set()
    mesh = block_mesh(10.0, 10.0, 20.0, 1, 1, 2)
    bc = DofMap(mesh.n_nodes)
    bc.fix(mesh.nodes_where(2, 0.0))
    grip = bc.rigid_section(mesh.nodes_where(2, 20.0))
    prob = Problem(mesh, bc, matrix=spec_matrix(ps.matrix), fibre_params=[ps.fibres["fast"]])
    prob.set_ce_state(isometric_equilibrium(ps.fibres["fast"].packed())[0])
    prob.set_displacement(grip, 0.0)
    prob.step(dt=1e-3, activation=1.0)


def compile_fe_kernels() -> float:
    """Compile the FE kernels into numba's cache, or load them from it, holding
    :func:`cache_lock` meanwhile; returns the seconds it took."""
    t0 = time.perf_counter()
    with cache_lock():
        _tiny_step()
    return time.perf_counter() - t0
