"""MJCF models as the MuJoCo community writes them: muscles of every spelling, class defaults,
includes, and a typed copy that loads.

Two routes read the same model and must agree (tests/surrogate/test_surrogate_mjcf.py):

- **MuJoCo's own** (:func:`read_spec`, where ``mujoco`` imports): ``mujoco.MjSpec.from_file``
  resolves includes, nested default classes and every actuator spelling exactly as MuJoCo does;
- **the XML route** (:func:`read_xml`, without ``mujoco``): includes are expanded (paths relative
  to the main file's folder, as MuJoCo reads them), the ``<default>`` tree is walked (each class
  inherits its parent's actuator default, then its own ``<general>`` / ``<muscle>`` / other
  shortcut elements apply in order), and each actuator starts from its class's default (``class``
  attribute, else ``main``). A ``<muscle>`` element (in a default or the actuator section) resets
  the parameters to MuJoCo's muscle defaults unless its starting point is already a muscle, then
  sets the attributes it names in ``gainprm`` and ``biasprm`` alike; a ``<general>`` element's
  vectors replace only their leading entries (MuJoCo 3-4 behaviour, checked against ``MjSpec``).

An actuator is a muscle when its gain is MuJoCo's muscle gain, whatever the spelling:
``<muscle>`` (:data:`SPELLINGS` ``muscle``), ``<general gaintype="muscle" ...>`` (``general``), or
a ``<general>`` whose class default makes it one (``general, class <name>``).

:func:`write_typed` writes a typed copy as **one self-contained file** (includes inlined): by
``MjSpec.to_xml`` where ``mujoco`` imports, else from the expanded XML, in both cases with the
compiler's ``meshdir`` and ``texturedir`` rewritten relative to the output folder, so meshes and
textures resolve from wherever the copy lands; the source's comments (its credits) are kept at the
top, with one line saying what was changed.

Examples
--------
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = (d / "m.xml").write_text('<mujoco><default><default class="leg"><muscle vmax="4"/></default></default>'
...     '<worldbody><body><joint name="j" type="slide"/><geom size="0.1" mass="1"/></body></worldbody>'
...     '<actuator><general name="sol_r" class="leg" joint="j"/><muscle name="ta_r" joint="j"/>'
...     '<motor name="m" joint="j"/></actuator></mujoco>')
>>> [(a.name, a.spelling, a.vmax) for a in read_xml(d / "m.xml").muscles]
[('sol_r', 'general, class leg', 4.0), ('ta_r', 'muscle', 1.5)]
"""
from __future__ import annotations

import copy
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..params import ParameterError

__all__ = ["SPELLINGS", "MUSCLE_PRM", "MjcfActuator", "MjcfModel", "read_xml", "read_spec", "read_mjcf",
           "write_typed", "have_mujoco"]

#: how a muscle is written in the file
SPELLINGS = ("muscle", "general", "general, class <name>")
#: MuJoCo's muscle defaults: gainprm (= biasprm) [range0, range1, force, scale, lmin, lmax, vmax,
#: fpmax, fvmax] and dynprm [timeconst0, timeconst1, tausmooth]
MUSCLE_PRM = (0.75, 1.05, -1.0, 200.0, 0.5, 1.6, 1.5, 1.3, 1.2)
MUSCLE_DYNPRM = (0.01, 0.04, 0.0)
#: ``<muscle>`` attributes: (vector, first index, length)
_MUSCLE_ATTRS = {"timeconst": ("dynprm", 0, 2), "tausmooth": ("dynprm", 2, 1), "range": ("prm", 0, 2),
                 "force": ("prm", 2, 1), "scale": ("prm", 3, 1), "lmin": ("prm", 4, 1), "lmax": ("prm", 5, 1),
                 "vmax": ("prm", 6, 1), "fpmax": ("prm", 7, 1), "fvmax": ("prm", 8, 1)}
_ACTUATOR_TAGS = {"general", "motor", "position", "velocity", "intvelocity", "damper", "cylinder", "muscle",
                  "adhesion", "dcmotor", "plugin"}
_NPRM = 10


def have_mujoco() -> bool:
    import importlib.util
    return importlib.util.find_spec("mujoco") is not None


