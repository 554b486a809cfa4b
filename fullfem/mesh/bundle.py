"""Pixel-based hexahedral meshes of a fibre bundle (docs/theory.md section 4).

The label image of a :class:`fullfem.mesh.section.Section` is coarsened to a mesh
pixel size by majority vote (each mesh pixel takes the label covering most of
it; ties go to a fibre rather than the background, then to the lower id), each
mesh pixel of a fibre becomes a quad and the quads are extruded along z. Quads
of neighbouring fibres share their corner nodes, so the mesh is conforming at
the fibre interfaces (perfect bonding). The extracellular matrix of a section
(``Section.ecm``, ``gaps = "ecm"``) votes as one more region: its mesh pixels
become matrix-only elements with ``fibre_id`` :data:`ECM_ID` (0) and
``fibre_type`` -1, conforming with the fibres around them; ECM lines thinner than
the mesh pixel lose the vote, and the fibres on both sides are then bonded. Every
fibre must survive the coarsening as one 4-connected piece and the bundle (fibres
and ECM) as one body; otherwise :class:`MeshResolutionError` names the fibre or
the bodies and suggests a finer mesh pixel.

Coordinates follow the section: x right, y up, origin at the bottom-left corner
of the image, z along the fibres from 0 to ``length_um``.

Examples
--------
>>> import io, numpy as np
>>> from fullfem.mesh.section import load_section
>>> s = load_section(np.array([[1, 1, 2, 2]] * 2), io.StringIO("fibre_id,fibre_type\\n1,fast\\n2,slow\\n"), 1.0)
>>> m = bundle_mesh(s, mesh_pixel_um=1.0, n_axial=2, length_um=10.0)
>>> m.hexes.shape, m.nodes_um.shape, m.fibre_id[:4].tolist(), m.type_names
((16, 8), (45, 3), [1, 1, 2, 2], ('fast', 'slow'))
"""
from __future__ import annotations

import numpy as np

from fullfem.mesh.extrude import extrude
from fullfem.mesh.hexmesh import Mesh
from fullfem.mesh.section import Section, SectionError, check_fibre_geometry

#: Named resolutions of :func:`bundle_mesh` (keyword arguments). Counts for the
#: shipped synthetic section (:func:`fullfem.mesh.section.load_synthetic_section`):
#: coarse 2,128 hexes / 2,736 nodes (uniform layers, a smoke-test mesh); medium 8,240 / 9,639;
#: source 24,500 / 27,347 (source: 24,495 elements, 25,064 nodes; a pixel mesh has
#: relatively more boundary nodes than the source's free hex/wedge mesh);
#: fine 66,240 / 71,709 (finer than the source, for mesh-convergence studies:
#: ``benchmarks/mesh_convergence.py``). medium / source / fine refine in-plane and along the
#: axis by about 1.4 each, with the layers graded towards the clamped ends (thickest /
#: thinnest 32; source: 1.9 um end layers, 60 um in the middle), which the clamps' boundary
#: layers need. The pixel grids are not nested, so the staircase fibre areas change slightly
#: (and not monotonically) between presets.
BUNDLE_PRESETS = {
    "coarse": dict(mesh_pixel_um=10.0, n_axial=8),
    "medium": dict(mesh_pixel_um=8.0, n_axial=20, axial_grading=32.0),
    "source": dict(mesh_pixel_um=5.5, n_axial=28, axial_grading=32.0),
    "fine": dict(mesh_pixel_um=4.0, n_axial=40, axial_grading=32.0),
}


#: ``fibre_id`` of the ECM elements (the background outside the bundle is not meshed)
ECM_ID = 0


class MeshResolutionError(SectionError):
    """A mesh pixel size loses, splits or disconnects a fibre."""


