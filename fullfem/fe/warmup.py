"""Compile the FE kernels once per numba cache, shared between processes: file locks in the cache folder.

An empty numba cache costs about half a minute of compilation for the element kernel
(:func:`fullfem.fe.element.element_lanes` and the functions it calls through function pointers,
:data:`fullfem.fe.element.KERNEL_PARTS`). Processes that share a cache folder (the Dask workers of
one machine inherit ``NUMBA_CACHE_DIR``) share that work: :func:`compile_fe_kernels` takes each
part that no other process is compiling (a non-blocking lock per part), compiles it into the
cache, then waits for the parts the others took and loads them; the rest (a tiny step of the
shipped model) under one lock, so it too is compiled once. Two processes starting together
finished the parts in 17.9 s against about 20 s for one (on 2 cores, where each part compiled
more slowly beside the other); from a filled cache the kernel loads in about 2 s.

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

__all__ = ["compile_fe_kernels", "compile_kernel_parts", "cache_lock"]

LOCK_NAME = ".fibre_fem_hill_fe_kernels.lock"


def _lock_file(name: str):
    """An open file in numba's cache folder (``NUMBA_CACHE_DIR``, else the temp dir) to lock, or
    None where the folder cannot be written or ``fcntl`` is missing (Windows: no locks)."""
    folder = Path(os.environ.get("NUMBA_CACHE_DIR") or tempfile.gettempdir())
    try:
        import fcntl  # noqa: F401
        folder.mkdir(parents=True, exist_ok=True)
        return open(folder / name, "a")
    except (ImportError, OSError):
        return None


@contextlib.contextmanager
def cache_lock(name: str = LOCK_NAME):
    """An exclusive lock on file ``name`` in numba's cache folder, waiting for it; no lock where
    the folder cannot be written or ``fcntl`` is missing."""
    fh = _lock_file(name)
    if fh is None:
        yield
        return
    import fcntl
    try:
        fcntl.flock(fh, fcntl.LOCK_EX)
        yield
    finally:
        fh.close()                                    # releases the lock


class _NoLock:
    def close(self):
        pass


def _try_lock(name: str):
    """The open, locked file ``name`` if no other process holds its lock, else None (without
    locks, a stand-in: then this process compiles every part itself); ``close()`` releases it."""
    fh = _lock_file(name)
    if fh is None:
        return _NoLock()
    import fcntl
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return fh
    except OSError:
        fh.close()
        return None


def compile_kernel_parts() -> list[str]:
    """Each part of :data:`fullfem.fe.element.KERNEL_PARTS` that no other process is compiling,
    compiled into the cache (or loaded) while holding its lock; then the others waited for
    (their locks) and loaded. Returns the parts this process compiled or loaded first."""
    from fullfem.fe.element import KERNEL_PARTS, compile_kernel_part
    mine, theirs = [], []
    for name in KERNEL_PARTS:
        fh = _try_lock(f"{LOCK_NAME}.{name}")
        if fh is None:
            theirs.append(name)
            continue
        try:
            compile_kernel_part(name)
            mine.append(name)
        finally:
            fh.close()
    for name in theirs:
        with cache_lock(f"{LOCK_NAME}.{name}"):       # the process compiling it has finished
            compile_kernel_part(name)                 # now loaded from the cache
    return mine


def _tiny_step() -> None:
    """A 1 x 1 x 2 block of the shipped model (shipped matrix, fast fibres, full stretch, mean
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
    """Compile the FE kernels into numba's cache, or load them from it: the kernel's parts shared
    with other processes (:func:`compile_kernel_parts`), then a tiny step under
    :func:`cache_lock` (the functions a problem needs besides); returns the seconds it took."""
    t0 = time.perf_counter()
    compile_kernel_parts()
    with cache_lock():
        _tiny_step()
    return time.perf_counter() - t0
