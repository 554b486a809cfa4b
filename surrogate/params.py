"""Validated, immutable parameter objects for the Hill fibre law and the matrix.

Parameters live in a human-readable TOML file with the unit in every key name
(``data/fibre_params.toml`` is the shipped default, docs/theory.md section 2). Every value
is checked up front; a violated rule raises :class:`ParameterError` naming the
parameter, its value and the rule, in the style of OpenSim's property checks.

Examples
--------
>>> from surrogate.params import load_parameter_set
>>> ps = load_parameter_set()
>>> ps.fibres["fast"].P0_kPa
145.0
>>> ps.fibres["slow"].replace(P0_kPa=120.0).P0_kPa
120.0
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

def _find_data_dir() -> Path:
    """``data/`` beside the packages (source checkout, editable install) or under sys.prefix."""
    import sys
    here = Path(__file__).resolve().parent.parent / "data"
    if (here / "fibre_params.toml").is_file():
        return here
    return Path(sys.prefix) / "share" / "fibre-fem-hill" / "data"


DATA_DIR = _find_data_dir()
DEFAULT_PARAMS_FILE = DATA_DIR / "fibre_params.toml"

# Layout of the packed float64 vector the numba kernels take (one row per unit).
P0, LOPT, LMIN, RMAX, KC, ALPHA, BETA, K, FECC = range(9)
N_PACKED = 9


class ParameterError(ValueError):
    """A parameter is missing, unknown, not a finite number, or breaks a rule."""


def _number(owner: str, name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(f"{owner}: parameter '{name}' = {value!r} is not a number")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{owner}: parameter '{name}' = {value} is not finite")
    return value


def _check(owner: str, name: str, value: float, ok: bool, rule: str) -> None:
    if not ok:
        raise ParameterError(f"{owner}: parameter '{name}' = {value!r} violates rule {rule}")


def _validated_fields(obj) -> None:
    owner = f"{type(obj).__name__} '{getattr(obj, 'name', '')}'"
    for f in dataclasses.fields(obj):
        if f.name == "name":
            continue
        object.__setattr__(obj, f.name, _number(owner, f.name, getattr(obj, f.name)))


@dataclass(frozen=True)
class FibreParams:
    """Hill three-element parameters of one fibre type (docs/theory.md sections 1-2).

    Attributes
    ----------
    P0_kPa : maximum isometric tension (nominal), kPa, > 0
    lambda_opt : optimal CE stretch, > lambda_min
    lambda_min : CE stretch below which f_l = 0, > 0
    rmax_per_s : maximum CE stretch rate, 1/s, < 0 (shortening)
    k_c : Hill curvature (a/P0 = 1/k_c), > 0
    alpha : SE exponent, > 0
    beta_kPa : SE prefactor, kPa, > 0
    k : L_SE / L_CE, > 0
    S_per_s : activation rate constant, 1/s, > 0
    fv_ecc_max : eccentric force asymptote of f_v, > 1
    """

    name: str
    P0_kPa: float
    lambda_opt: float
    lambda_min: float
    rmax_per_s: float
    k_c: float
    alpha: float
    beta_kPa: float
    k: float = 0.3
    S_per_s: float = 50.0
    fv_ecc_max: float = 1.8

    def __post_init__(self):
        _validated_fields(self)
        o = f"fibre '{self.name}'"
        _check(o, "P0_kPa", self.P0_kPa, self.P0_kPa > 0, "P0_kPa > 0")
        _check(o, "lambda_min", self.lambda_min, self.lambda_min > 0, "lambda_min > 0")
        _check(o, "lambda_min", self.lambda_min, self.lambda_min < self.lambda_opt,
               f"lambda_min < lambda_opt (= {self.lambda_opt})")
        _check(o, "rmax_per_s", self.rmax_per_s, self.rmax_per_s < 0, "rmax_per_s < 0")
        _check(o, "k_c", self.k_c, self.k_c > 0, "k_c > 0")
        _check(o, "alpha", self.alpha, self.alpha > 0, "alpha > 0")
        _check(o, "beta_kPa", self.beta_kPa, self.beta_kPa > 0, "beta_kPa > 0")
        _check(o, "k", self.k, self.k > 0, "k > 0")
        _check(o, "S_per_s", self.S_per_s, self.S_per_s > 0, "S_per_s > 0")
        _check(o, "fv_ecc_max", self.fv_ecc_max, self.fv_ecc_max > 1, "fv_ecc_max > 1")
        # Uniqueness of the backward-Euler CE update (surrogate.hill.ce_update):
        # the SE stiffness alpha*beta/k must beat the steepest fall of the CE force,
        # P0 * fv_ecc_max * max|f_l'| with max|f_l'| = 2 / (e (lambda_opt - lambda_min)).
        se_stiff = self.alpha * self.beta_kPa / self.k
        ce_fall = self.P0_kPa * self.fv_ecc_max * 2.0 / (math.e * (self.lambda_opt - self.lambda_min))
        _check(o, "beta_kPa", self.beta_kPa, se_stiff > ce_fall,
               f"alpha*beta_kPa/k (= {se_stiff:.4g} kPa) > P0_kPa*fv_ecc_max*2/(e*(lambda_opt-lambda_min))"
               f" (= {ce_fall:.4g} kPa), needed for a unique CE update")

    @property
    def Vmax_L0_per_s(self) -> float:
        """Steady unloaded shortening velocity of the whole element, |rmax|/(1+k), L0/s."""
        return abs(self.rmax_per_s) / (1.0 + self.k)

    def replace(self, **changes) -> "FibreParams":
        """A copy with some values changed, validated again."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ParameterError(f"fibre '{self.name}': unknown parameter(s) {sorted(unknown)}")
        return dataclasses.replace(self, **changes)

    def packed(self) -> np.ndarray:
        """The float64 vector the numba kernels take (layout: P0, LOPT, ... FECC)."""
        return np.array([self.P0_kPa, self.lambda_opt, self.lambda_min, self.rmax_per_s,
                         self.k_c, self.alpha, self.beta_kPa, self.k, self.fv_ecc_max])


