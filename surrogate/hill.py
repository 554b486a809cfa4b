"""The Hill three-element fibre law (docs/theory.md section 1): scalar numba kernels.

This is the one implementation of the law in the project; the FE material in
``fullfem`` calls these kernels. Every kernel takes the packed parameter vector
``p`` of :meth:`surrogate.params.FibreParams.packed` (stresses in kPa, rates in 1/s).

Conventions
-----------
- ``lf``: fibre (PE) stretch lambda_f = l / L0; ``lm``: CE stretch lambda_m;
  ``ls``: SE stretch lambda_s = ((1+k) lf - lm) / k.
- ``r``: CE stretch rate d(lambda_m)/dt in 1/s, negative when shortening.
- Stresses are nominal (force per undeformed area), kPa.

Force-velocity
--------------
Concentric (rmax < r <= 0), the source's Hill hyperbola with u = r / rmax:
``f_v = (1 - u) / (1 + k_c u)``; ``f_v = 0`` for r <= rmax.

Eccentric (r > 0): the lengthening branch of Thelen (2003, J Biomech Eng
125:70-77, eq. 7), inverted to give force from velocity, with Thelen's curvature
A_f = 1/k_c so that it joins the concentric branch, and asymptote f_len
(``fv_ecc_max``, Thelen's default 1.8). With c = 2 (1 + k_c) r / |rmax|:
``f_v = (f_len - 1 + c f_len) / (f_len - 1 + c)``. f_v is continuous and strictly
increasing for r > rmax; its slope at r = 0+ is twice the concentric slope.

CE update
---------
:func:`ce_update` is the backward-Euler step of the CE: it solves
``P_SE(lambda_s) = P0 a f_l(lm) f_v((lm - lm_old)/dt)`` for the new lm. The
residual is strictly decreasing on the bracket [lm_old + rmax dt, (1+k) lf - k]
whenever ``alpha beta / k > P0 f_len max|f_l'|`` (checked in FibreParams), so the
solution is unique; it is found by Newton safeguarded with bisection. Where the
equation leaves lm undetermined (a f_l = 0 with the SE slack) the update takes
the limit a -> 0+: the SE just at its slack length if the CE can get there at
its maximal rate, otherwise the CE shortening at rmax.
"""
from __future__ import annotations

import math

from numba import njit

from .params import ALPHA, BETA, FECC, K, KC, LMIN, LOPT, P0, RMAX

# Convergence of the CE update: |residual| <= RES_TOL * P0.
RES_TOL = 1e-13
MAX_ITER = 200


@njit(cache=True)
def activation(t, t0, t1, S, a0=0.0, a1=1.0):
    """f_a(t) of docs/theory.md section 1: rise from a0 after t0, decay after t1 (t, t0, t1 in s)."""
    if t <= t0:
        return a0
    if t <= t1:
        return a0 + (a1 - a0) * (1.0 - math.exp(-S * (t - t0)))
    h1 = 1.0 - math.exp(-S * (t1 - t0))
    return a0 + (a1 - a0) * h1 * math.exp(-S * (t - t1))


@njit(cache=True)
def f_l(lm, p):
    """Force-length factor and its derivative d f_l / d lm.

    Written as y exp((1 - y^2)/2) with y = (lm - lmin)/(lopt - lmin), which is the
    docs/theory.md section 1's formula rearranged; 0 for lm <= lmin, maximum 1 at lm = lopt.
    """
    w = p[LOPT] - p[LMIN]
    y = (lm - p[LMIN]) / w
    if y <= 0.0:
        return 0.0, 0.0
    e = math.exp(0.5 * (1.0 - y * y))
    return y * e, (1.0 - y * y) * e / w


