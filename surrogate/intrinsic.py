"""The intrinsic force-velocity curve: steady shortening through the optimal length L0.

What a whole-muscle model receives (docs/theory.md, "What a whole-muscle model receives"). Two
quantities are kept apart everywhere, by name:

- the **protocol** quantity: load clamps from the isometric state at L0, velocity over the
  fixed 20-50 ms window after the release, at the run's temperature (the paper's tables, and
  what experiments on skinned fibres measure);
- the **intrinsic** quantity: the tension of a specimen shortening at constant velocity V as
  it passes L0, once every fibre's series element has settled to its steady length at V (an
  isovelocity ramp through L0 that starts long enough before it). OpenSim, MuJoCo and the
  whole-muscle batch get this one. A fixed window does not measure it once the kinetics are
  fast: at 37 C a fibre released for 50 ms has slid far down its force-length curve.

**How it is measured** (FE and 1D alike): an isovelocity ramp at V from the isometric steady
state at a length above L0 (:class:`Ramp`), the tension read as the specimen passes L0
(:func:`read_at_L0`). Why a ramp and not a load clamp: in a ramp each fibre type settles on its
own, while in a load clamp of a mixed bundle the types must first share the load out (docs/theory.md section 5:
0.1-0.3 s at 12 C, during which the CEs run down their force-length curve). Why at L0: there the
matrix carries no stress (a homogeneous specimen is at F = I), so the reading has no matrix
share. Reading instead where the CEs sit at their isometric stretch puts the bundle 5-7 % short
of L0 at light loads, where the compressed matrix takes 9 % of the load and the fitted Vmax
falls 4-9 % (1D, 12 and 37 C).

**Grips: lateral-free** (:data:`INTRINSIC_GRIPS`). The intrinsic curve is the tissue's, not the
specimen holder's: with lateral-free end sections a prismatic fibre or bundle of bonded fibres
deforms homogeneously, and the FE's reading is the 1D model's with the matrix in parallel (to
1e-3, tests/fullfem/test_fe_intrinsic.py). With the source's clamped ends the ramps' long
stretched starts (up to 1.35 L0) leave the clamped regions and the middle at different
stretches as the specimen passes L0, and the parallel element's force there biases the reading
by up to +17 % at light loads (the coarse slow fibre, measured); that is a property of the
holding, mesh-dependent, and it belongs to the protocol quantity, whose load clamps keep the
source's clamped ends.

**The 1D curves beside it.** :meth:`surrogate.bundle.HillBundle.steady_stress` is the CEs' own
force-velocity relation at their isometric stretch (f_l held: the "1D steady curve");
:meth:`~surrogate.bundle.HillBundle.steady_stress_at_L0` the steady state at fibre stretch 1
(``MuscleBatch.steady_stress`` at length 1, what the one-muscle exports are fitted to). The
ramp's reading lies within 1.8 % of both in force (at L0 a lightly loaded CE is above its
optimum, and along the ramp f_l still changes); in the intrinsic fit its Vmax is 0.3-1.4 % below
the steady curve's and its k_c within 1.8 % (1D, 12-37 C, slow fractions 0-1).

**Scaled with the kinetics.** V comes from the 1D intrinsic curve at each load fraction
(:data:`INTRINSIC_LOADS`, of the isometric stress at L0). The ramp's settling time (from its
start to L0) is the shortest ``T0 2^(j/4)`` (``T0`` a tenth of the fastest unit's
``1/|rmax|``) for which the 1D model's reading moves by less than ``tol`` of the isometric
stress when the time is doubled, times :data:`SETTLE_MARGIN`; the start length is 1 + V times that time. At 37 C
rates are ~14x those at 12 C, so the times shrink and the start lengths stay about the same.

**The fit** (:data:`INTRINSIC_FIT`): the Hill hyperbola with P0 fixed at the isometric stress
at L0, least squares in velocity (the curve's velocities at the given loads), over loads
0.05-0.8.

Examples
--------
>>> from surrogate import load_parameter_set
>>> from surrogate.bundle import HillBundle
>>> hb = HillBundle.from_types(load_parameter_set(), {"fast": 1.0})
>>> r = design_ramps(hb, loads=(0.3,))[0]
>>> bool(r.start_length_L0 > 1.0), round(r.V_L0_per_s, 4)
(True, 0.1751)
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .params import RMAX, ParameterError

__all__ = ["INTRINSIC_LOADS", "INTRINSIC_FIT", "INTRINSIC_GRIPS", "SETTLE_MARGIN", "OVERRUN", "Ramp", "read_at_L0", "design_ramps"]

#: load fractions (of the isometric stress at L0) whose steady velocities sample the intrinsic
#: curve: 0.05-0.8, the range the hyperbola is fitted over
INTRINSIC_LOADS = (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8)
#: the FE grips of the intrinsic ramps (module doc): lateral-free end sections
INTRINSIC_GRIPS = "free"
#: how the intrinsic Hill fit is made (``homogenize.fit_hill`` arguments)
INTRINSIC_FIT = {"space": "velocity", "fixed": ("P0",)}
#: the ramp's settling time is this times the 1D model's converged one
SETTLE_MARGIN = 1.2
#: the ramp runs on past L0 by this fraction of its settling time
OVERRUN = 0.2


@dataclass(frozen=True)
class Ramp:
    """One isovelocity ramp of the intrinsic protocol: shortening at ``V_L0_per_s`` from the
    isometric state at ``start_length_L0`` for ``duration_s`` (time steps up to ``dt_max_s``),
    reaching L0 after ``settle_s``. ``load_fraction`` is the load (of the isometric stress) the
    1D intrinsic curve has at V; the FE's own tension there is what its run reads."""

    load_fraction: float
    V_L0_per_s: float
    start_length_L0: float
    duration_s: float
    dt_max_s: float
    settle_s: float

    def to_dict(self) -> dict:
        return asdict(self)


