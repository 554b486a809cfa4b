"""Segmented bundle cross-sections: label image + fibre table + pixel size.

A cross-section is a 2D label image in which every fibre has its own positive
integer id and the background is 0, a CSV table ``fibre_id,fibre_type[,<overrides>]``
(or a co-registered stain image typing the fibres, :mod:`fullfem.mesh.section_stain`)
and the pixel size in um. :func:`load_section` reads (the formats of
:mod:`fullfem.mesh.section_io`), cleans (specks, border fibres, holes, the gaps between
fibres: :mod:`fullfem.mesh.section_clean`) and validates them and returns a
:class:`Section`; every violated rule raises :class:`SectionError` naming the fibre id,
pixel or column at fault. The background inside the bundle is extracellular matrix
(``Section.ecm``, ``gaps = "ecm"``) or goes to the nearest fibre (``gaps = "close"``).

Image coordinates: x = (column + 0.5) * pixel, y = (n_rows - row - 0.5) * pixel,
i.e. the origin is the bottom-left corner of the image and y points up, so a
plot with y up looks like the picture.

The table may hold comment lines starting with ``#``; one of the form
``# pixel_size_um = 0.5`` supplies the pixel size when none is passed.
Override columns are :class:`surrogate.params.FibreParams` field names
(``P0_kPa``, ``rmax_per_s``, ...); an empty cell keeps the type's value.

Examples
--------
>>> import io, numpy as np
>>> labels = np.array([[1, 1, 2],
...                    [1, 2, 2]])
>>> table = io.StringIO("fibre_id,fibre_type,P0_kPa\\n1,fast,\\n2,slow,120\\n")
>>> s = load_section(labels, table, pixel_size_um=2.0)
>>> s.fibre_types[2], s.fibre_params[2].P0_kPa, s.area_um2[1]
('slow', 120.0, 12.0)
>>> s.centroid_um[1]
(1.6666666666666667, 2.3333333333333335)
"""
from __future__ import annotations

import csv
import dataclasses
import functools
import io
import math
import re
import zlib
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np
from scipy import ndimage

from surrogate.params import (DATA_DIR, FibreParams, ParameterError, ParameterSet,
                              load_parameter_set)

SYNTHETIC_LABELS_FILE = DATA_DIR / "synthetic_section_labels.png"
SYNTHETIC_TABLE_FILE = DATA_DIR / "synthetic_section_fibres.csv"

#: Columns of the fibre table that may override a type's parameters.
OVERRIDE_COLUMNS = tuple(f.name for f in dataclasses.fields(FibreParams) if f.name != "name")

#: what a section image holds: fibre labels, or binary lines on the fibre boundaries
IMAGE_KINDS = ("labels", "boundaries")
#: how the background between fibres is treated (:func:`load_section`)
GAP_MODES = ("ecm", "close")
#: what happens to fibres cut by the image border
BORDER_FIBRE_MODES = ("drop", "keep")
#: default widest gap bridged into the bundle, um (segmentation lines are 1-3 px of ~1 um)
DEFAULT_GAP_WIDTH_UM = 4.0
#: fibre-table columns that are information only (written by :func:`write_fibre_table`), ignored on reading
INFO_COLUMNS = ("stain_mean", "area_um2")

_PIXEL_COMMENT = re.compile(r"^#\s*pixel_size_um\s*[=:]\s*(\S+)")


class SectionError(ValueError):
    """A cross-section (image, fibre table or pixel size) is invalid."""


