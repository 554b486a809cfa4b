"""Muscle fibre-type composition tables and the map from their names to a model's muscles.

A composition table (default the shipped ``data/muscle_composition.csv``, :data:`SHIPPED_COMPOSITION`)
has one row per muscle: ``muscle`` (an anatomical name), ``model_names`` (``;``-separated
names the muscle has in models, without the side suffix), ``type_I_number_fraction`` (the
fraction of type I fibres by number, 0-1), optionally ``surface_fraction`` and
``deep_fraction`` (where the source gives them apart) with ``combine`` (how they make the
number fraction), ``source`` and ``read_in`` (the text each number was read from).

**Number to area fraction.** The bundle map takes the slow fibres' *area* fraction:
``area = n / (n + (1 - n) r)`` with ``r`` the mean cross-sectional area of a type II fibre
over that of a type I fibre (:func:`slow_area_fraction`). The shipped table is used with
``r = 1`` (:data:`AREA_RATIO_II_TO_I`): the autopsy fibre-size study of the same group as Johnson
et al. 1973 (6 male subjects, 50 sites; abstract read at
https://paperexplained.cn/articles/paper/detail/f069a783c21d306f25e03b2ff3ff503643237594) found
type II fibres larger in 44 of 50 sites but significantly so in only 15, and "the majority
of muscles showed no significant difference in the diameters of the two fibre types". So the
area fraction is taken equal to the number fraction; where type II fibres are larger this
overstates the slow area fraction.

**Model names** (:meth:`CompositionTable.lookup`), as models spell them: case is ignored, a side
(``_r``, ``_l``, ``-R``, ``_left``, ``r_`` ...) is removed, and then the first rule that matches
wins:

1. ``name``: the row whose ``muscle`` or ``model_names`` holds the name;
2. ``alias``: the alias list :data:`SHIPPED_ALIASES` (``data/muscle_aliases.csv``: spellings of
   the same muscle in OpenSim and MuJoCo models, each with the model file it was read from, e.g.
   MyoLeg's ``bflh`` for the gait models' ``bifemlh``) gives the row's ``muscle``;
3. ``head``: a numbered head of one muscle (``glmax1``, ``glmax2``, ... ``add_mag3``) takes the
   muscle of its name without the number, by rules 1-2;
4. ``group``: a muscle of :data:`GROUPS` (e.g. ``vasti``, ``hamstrings``) takes the mean area
   fraction of its members found in the table.

Examples
--------
>>> round(slow_area_fraction(0.5, 1.5), 4)
0.4
>>> t = load_composition()
>>> [round(t.lookup(n)[0], 4) for n in ("soleus_r", "vasti_l", "hamstrings_r")]
[0.7, 0.431, 0.4867]
>>> t.lookup("BIClong") is None
True
>>> [t.lookup(n)[2].split(" (")[0] for n in ("glmax2_r", "bflh_l", "glmax4_L")]
['name', "alias 'bflh'", "head 4 of 'glmax'"]
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from ..params import DATA_DIR, ParameterError

__all__ = ["SHIPPED_COMPOSITION", "SHIPPED_ALIASES", "MODELS_DIR", "SHIPPED_MODELS", "AREA_RATIO_II_TO_I", "GROUPS", "CompositionTable", "load_composition",
           "slow_area_fraction"]

#: the shipped composition table
SHIPPED_COMPOSITION = DATA_DIR / "muscle_composition.csv"
#: the alias list: spellings of one muscle in OpenSim and MuJoCo models (``alias, muscle, models, source``)
SHIPPED_ALIASES = DATA_DIR / "muscle_aliases.csv"
#: the two public OpenSim models shipped with the project (CC BY 3.0; credits in its README.md)
MODELS_DIR = DATA_DIR / "models"
SHIPPED_MODELS = {"arm26": MODELS_DIR / "arm26.osim", "gait10dof18musc": MODELS_DIR / "gait10dof18musc.osim"}
#: mean type II / type I fibre cross-sectional area used with the shipped table (see module doc)
AREA_RATIO_II_TO_I = 1.0
#: model muscles that lump several anatomical muscles: their members in the table's ``muscle`` names
GROUPS = {
    "vasti": ("vastus_lateralis", "vastus_intermedius", "vastus_medialis"),
    "hamstrings": ("semimembranosus", "semitendinosus", "biceps_femoris_long_head"),
    "iliopsoas": ("iliacus", "psoas"),
    "triceps_surae": ("soleus", "gastrocnemius"),
}
REQUIRED = ("muscle", "model_names", "type_I_number_fraction", "source", "read_in")
_SIDE_SUFFIX = re.compile(r"[_\-. ](r|l|right|left)$", re.IGNORECASE)
_SIDE_PREFIX = re.compile(r"^(r|l|right|left)[_\-. ]", re.IGNORECASE)
_HEAD = re.compile(r"^(.*?[a-z])_?(\d+)$", re.IGNORECASE)


def base_name(model_muscle: str) -> str:
    """A model muscle's name without its side, lower case: ``soleus_r``, ``SOLEUS-L``, ``r_soleus``
    and ``soleus_right`` all give ``soleus``.

    Examples
    --------
    >>> [base_name(n) for n in ("soleus_r", "SOLEUS-L", "r_soleus", "glmax2_left", "vasti")]
    ['soleus', 'soleus', 'soleus', 'glmax2', 'vasti']
    """
    return _SIDE_PREFIX.sub("", _SIDE_SUFFIX.sub("", model_muscle.strip())).lower()


def load_aliases(path=None) -> dict:
    """The alias list (default :data:`SHIPPED_ALIASES`): ``{alias (lower case): (muscle, source)}``;
    an alias listed twice for two muscles is refused."""
    path = SHIPPED_ALIASES if path is None else Path(path)
    try:
        df = pd.read_csv(path, dtype=str).fillna("")
    except FileNotFoundError:
        raise ParameterError(f"alias list {path} not found") from None
    missing = [c for c in ("alias", "muscle", "source") if c not in df]
    if missing:
        raise ParameterError(f"alias list {path}: missing column(s) {missing}")
    out = {}
    for i, r in df.iterrows():
        a = r["alias"].strip().lower()
        if a in out and out[a][0] != r["muscle"]:
            raise ParameterError(f"alias list {path} row {i + 2}: alias '{a}' is listed for {out[a][0]} and "
                                 f"{r['muscle']}")
        out[a] = (r["muscle"].strip(), r["source"].strip())
    return out


def slow_area_fraction(number_fraction, area_ratio_II_to_I: float = AREA_RATIO_II_TO_I):
    """Slow (type I) area fraction of a muscle from its type I number fraction ``n``:
    ``n / (n + (1 - n) r)``, ``r`` the type II / type I mean fibre area."""
    n = number_fraction
    return n / (n + (1.0 - n) * area_ratio_II_to_I)


@dataclass
class CompositionTable:
    """A validated composition table (see the module doc): ``rows`` by muscle name."""

    rows: pd.DataFrame
    path: str = "<table>"
    area_ratio_II_to_I: float = AREA_RATIO_II_TO_I
    aliases: dict | None = None        #: :func:`load_aliases` (default the shipped list)

    def __post_init__(self):
        if self.aliases is None:
            self.aliases = load_aliases()
        self._alias = {}
        for i, r in self.rows.iterrows():
            for name in [r["muscle"], *str(r["model_names"]).split(";")]:
                if name.strip():
                    self._alias[name.strip().lower()] = i

    def area_fraction(self, i) -> float:
        return float(slow_area_fraction(self.rows.at[i, "type_I_number_fraction"], self.area_ratio_II_to_I))

    def _row(self, name: str):
        """``(row index, rule)`` of a side-free, lower-case name by rules 1-2, or None."""
        if name in self._alias:
            return self._alias[name], "name"
        hit = self.aliases.get(name)
        if hit is not None and hit[0].lower() in self._alias:
            return self._alias[hit[0].lower()], f"alias '{name}' ({hit[1]})"
        return None

    def lookup(self, model_muscle: str):
        """``(slow area fraction, [table muscles used], rule)`` for a model muscle, or None (the
        rules of the module doc)."""
        base = base_name(model_muscle)
        hit = self._row(base)
        if hit is None:
            m = _HEAD.match(base)
            if m is not None:
                head = self._row(m.group(1).rstrip("_"))
                if head is not None:
                    hit = head[0], f"head {m.group(2)} of '{m.group(1).rstrip('_')}' ({head[1]})"
        if hit is not None:
            i, rule = hit
            return self.area_fraction(i), [self.rows.at[i, "muscle"]], rule
        members = [m for m in GROUPS.get(base, ()) if m in self._alias]
        if not members:
            return None
        fr = [self.area_fraction(self._alias[m]) for m in members]
        return sum(fr) / len(fr), members, f"group '{base}': mean of the members in the table"

    def known_names(self, model_muscle: str) -> bool:
        return self.lookup(model_muscle) is not None


def load_composition(path=None, area_ratio_II_to_I: float = AREA_RATIO_II_TO_I, aliases=None) -> CompositionTable:
    """Read and check a composition table (default :data:`SHIPPED_COMPOSITION`): the required
    columns, fractions in [0, 1], a surface/deep pair consistent with the fraction its
    ``combine`` states (the mean, when the fraction is blank it is filled with it)."""
    path = SHIPPED_COMPOSITION if path is None else Path(path)
    try:
        df = pd.read_csv(path, dtype={"muscle": str, "model_names": str})
    except FileNotFoundError:
        raise ParameterError(f"composition table {path} not found") from None
    missing = [c for c in REQUIRED if c not in df]
    if missing:
        raise ParameterError(f"composition table {path}: missing column(s) {missing}; required: {list(REQUIRED)}")
    if not (math.isfinite(area_ratio_II_to_I) and area_ratio_II_to_I > 0):
        raise ParameterError(f"area_ratio_II_to_I = {area_ratio_II_to_I!r} violates rule > 0")
    df = df.copy()
    df["model_names"] = df["model_names"].fillna("")
    for c in ("surface_fraction", "deep_fraction"):
        if c not in df:
            df[c] = math.nan
    for i, r in df.iterrows():
        where = f"composition table {path} row {i + 2} (muscle '{r['muscle']}')"
        s, d = r["surface_fraction"], r["deep_fraction"]
        if pd.isna(r["type_I_number_fraction"]) and not (pd.isna(s) or pd.isna(d)):
            df.at[i, "type_I_number_fraction"] = 0.5 * (s + d)
        for c in ("type_I_number_fraction", "surface_fraction", "deep_fraction"):
            v = df.at[i, c]
            if c == "type_I_number_fraction" and pd.isna(v):
                raise ParameterError(f"{where}: column {c} is empty (and no surface/deep pair to combine)")
            if not pd.isna(v) and not (0.0 <= float(v) <= 1.0):
                raise ParameterError(f"{where}: column {c} = {float(v):g} is outside [0, 1]")
    if df["muscle"].duplicated().any():
        raise ParameterError(f"composition table {path}: muscle(s) listed twice: "
                             f"{sorted(df.loc[df['muscle'].duplicated(), 'muscle'])}")
    return CompositionTable(df.reset_index(drop=True), str(path), area_ratio_II_to_I,
                            load_aliases(aliases) if not isinstance(aliases, dict) else aliases)
