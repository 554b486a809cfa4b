"""Write parameter files the surrogate loads directly, and the bundle composition.

Two files describe a homogenised bundle:

- a *parameter file* in the format of ``data/fibre_params.toml`` (every fibre
  type written out in full, ``[matrix]``, optional ``[slack_pool]``), loadable with
  :func:`surrogate.load_parameter_set`; it holds the fibre types of the bundle and
  its single-Hill equivalent as one more fibre type;
- a *bundle file* (``[bundle]`` table) naming the parameter file, the units
  (fibre types) and their area fractions, and the single-Hill equivalent's type;
  :func:`load_bundle_model` turns it into ready-to-run :class:`HillBundle` objects.

For musculoskeletal tools, :func:`export_musculoskeletal` (from
:mod:`surrogate.musculoskeletal`) writes OpenSim (``.osim``) and MuJoCo (MJCF) models
of a bundle with fitted muscle parameters.

Examples
--------
>>> import tempfile, pathlib
>>> from surrogate import load_parameter_set
>>> ps = load_parameter_set()
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> eq = ps["fast"].replace(name="equivalent", P0_kPa=137.0)
>>> p = write_parameter_file(d / "p.toml", [ps["fast"], ps["slow"], eq], ps.matrix)
>>> load_parameter_set(p)["equivalent"].P0_kPa
137.0
>>> b = write_bundle_file(d / "b.toml", "p.toml", {"fast": 0.48, "slow": 0.52}, "equivalent")
>>> m = load_bundle_model(b)
>>> m.multi_hill.names, round(float(m.multi_hill.phi.sum()), 12), m.single_hill.names
(('fast', 'slow'), 1.0, ('equivalent',))
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

from .bundle import HillBundle
from .musculoskeletal.export import export_musculoskeletal, write_mujoco_model, write_opensim_model
from .params import FibreParams, MatrixParams, ParameterError, ParameterSet, load_parameter_set, read_toml

__all__ = ["BundleModel", "write_parameter_file", "write_bundle_file", "load_bundle_model",
           "export_musculoskeletal", "write_opensim_model", "write_mujoco_model"]

_UNITS = {"P0_kPa": "kPa", "rmax_per_s": "1/s", "beta_kPa": "kPa", "S_per_s": "1/s"}


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        v = float(v)
        if not math.isfinite(v):
            raise ParameterError(f"cannot write non-finite value {v} to TOML")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)            # a valid TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _table(name: str, values: Mapping, comments: Mapping | None = None) -> list[str]:
    out = [f"[{name}]"]
    for k, v in values.items():
        c = (comments or {}).get(k, "")
        out.append(f"{k} = {_toml_value(v)}" + (f"   # {c}" if c else ""))
    return out + [""]


def _atomic_write(path: Path, text: str) -> Path:
    import os
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def write_parameter_file(path, fibres: Sequence[FibreParams], matrix: MatrixParams,
                         slack_pool: Mapping[str, float] | None = None, header: str = "") -> Path:
    """Write fibre types and the matrix in the format of ``data/fibre_params.toml``.

    Every fibre table lists all keys (no ``[common]``), so each type is complete on its
    own. The file is read back with :func:`load_parameter_set` before returning (a
    file that would not load is never left behind).
    """
    names = [f.name for f in fibres]
    if len(set(names)) != len(names):
        raise ParameterError(f"write_parameter_file: fibre type names must be unique: {names}")
    lines = [f"# {h}" if h else "#" for h in header.splitlines()] if header else []
    lines += ["# Units are part of every key name (kPa, 1/s as per_s); load with",
              "# surrogate.load_parameter_set(path).", ""]
    for f in fibres:
        d = {k: v for k, v in dataclasses.asdict(f).items() if k != "name"}
        lines += _table(f"fibre.{f.name}", d, _UNITS)
    lines += _table("matrix", {k: v for k, v in dataclasses.asdict(matrix).items() if k != "name"})
    if slack_pool:
        lines += _table("slack_pool", dict(slack_pool))
    path = _atomic_write(Path(path), "\n".join(lines))
    load_parameter_set(path)
    return path


@dataclass(frozen=True)
class BundleModel:
    """A bundle file loaded: the lumped multi-Hill bundle and its single-Hill equivalent."""

    multi_hill: HillBundle
    single_hill: HillBundle | None
    params: ParameterSet
    area_fractions: Mapping[str, float]
    source: str = ""


_BUNDLE_KEYS = {"params_file", "units", "area_fractions", "equivalent", "L0_um", "area_um2",
                "matrix_in_parallel", "activation", "ecm_area_fraction", "ecm_shear_factor"}


def write_bundle_file(path, params_file, fractions: Mapping[str, float], equivalent: str | None = None,
                      L0_um: float = 500.0, area_um2: float | None = None,
                      info: Mapping[str, float] | None = None, header: str = "",
                      matrix_in_parallel: bool = False, activation: Sequence[float] | None = None,
                      ecm_area_fraction: float = 0.0, ecm_shear_factor: float = 1.0) -> Path:
    """Write the bundle composition (``[bundle]``) and optional provenance (``[info]``).

    ``params_file`` is stored as given (a relative path is relative to the bundle
    file). With ``matrix_in_parallel`` the loaded multi-Hill model carries the parameter
    file's ``[matrix]`` in parallel (:meth:`HillBundle.with_matrix`; the calibrated
    surrogate of the workflows). ``activation`` (one level per unit) is the units' default
    activation (:class:`HillBundle`'s; written only when given). ``ecm_area_fraction`` and
    ``ecm_shear_factor`` are the extracellular matrix of a section with ECM (:class:`HillBundle`'s;
    written only with an ECM, and the factor only when not 1; ``area_um2`` is then the total
    area, fibres and ECM; a file without them has no ECM). The file is loaded back with :func:`load_bundle_model` before
    returning.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from surrogate import load_parameter_set
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> f = write_bundle_file(d / "b.toml", load_parameter_set().source, {"fast": 0.5, "slow": 0.5},
    ...                       matrix_in_parallel=True, ecm_area_fraction=0.12, ecm_shear_factor=0.5)
    >>> hb = load_bundle_model(f).multi_hill
    >>> hb.ecm_area_fraction, hb.ecm_shear_factor, hb.ecm_matrix.alpha_m1_kPa
    (0.12, 0.5, 0.4105)
    """
    b = {"params_file": str(params_file), "units": list(fractions),
         "area_fractions": [float(x) for x in fractions.values()], "L0_um": float(L0_um)}
    if equivalent is not None:
        b["equivalent"] = equivalent
    if area_um2 is not None:
        b["area_um2"] = float(area_um2)
    if matrix_in_parallel:
        b["matrix_in_parallel"] = True
    if activation is not None:
        b["activation"] = [float(x) for x in activation]
    if ecm_area_fraction != 0.0:                  # without ECM a bonded section's file is as before
        b["ecm_area_fraction"] = float(ecm_area_fraction)
        if ecm_shear_factor != 1.0:
            b["ecm_shear_factor"] = float(ecm_shear_factor)
    lines = [f"# {h}" if h else "#" for h in header.splitlines()] if header else []
    lines += ["# Lumped multi-Hill bundle: units (fibre types of params_file) in parallel with",
              "# these area fractions; 'equivalent' is the single-Hill equivalent's type.",
              "# Load with surrogate.export.load_bundle_model(path).", ""]
    lines += _table("bundle", b)
    if info:
        lines += _table("info", dict(info))
    path = _atomic_write(Path(path), "\n".join(lines))
    load_bundle_model(path)
    return path


def load_bundle_model(path) -> BundleModel:
    """Load a bundle file (see :func:`write_bundle_file`) with strict validation."""
    path = Path(path)
    doc = read_toml(path, "bundle file")
    unknown = set(doc) - {"bundle", "info"}
    if unknown or "bundle" not in doc:
        raise ParameterError(f"{path}: needs a [bundle] table (and optionally [info]); "
                             f"unknown: {sorted(unknown)}")
    b = doc["bundle"]
    bad = set(b) - _BUNDLE_KEYS
    if bad:
        raise ParameterError(f"{path} [bundle]: unknown key(s) {sorted(bad)}; allowed: {sorted(_BUNDLE_KEYS)}")
    for k in ("params_file", "units", "area_fractions"):
        if k not in b:
            raise ParameterError(f"{path} [bundle]: missing key '{k}'")
    units, fr = b["units"], b["area_fractions"]
    if not (isinstance(units, list) and all(isinstance(u, str) for u in units)):
        raise ParameterError(f"{path} [bundle]: 'units' must be a list of fibre type names")
    if not (isinstance(fr, list) and len(fr) == len(units)):
        raise ParameterError(f"{path} [bundle]: 'area_fractions' must be a list, one per unit")
    pfile = Path(b["params_file"])
    if not pfile.is_absolute():
        pfile = path.parent / pfile
    ps = load_parameter_set(pfile)
    L0 = float(b.get("L0_um", 500.0))
    area = b.get("area_um2")
    mip = b.get("matrix_in_parallel", False)
    if not isinstance(mip, bool):
        raise ParameterError(f"{path} [bundle]: 'matrix_in_parallel' must be true or false, got {mip!r}")
    act = b.get("activation", 1.0)
    if isinstance(act, list) and len(act) != len(units):
        raise ParameterError(f"{path} [bundle]: 'activation' must be a list, one per unit")
    ecm = {}
    for k in ("ecm_area_fraction", "ecm_shear_factor"):
        if k in b:
            if isinstance(b[k], bool) or not isinstance(b[k], (int, float)):
                raise ParameterError(f"{path} [bundle]: '{k}' must be a number, got {b[k]!r}")
            ecm[k] = float(b[k])
    try:
        multi = HillBundle([ps[u] for u in units], fr, names=units, L0_um=L0, area_um2=area,
                           matrix=ps.matrix if mip else None, activation=act, **ecm)
    except ParameterError as e:
        raise ParameterError(f"{path} [bundle]: {e}") from None
    single = None
    if "equivalent" in b:
        eq = ps[b["equivalent"]]
        single = HillBundle([eq], [1.0], names=[eq.name], L0_um=L0, area_um2=area)
    return BundleModel(multi, single, ps, dict(zip(units, map(float, fr))), str(path))