@dataclass(frozen=True)
class Section:
    """A validated bundle cross-section.

    Attributes
    ----------
    labels : (rows, cols) int32, read-only; 0 background, fibre ids > 0 (image orientation)
    pixel_size_um : edge of one square pixel, um
    fibre_ids : sorted int64 array of the fibre ids
    fibre_types : fibre id -> type name (e.g. 'fast', 'slow')
    fibre_params : fibre id -> FibreParams (type parameters with the table's overrides)
    area_um2 : fibre id -> area, um^2 (pixel count * pixel area)
    centroid_um : fibre id -> (x, y) centroid, um (see module docstring for the axes)
    source : where the section came from (for messages)
    ecm : (rows, cols) bool, read-only, the labels' shape: extracellular-matrix pixels (the
        background inside the bundle, ``gaps = "ecm"``); all False for bonded fibres
    gaps : how the gaps between fibres were treated: 'ecm' (matrix-only ECM) or 'close'
    report : one dict per dropped or changed fibre (keys
        :data:`fullfem.mesh.section_clean.REPORT_COLUMNS`; the pipeline writes them as
        ``section_report.csv``)
    stain_mean : fibre id -> mean stain intensity when typed from a stain, else None
    stain_threshold : the intensity threshold of the stain typing, else None
    """

    labels: np.ndarray
    pixel_size_um: float
    fibre_ids: np.ndarray
    fibre_types: Mapping[int, str]
    fibre_params: Mapping[int, FibreParams]
    area_um2: Mapping[int, float]
    centroid_um: Mapping[int, tuple]
    source: str = ""
    ecm: np.ndarray | None = None
    gaps: str = "ecm"
    report: tuple = ()
    stain_mean: Mapping[int, float] | None = None
    stain_threshold: float | None = None

    def __post_init__(self):
        ecm = np.zeros(self.labels.shape, bool) if self.ecm is None else np.asarray(self.ecm, bool)
        if ecm.shape != self.labels.shape:
            raise SectionError(f"ecm mask shape {ecm.shape} differs from the labels' {self.labels.shape}")
        if (ecm & (self.labels > 0)).any():
            raise SectionError("ecm mask overlaps fibre pixels")
        ecm.setflags(write=False)
        object.__setattr__(self, "ecm", ecm)

    @property
    def n_fibres(self) -> int:
        return len(self.fibre_ids)

    @property
    def types(self) -> tuple:
        """Sorted distinct type names; :meth:`type_index` indexes into it."""
        return tuple(sorted(set(self.fibre_types.values())))

    def type_index(self, fibre_id: int) -> int:
        """Index of the fibre's type in :attr:`types`."""
        return self.types.index(self.fibre_types[int(fibre_id)])

    @property
    def total_area_um2(self) -> float:
        """Area of the fibres, um^2 (without the ECM)."""
        return float(sum(self.area_um2.values()))

    @property
    def ecm_area_um2(self) -> float:
        """Area of the extracellular matrix between the fibres, um^2."""
        return float(self.ecm.sum()) * self.pixel_size_um ** 2

    @property
    def bundle_area_um2(self) -> float:
        """Area of the bundle, fibres and ECM, um^2."""
        return self.total_area_um2 + self.ecm_area_um2

    @property
    def ecm_area_fraction(self) -> float:
        """ECM area / bundle area (0 for bonded fibres)."""
        return self.ecm_area_um2 / self.bundle_area_um2

    def area_by_type_um2(self) -> dict:
        """Total area of each fibre type, um^2."""
        out = {t: 0.0 for t in self.types}
        for fid, a in self.area_um2.items():
            out[self.fibre_types[fid]] += a
        return out

    def ids_of_type(self, fibre_type: str) -> np.ndarray:
        return np.array([f for f in self.fibre_ids if self.fibre_types[int(f)] == fibre_type], dtype=np.int64)

    def contacts(self) -> np.ndarray:
        """(k, 2) sorted pairs of fibre ids that share a pixel edge (bonded interfaces)."""
        return fibre_contacts(self.labels)


# ---------------------------------------------------------------------------- reading

def read_label_image(image, kind: str = "labels") -> np.ndarray:
    """Read a label image (PNG/TIFF/.npy path or an array) as a 2D int64 array.

    PNG and other Pillow formats are read with Pillow (8- and 16-bit grey,
    32-bit integer, palette indices; without Pillow, grey 8/16-bit PNGs are read
    by :mod:`fullfem.mesh._png`); ``.tif``/``.tiff`` (8/16/32 bit) with tifffile;
    ``.npy`` with :func:`numpy.load`, a Cellpose ``*_seg.npy`` (a pickled dict) by its
    ``masks`` without running code from the file (:func:`fullfem.mesh.section_io.read_cellpose_seg`).
    Float images are accepted only if every value is a whole number. ``kind = "boundaries"``
    reads a binary boundary image and labels the regions between its lines
    (:func:`fullfem.mesh.section_io.labels_from_boundaries`).

    Examples
    --------
    >>> read_label_image(np.array([[0., 3.], [3., 3.]])).tolist()
    [[0, 3], [3, 3]]
    """
    return read_section_image(image, kind)[0]