@dataclass(frozen=True)
class MatrixParams:
    """Isotropic matrix of docs/theory.md section 3, w = a1 exp[a2 (I1~-3)] + k_mv/2 (J^2-1-2 ln J)."""

    name: str = "matrix"
    alpha_m1_kPa: float = 0.821
    alpha_m2: float = 1.79
    k_mv_kPa: float = 1000.0

    def __post_init__(self):
        _validated_fields(self)
        o = "matrix"
        _check(o, "alpha_m1_kPa", self.alpha_m1_kPa, self.alpha_m1_kPa > 0, "alpha_m1_kPa > 0")
        _check(o, "alpha_m2", self.alpha_m2, self.alpha_m2 > 0, "alpha_m2 > 0")
        _check(o, "k_mv_kPa", self.k_mv_kPa, self.k_mv_kPa > 0, "k_mv_kPa > 0")

    @property
    def shear_modulus_kPa(self) -> float:
        """Small-strain shear modulus mu = 2 alpha_m1 alpha_m2, kPa (W ~ a1 a2 (I1~ - 3))."""
        return 2.0 * self.alpha_m1_kPa * self.alpha_m2

    def with_shear_factor(self, factor: float, what: str = "shear factor") -> "MatrixParams":
        """This matrix with its shear (isochoric) coefficient alpha_m1 times ``factor`` > 0, its
        bulk modulus kept: the softened matrix of the FE stage (``ecm_shear_factor``); 1 returns
        ``self``. ``what`` names the factor in the error.

        Examples
        --------
        >>> m = MatrixParams()
        >>> m.with_shear_factor(0.5).alpha_m1_kPa, m.with_shear_factor(1.0) is m
        (0.4105, True)
        """
        f = _number("matrix", what, factor)
        _check("matrix", what, f, f > 0, f"{what} > 0")
        if f == 1.0:
            return self
        return dataclasses.replace(self, name=f"{self.name} shear x{f:g}", alpha_m1_kPa=self.alpha_m1_kPa * f)


@dataclass(frozen=True)
class ParameterSet:
    """Everything one parameter file holds."""

    fibres: Mapping[str, FibreParams]
    matrix: MatrixParams
    slack_pool: Mapping[str, float] = field(default_factory=dict)
    source: str = ""

    def __getitem__(self, fibre_type: str) -> FibreParams:
        try:
            return self.fibres[fibre_type]
        except KeyError:
            raise ParameterError(
                f"no parameters for fibre type '{fibre_type}' in {self.source or 'parameter set'};"
                f" known types: {sorted(self.fibres)}") from None


