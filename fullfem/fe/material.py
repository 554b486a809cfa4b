"""Hyperelastic matrix laws and the Hill fibre term as numba point functions.

Stress functions are kept apart from assembly (SfePy style): a law is an integer
id plus a float parameter vector, so the numba element kernel can branch on it.
Stresses and energy densities (per reference volume) in kPa; kPa um^3 = fJ.

Every law is split for the Q1/P0 mean-dilatation element
(Simo, Taylor & Pister 1985) into

- a Gauss-point energy ``W_g(I1, I2, J, I4)`` evaluated with the real F, where
  I1 = tr C, I2 = (I1^2 - tr C^2)/2, J = det F, I4 = n0 . C n0, and
- a volumetric energy ``U(theta)`` evaluated with the element dilatation
  theta = v_e / V_e (current / reference element volume).

:func:`gauss_energy_derivs` returns the gradient g (4) and Hessian H (4x4) of W_g
with respect to (I1, I2, J, I4); :func:`vol_energy_derivs` returns U'(theta), U''(theta).

Laws (``LAW_*`` ids, parameter vector of length 3)
------------------------------------------------------
spec (0, the shipped matrix law), params (alpha_m1_kPa, alpha_m2, k_mv_kPa), docs/theory.md section 3:
    W_g = alpha_m1 exp[alpha_m2 (I1~ - 3)],  U = k_mv/2 (theta^2 - 1 - 2 ln theta)
MOONEY_RIVLIN (1), params (c1_kPa, c2_kPa, k_kPa), FEBio's uncoupled form:
    W_g = c1 (I1~ - 3) + c2 (I2~ - 3),        U = k/2 (ln theta)^2
NEO_HOOKEAN (2), params (mu_kPa, lambda_kPa, 0), FEBio's compressible form:
    W_g = mu/2 (I1 - 3) - mu ln J,            U = lambda/2 (ln theta)^2
with I1~ = J^(-2/3) I1, I2~ = J^(-4/3) I2.

Fibre term
----------
lambda_f = sqrt(I4) = |F n0| (the full stretch, docs/theory.md section 3, ``fibre_stretch="full"``,
the default; like FEBio's coupled fibre materials) or, as an option for comparison with
uncoupled formulations, the isochoric lambda_f = sqrt(n0 . C~ n0) = J^(-1/3) sqrt(I4)
(``fibre_stretch="isochoric"``: the deviatoric fibre stress then dilates the matrix, J ~ 1.02
at full activation with k_mv = 1000 kPa, which costs ~1 % of the isometric stress and moves
the slack-test intercept by ~12 %; measured with ``benchmarks/fibre_verification.py``), with
P_fib, dP_fib/dlambda_f from :func:`surrogate.hill.ce_update`. The fibre
contributes as a pseudo-energy psi(lambda_f) with psi' = P_fib and
psi'' = dP_fib/dlambda_f (the algorithmic tangent of the CE update), so the first
Piola stress is P_fib d(lambda_f)/dF and the tangent
psi'' dlf/dF (x) dlf/dF + psi' d2 lambda_f/dF2 (symmetric). The source wrote the
fibre stress as (P_PE + P_SE) F n0 (x) n0, which is dimensionally off by the
stretch (for uniaxial F it gives P_fib * lambda_f instead of the nominal P_fib);
we use the consistent derivative instead.

Examples
--------
>>> m = spec_matrix()
>>> m.law == LAW_SPEC, m.params.tolist()
(True, [0.821, 1.79, 1000.0])
>>> round(m.shear_modulus_kPa, 4)
2.9392
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

LAW_SPEC, LAW_MOONEY_RIVLIN, LAW_NEO_HOOKEAN = 0, 1, 2
LAW_NAMES = {"spec": LAW_SPEC, "mooney-rivlin": LAW_MOONEY_RIVLIN, "neo-hookean": LAW_NEO_HOOKEAN}
N_MAT_PARAMS = 3


class MaterialError(ValueError):
    """An unknown material law or an invalid parameter value."""


@dataclass(frozen=True)
class Material:
    """A matrix law: integer ``law`` id and parameter vector ``params`` (see module doc)."""

    law: int
    params: np.ndarray
    name: str = ""

    def __post_init__(self):
        if self.law not in LAW_NAMES.values():
            raise MaterialError(f"unknown material law id {self.law}; known: {LAW_NAMES}")
        p = np.asarray(self.params, dtype=np.float64)
        if p.shape != (N_MAT_PARAMS,) or not np.isfinite(p).all():
            raise MaterialError(f"material '{self.name}': params must be {N_MAT_PARAMS} finite floats, got {p}")
        object.__setattr__(self, "params", p)

    @property
    def shear_modulus_kPa(self) -> float:
        """Small-strain shear modulus, kPa."""
        a, b, _ = (float(x) for x in self.params)
        if self.law == LAW_SPEC:              # W ~ a1 a2 (I1 - 3) = mu/2 (I1 - 3)
            return 2.0 * a * b
        if self.law == LAW_MOONEY_RIVLIN:
            return 2.0 * (a + b)
        return a

    @property
    def bulk_modulus_kPa(self) -> float:
        """Small-strain bulk modulus U''(1), kPa."""
        a, b, c = (float(x) for x in self.params)
        if self.law == LAW_SPEC:
            return 2.0 * c
        if self.law == LAW_MOONEY_RIVLIN:
            return c
        return b


def _positive(name, **vals):
    for k, v in vals.items():
        if not (math.isfinite(v) and v > 0):
            raise MaterialError(f"{name}: parameter '{k}' = {v!r} must be > 0")


def spec_matrix(params=None) -> Material:
    """docs/theory.md section 3 matrix from a :class:`surrogate.params.MatrixParams` (default: shipped file)."""
    if params is None:
        from surrogate.params import load_parameter_set
        params = load_parameter_set().matrix
    return Material(LAW_SPEC, np.array([params.alpha_m1_kPa, params.alpha_m2, params.k_mv_kPa]), "spec")


def mooney_rivlin(c1_kPa: float, c2_kPa: float, k_kPa: float) -> Material:
    """FEBio uncoupled Mooney-Rivlin, W = c1 (I1~-3) + c2 (I2~-3) + k/2 (ln J)^2 (kPa)."""
    _positive("mooney-rivlin", c1_kPa=c1_kPa + c2_kPa, k_kPa=k_kPa)
    if c1_kPa < 0 or c2_kPa < 0:
        raise MaterialError(f"mooney-rivlin: c1_kPa = {c1_kPa}, c2_kPa = {c2_kPa} must be >= 0")
    return Material(LAW_MOONEY_RIVLIN, np.array([c1_kPa, c2_kPa, k_kPa]), "mooney-rivlin")


def neo_hookean(mu_kPa: float, lambda_kPa: float) -> Material:
    """FEBio compressible neo-Hookean, W = mu/2 (I1-3) - mu ln J + lambda/2 (ln J)^2 (kPa)."""
    _positive("neo-hookean", mu_kPa=mu_kPa, lambda_kPa=lambda_kPa)
    return Material(LAW_NEO_HOOKEAN, np.array([mu_kPa, lambda_kPa, 0.0]), "neo-hookean")


# ---------------------------------------------------------------------------
# numba point functions
# ---------------------------------------------------------------------------
@njit(cache=True)
def _add_composed(g, H, f1, f2, s_grad, s_hess):
    """g += f1 grad s; H += f2 grad s grad s^T + f1 hess s (W = f(s), f1 = f', f2 = f'')."""
    for a in range(4):
        g[a] += f1 * s_grad[a]
        for b in range(4):
            H[a, b] += f2 * s_grad[a] * s_grad[b] + f1 * s_hess[a, b]


@njit(cache=True)
def _iso_I1_parts(I1, J):
    """I1~ = J^(-2/3) I1 and its nonzero derivatives over (I1, I2, J, I4):
    (I1~, dI1~/dI1, dI1~/dJ, d2I1~/dI1dJ, d2I1~/dJ2)."""
    j23 = J ** (-2.0 / 3.0)
    return j23 * I1, j23, -2.0 / 3.0 * j23 / J * I1, -2.0 / 3.0 * j23 / J, 10.0 / 9.0 * j23 / (J * J) * I1


@njit(cache=True)
def spec_law_derivs(I1, J, a1, a2):
    """The shipped matrix law's Gauss-point energy W_g = a1 exp[a2 (I1~ - 3)] (kPa; a1 = alpha_m1 kPa, a2 = alpha_m2)
    and its nonzero derivatives over (I1, I2, J, I4): ``(W_g, g0, g2, H00, H02, H20, H22)`` (H02
    and H20 are the same product in another order, as the tangent has always formed them). The one
    place the law is written: :func:`gauss_energy_derivs` and the shipped-model lanes of
    :func:`fullfem.fe.element.element_lanes` call it."""
    s, j23, s2, h02, h22 = _iso_I1_parts(I1, J)
    e = a1 * math.exp(a2 * (s - 3.0))
    f1 = e * a2
    f2 = e * a2 * a2
    return (e, f1 * j23, f1 * s2, f2 * j23 * j23, f2 * j23 * s2 + f1 * h02, f2 * s2 * j23 + f1 * h02,
            f2 * s2 * s2 + f1 * h22)


@njit(cache=True)
def _iso_I1(I1, J, sg, sh):
    """I1~ = J^(-2/3) I1 with its gradient and Hessian over (I1, I2, J, I4)."""
    s, s0, s2, h02, h22 = _iso_I1_parts(I1, J)
    sg[:] = 0.0
    sh[:, :] = 0.0
    sg[0] = s0
    sg[2] = s2
    sh[0, 2] = sh[2, 0] = h02
    sh[2, 2] = h22
    return s


@njit(cache=True)
def _iso_I2(I2, J, sg, sh):
    """I2~ = J^(-4/3) I2 with its gradient and Hessian."""
    j43 = J ** (-4.0 / 3.0)
    sg[:] = 0.0
    sh[:, :] = 0.0
    sg[1] = j43
    sg[2] = -4.0 / 3.0 * j43 / J * I2
    sh[1, 2] = sh[2, 1] = -4.0 / 3.0 * j43 / J
    sh[2, 2] = 28.0 / 9.0 * j43 / (J * J) * I2
    return j43 * I2


@njit(cache=True)
def fibre_stretch(J, I4, sg, sh):
    """lambda_f = J^(-1/3) sqrt(I4) with its gradient and Hessian over (I1, I2, J, I4)."""
    lf = J ** (-1.0 / 3.0) * math.sqrt(I4)
    sg[:] = 0.0
    sh[:, :] = 0.0
    sg[2] = -lf / (3.0 * J)
    sg[3] = lf / (2.0 * I4)
    sh[2, 2] = 4.0 * lf / (9.0 * J * J)
    sh[3, 3] = -lf / (4.0 * I4 * I4)
    sh[2, 3] = sh[3, 2] = -lf / (6.0 * J * I4)
    return lf


@njit(cache=True)
def full_stretch_parts(I4):
    """lambda_f = sqrt(I4) = |F n0| (not isochoric) and its nonzero derivatives
    ``(lambda_f, d lambda_f / d I4, d2 lambda_f / d I4^2)``."""
    lf = math.sqrt(I4)
    return lf, 0.5 / lf, -0.25 / (lf * I4)


@njit(cache=True)
def fibre_stretch_full(I4, sg, sh):
    """lambda_f = sqrt(I4) = |F n0| (not isochoric) with its gradient and Hessian."""
    lf, d, d2 = full_stretch_parts(I4)
    sg[:] = 0.0
    sh[:, :] = 0.0
    sg[3] = d
    sh[3, 3] = d2
    return lf


FIBRE_STRETCH = {"isochoric": 1, "full": 2}
DEFAULT_FIBRE_STRETCH = "full"     # docs/theory.md section 3 (decided after measurement)


@njit(cache=True)
def gauss_energy_derivs(law, mp, I1, I2, J, g, H, sg, sh):
    """Add the gradient/Hessian of the Gauss-point energy W_g of ``law`` to g (4), H (4,4).

    ``sg`` (4) and ``sh`` (4,4) are scratch arrays. Returns W_g (kPa).
    """
    if law == 0:                                   # the shipped matrix law ("spec")
        # W_g = f(I1~): _iso_I1 and _add_composed written out for the entries they make nonzero
        # (the same operations; the others only added exact zeros): the law through them was
        # about a quarter of a source-bundle residual (17 of 59 ms, one thread)
        e, g0, g2, h00, h02, h20, h22 = spec_law_derivs(I1, J, mp[0], mp[1])
        g[0] += g0
        g[2] += g2
        H[0, 0] += h00
        H[0, 2] += h02
        H[2, 0] += h20
        H[2, 2] += h22
        return e
    elif law == 1:                                 # Mooney-Rivlin (uncoupled)
        s = _iso_I1(I1, J, sg, sh)
        _add_composed(g, H, mp[0], 0.0, sg, sh)
        w = mp[0] * (s - 3.0)
        s2 = _iso_I2(I2, J, sg, sh)
        _add_composed(g, H, mp[1], 0.0, sg, sh)
        return w + mp[1] * (s2 - 3.0)
    else:                                          # neo-Hookean (compressible)
        mu = mp[0]
        g[0] += 0.5 * mu
        g[2] += -mu / J
        H[2, 2] += mu / (J * J)
        return 0.5 * mu * (I1 - 3.0) - mu * math.log(J)


@njit(cache=True)
def vol_energy_derivs(law, mp, theta):
    """U(theta), U'(theta), U''(theta) of ``law`` (kPa) at element dilatation theta."""
    if law == 0:
        k = mp[2]
        return (0.5 * k * (theta * theta - 1.0 - 2.0 * math.log(theta)),
                k * (theta - 1.0 / theta), k * (1.0 + 1.0 / (theta * theta)))
    k = mp[2] if law == 1 else mp[1]
    lt = math.log(theta)
    return 0.5 * k * lt * lt, k * lt / theta, k * (1.0 - lt) / (theta * theta)