@dataclass
class MjcfActuator:
    """One actuator of a model: its index (document order after includes), ``name`` ('' when
    unnamed), ``tag``, ``classname``, how a muscle is spelled (``spelling``, '' for others),
    ``gaintype`` and the resolved ``gainprm``, ``biasprm``, ``dynprm`` (10 each)."""

    index: int
    name: str
    tag: str
    classname: str
    gaintype: str
    gainprm: np.ndarray
    biasprm: np.ndarray
    dynprm: np.ndarray
    spelling: str = ""
    element: ET.Element | None = field(default=None, repr=False, compare=False)

    @property
    def is_muscle(self) -> bool:
        return self.gaintype == "muscle"

    @property
    def vmax(self) -> float:
        return float(self.gainprm[6])

    @property
    def fvmax(self) -> float:
        return float(self.gainprm[8])

    @property
    def force(self) -> float:
        return float(self.gainprm[2])


@dataclass
class MjcfModel:
    """A read model: ``path``, its actuators (``actuators``; the muscles in :attr:`muscles`), the
    expanded XML tree (``tree``: includes inlined), the source's comments (``comments``), and the
    MjSpec (``spec``) when read by MuJoCo."""

    path: Path
    actuators: list
    tree: ET.ElementTree
    comments: list
    spec: object = None
    route: str = "xml"

    @property
    def muscles(self) -> list:
        return [a for a in self.actuators if a.is_muscle]

    @property
    def spellings(self) -> dict:
        """Muscles by spelling: ``{spelling: count}``."""
        out = {}
        for a in self.muscles:
            key = "general, class <name>" if a.spelling.startswith("general, class") else a.spelling
            out[key] = out.get(key, 0) + 1
        return out


# ------------------------------------------------------------------------------- the XML route
def _parse(path: Path, what: str) -> ET.ElementTree:
    try:
        return ET.parse(path, parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True)))
    except FileNotFoundError:
        raise ParameterError(f"{what} {path} not found") from None
    except ET.ParseError as e:
        raise ParameterError(f"{path} is not an MJCF model (XML parse error: {e})") from None


def _expand_includes(root: ET.Element, base: Path, main: Path, seen: tuple) -> None:
    """Replace every ``<include file=...>`` below ``root`` by the included file's top-level
    children (paths relative to the main file's folder ``base``, recursively)."""
    for parent in list(root.iter()):
        for i, child in enumerate(list(parent)):
            if child.tag != "include":
                continue
            f = child.get("file")
            if not f:
                raise ParameterError(f"{main}: an <include> has no file attribute")
            p = (base / f).resolve()
            if p in seen:
                raise ParameterError(f"{main}: <include file='{f}'> includes itself (a cycle through {p})")
            if not p.is_file():
                raise ParameterError(f"{main}: <include file='{f}'> not found at {p} (include paths are "
                                     f"relative to the main model's folder {base})")
            sub = _parse(p, "included file").getroot()
            _expand_includes(sub, base, main, seen + (p,))
            pos = list(parent).index(child)
            parent.remove(child)
            for k, c in enumerate(list(sub)):
                parent.insert(pos + k, c)


def _floats(text: str) -> list:
    try:
        return [float(x) for x in text.split()]
    except ValueError:
        raise ParameterError(f"MJCF: '{text}' is not a list of numbers") from None


def _general_state() -> dict:
    one = np.zeros(_NPRM)
    one[0] = 1.0
    return {"dyntype": "none", "gaintype": "fixed", "biastype": "none", "dynprm": one.copy(),
            "gainprm": one.copy(), "biasprm": np.zeros(_NPRM)}


def _apply(state: dict, el: ET.Element) -> dict:
    """The actuator state after element ``el`` (a shortcut in a default or the actuator section)."""
    s = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in state.items()}
    tag = el.tag
    if tag == "general":
        for k in ("dyntype", "gaintype", "biastype"):
            if el.get(k) is not None:
                s[k] = el.get(k)
        for k in ("dynprm", "gainprm", "biasprm"):
            if el.get(k) is not None:
                v = _floats(el.get(k))[:_NPRM]
                s[k][:len(v)] = v
    elif tag == "muscle":
        if not (s["dyntype"] == s["gaintype"] == s["biastype"] == "muscle"):
            s["dynprm"][:3] = MUSCLE_DYNPRM
            s["gainprm"][:9] = MUSCLE_PRM
            s["biasprm"][:9] = MUSCLE_PRM
        s["dyntype"] = s["gaintype"] = s["biastype"] = "muscle"
        for k, (vec, i, n) in _MUSCLE_ATTRS.items():
            if el.get(k) is None:
                continue
            v = _floats(el.get(k))
            if len(v) != n:
                raise ParameterError(f"MJCF: <muscle {k}='{el.get(k)}'> needs {n} number(s)")
            if vec == "dynprm":
                s["dynprm"][i:i + n] = v
            else:
                s["gainprm"][i:i + n] = v
                s["biasprm"][i:i + n] = v
    elif tag in _ACTUATOR_TAGS:             # another shortcut: not a muscle
        s.update(dyntype="none", gaintype="other", biastype="other")
    return s