_FIBRE_KEYS = {f.name for f in dataclasses.fields(FibreParams)} - {"name"}
_COMMON_KEYS = {"k", "S_per_s", "fv_ecc_max"}
_REQUIRED_FIBRE_KEYS = _FIBRE_KEYS - _COMMON_KEYS
_MATRIX_KEYS = {f.name for f in dataclasses.fields(MatrixParams)} - {"name"}


def _require_keys(owner: str, table: Mapping, required: set, allowed: set) -> None:
    unknown = set(table) - allowed
    if unknown:
        raise ParameterError(f"{owner}: unknown parameter(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    missing = required - set(table)
    if missing:
        raise ParameterError(f"{owner}: missing parameter(s) {sorted(missing)}")


def parameter_set_from_dict(doc: Mapping, source: str = "") -> ParameterSet:
    """Build a validated :class:`ParameterSet` from the parsed TOML structure."""
    where = source or "parameters"
    _require_keys(where, doc, {"fibre", "matrix"}, {"common", "fibre", "matrix", "slack_pool"})
    common = dict(doc.get("common", {}))
    _require_keys(f"{where} [common]", common, set(), _COMMON_KEYS)
    fibres = {}
    if not doc["fibre"]:
        raise ParameterError(f"{where}: no [fibre.<type>] table")
    for name, table in doc["fibre"].items():
        _require_keys(f"{where} [fibre.{name}]", table, _REQUIRED_FIBRE_KEYS, _FIBRE_KEYS)
        fibres[name] = FibreParams(name=name, **{**common, **table})
    _require_keys(f"{where} [matrix]", doc["matrix"], _MATRIX_KEYS, _MATRIX_KEYS)
    matrix = MatrixParams(**doc["matrix"])
    slack = {k: _number(f"{where} [slack_pool]", k, v) for k, v in doc.get("slack_pool", {}).items()}
    return ParameterSet(MappingProxyType(fibres), matrix, MappingProxyType(slack), str(source))


def read_toml(path: str | Path, what: str = "parameter file") -> dict:
    """Parse a TOML file; a missing file or bad syntax raises :class:`ParameterError`."""
    path = Path(path)
    if not path.is_file():
        raise ParameterError(f"{what} not found: {path}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as e:
        raise ParameterError(f"{what} {path}: not UTF-8 text (byte {e.object[e.start]:#04x} at offset "
                             f"{e.start}); TOML files must be UTF-8") from None
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"{path}: not valid TOML: {e}") from None


def load_parameter_set(path: str | Path | None = None) -> ParameterSet:
    """Load and validate a parameter file (default: the shipped ``data/fibre_params.toml``)."""
    path = Path(path) if path is not None else DEFAULT_PARAMS_FILE
    return parameter_set_from_dict(read_toml(path), str(path))


def load_fibre_params(path: str | Path | None = None) -> Mapping[str, FibreParams]:
    """The fibre types of a parameter file, by name (e.g. ``'fast'``, ``'slow'``)."""
    return load_parameter_set(path).fibres


def check_ecm(owner: str, ecm_area_fraction, ecm_shear_factor=1.0) -> tuple[float, float]:
    """``(phi_e, factor)`` as floats, checked: 0 <= ecm_area_fraction < 1 and ecm_shear_factor > 0
    (finite); a violation raises :class:`ParameterError` naming ``owner`` and the parameter.

    >>> check_ecm("bundle", 0.2)
    (0.2, 1.0)
    """
    phi_e = _number(owner, "ecm_area_fraction", ecm_area_fraction)
    _check(owner, "ecm_area_fraction", phi_e, 0.0 <= phi_e < 1.0, "0 <= ecm_area_fraction < 1")
    factor = _number(owner, "ecm_shear_factor", ecm_shear_factor)
    _check(owner, "ecm_shear_factor", factor, factor > 0, "ecm_shear_factor > 0")
    return phi_e, factor


def pack(units) -> np.ndarray:
    """Stack the packed vectors of several :class:`FibreParams` into an (n, 9) array."""
    return np.ascontiguousarray(np.stack([u.packed() for u in units]))
