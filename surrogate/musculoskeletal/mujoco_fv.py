"""MuJoCo's muscle force-velocity curve against the intrinsic Hill hyperbola: the fitted ``vmax``,
its residual, and an exact route by a user gain.

MuJoCo's ``<muscle>`` has a fixed force-velocity shape (``mju_muscleGain``): with ``V`` the
velocity over ``L0 vmax`` (lengthening positive), ``FV = (1 + V)^2`` in shortening (0 beyond
``V = -1``) and a quadratic rise to ``fvmax`` in lengthening. The intrinsic curve a typed muscle
should carry (:mod:`surrogate.intrinsic`) is the hyperbola ``(1 - u) / (1 + k_c u)`` of
``u = V_shortening / Vmax``. No ``vmax`` makes the two equal, so typing **fits** it
(:func:`fit_vmax`): ``vmax = r(k_c) Vmax`` with ``r`` the least-squares ratio of MuJoCo's curve to
the hyperbola over the shortening range ``u = 0..1`` (101 points); the residual (largest and rms
difference, in units of the isometric force) goes to ``changes.csv`` and the summary. The map has
no lengthening data, so ``fvmax`` (the eccentric plateau) is kept as the model has it.

**The exact route** (:func:`exact_gain_prm`, :func:`install_exact_gain`): the muscle keeps MuJoCo's
activation dynamics, force-length curve and passive force, and takes its force-velocity factor
from the hyperbola through a user gain: ``gaintype="user"``, ``gainprm`` = MuJoCo's nine muscle
parameters with ``vmax`` = the intrinsic ``Vmax`` (in MuJoCo's ``L0``) and ``gainprm[9] = k_c``;
:func:`install_exact_gain` sets ``mujoco.set_mjcb_act_gain`` to :func:`exact_gain` (a Python
callback: ``benchmarks/mujoco_exact_gain.py`` measures its cost per step against plain muscles).

Examples
--------
>>> r, err_max, err_rms = fit_vmax(8.53)
>>> round(r, 3), round(err_max, 3), round(err_rms, 3)
(0.463, 0.138, 0.074)
>>> float(exact_fv(0.0, 8.53, 1.2)), round(float(exact_fv(-0.5, 8.53, 1.2)), 6)   # the hyperbola at u = 0.5
(1.0, 0.094967)
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.optimize import minimize_scalar

from ..hill import hill_hyperbola

__all__ = ["FIT_POINTS", "FIXED_SHAPE_CURVES", "mujoco_fv", "exact_fv", "fit_vmax", "exact_gain_prm", "exact_gain", "install_exact_gain",
           "uninstall_exact_gain"]

#: velocities of the vmax fit: u = 0..1 of the intrinsic Vmax
FIT_POINTS = np.linspace(0.0, 1.0, 101)


def mujoco_fv(V, fvmax=1.2):
    """MuJoCo's force-velocity factor at ``V`` = velocity / (L0 vmax), lengthening positive."""
    V = np.asarray(V, float)
    y = np.maximum(fvmax - 1.0, 1e-15)
    ecc = np.where(V <= y, fvmax - (y - V) ** 2 / y, fvmax)
    return np.where(V <= -1.0, 0.0, np.where(V <= 0.0, (V + 1.0) ** 2, ecc))


def exact_fv(V, kc, fvmax=1.2):
    """The exact route's factor: the hyperbola in shortening (``V`` = velocity / (L0 Vmax), 0 beyond
    ``V = -1``), MuJoCo's lengthening branch with ``fvmax`` above 0."""
    V = np.asarray(V, float)
    u = np.clip(-V, 0.0, 1.0)
    con = np.array([hill_hyperbola(float(x), float(kc)) for x in np.atleast_1d(u)]).reshape(u.shape)
    return np.where(V <= 0.0, np.where(V <= -1.0, 0.0, con), mujoco_fv(V, fvmax))


