"""Random-input property check of the CE update (used by the tests and the benchmark).

For seeded random inputs (fibre stretch, old CE stretch, time step over ten
decades, activation with exact zeros and ones, fast and slow parameters) it checks
that :func:`surrogate.hill.ce_update` converged, that the series equilibrium
residual |P_SE - P_CE| / P0 is tiny, and that the returned tangent equals a
Richardson-extrapolated central finite difference of the returned stress (at step
sizes h and h/10, the better of the two), relative
to max(|tangent|, P0) (P0 is the stiffness scale in kPa per unit stretch). Inputs
whose difference stencil straddles a kink of the law (r = 0, r = rmax, SE slack,
lf = 1, lm = lambda_min) are counted and skipped.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from .hill import ce_increment, f_l, f_v, p_pe, p_se
from .params import K, LMIN, P0, RMAX


def random_inputs(n: int, seed: int = 0):
    """(lf, lm_old, dt_s, a) arrays of n seeded random CE-update inputs."""
    rng = np.random.default_rng(seed)
    lf = rng.uniform(0.6, 1.5, n)
    lm_old = rng.uniform(0.3, 1.5, n)
    dt = 10.0 ** rng.uniform(-8.0, 1.0, n)
    a = rng.uniform(0.0, 1.0, n)
    pick = rng.uniform(size=n)
    a[pick < 0.1] = 0.0
    a[(pick >= 0.1) & (pick < 0.2)] = 1.0
    return lf, lm_old, dt, a


@njit(cache=True)
def _branch(lf, x, lm_old, dt, p):
    """Integer code of the smooth piece the solution lies on (kinks between pieces)."""
    k = p[K]
    lm = lm_old + x
    r = x / dt
    ls = ((1.0 + k) * lf - lm) / k
    code = 0
    if r > 0.0:
        code += 1
    if r <= p[RMAX] * (1.0 + 1e-12):
        code += 2
    if ls <= 1.0:
        code += 4
    if lf <= 1.0:
        code += 8
    if lm <= p[LMIN]:
        code += 16
    return code


@njit(parallel=True, cache=True)
def check_ce_update(lf, lm_old, dt, a, P, idx, h_rel):
    """Per input: iterations, normalised residual, tangent relative error, FD usable flag."""
    n = lf.shape[0]
    iters = np.empty(n, np.int64)
    res = np.empty(n)
    derr = np.empty(n)
    fd_ok = np.empty(n, np.bool_)
    for i in prange(n):
        p = P[idx[i]]
        k = p[K]
        x, s, ds, it = ce_increment(lf[i], lm_old[i], dt[i], a[i], p)
        iters[i] = it
        # Series equilibrium residual (zero on both sides where the SE is slack).
        ls = ((1.0 + k) * lf[i] - lm_old[i] - x) / k
        se = p_se(ls, p)[0]
        ce = a[i] * p[P0] * f_l(lm_old[i] + x, p)[0] * f_v(x / dt[i], p)[0]
        res[i] = abs(se - ce) / p[P0]
        pe = p_pe(lf[i], p)[0]
        res[i] = max(res[i], abs(s - pe - se) / p[P0])
        h = h_rel * max(1.0, abs(lf[i]))
        b0 = _branch(lf[i], x, lm_old[i], dt[i], p)
        fd_ok[i] = True
        derr[i] = np.inf
        # Richardson-extrapolated central differences (error O(h^4)) at two step sizes:
        # a correct tangent matches at one of them, a wrong one at neither.
        for hs in (h, 0.1 * h):
            xp, sp, dsp, itp = ce_increment(lf[i] + hs, lm_old[i], dt[i], a[i], p)
            xm, sm, dsm, itm = ce_increment(lf[i] - hs, lm_old[i], dt[i], a[i], p)
            sp2 = ce_increment(lf[i] + 0.5 * hs, lm_old[i], dt[i], a[i], p)[1]
            sm2 = ce_increment(lf[i] - 0.5 * hs, lm_old[i], dt[i], a[i], p)[1]
            if hs == h:
                fd_ok[i] = (b0 == _branch(lf[i] + hs, xp, lm_old[i], dt[i], p)
                            and b0 == _branch(lf[i] - hs, xm, lm_old[i], dt[i], p))
            fd = (4.0 * (sp2 - sm2) / hs - (sp - sm) / (2.0 * hs)) / 3.0
            # Relative to |tangent|, floored by the stiffness scale P0 (kPa per unit stretch).
            derr[i] = min(derr[i], abs(fd - ds) / max(abs(ds), p[P0]))
    return iters, res, derr, fd_ok


def ce_update_property_check(n: int, seed: int = 0, params=None, h_rel: float = 1e-6) -> dict:
    """Run the check on n random inputs; returns a summary dict (counts and worst values)."""
    from .params import load_fibre_params, pack
    units = list((params or load_fibre_params()).values())
    P = pack(units)
    lf, lm_old, dt, a = random_inputs(n, seed)
    idx = np.random.default_rng(seed + 1).integers(0, len(units), n)
    iters, res, derr, fd_ok = check_ce_update(lf, lm_old, dt, a, P, idx, h_rel)
    conv = iters >= 0
    return {
        "n": n,
        "not_converged": int((~conv).sum()),
        "max_iterations": int(iters.max()),
        "mean_iterations": float(iters[conv].mean()),
        "max_residual_over_P0": float(res[conv].max()),
        "fd_checked": int(fd_ok.sum()),
        "fd_skipped_at_kinks": int((~fd_ok).sum()),
        "max_tangent_rel_error": float(derr[fd_ok].max()),
        "worst_tangent_input": [float(x[fd_ok][np.argmax(derr[fd_ok])]) for x in (lf, lm_old, dt, a)],
    }
