"""Command line of the workflows: the whole pipeline and its stages.

``fibre-pipeline [run|fibre|bundle|crossval] [options]`` (console script
``workflows.cli:main``; without a subcommand it runs the whole pipeline), or the
module forms ``python -m workflows.pipeline``, ``python -m workflows.fibre``,
``python -m workflows.bundle``, ``python -m workflows.crossval`` with the same options.
The old names ``fibre-pipeline single-fiber`` and ``python -m workflows.single_fiber``
still work.

Exit status: 0 success; 1 some FE cases failed (named in the log; the others are
kept and a rerun computes only the missing ones), or ``--verify DIR`` found a damaged
or missing file (one line each); 2 bad input (one-line error, before any long work);
130 interrupted (Ctrl-C: one line, finished cases kept).
"""
from __future__ import annotations

import argparse
import logging
import os
import platform
import sys
import time
from pathlib import Path

log = logging.getLogger("workflows")

STAGES = {
    "run": ("pipeline", "the whole pipeline: single fibres and bundle in 3D FE, homogenisation, "
                        "surrogate, cross-validation, figures"),
    "fibre": ("single_fiber", "single fibres (each fibre type) in 3D FE: load clamps at every "
                                     "load and slack tests at every step"),
    "bundle": ("bundle", "the fibre bundle in 3D FE: load clamps at every load"),
    "crossval": ("crossval", "homogenisation, surrogate and cross-validation tables and figures from "
                             "the FE cases already in the run folder (run fibre and bundle first, "
                             "or pass --no-fe)"),
}
#: old subcommand names, still accepted
ALIASES = {"single-fiber": "fibre"}
#: module of a stage, ``python -m workflows.<module>`` (the stage name stays in manifest.json)
STAGE_MODULES = {"single_fiber": "fibre"}

_EPILOG = """\
outputs (in the run folder):
  hill_params.csv fv_points.csv crossval.csv slack.csv slack_fit.csv  result tables
  tables_schema.md tables_schema.json   column documentation of the tables
  surrogate_params.toml    fibre types + single-Hill equivalent, surrogate.load_parameter_set(path)
  surrogate_bundle.toml    bundle composition, surrogate.export.load_bundle_model(path)
  opensim/*.osim mujoco/bundle.xml  the bundle as OpenSim (Thelen2003Muscle, DeGrooteFregly2016Muscle)
                           and MuJoCo muscles; musculoskeletal_params.csv, musculoskeletal_fit.csv;
                           musculoskeletal_check.csv (evaluated in the tools, where they import)
  figures/*.png            load-clamp traces, force-velocity, power-velocity, slack test
  vtu/<case>/*.vtu,.pvd    FE fields of the middle-load clamps
  cases/<case>.csv,.json   every finished FE case (resume: a rerun skips them); the JSON
                           records the sha256 of the CSV
  manifest.json            inputs and their sha256, versions, wall times, preset, summary,
                           the sha256 of every output file (outputs) and FE case (case_sha256)

reliability: a rerun reuses a finished FE case only when its files are intact (its JSON
parses and has the case's key, its CSV matches the sha256 in the JSON and reads as a
complete table of finite numbers); a damaged case is recomputed, with one warning line
naming it and why, and counted in the summary line and in manifest.json (fe_cases.damaged).
A case written before checksums is reused once its CSV reads as complete (one warning
line) and its checksum is recorded. --verify DIR checks a run folder without running
anything (its outputs, its FE cases and the input files the manifest records: parameters,
config, section image, fibre table, stain image): exit 0 when every file matches, else one
line per damaged or missing file, exit 1.

exit status: 0 ok, 1 some FE cases failed (named; rerun to retry them) or --verify found
damage, 2 bad input, 130 interrupted (Ctrl-C; finished FE cases are kept, a rerun resumes).
environment: NUMBA_CACHE_DIR (shared compiled kernels; default a folder in the temp dir),
OPENBLAS_NUM_THREADS (default 1).
"""