def _degroote_fv(V):
    """DeGroote-Fregly's curve; OpenSim bounds the normalised fibre velocity at -1 (its factor
    there is 5e-4: the fibre cannot shorten faster)."""
    from .tool_models import DeGrooteFregly2016
    return DeGrooteFregly2016.fv(np.maximum(np.asarray(V, float), -1.0))


#: the fixed-shape curves :func:`fit_vmax` fits, of ``V`` = velocity / vmax (lengthening positive)
FIXED_SHAPE_CURVES = {"mujoco": mujoco_fv, "DeGrooteFregly2016Muscle": _degroote_fv}


@lru_cache(maxsize=512)
def _fit(kc: float, curve: str) -> tuple:
    target = np.array([hill_hyperbola(float(u), kc) for u in FIT_POINTS])
    fv = FIXED_SHAPE_CURVES[curve]

    def err(r):
        return float(np.sum((fv(-FIT_POINTS / r) - target) ** 2))

    sol = minimize_scalar(err, bounds=(0.05, 20.0), method="bounded", options={"xatol": 1e-10})
    d = fv(-FIT_POINTS / sol.x) - target
    return float(sol.x), float(np.abs(d).max()), float(np.sqrt(np.mean(d * d)))


def fit_vmax(kc: float, curve: str = "mujoco") -> tuple[float, float, float]:
    """``(r, max_abs, rms)``: a fixed-shape curve's ``vmax = r Vmax`` least-squares fitted to the
    hyperbola of curvature ``kc`` over ``u = 0..1`` (:data:`FIT_POINTS`), and the residual in units
    of the isometric force. ``curve``: "mujoco" (MuJoCo's ``(1 + V)^2``) or
    "DeGrooteFregly2016Muscle" (OpenSim's DeGroote-Fregly curve, also fixed in shape).

    Examples
    --------
    >>> r, e, _ = fit_vmax(8.53, "DeGrooteFregly2016Muscle")
    >>> round(r, 3), round(e, 3)
    (0.523, 0.09)
    """
    if curve not in FIXED_SHAPE_CURVES:
        from ..params import ParameterError
        raise ParameterError(f"fit_vmax: curve {curve!r}, rule: one of {list(FIXED_SHAPE_CURVES)}")
    return _fit(round(float(kc), 12), curve)


def exact_gain_prm(gainprm, Vmax_L0_per_s: float, kc: float) -> np.ndarray:
    """The user gain's ``gainprm`` (10): the muscle's own with ``vmax`` = the intrinsic ``Vmax``
    and ``gainprm[9] = kc``."""
    p = np.array(gainprm, float)[:10].copy()
    p[6] = Vmax_L0_per_s
    p[9] = kc
    return p


def exact_gain(m, d, i: int) -> float:
    """``mjcb_act_gain`` of the exact route: MuJoCo's ``-F0 FL(l)`` times :func:`exact_fv`."""
    import mujoco
    prm = m.actuator_gainprm[i]
    lr = m.actuator_lengthrange[i]
    base = mujoco.mju_muscleGain(float(d.actuator_length[i]), 0.0, lr, float(m.actuator_acc0[i]), prm[:9])
    L0 = (lr[1] - lr[0]) / max(1e-15, prm[1] - prm[0])
    V = float(d.actuator_velocity[i]) / max(1e-15, L0 * prm[6])
    if V <= 0.0:
        u = min(-V, 1.0)
        return base * (1.0 - u) / (1.0 + prm[9] * u)
    return base * float(mujoco_fv(V, prm[8]))


def install_exact_gain() -> None:
    """Route MuJoCo's user gains (``gaintype="user"``) to :func:`exact_gain` (process-wide). Call
    it after loading the model: MuJoCo's compiler evaluates the gains before a Python ``MjModel``
    exists, and a Python callback cannot run there (without it a user gain is 0 while compiling,
    which only the compiler's own estimates see)."""
    import mujoco
    mujoco.set_mjcb_act_gain(exact_gain)


def uninstall_exact_gain() -> None:
    import mujoco
    mujoco.set_mjcb_act_gain(None)
