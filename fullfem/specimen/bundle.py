"""The 19-fibre bundle as a 3D specimen, and its lumped multi-Hill surrogate (docs/theory.md sections 4-5).

:func:`bundle_specimen` turns a segmented cross-section (default: the shipped
synthetic one) into a :class:`BundleSpecimen`, a :class:`fullfem.specimen.protocols.Specimen`
whose elements carry their fibre's own Hill parameters. The protocols (isometric,
load clamp, isovelocity, slack test) are the Specimen's; all fibres are maximally
activated and their axis is z. Each protocol DataFrame has, per fibre id,
``stress_kPa[<id>]``: the fibre's share of the grip force over its own undeformed
mesh area (its mean axial nominal stress at the grip). VTU output (``vtu_dir=``)
carries the cell data ``fibre_id``, ``fibre_type`` (index into
``specimen.type_names``) and ``fibre_param_set`` (index into ``specimen.fibre_params``).

Extracellular matrix (a section loaded with ``gaps = "ecm"``): the ECM elements
(``fibre_id`` 0) are matrix only (``fibre_of`` -1: no fibre stress, no activation), of the
shipped matrix by default or, with ``ecm_shear_factor``, of a more compliant one (alpha_m1
times the factor, bulk modulus kept). The bundle's ``stress_kPa`` (and so its P0) is the
grip force over the **total** undeformed cross-section, fibres and ECM (the tissue's
nominal stress, as a muscle's PCSA sees it): an ECM area fraction phi lowers it by about
(1 - phi) from the fibres' own; ``stress_kPa[0]`` is the ECM's share. Bonded sections have
no ECM and are unchanged.

Parameter sets: a section gives every fibre its own :class:`FibreParams` (its type's,
with the table's per-fibre overrides). Fibres sharing one parameter set share one
material index of the FE problem; the sets are ordered by type (``section.types``)
and then by the smallest fibre id using them, so without overrides the parameter-set
index equals the type index.

:func:`bundle_surrogate` builds the matching :class:`surrogate.bundle.HillBundle`:
one unit per fibre (named by fibre id, so its ``stress_kPa[<id>]`` columns line up
with the FE ones) or one per parameter set, with area fractions from the FE mesh
areas (not the image's pixel areas) and, for a section with ECM, the mesh's ECM area
fraction and ``ecm_shear_factor``: its stress is per the same total area as the FE's.

Examples
--------
>>> spec = bundle_specimen(preset="coarse")
>>> spec.mesh.n_elements, len(spec.fibre_ids), spec.type_names
(2128, 19, ('fast', 'slow'))
>>> round(sum(spec.area_fraction_by_type().values()), 12)
1.0
>>> hb = bundle_surrogate(spec)
>>> len(hb.units), hb.names[:3]
(19, ('1', '2', '3'))
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from surrogate.bundle import HillBundle
from surrogate.params import FibreParams

from fullfem.fe.element import DEFAULT_VOLUMETRIC
from fullfem.fe.material import DEFAULT_FIBRE_STRETCH, LAW_SPEC, Material, spec_matrix
from fullfem.mesh.bundle import BUNDLE_PRESETS, ECM_ID, BundleMesh, bundle_mesh
from fullfem.mesh.hexmesh import Mesh
from fullfem.mesh.section import Section, load_synthetic_section
from fullfem.specimen.protocols import Specimen

__all__ = ["BundleSpecimen", "bundle_specimen", "bundle_surrogate", "parameter_sets"]


def parameter_sets(section: Section) -> tuple[list[FibreParams], dict]:
    """Distinct fibre parameter sets of a section and the set index of every fibre.

    Ordered by type (``section.types``), then by the smallest fibre id using the set.

    Returns ``(params, set_of)`` with ``set_of[fibre_id] = index into params``.

    >>> s = load_synthetic_section()
    >>> ps, set_of = parameter_sets(s)
    >>> [p.name for p in ps], set_of[1], set_of[2]
    (['fast', 'slow'], 1, 0)
    """
    order = sorted((int(f) for f in section.fibre_ids), key=lambda f: (section.type_index(f), f))
    params: list[FibreParams] = []
    set_of: dict[int, int] = {}
    for fid in order:
        p = section.fibre_params[fid]
        key = (section.fibre_types[fid], tuple(p.packed()), p.S_per_s)
        for i, q in enumerate(params):
            if (q.name, tuple(q.packed()), q.S_per_s) == key:
                set_of[fid] = i
                break
        else:
            set_of[fid] = len(params)
            params.append(p)
    return params, set_of


class BundleSpecimen(Specimen):
    """A :class:`Specimen` built from a bundle cross-section (see :func:`bundle_specimen`).

    Extra attributes
    ----------------
    section : the :class:`Section`
    bundle_mesh : the :class:`fullfem.mesh.bundle.BundleMesh`
    type_names : fibre type names (index = mesh ``fibre_type``)
    fibre_ids : (f,) sorted fibre ids (= ``group_ids``)
    fibre_type_of, fibre_set_of : fibre id -> type name / parameter-set index
    fibre_area_um2 : (f,) FE mesh area per fibre (element volume / L0), aligned with fibre_ids
    """

    def __init__(self, section: Section, bmesh: BundleMesh, matrix=None, linear_solver="auto",
                 name="bundle", fibre_stretch: str = DEFAULT_FIBRE_STRETCH, grips: str = "clamped",
                 volumetric: str = DEFAULT_VOLUMETRIC, activation=1.0, interface_shear_factor: float = 1.0,
                 ecm_shear_factor: float = 1.0):
        params, set_of = parameter_sets(section)
        type_of_id = np.full(int(bmesh.fibre_ids.max()) + 1, -1, np.int64)      # ECM_ID (0): no fibre
        set_of_id = np.full_like(type_of_id, -1)
        for fid in bmesh.fibre_ids.tolist():
            type_of_id[fid] = section.type_index(fid)
            set_of_id[fid] = set_of[fid]
        phi = bmesh.fibre_fraction
        mix = bmesh.mixture_fibre_id
        params, fibre_of = _mixture_sets(params, set_of_id[mix], phi)
        mesh = Mesh(bmesh.nodes_um, bmesh.hexes, fibre_id=bmesh.fibre_id,
                    fibre_type=type_of_id[bmesh.fibre_id], fibre_param_set=fibre_of)
        if isinstance(activation, dict) and any(not isinstance(k, str) for k in activation):
            activation = _per_fibre_activation(activation, section, bmesh, type_of_id)
        self.interface_shear_factor = float(interface_shear_factor)
        self.ecm_shear_factor = float(ecm_shear_factor)
        self.interface_elements = interface_elements(bmesh)
        self.ecm_elements = bmesh.ecm_elements
        self.fibre_fraction = phi
        matrix, material_of = self._materials(matrix or spec_matrix())
        super().__init__(mesh, params, fibre_of=fibre_of, group_of=bmesh.fibre_id,
                         matrix=matrix, linear_solver=linear_solver, name=name,
                         fibre_stretch=fibre_stretch, grips=grips, volumetric=volumetric,
                         activation=activation, material_of=material_of)
        self.section = section
        self.bundle_mesh = bmesh
        self.type_names = tuple(section.types)
        is_fibre = self.group_ids != ECM_ID
        self.fibre_ids = self.group_ids[is_fibre].copy()
        self.fibre_type_of = {int(f): section.fibre_types[int(f)] for f in self.fibre_ids}
        self.fibre_set_of = {int(f): set_of[int(f)] for f in self.fibre_ids}
        if bmesh.has_mixture or (phi[bmesh.ecm_elements] > 0).any():
            vol = self.mesh.element_volumes()
            own = np.bincount(mix, phi * vol, minlength=int(type_of_id.shape[0])) / self.L0_um
            self.fibre_area_um2 = own[self.fibre_ids]
            self.ecm_area_um2 = float(((1.0 - phi) * vol).sum() / self.L0_um)
        else:
            self.fibre_area_um2 = self.group_area_um2[is_fibre].copy()
            self.ecm_area_um2 = float(self.group_area_um2[~is_fibre].sum())

    def _materials(self, matrix: Material):
        """The matrix list and per-element material index: the matrix (0), the softened
        interface layer (when interface_shear_factor != 1) and the ECM (when present). A mixture
        element's matrix has the shear coefficient of its parts, fibre_fraction x (the fibre's:
        1, or the interface factor) + (1 - fibre_fraction) x ecm_shear_factor (the law is linear
        in alpha_m1, so the element carries both parts' stress), one material per distinct value."""
        if not (np.isfinite(self.ecm_shear_factor) and self.ecm_shear_factor > 0):
            _softened(matrix, self.ecm_shear_factor, "ecm_shear_factor")      # raises, naming it
        phi = self.fibre_fraction
        fibre = np.where(self.interface_elements, self.interface_shear_factor, 1.0)
        factor = np.where(phi >= 1.0, fibre, np.where(phi <= 0.0, self.ecm_shear_factor,
                                                      phi * fibre + (1.0 - phi) * self.ecm_shear_factor))
        levels, first, material_of = np.unique(factor, return_index=True, return_inverse=True)
        if levels.size == 1 and levels[0] == 1.0:
            return matrix, 0
        order = sorted(range(levels.size), key=lambda i: (levels[i] != 1.0, first[i]))   # the matrix first
        rank = np.empty(levels.size, np.int64)
        rank[order] = np.arange(levels.size)
        what = {self.interface_shear_factor: "interface_shear_factor", self.ecm_shear_factor: "ecm_shear_factor"}
        mats = [matrix if levels[i] == 1.0 else _softened(matrix, float(levels[i]),
                                                          what.get(float(levels[i]), "mixture_shear_factor"))
                for i in order]
        return mats, rank[material_of.ravel()]

    @property
    def ecm_area_fraction(self) -> float:
        """FE mesh ECM area / bundle area (0 for bonded fibres)."""
        return self.ecm_area_um2 / self.area_um2

    def summary(self) -> pd.DataFrame:
        """One row per fibre: ``fibre_id, fibre_type, param_set, area_um2`` (FE mesh),
        ``section_area_um2`` (image), ``area_fraction`` (of the mesh area), and the
        fibre's 1D isometric stress ``P_iso_1d_kPa``."""
        from surrogate import hill
        p_iso = [hill.isometric_equilibrium(p.packed())[1] for p in self.fibre_params]
        rows = []
        for fid, a in zip(self.fibre_ids.tolist(), self.fibre_area_um2.tolist()):
            k = self.fibre_set_of[fid]
            rows.append({"fibre_id": fid, "fibre_type": self.fibre_type_of[fid], "param_set": k,
                         "area_um2": a, "section_area_um2": float(self.section.area_um2[fid]),
                         "area_fraction": a / self.area_um2, "P_iso_1d_kPa": p_iso[k]})
        return pd.DataFrame(rows)

    def area_fraction_by_type(self) -> dict:
        """FE mesh area fraction of each fibre type name."""
        s = self.summary()
        return {t: float(s.loc[s.fibre_type == t, "area_fraction"].sum()) for t in self.type_names}

    def fibre_ids_of_type(self, fibre_type: str) -> list[int]:
        return [f for f in self.fibre_ids.tolist() if self.fibre_type_of[f] == fibre_type]

    def __repr__(self) -> str:
        fr = ", ".join(f"{t} {100 * v:.1f} %" for t, v in self.area_fraction_by_type().items())
        return (f"BundleSpecimen({self.name}: {len(self.fibre_ids)} fibres, {self.mesh.n_elements} hexes,"
                f" {self.mesh.n_nodes} nodes, area {self.area_um2:.1f} um^2, {fr})")


def interface_elements(bmesh: BundleMesh) -> np.ndarray:
    """(m,) bool: the fibre elements with a face on a fibre-fibre interface (one element layer
    on each side of every interface; the bundle's outer boundary and faces on ECM elements
    are not one)."""
    hexes, fid = bmesh.hexes, bmesh.fibre_id
    faces = np.sort(hexes[:, _HEX_FACES].reshape(-1, 4), axis=1)          # (6 m, 4)
    owner = np.repeat(np.arange(hexes.shape[0]), 6)
    _, inv, count = np.unique(faces, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    inner = count[inv] == 2                                             # faces shared by two elements
    order = np.argsort(inv[inner], kind="stable")
    pairs = owner[inner][order].reshape(-1, 2)                          # the two elements of each face
    a, b = fid[pairs[:, 0]], fid[pairs[:, 1]]
    across = (a != b) & (a != ECM_ID) & (b != ECM_ID)
    out = np.zeros(hexes.shape[0], bool)
    out[pairs[across].ravel()] = True
    return out


#: local node indices of the six faces of a hex8 (the element's node order of fullfem.mesh.hex8)
_HEX_FACES = np.array([[0, 1, 2, 3], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])


def _softened(material: Material, factor: float, what: str = "interface_shear_factor") -> Material:
    """``material`` with its shear (deviatoric) coefficient times ``factor``, its bulk modulus kept."""
    if not (np.isfinite(factor) and factor > 0):
        raise ValueError(f"{what} = {factor!r} violates rule > 0")
    if material.law != LAW_SPEC:
        raise ValueError(f"{what}: needs the shipped matrix law, got '{material.name}'")
    p = material.params.copy()
    p[0] *= factor                                     # alpha_m1: the isochoric (shear) part
    return Material(material.law, p, f"{material.name} {what.split('_')[0]} x{factor:g}")


def _mixture_sets(params: list, set_of_el: np.ndarray, phi: np.ndarray) -> tuple[list, np.ndarray]:
    """The parameter sets of the elements and each element's index into them: the section's
    sets first (elements wholly fibre), then one per distinct (set, fibre fraction) of the
    mixture elements, with P0 and beta (the CE, SE and PE stresses) times the fraction (the
    fibre part's stress per element volume: the series equilibrium, hence the CE state, is
    unchanged by the common factor); -1 where an element has no fibre part."""
    out = list(params)
    fibre_of = np.where(phi > 0, set_of_el, -1).astype(np.int64)
    mixed = np.flatnonzero((phi > 0) & (phi < 1))
    if mixed.size:
        keys, inv = np.unique(np.column_stack([set_of_el[mixed], phi[mixed]]), axis=0, return_inverse=True)
        for k, f in keys:
            p = params[int(k)]
            out.append(p.replace(P0_kPa=p.P0_kPa * f, beta_kPa=p.beta_kPa * f))
        fibre_of[mixed] = len(params) + inv.ravel()
    return out, fibre_of


def _per_fibre_activation(activation: dict, section: Section, bmesh: BundleMesh, type_of_id) -> np.ndarray:
    """Per-element activation from a mapping of fibre-type names and fibre ids (ints) to levels:
    a fibre id overrides its type; types and fibres not named are passive (0)."""
    types = {k: float(v) for k, v in activation.items() if isinstance(k, str)}
    ids = {int(k): float(v) for k, v in activation.items() if not isinstance(k, str)}
    unknown_t = set(types) - set(section.types)
    unknown_f = set(ids) - set(int(f) for f in bmesh.fibre_ids)
    if unknown_t or unknown_f:
        raise ValueError(f"activation: unknown fibre type(s) {sorted(unknown_t)} / fibre id(s) "
                         f"{sorted(unknown_f)}; types {list(section.types)}, ids {bmesh.fibre_ids.min()}-"
                         f"{bmesh.fibre_ids.max()}")
    level_of_id = np.zeros(type_of_id.shape[0])
    for fid in bmesh.fibre_ids.tolist():
        level_of_id[fid] = ids.get(fid, types.get(section.types[type_of_id[fid]], 0.0))
    return level_of_id[bmesh.mixture_fibre_id]


def bundle_specimen(section: Section | None = None, preset: str = "coarse", params=None, matrix=None,
                    linear_solver: str = "auto", fibre_stretch: str = DEFAULT_FIBRE_STRETCH,
                    grips: str = "clamped", volumetric: str = DEFAULT_VOLUMETRIC, activation=1.0,
                    interface_shear_factor: float = 1.0, ecm_shear_factor: float = 1.0,
                    **mesh_kw) -> BundleSpecimen:
    """The bundle of ``section`` as a :class:`BundleSpecimen` (clamped at z = 0, rigid grip at z = L0).

    Parameters
    ----------
    section : segmented cross-section (default: :func:`load_synthetic_section`)
    preset : mesh resolution, a key of :data:`fullfem.mesh.bundle.BUNDLE_PRESETS`
        (coarse 2,128 hexes; medium 8,240; source 24,500; fine 66,240)
    params : :class:`surrogate.params.ParameterSet` for the default synthetic section;
        a given section already carries its parameters (pass them to ``load_section``)
    matrix : matrix :class:`fullfem.fe.material.Material` (default shipped matrix law)
    linear_solver : 'auto' | 'superlu' | 'lu_reuse' | 'amg' | 'pardiso' (:mod:`fullfem.solve.linear`;
        'lu_reuse' reuses factorisations across Newton iterations and steps) or a solver object
    fibre_stretch, grips, volumetric : see :class:`fullfem.specimen.protocols.Specimen` ('full', 'clamped'
        and 'mean_dilatation', the source configuration, by default; 'free' grips give the
        homogeneous configuration)
    activation : level in [0, 1]: a scalar (all fibres, default 1), a mapping fibre-type name ->
        level (types not named: passive), optionally with fibre ids (int keys) overriding their
        type, or an array per element
    interface_shear_factor : compliant fibre interfaces (endomysium): the matrix of the element
        layer on both sides of every fibre-fibre interface (:func:`interface_elements`) has its
        shear coefficient alpha_m1 times this factor, bulk modulus kept; 1 (default) is the
        source's perfect bonding (one matrix everywhere), smaller values let fibres slide
    ecm_shear_factor : the ECM elements' matrix (a section with ``gaps = "ecm"``): the shipped
        matrix with alpha_m1 times this factor, bulk modulus kept (1, default: the shipped matrix)
    **mesh_kw : override the preset's :func:`fullfem.mesh.bundle.bundle_mesh` arguments
        (``mesh_pixel_um``, ``n_axial``, ``length_um``, ``smooth_iterations``)
    """
    if section is None:
        section = load_synthetic_section(params)
    elif params is not None:
        raise ValueError("bundle_specimen: a given section already carries its fibre parameters;"
                         " pass params to load_section / load_synthetic_section instead")
    if preset not in BUNDLE_PRESETS:
        raise ValueError(f"bundle_specimen: unknown preset '{preset}'; known: {sorted(BUNDLE_PRESETS)}")
    kw = {**BUNDLE_PRESETS[preset], **mesh_kw}
    bm = bundle_mesh(section, **kw)
    mesh = preset if not mesh_kw else ", ".join(f"{k} {v:g}" for k, v in kw.items())
    return BundleSpecimen(section, bm, matrix=matrix, linear_solver=linear_solver,
                          name=f"bundle {section.n_fibres} fibres ({mesh})", fibre_stretch=fibre_stretch,
                          grips=grips, volumetric=volumetric, activation=activation,
                          interface_shear_factor=interface_shear_factor, ecm_shear_factor=ecm_shear_factor)


def bundle_surrogate(specimen: BundleSpecimen | BundleMesh, per: str = "fibre", section: Section | None = None,
                     L0_um: float | None = None, ecm_shear_factor: float | None = None) -> HillBundle:
    """The lumped multi-Hill bundle of the same fibres with the FE mesh's area fractions.

    The fractions are over the fibres' area (they sum to 1). For a section with ECM the
    bundle also has the mesh's ECM area fraction phi_e (ECM mesh area / total mesh area) and
    ``area_um2`` the total area (fibres and ECM), so its stress is per the same total area
    the FE bundle's is: (1 - phi_e) [sum_i phi_i P_i + P_matrix] + phi_e P_ecm
    (:class:`surrogate.bundle.HillBundle`; the matrix terms once a matrix is added with
    :meth:`~surrogate.bundle.HillBundle.with_matrix`). Bonded sections: phi_e = 0, the fibres'
    area.

    Parameters
    ----------
    specimen : a :class:`BundleSpecimen`, or a :class:`BundleMesh` (then ``section``
        gives the parameters; default the synthetic section)
    per : 'fibre' (one unit per fibre, named by its id) or 'type' (one unit per
        parameter set, named by the type name, numbered if a type has several sets)
    ecm_shear_factor : the ECM's shear factor (the FE's, see :func:`bundle_specimen`); default:
        the specimen's, or 1 for a mesh; a specimen's must not be contradicted

    Examples
    --------
    Four 10 um square fibres with 2.5 um lines between them (ECM):

    >>> import io
    >>> from fullfem.mesh.section import load_section
    >>> from surrogate import load_parameter_set
    >>> lab = np.zeros((11, 11), int)
    >>> for i, (r, c) in enumerate([(1, 1), (1, 6), (6, 1), (6, 6)]):
    ...     lab[r:r + 4, c:c + 4] = i + 1
    >>> table = io.StringIO("fibre_id,fibre_type\\n1,slow\\n2,fast\\n3,slow\\n4,fast\\n")
    >>> sec = load_section(lab, table, 2.5, load_parameter_set())
    >>> bm = bundle_mesh(sec, mesh_pixel_um=2.5, n_axial=2, length_um=20.0)
    >>> hb = bundle_surrogate(bm, per="type", section=sec)
    >>> round(hb.ecm_area_fraction, 4), hb.area_um2 == bm.area_um2, hb.phi.tolist()
    (0.1688, True, [0.5, 0.5])
    """
    if isinstance(specimen, BundleSpecimen):
        section = specimen.section
        ids = specimen.fibre_ids.tolist()
        areas = specimen.fibre_area_um2
        L0 = specimen.L0_um
        ecm_area = specimen.ecm_area_um2
        if ecm_shear_factor is not None and float(ecm_shear_factor) != specimen.ecm_shear_factor:
            raise ValueError(f"bundle_surrogate: ecm_shear_factor = {ecm_shear_factor!r} but the specimen's ECM "
                             f"has {specimen.ecm_shear_factor!r}")
        factor = specimen.ecm_shear_factor
    elif isinstance(specimen, BundleMesh):
        section = load_synthetic_section() if section is None else section
        ids = specimen.fibre_ids.tolist()
        areas = specimen.fibre_area_um2
        L0 = specimen.length_um
        ecm_area = specimen.ecm_area_um2
        factor = 1.0 if ecm_shear_factor is None else ecm_shear_factor
    else:
        raise TypeError(f"bundle_surrogate: expected a BundleSpecimen or BundleMesh, got {type(specimen).__name__}")
    L0 = L0 if L0_um is None else L0_um
    params, set_of = parameter_sets(section)
    areas = np.asarray(areas, float)
    fibres = float(areas.sum())
    total = fibres + float(ecm_area)                 # the FE's total area (fibres + ECM)
    ecm = {"ecm_area_fraction": float(ecm_area) / total, "ecm_shear_factor": factor}
    if per == "fibre":
        units = [params[set_of[f]] for f in ids]
        return HillBundle(units, areas / fibres, names=[str(f) for f in ids], L0_um=L0, area_um2=total, **ecm)
    if per == "type":
        a = np.zeros(len(params))
        for f, ar in zip(ids, areas):
            a[set_of[f]] += ar
        keep = np.flatnonzero(a > 0)
        base = [params[k].name for k in keep]
        names = [f"{n}{i}" if base.count(n) > 1 else n for i, n in zip(keep, base)]
        return HillBundle([params[k] for k in keep], a[keep] / fibres, names=names, L0_um=L0, area_um2=total, **ecm)
    raise ValueError(f"bundle_surrogate: per = {per!r}, expected 'fibre' or 'type'")