def _defaults(root: ET.Element) -> dict:
    """``{class: actuator state}`` of the ``<default>`` tree (``main``: the top level)."""
    out = {}

    def walk(d: ET.Element, parent_state: dict, top: bool):
        name = "main" if top and d.get("class") in (None, "main") else d.get("class")
        state = parent_state
        for c in d:
            if c.tag in _ACTUATOR_TAGS:
                state = _apply(state, c)
        out[name] = state
        for c in d:
            if c.tag == "default":
                walk(c, state, False)

    tops = [d for d in root.findall("default")]
    if not tops:
        out["main"] = _general_state()
    for d in tops:
        walk(d, out.get("main", _general_state()), True)
    out.setdefault("main", _general_state())
    return out


def _comments(path: Path) -> list:
    """The comments of the main file (its credits, usually), outside and inside the root."""
    tree = _parse(path, "model file")
    out = [c.text for c in tree.getroot().iter() if c.tag is ET.Comment]
    text = path.read_text(errors="ignore")
    head = text[:text.find("<mujoco")] if "<mujoco" in text else ""
    while "<!--" in head:
        a, b = head.find("<!--"), head.find("-->")
        if b < 0:
            break
        out.insert(0, head[a + 4:b])
        head = head[b + 3:]
    return [c.strip() for c in out if c and c.strip()]


def read_xml(path) -> MjcfModel:
    """Read an MJCF model without MuJoCo (the rules of the module doc)."""
    path = Path(path).resolve()
    tree = _parse(path, "model file")
    root = tree.getroot()
    if root.tag != "mujoco":
        raise ParameterError(f"{path} is not an MJCF model: its root element is <{root.tag}>, not <mujoco>")
    _expand_includes(root, path.parent, path, (path,))
    classes = _defaults(root)
    acts = []
    for sec in root.iter("actuator"):
        for el in sec:
            if el.tag not in _ACTUATOR_TAGS:
                continue
            cls = el.get("class") or "main"
            if cls not in classes:
                raise ParameterError(f"{path}: actuator '{el.get('name', '')}' names default class '{cls}', which "
                                     f"the model does not define")
            s = _apply(classes[cls], el)
            if s["gaintype"] not in ("muscle", "user"):
                s["gaintype"] = "other"
            spelling = ""
            if s["gaintype"] == "muscle":
                spelling = ("muscle" if el.tag == "muscle" else
                            "general" if el.get("gaintype") == "muscle" else f"general, class {cls}")
            acts.append(MjcfActuator(len(acts), el.get("name", ""), el.tag, cls, s["gaintype"], s["gainprm"],
                                     s["biasprm"], s["dynprm"], spelling, el))
    return MjcfModel(path, acts, tree, _comments(path))


# ----------------------------------------------------------------------------- MuJoCo's route
def read_spec(path) -> MjcfModel:
    """Read an MJCF model with ``mujoco.MjSpec`` (needs ``mujoco``); spellings from the XML."""
    import mujoco
    xml = read_xml(path)
    try:
        spec = mujoco.MjSpec.from_file(str(xml.path))
    except Exception as e:  # noqa: BLE001  (MuJoCo's own message, named)
        raise ParameterError(f"{xml.path}: MuJoCo cannot read the model: {e}") from None
    if len(spec.actuators) != len(xml.actuators):
        raise ParameterError(f"{xml.path}: MuJoCo reads {len(spec.actuators)} actuators, the XML route "
                             f"{len(xml.actuators)}: report this model")
    acts = []
    for a, x in zip(spec.actuators, xml.actuators):
        gt = {mujoco.mjtGain.mjGAIN_MUSCLE: "muscle", mujoco.mjtGain.mjGAIN_USER: "user"}.get(a.gaintype, "other")
        acts.append(MjcfActuator(x.index, a.name, x.tag, a.classname.name if hasattr(a.classname, "name") else
                                 str(a.classname), gt, np.array(a.gainprm[:_NPRM], float),
                                 np.array(a.biasprm[:_NPRM], float), np.array(a.dynprm[:_NPRM], float),
                                 x.spelling if gt == "muscle" else "", x.element))
    return MjcfModel(xml.path, acts, xml.tree, xml.comments, spec, "mjspec")