def read_section_image(image, kind: str = "labels") -> tuple[np.ndarray, float | None]:
    """:func:`read_label_image` and the pixel size in um from TIFF resolution tags (or None)."""
    from fullfem.mesh.section_io import SegmentationReadError, labels_from_boundaries
    if kind not in IMAGE_KINDS:
        raise SectionError(f"image kind {kind!r}: choose one of {list(IMAGE_KINDS)}")
    where, px = "image array", None
    if isinstance(image, (str, Path)):
        where = str(image)
        arr, px = read_image_file(image, "label image")
    else:
        arr = np.asarray(image)
    if kind == "boundaries":
        try:
            arr = labels_from_boundaries(arr)
        except SegmentationReadError as e:
            raise SectionError(f"{where}: {e}") from None
    return _integer_labels(arr, where), px


def read_image_file(path, what: str = "label image") -> tuple[np.ndarray, float | None]:
    """A single-channel image file as an array and its pixel size in um from TIFF resolution
    tags (None otherwise): ``.npy`` (a Cellpose ``*_seg.npy`` by its masks, read safely),
    ``.tif``/``.tiff`` by tifffile, other formats by Pillow."""
    from fullfem.mesh.section_io import SegmentationReadError, read_cellpose_seg, read_tiff
    path = Path(path)
    if not path.is_file():
        raise SectionError(f"{what} not found: {path}")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            return read_cellpose_seg(path), None
        if suffix in (".tif", ".tiff"):
            return read_tiff(path)
    except SegmentationReadError as e:
        raise SectionError(str(e)) from None
    return _read_with_pillow(path, what), None


def _read_with_pillow(path: Path, what: str = "label image") -> np.ndarray:
    try:
        from PIL import Image, UnidentifiedImageError
    except ImportError:
        return _read_without_pillow(path)
    try:
        with Image.open(path) as im:
            if im.mode not in ("1", "L", "P", "I", "I;16", "I;16B", "I;16L", "F"):
                raise SectionError(f"{path}: image mode {im.mode!r} is not a single-channel {what}"
                                   " (save it as an 8/16-bit grey PNG, TIFF or .npy)")
            return np.array(im)
    except UnidentifiedImageError:
        raise SectionError(f"{path}: not a readable image") from None


def _read_without_pillow(path: Path) -> np.ndarray:
    """Grey 8/16-bit PNGs are read by :mod:`fullfem.mesh._png`; other formats need Pillow."""
    from fullfem.mesh._png import read_png_gray
    if path.suffix.lower() != ".png":
        raise SectionError(f"{path}: reading {path.suffix or 'this'} images needs Pillow (pip install pillow)")
    try:
        return read_png_gray(path)
    except (ValueError, zlib.error) as e:
        raise SectionError(f"{path}: {e}") from None


def _integer_labels(arr: np.ndarray, where: str) -> np.ndarray:
    if arr.ndim != 2:
        raise SectionError(f"{where}: label image must be 2D, got shape {arr.shape}")
    if arr.size == 0:
        raise SectionError(f"{where}: label image is empty (shape {arr.shape})")
    kind = arr.dtype.kind
    if kind == "b":
        arr = arr.astype(np.int64)
    elif kind == "f":
        bad = ~np.isfinite(arr) | (arr != np.round(arr))
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise SectionError(f"{where}: non-integer label image: pixel (row {r}, col {c}) = {float(arr[r, c])!r};"
                               " labels must be whole numbers")
    elif kind not in "iu":
        raise SectionError(f"{where}: non-integer label image (dtype {arr.dtype})")
    if kind == "u" and arr.dtype.itemsize == 8 and arr.max() > np.iinfo(np.int64).max:
        raise SectionError(f"{where}: label {arr.max()} is too large")
    arr = arr.astype(np.int64)
    if arr.min() < 0:
        r, c = np.argwhere(arr < 0)[0]
        raise SectionError(f"{where}: negative label {arr[r, c]} at pixel (row {r}, col {c});"
                           " background must be 0 and fibres positive")
    return arr


