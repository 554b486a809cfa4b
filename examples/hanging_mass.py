"""A hanging mass lifted and lowered by the bundle surrogate, side by side with OpenSim and MuJoCo.

A muscle made of the bundle (fibre length L0 = 10 cm, cross-section 1 cm^2) holds a 0.5 kg
mass against gravity on a vertical slider. Activation follows the law's f_a(t) (docs/theory.md section 1): 0.05 until
t0 = 0.05 s, rising towards 1 (S = 50/s), decaying from t1 = 0.30 s. The mass starts at rest in
the static equilibrium of activation 0.05 (the passive PE carries most of it), is lifted while
activation is high and sinks back after t1. Four integrations of the same motion:

The muscle is ``MuscleBatch.from_bundle_file`` of the bundle file (or ``MuscleBatch.from_bundle`` of
the default bundle): the units with the matrix in parallel, the same model the tool fits see.

1. ``solve_ivp`` (Radau) on the state (length, velocity, lambda_m per unit) with the explicit
   state-derivative form ``MuscleBatch.ce_rate`` and ``MuscleBatch.stress``;
2. fixed steps (0.1 ms) with the implicit CE step ``MuscleBatch.ce_step`` (backward Euler,
   well posed at any activation) and symplectic Euler for the mass;
3. OpenSim 4 forward dynamics (``Manager``) of the exported Thelen2003Muscle model (fitted to the
   same bundle by ``surrogate.musculoskeletal``), the control prescribed as f_a(t) and Thelen's
   activation time constants set to 1 ms, so that its activation follows f_a within ~1 ms;
4. MuJoCo forward dynamics of the exported ``<muscle>`` (rigid tendon).

1 and 2 are the same model and must agree closely; 3 and 4 differ by the mapping error of their
muscle families (docs/guide/musculoskeletal.md).

Run: ``python examples/hanging_mass.py [--bundle results/surrogate_bundle.toml] [--out DIR]``
(writes ``hanging_mass.png`` and ``hanging_mass.csv``; OpenSim / MuJoCo are skipped with a note
when they are not installed: ``pip install -e ".[musculoskeletal]"``).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from surrogate import load_parameter_set
from surrogate.batch import MuscleBatch
from surrogate.bundle import HillBundle
from surrogate.export import load_bundle_model
from surrogate.hill import activation
from surrogate.musculoskeletal import fit_tool_model, write_mujoco_model, write_opensim_model
from surrogate.musculoskeletal.tool_check import available

L0_M, AREA_M2, MASS_KG, G = 0.10, 1e-4, 0.5, 9.81
A0, A1, T0, T1, S = 0.05, 1.0, 0.05, 0.30, 50.0
DURATION_S = 0.6


def act(t: float) -> float:
    return activation(t, T0, T1, S, A0, A1)


def force_N(stress_kPa):
    return np.asarray(stress_kPa) * 1e3 * AREA_M2


def rest_length(muscle: MuscleBatch) -> float:
    """Static equilibrium at activation A0: steady muscle force = weight."""
    f = lambda L: force_N(muscle.steady_stress(L, 0.0, A0))[0] - MASS_KG * G
    return brentq(f, 0.8, 1.8, xtol=1e-14)


def run_ivp(muscle: MuscleBatch, L_rest: float):
    n = len(muscle.units)

    def rhs(t, y):
        L, v, lm = y[0], y[1], y[2:]
        F = force_N(muscle.stress(lm[None], L))[0]
        dlm = muscle.ce_rate(lm[None], L, act(t))[0]
        return np.r_[v, (G - F / MASS_KG) / L0_M, dlm]      # lengths in L0, velocity in L0/s

    y0 = np.r_[L_rest, 0.0, muscle.isometric_lambda_m(A0, L_rest)[0]]
    t = np.linspace(0.0, DURATION_S, 601)
    sol = solve_ivp(rhs, (0.0, DURATION_S), y0, method="Radau", t_eval=t, rtol=1e-9, atol=1e-11,
                    max_step=1e-3)
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    assert n == sol.y.shape[0] - 2
    return t, sol.y[0]


def run_implicit(muscle: MuscleBatch, L_rest: float, dt: float = 1e-4):
    n_steps = int(round(DURATION_S / dt))
    L, v = L_rest, 0.0
    lm = muscle.isometric_lambda_m(A0, L_rest)
    F = force_N(muscle.stress(lm, L))[0]
    t_out, L_out = [0.0], [L]
    for i in range(1, n_steps + 1):
        t = i * dt
        v += dt * (G - F / MASS_KG) / L0_M                   # symplectic Euler for the mass, L0/s
        L += dt * v
        lm, stress, _ = muscle.ce_step(lm, L, dt, act(t))    # backward Euler for the CE
        F = force_N(stress)[0]
        t_out.append(t)
        L_out.append(L)
    t_out, L_out = np.array(t_out), np.array(L_out)
    keep = np.isclose(np.mod(t_out + 1e-12, 1e-3), 0.0, atol=2e-12) | (t_out == 0.0)
    return t_out[keep], L_out[keep]


def run_opensim(bundle: HillBundle, out: Path):
    import opensim as osim
    from surrogate.musculoskeletal.tool_check import opensim_steady_force
    fit = fit_tool_model("Thelen2003Muscle", bundle, L0_m=L0_M, area_m2=AREA_M2)
    path = write_opensim_model(out / "hanging_mass_Thelen2003Muscle.osim", [fit], body_mass_kg=MASS_KG,
                               header="examples/hanging_mass.py: L0 = 10 cm, area = 1 cm^2, mass 0.5 kg")
    L_rest = brentq(lambda L: opensim_steady_force(path, "bundle", A0, L, 0.0) - MASS_KG * G, 0.8, 1.8,
                    xtol=1e-12)
    osim.Logger.setLevelString("error")
    model = osim.Model(str(path))
    model.setGravity(osim.Vec3(G, 0.0, 0.0))                # along the slider: lengthens the muscle
    muscle = osim.Thelen2003Muscle.safeDownCast(model.getMuscles().get("bundle"))
    # Thelen2003Muscle cannot ignore its activation dynamics: 1 ms time constants make its
    # activation follow the prescribed control within about 1 ms
    muscle.set_activation_time_constant(1e-3)
    muscle.set_deactivation_time_constant(1e-3)
    ctrl = osim.PrescribedController()
    ctrl.addActuator(muscle)
    fn = osim.PiecewiseLinearFunction()
    for t in np.linspace(0.0, DURATION_S, 1201):
        fn.addPoint(float(t), act(float(t)))
    ctrl.prescribeControlForActuator("bundle", fn)
    model.addController(ctrl)
    state = model.initSystem()
    model.getCoordinateSet().get("length").setValue(state, L_rest * L0_M)
    muscle.setActivation(state, A0)
    model.equilibrateMuscles(state)
    manager = osim.Manager(model)
    manager.setIntegratorAccuracy(1e-7)
    manager.initialize(state)
    manager.integrate(DURATION_S)
    table = manager.getStatesTable()
    t = np.array(table.getIndependentColumn())
    col = table.getDependentColumn("/jointset/slider/length/value")
    L = np.array([col[i] for i in range(col.size())]) / L0_M
    return t, L


def run_mujoco(bundle: HillBundle, out: Path):
    import mujoco
    fit = fit_tool_model("muscle", bundle, L0_m=L0_M, area_m2=AREA_M2)
    path = write_mujoco_model(out / "hanging_mass.xml", [fit], body_mass_kg=MASS_KG, timestep_s=1e-4,
                              header="examples/hanging_mass.py: L0 = 10 cm, area = 1 cm^2, mass 0.5 kg")
    L_rest = brentq(lambda L: fit.tool_force_N(A0, L, 0.0) - MASS_KG * G, 0.8, 1.8, xtol=1e-12)
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    data.qpos[0] = L_rest * L0_M
    data.act[0] = A0
    t_out, L_out = [0.0], [L_rest]
    while data.time < DURATION_S - 1e-9:
        data.ctrl[0] = act(data.time)
        data.act[0] = data.ctrl[0]                          # activation prescribed, as in OpenSim
        data.qfrc_applied[0] = MASS_KG * G
        mujoco.mj_step(model, data)
        t_out.append(data.time)
        L_out.append(data.qpos[0] / L0_M)
    return np.array(t_out), np.array(L_out)


def load_muscle(bundle_file=None) -> tuple[HillBundle, MuscleBatch]:
    """The bundle (for the tool fits) and its MuscleBatch, both with the matrix in parallel: a run's
    ``surrogate_bundle.toml``, or by default the input fibre types at the synthetic section's
    area fractions."""
    if bundle_file:
        return load_bundle_model(bundle_file).multi_hill, MuscleBatch.from_bundle_file(bundle_file)
    ps = load_parameter_set()
    fast = 12752.3 / (12752.3 + 13765.0)
    bundle = HillBundle.from_types(ps, {"fast": fast, "slow": 1 - fast}).with_matrix(ps.matrix)
    return bundle, MuscleBatch.from_bundle(bundle)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bundle", default=None, help="surrogate_bundle.toml of a run (default: the input "
                    "fibre types at the synthetic section's area fractions, matrix in parallel)")
    ap.add_argument("--out", default="results/examples/hanging_mass",
                    help="output folder (default results/examples/hanging_mass in the working folder)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bundle, muscle = load_muscle(args.bundle)
    L_rest = rest_length(muscle)
    runs = {}
    for name, fn in (("solve_ivp + ce_rate", lambda: run_ivp(muscle, L_rest)),
                     ("implicit ce_step, 0.1 ms", lambda: run_implicit(muscle, L_rest))):
        t0 = time.perf_counter()
        runs[name] = fn()
        print(f"{name}: {time.perf_counter() - t0:.2f} s")
    have = available()
    for tool, name, fn in (("opensim", "OpenSim Thelen2003Muscle", run_opensim),
                           ("mujoco", "MuJoCo muscle", run_mujoco)):
        if not have[tool]:
            print(f"{name}: skipped ({tool} is not installed; pip install -e \".[musculoskeletal]\")")
            continue
        t0 = time.perf_counter()
        runs[name] = fn(bundle, out)
        print(f"{name}: {time.perf_counter() - t0:.2f} s")
    t_ref, L_ref = runs["solve_ivp + ce_rate"]
    rows = {"time_s": t_ref, "activation": [act(t) for t in t_ref]}
    for name, (t, L) in runs.items():
        rows[f"length_L0[{name}]"] = np.interp(t_ref, t, L)
        d = np.max(np.abs(rows[f"length_L0[{name}]"] - L_ref))
        print(f"  {name}: rest length {L[0]:.4f} L0, shortest {L.min():.4f} L0, "
              f"max |difference| from solve_ivp {d:.2e} L0")
    pd.DataFrame(rows).to_csv(out / "hanging_mass.csv", index=False, float_format="%.10g")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax, axa) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    styles = ["-", "--", "-.", ":"]
    for (name, (t, L)), ls in zip(runs.items(), styles):
        ax.plot(t, L, ls, lw=1.6, label=name)
    ax.set_ylabel("muscle-tendon length (L0)")
    ax.set_title("0.5 kg hanging from the bundle (L0 10 cm, 1 cm$^2$)")
    ax.legend(fontsize=8)
    axa.plot(t_ref, rows["activation"], "k")
    axa.set_xlabel("time (s)")
    axa.set_ylabel("activation")
    fig.tight_layout()
    fig.savefig(out / "hanging_mass.png", dpi=120)
    print(f"wrote {out / 'hanging_mass.png'} and {out / 'hanging_mass.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