def add_options(ap: argparse.ArgumentParser, stage: str) -> None:
    ap.add_argument("--preset", choices=["quick", "paper", "paper_window"], default=None,
                    help="quick: coarse meshes, 6 loads, 50 ms clamps, 3 slack steps, the window study and "
                         "the intrinsic curve on the coarse meshes, about 20-30 s on 2 cores (serial) with a warm numba cache, "
                         "about 40-45 s on the first run, which compiles it (default); "
                         "paper: source resolutions (cylinder and bundle preset 'source', 12 loads, 50 ms "
                         "clamps with 2 ms steps: the presets' resolution rule (docs/theory.md, section 8), the coarsest step that moves no headline "
                         "quantity by more than 0.2 %% against half of it; 5 slack steps), "
                         "about 3-4 min on 2 cores with MKL PARDISO (pip install .[pardiso]), longer without; "
                         "paper_window: the paper meshes with 100 ms clamps and 1 ms steps, plus the window "
                         "study's 0.3 s source-resolution bundle clamps, about 40 min "
                         "(bundle_window_study.csv; quick runs it on its coarse bundle)")
    ap.add_argument("--config", metavar="FILE", default=None,
                    help="TOML file overriding preset values (loads, durations, meshes, fibre diameter, "
                         "parameter file, section image/table/pixel size); unknown keys are errors "
                         "(keys below)")
    ap.add_argument("--params", metavar="FILE", default=None,
                    help="fibre parameter file (TOML, keys of data/fibre_params.toml); overrides the "
                         "config's params_file")
    ap.add_argument("--temperature", metavar="C", type=float, default=None,
                    help="temperature in C (12-37): rmax and P0 scaled from the parameters' 12 C by the "
                         "Q10 table data/temperature.toml, in FE and surrogate alike; overrides the "
                         "config's physiology.temperature_C")
    ap.add_argument("--out", metavar="DIR", default="results",
                    help="run folder (default: results/); reruns with the same inputs resume in it")
    if stage != "crossval":
        ap.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="use an existing dask.distributed scheduler, e.g. tcp://host:8786 "
                             "(workers must see the same input files; VTU files are written by the "
                             "workers)")
        ap.add_argument("--workers", metavar="N", type=_workers, default=None,
                        help="LocalCluster worker processes (1 thread each; default: the available "
                             "cores); 0: serial in this process, for debugging")
    if stage == "pipeline":
        ap.add_argument("--verify", metavar="DIR", default=None,
                        help="check the run folder DIR against its manifest.json (sha256 of every output "
                             "table and parameter file) and its FE cases (sha256 of each trace), run "
                             "nothing else: exit 0 when all match, otherwise one line per damaged or "
                             "missing file and exit 1 (no FE import, seconds)")
    if stage in ("pipeline", "crossval"):
        ap.add_argument("--no-fe", action="store_true",
                        help="skip the 3D FE: homogenise and cross-validate the lumped surrogate only "
                             "(seconds)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars")
    ap.add_argument("-v", "--verbose", action="count", default=0, help="more log lines (-vv: debug)")
    ap.add_argument("-q", "--quiet", action="store_true", help="warnings and the summary line only")


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--workers expects an integer >= 0, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"--workers expects an integer >= 0, got {n}")
    return n


def _config_keys() -> str:
    from . import config
    doc = config.__doc__
    block = doc.split("::", 1)[1].rstrip()
    return "config file keys (TOML; all optional; relative paths are relative to the file):" + block + "\n\n"


