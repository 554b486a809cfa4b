"""Total-Lagrangian trilinear hex8 with Q1/P0 mean dilatation: numba element kernels.

Each element minimises (for a given CE state)
``Pi_e = int_Ve [W_g(F) + psi_fib(lambda_f)] dV + V_e U(theta_e)`` with
``theta_e = v_e / V_e`` the current over reference element volume
(Simo, Taylor & Pister 1985); see :mod:`fullfem.fe.material` for the split of the
laws. The internal force is the gradient of Pi_e, the tangent its Hessian, so
the tangent is symmetric (apart from the fibre CE term, whose algorithmic
tangent is the exact derivative of the residual and is symmetric too):

- f_e = sum_q w_q [P_q : B_q],  P = sum_a g_a dI_a/dF with g_J += U'(theta)
- K_e = sum_q w_q B_q^T A_q B_q + U''(theta) / V_e  G G^T,  G = dv_e/du_e

with 2x2x2 Gauss points, w_q = det(dX/dxi) (weights 1). Element dof order is
node-major: 3 a + i for node a (VTK order) and component i.

Units: X, u in um, stress in kPa, forces in nN, stiffness in nN/um.
"""
from __future__ import annotations

import contextlib
import functools
import warnings

import numpy as np
from numba import njit, prange, types
from numba.core.compiler import Compiler
from numba.core.errors import NumbaExperimentalFeatureWarning
from numba.core.types.function_type import CompileResultWAP
from numba.experimental import structref

from surrogate.hill import ce_update

from fullfem.fe.material import (fibre_stretch, fibre_stretch_full, full_stretch_parts, gauss_energy_derivs,
                                 spec_law_derivs, vol_energy_derivs)

# volumetric treatment of the element (``vol_mode`` of the kernels)
VOLUMETRIC = {"mean_dilatation": 0, "full_integration": 1}
DEFAULT_VOLUMETRIC = "mean_dilatation"

# parallel tasks of element_loop at most (each allocates its work arrays once)
MAX_TASKS = 64

# columns of the per-Gauss-point output array gp_out (m, 8, N_GP_OUT)
GP_J, GP_LF, GP_PFIB = 0, 1, 2
N_GP_OUT = 3


# ----------------------------------------------------------------------------- SIMD across elements
# element_lanes evaluates W elements at once, W the trailing (lane) axis of its work arrays: every
# tensor operation has an innermost loop over the lanes, which LLVM turns into vector
# instructions. W is read from the arrays at run time on purpose: with a compile-time trip count
# LLVM unrolls the lane loops fully and then leaves them scalar. The node and axis loops around
# them in element_lanes' tangent loops and the kinematics take their trip counts (24, 8, 3) from
# the arrays too: LLVM then does not unroll the nests into copies of the vectorised lane loop,
# which cost compile time (element_lanes 4.6 -> 4.0 s, kinematics 1.5 -> 1.0 s from an empty
# cache) and no run time (source bundle and fibre tangents level in alternating runs). The point
# and tangent functions keep their constant loops: there the unrolled nests ran about 3 % faster.
# The matrix-law and CE point functions are called lane by lane; a lane group of the shipped model
# only (shipped matrix, mean dilatation, full fibre stretch) runs them without the per-lane law dispatch and its scratch
# vectors (:func:`_spec_full_point_lanes`, the same operations): source bundle, two threads, a
# residual 18.9-19.3 against 26.5-27.8 ms, a tangent 64-67 against 74-76 ms (kernel alone). Such a
# group also leaves out of dI/dF, P, E and A the terms that are exact zeros there (g[1], row and
# column 1 of H, H[3, :3]: no C, I2 or D[1]), the sums in their order, so again bit for bit:
# residual 16.4-17.0 against 18.4-19.0 ms, tangent 58.6-61.0 against 65.4-68.0 ms.
LANES = 128
# A lane group of 128 elements (at most: :func:`lane_width`) spreads the fixed cost of the
# hundreds of short lane loops of every Gauss point over more elements: source bundle tangent
# assembly, two threads, 89 ms against 96 ms for 32 lanes and 92 ms for 256 (the work arrays of
# 256 lanes outgrow the 2 MB L2 cache); lanes compute independently, so results are the same
# bit for bit whatever the width.
# No fast-math, not even FMA contraction: with it the compiled lane kernel rounded differently
# when freshly compiled and when loaded from numba's cache (element forces by ~1e-12 relative),
# so results depended on the state of the cache (a Dask worker compiling afresh against a serial
# run reading the cache); contraction was worth 5-7 % of a tangent evaluation.


