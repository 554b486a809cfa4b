"""A fibre-typed MJCF model checked in MuJoCo: it loads, it steps, and each typed muscle's
force-velocity curve, from ``mj_forward`` at set velocities, against the intended hyperbola.

Needs ``mujoco``. :func:`mujoco_check` loads the typed file with ``mujoco.MjModel.from_xml_path``
(and, when the model has the exact route's user gains, installs :func:`.mujoco_fv.install_exact_gain`
after loading it), steps it ``steps`` times with every control at 0.5, and
then, per typed muscle: from the default pose moves the joints (along the muscle's moment arm) to
the length where its normalised length is 1 (the force-length peak), sets the joint velocities
whose actuator velocity is ``-u Vmax L0`` (``u = 0..u_max`` of the intrinsic Vmax, ``L0`` MuJoCo's
optimal length), and reads ``actuator_force`` with the muscle fully active and, for its passive
part, inactive: ``FV(u) = (F(u) - F_passive) / (F(0) - F_passive)`` against ``(1 - u)/(1 + k_c u)``.
The rows (:data:`CHECK_COLUMNS`) go to ``mujoco_check.csv``.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..hill import hill_hyperbola

__all__ = ["CHECK_COLUMNS", "mujoco_check"]

CHECK_COLUMNS = ["muscle", "route", "vmax", "intrinsic_Vmax_L0_per_s", "intrinsic_kc", "max_abs_error", "rms_error",
                 "n_points", "steps_ok", "note"]


def _moment(m, d, i, mujoco) -> np.ndarray:
    """d(actuator length)/d(qvel) of actuator ``i`` at the current pose (one forward per dof)."""
    qvel0 = d.qvel.copy()
    J = np.zeros(m.nv)
    for k in range(m.nv):
        d.qvel[:] = 0.0
        d.qvel[k] = 1.0
        mujoco.mj_forward(m, d)
        J[k] = d.actuator_velocity[i]
    d.qvel[:] = qvel0
    return J


def _to_optimal_length(m, d, i, mujoco, iters: int = 8) -> float:
    """Move the pose along the muscle's moment arm until its normalised length is 1; returns it."""
    prm, lr = m.actuator_gainprm[i], m.actuator_lengthrange[i]
    L0 = (lr[1] - lr[0]) / max(1e-15, prm[1] - prm[0])
    target = lr[0] + (1.0 - prm[0]) * L0
    for _ in range(iters):
        mujoco.mj_forward(m, d)
        err = target - d.actuator_length[i]
        if abs(err) <= 1e-9 * max(L0, 1e-12):
            break
        J = _moment(m, d, i, mujoco)
        n2 = float(J @ J)
        if n2 == 0.0:
            break
        mujoco.mj_integratePos(m, d.qpos, J * (err / n2), 1.0)
    mujoco.mj_forward(m, d)
    return float(prm[0] + (d.actuator_length[i] - lr[0]) / L0)


def mujoco_check(typed, n_points: int = 11, u_max: float = 0.95, steps: int = 20) -> pd.DataFrame:
    """The check of the module doc for a :class:`.fibre_typing.FibreTypedModel` of an MJCF model."""
    import mujoco
    from .mujoco_fv import install_exact_gain, uninstall_exact_gain
    ch = typed.changes
    exact = bool((ch["property"] == "gaintype").any())
    m = mujoco.MjModel.from_xml_path(str(typed.path))      # before the callback: compiling calls no gain
    if exact:
        install_exact_gain()
    try:
        d = mujoco.MjData(m)
        d.ctrl[:] = 0.5
        for _ in range(steps):
            mujoco.mj_step(m, d)
        steps_ok = bool(np.isfinite(d.qpos).all() and np.isfinite(d.act).all())
        rows = []
        u = np.linspace(0.0, u_max, n_points)
        for name, g in ch[ch["property"].isin(["vmax"])].groupby("muscle", sort=False):
            r = g.iloc[0]
            i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            V, kc = float(r["intrinsic_Vmax_L0_per_s"]), float(r["intrinsic_kc"])
            row = {"muscle": name, "route": "exact (user gain)" if exact else "fitted vmax",
                   "vmax": float(m.actuator_gainprm[i, 6]), "intrinsic_Vmax_L0_per_s": V, "intrinsic_kc": kc,
                   "max_abs_error": np.nan, "rms_error": np.nan, "n_points": 0, "steps_ok": steps_ok, "note": ""}
            mujoco.mj_resetData(m, d)
            L = _to_optimal_length(m, d, i, mujoco)
            J = _moment(m, d, i, mujoco)
            if float(J @ J) == 0.0:
                row["note"] = "no moment arm at the default pose: not checked"
                rows.append(row)
                continue
            prm, lr = m.actuator_gainprm[i], m.actuator_lengthrange[i]
            L0 = (lr[1] - lr[0]) / max(1e-15, prm[1] - prm[0])
            adr = m.actuator_actadr[i]
            F = np.empty(u.size)
            for k, x in enumerate(u):
                d.qvel[:] = J * (-x * V * L0 / float(J @ J))
                d.act[:] = 0.0
                mujoco.mj_forward(m, d)
                passive = d.actuator_force[i]
                d.act[adr] = 1.0
                mujoco.mj_forward(m, d)
                F[k] = d.actuator_force[i] - passive
            fv = F / F[0]
            err = fv - np.array([hill_hyperbola(float(x), kc) for x in u])
            row.update(max_abs_error=float(np.abs(err).max()), rms_error=float(np.sqrt(np.mean(err ** 2))),
                       n_points=int(u.size), note=f"at normalised length {L:.4f}")
            rows.append(row)
    finally:
        if exact:
            uninstall_exact_gain()
    return pd.DataFrame(rows, columns=CHECK_COLUMNS)