@njit(cache=True)
def hill_hyperbola(u, kc):
    """The concentric Hill hyperbola (1 - u) / (1 + k_c u), the one place it is written.

    u = V / Vmax gives P / P0 (f_v with u = r / rmax); u = P / P0 gives V / Vmax (its inverse).
    Scalars or arrays.

    >>> float(hill_hyperbola(0.0, 4.0)), float(hill_hyperbola(1.0, 4.0)), round(float(hill_hyperbola(0.5, 4.0)), 4)
    (1.0, 0.0, 0.1667)
    """
    return (1.0 - u) / (1.0 + kc * u)


@njit(cache=True)
def f_v(r, p):
    """Force-velocity factor and its derivative d f_v / d r (r in 1/s)."""
    rmax = p[RMAX]
    kc = p[KC]
    if r <= 0.0:
        if r <= rmax:
            return 0.0, 0.0
        u = r / rmax
        d = 1.0 + kc * u
        return hill_hyperbola(u, kc), (1.0 + kc) / (-rmax * d * d)
    fl_ = p[FECC]
    s = 2.0 * (1.0 + kc) / (-rmax)
    c = s * r
    d = fl_ - 1.0 + c
    return (fl_ - 1.0 + c * fl_) / d, s * (fl_ - 1.0) * (fl_ - 1.0) / (d * d)


@njit(cache=True)
def f_v_inverse(fv, p):
    """CE stretch rate r (1/s) at which f_v(r) = fv; rmax for fv <= 0, +inf for fv >= f_len."""
    rmax = p[RMAX]
    kc = p[KC]
    if fv <= 0.0:
        return rmax
    if fv <= 1.0:
        return rmax * hill_hyperbola(fv, kc)
    fl_ = p[FECC]
    if fv >= fl_:
        return math.inf
    c = (fl_ - 1.0) * (fv - 1.0) / (fl_ - fv)
    return c * (-rmax) / (2.0 * (1.0 + kc))


@njit(cache=True)
def p_se(ls, p):
    """SE stress (kPa) and d P_SE / d lambda_s; slack (0) for lambda_s <= 1."""
    if ls <= 1.0:
        return 0.0, 0.0
    e = math.exp(p[ALPHA] * (ls - 1.0))
    return p[BETA] * (e - 1.0), p[ALPHA] * p[BETA] * e


@njit(cache=True)
def p_se_inverse(stress, p):
    """SE stretch at which P_SE = stress (kPa, >= 0)."""
    if stress <= 0.0:
        return 1.0
    return 1.0 + math.log1p(stress / p[BETA]) / p[ALPHA]


@njit(cache=True)
def p_pe(lf, p):
    """PE stress 4 P0 (lf - 1)^2 (kPa) for lf > 1, and its derivative."""
    if lf <= 1.0:
        return 0.0, 0.0
    d = lf - 1.0
    return 4.0 * p[P0] * d * d, 8.0 * p[P0] * d


@njit(cache=True)
def _ce_residual(x, c, lm_old, dt, a, p):
    """R(x) = P_SE - P_CE at CE increment x = lm - lm_old, and dP_SE/dls, dP_CE/dx, P_SE."""
    k = p[K]
    se, dse = p_se((c - x) / k, p)
    fl, dfl = f_l(lm_old + x, p)
    fv, dfv = f_v(x / dt, p)
    ap0 = a * p[P0]
    ce = ap0 * fl * fv
    dce = ap0 * (dfl * fv + fl * dfv / dt)
    return se - ce, dse, dce, se


# exp((1 - y^2) / 2) >= _FL_FLOOR for 0 < y <= 3: a lower bound of f_l / y there
_FL_FLOOR = 0.0183