def parser(stage: str, prog: str | None = None) -> argparse.ArgumentParser:
    desc = next(d for s, d in STAGES.values() if s == stage)
    ap = argparse.ArgumentParser(prog=prog or f"python -m workflows.{STAGE_MODULES.get(stage, stage)}",
                                 description=f"Run {desc}.", epilog=_config_keys() + _EPILOG,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    add_options(ap, stage)
    return ap


def setup_logging(verbose: int, quiet: bool) -> None:
    level = logging.WARNING if quiet else logging.DEBUG if verbose > 1 else logging.INFO
    h = logging.StreamHandler(sys.stderr)
    h.setFormatter(logging.Formatter("[%(asctime)s] %(message)s", "%H:%M:%S"))
    log.handlers[:] = [h]
    log.setLevel(level)
    log.propagate = False


# ----------------------------------------------------------------------------- manifest
_PACKAGES = ["fibre-fem-hill", "numpy", "scipy", "numba", "pandas", "lmfit", "meshio", "pyamg",
             "matplotlib", "tqdm", "dask", "distributed", "pillow",
             "pypardiso", "mkl", "opensim", "mujoco"]   # optional: the large FE tangents are factored by PARDISO if present


def versions() -> dict:
    """Installed versions of the packages that shape the results, and whether MKL PARDISO is
    usable here (``pardiso_usable``: installed but without its library, SuperLU factors)."""
    from importlib.metadata import PackageNotFoundError, version

    from fullfem.solve.linear import pardiso_available
    out = {"python": platform.python_version()}
    for p in _PACKAGES:
        try:
            out[p] = version(p)
        except PackageNotFoundError:
            out[p] = None
    out["pardiso_usable"] = pardiso_available()
    return out


def _git_commit():
    import subprocess
    try:
        r = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent, capture_output=True,
                           text=True, timeout=5)
        return r.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def write_manifest(out: Path, cfg, stage: str, walls: dict, extra: dict) -> Path:
    """Merge this stage's record into ``manifest.json`` (atomically), with ``outputs``: the
    sha256 of every file of the run folder but cases/, vtu/ and the manifest, and
    ``case_sha256``: that of the trace of every FE case this and earlier stages used
    (``extra["case_sha256"]``), which ``--verify`` checks."""
    from .integrity import read_manifest, write_manifest_file
    old = read_manifest(out)
    if old.get("config") != cfg.to_dict():
        old = {}                       # another configuration: start afresh
    stages = old.get("stages_wall_s", {})
    stages.update(walls)
    cases = {**old.get("case_sha256", {}), **extra.pop("case_sha256", {})}
    doc = {**old, "preset": cfg.preset, "command": [sys.argv[0].split("/")[-1], *sys.argv[1:]],
           "last_stage": stage, "finished": time.strftime("%Y-%m-%dT%H:%M:%S"), "inputs": cfg.inputs(),
           "config": cfg.to_dict(), "versions": versions(), "git_commit": _git_commit(),
           "host": {"platform": platform.platform(), "cpus": os.cpu_count()},
           "resolution": resolution(cfg), "stages_wall_s": stages, **extra,
           "case_sha256": dict(sorted(cases.items()))}
    return write_manifest_file(out, doc)


def resolution(cfg) -> dict:
    """The run's meshes and clamp steps and durations, and the rule they follow
    (:data:`workflows.config.RESOLUTION_RULES`; a config file that changes them says so)."""
    from .config import PRESETS, RESOLUTION_RULES
    res = {"fibre_mesh": cfg.fibre_mesh_name, "bundle_mesh": cfg.bundle_mesh_name}
    changed = []
    for level in ("fibre", "bundle"):
        for key in ("clamp_dt_max_s", "clamp_duration_s"):
            v = getattr(cfg, f"{level}_{key}")
            res[f"{level}_{key}"] = v
            if v != PRESETS[cfg.preset][level][key]:
                changed.append(f"{level}.{key}")
    rule = RESOLUTION_RULES.get(cfg.preset, "")
    res["rule"] = rule + (f" (changed by the config file: {', '.join(changed)})" if changed else "")
    return res


# ----------------------------------------------------------------------------- stages
def _summary_line(out: Path, wall: float, summary: dict | None, sweep) -> str:
    parts = [f"done in {wall:.0f} s: results in {out}/"]
    if summary:
        lv = []
        for lev, d in summary["levels"].items():
            if "P0_kPa" in d:
                lv.append(f"{lev.replace('fibre_', '')} {d['P0_kPa']:.1f}/{d['Vmax_L0_per_s']:.3f}/{d['kc']:.2f}")
        if lv:
            model = "FE" if "fe" in summary["reference_model"].values() else "surrogate"
            parts.append(f"{model} fits P0 kPa/Vmax L0/s/k_c: " + ", ".join(lv))
    if sweep is not None:
        peak = sweep.peak_rss_mib_largest_case
        from .runner import sweep_counts
        parts.append(f"FE cases: {sweep_counts(sweep)}" + (f", largest case peak {peak:.0f} MiB" if peak else ""))
    return " | ".join(parts)


def run_stage(stage: str, argv=None, prog: str | None = None) -> int:
    """Parse ``argv`` and run ``stage`` (pipeline, single_fiber, bundle or crossval).

    Ctrl-C ends the run with one line saying how many FE cases are kept (exit 130).
    """
    args = parser(stage, prog).parse_args(argv)
    if getattr(args, "verify", None) is not None:
        return verify(Path(args.verify).expanduser())
    try:
        return _run_stage(stage, args)
    except KeyboardInterrupt:
        out = Path(args.out).expanduser()
        kept = len(list((out / "cases").glob("*.csv")))
        print(f"\ninterrupted: {kept} finished FE case(s) are kept in {out}/cases; rerun the same "
              f"command to resume", file=sys.stderr)
        return 130