class BundleMesh(Mesh):
    """A :class:`fullfem.mesh.hexmesh.Mesh` of a bundle (cell data ``fibre_id``,
    ``fibre_type``) with what the section and the mesh generator know about it.

    Attributes
    ----------
    nodes_um : (n, 3) float64 node coordinates, um (the same array as ``nodes``)
    hexes : (m, 8) int64 VTK_HEXAHEDRON connectivity (positive Jacobian)
    fibre_id : (m,) int64 fibre id of each element (``cell_data["fibre_id"]``; :data:`ECM_ID` for ECM)
    fibre_type : (m,) int64 index of each element's type in ``type_names`` (``cell_data["fibre_type"]``;
        -1 for ECM)
    type_names : sorted type names of the section
    face_z0, face_zL : int64 ids of the nodes on the end faces z = 0 and z = length
    fibre_ids : (f,) sorted fibre ids
    fibre_area_um2 : (f,) mesh cross-section area of each fibre (aligned with ``fibre_ids``)
    mesh_pixel_um : in-plane element edge, um
    length_um : bundle length, um
    n_axial : element layers along z (layer l holds elements l q ... (l+1) q - 1)
    mesh_labels : (rows, cols) coarsened label image, row 0 at the top (like the section);
        fibre ids, 0 outside, -1 ECM
    axial_grading : thickest / thinnest layer (1: uniform; :func:`fullfem.mesh.extrude.axial_layers`)
    ecm_area_um2 : mesh cross-section area of the ECM, um^2 (0 without ECM): the ECM elements'
        and, with mixture elements, the ECM part of every element
    fibre_fraction : (m,) the fibre part of every element's volume (1 for a fibre element of a
        section without ECM, 0 for a pure ECM element; mixture elements between)
    mixture_fibre_id : (m,) the fibre whose material an element's fibre part is (its
        ``fibre_id`` for a fibre element; for an ECM element with a fibre part the fibre with most
        pixels in it; 0 where it has none)
    """

    def __init__(self, nodes_um, hexes, *, fibre_id, fibre_type, type_names, face_z0, face_zL, fibre_ids,
                 fibre_area_um2, mesh_pixel_um, length_um, n_axial, mesh_labels, axial_grading=1.0,
                 ecm_area_um2=0.0, fibre_fraction=None, mixture_fibre_id=None):
        super().__init__(nodes_um, hexes, fibre_id=fibre_id, fibre_type=fibre_type)
        fid = np.asarray(fibre_id, np.int64)
        self.fibre_fraction = (fid != ECM_ID).astype(float) if fibre_fraction is None else \
            np.asarray(fibre_fraction, float)
        self.mixture_fibre_id = fid.copy() if mixture_fibre_id is None else np.asarray(mixture_fibre_id, np.int64)
        self.type_names = tuple(type_names)
        self.face_z0 = np.asarray(face_z0, dtype=np.int64)
        self.face_zL = np.asarray(face_zL, dtype=np.int64)
        self.fibre_ids = np.asarray(fibre_ids)
        self.fibre_area_um2 = np.asarray(fibre_area_um2)
        self.mesh_pixel_um = float(mesh_pixel_um)
        self.length_um = float(length_um)
        self.n_axial = int(n_axial)
        self.mesh_labels = mesh_labels
        self.axial_grading = float(axial_grading)
        self.ecm_area_um2 = float(ecm_area_um2)

    @property
    def nodes_um(self) -> np.ndarray:
        return self.nodes

    @property
    def fibre_id(self) -> np.ndarray:
        return self.cell_data["fibre_id"]

    @property
    def fibre_type(self) -> np.ndarray:
        return self.cell_data["fibre_type"]

    def to_mesh(self) -> Mesh:
        """A plain :class:`fullfem.mesh.hexmesh.Mesh` with ``fibre_id`` and ``fibre_type`` cell data."""
        return Mesh(self.nodes, self.hexes, fibre_id=self.fibre_id, fibre_type=self.fibre_type)

    @property
    def ecm_elements(self) -> np.ndarray:
        """(m,) bool: the ECM elements (``fibre_id`` :data:`ECM_ID`; matrix only unless a mixture
        element's ``fibre_fraction`` gives them a fibre part)."""
        return self.fibre_id == ECM_ID

    @property
    def has_mixture(self) -> bool:
        """Whether some element holds both a fibre part and ECM."""
        return bool(((self.fibre_fraction > 0) & (self.fibre_fraction < 1)).any())

    @property
    def area_um2(self) -> float:
        """Mesh cross-section area of the bundle (fibres and ECM), um^2."""
        return float(self.fibre_area_um2.sum()) + self.ecm_area_um2

    @property
    def ecm_area_fraction(self) -> float:
        """Mesh ECM area / bundle area."""
        return self.ecm_area_um2 / self.area_um2

    def area_by_type_um2(self) -> dict:
        """Mesh cross-section area of each fibre type, um^2 (without the ECM)."""
        q = len(self.hexes) // self.n_axial
        fibre = self.fibre_id[:q] != ECM_ID
        type_of = dict(zip(self.fibre_id[:q][fibre].tolist(), self.fibre_type[:q][fibre].tolist()))
        out = {t: 0.0 for t in self.type_names}
        for fid, a in zip(self.fibre_ids.tolist(), self.fibre_area_um2.tolist()):
            out[self.type_names[type_of[fid]]] += a
        return out