@njit(cache=True)
def lane_width(n):
    """Lanes of the work arrays for a run of ``n`` elements: its lane groups (of at most
    :data:`LANES`) balanced, rounded up to a multiple of 8, so a short run (a fibre's chunk of 48
    elements) computes few padding lanes.

    >>> [int(lane_width(n)) for n in (5, 48, 128, 129, 1531)]
    [8, 48, 128, 72, 128]
    """
    groups = max(1, (n + LANES - 1) // LANES)
    return max(8, min(LANES, ((n + groups - 1) // groups + 7) // 8 * 8))


@njit(cache=True)
def _det3_lanes(a, det):
    """det[w] = determinant of a[:, :, w]."""
    for w in range(a.shape[2]):
        det[w] = (a[0, 0, w] * (a[1, 1, w] * a[2, 2, w] - a[1, 2, w] * a[2, 1, w])
                  + a[0, 1, w] * (a[1, 2, w] * a[2, 0, w] - a[1, 0, w] * a[2, 2, w])
                  + a[0, 2, w] * (a[1, 0, w] * a[2, 1, w] - a[1, 1, w] * a[2, 0, w]))


@njit(cache=True)
def _inv3_lanes(a, out, det):
    """out[:, :, w] = inverse of a[:, :, w]; det[w] = its determinant."""
    for w in range(a.shape[2]):
        c00 = a[1, 1, w] * a[2, 2, w] - a[1, 2, w] * a[2, 1, w]
        c01 = a[1, 2, w] * a[2, 0, w] - a[1, 0, w] * a[2, 2, w]
        c02 = a[1, 0, w] * a[2, 1, w] - a[1, 1, w] * a[2, 0, w]
        d = a[0, 0, w] * c00 + a[0, 1, w] * c01 + a[0, 2, w] * c02
        det[w] = d
        r = 1.0 / d if d != 0.0 else 0.0
        out[0, 0, w] = c00 * r
        out[1, 0, w] = c01 * r
        out[2, 0, w] = c02 * r
        out[0, 1, w] = (a[0, 2, w] * a[2, 1, w] - a[0, 1, w] * a[2, 2, w]) * r
        out[1, 1, w] = (a[0, 0, w] * a[2, 2, w] - a[0, 2, w] * a[2, 0, w]) * r
        out[2, 1, w] = (a[0, 1, w] * a[2, 0, w] - a[0, 0, w] * a[2, 1, w]) * r
        out[0, 2, w] = (a[0, 1, w] * a[1, 2, w] - a[0, 2, w] * a[1, 1, w]) * r
        out[1, 2, w] = (a[0, 2, w] * a[1, 0, w] - a[0, 0, w] * a[1, 2, w]) * r
        out[2, 2, w] = (a[0, 0, w] * a[1, 1, w] - a[0, 1, w] * a[1, 0, w]) * r


@njit(cache=True)
def _add_lane_matrix(Ke, w, sl, data):
    """data[sl[r, c]] += K[r, c] for lane w of the upper block triangle ``Ke`` (blocks a <= b of
    node pairs, the diagonal ones symmetric), K its symmetric completion; ``sl`` sends the
    prescribed rows to one slot that collects them."""
    for a in range(8):
        for i in range(3):
            for k in range(3):
                data[sl[3 * a + i, 3 * a + k]] += Ke[3 * a + i, 3 * a + k, w]
        for b in range(a + 1, 8):
            for i in range(3):
                for k in range(3):
                    x = Ke[3 * a + i, 3 * b + k, w]
                    data[sl[3 * a + i, 3 * b + k]] += x
                    data[sl[3 * b + k, 3 * a + i]] += x


@njit(cache=True)
def lane_scratch(W=LANES, want_K=True):
    """Work arrays of :func:`element_lanes` for ``W`` lanes (allocated once per task of
    :func:`element_loop`); without ``want_K`` the tangent's (E, A, T, Ke) are left out (size 1)."""
    c = 3 if want_K else 1                   # tensor index range of the tangent's arrays
    k = W if want_K else 1
    return (np.empty((8, 8, 3, W)), np.empty((8, 3, 3, W)), np.empty((8, W)), np.empty((3, 3, W)),
            np.empty((3, 3, W)), np.empty((3, 3, W)), np.empty((4, W)), np.empty((4, 4, W)),
            np.empty((4, 3, 3, W)), np.empty((4 if want_K else 1, c, c, k)), np.empty((3, 3, W)),
            np.empty((c, c, c, c, k)), np.empty((8 if want_K else 1, c, c, c, k)), np.empty((24, W)),
            np.empty((24, W)), np.empty((8 * c, 8 * c, k)),
            np.empty((8, 3, W)), np.empty((8, 3, W)), np.empty((3, W)), np.empty((3, W)), np.empty((16, W)),
            np.empty(W, np.int64), np.empty(4), np.empty((4, 4)), np.empty(4), np.empty((4, 4)))


@njit(cache=True)
def _spec_full_point_lanes(q, es, nl, W, detF, I1, I4, dU, a1, a2, fib_of, fib_par, act, lm_old, dt, lm_new,
                           st, g, H, pf, lf):
    """The point functions of Gauss point ``q`` for lanes that all have the shipped matrix (section 3),
    mean dilatation and the full fibre stretch (the shipped model): of g (4, W) and H (4, 4, W) over
    (I1, I2, J, I4) the entries that are not zero for that law (g[0], g[2], g[3], H[0, 0], H[0, 2],
    H[2, 0], H[2, 2], H[3, 3]; :func:`element_lanes` reads no other on this path), fibre stress pf
    and stretch lf, the CE update. The same functions as the
    general path of :func:`element_lanes` (:func:`fullfem.fe.material.spec_law_derivs`,
    :func:`fullfem.fe.material.full_stretch_parts`, :func:`surrogate.hill.ce_update`), so the same
    results bit for bit, without its per-lane law dispatch and scratch vectors; ``a1``, ``a2``: the
    lanes' alpha_m1 (kPa), alpha_m2."""
    for w in range(W):                 # the matrix law, with U'(theta) of the element
        _, g0, g2, h00, h02, h20, h22 = spec_law_derivs(I1[w], detF[w], a1[w], a2[w])
        g[0, w] = g0
        g[2, w] = g2 + dU[w]
        H[0, 0, w] = h00
        H[0, 2, w] = h02
        H[2, 0, w] = h20
        H[2, 2, w] = h22
    for w in range(W):                 # the fibre: lambda_f = sqrt(I4), its CE update
        e = es[min(w, nl - 1)]
        f = fib_of[e]
        p = 0.0
        l_ = 1.0
        g3 = 0.0
        h33 = 0.0
        if f >= 0:
            l_, sg3, sh33 = full_stretch_parts(I4[w])
            lmn, p, dpf, it = ce_update(l_, lm_old[e, q], dt, act[e], fib_par[f], lm_new[e, q])
            if it < 0 and st[w] == 0:
                st[w] = 2
            if w < nl and st[w] != 1:
                lm_new[e, q] = lmn
            g3 = p * sg3
            h33 = dpf * sg3 * sg3 + p * sh33
        elif w < nl and st[w] != 1:
            lm_new[e, q] = lm_old[e, q]
        g[3, w] = g3
        H[3, 3, w] = h33
        pf[w] = p
        lf[w] = l_


# The kernel's compiled functions call one another through function pointers typed by these
# signatures (C-contiguous arrays, int64, float64, bool), so each is compiled once, on its own:
# numba links a called function's code into its caller, and LLVM optimised and emitted it again
# there (element_lanes was compiled a second time inside the parallel loop's gufunc, its wrapper
# and the loop); in one function LLVM's loop passes and its code generator (loop strength
# reduction) took most of a cold start, superlinear in the function's size.
_F8 = (None, types.float64[::1], types.float64[:, ::1], types.float64[:, :, ::1], types.float64[:, :, :, ::1],
       types.float64[:, :, :, :, ::1])
_I8 = (None, types.int64[::1], types.int64[:, ::1])
_INT, _F, _B = types.int64, types.float64, types.boolean
# gauss_point_lanes(q, es, nl, W, shipped, vol_mode, fib_mode, mat_of, mat_law, mat_par, fib_of, fib_par, act,
#   lm_old, dt, lm_new, gp_out, Fw, Fi, C, g, H, D, P, dN, wq, n0w, fn, s, st, g1, H1, sg, sh, fe, G)
POINT_SIGNATURE = types.void(_INT, _I8[1], _INT, _INT, _B, _INT, _INT, _I8[1], _I8[1], _F8[2], _I8[1], _F8[2],
                             _F8[1], _F8[2], _F, _F8[2], _F8[3], _F8[4], _F8[3], _F8[3], _F8[2], _F8[3], _F8[4],
                             _F8[3], _F8[4], _F8[2], _F8[2], _F8[2], _F8[2], _I8[1], _F8[1], _F8[2], _F8[1], _F8[2],
                             _F8[2], _F8[2])
# gauss_kinematics_lanes(q, W, dn_ref, xe, ue, jac, ijac, wq, dN, Fw, s, st)
KINEMATICS_SIGNATURE = types.void(_INT, _INT, _F8[3], _F8[3], _F8[3], _F8[3], _F8[3], _F8[2], _F8[4], _F8[4], _F8[2],
                                  _I8[1])
# gauss_tangent_lanes(q, W, shipped, Fw, C, g, H, D, E, A, T, Ke, dN, wq, n0w, s)
TANGENT_SIGNATURE = types.void(_INT, _INT, _B, _F8[4], _F8[3], _F8[2], _F8[3], _F8[4], _F8[4], _F8[5], _F8[5],
                               _F8[3], _F8[4], _F8[2], _F8[2], _F8[2])


class _DisjointArgsCompiler(Compiler):
    """numba's nopython pipeline for a function whose array arguments never overlap where one is
    written: LLVM is told so (``noalias``) and vectorises the lane loops without run-time overlap
    checks, a smaller function that compiles and runs faster (from an empty cache, one process:
    kinematics 3.3 -> 2.1 s, point 7.2 -> 6.0 s, tangent 4.5 -> 2.7 s; source fibre residual
    0.69 -> 0.64 ms, tangent 2.05 -> 1.96 ms). The Gauss-point functions get the lane work arrays
    (distinct allocations of :func:`lane_scratch`) and the kernel's inputs and outputs, which
    :func:`_chunk_loop` checks do not share memory."""

    def define_pipelines(self):
        self.state.flags.noalias = True
        return super().define_pipelines()


@njit(nogil=True, cache=True, error_model="numpy", pipeline_class=_DisjointArgsCompiler)
def gauss_kinematics_lanes(q, W, dn_ref, xe, ue, jac, ijac, wq, dN, Fw, s, st):
    """Gauss point ``q`` of the lanes of :func:`element_lanes`, pass 1: the Jacobian's
    determinant (the point's weight, into wq[q]), the spatial shape gradients dN[q], F (Fw[q]) and
    det F (s[2]), the element volumes V (s[0]) and v (s[1]) summed; st[w] = 1 where det F <= 0."""
    V, v, detF = s[0], s[1], s[2]
    n8, n3 = dn_ref.shape[1], dn_ref.shape[2]     # 8 nodes, 3 axes, read at run time: no unrolled loop nests
    for i in range(n3):
        for j in range(n3):
            for w in range(W):
                jac[i, j, w] = 0.0
            for a in range(n8):
                d = dn_ref[q, a, j]
                for w in range(W):
                    jac[i, j, w] += xe[a, i, w] * d
    _inv3_lanes(jac, ijac, wq[q])
    for a in range(n8):
        d0, d1, d2 = dn_ref[q, a, 0], dn_ref[q, a, 1], dn_ref[q, a, 2]
        for J in range(n3):
            for w in range(W):
                dN[q, a, J, w] = d0 * ijac[0, J, w] + d1 * ijac[1, J, w] + d2 * ijac[2, J, w]
    for i in range(n3):
        for J in range(n3):
            for w in range(W):
                Fw[q, i, J, w] = 1.0 if i == J else 0.0
            for a in range(n8):
                for w in range(W):
                    Fw[q, i, J, w] += ue[a, i, w] * dN[q, a, J, w]
    _det3_lanes(Fw[q], detF)        # (F's inverse is formed in pass 2)
    for w in range(W):
        if detF[w] <= 0.0:
            st[w] = 1
        V[w] += wq[q, w]
        v[w] += wq[q, w] * detF[w]


def _gauss_point_function(shipped_only: bool):
    """:func:`gauss_point_lanes` compiled for any lane group, or (``shipped_only``) for lane groups
    of the shipped model alone: the general path then is not compiled at all (a closure constant
    numba prunes on)."""
    SHIPPED_ONLY, GENERAL = shipped_only, not shipped_only

    @njit(nogil=True, cache=True, error_model="numpy", pipeline_class=_DisjointArgsCompiler)
    def gauss_point_lanes(q, es, nl, W, shipped, vol_mode, fib_mode, mat_of, mat_law, mat_par, fib_of, fib_par, act,
                          lm_old, dt, lm_new, gp_out, Fw, Fi, C, g, H, D, P, dN, wq, n0w, fn, s, st, g1, H1, sg, sh,
                          fe, G):
        """Gauss point ``q`` of the lanes of :func:`element_lanes` (its work arrays, ``s`` its lane
        scalars): F's inverse and invariants, the point functions (the shipped model's lane by lane
        without dispatch, any other per lane), the CE update, gp_out,
        dI/dF (into D), the first Piola stress (into P) and its share of the element forces fe and of
        G = dv_e/du_e. ``shipped``: every lane has the shipped matrix, mean dilatation and the full
        fibre stretch."""
        detF, dU, I1, I2, I4, pf, lf = s[2], s[4], s[6], s[7], s[8], s[9], s[10]
        a1, a2 = s[12], s[13]              # shipped matrix parameters of the lanes (the shipped-model path)
        Fq = Fw[q]
        _inv3_lanes(Fq, Fi, detF)
        for w in range(W):
            I1[w] = 0.0
            I4[w] = 0.0
        if SHIPPED_ONLY or shipped:    # no I2 (the shipped matrix law is a function of I1 and J): no C
            for i in range(3):
                for J in range(3):
                    for w in range(W):
                        I1[w] += Fq[i, J, w] * Fq[i, J, w]
        else:
            for w in range(W):
                I2[w] = 0.0
            for i in range(3):
                for J in range(3):
                    for w in range(W):
                        I1[w] += Fq[i, J, w] * Fq[i, J, w]
                        C[i, J, w] = (Fq[0, i, w] * Fq[0, J, w] + Fq[1, i, w] * Fq[1, J, w]
                                       + Fq[2, i, w] * Fq[2, J, w])
            for i in range(3):
                for J in range(3):
                    for w in range(W):
                        I2[w] += C[i, J, w] * C[i, J, w]
            for w in range(W):
                I2[w] = 0.5 * (I1[w] * I1[w] - I2[w])
        for i in range(3):
            for w in range(W):
                fn[i, w] = Fq[i, 0, w] * n0w[0, w] + Fq[i, 1, w] * n0w[1, w] + Fq[i, 2, w] * n0w[2, w]
                I4[w] += fn[i, w] * fn[i, w]
        # point functions: the shipped model's lane by lane without dispatch, any other per lane
        if SHIPPED_ONLY or shipped:
            _spec_full_point_lanes(q, es, nl, W, detF, I1, I4, dU, a1, a2, fib_of, fib_par, act, lm_old, dt,
                                   lm_new, st, g, H, pf, lf)
        if GENERAL:                        # the general path: any law, per lane
            for w in range(0 if shipped else W):
                e = es[min(w, nl - 1)]
                mi = mat_of[e]
                law = mat_law[mi]
                g1[:] = 0.0
                H1[:, :] = 0.0
                gauss_energy_derivs(law, mat_par[mi], I1[w], I2[w], detF[w], g1, H1, sg, sh)
                if vol_mode == 0:
                    g1[2] += dU[w]
                else:
                    _, dUq, d2Uq = vol_energy_derivs(law, mat_par[mi], detF[w])
                    g1[2] += dUq
                    H1[2, 2] += d2Uq
                f = fib_of[e]
                p = 0.0
                l_ = 1.0
                if f >= 0:
                    fp = fib_par[f]
                    l_ = (fibre_stretch(detF[w], I4[w], sg, sh) if fib_mode == 1
                          else fibre_stretch_full(I4[w], sg, sh))
                    lmn, p, dpf, it = ce_update(l_, lm_old[e, q], dt, act[e], fp, lm_new[e, q])
                    if it < 0 and st[w] == 0:
                        st[w] = 2
                    if w < nl and st[w] != 1:
                        lm_new[e, q] = lmn
                    if fib_mode == 2:      # lambda_f = sqrt(I4): the other entries would add exact zeros
                        g1[3] += p * sg[3]
                        H1[3, 3] += dpf * sg[3] * sg[3] + p * sh[3, 3]
                    else:
                        for a in range(4):
                            g1[a] += p * sg[a]
                            for b in range(4):
                                H1[a, b] += dpf * sg[a] * sg[b] + p * sh[a, b]
                elif w < nl and st[w] != 1:
                    lm_new[e, q] = lm_old[e, q]
                pf[w] = p
                lf[w] = l_
                for a in range(4):
                    g[a, w] = g1[a]
                    for b in range(4):
                        H[a, b, w] = H1[a, b]
        for w in range(nl):
            if st[w] != 1:
                e = es[w]
                gp_out[e, q, 0] = detF[w]
                gp_out[e, q, 1] = lf[w]
                gp_out[e, q, 2] = pf[w]
        # dI/dF: I1 -> 2F, I2 -> 2(I1 F - F C), J -> cof F, I4 -> 2 (F n0) n0
        # (shipped lanes: g[1] and H's row and column 1 are zero, H[3, :3] too, so every term with
        # D[1], g[1] or those H entries is an exact zero and is left out; the sums keep their order,
        # so the results are the general path's bit for bit)
        wqq = wq[q]                    # P: the first Piola stress P = sum_a g_a dI_a/dF
        for i in range(3):
            for J in range(3):
                if SHIPPED_ONLY or shipped:
                    for w in range(W):
                        D[0, i, J, w] = 2.0 * Fq[i, J, w]
                        D[2, i, J, w] = detF[w] * Fi[J, i, w]
                        D[3, i, J, w] = 2.0 * fn[i, w] * n0w[J, w]
                        P[i, J, w] = g[0, w] * D[0, i, J, w] + g[2, w] * D[2, i, J, w] + g[3, w] * D[3, i, J, w]
                else:
                    for w in range(W):
                        fc = Fq[i, 0, w] * C[0, J, w] + Fq[i, 1, w] * C[1, J, w] + Fq[i, 2, w] * C[2, J, w]
                        D[0, i, J, w] = 2.0 * Fq[i, J, w]
                        D[1, i, J, w] = 2.0 * (I1[w] * Fq[i, J, w] - fc)
                        D[2, i, J, w] = detF[w] * Fi[J, i, w]
                        D[3, i, J, w] = 2.0 * fn[i, w] * n0w[J, w]
                        P[i, J, w] = (g[0, w] * D[0, i, J, w] + g[1, w] * D[1, i, J, w]
                                      + g[2, w] * D[2, i, J, w]
                                      + g[3, w] * D[3, i, J, w])
        for a in range(8):
            for i in range(3):
                r = 3 * a + i
                for w in range(W):
                    d0, d1, d2 = dN[q, a, 0, w], dN[q, a, 1, w], dN[q, a, 2, w]
                    fe[r, w] += wqq[w] * (P[i, 0, w] * d0 + P[i, 1, w] * d1 + P[i, 2, w] * d2)
                    G[r, w] += wqq[w] * (D[2, i, 0, w] * d0 + D[2, i, 1, w] * d1 + D[2, i, 2, w] * d2)

    return gauss_point_lanes


def _gauss_tangent_function(shipped_only: bool):
    """:func:`gauss_tangent_lanes` compiled for any lane group, or (``shipped_only``) for lane
    groups of the shipped model alone (the general path pruned, as in
    :func:`_gauss_point_function`)."""
    SHIPPED_ONLY = shipped_only

    @njit(nogil=True, cache=True, error_model="numpy", pipeline_class=_DisjointArgsCompiler)
    def gauss_tangent_lanes(q, W, shipped, Fw, C, g, H, D, E, A, T, Ke, dN, wq, n0w, s):
        """Gauss point ``q``'s share of the element matrices Ke (upper block triangle) of the lanes
        of :func:`element_lanes`, from what :func:`gauss_point_lanes` left in D, g, H (and C, I1 for
        laws other than the shipped one): the material tangent A (9 x 9, its 45 entries with
        3 i + J <= 3 k + L, the rest mirrored), then B^T A B."""
        Fq = Fw[q]
        detF, I1, ij = s[2], s[6], s[11]
        wqq = wq[q]
        # A = sum_ab H_ab D_a (x) D_b + sum_a g_a d2 I_a / dF2
        if SHIPPED_ONLY or shipped:
            for i in range(3):
                for J in range(3):
                    for w in range(W):
                        E[0, i, J, w] = H[0, 0, w] * D[0, i, J, w] + H[2, 0, w] * D[2, i, J, w]
                        E[2, i, J, w] = H[0, 2, w] * D[0, i, J, w] + H[2, 2, w] * D[2, i, J, w]
                        E[3, i, J, w] = H[3, 3, w] * D[3, i, J, w]
        else:
            for b in range(4):
                for i in range(3):
                    for J in range(3):
                        for w in range(W):
                            E[b, i, J, w] = (H[0, b, w] * D[0, i, J, w] + H[1, b, w] * D[1, i, J, w]
                                             + H[2, b, w] * D[2, i, J, w] + H[3, b, w] * D[3, i, J, w])
        for w in range(W):
            ij[w] = 1.0 / detF[w]
        # A has major symmetry, A[i, J, k, L] = A[k, L, i, J] (H is symmetric): the 45 entries
        # with 3 i + J <= 3 k + L are computed, the other 36 copied
        for iJ in range(9):
            i, J = iJ // 3, iJ % 3
            for kL in range(iJ, 9):
                k, L = kL // 3, kL % 3
                if SHIPPED_ONLY or shipped:
                    for w in range(W):
                        A[i, J, k, L, w] = (E[0, i, J, w] * D[0, k, L, w] + E[2, i, J, w] * D[2, k, L, w]
                                            + E[3, i, J, w] * D[3, k, L, w]
                                            + g[2, w] * ij[w] * (D[2, i, J, w] * D[2, k, L, w]
                                                                 - D[2, i, L, w] * D[2, k, J, w]))
                    if i == k:
                        for w in range(W):
                            A[i, J, k, L, w] += 2.0 * g[3, w] * n0w[J, w] * n0w[L, w]
                        if J == L:
                            for w in range(W):
                                A[i, J, k, L, w] += 2.0 * g[0, w]
                    if kL != iJ:
                        for w in range(W):
                            A[k, L, i, J, w] = A[i, J, k, L, w]
                    continue
                for w in range(W):
                    A[i, J, k, L, w] = (E[0, i, J, w] * D[0, k, L, w] + E[1, i, J, w] * D[1, k, L, w]
                                        + E[2, i, J, w] * D[2, k, L, w] + E[3, i, J, w] * D[3, k, L, w]
                                        + g[2, w] * ij[w] * (D[2, i, J, w] * D[2, k, L, w]
                                                             - D[2, i, L, w] * D[2, k, J, w])
                                        + 2.0 * g[1, w] * (2.0 * Fq[k, L, w] * Fq[i, J, w]
                                                           - Fq[i, L, w] * Fq[k, J, w]))
                if J == L:
                    for w in range(W):
                        A[i, J, k, L, w] -= 2.0 * g[1, w] * (Fq[i, 0, w] * Fq[k, 0, w]
                                                             + Fq[i, 1, w] * Fq[k, 1, w]
                                                             + Fq[i, 2, w] * Fq[k, 2, w])
                if i == k:
                    for w in range(W):
                        A[i, J, k, L, w] += 2.0 * g[3, w] * n0w[J, w] * n0w[L, w] - 2.0 * g[1, w] * C[J, L, w]
                    if J == L:
                        for w in range(W):
                            A[i, J, k, L, w] += 2.0 * g[0, w] + 2.0 * g[1, w] * I1[w]
                if kL != iJ:
                    for w in range(W):
                        A[k, L, i, J, w] = A[i, J, k, L, w]
        for a in range(8):
            for i in range(3):
                for k in range(3):
                    for L in range(3):
                        for w in range(W):
                            T[a, i, k, L, w] = wqq[w] * (dN[q, a, 0, w] * A[i, 0, k, L, w]
                                                         + dN[q, a, 1, w] * A[i, 1, k, L, w]
                                                         + dN[q, a, 2, w] * A[i, 2, k, L, w])
        for a in range(8):
            for b in range(a, 8):
                for i in range(3):
                    for k in range(3):
                        for w in range(W):
                            Ke[3 * a + i, 3 * b + k, w] += (T[a, i, k, 0, w] * dN[q, b, 0, w]
                                                            + T[a, i, k, 1, w] * dN[q, b, 1, w]
                                                            + T[a, i, k, 2, w] * dN[q, b, 2, w])

    return gauss_tangent_lanes


gauss_point_lanes = _gauss_point_function(False)
gauss_point_lanes_shipped = _gauss_point_function(True)
gauss_tangent_lanes = _gauss_tangent_function(False)
gauss_tangent_lanes_shipped = _gauss_tangent_function(True)


@njit(nogil=True, cache=True, error_model="numpy")
def element_lanes(X, conn, u, dn_ref, chunk_ptr, chunks, c0, c1, lanes, mat_of, mat_law, mat_par, fib_of, fib_par,
                  fib_mode, n0, act, lm_old, dt, want_K, vol_mode, fe_out, Ke_out, e_K0, lm_new, gp_out, status_out,
                  theta_out, slot, data, kinematics_fn, point_fn, tangent_fn):
    """The elements of the chunks ``chunks[c0:c1]`` (chunk c: elements ``chunk_ptr[c]:chunk_ptr[c + 1]``),
    chunk after chunk, W elements at once in element order (W = ``lanes``, or if 0
    :func:`lane_width` of the chunk: the lanes of its work arrays, :func:`lane_scratch`; padding
    lanes repeat the last element and are not written): fe_out[e], lm_new[e], gp_out[e],
    status_out[e], theta_out[e] and, if want_K, the element matrix: into Ke_out[e - e_K0], or,
    where ``slot`` has rows, added straight into ``data[slot[e, r, c]]`` (the caller keeps chunks
    that share a slot out of concurrent calls); the GIL is released. Arguments as in
    :func:`element_loop`, :func:`element_scatter_loop` and :func:`element_one` (``fib_mode``
    applies where ``fib_of[e] >= 0``); ``kinematics_fn``, ``point_fn``, ``tangent_fn``:
    :func:`gauss_kinematics_lanes`, :func:`gauss_point_lanes` and :func:`gauss_tangent_lanes`
    (or their ``_shipped`` variants, for lane groups of the shipped model only), called through
    function pointers (:data:`KINEMATICS_SIGNATURE`, :data:`POINT_SIGNATURE`,
    :data:`TANGENT_SIGNATURE`).

    Every caller calls this one compiled function through a function pointer
    (:data:`LANES_SIGNATURE`), and it calls the Gauss-point work the same way: each is compiled
    once, on its own (see the signatures' comment)."""
    for jc in range(c0, c1):
        ch = chunks[jc]
        n_ch = chunk_ptr[ch + 1] - chunk_ptr[ch]
        W = lanes if lanes > 0 else lane_width(n_ch)
        work = lane_scratch(W, want_K)
        es = np.empty(W, np.int64)
        for l0 in range(chunk_ptr[ch], chunk_ptr[ch + 1], W):
            nl = min(W, chunk_ptr[ch + 1] - l0)
            for w in range(nl):
                es[w] = l0 + w
            (dN, Fw, wq, jac, ijac, Fi, g, H, D, E, C, A, T, fe, G, Ke, xe, ue, n0w, fn, s, st,
             g1, H1, sg, sh) = work
            V, v, theta, dU, d2U, ij = s[0], s[1], s[3], s[4], s[5], s[11]   # the rest: the Gauss-point functions'
            a1, a2 = s[12], s[13]             # shipped matrix parameters of the lanes (the shipped-model path)
            shipped = vol_mode == 0 and fib_mode == 2
            for w in range(W):                # gather; padding lanes repeat the last element, never written
                e = es[min(w, nl - 1)]
                mi = mat_of[e]
                shipped = shipped and mat_law[mi] == 0
                a1[w] = mat_par[mi, 0]
                a2[w] = mat_par[mi, 1]
                for a in range(8):
                    nd = conn[e, a]
                    for i in range(3):
                        xe[a, i, w] = X[nd, i]
                        ue[a, i, w] = u[nd, i]
                for i in range(3):
                    n0w[i, w] = n0[e, i]
                st[w] = 0
                V[w] = 0.0
                v[w] = 0.0
            for q in range(8):      # pass 1: reference gradients, F, element volumes
                kinematics_fn(q, W, dn_ref, xe, ue, jac, ijac, wq, dN, Fw, s, st)
            n_bad = 0
            for w in range(W):
                theta[w] = v[w] / V[w]
                if st[w] != 0 or v[w] <= 0.0:
                    st[w] = 1
                    n_bad += 1
            if n_bad == W:
                for w in range(nl):
                    e = es[w]
                    status_out[e] = 1
                    theta_out[e] = theta[w]
                    fe_out[e, :] = 0.0
                    if want_K and slot.shape[0] == 0:
                        Ke_out[e - e_K0, :, :] = 0.0
                continue
            for w in range(W):
                if st[w] == 1:                # a failed lane is evaluated at F = I and not written
                    for q in range(8):
                        for i in range(3):
                            for J in range(3):
                                Fw[q, i, J, w] = 1.0 if i == J else 0.0
                dU[w] = 0.0
                d2U[w] = 0.0
                if vol_mode == 0:
                    mi = mat_of[es[min(w, nl - 1)]]
                    _, dU[w], d2U[w] = vol_energy_derivs(mat_law[mi], mat_par[mi], theta[w] if st[w] == 0 else 1.0)
            for r in range(24):
                for w in range(W):
                    fe[r, w] = 0.0
                    G[r, w] = 0.0
            nd = G.shape[0]                    # 24, read at run time: LLVM does not unroll these loops
            if want_K:                         # only the upper block triangle is accumulated and read
                for r in range(nd):
                    for c in range(r // 3 * 3, nd):
                        for w in range(W):
                            Ke[r, c, w] = 0.0
            for q in range(8):      # pass 2, through function pointers (compiled once, on their own)
                point_fn(q, es, nl, W, shipped, vol_mode, fib_mode, mat_of, mat_law, mat_par, fib_of, fib_par, act,
                         lm_old, dt, lm_new, gp_out, Fw, Fi, C, g, H, D, ijac, dN, wq, n0w, fn, s, st, g1, H1, sg, sh,
                         fe, G)
                if want_K:
                    tangent_fn(q, W, shipped, Fw, C, g, H, D, E, A, T, Ke, dN, wq, n0w, s)
            if want_K and vol_mode == 0:
                for w in range(W):
                    ij[w] = d2U[w] / V[w]
                for r in range(nd):
                    for c in range(r // 3 * 3, nd):
                        for w in range(W):
                            Ke[r, c, w] += ij[w] * G[r, w] * G[c, w]
            if want_K:                         # diagonal blocks: the lower triangle mirrored (exact symmetry)
                for a in range(nd // 3):
                    for i in range(3):
                        for k in range(i + 1, 3):
                            for w in range(W):
                                Ke[3 * a + i, 3 * a + k, w] = Ke[3 * a + k, 3 * a + i, w]
            for w in range(nl):                # scatter the lanes out
                e = es[w]
                status_out[e] = st[w]
                theta_out[e] = theta[w]
                if st[w] == 1:
                    fe_out[e, :] = 0.0
                    if want_K and slot.shape[0] == 0:
                        Ke_out[e - e_K0, :, :] = 0.0
                    continue
                for r in range(24):
                    fe_out[e, r] = fe[r, w]
                if want_K and slot.shape[0] > 0:
                    _add_lane_matrix(Ke, w, slot[e], data)
                elif want_K:
                    Ko = Ke_out[e - e_K0]
                    for a in range(8):
                        for b in range(a, 8):
                            for i in range(3):
                                for k in range(3):
                                    x = Ke[3 * a + i, 3 * b + k, w]
                                    Ko[3 * a + i, 3 * b + k] = x
                                    Ko[3 * b + k, 3 * a + i] = x


def element_one(xe, ue, dn_ref, law, mp, fp, has_fib, n0, act, lm_old, dt, want_K,
                fe, Ke, lm_new, gp_out, vol_mode=0):
    """Residual ``fe`` (24), tangent ``Ke`` (24,24) if ``want_K``, trial CE state of one element
    (:func:`element_lanes` with one lane).

    Parameters
    ----------
    xe, ue : (8,3) reference coordinates and displacements, um
    dn_ref : (8 gp, 8 nodes, 3) shape gradients at the Gauss points
    law, mp : matrix law id and its parameter vector
    fp, has_fib : packed fibre parameters (9) and the fibre mode: 0 no fibre, 1 isochoric
        stretch sqrt(n0.C~n0), 2 full stretch sqrt(n0.C n0) (docs/theory.md section 3)
    n0 : (3) unit fibre direction in the reference configuration
    act, lm_old, dt : activation, committed CE stretch per Gauss point (8), step (s)
    fe, Ke : out (C-contiguous float64, written in place)
    lm_new : (8) out: trial CE stretch; on entry the previous trial (the starting guess of the
        CE update, which changes its iteration count, not its result)
    gp_out : (8, N_GP_OUT) out: J, fibre stretch, fibre stress (kPa) per Gauss point
    vol_mode : 0 Q1/P0 mean dilatation, U(theta_e) (default); 1 full integration,
        U(J) at every Gauss point (the plain displacement element: no pressure modes, locks
        as k_mv / mu grows)

    Returns
    -------
    status : 0 ok, 1 J <= 0 at a Gauss point or theta <= 0 (fe, Ke zero; lm_new, gp_out not
        written), 2 CE update failed
    theta : element dilatation v_e / V_e
    """
    st = np.zeros(1, np.int64)
    th = np.zeros(1)
    _chunk_loop(_as_lanes_types(
        xe, np.arange(8).reshape(1, 8), ue, dn_ref, np.array([0, 1]), np.zeros(1, np.int64), np.array([0, 1]), 1,
        np.zeros(1, np.int64), np.full(1, law), np.reshape(mp, (1, -1)), np.array([0 if has_fib else -1]),
        np.reshape(fp, (1, -1)), np.reshape(n0, (1, 3)), np.full(1, act), np.reshape(lm_old, (1, 8)), dt,
        has_fib if has_fib else 1, vol_mode, want_K),
        _out(fe, (1, 24)), _out(Ke, (1, 24, 24)), 0, _out(lm_new, (1, 8)), _out(gp_out, (1, 8, N_GP_OUT)), st, th,
        _NO_SLOTS, _NO_DATA)
    return st[0], th[0]


def element_loop(X, conn, u, dn_ref, e0, e1, mat_of, mat_law, mat_par, fib_of, fib_par, n0, act,
                 lm_old, dt, want_K, fe, Ke, lm_new, gp_out, status, theta, fib_mode=1, vol_mode=0, n_tasks=0,
                 lanes=0):
    """Elements e0 <= e < e1 in parallel: fe[e], Ke[e - e0] (if want_K), lm_new[e], gp_out[e],
    status[e], theta[e] (see :func:`element_one`), the element matrices as an (m, 24, 24) array
    (the tests' reference: :class:`fullfem.fe.problem.Problem` assembles with
    :func:`element_scatter_loop` alone), ``lanes`` elements at a time (0: :data:`LANES`;
    :func:`element_lanes`) in ``n_tasks`` parallel tasks of contiguous elements (0:
    :data:`MAX_TASKS`; a few per thread balance the load, each allocates its work arrays).

    X (n,3) um, conn (m,8), u (n,3) um; mat_of (m,) index into mat_law/mat_par;
    fib_of (m,) index into fib_par (-1: no fibre); n0 (m,3); act (m,); lm_old (m,8);
    fib_mode 1: isochoric fibre stretch, 2: full stretch (docs/theory.md section 3);
    vol_mode 0: Q1/P0 mean dilatation, 1: full integration. The outputs (fe, Ke, lm_new,
    gp_out, status, theta) are written in place: C-contiguous, float64 (status int64).
    """
    W = lanes if lanes > 0 else LANES
    n_groups = (e1 - e0 + W - 1) // W
    n_tasks = min(n_groups, n_tasks if n_tasks > 0 else MAX_TASKS)
    # task t: lane groups t n_groups // n_tasks up to (t + 1) n_groups // n_tasks, one chunk each
    task_ptr = np.minimum(e0 + W * (np.arange(n_tasks + 1) * n_groups // n_tasks), e1)
    _chunk_loop(_as_lanes_types(
        X, conn, u, dn_ref, task_ptr, np.arange(n_tasks), np.array([0, n_tasks]), W, mat_of, mat_law, mat_par,
        fib_of, fib_par, n0, act, lm_old, dt, fib_mode, vol_mode, want_K),
        _out(fe), _out(Ke), e0, _out(lm_new), _out(gp_out), _out(status, dtype=np.int64), _out(theta), _NO_SLOTS,
        _NO_DATA)


# element_lanes' argument types, as Problem passes them (the type of the function pointer it is called through)
LANES_SIGNATURE = types.void(_F8[2], _I8[2], _F8[2], _F8[3], _I8[1], _I8[1], _INT, _INT, _INT, _I8[1], _I8[1], _F8[2],
                             _I8[1], _F8[2], _INT, _F8[2], _F8[1], _F8[2], _F, _B, _INT, _F8[2], _F8[3], _INT, _F8[2],
                             _F8[3], _I8[1], _F8[1], types.int32[:, :, ::1], _F8[1],
                             types.FunctionType(KINEMATICS_SIGNATURE), types.FunctionType(POINT_SIGNATURE),
                             types.FunctionType(TANGENT_SIGNATURE))
_NO_KE = np.zeros((0, 24, 24))                   # element matrices go to data
_NO_SLOTS, _NO_DATA = np.zeros((0, 24, 24), np.int32), np.zeros(0)   # element matrices go to Ke_out


@structref.register
class KernelFunctionsType(types.StructRef):
    """numba type of :class:`KernelFunctions`."""

    def preprocess_fields(self, fields):
        return tuple((n, types.unliteral(t)) for n, t in fields)


class KernelFunctions(structref.StructRefProxy):
    """The kernel's compiled functions as first-class functions in one object (fields ``lanes``,
    ``kinematics``, ``point``, ``tangent``: :func:`element_lanes` and the Gauss-point functions).
    Passed to the chunk loop it unboxes as one pointer; four jit functions passed as arguments
    were looked up anew at every call (their compile results, their signatures normalised and
    checked): 0.48 ms a kernel call, as much as the source fibre's whole residual."""


structref.define_proxy(KernelFunctions, KernelFunctionsType, ["lanes", "kinematics", "point", "tangent"])
KERNEL_FUNCTIONS_TYPE = KernelFunctionsType([
    ("lanes", types.FunctionType(LANES_SIGNATURE)), ("kinematics", types.FunctionType(KINEMATICS_SIGNATURE)),
    ("point", types.FunctionType(POINT_SIGNATURE)), ("tangent", types.FunctionType(TANGENT_SIGNATURE))])


CHUNK_LOOP_SIGNATURE = types.void(
    KERNEL_FUNCTIONS_TYPE, _F8[2], _I8[2], _F8[2], _F8[3], _I8[1], _I8[1], _I8[1], _INT, _I8[1],
    _I8[1], _F8[2], _I8[1], _F8[2], _F8[2], _F8[1], _F8[2], _F, _INT, _INT, _B, _F8[2], _F8[3], _INT, _F8[2], _F8[3],
    _I8[1], _F8[1], types.int32[:, :, ::1], _F8[1])


@functools.cache
def chunk_loop_dispatcher():
    """The parallel chunk loop compiled for :data:`CHUNK_LOOP_SIGNATURE` (or loaded from numba's
    cache) on first use, not at import: a process that only hands out FE cases never compiles or
    loads the kernels."""
    with _first_class_functions():
        return njit(CHUNK_LOOP_SIGNATURE, parallel=True, cache=True)(_chunk_loop_impl)


@contextlib.contextmanager
def _first_class_functions():
    """Numba's warning that first-class function types are experimental, silenced while the
    kernel's parts compile (the kernel's tests cover the feature as the kernel uses it)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
        yield


@functools.cache
def kernel_functions(shipped_only: bool = False) -> KernelFunctions:
    """:class:`KernelFunctions` of this process, its functions compiled (or loaded from numba's
    cache) for their signatures on the first call and held as their addresses (numba's
    ``CompileResultWAP``); they release no exception (``error_model="numpy"``), as a function
    called through its address cannot pass one on. ``shipped_only``: the Gauss-point functions
    compiled for the shipped model alone (:func:`gauss_point_lanes_shipped`,
    :func:`gauss_tangent_lanes_shipped`), which a problem of the shipped model calls; the general
    ones compile on the first call that needs them."""
    variant = "_shipped" if shipped_only else ""
    ptrs = []
    for name in ("element_lanes", "gauss_kinematics_lanes", "gauss_point_lanes" + variant,
                 "gauss_tangent_lanes" + variant):
        compile_kernel_part(name)
        ptrs.append(CompileResultWAP(globals()[name].overloads[globals()[_PART_SIGNATURES[name]].args]))
    with _first_class_functions():
        return KernelFunctions(*ptrs)


def _chunk_loop(inputs, fe, Ke, e_K0, lm_new, gp_out, status, theta, slot, data):
    """The chunk loop over the kernel's functions (:func:`kernel_functions`), ``inputs`` (from
    :func:`_as_lanes_types`) and the outputs; an error if the CE state or the Gauss-point output
    shares memory with a float input (the point function is compiled for arrays that do not
    overlap)."""
    for name, a in (("lm_new", lm_new), ("gp_out", gp_out)):
        for b in inputs:
            if isinstance(b, np.ndarray) and b.dtype == np.float64 and np.may_share_memory(a, b):
                raise ValueError(f"element kernel output {name} must not share memory with an input "
                                 f"(e.g. lm_new with lm_old)")
    if np.may_share_memory(lm_new, gp_out):
        raise ValueError("element kernel outputs lm_new and gp_out must not share memory")
    mat_law, fib_mode, vol_mode = inputs[9], inputs[17], inputs[18]    # (the order of _as_lanes_types)
    shipped_only = vol_mode == 0 and fib_mode == 2 and bool((mat_law == 0).all())   # every lane group shipped
    chunk_loop_dispatcher()(kernel_functions(shipped_only), *inputs, fe, Ke, e_K0, lm_new, gp_out, status, theta,
                            slot, data)


#: the kernel's separately compiled functions that a problem of the shipped model calls, and their
#: signatures (:mod:`fullfem.fe.warmup` compiles them in parallel processes; the general
#: Gauss-point functions compile on first use)
KERNEL_PARTS = {"gauss_tangent_lanes_shipped": "TANGENT_SIGNATURE", "element_lanes": "LANES_SIGNATURE",
                "gauss_point_lanes_shipped": "POINT_SIGNATURE", "gauss_kinematics_lanes": "KINEMATICS_SIGNATURE",
                "chunk_loop": "CHUNK_LOOP_SIGNATURE"}
# every separately compiled function of the kernel and its signature
_PART_SIGNATURES = {**KERNEL_PARTS, "gauss_point_lanes": "POINT_SIGNATURE", "gauss_tangent_lanes": "TANGENT_SIGNATURE"}


def compile_kernel_part(name: str) -> None:
    """Compile one of the kernel's functions (:data:`KERNEL_PARTS`, or the general
    :func:`gauss_point_lanes`, :func:`gauss_tangent_lanes`) for its signature (or load it from
    numba's cache)."""
    if name == "chunk_loop":
        chunk_loop_dispatcher()
    else:
        with _first_class_functions():
            globals()[name].compile(globals()[_PART_SIGNATURES[name]].args)


def _chunk_loop_impl(fns, X, conn, u, dn_ref, chunk_ptr, chunks, colour_ptr, lanes, mat_of, mat_law, mat_par,
                     fib_of, fib_par, n0, act, lm_old, dt, fib_mode, vol_mode, want_K, fe, Ke, e_K0, lm_new, gp_out,
                     status, theta, slot, data):
    """The colours one after the other, the chunks of a colour in parallel (one task each), each
    chunk by ``fns.lanes`` (:func:`element_lanes`, called through a function pointer, so its code
    is not compiled again inside this loop; ``fns``: :class:`KernelFunctions`)."""
    lanes_fn, kinematics_fn, point_fn, tangent_fn = fns.lanes, fns.kinematics, fns.point, fns.tangent
    for g in range(colour_ptr.size - 1):
        for j in prange(colour_ptr[g + 1] - colour_ptr[g]):
            c = colour_ptr[g] + j
            lanes_fn(X, conn, u, dn_ref, chunk_ptr, chunks, c, c + 1, lanes, mat_of, mat_law, mat_par, fib_of,
                     fib_par, fib_mode, n0, act, lm_old, dt, want_K, vol_mode, fe, Ke, e_K0, lm_new, gp_out, status,
                     theta, slot, data, kinematics_fn, point_fn, tangent_fn)


def _as_lanes_types(X, conn, u, dn_ref, chunk_ptr, chunks, colour_ptr, lanes, mat_of, mat_law, mat_par, fib_of,
                    fib_par, n0, act, lm_old, dt, fib_mode, vol_mode, want_K):
    """The inputs of :func:`_chunk_loop` in its signature's types (no copies where they have them
    already, as Problem's do)."""
    f8, i8 = (lambda a: np.ascontiguousarray(a, np.float64)), (lambda a: np.ascontiguousarray(a, np.int64))
    return (f8(X), i8(conn), f8(u), f8(dn_ref), i8(chunk_ptr), i8(chunks), i8(colour_ptr), int(lanes), i8(mat_of),
            i8(mat_law), f8(mat_par), i8(fib_of), f8(fib_par), f8(n0), f8(act), f8(lm_old), float(dt), int(fib_mode),
            int(vol_mode), bool(want_K))


def _out(a, shape=None, dtype=np.float64):
    """An output array as a C-contiguous view of the given shape (an error if it is not one:
    a copy would not be written back)."""
    if a.dtype != dtype or not a.flags.c_contiguous:
        raise TypeError(f"element kernel output must be a C-contiguous {np.dtype(dtype).name} array "
                        f"(got {a.dtype}, contiguous={a.flags.c_contiguous})")
    return a if shape is None else a.reshape(shape)


def element_scatter_loop(X, conn, u, dn_ref, chunk_ptr, chunks, colour_ptr, mat_of, mat_law, mat_par, fib_of,
                         fib_par, n0, act, lm_old, dt, fe, lm_new, gp_out, status, theta, fib_mode, vol_mode, slot,
                         data, want_K):
    """Forces and (if ``want_K``) tangent of every element, the element matrices added straight
    into the sparse matrix data: data[slot[e, r, c]] += K_e[r, c], no (m, 24, 24) buffer (the
    entries nobody needs, e.g. the prescribed rows, may all go to one last slot of data: its
    value is then meaningless, as chunks of a colour add to it concurrently). Without the
    tangent (``slot``, ``data`` unused) any contiguous chunks in one colour will do
    (:func:`fullfem.fe.assembly.residual_chunks`): :class:`fullfem.fe.problem.Problem` calls this
    for both.

    Chunk c holds the elements ``chunk_ptr[c]:chunk_ptr[c + 1]``; the chunks
    ``chunks[colour_ptr[g]:colour_ptr[g + 1]]`` of colour g run in parallel (one task each,
    :func:`lane_width` elements at a time in element order: :func:`element_lanes`), the colours
    one after the other (a parallel loop that calls :func:`element_lanes` through a function
    pointer, so the kernel is compiled once, not again inside the loop). Chunks of one colour must
    never share a slot but that last one (:func:`fullfem.fe.assembly.scatter_chunks`), so every
    other entry of data is summed in the same order whatever the thread count.
    fe, lm_new, gp_out, status, theta as in :func:`element_loop` (these, ``slot`` and ``data``
    written in place: C-contiguous, of the types of :data:`LANES_SIGNATURE`; the inputs are
    converted to them where they differ).
    """
    _chunk_loop(_as_lanes_types(
        X, conn, u, dn_ref, chunk_ptr, chunks, colour_ptr, 0, mat_of, mat_law, mat_par, fib_of, fib_par, n0, act,
        lm_old, dt, fib_mode, vol_mode, want_K),
        fe, _NO_KE, 0, lm_new, gp_out, status, theta, slot, data)