def verify(run_dir: Path) -> int:
    """``--verify DIR``: check a run folder (:func:`workflows.integrity.verify_run`); prints one
    line per damaged or missing file (exit 1) or one line that all match (exit 0); 2 when
    DIR is not a folder."""
    from .integrity import verify_run
    if not run_dir.is_dir():
        print(f"error: --verify: {run_dir} is not a folder", file=sys.stderr)
        return 2
    problems, notes = verify_run(run_dir)
    for line in problems:
        print(line)
    summary = "".join(f"; {n}" for n in notes)
    if problems:
        print(f"verify {run_dir}: {len(problems)} damaged or missing file(s){summary}", file=sys.stderr)
        return 1
    print(f"verify {run_dir}: all match{summary}")
    return 0


def _run_stage(stage: str, args) -> int:
    setup_logging(args.verbose, args.quiet)
    from .config import ConfigError, check_out_dir, load_config
    t_start = time.perf_counter()
    no_fe = getattr(args, "no_fe", False)
    try:
        cfg = load_config(args.preset, args.config, args.params, args.temperature)
        out = check_out_dir(args.out)
        from . import stages as st
        ps = st.load_params(cfg)
        bm, sec = st.validate_inputs(cfg, ps, fe=not no_fe)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    from .analysis import write_section_tables
    write_section_tables(cfg, sec, bm, out)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from .runner import CaseStore, run_cases, setup_env, sweep_counts
    setup_env()
    store = CaseStore(out)
    fibre_cases = st.fibre_cases(cfg, ps, out)
    bundle_cases = st.bundle_cases(cfg, ps, out)
    window_cases = st.window_cases(cfg, ps) if stage in ("pipeline", "bundle", "crossval") else []
    from .analysis import surrogate_models
    level_cases = {"single_fiber": fibre_cases, "bundle": bundle_cases}.get(stage, fibre_cases + bundle_cases)
    intrinsic_cases, ramps = st.intrinsic_level_cases(cfg, ps, surrogate_models(cfg, ps, bm, sec), level_cases)
    if stage == "crossval" and not no_fe and not any(store.done(c) for c in fibre_cases + bundle_cases):
        print(f"error: no finished FE cases for this configuration in {out}/cases; run "
              f"'python -m workflows.fibre' and 'python -m workflows.bundle' with the same "
              f"options first, or pass --no-fe", file=sys.stderr)
        return 2
    want = {"pipeline": [] if no_fe else bundle_cases + fibre_cases + window_cases + intrinsic_cases,
            "single_fiber": fibre_cases + intrinsic_cases, "bundle": bundle_cases + window_cases + intrinsic_cases,
            "crossval": []}[stage]
    if stage == "crossval" and not no_fe:          # recompute the damaged cases it would read
        want = [c for c in fibre_cases + bundle_cases + window_cases + intrinsic_cases
                if store.check(c)[0] == "damaged"]
    # crossval has no --workers / --scheduler: it recomputes its (few) damaged cases serially
    scheduler, workers = getattr(args, "scheduler", None), getattr(args, "workers", 0)
    client = None
    if want and scheduler:
        from .runner import make_client
        try:
            client = make_client(None, scheduler)
        except (OSError, TimeoutError, ValueError) as e:
            print(f"error: cannot reach the dask scheduler {scheduler}: {e}", file=sys.stderr)
            return 2
    log.info("%s: preset %s, run folder %s, parameters %s", stage, cfg.preset, out, cfg.params_file)
    walls, extra = {}, {}
    sweep = None
    if want:
        log.info("FE: %d case(s): fibres %s (%s mesh, d = %g um), bundle %s mesh (%d hexes); "
                 "workers: %s", len(want), ", ".join(cfg.fibre_types) if stage != "bundle" else "-",
                 cfg.fibre_mesh_name, cfg.diameter_um, cfg.bundle_mesh_name, len(bm.hexes),
                 "serial" if workers == 0 and not scheduler else (scheduler or workers or "all cores"))
        try:
            # the analysis' surrogate kernels compiled here while the workers compile the FE kernels
            warm = None
            if stage in ("pipeline", "crossval"):
                from surrogate.warmup import compile_surrogate_kernels as warm
            sweep = run_cases(want, store, workers=workers, client=client, desc="FE cases",
                              progress=not args.no_progress, while_waiting=warm)
        finally:
            if client is not None:
                client.close()
        walls["fe_sweep" if stage == "pipeline" else stage] = sweep.wall_s
        from .runner import case_name
        if window_cases:            # the window study's share of the FE work (sum of its case times)
            walls["window_study_fe_cases_s"] = sum(sweep.case_wall_s.get(case_name(c), 0.0) for c in window_cases)
        if intrinsic_cases:         # the intrinsic curve's share (sum of its case times)
            walls["intrinsic_fe_cases_s"] = sum(sweep.case_wall_s.get(case_name(c), 0.0) for c in intrinsic_cases)
        extra["fe_cases"] = sweep.to_dict()
        extra["case_sha256"] = sweep.case_sha256
        log.info("FE cases: %s in %.0f s", sweep_counts(sweep), sweep.wall_s)
    summary = None
    if stage in ("pipeline", "crossval"):
        t0 = time.perf_counter()
        from .analysis import analyse
        fe = st.FEResults() if no_fe else st.fe_results(fibre_cases + bundle_cases + intrinsic_cases, store, cfg)
        if not no_fe:
            missing = sorted({c.level for c in fibre_cases + bundle_cases} - set(fe.info))
            if missing:
                log.warning("no FE results for level(s) %s: the surrogate is their reference", missing)
        wtr = None if no_fe else st.window_traces(window_cases, store)
        summary = analyse(cfg, ps, bm, sec, out, fe, progress=not args.no_progress, window_fe=wtr,
                          intrinsic_ramps=ramps)
        walls["homogenise_surrogate_crossval"] = time.perf_counter() - t0
        extra["summary"] = summary
    elif sweep is not None:
        summary = _fe_only_summary(want, store, cfg)
        extra[f"{stage}_summary"] = summary
    wall = time.perf_counter() - t_start
    walls[f"{stage}_total"] = wall
    write_manifest(out, cfg, stage, walls, extra)
    print(_summary_line(out, wall, summary, sweep), flush=True)
    if sweep is not None and sweep.failed:
        print(f"error: {len(sweep.failed)} FE case(s) failed: {', '.join(sorted(sweep.failed))} "
              f"(details in {out}/cases/*.error.json; rerun to retry them)", file=sys.stderr)
        return 1
    return 0