def _cells(shape, pixel_size_um: float, mesh_pixel_um: float):
    """``(cell, nx, ny)``: the mesh pixel (row-major from the bottom-left, ``j nx + i``) holding
    the centre of every image pixel of an image of ``shape`` (row 0 at the top)."""
    if not mesh_pixel_um >= pixel_size_um * (1 - 1e-9):
        raise MeshResolutionError(f"mesh_pixel_um = {mesh_pixel_um} is finer than the image pixel"
                                  f" ({pixel_size_um} um); refine the image instead")
    rows, cols = shape
    ratio = pixel_size_um / mesh_pixel_um
    eps = 1e-9
    ci = np.floor((np.arange(cols) + 0.5) * ratio + eps).astype(np.int64)
    rj = np.floor((rows - np.arange(rows) - 0.5) * ratio + eps).astype(np.int64)   # from the bottom
    nx, ny = int(ci.max()) + 1, int(rj.max()) + 1
    return rj[:, None] * nx + ci[None, :], nx, ny


def coarsen_labels(labels: np.ndarray, pixel_size_um: float, mesh_pixel_um: float) -> np.ndarray:
    """Majority-vote resampling of a label image onto square mesh pixels.

    Each image pixel votes for the mesh pixel containing its centre; the grid is
    anchored at the image's bottom-left corner. Ties go to a fibre over the
    background, then to the smaller id.

    Parameters
    ----------
    labels : (rows, cols) non-negative int image, row 0 at the top
    pixel_size_um : image pixel edge, um
    mesh_pixel_um : mesh pixel edge, um, >= pixel_size_um

    Returns
    -------
    (rows', cols') int32 label image, row 0 at the top

    Examples
    --------
    >>> lab = np.array([[1, 1, 2, 2], [1, 1, 2, 0], [3, 3, 0, 0], [3, 0, 0, 0]])
    >>> coarsen_labels(lab, 1.0, 2.0).tolist()
    [[1, 2], [3, 0]]
    """
    labels = np.asarray(labels)
    cell, nx, ny = _cells(labels.shape, pixel_size_um, mesh_pixel_um)
    ids, compact = np.unique(labels, return_inverse=True)      # ids[0] == 0 if any background
    compact = compact.reshape(labels.shape)
    n_lab = len(ids)
    votes = np.bincount((cell * n_lab + compact).ravel(), minlength=nx * ny * n_lab).reshape(ny * nx, n_lab)
    votes = votes.astype(float)
    if ids[0] == 0:
        votes[:, 0] -= 0.5                                     # ties: fibre before background
    coarse = ids[np.argmax(votes, axis=1)].reshape(ny, nx)
    return coarse[::-1].astype(np.int32)


def check_mesh_labels(section: Section, mesh_labels: np.ndarray, mesh_pixel_um: float) -> None:
    """Raise :class:`MeshResolutionError` if the coarsened image (ECM: -1) lost or split a fibre,
    or broke the bundle (fibres and ECM) into several bodies."""
    present = np.unique(mesh_labels)
    lost = np.setdiff1d(section.fibre_ids, present)
    if len(lost):
        fid = int(lost[0])
        raise MeshResolutionError(
            f"mesh pixel {mesh_pixel_um} um loses fibre(s) {lost.tolist()} (fibre {fid}: area"
            f" {section.area_um2[fid]:.1f} um^2 vs mesh pixel {mesh_pixel_um ** 2:.1f} um^2); use a finer mesh pixel")
    ecm = mesh_labels < 0
    advice = ("; the ECM between them is lost or cut at this mesh pixel" if section.ecm.any() else "")
    try:
        check_fibre_geometry(np.maximum(mesh_labels, 0), f"mesh pixel {mesh_pixel_um} um",
                             ecm if ecm.any() else None, advice)
    except SectionError as e:
        raise MeshResolutionError(f"{e}; use a finer (or slightly different) mesh pixel") from None