def read_at_L0(df) -> float:
    """Tension (kPa) of a ramp's trace (columns ``length_L0``, ``stress_kPa``) as it passes
    L0 (linear between the rows of the last downward crossing of length 1); NaN if it does not.

    Examples
    --------
    >>> import pandas as pd
    >>> read_at_L0(pd.DataFrame({"length_L0": [1.02, 1.01, 0.99], "stress_kPa": [90.0, 80.0, 60.0]}))
    70.0
    """
    L = df["length_L0"].to_numpy(float) - 1.0
    P = df["stress_kPa"].to_numpy(float)
    idx = np.flatnonzero((L[:-1] > 0.0) & (L[1:] <= 0.0))
    if idx.size == 0:
        return math.nan
    i = idx[-1]
    f = L[i] / (L[i] - L[i + 1])
    return float(P[i] + f * (P[i + 1] - P[i]))


def _settle(bundle, V: float, activation, tol: float, P_iso: float, n_steps: int) -> float:
    """The 1D model's settling time (s) of a ramp at V: the shortest ``T0 2^(j/4)`` whose
    reading at L0 differs from that of a ramp twice as long by at most ``tol P_iso``."""
    T0 = 0.1 / float(np.max(np.abs(bundle.P[:, RMAX])))
    readings = {}

    def reading(j):
        if j not in readings:
            T = T0 * 2.0 ** (j / 4.0)
            dur = (1.0 + OVERRUN) * T
            readings[j] = read_at_L0(bundle.ramp(V, 1.0 + V * T, dur, dur / n_steps, activation))
        return readings[j]

    for j in range(0, 56):
        if abs(reading(j) - reading(j + 4)) <= tol * P_iso:
            return T0 * 2.0 ** (j / 4.0)
    raise ParameterError(f"intrinsic ramp at V = {V:.6g} L0/s: the 1D reading did not settle within "
                         f"{T0 * 2.0 ** 14:.3g} s (tol {tol:g} of the isometric stress)")


def design_ramps(bundle, loads=INTRINSIC_LOADS, activation=None, *, tol: float = 1e-4,
                 steps_per_ramp: int = 60, n_1d_steps: int = 2000, margin: float = SETTLE_MARGIN) -> list[Ramp]:
    """The intrinsic protocol's ramps of ``bundle`` (a :class:`surrogate.bundle.HillBundle`,
    its matrix in parallel or not) at ``loads`` (fractions of its isometric stress at L0),
    scaled with its kinetics (module doc): settling time ``margin`` x the 1D model's, time steps
    up to ``duration / steps_per_ramp`` (60: against 120, the 1D model's intrinsic Vmax moves by
    at most 0.03 %, k_c 0.10 %, Vopt 0.01 %, Pmax 0.04 % at 12-37 C and slow fractions 0-1;
    benchmarks/intrinsic_convergence.py measures the FE's)."""
    P_iso = bundle.isometric_stress(activation)
    out = []
    for p in loads:
        if not 0.0 < p < 1.0:
            raise ParameterError(f"intrinsic load fraction {p!r} violates rule 0 < p < 1")
        V = bundle.steady_velocity_at_L0(p * P_iso, activation)
        T = margin * _settle(bundle, V, activation, tol, P_iso, n_1d_steps)
        dur = (1.0 + OVERRUN) * T
        out.append(Ramp(float(p), float(V), float(1.0 + V * T), float(dur), float(dur / steps_per_ramp), float(T)))
    return out
