"""Compile the surrogate's numba kernels ahead of use: tiny calls of the public API.

The analysis of a pipeline run (fits, calibration, cross-validation, the OpenSim / MuJoCo
check) calls the surrogate's kernels (:mod:`surrogate.timestep`, :mod:`surrogate.steady_fast`,
:mod:`surrogate.batch`, :mod:`surrogate.hill`); from an empty numba cache their compilation
costs about 10 s. :func:`compile_surrogate_kernels` makes the same calls with the same argument
types on tiny inputs, so a process can pay that while it waits for something else (the pipeline
does it while its Dask workers compile the FE kernels and start their cases).

Examples
--------
>>> from surrogate.warmup import compile_surrogate_kernels
>>> compile_surrogate_kernels() >= 0.0               # seconds it took (compiled or loaded)
True
"""
from __future__ import annotations

import time

import numpy as np

__all__ = ["compile_surrogate_kernels"]


def compile_surrogate_kernels() -> float:
    """One call of each kernel path the analysis takes, on the shipped parameters: a two-unit
    bundle with the matrix in parallel (isometric state, steady curve, one load clamp, load-clamp
    lengths in parallel, an isovelocity step), a :class:`surrogate.batch.MuscleBatch` steady
    stress, the Hill hyperbola on an array and a float, the force-length and force-velocity laws
    and the matrix's uniaxial stress; returns the seconds it took."""
    from .batch import MuscleBatch
    from .bundle import HillBundle
    from .hill import f_l, f_v, hill_hyperbola, isometric_equilibrium
    from .matrix1d import matrix_uniaxial
    from .params import load_parameter_set
    t0 = time.perf_counter()
    ps = load_parameter_set()
    hb = HillBundle.from_types(ps, {"fast": 0.5, "slow": 0.5}).with_matrix(ps.matrix)
    hb.fv_curve([0.5])
    hb.load_clamp(0.5, duration_s=2e-3, dt_s=1e-3)
    hb.load_clamp_lengths([0.3, 0.6], duration_s=2e-3, dt_s=1e-3)
    hb.isovelocity(0.1, duration_s=2e-3, dt_s=1e-3)
    MuscleBatch.from_bundle(hb).steady_stress(1.0, 0.0, 1.0)
    hill_hyperbola(np.array([0.1, 0.5]), 4.0)
    hill_hyperbola(0.5, 4.0)
    p = hb.P[0]
    isometric_equilibrium(p)
    f_l(1.0, p)
    f_v(0.1, p)
    matrix_uniaxial(1.0, hb.packed_matrix)
    return time.perf_counter() - t0