def bundle_mesh(section: Section, mesh_pixel_um: float = 10.0, n_axial: int = 8,
                length_um: float = 500.0, smooth_iterations: int = 0, axial_grading: float = 1.0,
                ecm_mixture: bool = True) -> BundleMesh:
    """Extrude a section into a conforming hexahedral bundle mesh.

    Parameters
    ----------
    section : validated cross-section
    mesh_pixel_um : in-plane element edge, um (>= the section's pixel size)
    n_axial : element layers along z
    length_um : bundle length, um (the source's: 500; docs/theory.md section 4)
    smooth_iterations : in-plane smoothing passes of the staircase interfaces and
        boundary (0: plain pixels; see :func:`smooth_section`)
    axial_grading : thickest / thinnest layer, layers graded towards both (clamped) ends
        (:func:`fullfem.mesh.extrude.axial_layers`; 1: uniform)
    ecm_mixture : a section with ECM: every element holds what its mesh pixel holds of the image,
        a fibre part (``fibre_fraction``, of the fibre ``mixture_fibre_id``: its label, or for an
        ECM element the fibre with most pixels in it) and the ECM (the rest), so the ECM keeps its
        image area however thin its lines (default). False: each element is what won its pixel's
        vote, fibre or ECM (ECM lines thinner than the mesh pixel are then lost)

    Returns
    -------
    BundleMesh

    Raises
    ------
    MeshResolutionError
        if a fibre vanishes, splits into pieces, or the bundle falls apart at this resolution.
    """
    if not mesh_pixel_um > 0:
        raise MeshResolutionError(f"mesh_pixel_um = {mesh_pixel_um} must be > 0")
    h = float(mesh_pixel_um)
    mesh_labels = coarsen_section(section, h)
    check_mesh_labels(section, mesh_labels, h)
    up = mesh_labels[::-1]                                  # up[j, i]: y ~ j, x ~ i
    ny, nx = up.shape
    jj, ii = np.nonzero(up)
    corner = np.column_stack([jj * (nx + 1) + ii, jj * (nx + 1) + ii + 1,
                              (jj + 1) * (nx + 1) + ii + 1, (jj + 1) * (nx + 1) + ii])   # CCW from +z
    used, quads = np.unique(corner, return_inverse=True)
    quads = quads.reshape(-1, 4).astype(np.int64)
    xy = np.column_stack([used % (nx + 1), used // (nx + 1)]).astype(float) * h
    fid_2d = np.maximum(up[jj, ii], ECM_ID).astype(np.int64)          # ECM (-1) -> ECM_ID
    if ecm_mixture and section.ecm.any():
        share, main = (a[::-1][jj, ii] for a in mixture_shares(section, h))
        phi_2d = share.astype(float)
        mix_2d = np.where(fid_2d == ECM_ID, main, fid_2d)
    else:
        phi_2d = (fid_2d != ECM_ID).astype(float)
        mix_2d = fid_2d
    if smooth_iterations:
        xy = smooth_section(xy, quads, fid_2d, smooth_iterations)
    nodes, hexes, face_z0, face_zL = extrude(xy, quads, length_um, n_axial, axial_grading)
    type_names = section.types
    type_of = np.full(int(section.fibre_ids.max()) + 1, -1, dtype=np.int64)         # ECM_ID: -1
    for fid in section.fibre_ids:
        type_of[fid] = section.type_index(fid)
    qa = quad_areas(xy, quads)
    areas = np.bincount(mix_2d, weights=phi_2d * qa, minlength=len(type_of))
    return BundleMesh(
        nodes_um=nodes, hexes=hexes,
        fibre_id=np.tile(fid_2d, n_axial), fibre_type=np.tile(type_of[fid_2d], n_axial),
        type_names=type_names, face_z0=face_z0, face_zL=face_zL,
        fibre_ids=section.fibre_ids.copy(), fibre_area_um2=areas[section.fibre_ids],
        mesh_pixel_um=h, length_um=float(length_um), n_axial=int(n_axial), mesh_labels=mesh_labels,
        axial_grading=float(axial_grading), ecm_area_um2=float(((1.0 - phi_2d) * qa).sum()),
        fibre_fraction=np.tile(phi_2d, n_axial), mixture_fibre_id=np.tile(mix_2d, n_axial))


def coarsen_section(section: Section, mesh_pixel_um: float) -> np.ndarray:
    """:func:`coarsen_labels` of a section with its ECM as one more region (-1 in the result:
    ties between the ECM and a fibre go to the fibre, between the ECM and outside to the ECM)."""
    if not section.ecm.any():
        return coarsen_labels(section.labels, section.pixel_size_um, mesh_pixel_um)
    ecm_code = int(section.labels.max()) + 1
    coarse = coarsen_labels(np.where(section.ecm, ecm_code, section.labels), section.pixel_size_um, mesh_pixel_um)
    return np.where(coarse == ecm_code, -1, coarse).astype(np.int32)


def mixture_shares(section: Section, mesh_pixel_um: float) -> tuple[np.ndarray, np.ndarray]:
    """What each mesh pixel (the grid of :func:`coarsen_section`, row 0 at the top) holds of the
    section: ``(share, main)``, the fibre share of its bundle pixels (fibre / (fibre + ECM); 1
    where it holds neither) and the fibre with most of its fibre pixels (the smaller id on a tie;
    0 where it holds none).

    Examples
    --------
    >>> import io
    >>> from fullfem.mesh.section import load_section
    >>> lab = np.zeros((5, 5), int)
    >>> lab[:2, :2], lab[:2, 3:], lab[3:, :2], lab[3:, 3:] = 1, 2, 3, 4      # a cross of 1 px lines (ECM)
    >>> s = load_section(lab, io.StringIO("fibre_id,fibre_type\\n1,fast\\n2,slow\\n3,fast\\n4,slow\\n"), 1.0)
    >>> share, main = mixture_shares(s, 2.5)
    >>> share.round(3).tolist(), main.tolist()
    ([[0.8, 0.571], [1.0, 0.8]], [[1, 2], [3, 4]])
    """
    cell, nx, ny = _cells(section.labels.shape, section.pixel_size_um, mesh_pixel_um)
    lab = np.asarray(section.labels)
    ecm = np.asarray(section.ecm, bool)
    fib = (lab > 0) & ~ecm
    n_f = np.bincount(cell[fib], minlength=nx * ny)
    n_e = np.bincount(cell[ecm], minlength=nx * ny)
    share = np.where(n_f + n_e > 0, n_f / np.maximum(n_f + n_e, 1), 1.0)
    width = int(lab.max()) + 1
    key, count = np.unique(cell[fib] * width + lab[fib], return_counts=True)
    c, f = key // width, key % width
    order = np.lexsort((f, -count, c))                 # per cell: most pixels first, then the smaller id
    first = order[np.r_[True, c[order][1:] != c[order][:-1]]]
    main = np.zeros(nx * ny, np.int64)
    main[c[first]] = f[first]
    return share.reshape(ny, nx)[::-1], main.reshape(ny, nx)[::-1]


def quad_areas(xy: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """Signed areas of 2D quads (positive when counter-clockwise).

    Examples
    --------
    >>> quad_areas(np.array([[0., 0], [2, 0], [2, 1], [0, 1]]), np.array([[0, 1, 2, 3]])).tolist()
    [2.0]
    """
    p = xy[quads]
    x, y = p[..., 0], p[..., 1]
    return 0.5 * (x * np.roll(y, -1, 1) - np.roll(x, -1, 1) * y).sum(axis=1)


def quad_corner_cross(xy: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """(q, 4) cross products at the quad corners; all > 0 means convex, counter-clockwise
    quads whose bilinear Jacobian (and that of their extruded hexahedra) is positive everywhere."""
    p = xy[quads]
    a = np.roll(p, -1, axis=1) - p
    b = np.roll(p, 1, axis=1) - p
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def smooth_section(xy: np.ndarray, quads: np.ndarray, quad_label: np.ndarray, n_iter: int = 10,
                   lam: float = 0.5, mu: float = -0.53) -> np.ndarray:
    """Smooth the pixel staircase of fibre interfaces and the bundle outline in-plane.

    Nodes on an interface or on the outline (a curve between exactly two regions,
    the background counting as one) move by Taubin lambda/mu smoothing along their
    curve, which removes the staircase with little shrinkage; junctions of three or
    more regions and pinch points stay fixed; the remaining nodes then relax by
    Laplacian smoothing. The connectivity is unchanged. The nodes of any quad that
    would become non-convex (corner cross product below 5 % of the pixel's) are pulled
    back half-way to their pixel positions until every quad is convex.

    Parameters
    ----------
    xy : (p, 2) node coordinates; quads : (q, 4) counter-clockwise quads
    quad_label : (q,) region (fibre id) of each quad
    n_iter : number of Taubin (lambda, mu) passes; lam, mu : Taubin factors

    Returns
    -------
    (p, 2) smoothed coordinates

    Examples
    --------
    >>> xy = np.array([[i, j] for j in range(3) for i in range(3)], dtype=float)
    >>> q = np.array([[0, 1, 4, 3], [1, 2, 5, 4], [3, 4, 7, 6], [4, 5, 8, 7]])
    >>> new = smooth_section(xy, q, np.array([1, 1, 1, 2]), n_iter=5)
    >>> bool((quad_corner_cross(new, q) > 0).all()), new[5].tolist()    # a 3-region junction stays
    (True, [2.0, 1.0])
    """
    xy0 = np.asarray(xy, dtype=float)
    n = len(xy0)
    e = np.stack([quads, np.roll(quads, -1, axis=1)], axis=-1).reshape(-1, 2)
    e_lab = np.repeat(quad_label, 4)
    key = np.sort(e, axis=1)
    edges, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    # an edge is a feature if it is on the outline or separates two labels
    lab_min = np.full(len(edges), np.iinfo(np.int64).max)
    lab_max = np.full(len(edges), np.iinfo(np.int64).min)
    np.minimum.at(lab_min, inv, e_lab)
    np.maximum.at(lab_max, inv, e_lab)
    feature = (cnt == 1) | (lab_min != lab_max)
    fe = edges[feature]
    f_deg = np.bincount(fe.ravel(), minlength=n)
    # regions around each node (+1 for the background on the outline)
    pairs = np.unique(np.column_stack([quads.ravel(), np.repeat(quad_label, 4)]), axis=0)
    n_regions = np.bincount(pairs[:, 0], minlength=n) + (np.bincount(edges[cnt == 1].ravel(), minlength=n) > 0)
    curve = (f_deg == 2) & (n_regions == 2)
    inner = f_deg == 0

    def neighbour_mean(p, E, deg):
        s = np.zeros_like(p)
        for k in (0, 1):
            s[:, 0] += np.bincount(E[:, k], weights=p[E[:, 1 - k], 0], minlength=n)
            s[:, 1] += np.bincount(E[:, k], weights=p[E[:, 1 - k], 1], minlength=n)
        return s / np.maximum(deg, 1)[:, None]

    a_deg = np.bincount(edges.ravel(), minlength=n)
    p = xy0.copy()
    for _ in range(int(n_iter)):
        for f in (lam, mu):
            p[curve] += f * (neighbour_mean(p, fe, f_deg) - p)[curve]
        for _ in range(2):
            p[inner] = neighbour_mean(p, edges, a_deg)[inner]
    # keep every quad convex with a margin: pull the nodes of bad quads back, locally
    floor = 0.05 * np.median(quad_corner_cross(xy0, quads))
    for _ in range(30):
        bad = (quad_corner_cross(p, quads) <= floor).any(axis=1)
        if not bad.any():
            return p
        nodes = np.unique(quads[bad])
        p[nodes] = 0.5 * (p[nodes] + xy0[nodes])
    return xy0
