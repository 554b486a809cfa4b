"""All-hexahedral meshes of a straight cylindrical fibre (docs/theory.md section 4).

The cross-section is an O-grid ("butterfly"): a central square block of
``n_core x n_core`` quads surrounded by ``n_ring`` rings of ``4 n_core`` quads
each, mapped onto the circle. There are no degenerate or wedge elements. The
cross-section is extruded along z in ``n_axial`` layers, uniform or graded towards both
ends (``axial_grading``, :func:`fullfem.mesh.extrude.axial_layers`).

Conventions (shared with :class:`fullfem.mesh.hexmesh.Mesh`): nodes are an ``(n, 3)`` float64
array in um, hexahedra an ``(m, 8)`` int64 array in VTK_HEXAHEDRON order (nodes
0-3 counter-clockwise seen from +z on the bottom face, 4-7 above them), so the
Jacobian is positive everywhere.

Examples
--------
>>> from fullfem.mesh.cylinder import cylinder_mesh, CYLINDER_PRESETS
>>> m = cylinder_mesh(80.0, **CYLINDER_PRESETS["source"])
>>> m.hexes.shape, m.nodes_um.shape
((768, 8), (969, 3))
>>> from fullfem.mesh.hex8 import jacobian_dets
>>> bool((jacobian_dets(m.nodes_um, m.hexes) > 0).all())
True
"""
from __future__ import annotations

import numpy as np

from fullfem.mesh.extrude import check_positive_int, extrude
from fullfem.mesh.hexmesh import Mesh

#: Named resolutions of :func:`cylinder_mesh` (keyword arguments).
#: 'source' gives 768 hexahedra and 969 nodes (source: 769 and 1025). Above 'coarse' (a
#: smoke-test mesh) the layers are graded towards the clamped ends, thickest / thinnest
#: layer 32 (source: 3.1 um end layers, 99.5 um in the middle): the clamps put a boundary
#: layer at each end that uniform layers do not resolve (the light-load velocity of the
#: uniform 16-layer fibre is 2 % off; docs/guide/fe.md "Mesh convergence").
CYLINDER_PRESETS = {
    "coarse": dict(n_core=2, n_ring=1, n_axial=4),                       # 48 hexes, 85 nodes
    "medium": dict(n_core=4, n_ring=2, n_axial=8, axial_grading=32.0),   # 384 hexes, 513 nodes
    "source": dict(n_core=4, n_ring=2, n_axial=16, axial_grading=32.0),  # 768 hexes, 969 nodes
    "fine": dict(n_core=8, n_ring=4, n_axial=32, axial_grading=32.0),    # 6144 hexes, 6897 nodes
}

#: Half-width of the core square as a fraction of the radius (< 1/sqrt(2)).
CORE_FRACTION = 0.5

class CylinderMesh(Mesh):
    """A :class:`fullfem.mesh.hexmesh.Mesh` of a cylinder along z, with its end faces (unpacks
    as ``nodes_um, hexes, face_z0, face_zL``).

    Attributes
    ----------
    nodes_um : (n, 3) float64, node coordinates in um (axis along z, centre at x=y=0);
        the same array as ``nodes``
    hexes : (m, 8) int64, VTK_HEXAHEDRON connectivity
    face_z0 : (k,) int64, sorted ids of the nodes on the end face z = 0
    face_zL : (k,) int64, sorted ids of the nodes on the end face z = length_um
    """

    def __init__(self, nodes_um, hexes, face_z0, face_zL, **cell_data):
        super().__init__(nodes_um, hexes, **cell_data)
        self.face_z0 = np.asarray(face_z0, dtype=np.int64)
        self.face_zL = np.asarray(face_zL, dtype=np.int64)

    @property
    def nodes_um(self) -> np.ndarray:
        return self.nodes

    def __iter__(self):
        return iter((self.nodes, self.hexes, self.face_z0, self.face_zL))

    def to_mesh(self, **cell_data) -> Mesh:
        """A plain :class:`fullfem.mesh.hexmesh.Mesh` of the same nodes and hexahedra (extra
        per-element int arrays as keywords)."""
        return Mesh(self.nodes, self.hexes, **cell_data)


