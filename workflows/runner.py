"""Independent FE cases, their keys and files, and the executors that run them.

A *case* is one protocol run on one specimen (a load clamp at one load, a slack
test at one step), an :class:`FECase` (JSON-able: :meth:`FECase.to_dict`); its ``kind``
names the protocol in :data:`PROTOCOLS`, its specimen's ``type`` the builder in
:data:`SPECIMEN_BUILDERS`. The specimen's isometric state
(P_iso, in the case's attrs) is computed once per worker process and reused. Its *key*
is the sha256 of the canonical JSON of everything that determines the result
(protocol arguments, every parameter value, mesh arguments, the sha256 of the
section files, the sha256 of the ``surrogate`` and ``fullfem`` sources, :data:`CASE_FORMAT`), so a rerun with the same inputs finds it.

Each finished case is stored in ``<run>/cases/`` as ``<name>.csv`` (the protocol
DataFrame) and ``<name>.json`` (its inputs, key, attrs and wall time), where
``<name>`` = ``<level>-<label>-<key[:16]>``. Both are written to a temporary file
and moved into place with ``os.replace``, the JSON last: a case is finished
exactly when its JSON exists. The JSON records ``csv_sha256``, the trace's sha256; a
finished case is reused only when it is intact (:mod:`workflows.integrity`), a damaged
one is recomputed. A failing case writes ``<name>.error.json`` instead and is retried
on the next run.

Executors: :func:`run_cases` with ``workers=0`` runs in this process (serial,
for debugging); otherwise on a dask.distributed cluster: a new ``LocalCluster``
(processes, one thread each; the workers inherit ``NUMBA_CACHE_DIR`` so they
share compiled kernels: before its first case every process compiles the parts of the FE
kernels no other one is compiling and loads the rest, :mod:`fullfem.fe.warmup`, so they are
compiled once, while this process may do other work, ``while_waiting``) or an existing
scheduler (``scheduler=ADDRESS``). The
workers return results to this process, which writes the files as the cases
finish (workers need no access to the run folder, except for VTU output).
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import logging
import math
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
import traceback
from dataclasses import dataclass, field, replace
from pathlib import Path

import pandas as pd

try:
    import fcntl                 # the store's file lock (POSIX); without it, no lock
except ImportError:             # pragma: no cover  (Windows)
    fcntl = None

from fullfem.fe.material import spec_matrix
from fullfem.mesh.region import region_and_mesh
from fullfem.mesh.section import load_section, load_synthetic_section, synthetic_section
from fullfem.solve.linear import solver_info
from fullfem.specimen.bundle import bundle_specimen
from fullfem.specimen.protocols import StepControl, fibre_specimen
from surrogate.params import parameter_set_from_dict

from .integrity import CaseDamaged, atomic_write_text, file_sha256, read_case

log = logging.getLogger("workflows")

CASE_FORMAT = 1
_SPECIMENS: dict = {}          # per-process LRU cache: specimen key -> Specimen (isometric state kept)
SPECIMEN_CACHE_SIZE = 3


# ----------------------------------------------------------------------------- keys
def canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """sha256 of the source of the packages a case's result depends on (surrogate, fullfem),
    their whole trees (subpackages too), with each file's path relative to its package:
    a code change, or a moved module, makes every case new."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for pkg in ("surrogate", "fullfem"):
        for f in sorted((root / pkg).rglob("*.py")):
            h.update(f.relative_to(root).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()


@dataclass(frozen=True)
class FECase:
    """One FE case: a protocol run (``kind``, a key of :data:`PROTOCOLS`, with its
    ``protocol`` arguments) on a specimen (``specimen``: its ``type``, parameters, mesh,
    code digest).

    ``paths`` (input files, e.g. the bundle section), ``label``, ``level`` and ``vtu_dir``
    (where the FE fields go) do not enter the key; ``study`` (e.g. "window") does. Optional
    fields that are None are left out of :meth:`to_dict`, so the dict, and with it the key,
    is the one the cases had as plain dicts.
    """

    level: str
    label: str
    kind: str
    specimen: dict
    protocol: dict
    paths: dict | None = None
    vtu_dir: str | None = None
    study: str | None = None

    def to_dict(self) -> dict:
        """The JSON-able dict of the case (``case`` in ``<name>.json``; hashed by :func:`case_key`)."""
        d = {"level": self.level, "label": self.label, "kind": self.kind, "specimen": self.specimen}
        if self.paths is not None:
            d["paths"] = self.paths
        d["protocol"] = self.protocol
        for k in ("vtu_dir", "study"):
            if getattr(self, k) is not None:
                d[k] = getattr(self, k)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "FECase":
        return cls(**d)

    def replace(self, **changes) -> "FECase":
        return replace(self, **changes)

    @property
    def key(self) -> str:
        return case_key(self)

    @property
    def name(self) -> str:
        return case_name(self)


def case_key(case: FECase) -> str:
    """sha256 of the case's inputs: everything but ``paths``, ``label``, ``level`` and
    ``vtu_dir``, plus :data:`CASE_FORMAT` (the code digest is one of the inputs)."""
    d = case.to_dict() if isinstance(case, FECase) else dict(case)
    core = {k: v for k, v in d.items() if k not in ("paths", "label", "level", "vtu_dir")}
    return hashlib.sha256(canonical({"format": CASE_FORMAT, **core}).encode()).hexdigest()


def case_name(case: FECase) -> str:
    """``<level>-<label>-<key[:16]>``: the file name stem of the case in ``cases/``."""
    return f"{case.level}-{case.label}-{case_key(case)[:16]}"


# ----------------------------------------------------------------------------- worker side
def setup_env():
    """Defaults of the worker environment: one BLAS thread, a shared numba cache folder."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(tempfile.gettempdir()) / "numba_fibre_fem_hill"))


def _parameter_set(doc: dict):
    return parameter_set_from_dict(doc, "case parameters")


def _fibre_specimen(spec: dict, paths: dict, ps, matrix, fe: dict):
    return fibre_specimen(ps[spec["fibre_type"]], spec["diameter_um"], "coarse", matrix=matrix,
                          activation=spec.get("activation", 1.0), **fe, **spec["mesh"])


def _bundle_specimen(spec: dict, paths: dict, ps, matrix, fe: dict):
    if paths.get("section_image"):
        opts = dict(spec["section"].get("options", {}))
        if "stain_types" in opts:
            opts["stain_types"] = tuple(opts["stain_types"])
        sec = load_section(paths["section_image"], paths.get("section_table"), spec["section"].get("pixel_um"),
                           ps, stain=paths.get("section_stain_image"), **opts)
    elif "synthetic" in spec["section"]:
        recipe = dict(spec["section"]["synthetic"])
        sec = synthetic_section(pixel_size_um=recipe.pop("pixel_um"), params=ps, **recipe)
    else:
        sec = load_synthetic_section(ps)
    act = spec.get("activation", 1.0)
    if isinstance(act, dict):                          # the types this section has (e.g. no slow fibres)
        act = {t: a for t, a in act.items() if t in sec.types}
    sec, mesh_kw = region_and_mesh(sec, spec.get("region", {}), spec["mesh"])
    return bundle_specimen(sec, preset="coarse", matrix=matrix, **fe, **mesh_kw,
                           interface_shear_factor=spec.get("interface_shear_factor", 1.0),
                           ecm_shear_factor=spec.get("ecm_shear_factor", 1.0), activation=act)


#: specimen ``type`` -> builder ``(spec, paths, parameter set, matrix, fe options) -> Specimen``
SPECIMEN_BUILDERS = {"fibre": _fibre_specimen, "bundle": _bundle_specimen}


def build_specimen(spec: dict, paths: dict):
    """The :class:`fullfem.specimen.protocols.Specimen` of a case's ``specimen`` entry."""
    ps = _parameter_set(spec["params"])
    matrix = spec_matrix(ps.matrix)
    fe = {"fibre_stretch": spec.get("fibre_stretch", "full"), "grips": spec.get("grips", "clamped")}
    builder = SPECIMEN_BUILDERS.get(spec["type"])
    if builder is None:
        raise ValueError(f"unknown specimen type {spec['type']!r}")
    return builder(spec, paths, ps, matrix, fe)


def specimen(case: FECase):
    key = hashlib.sha256(canonical(case.specimen).encode()).hexdigest()
    sp = _SPECIMENS.pop(key, None)
    if sp is None:
        while len(_SPECIMENS) >= SPECIMEN_CACHE_SIZE:      # least recently used goes
            _SPECIMENS.pop(next(iter(_SPECIMENS)))
        sp = build_specimen(case.specimen, case.paths or {})
    _SPECIMENS[key] = sp
    return sp


def _load_clamp(sp, pr: dict, vtu_dir):
    return sp.load_clamp(pr["load_fraction"], duration_s=pr["duration_s"],
                         ctrl=StepControl(dt_max_s=pr["dt_max_s"]), vtu_dir=vtu_dir)


def _slack_test(sp, pr: dict, vtu_dir):
    return sp.slack_test(pr["dL_fraction"], ramp_s=pr["ramp_s"], hold_s=pr["hold_s"], vtu_dir=vtu_dir)


def _intrinsic_ramp(sp, pr: dict, vtu_dir):
    return sp.ramp(pr["V_L0_per_s"], pr["start_length_L0"], pr["duration_s"],
                   ctrl=StepControl(dt_max_s=pr["dt_max_s"]), vtu_dir=vtu_dir)


#: case ``kind`` -> protocol run ``(specimen, protocol arguments, VTU folder or None) -> DataFrame``
PROTOCOLS = {"load_clamp": _load_clamp, "slack_test": _slack_test, "intrinsic_ramp": _intrinsic_ramp}


def _reset_peak_rss() -> bool:
    """Reset this process's resident-memory high-water mark (Linux); False where unsupported."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def peak_rss_mib() -> float:
    """Peak resident memory of this process, MiB (since the last reset on Linux)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss       # kB on Linux, bytes on macOS
    return r / 1024.0 if sys.platform != "darwin" else r / 2 ** 20


_WARM = []          # this process has compiled or loaded the FE kernels


def _warm_fe_kernels() -> None:
    """Once per process, before its first case: the FE kernels compiled into the shared numba
    cache or loaded from it (:func:`fullfem.fe.warmup.compile_fe_kernels`: file locks), so
    processes sharing the cache split the compilation instead of each doing all of it."""
    if not _WARM:
        from fullfem.fe.warmup import compile_fe_kernels
        _WARM.append(compile_fe_kernels())


def execute_case(case: FECase) -> dict:
    """Run one case (in a worker or in this process). Never raises: returns a dict with
    ``ok``, ``frame`` (DataFrame) / ``error``, ``attrs``, ``wall_s`` and ``peak_rss_mib``
    (the case's own peak where the OS can reset the mark, else the process's)."""
    setup_env()
    _warm_fe_kernels()
    _reset_peak_rss()
    t0 = time.perf_counter()
    try:
        run = PROTOCOLS.get(case.kind)
        if run is None:
            raise ValueError(f"unknown case kind {case.kind!r}")
        sp = specimen(case)
        t_iso = time.perf_counter()
        P_iso = sp.isometric_state()
        t_iso = time.perf_counter() - t_iso
        vtu = case.vtu_dir
        tmp_vtu = None
        if vtu:
            tmp_vtu = Path(vtu).parent / f".tmp-{Path(vtu).name}-{os.getpid()}"
        df = run(sp, case.protocol, tmp_vtu)
        if tmp_vtu is not None and tmp_vtu.is_dir():
            dest = Path(vtu)
            if dest.exists():
                shutil.rmtree(dest)
            os.replace(tmp_vtu, dest)
        attrs = {k: v for k, v in df.attrs.items() if isinstance(v, (int, float, str))}
        attrs.update(P_iso_kPa=float(P_iso), area_um2=float(sp.area_um2), L0_um=float(sp.L0_um),
                     n_elements=int(sp.mesh.n_elements), n_nodes=int(sp.mesh.n_nodes),
                     isometric_wall_s=t_iso, worker_pid=os.getpid())
        if hasattr(sp, "area_fraction_by_type"):
            attrs.update({f"area_fraction[{t}]": v for t, v in sp.area_fraction_by_type().items()})
        attrs.update(solver_info(sp.problem.linear_solver))   # which solver / factorisation ran
        attrs["peak_rss_MiB"] = peak_rss_mib()
        return {"ok": True, "frame": df, "attrs": attrs, "wall_s": time.perf_counter() - t0,
                "peak_rss_mib": attrs["peak_rss_MiB"]}
    except Exception as e:  # noqa: BLE001  (reported per case; the sweep goes on)
        return {"ok": False, "error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc(),
                "wall_s": time.perf_counter() - t0, "peak_rss_mib": peak_rss_mib()}


# ----------------------------------------------------------------------------- store
def _jsonable(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


class CaseStore:
    """The ``cases/`` folder of a run.

    A case is reused only when its files are intact (:func:`workflows.integrity.read_case`:
    JSON, key, the trace's sha256 ``csv_sha256``, a complete finite trace); :meth:`check`
    says which cases are finished, missing or damaged. Runs sharing the folder take its lock
    (``cases/.lock``, ``fcntl.flock``): a save holds it exclusively from its check to its JSON,
    a read shares it, so no run reads one run's trace beside another's JSON, and two runs that
    finish the same case at once keep one result (the first) and report its sha256.
    """

    def __init__(self, run_dir):
        self.dir = Path(run_dir) / "cases"
        self.dir.mkdir(parents=True, exist_ok=True)

    def paths(self, case: FECase) -> tuple[Path, Path, Path]:
        n = case_name(case)
        return self.dir / f"{n}.csv", self.dir / f"{n}.json", self.dir / f"{n}.error.json"

    @contextlib.contextmanager
    def _locked(self, exclusive: bool):
        if fcntl is None:
            yield
            return
        with open(self.dir / ".lock", "a") as f:
            fcntl.flock(f, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)

    def check(self, case: FECase) -> tuple[str, str | None, dict | None]:
        """``("ok", None, JSON dict)`` for an intact finished case, ``("missing", None, None)``
        for an unfinished one, ``("damaged", reason, None)`` otherwise."""
        with self._locked(exclusive=False):
            return self._check(case)

    def _check(self, case: FECase) -> tuple[str, str | None, dict | None]:
        try:
            _, meta = self._load(case)
        except FileNotFoundError:
            return "missing", None, None
        except CaseDamaged as e:
            return "damaged", e.reason, None
        return "ok", None, meta

    def done(self, case: FECase) -> bool:
        """Whether the case is finished and intact."""
        return self.check(case)[0] == "ok"

    def save(self, case: FECase, res: dict) -> str | None:
        """Store a result (the trace, then its JSON with the trace's sha256); returns that
        sha256 (None for a failure). An intact finished case (another run in the same folder
        finished it first) is kept: the first result stays, and a failure writes no error file."""
        with self._locked(exclusive=True):
            return self._save(case, res)

    def _save(self, case: FECase, res: dict) -> str | None:
        csv, meta, err = self.paths(case)
        if res["ok"]:
            state, _, old = self._check(case)
            if state == "ok":
                sha = old["csv_sha256"] if "csv_sha256" in old else file_sha256(csv)
            else:
                tmp = csv.with_name(f".{csv.name}.tmp{os.getpid()}")
                res["frame"].to_csv(tmp, index=False)
                sha = file_sha256(tmp)
                os.replace(tmp, csv)
                atomic_write_text(meta, json.dumps(_jsonable(
                    {"key": case_key(case), "case": case.to_dict(), "csv_sha256": sha, "attrs": res["attrs"],
                     "wall_s": res["wall_s"], "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}), indent=1))
            if err.exists():
                err.unlink()
            return sha
        if self._check(case)[0] == "ok":         # another run finished it: no stale error file
            return None
        atomic_write_text(err, json.dumps(_jsonable(
            {"key": case_key(case), "case": case.to_dict(), "error": res["error"],
             "traceback": res.get("traceback", ""), "wall_s": res["wall_s"]}), indent=1))
        return None

    def add_checksum(self, case: FECase, meta: dict) -> str:
        """Record the sha256 of the trace of a case written before checksums (in its JSON)."""
        csv, path, _ = self.paths(case)
        with self._locked(exclusive=True):
            sha = file_sha256(csv)
            atomic_write_text(path, json.dumps({**meta, "csv_sha256": sha}, indent=1))
        return sha

    def load(self, case: FECase) -> tuple[pd.DataFrame, dict]:
        """``(trace, JSON dict)`` of a finished case; :class:`FileNotFoundError` if it is not
        finished, :class:`workflows.integrity.CaseDamaged` if its files cannot be trusted."""
        with self._locked(exclusive=False):
            return self._load(case)

    def _load(self, case: FECase) -> tuple[pd.DataFrame, dict]:
        csv, meta, _ = self.paths(case)
        return read_case(csv, meta, case_key(case))


# ----------------------------------------------------------------------------- executors
@dataclass
class SweepReport:
    """What :func:`run_cases` did."""

    computed: list = field(default_factory=list)
    skipped: list = field(default_factory=list)
    failed: dict = field(default_factory=dict)        # case name -> error
    damaged: dict = field(default_factory=dict)       # case name -> why it was not reused (recomputed)
    checksum_added: list = field(default_factory=list)   # reused cases written before checksums
    case_sha256: dict = field(default_factory=dict)   # case name -> sha256 of its trace (finished cases)
    wall_s: float = 0.0
    case_wall_s: dict = field(default_factory=dict)   # case name -> worker wall time
    case_peak_rss_mib: dict = field(default_factory=dict)   # case name -> worker peak memory
    case_solver: dict = field(default_factory=dict)   # case name -> "solver/factorisation/dtype"

    @property
    def peak_rss_mib_largest_case(self) -> float | None:
        """The largest peak resident memory (MiB) of a case computed in this sweep."""
        peaks = [x for x in self.case_peak_rss_mib.values() if x == x]
        return max(peaks) if peaks else None

    def to_dict(self) -> dict:
        return {"computed": len(self.computed), "skipped": len(self.skipped),
                "failed": dict(self.failed), "damaged": dict(self.damaged),
                "checksum_added": len(self.checksum_added), "wall_s": self.wall_s,
                "peak_rss_MiB_largest_case": self.peak_rss_mib_largest_case,
                "case_wall_s": self.case_wall_s, "case_peak_rss_MiB": self.case_peak_rss_mib,
                "case_solver": self.case_solver}


def sweep_counts(rep: SweepReport) -> str:
    """``"N run, M reused, F failed"`` (and ``", D damaged and recomputed"`` when D > 0): the
    counts of a sweep in the summary lines.

    >>> sweep_counts(SweepReport(computed=["a"], skipped=["b", "c"], damaged={"a": "cut short"}))
    '1 run, 2 reused, 0 failed, 1 damaged and recomputed'
    """
    return (f"{len(rep.computed)} run, {len(rep.skipped)} reused, {len(rep.failed)} failed"
            + (f", {len(rep.damaged)} damaged and recomputed" if rep.damaged else ""))


def _progress(total: int, desc: str, enabled: bool):
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit="case", disable=not enabled, leave=True,
                dynamic_ncols=True)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def make_client(workers: int | None, scheduler: str | None):
    """A dask client: ``scheduler`` address, or a LocalCluster of ``workers`` processes."""
    setup_env()
    from dask.distributed import Client, LocalCluster
    if scheduler:
        return Client(scheduler, timeout="10s")
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    n = workers if workers else max(1, cores)
    # one share of the cores per worker process for numba's threaded assembly (dask's nanny
    # already gives MKL/OpenMP one thread each); the workers inherit it, a user's setting wins
    saved = os.environ.get("NUMBA_NUM_THREADS")
    os.environ.setdefault("NUMBA_NUM_THREADS", str(max(1, cores // n)))
    # The worker processes start with SIGINT ignored (inherited through spawn), so Ctrl-C
    # interrupts only this process, which closes the cluster: one message instead of a
    # traceback per worker and nanny.
    sigint = signal.getsignal(signal.SIGINT) if _main_thread() else None
    try:
        if sigint is not None:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        # no dashboard, its HTTP server on a free port (a second run would warn that 8787 is
        # taken); worker logs below CRITICAL silenced: a case's error is reported by
        # execute_case, and workers closed by Ctrl-C would otherwise log heartbeat failures
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0", scheduler_kwargs={"dashboard": False},
                               silence_logs=logging.CRITICAL)
    finally:
        if sigint is not None:
            signal.signal(signal.SIGINT, sigint)
        if saved is None:
            os.environ.pop("NUMBA_NUM_THREADS", None)
    return Client(cluster)


def run_cases(cases: list[FECase], store: CaseStore, *, workers: int | None = None,
              scheduler: str | None = None, client=None, desc: str = "FE cases",
              progress: bool = True, while_waiting=None) -> SweepReport:
    """Run the unfinished ``cases``; finished, intact ones (same key) are skipped.

    ``while_waiting``: a function of no arguments this process calls once the cases are
    submitted to a cluster, while the workers compute (e.g. compiling the kernels the analysis
    will need, :func:`surrogate.warmup.compile_surrogate_kernels`); an error in it is logged, not
    raised. Not called for a serial run.

    A damaged case (:meth:`CaseStore.check`) is recomputed, with one warning line naming it
    and why (``SweepReport.damaged``). Cases written before checksums are reused once their
    traces read as complete and finite, their checksums recorded (one warning line for all).
    ``workers=0`` and no ``scheduler``/``client``: serial, in this process.
    """
    rep = SweepReport()
    t0 = time.perf_counter()
    todo, seen = [], set()
    for c in cases:
        n = case_name(c)
        if n in seen:
            continue
        seen.add(n)
        state, reason, meta = store.check(c)
        if state == "ok":
            rep.skipped.append(n)
            if "csv_sha256" not in meta:
                rep.checksum_added.append(n)
                meta["csv_sha256"] = store.add_checksum(c, meta)
            rep.case_sha256[n] = meta["csv_sha256"]
            continue
        if state == "damaged":
            log.warning("case %s is damaged, recomputing it: %s", n, reason)
            rep.damaged[n] = reason
        todo.append(c)
    if rep.checksum_added:
        log.warning("%s: %d case(s) written before checksums (e.g. %s) reused: their traces read as "
                    "complete and finite; their checksums are recorded now", desc, len(rep.checksum_added),
                    rep.checksum_added[0])
    if rep.skipped:
        log.info("%s: %d of %d case(s) already finished in %s, skipped", desc, len(rep.skipped),
                 len(cases), store.dir)

    def finish(c, res, bar):
        n = case_name(c)
        sha = store.save(c, res)
        if sha is not None:
            rep.case_sha256[n] = sha
        rep.case_wall_s[n] = res["wall_s"]
        rep.case_peak_rss_mib[n] = res.get("peak_rss_mib", math.nan)
        a = res.get("attrs") or {}
        if "factorisation" in a:
            rep.case_solver[n] = f"{a['linear_solver']}/{a['factorisation']}/{a['factor_dtype']}"
        if res["ok"]:
            rep.computed.append(n)
        else:
            rep.failed[n] = res["error"]
            bar.write(f"case {n} FAILED: {res['error']}", file=sys.stderr)
            log.debug("case %s traceback:\n%s", n, res.get("traceback", ""))
        bar.update(1)

    if not todo:
        rep.wall_s = time.perf_counter() - t0
        return rep
    bar = _progress(len(todo), desc, progress)
    try:
        if client is None and not scheduler and workers == 0:
            for c in todo:
                bar.set_postfix_str(c.level + " " + c.label, refresh=False)
                finish(c, execute_case(c), bar)
        else:
            from dask.distributed import as_completed
            own = client is None
            cl = make_client(workers, scheduler) if own else client
            try:
                # the workers share the FE kernels' compilation (_warm_fe_kernels), and this process
                # meanwhile does its own
                futs = {cl.submit(execute_case, c, key=f"case-{case_name(c)}", pure=False): c for c in todo}
                if while_waiting is not None:
                    try:
                        t_w = time.perf_counter()
                        while_waiting()
                        log.debug("%s: while the workers computed, %s took %.1f s", desc,
                                  getattr(while_waiting, "__name__", "while_waiting"), time.perf_counter() - t_w)
                    except Exception as e:  # noqa: BLE001  (a warm-up must not fail the run)
                        log.warning("%s: while_waiting failed (the run goes on): %s: %s", desc, type(e).__name__, e)
                for fut in as_completed(futs):
                    c = futs[fut]
                    try:
                        res = fut.result()
                    except Exception as e:  # noqa: BLE001  (worker died, cancelled, ...)
                        res = {"ok": False, "error": f"{type(e).__name__}: {e}", "wall_s": math.nan}
                    finish(c, res, bar)
            finally:
                if own:
                    cluster = getattr(cl, "cluster", None)
                    cl.close()
                    if cluster is not None:
                        cluster.close()
    finally:
        bar.close()
    rep.wall_s = time.perf_counter() - t0
    return rep