def read_fibre_table(table_csv) -> tuple[dict, float | None]:
    """Read a fibre table ``fibre_id,fibre_type[,<FibreParams overrides>...]``.

    Parameters
    ----------
    table_csv : path, or a text file object

    Returns
    -------
    rows : fibre id -> (type name, {override name: value})
    pixel_size_um : from a ``# pixel_size_um = ...`` comment line, else None

    Examples
    --------
    >>> rows, px = read_fibre_table(io.StringIO("# pixel_size_um = 0.5\\nfibre_id,fibre_type\\n4,slow\\n"))
    >>> rows, px
    ({4: ('slow', {})}, 0.5)
    """
    if isinstance(table_csv, (str, Path)):
        path = Path(table_csv)
        where = str(path)
        if not path.is_file():
            raise SectionError(f"fibre table not found: {path}")
        text = path.read_text()
    else:
        where = getattr(table_csv, "name", "fibre table")
        text = table_csv.read()
    pixel = None
    lines = []
    for line in io.StringIO(text):
        stripped = line.strip()
        if stripped.startswith("#"):
            m = _PIXEL_COMMENT.match(stripped)
            if m:
                try:
                    pixel = float(m.group(1))
                except ValueError:
                    raise SectionError(f"{where}: pixel_size_um comment value {m.group(1)!r} is not a number") from None
        elif stripped:
            lines.append(line)
    reader = csv.reader(lines)
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise SectionError(f"{where}: fibre table has no header line") from None
    for col in ("fibre_id", "fibre_type"):
        if col not in header:
            raise SectionError(f"{where}: fibre table lacks column '{col}' (header: {header})")
    if len(set(header)) != len(header):
        raise SectionError(f"{where}: duplicate column(s) in header {header}")
    overrides = [h for h in header if h not in ("fibre_id", "fibre_type") + INFO_COLUMNS]
    unknown = [h for h in overrides if h not in OVERRIDE_COLUMNS]
    if unknown:
        raise SectionError(f"{where}: unknown override column(s) {unknown}; allowed: {list(OVERRIDE_COLUMNS)}")
    rows = {}
    for n, rec in enumerate(reader, start=2):
        rec = [v.strip() for v in rec]
        if len(rec) != len(header):
            raise SectionError(f"{where}: data row {n - 1} has {len(rec)} fields, header has {len(header)}")
        d = dict(zip(header, rec))
        try:
            fid = int(d["fibre_id"])
        except ValueError:
            raise SectionError(f"{where}: fibre_id {d['fibre_id']!r} is not an integer") from None
        if fid <= 0:
            raise SectionError(f"{where}: fibre_id {fid} must be positive (0 is the background)")
        if fid in rows:
            raise SectionError(f"{where}: fibre {fid} is listed twice")
        if not d["fibre_type"]:
            raise SectionError(f"{where}: fibre {fid} has an empty fibre_type")
        ov = {}
        for name in overrides:
            if d[name] == "":
                continue
            try:
                ov[name] = float(d[name])
            except ValueError:
                raise SectionError(f"{where}: fibre {fid}: {name} = {d[name]!r} is not a number") from None
        rows[fid] = (d["fibre_type"], ov)
    if not rows:
        raise SectionError(f"{where}: fibre table has no fibres")
    return rows, pixel


# ---------------------------------------------------------------------------- geometry checks

def fibre_contacts(labels: np.ndarray) -> np.ndarray:
    """(k, 2) sorted unique pairs of distinct fibre ids that are 4-neighbours.

    Examples
    --------
    >>> fibre_contacts(np.array([[1, 2, 0, 3], [1, 1, 3, 3]])).tolist()
    [[1, 2], [1, 3]]
    """
    lab = np.asarray(labels)
    pairs = []
    for a, b in ((lab[:, :-1], lab[:, 1:]), (lab[:-1, :], lab[1:, :])):
        m = (a != b) & (a > 0) & (b > 0)
        pairs.append(np.column_stack([np.minimum(a[m], b[m]), np.maximum(a[m], b[m])]))
    p = np.vstack(pairs)
    return np.unique(p, axis=0) if len(p) else p.reshape(0, 2)


