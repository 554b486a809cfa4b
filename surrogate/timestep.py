"""Time stepping of N Hill units in parallel (one length, one velocity): numba kernels.

The units are rigidly coupled: they share the fibre stretch lf; the bundle's nominal
stress is the area-fraction weighted sum of the unit stresses. Each step is the
backward-Euler CE update of every unit (:func:`surrogate.hill.ce_update`), so the
scheme is unconditionally stable; a stress-controlled step solves for lf with a
bracketed Newton on the monotone bundle stress.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from .hill import ce_update
from .matrix1d import matrix_uniaxial
from .params import K, RMAX

MODE_LENGTH = 0   # target is the fibre stretch lf
MODE_STRESS = 1   # target is the bundle nominal stress, kPa


@njit(cache=True)
def bundle_update(lf, lm_old, dt, a, P, phi, lm_new, unit_stress, mat=np.zeros(3)):
    """Stress (kPa) and d stress / d lf of the bundle at stretch lf; fills lm_new, unit_stress.

    ``a`` (n,) is each unit's activation; ``mat`` (see :func:`surrogate.matrix1d.packed_matrix`)
    adds the matrix in parallel. Returns (stress, dstress, ok) with ok False if a unit's CE
    update failed.
    """
    s, ds = matrix_uniaxial(lf, mat)
    ok = True
    for j in range(P.shape[0]):
        lm, sj, dsj, it = ce_update(lf, lm_old[j], dt, a[j], P[j])
        if it < 0:
            ok = False
        lm_new[j] = lm
        unit_stress[j] = sj
        s += phi[j] * sj
        ds += phi[j] * dsj
    return s, ds, ok


@njit(cache=True)
def solve_stretch_for_stress(target, lf_guess, lm_old, dt, a, P, phi, lm_new, unit_stress,
                             mat=np.zeros(3)):
    """Fibre stretch at which the bundle stress equals ``target`` (kPa > 0); ``a`` (n,) per unit.

    The bundle stress is non-decreasing in lf; it is 0 below the stretch where every
    SE is slack. Returns (lf, iterations) with iterations = -1 on failure.
    """
    n = P.shape[0]
    # Lower bracket: every SE slack even with the CE at its maximal shortening rate (the
    # matrix, if any, is then in compression).
    lo = lf_guess
    for j in range(n):
        k = P[j, K]
        lo = min(lo, (lm_old[j] + P[j, RMAX] * dt + k) / (1.0 + k))
    hi = lf_guess
    s, ds, ok = bundle_update(hi, lm_old, dt, a, P, phi, lm_new, unit_stress, mat)
    step = 1e-3
    while s < target:
        lo = max(lo, hi)
        hi += step
        step *= 2.0
        s, ds, ok = bundle_update(hi, lm_old, dt, a, P, phi, lm_new, unit_stress, mat)
        if step > 1e3:
            return hi, -1
    tol = 1e-12 * max(target, 1.0)
    lf = hi                      # s, ds, ok (and lm_new, unit_stress) are those at hi already
    for it in range(1, 200):
        if it > 1:
            s, ds, ok = bundle_update(lf, lm_old, dt, a, P, phi, lm_new, unit_stress, mat)
        res = s - target
        if abs(res) <= tol and ok:
            return lf, it
        if res > 0.0:
            hi = lf
        else:
            lo = lf
        if hi - lo <= 4e-16 * abs(hi):
            return lf, it if (abs(res) <= 1e3 * tol and ok) else -1
        lfn = lf - res / ds if ds > 0.0 else 0.5 * (lo + hi)
        if not (lo < lfn < hi):
            lfn = 0.5 * (lo + hi)
        lf = lfn
    return lf, -1


@njit(cache=True)
def run(t, mode, target, act, lf0, lm0, P, phi, mat=np.zeros(3)):
    """Integrate a bundle over the time grid ``t`` (s).

    Parameters
    ----------
    t : (nt,) times; the state at t[0] is (lf0, lm0)
    mode : (nt,) MODE_LENGTH or MODE_STRESS for the step ending at t[i]
    target : (nt,) prescribed lf or bundle stress (kPa) at t[i]
    act : (nt, n) activation of every unit at t[i]
    lf0, lm0 : initial fibre stretch and CE stretches (n,)
    P, phi : packed unit parameters (n, 9) and area fractions (n,)
    mat : matrix in parallel (:func:`surrogate.matrix1d.packed_matrix`), default none

    Returns
    -------
    lf (nt,), stress (nt,), unit_stress (nt, n), lm (nt, n), failed_step (-1 if none)
    """
    nt = t.shape[0]
    n = P.shape[0]
    lf = np.empty(nt)
    stress = np.empty(nt)
    us = np.empty((nt, n))
    lm = np.empty((nt, n))
    lf[0] = lf0
    lm[0] = lm0
    # State at t[0]: stresses of the given configuration with the CE held (dt -> 0 limit).
    s0, _, _ = bundle_update(lf0, lm0, 1e-12, act[0], P, phi, lm[0].copy(), us[0], mat)
    stress[0] = s0
    for i in range(1, nt):
        dt = t[i] - t[i - 1]
        if mode[i] == MODE_LENGTH:
            s, _, ok = bundle_update(target[i], lm[i - 1], dt, act[i], P, phi, lm[i], us[i], mat)
            lf[i] = target[i]
            stress[i] = s
            if not ok:
                return lf, stress, us, lm, i
        else:
            x, it = solve_stretch_for_stress(target[i], lf[i - 1], lm[i - 1], dt, act[i], P, phi,
                                             lm[i], us[i], mat)
            lf[i] = x
            s = matrix_uniaxial(x, mat)[0]
            for j in range(n):
                s += phi[j] * us[i, j]
            stress[i] = s
            if it < 0:
                return lf, stress, us, lm, i
    return lf, stress, us, lm, -1


@njit(parallel=True, cache=True)
def run_many(t, mode, targets, act, lf0, lm0, P, phi, mat=np.zeros(3)):
    """:func:`run` for each row of ``targets`` (m, nt), in parallel over the rows (same time
    grid, modes, activation and start). Returns the fibre stretches lf (m, nt) and each run's
    failed step (m,) (-1 if none); each row equals :func:`run` of that row bit for bit."""
    m, nt = targets.shape
    lf = np.empty((m, nt))
    failed = np.empty(m, np.int64)
    for i in prange(m):
        lfi, _, _, _, f = run(t, mode, targets[i], act, lf0, lm0, P, phi, mat)
        lf[i] = lfi
        failed[i] = f
    return lf, failed
