"""Fibre-typed whole models from the command line: ``python -m workflows.musculoskeletal MODEL``.

``python -m workflows.musculoskeletal MODEL [--composition TABLE.csv] [--temperature C] [--out DIR]
[--specific-tension] [--default-slow-fraction S] [--section MUSCLE=SECTION.toml ...] [--exact-fv]
[--check] [--simulate [--excite M1,M2] [--excitation E] [--lock C1,C2] [--coordinate NAME]
[--duration S]]``

writes ``DIR/<model>_fibre_typed.osim`` (or ``.xml`` for an MJCF model: one self-contained file
that loads from there) and ``DIR/changes.csv``
(:func:`surrogate.musculoskeletal.fibre_typing.fibre_type_model`: the shipped composition table
``data/muscle_composition.csv`` and 37 C unless given; default DIR
``results/musculoskeletal/<model>``), and prints a summary: the muscles found by spelling, typed
by rule, defaulted, untouched and why.

- ``--default-slow-fraction S`` types the muscles the table does not name with slow area fraction S;
- ``--section MUSCLE=SECTION.toml`` takes that muscle's slow area fraction from a typed
  cross-section you supply: a config file with a ``[bundle]`` table of ``section_*`` keys, as
  for the FE stage (``data/studies/segmented_example.toml``: a label image typed by a table or a
  stain, with the same loader and cleaning); ``changes.csv`` credits it. Repeat it per muscle;
- ``--exact-fv`` (MJCF): user gains that are the intrinsic hyperbola instead of a fitted
  ``vmax`` (:mod:`surrogate.musculoskeletal.mujoco_fv`; simulate with its ``install_exact_gain``);
- ``--check``: an OpenSim model, ``model_check.csv`` (OpenSim's force-velocity curve of every
  changed muscle, fibre-typed and original, against the map's:
  :func:`surrogate.musculoskeletal.fibre_check.force_velocity_check`); an MJCF model,
  ``mujoco_check.csv`` (the typed model loaded with ``mujoco.MjModel``, stepped, and each typed
  muscle's curve from ``mj_forward`` against the hyperbola:
  :func:`surrogate.musculoskeletal.mjcf_check.mujoco_check`);
- ``--simulate`` (OpenSim) runs the original and the fibre-typed model forward for ``--duration``
  s (default 0.5) from the default pose with the ``--excite`` muscles at ``--excitation``
  (default 0.2) and the others at their minimum, writes ``motion.csv`` and, with
  ``--coordinate``, ``motion.png`` (that coordinate in both models).

The same from Python: :func:`run`.

Exit status: 0 success; 1 a model with no muscle actuator, or whose muscles none could be typed
(the summary says why); 2 bad input (one line naming it).
"""
from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from surrogate.params import ParameterError

__all__ = ["run", "main"]