@njit(cache=True)
def _surely_root_below_slack(xhi, c, lm_old, dt, a, p):
    """True when bounds without exp show R(xhi) < 0 (the CE outpulls the just-slack SE), so
    ce_increment can skip evaluating R there; False means: evaluate it."""
    k = p[K]
    d = (c - xhi) / k - 1.0                  # SE strain at xhi: 0 up to round-off
    y = (lm_old + xhi - p[LMIN]) / (p[LOPT] - p[LMIN])
    if not (d < 1e-6 and 0.0 < y <= 3.0):
        return False
    r = xhi / dt
    if r > 0.0:
        fv_lo = 1.0                          # eccentric branch: f_v >= 1
    elif r > p[RMAX]:
        fv_lo = (1.0 - r / p[RMAX]) / (1.0 + p[KC])
    else:
        return False
    se_hi = p[BETA] * (2.0 * p[ALPHA] * max(d, 0.0) + 1e-15)   # P_SE(1 + d), round-off included
    return 0.5 * a * p[P0] * _FL_FLOOR * y * fv_lo > se_hi


@njit(cache=True)
def ce_update(lf, lm_old, dt, a, p, lm_guess=math.nan):
    """Backward-Euler CE update at fibre stretch ``lf`` (new time).

    Parameters
    ----------
    lf : fibre stretch at the new time
    lm_old : CE stretch at the old time
    dt : time step, s (> 0)
    a : activation f_a at the new time, in [0, 1]
    p : packed fibre parameters
    lm_guess : optional starting value of the new CE stretch (e.g. the last Newton
        iterate's trial state in the FE); used when it lies inside the bracket of the
        unique solution, so it changes the iteration count, not the result (to RES_TOL)

    Returns
    -------
    lm : new CE stretch
    stress : fibre stress P_PE(lf) + P_SE(lambda_s), kPa
    dstress : d stress / d lf consistent with the update, kPa
    iters : Newton iterations used, or -1 if the update did not converge

    Examples
    --------
    >>> from surrogate.params import load_fibre_params
    >>> p = load_fibre_params()["fast"].packed()
    >>> lm0, s0 = isometric_equilibrium(p)          # steady isometric state at lf = 1
    >>> lm, s, ds, it = ce_update(1.0, lm0, 1e-3, 1.0, p)
    >>> abs(lm - lm0) < 1e-12, round(s / 145.0, 4)
    (True, 0.9979)
    """
    x, stress, dstress, iters = ce_increment(lf, lm_old, dt, a, p, lm_guess - lm_old)
    return lm_old + x, stress, dstress, iters


@njit(cache=True)
def ce_increment(lf, lm_old, dt, a, p, x_guess=math.nan):
    """:func:`ce_update` returning the CE increment x = lm - lm_old instead of lm.

    The increment keeps full relative precision at tiny dt (lm_old + x may not).
    ``x_guess``: optional starting increment (used inside the bracket only).
    """
    k = p[K]
    pe, dpe = p_pe(lf, p)
    if a < 0.0:
        a = 0.0
    c = (1.0 + k) * lf - lm_old          # lambda_s = (c - x) / k
    xlo = p[RMAX] * dt                   # CE at its maximal shortening rate
    xhi = c - k                          # SE at its slack length
    if xlo >= xhi:                       # SE slack even at maximal shortening
        return xlo, pe, dpe, 0
    # R(xhi) >= 0 (a f_l = 0: no root; the limit a -> 0+, SE just slack), tested exactly where
    # cheap bounds leave it open
    if a <= 0.0 or lm_old + xhi <= p[LMIN]:
        return xhi, pe, dpe, 0
    if not _surely_root_below_slack(xhi, c, lm_old, dt, a, p) and _ce_residual(xhi, c, lm_old, dt, a, p)[0] >= 0.0:
        return xhi, pe, dpe, 0
    # Start from the guess, the isometric (x = 0) or the bracket midpoint.
    if xlo < x_guess < xhi:
        x = x_guess
    else:
        x = 0.0 if (xlo < 0.0 < xhi) else 0.5 * (xlo + xhi)
    lo = xlo
    hi = xhi
    it = 0
    converged = False
    tol = RES_TOL * p[P0]
    evaluated = False                    # R and its derivatives are those of the last x
    while it < MAX_ITER:
        it += 1
        res, dse, dce, se_stress = _ce_residual(x, c, lm_old, dt, a, p)
        evaluated = True
        if abs(res) <= tol:
            converged = True
            break
        if res > 0.0:
            lo = x
        else:
            hi = x
        if hi - lo <= 4e-16 * max(abs(lo), abs(hi)):
            converged = abs(res) <= 1e3 * tol
            break
        dres = -dse / k - dce
        xn = x - res / dres if dres < 0.0 else 0.5 * (lo + hi)
        if not (lo < xn < hi):
            xn = 0.5 * (lo + hi)
        x = xn
        evaluated = False
    if not evaluated:
        res, dse, dce, se_stress = _ce_residual(x, c, lm_old, dt, a, p)
    # Series stiffness of SE (d P_SE/d lf = dse (1+k)/k) and CE (dce): consistent tangent.
    if dse <= 0.0:
        dser = 0.0
    else:
        dser = (1.0 + k) * dse * dce / (dse + k * dce)
    return x, pe + se_stress, dpe + dser, it if converged else -1