def check_fibre_geometry(labels: np.ndarray, what: str = "image", ecm: np.ndarray | None = None,
                         advice: str = "") -> None:
    """Raise :class:`SectionError` unless every fibre is one 4-connected piece and the bundle
    is one 4-connected body: the fibres bonded (each touching another) when there is no ECM,
    the fibres and the ECM pixels ``ecm`` together otherwise. ``advice`` ends the message
    of a bundle in several bodies."""
    ids = np.unique(labels)
    ids = ids[ids > 0]
    if len(ids) == 0:
        raise SectionError(f"{what}: all background (no fibre label > 0)")
    objects = ndimage.find_objects(labels)
    for fid in ids:
        sl = objects[fid - 1]
        mask = labels[sl] == fid
        comp, n = ndimage.label(mask)
        if n > 1:
            sizes = np.bincount(comp.ravel())[1:]
            k = int(np.argsort(sizes)[0]) + 1
            r, c = np.argwhere(comp == k)[0]
            raise SectionError(
                f"{what}: fibre {fid} is in {n} disconnected pieces (4-connectivity) of {sorted(sizes.tolist())}"
                f" pixels; a smaller piece is at pixel (row {r + sl[0].start}, col {c + sl[1].start})")
    has_ecm = ecm is not None and ecm.any()
    if len(ids) > 1 and not has_ecm:
        touching = np.unique(fibre_contacts(labels))
        lonely = np.setdiff1d(ids, touching)
        if len(lonely):
            raise SectionError(f"{what}: fibre(s) {lonely.tolist()} touch no other fibre"
                               " (fibres must be bonded into one body, 4-connectivity)" + advice)
    body, n = ndimage.label((labels > 0) | ecm if has_ecm else labels > 0)
    if n > 1:
        groups = [np.unique(labels[(body == k) & (labels > 0)]).tolist() for k in range(1, n + 1)]
        part = "fibres and ECM" if has_ecm else "fibres"
        raise SectionError(f"{what}: the {part} form {n} disconnected bodies (4-connectivity): {groups}" + advice)


# ---------------------------------------------------------------------------- loading