def _motion_figure(motion: pd.DataFrame, coordinate: str, path: Path, title: str) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    unit, scale = ("deg", 180.0 / np.pi) if "flex" in coordinate or "angle" in coordinate else ("m or rad", 1.0)
    for which, style in (("original", "k-"), ("fibre_typed", "C3--")):
        ax.plot(motion["time_s"], motion[which] * scale, style, label=which.replace("_", "-"))
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{coordinate} ({unit})")
    ax.set_title(title, fontsize=9)
    ax.legend(frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def section_fraction(section_config) -> tuple[float, str]:
    """The slow area fraction of a typed cross-section (a config file with a ``[bundle]`` table of
    ``section_*`` keys, read by the FE stage's loader) and its credit line."""
    from .config import ConfigError, load_config
    from .stages import load_params, load_section
    path = Path(section_config)
    if not path.is_file():
        raise ParameterError(f"--section: {path} not found (a config file with a [bundle] section_image)")
    try:
        cfg = load_config(config_file=path)
        if cfg.section_image is None:
            raise ParameterError(f"--section {path}: it names no bundle.section_image")
        sec = load_section(cfg, load_params(cfg))
    except ConfigError as e:
        raise ParameterError(f"--section {path}: {e}") from None
    areas = sec.area_by_type_um2()
    total = sum(areas.values())
    slow = areas.get("slow", 0.0)
    credit = (f"section {path.name}: {sec.n_fibres} fibres of {cfg.section_image.name}, {100 * slow / total:.1f} % "
              f"slow by area")
    return slow / total, credit


def _overrides(sections) -> dict:
    """``{muscle: (fraction, credit)}`` of ``--section MUSCLE=FILE`` options."""
    out = {}
    for item in sections or ():
        name, sep, f = str(item).partition("=")
        if not sep or not name.strip() or not f.strip():
            raise ParameterError(f"--section {item!r}: rule: MUSCLE=SECTION.toml")
        out[name.strip()] = section_fraction(f.strip())
    return out


def run(model, composition=None, temperature_C: float = 37.0, out_dir=None, *, specific_tension: bool = False,
        check: bool = False, simulate: bool = False, excite=(), excitation: float = 0.2, lock=(),
        coordinate: str | None = None, duration_s: float = 0.5, accuracy: float = 1e-2,
        default_slow_fraction: float | None = None, sections=(), exact_fv: bool = False) -> dict:
    """Fibre-type ``model`` and optionally check and simulate it (module doc; ``sections``: the
    ``--section`` items, ``"MUSCLE=FILE"``). Returns ``{"typed": FibreTypedModel, "files": [...],
    "check": DataFrame | None, "motion": DataFrame | None}``."""
    from surrogate.musculoskeletal.fibre_typing import fibre_type_model
    model = Path(model)
    out = Path(out_dir) if out_dir is not None else Path("results") / "musculoskeletal" / model.stem
    kw = {"exact_fv": True} if exact_fv else {}
    typed = fibre_type_model(model, composition, temperature_C, out_dir=out, specific_tension=specific_tension,
                             default_slow_fraction=default_slow_fraction, overrides=_overrides(sections), **kw)
    files = [typed.path, typed.path.parent / "changes.csv"]
    res = {"typed": typed, "files": files, "check": None, "motion": None}
    is_osim = typed.path.suffix == ".osim"
    if simulate and not is_osim:
        raise ParameterError("--simulate runs in OpenSim: it needs an .osim model")
    if check and not is_osim and typed.changed_muscles:
        from surrogate.musculoskeletal.mjcf_check import mujoco_check
        res["check"] = mujoco_check(typed)
        res["check"].to_csv(out / "mujoco_check.csv", index=False)
        files.append(out / "mujoco_check.csv")
    if check and is_osim and typed.changed_muscles:
        from surrogate.musculoskeletal.fibre_check import force_velocity_check
        res["check"] = force_velocity_check(typed, model, workdir=out / "check_models")
        res["check"].to_csv(out / "model_check.csv", index=False)
        files.append(out / "model_check.csv")
    if simulate:
        from surrogate.musculoskeletal.fibre_check import simulate as sim
        runs = {w: sim(p, duration_s=duration_s, excite=excite, excitation=excitation, lock=lock,
                       coordinate=coordinate, accuracy=accuracy) for w, p in (("original", model),
                                                                              ("fibre_typed", typed.path))}
        t = np.linspace(0.0, duration_s, 101)
        motion = pd.DataFrame({"time_s": t})
        if coordinate is not None:
            for w, d in runs.items():
                motion[w] = np.interp(t, d["time_s"], d[coordinate])
        motion.to_csv(out / "motion.csv", index=False)
        files.append(out / "motion.csv")
        if coordinate is not None:
            files.append(_motion_figure(motion, coordinate, out / "motion.png",
                                        f"{model.stem}: {', '.join(excite) or 'no muscle'} at {excitation:g} "
                                        f"for {duration_s:g} s, {temperature_C:g} C"))
        res["motion"] = motion
    return res


def _csv_list(s: str) -> tuple:
    return tuple(x.strip() for x in s.split(",") if x.strip())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m workflows.musculoskeletal",
                                description="Write a fibre-typed copy of an OpenSim (.osim) or MuJoCo (MJCF) "
                                            "model: each muscle named in the composition table gets its max "
                                            "contraction velocity and force-velocity shape from the bundle map's "
                                            "intrinsic curve at its slow area fraction and the temperature.",
                                epilog="Exit status: 0 success; 1 no muscle found, or none typed; 2 bad input.")
    p.add_argument("model", help="the model file (.osim, or MJCF .xml)")
    p.add_argument("--composition", help="composition table (default the shipped data/muscle_composition.csv)")
    p.add_argument("--temperature", type=float, default=37.0, help="muscle temperature, C (default 37)")
    p.add_argument("--out", help="output folder (default results/musculoskeletal/<model>)")
    p.add_argument("--specific-tension", action="store_true",
                   help="also scale max isometric force by the map's P0(s) / P0(0.5)")
    p.add_argument("--default-slow-fraction", type=float, default=None, metavar="S",
                   help="type the muscles the table does not name with this slow area fraction (0-1)")
    p.add_argument("--section", action="append", default=[], metavar="MUSCLE=SECTION.toml",
                   help="that muscle's slow area fraction from a typed cross-section (a config file with "
                        "[bundle] section_* keys, as for the FE stage); repeat per muscle")
    p.add_argument("--exact-fv", action="store_true",
                   help="MJCF: user gains that are the intrinsic hyperbola instead of a fitted vmax")
    p.add_argument("--check", action="store_true",
                   help="model_check.csv (OpenSim) or mujoco_check.csv (MuJoCo: load, step, force-velocity)")
    p.add_argument("--simulate", action="store_true", help="forward-simulate original and fibre-typed model")
    p.add_argument("--excite", type=_csv_list, default=(), help="muscles excited in --simulate (comma list)")
    p.add_argument("--excitation", type=float, default=0.2, help="their constant excitation (default 0.2)")
    p.add_argument("--lock", type=_csv_list, default=(), help="coordinates locked in --simulate (comma list)")
    p.add_argument("--coordinate", help="coordinate recorded in motion.csv and motion.png")
    p.add_argument("--duration", type=float, default=0.5, help="simulated time, s (default 0.5)")
    a = p.parse_args(argv)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            res = run(a.model, a.composition, a.temperature, a.out, specific_tension=a.specific_tension,
                      check=a.check, simulate=a.simulate, excite=a.excite, excitation=a.excitation, lock=a.lock,
                      coordinate=a.coordinate, duration_s=a.duration, default_slow_fraction=a.default_slow_fraction,
                      sections=a.section, exact_fv=a.exact_fv)
        except (ParameterError, ValueError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    typed = res["typed"]
    for line in typed.summary_lines():
        print(line)
    if typed.summary["muscles"] == 0:
        print(f"error: {a.model}: no muscle actuator found (OpenSim: Thelen2003, Millard2012, DeGrooteFregly2016 "
              f"muscles; MJCF: actuators with muscle gain, <muscle> or <general gaintype=\"muscle\"> or a class "
              f"default)", file=sys.stderr)
        return 1
    if typed.summary["typed"] == 0:
        print(f"error: {a.model}: {typed.summary['muscles']} muscle(s), none typed (see above: name them in a "
              f"composition table, or give --default-slow-fraction)", file=sys.stderr)
        return 1
    summary = {"model": str(typed.path), "changed": typed.changed_muscles, "unchanged": typed.unchanged_muscles,
               "files": [str(f) for f in res["files"]]}
    if res["check"] is not None:
        c = res["check"]
        if "model_file" in c:
            summary["check_max_abs_error"] = {f"{m} a={act:g}": round(float(e), 4) for (m, act), e in
                                              c.groupby(["model_file", "activation"])["max_abs_error"].max().items()}
        else:
            summary["check_max_abs_error"] = {"mujoco": round(float(c["max_abs_error"].max()), 4),
                                              "stepped": bool(c["steps_ok"].all())}
    if res["motion"] is not None and a.coordinate:
        mo = res["motion"]
        summary["final_" + a.coordinate] = {w: round(float(mo[w].iloc[-1]), 4) for w in ("original", "fibre_typed")}
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
