"""Load the exported muscle models in OpenSim and MuJoCo and compare their forces with the surrogate.

Needs the optional tools (``pip install -e ".[musculoskeletal]"``: ``opensim``, ``mujoco``);
:func:`available` says which are importable. Every force here is the *tool's own*
evaluation of the written file:

- **OpenSim** (Thelen2003Muscle, DeGrooteFregly2016Muscle): the model file is loaded,
  the slider coordinate set to the muscle-tendon length and speed, the activation set,
  and the muscle's fibre state (fibre length, or DeGroote's normalised tendon force)
  solved so that the fibre velocity OpenSim computes from it equals the muscle-tendon
  velocity (the steady state: tendon at constant length); then ``realizeDynamics`` and
  the tendon force. At zero velocity this is the muscle's fibre equilibrium.
- **MuJoCo** (``<muscle>``): ``qpos`` = length, ``qvel`` = velocity, ``act`` = activation,
  ``mj_forward``, ``-actuator_force``.
- **Release against a constant load** (the load clamp): MuJoCo integrates the model's
  body (its mass in the file) with the load as an applied joint force for 0.1 s; OpenSim
  quasi-statically, as the surrogate's own load clamp does: the tendon carries the load
  from the release on, and the fibre length follows the fibre velocity OpenSim computes
  (Heun steps of 0.5 ms; a forward simulation of the body would ring with the compliant
  tendon for longer than the window). The velocity is the slope of the muscle-tendon
  length over the window (default 20-50 ms), compared with the surrogate's load clamp.

Rows of ``musculoskeletal_check.csv`` (:func:`check_rows`): ``tool, muscle_model,
quantity, activation, velocity_L0_per_s, length_L0, surrogate_force_N, tool_force_N,
rel_error, surrogate_velocity_L0_per_s, tool_velocity_L0_per_s``. Force rows
(``force_length``, ``force_length_passive``, ``force_velocity``) give the state and both
forces; ``rel_error`` is (tool - surrogate) / the surrogate's isometric force at L0
(pointwise ratios are meaningless where the force goes to zero). Release rows
(``release_velocity``) give the load in both force columns, both shortening velocities
in the last two columns, and ``rel_error`` = (tool - surrogate) / surrogate velocity.
"""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy.optimize import brentq

from ..bundle import HillBundle
from .export import A_PASSIVE, FitGrid, ToolFit, surrogate_steady_stress

__all__ = ["available", "opensim_steady_force", "mujoco_steady_force", "opensim_release_velocity",
           "mujoco_release_velocity", "check_rows", "CHECK_COLUMNS"]

CHECK_COLUMNS = ["tool", "muscle_model", "quantity", "activation", "velocity_L0_per_s", "length_L0",
                 "surrogate_force_N", "tool_force_N", "rel_error", "surrogate_velocity_L0_per_s",
                 "tool_velocity_L0_per_s"]


def available() -> dict[str, bool]:
    """Which tools are importable here."""
    return {t: importlib.util.find_spec(t) is not None for t in ("opensim", "mujoco")}


# ------------------------------------------------------------------------------ OpenSim
class OpenSimMuscle:
    """One muscle of a written .osim file, with a state to evaluate it in."""

    def __init__(self, path, muscle: str):
        import opensim as osim
        osim.Logger.setLevelString("error")
        self.model = osim.Model(str(path))
        self.state = self.model.initSystem()
        self.coord = self.model.getCoordinateSet().get("length")
        base = self.model.getMuscles().get(muscle)
        self.kind = base.getConcreteClassName()
        self.muscle = getattr(osim, self.kind).safeDownCast(base)
        self.L0 = self.coord.getDefaultValue()
        self.F0 = self.muscle.getMaxIsometricForce()
        self.ts = self.muscle.getTendonSlackLength()

    def _tendon_strain(self) -> float:
        if self.kind == "Thelen2003Muscle":
            return self.muscle.get_FmaxTendonStrain()
        return self.muscle.getTendonForceLengthCurve().get_strain_at_one_norm_force()

    def _fibre_velocity(self, x):
        s, m = self.state, self.muscle
        if self.kind != "DeGrooteFregly2016Muscle":
            m.setFiberLength(s, x)
        else:
            m.setStateVariableValue(s, "normalized_tendon_force", x)
            # a z change does not invalidate the Position-stage muscle length cache, which
            # for DeGroote depends on the tendon force: touch the coordinate to invalidate it
            self.coord.setValue(s, self.coord.getValue(s), False)
        self.model.realizeDynamics(s)
        return m.getFiberVelocity(s)

    def _set(self, a, length_m, speed_m_s):
        s = self.state
        self.coord.setValue(s, length_m, False)
        self.coord.setSpeedValue(s, speed_m_s)
        self.muscle.setActivation(s, a)

    def solve_fibre(self, speed_m_s, length_m):
        """The fibre state whose fibre velocity is ``speed_m_s`` (the steady state), set in
        ``state``, or None where the fibre cannot shorten that fast even with the tendon slack
        (force 0)."""
        f = lambda x: self._fibre_velocity(x) - speed_m_s
        fibre_state = self.kind != "DeGrooteFregly2016Muscle"     # else: the normalised tendon force
        if fibre_state:
            hi = length_m - self.ts * (1 + 1e-9)
            lo = max(length_m - self.ts * (1.0 + 4.0 * self._tendon_strain()), 1e-3 * hi)
        else:
            lo, hi = 0.0, 2.5
        slack = hi if fibre_state else lo                         # the fastest-shortening end
        if f(slack) > 0:
            return None
        x = brentq(f, lo, hi, xtol=1e-15, rtol=1e-13, maxiter=200)
        self._fibre_velocity(x)                    # leave the state at the root, realized
        return x

    def steady_force(self, a, length_L0, velocity_L0_per_s, *, passive: bool = False):
        """Steady tendon force (N); with ``passive``, also the passive fibre force along the
        tendon (N, the elastic element only: damping stays in the first) of the same state."""
        self._set(a, length_L0 * self.L0, velocity_L0_per_s * self.L0)
        if self.solve_fibre(velocity_L0_per_s * self.L0, length_L0 * self.L0) is None:
            return (0.0, 0.0) if passive else 0.0
        F = self.muscle.getTendonForce(self.state)
        if not passive:
            return F
        return F, self.muscle.getPassiveFiberForceAlongTendon(self.state)