def read_mjcf(path, route: str = "auto") -> MjcfModel:
    """:func:`read_spec` where ``mujoco`` imports (``route`` "auto" or "mjspec"), else :func:`read_xml`."""
    if route not in ("auto", "mjspec", "xml"):
        raise ParameterError(f"MJCF route {route!r}: rule: 'auto', 'mjspec' or 'xml'")
    if route == "mjspec" or (route == "auto" and have_mujoco()):
        return read_spec(path)
    return read_xml(path)


# --------------------------------------------------------------------------------- writing
def _g(x: float) -> str:
    return f"{x:.10g}"


def _relative_dirs(model: MjcfModel, out_dir: Path) -> dict:
    """The compiler's meshdir / texturedir rewritten relative to ``out_dir`` (where they were
    relative to the source's folder, or absent: then the source's folder itself)."""
    comp = model.tree.getroot().find("compiler")
    src = model.path.parent
    out = {}
    for key in ("meshdir", "texturedir"):
        given = (comp.get(key) if comp is not None else None) or (comp.get("assetdir") if comp is not None else None)
        target = Path(given) if given and Path(given).is_absolute() else (src / (given or "")).resolve()
        out[key] = os.path.relpath(target, out_dir.resolve())
    return out


def write_typed(model: MjcfModel, edits: dict, out_path, credit: str) -> Path:
    """Write ``model`` with ``edits`` (``{actuator index: {"gainprm": ..., "biasprm": ...,
    "gaintype": ...}}``, 10-vectors) as one self-contained file at ``out_path`` (module doc)."""
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    dirs = _relative_dirs(model, out_path.parent)
    header = "\n".join([*model.comments, credit]).replace("--", "- -")
    if model.spec is not None:
        import mujoco
        spec = model.spec
        for i, e in edits.items():
            a = spec.actuators[i]
            if "gaintype" in e:
                a.gaintype = {"user": mujoco.mjtGain.mjGAIN_USER, "muscle": mujoco.mjtGain.mjGAIN_MUSCLE}[e["gaintype"]]
            for k in ("gainprm", "biasprm"):
                if k in e:
                    getattr(a, k)[:_NPRM] = np.asarray(e[k], float)
        root = ET.fromstring(spec.to_xml())         # compiles: asset paths as the source has them
        # MjSpec writes 6 significant digits: the edited vectors again at full precision
        names = {model.actuators[i].name: e for i, e in edits.items() if model.actuators[i].name}
        for sec in root.iter("actuator"):
            for el in sec:
                e = names.get(el.get("name"))
                if e is not None:
                    for k in ("gainprm", "biasprm"):
                        if k in e:
                            el.set(k, " ".join(_g(x) for x in e[k]))
    else:
        tree = copy.deepcopy(model.tree)
        root = tree.getroot()
        by_index = {}
        for a in model.actuators:
            by_index[a.index] = a
        elements = [el for sec in root.iter("actuator") for el in sec if el.tag in _ACTUATOR_TAGS]
        for i, e in edits.items():
            el = elements[i]
            if el.tag == "muscle" and e.get("gaintype", "muscle") == "muscle":
                for k, j in (("force", 2), ("vmax", 6), ("fvmax", 8)):
                    if "gainprm" in e and float(e["gainprm"][j]) != float(by_index[i].gainprm[j]):
                        el.set(k, _g(float(e["gainprm"][j])))
            else:
                if el.tag == "muscle":              # a user gain: spelled as the general actuator it is
                    keep = {k: v for k, v in el.attrib.items() if k not in _MUSCLE_ATTRS}
                    el.tag = "general"
                    el.attrib.clear()
                    el.attrib.update(keep)
                    el.set("dyntype", "muscle")
                    el.set("biastype", "muscle")
                    el.set("dynprm", " ".join(_g(x) for x in by_index[i].dynprm))
                    if "ctrlrange" not in el.attrib:         # the <muscle> shortcut's control range
                        el.set("ctrllimited", "true")
                        el.set("ctrlrange", "0 1")
                if "gaintype" in e:
                    el.set("gaintype", e["gaintype"])
                for k in ("gainprm", "biasprm"):
                    if k in e:
                        el.set(k, " ".join(_g(x) for x in e[k]))
    comp = root.find("compiler")
    if comp is None:
        comp = ET.Element("compiler")
        root.insert(0, comp)
    comp.attrib.pop("assetdir", None)
    comp.set("meshdir", dirs["meshdir"])
    comp.set("texturedir", dirs["texturedir"])
    text = ET.tostring(root, encoding="unicode")
    out_path.write_text(f"<!--\n{header}\n-->\n{text}")
    return out_path