def _fe_only_summary(cases, store, cfg) -> dict:
    """Fits of the FE points of one stage (for its summary line)."""
    import numpy as np
    import pandas as pd
    from homogenize import FitError, fit_hill
    from . import stages as st
    fe = st.fe_results(cases, store, cfg)
    out = {"levels": {}, "reference_model": {}}
    if not fe.fv_rows:
        return out
    df = pd.DataFrame(fe.fv_rows)
    for lev, g in df.groupby("level", sort=False):
        P_iso = fe.info[lev]["P_iso_kPa"]
        out["reference_model"][lev] = "fe"
        d = {"P_iso_kPa": P_iso}
        try:
            f = fit_hill(np.r_[0.0, g.velocity_L0_per_s], np.r_[P_iso, g.stress_kPa], space="stress",
                         conf_interval=False)
            d.update(P0_kPa=f.P0_kPa, Vmax_L0_per_s=f.Vmax_L0_per_s, kc=f.kc)
        except FitError as e:
            log.warning("%s: fit failed: %s", lev, e)
        out["levels"][lev] = d
    return out


def main(argv=None) -> int:
    """Console script: ``fibre-pipeline [run|fibre|bundle|crossval] [options]``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and (argv[0] in STAGES or argv[0] in ALIASES):
        cmd = argv.pop(0)
        return run_stage(STAGES[ALIASES.get(cmd, cmd)][0], argv, prog=f"fibre-pipeline {cmd}")
    if argv and argv[0] in ("-h", "--help"):
        print("usage: fibre-pipeline [run|fibre|bundle|crossval] [options]\n\n"
              + __doc__.split("\n\n")[1] + "\n\nsubcommands:\n"
              + "\n".join(f"  {k:<13} {d}" for k, (_, d) in STAGES.items())
              + "".join(f"\n  {k:<13} old name of {v}, still works" for k, v in ALIASES.items())
              + "\n\n'fibre-pipeline SUBCOMMAND --help' lists the options (without a subcommand: run).")
        return 0
    return run_stage("pipeline", argv, prog="fibre-pipeline")


if __name__ == "__main__":
    sys.exit(main())