def load_section(image, table_csv=None, pixel_size_um: float | None = None,
                 params: ParameterSet | None = None, *, image_kind: str = "labels", gaps: str = "ecm",
                 gap_width_um: float = DEFAULT_GAP_WIDTH_UM, border_fibres: str = "keep",
                 min_fibre_area_um2: float = 0.0, stain=None, stain_threshold: float | None = None,
                 stain_types: tuple = ("slow", "fast")) -> Section:
    """Read, clean and validate a cross-section.

    Parameters
    ----------
    image : label image path (PNG, TIFF, .npy, Cellpose ``*_seg.npy``) or 2D integer array
    table_csv : fibre table path or text file object; None to type the fibres from ``stain``
        (a table given wins over a stain)
    pixel_size_um : pixel edge in um; default the table's ``# pixel_size_um`` comment, then
        the TIFF resolution tags
    params : parameter set giving each type's FibreParams (default: shipped file)
    image_kind : 'labels' (fibre ids, background 0) or 'boundaries' (binary lines between fibres)
    gaps : 'ecm' (the background inside the bundle is extracellular matrix, meshed matrix-only)
        or 'close' (it goes to the nearest fibre: bonded fibres, as in the source)
    gap_width_um : widest gap bridged into the bundle (:func:`fullfem.mesh.section_clean.bundle_mask`)
    border_fibres : 'keep' or 'drop' the fibres cut by the image border (the pipeline drops them)
    min_fibre_area_um2 : fibre pieces below this area (specks) are removed (0: none)
    stain : co-registered intensity image (path or array of the labels' shape) typing the
        fibres when no table is given (:func:`fullfem.mesh.section_stain.stain_types`)
    stain_threshold : intensity threshold of the typing (None: Otsu's)
    stain_types : (type of the stained, bright fibres, type of the others), e.g. MHC I: slow

    Returns
    -------
    Section (with :attr:`Section.report` rows for every dropped or changed fibre)

    Raises
    ------
    SectionError
        for a bad pixel size, a non-integer, empty or all-background image, no fibre left
        after dropping border fibres and specks, a fibre id in the image without a table row
        or a table id not in the image, a type without parameters, unknown override columns
        or invalid override values, a fibre in disconnected pieces, a bundle of several
        bodies (bonded: a fibre touching no other fibre), a bad stain image or typing.
    """
    from fullfem.mesh import section_clean as clean
    for name, value, allowed in (("gaps", gaps, GAP_MODES), ("border_fibres", border_fibres, BORDER_FIBRE_MODES)):
        if value not in allowed:
            raise SectionError(f"{name} = {value!r}: choose one of {list(allowed)}")
    raw, px_tags = read_section_image(image, image_kind)
    src = str(image) if isinstance(image, (str, Path)) else "image array"
    rows, px_table = (read_fibre_table(table_csv) if table_csv is not None else ({}, None))
    px = _pixel_size(pixel_size_um, px_table, px_tags)
    for name, v in (("gap_width_um", gap_width_um), ("min_fibre_area_um2", min_fibre_area_um2)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise SectionError(f"{name} = {v!r} must be a finite number >= 0")
    if params is None:
        params = load_parameter_set()

    ids_raw = np.unique(raw)
    ids_raw = ids_raw[ids_raw > 0]
    if len(ids_raw) == 0:
        raise SectionError(f"{src}: all background (no fibre label > 0), shape {raw.shape}")
    if rows:
        not_in_image = sorted(set(rows) - set(ids_raw.tolist()))
        if not_in_image:
            raise SectionError(f"fibre table: fibre id(s) {not_in_image} do not occur in the image {src}")

    # cleaning: specks, border fibres, holes, then the bundle and its ECM
    labels, report = clean.remove_specks(raw, px, float(min_fibre_area_um2))
    if border_fibres == "drop":
        labels, dropped = clean.drop_border_fibres(labels, px)
        report += dropped
    if not labels.any():
        n_border = sum(r["reason"] == "cut by the image border" for r in report)
        raise SectionError(f"{src}: no interior fibre left after dropping {n_border} fibre(s) cut by the image"
                           f" border and {len(report) - n_border} speck(s) below {min_fibre_area_um2:g} um^2"
                           " (keep border fibres, or give a larger image)")
    labels, filled = clean.fill_fibre_holes(labels, px)
    report += filled
    ecm = clean.bundle_mask(labels, px, float(gap_width_um)) & (labels == 0)
    if gaps == "close":
        labels, closed = clean.close_gaps(labels, ecm, px)
        report += closed
        ecm = np.zeros_like(ecm)
    ids = np.unique(labels)
    ids = ids[ids > 0]

    stain_mean = thr = None
    if not rows:
        if stain is None:
            raise SectionError(f"{src}: no fibre table and no stain image: give a table"
                               " (fibre_id,fibre_type) or a stain image to type the fibres")
        from fullfem.mesh.section_stain import read_stain_image, stain_types as type_by_stain
        types, stain_mean, thr = type_by_stain(labels, read_stain_image(stain, labels.shape), stain_threshold,
                                               *stain_types)
        rows = {f: (t, {}) for f, t in types.items()}
    no_row = np.setdiff1d(ids, list(rows)).tolist()
    if no_row:
        raise SectionError(f"{src}: fibre id(s) {no_row} in the image have no row (type) in the fibre table")

    fibre_params = {}
    for fid in ids.tolist():
        ftype, ov = rows[fid]
        try:
            base = params[ftype]
        except ParameterError as e:
            raise SectionError(f"fibre {fid}: type '{ftype}' has no parameters ({e})") from None
        try:
            fibre_params[fid] = base.replace(**ov) if ov else base
        except ParameterError as e:
            raise SectionError(f"fibre {fid}: invalid parameter override: {e}") from None

    advice = (f"; gaps up to gap_width_um = {gap_width_um:g} um are bridged into the bundle, a larger width"
              " joins farther fibres")
    check_fibre_geometry(labels, src, ecm, advice)

    # The ids are validated: compact int32 labels, areas and centroids by bincount.
    lab = labels.astype(np.int32)
    lab.setflags(write=False)
    n_rows, n_cols = lab.shape
    counts = np.bincount(lab.ravel())
    rr, cc = np.indices(lab.shape)
    sx = np.bincount(lab.ravel(), weights=cc.ravel() + 0.5)
    sy = np.bincount(lab.ravel(), weights=n_rows - rr.ravel() - 0.5)
    area = {fid: float(counts[fid]) * px * px for fid in ids.tolist()}
    cen = {fid: (float(sx[fid] / counts[fid] * px), float(sy[fid] / counts[fid] * px)) for fid in ids.tolist()}
    return Section(labels=lab, pixel_size_um=px, fibre_ids=ids.astype(np.int64),
                   fibre_types=MappingProxyType({f: rows[f][0] for f in ids.tolist()}),
                   fibre_params=MappingProxyType(fibre_params),
                   area_um2=MappingProxyType(area), centroid_um=MappingProxyType(cen), source=src,
                   ecm=ecm, gaps=gaps, report=clean.merge_report_rows(report),
                   stain_mean=None if stain_mean is None else MappingProxyType(stain_mean),
                   stain_threshold=thr)


def _pixel_size(explicit, from_table, from_tags) -> float:
    """The pixel edge, um: the explicit value, else the table's comment, else the TIFF tags."""
    px = next((v for v in (explicit, from_table, from_tags) if v is not None), None)
    if px is None:
        raise SectionError("no pixel size: pass pixel_size_um, add '# pixel_size_um = ...' to the table,"
                           " or give a TIFF with resolution tags")
    try:
        px_f = float(px)
    except (TypeError, ValueError):
        raise SectionError(f"pixel_size_um = {px!r} is not a number") from None
    if not (math.isfinite(px_f) and px_f > 0):
        raise SectionError(f"pixel_size_um = {px!r} must be a finite number > 0")
    return px_f


def load_synthetic_section(params: ParameterSet | None = None) -> Section:
    """The shipped synthetic 19-fibre section (``data/synthetic_section_*``, made by
    ``data/make_synthetic_section.py``): 9 fast and 10 slow fibres, 0.5 um pixels.

    Examples
    --------
    >>> s = load_synthetic_section()
    >>> s.n_fibres, len(s.ids_of_type("fast")), len(s.ids_of_type("slow"))
    (19, 9, 10)
    """
    return load_section(SYNTHETIC_LABELS_FILE, SYNTHETIC_TABLE_FILE, None, params)


@functools.lru_cache(maxsize=32)
def _synthetic_labels(pixel_size_um, seed, counts, areas, arrangement):
    """make_synthetic_labels, memoised (seconds per call; a sweep asks for the same section at
    every point of a temperature or activation axis, and every FE case of a point)."""
    from .synthetic_section import make_synthetic_labels
    return make_synthetic_labels(pixel_size_um, seed, n_fibres=dict(counts), target_area_um2=dict(areas),
                                 arrangement=arrangement)


def synthetic_section(slow_area_fraction: float | None = None, arrangement: str = "intermingled",
                      seed: int | None = None, pixel_size_um: float = 1.0, area_scale: dict | None = None,
                      params: ParameterSet | None = None, n_fibres: int = 19) -> Section:
    """A seeded synthetic section of any composition (studies of docs/guide/studies.md), of 19 fibres
    or ``n_fibres`` (a centred hexagonal number: 7, 19, 37, 61, 91, 127, 169, ...).

    ``slow_area_fraction`` (default the source bundle's 51.9 %) sets the per-type areas and fibre counts
    (:func:`fullfem.mesh.synthetic_section.composition`), ``arrangement`` 'intermingled' or
    'clustered', ``area_scale`` shrinks one type (atrophy, e.g. ``{"fast": 0.7}``). Built in
    memory (no files); the shipped section is :func:`load_synthetic_section`.

    Examples
    --------
    >>> s = synthetic_section(0.25, "clustered", pixel_size_um=2.0)
    >>> len(s.ids_of_type("fast")), len(s.ids_of_type("slow")), round(s.area_by_type_um2()["slow"] / s.total_area_um2, 2)
    (14, 5, 0.25)
    """
    from .synthetic_section import DEFAULT_SEED, TARGET_AREA_UM2, composition
    if slow_area_fraction is None:
        slow_area_fraction = TARGET_AREA_UM2["slow"] / sum(TARGET_AREA_UM2.values())
    counts, areas = composition(slow_area_fraction, area_scale, n_fibres)
    labels, types = _synthetic_labels(float(pixel_size_um), int(DEFAULT_SEED if seed is None else seed),
                                      tuple(sorted(counts.items())), tuple(sorted(areas.items())), arrangement)
    labels, types = labels.copy(), dict(types)
    table = io.StringIO("fibre_id,fibre_type\n" + "".join(f"{i},{t}\n" for i, t in sorted(types.items())))
    sec = load_section(labels, table, pixel_size_um, params)
    return dataclasses.replace(sec, source=f"synthetic section: slow area fraction {slow_area_fraction:g}, "
                                           f"{arrangement}, seed {seed or DEFAULT_SEED}"
                                           + (f", area scale {area_scale}" if area_scale else "")
                                           + (f", {n_fibres} fibres" if n_fibres != 19 else ""))