def ogrid_section(radius_um: float, n_core: int, n_ring: int):
    """2D O-grid quad mesh of a disc.

    Parameters
    ----------
    radius_um : disc radius, um
    n_core : quads along each side of the central square block, >= 1
    n_ring : number of rings between the square block and the circle, >= 1

    Returns
    -------
    xy_um : (p, 2) float64 node coordinates; the ``4 n_core`` outermost nodes lie
        on the circle (equal angles), so the area converges to pi r^2.
    quads : (q, 4) int64, counter-clockwise seen from +z;
        ``q = n_core**2 + 4 n_core n_ring``, ``p = (n_core+1)**2 + 4 n_core n_ring``.

    Examples
    --------
    >>> xy, q = ogrid_section(1.0, 2, 1)
    >>> xy.shape, q.shape
    ((17, 2), (12, 4))
    """
    check_positive_int("n_core", n_core)
    check_positive_int("n_ring", n_ring)
    if not radius_um > 0:
        raise ValueError(f"radius_um = {radius_um} must be > 0")
    n = n_core
    a = CORE_FRACTION * radius_um
    # Core block: (n+1) x (n+1) grid, index g(i, j) = j (n+1) + i, x ~ i, y ~ j.
    s = np.linspace(-1.0, 1.0, n + 1)
    X, Y = np.meshgrid(s, s)                        # [j, i]
    core = np.column_stack([a * X.ravel(), a * Y.ravel()])
    gid = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    q_core = np.column_stack([gid[:-1, :-1].ravel(), gid[:-1, 1:].ravel(),
                              gid[1:, 1:].ravel(), gid[1:, :-1].ravel()])
    # Perimeter of the block, counter-clockwise from the corner (-a, -a).
    perim = np.concatenate([gid[0, :-1], gid[:-1, -1], gid[-1, :0:-1], gid[:0:-1, 0]])
    n_per = 4 * n
    angle = -0.75 * np.pi + 2.0 * np.pi * np.arange(n_per) / n_per
    circle = radius_um * np.column_stack([np.cos(angle), np.sin(angle)])
    square = core[perim]
    t = (np.arange(1, n_ring + 1) / n_ring)[:, None, None]
    rings = (1.0 - t) * square[None] + t * circle[None]          # (n_ring, n_per, 2)
    xy = np.vstack([core, rings.reshape(-1, 2)])
    # Ring r (0 = block perimeter) node k -> global id.
    ring_ids = np.vstack([perim[None], core.shape[0] + np.arange(n_ring * n_per).reshape(n_ring, n_per)])
    k0 = ring_ids[:-1]
    k1 = np.roll(ring_ids[:-1], -1, axis=1)
    o0 = ring_ids[1:]
    o1 = np.roll(ring_ids[1:], -1, axis=1)
    q_ring = np.stack([k0, o0, o1, k1], axis=-1).reshape(-1, 4)
    return xy, np.vstack([q_core, q_ring]).astype(np.int64)


def cylinder_mesh(diameter_um: float, length_um: float = 500.0, n_core: int = 4,
                  n_ring: int = 2, n_axial: int = 16, axial_grading: float = 1.0) -> CylinderMesh:
    """Hexahedral O-grid mesh of a straight cylinder along z.

    Parameters
    ----------
    diameter_um : cylinder diameter, um (the fibres of docs/theory.md section 4: 50-100 um)
    length_um : length L0, um (default 500)
    n_core : quads along each side of the central square block
    n_ring : rings of quads between the block and the circle
    n_axial : element layers along z
    axial_grading : thickest / thinnest layer, graded towards both ends (:func:`fullfem.mesh.extrude.axial_layers`)

    Returns
    -------
    CylinderMesh
        ``(n_core**2 + 4 n_core n_ring) n_axial`` hexahedra and
        ``((n_core+1)**2 + 4 n_core n_ring)(n_axial+1)`` nodes.

    Examples
    --------
    >>> m = cylinder_mesh(60.0, **CYLINDER_PRESETS["coarse"])
    >>> len(m.hexes), len(m.nodes_um), len(m.face_z0)
    (48, 85, 17)
    >>> float(m.nodes_um[m.face_zL, 2].min())
    500.0
    """
    if not diameter_um > 0:
        raise ValueError(f"diameter_um = {diameter_um} must be > 0")
    xy, quads = ogrid_section(0.5 * float(diameter_um), n_core, n_ring)
    return CylinderMesh(*extrude(xy, quads, length_um, n_axial, axial_grading))