def opensim_steady_force(path, muscle: str, activation, length_L0, velocity_L0_per_s) -> np.ndarray:
    """OpenSim's steady tendon force (N) of ``muscle`` in the model file ``path``."""
    m = OpenSimMuscle(path, muscle)
    a, L, v = np.broadcast_arrays(*(np.asarray(x, float) for x in (activation, length_L0, velocity_L0_per_s)))
    return np.array([m.steady_force(*x) for x in zip(a.ravel(), L.ravel(), v.ravel())]).reshape(a.shape)


def opensim_release_velocity(path, muscle: str, load_N: float, *, duration_s: float = 0.05,
                             window_s=(0.02, 0.05), dt_s: float = 5e-4, activation: float = 1.0) -> float:
    """Shortening velocity (L0/s) after a quasi-static release to ``load_N`` (see module doc)."""
    m = OpenSimMuscle(path, muscle)
    L0 = m.L0
    m._set(activation, L0, 0.0)
    if m.kind != "DeGrooteFregly2016Muscle":
        # tendon length carrying the load: fse(lt) = load / F0, solved through the model
        def tendon_force(lf_, L):
            m._set(activation, L, 0.0)
            m.muscle.setFiberLength(m.state, lf_)
            m.model.realizeDynamics(m.state)
            return m.muscle.getTendonForce(m.state)
        lf0 = m.solve_fibre(0.0, L0)
        lt = brentq(lambda lt_: tendon_force(lf0, lf0 + lt_) - load_N, m.ts, m.ts * 3.0, xtol=1e-16)

        def rate(lf_):
            m._set(activation, lf_ + lt, 0.0)
            return m._fibre_velocity(lf_)
        state, length = lf0, lambda x: x + lt
    else:
        x_load = load_N / m.F0

        def rate(L):          # the fibre velocity at the load, with the MTU at length L
            m._set(activation, L, 0.0)
            return m._fibre_velocity(x_load)
        # the MTU length right after the release: the fibre length of the isometric state,
        # plus the tendon length at the load
        m.solve_fibre(0.0, L0)                     # leaves the isometric state in m.state
        lf0 = m.muscle.getFiberLength(m.state)
        m._fibre_velocity(x_load)                  # sets the load's tendon force (and realizes)
        lt = m.muscle.getTendonLength(m.state)
        state, length = lf0 + lt, lambda x: x
    t = np.arange(0.0, duration_s + 0.5 * dt_s, dt_s)
    xs = [state]
    for _ in t[1:]:
        k1 = rate(xs[-1])
        k2 = rate(xs[-1] + dt_s * k1)
        xs.append(xs[-1] + 0.5 * dt_s * (k1 + k2))
    Ls = np.array([length(x) for x in xs]) / L0
    return _window_velocity(t, Ls, window_s)


def _window_velocity(t, length_L0, window_s) -> float:
    sel = (t >= window_s[0] - 1e-12) & (t <= window_s[1] + 1e-12)
    return float(-np.polyfit(t[sel], length_L0[sel], 1)[0])


# ------------------------------------------------------------------------------- MuJoCo
def _mujoco(path):
    import mujoco
    model = mujoco.MjModel.from_xml_path(str(path))
    return mujoco, model, mujoco.MjData(model)


def mujoco_steady_force(path, actuator: str, activation, length_L0, velocity_L0_per_s, L0_m: float) -> np.ndarray:
    """MuJoCo's muscle force (N, tension positive) of ``actuator`` at the given states."""
    mujoco, model, data = _mujoco(path)
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, actuator)
    a, L, v = np.broadcast_arrays(*(np.asarray(x, float) for x in (activation, length_L0, velocity_L0_per_s)))
    out = np.empty(a.shape)
    for idx in np.ndindex(a.shape):
        data.qpos[0], data.qvel[0] = L[idx] * L0_m, v[idx] * L0_m
        data.act[:] = 0.0
        data.act[i] = a[idx]
        mujoco.mj_forward(model, data)
        out[idx] = -data.actuator_force[i]
    return out