@njit(cache=True)
def steady_unit(lf, v, a, p):
    """Steady state of one unit at fibre stretch ``lf`` moving at ``v`` = d(lf)/dt (L0/s).

    At steady motion the SE stretch is constant, so the CE rate is r = (1+k) v and
    P_SE(lambda_s) = P0 a f_l(lm) f_v(r) with lm = (1+k) lf - k lambda_s.

    Returns
    -------
    stress : fibre stress P_PE + P_SE, kPa
    lm : CE stretch
    """
    k = p[K]
    pe = p_pe(lf, p)[0]
    cap = a * p[P0] * f_v((1.0 + k) * v, p)[0]      # CE force per unit f_l
    c = (1.0 + k) * lf
    if cap <= 0.0:
        return pe, c - k
    # Newton on h(ls) = ls - 1 - log1p(cap f_l(lm) / beta) / alpha from the slack length;
    # h' >= 1 - k cap max|f_l'| / (alpha beta) > 0 (the FibreParams uniqueness rule).
    lmin = p[LMIN]
    invw = 1.0 / (p[LOPT] - lmin)
    inva = 1.0 / p[ALPHA]
    beta = p[BETA]
    ls = 1.0
    for _ in range(50):
        y = (c - k * ls - lmin) * invw
        if y < 0.0:
            y = 0.0
        e = math.exp(0.5 * (1.0 - y * y))
        q = cap * y * e
        h = ls - 1.0 - math.log1p(q / beta) * inva
        dh = 1.0 + k * cap * (1.0 - y * y) * e * invw * inva / (beta + q)
        step = h / dh
        ls -= step
        if abs(step) <= 1e-8:          # quadratic convergence: the error is now ~1e-16
            break
    if ls <= 1.0:
        return pe, c - k
    return pe + beta * math.expm1(p[ALPHA] * (ls - 1.0)), c - k * ls


@njit(cache=True)
def isometric_equilibrium(p, lf=1.0, a=1.0):
    """CE stretch and fibre stress (kPa) of the isometric steady state at ``lf``."""
    s, lm = steady_unit(lf, 0.0, a, p)
    return lm, s


@njit(cache=True)
def ce_rate(lm, lf, a, p):
    """State-derivative form: d(lambda_m)/dt at CE stretch ``lm`` and fibre stretch ``lf``.

    Inverts f_v at f_v = P_SE / (P0 a f_l(lm)). Returns rmax when the SE is slack and
    +inf where the CE cannot hold the SE force (a f_l = 0 with P_SE > 0, or
    P_SE >= f_len P0 a f_l): the explicit form is singular there; use
    :func:`ce_update` (always well posed) in stiff or passive conditions.
    """
    k = p[K]
    se = p_se(((1.0 + k) * lf - lm) / k, p)[0]
    if se <= 0.0:
        return p[RMAX]
    cap = a * p[P0] * f_l(lm, p)[0]
    if cap <= 0.0:
        return math.inf
    return f_v_inverse(se / cap, p)