def mujoco_release_velocity(path, actuator: str, load_N: float, L0_m: float, *, duration_s: float = 0.05,
                            window_s=(0.02, 0.05), activation: float = 1.0) -> float:
    """Shortening velocity (L0/s) of the body released at L0 against ``load_N`` (forward dynamics)."""
    mujoco, model, data = _mujoco(path)
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, actuator)
    data.qpos[0], data.qvel[0] = L0_m, 0.0
    data.act[:] = 0.0
    data.act[i] = activation
    data.ctrl[:] = 0.0
    data.ctrl[i] = activation
    n = int(round(duration_s / model.opt.timestep))
    t, L = np.empty(n + 1), np.empty(n + 1)
    t[0], L[0] = 0.0, L0_m
    for j in range(1, n + 1):
        data.qfrc_applied[0] = load_N            # pulls the body away: lengthens the muscle
        mujoco.mj_step(model, data)
        t[j], L[j] = data.time, data.qpos[0]
    return _window_velocity(t, L / L0_m, window_s)


# ------------------------------------------------------------------------------- table
def check_rows(bundle: HillBundle, fits: Sequence[ToolFit], files: Sequence[Path], *,
               loads: Sequence[float] = (0.3,), activations: Sequence[float] = (1.0, 0.5),
               n_lengths: int = 9, n_velocities: int = 7, window_s=(0.02, 0.05)) -> list[dict]:
    """Evaluate the written files in the installed tools at the fit grid (coarser) and at
    ``activations``, plus one release per load; rows of ``musculoskeletal_check.csv``."""
    have = available()
    by_model = {}
    for p in map(Path, files):
        if p.suffix == ".osim":
            by_model[p.stem.split("_", 1)[1]] = p
        elif p.suffix == ".xml":
            by_model["muscle"] = p
    grid = FitGrid.for_bundle(bundle, n_lengths, n_velocities)
    P_iso = float(surrogate_steady_stress(bundle, 1.0, 1.0, 0.0))
    rows = []
    for f in fits:
        if f.name != "bundle":
            continue
        tool = "mujoco" if f.muscle_model == "muscle" else "opensim"
        if not have[tool] or f.muscle_model not in by_model:
            continue
        path = by_model[f.muscle_model]
        area_m2 = f.F0_N / (f.P0_kPa * 1e3)
        F_iso = P_iso * 1e3 * area_m2
        states = []
        for a in activations:
            states.append(("force_length", np.full_like(grid.lengths_L0, a), grid.lengths_L0,
                           np.zeros_like(grid.lengths_L0)))
            v = grid.velocities_L0_per_s
            states.append(("force_velocity", np.full_like(v, a), np.ones_like(v), v))
        L = grid.lengths_L0
        states.append(("force_length_passive", np.full_like(L, A_PASSIVE), L, np.zeros_like(L)))
        for q, a, L, v in states:
            sur = surrogate_steady_stress(bundle, a, L, v) * 1e3 * area_m2
            if tool == "opensim":
                got = opensim_steady_force(path, f.name, a, L, v)
            else:
                got = mujoco_steady_force(path, f.name, a, L, v, f.L0_m)
            for j in range(len(a)):
                rows.append({"tool": tool, "muscle_model": f.muscle_model, "quantity": q,
                             "activation": float(a[j]), "velocity_L0_per_s": float(-v[j]),
                             "length_L0": float(L[j]), "surrogate_force_N": float(sur[j]),
                             "tool_force_N": float(got[j]), "rel_error": float((got[j] - sur[j]) / F_iso),
                             "surrogate_velocity_L0_per_s": math.nan, "tool_velocity_L0_per_s": math.nan})
        for p in loads:
            load = p * F_iso
            d = bundle.load_clamp(p, duration_s=window_s[1], dt_s=1e-4)
            tt, Ls = d["time_s"].to_numpy(), d["length_L0"].to_numpy()
            v_sur = _window_velocity(tt[tt >= 0], Ls[tt >= 0], window_s)
            if tool == "opensim":
                v_tool = opensim_release_velocity(path, f.name, load, duration_s=window_s[1], window_s=window_s)
            else:
                v_tool = mujoco_release_velocity(path, f.name, load, f.L0_m, duration_s=window_s[1],
                                                 window_s=window_s)
            rows.append({"tool": tool, "muscle_model": f.muscle_model, "quantity": "release_velocity",
                         "activation": 1.0, "velocity_L0_per_s": math.nan, "length_L0": 1.0,
                         "surrogate_force_N": load, "tool_force_N": load,
                         "rel_error": (v_tool - v_sur) / v_sur, "surrogate_velocity_L0_per_s": v_sur,
                         "tool_velocity_L0_per_s": v_tool})
    return rows
