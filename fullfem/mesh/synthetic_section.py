"""Seeded synthetic 19-fibre bundle cross-section (docs/theory.md section 4).

The source's histological section is not available, so we build one with the
same counts and areas: 19 seeds on a jittered 1 + 6 + 12 hexagonal pattern, a
power (weighted Voronoi) diagram clipped to a slightly irregular disc, the
weights iterated until every fibre has its target area. Per-fibre targets are
seeded random fractions of the per-type totals (12,752.3 um^2 for the 9 fast,
13,765.0 um^2 for the 10 slow fibres). Power cells are convex, so the fibres
are irregular polygons (curved only on the bundle boundary) with no gaps.

``data/make_synthetic_section.py`` calls :func:`make_synthetic_labels` and
writes the shipped files.

Examples
--------
>>> labels, types = make_synthetic_labels(pixel_size_um=2.0)
>>> labels.shape, sorted(set(types.values())), len(types)
((109, 109), ['fast', 'slow'], 19)
"""
from __future__ import annotations

import numpy as np

TARGET_AREA_UM2 = {"fast": 12752.3, "slow": 13765.0}
N_FIBRES = {"fast": 9, "slow": 10}
DEFAULT_SEED = 20240519
DEFAULT_PIXEL_UM = 0.5


def hex_ring_count(n_fibres: int) -> int:
    """Rings of the centred hexagonal pattern of ``n_fibres`` points (1 + 6 + 12 + ... + 6 k).

    Examples
    --------
    >>> [hex_ring_count(n) for n in (1, 7, 19, 37, 169)]
    [0, 1, 2, 3, 7]
    """
    k = int(round((np.sqrt(12 * n_fibres - 3) - 3) / 6)) if n_fibres >= 1 else -1
    if k < 0 or 3 * k * (k + 1) + 1 != n_fibres:
        raise ValueError(f"n_fibres = {n_fibres!r} is not a centred hexagonal number "
                         "(1 + 6 + 12 + ... : 7, 19, 37, 61, 91, 127, 169, 217, ...)")
    return k


def hex_seeds(spacing_um: float, n_rings: int = 2) -> np.ndarray:
    """The 1 + 6 + 12 + ... points of a hexagonal pattern of ``n_rings`` rings (default 2: 19
    points), ordered centre, ring 1, ring 2, ... (each ring by angle from +x)."""
    pts = [(0.0, 0.0)]
    for k in range(6):
        a = np.pi / 3 * k
        pts.append((spacing_um * np.cos(a), spacing_um * np.sin(a)))
    ring2 = []
    for k in range(6):
        a = np.pi / 3 * k
        ring2.append((a, 2 * spacing_um * np.cos(a), 2 * spacing_um * np.sin(a)))
        b = a + np.pi / 6
        ring2.append((b, np.sqrt(3) * spacing_um * np.cos(b), np.sqrt(3) * spacing_um * np.sin(b)))
    pts += [(x, y) for _, x, y in sorted(ring2)]
    # rings 3 and up from the lattice (rings 1-2 above keep the shipped section's seeds bit for bit)
    q, r = np.meshgrid(np.arange(-n_rings, n_rings + 1), np.arange(-n_rings, n_rings + 1))
    q, r = q.ravel(), r.ravel()
    ring = np.maximum(np.maximum(abs(q), abs(r)), abs(q + r))
    x, y = spacing_um * (q + 0.5 * r), spacing_um * (np.sqrt(3.0) / 2.0) * r
    ang = np.mod(np.arctan2(y, x), 2 * np.pi)
    for k in range(3, n_rings + 1):
        sel = np.flatnonzero(ring == k)
        sel = sel[np.argsort(ang[sel], kind="stable")]
        pts += list(zip(x[sel], y[sel]))
    return np.array(pts[:3 * n_rings * (n_rings + 1) + 1])


def composition(slow_area_fraction: float, area_scale: dict | None = None,
                n_fibres: int = 19) -> tuple[dict, dict]:
    """Fibre counts and per-type total areas (um^2) of a section of ``n_fibres`` (default 19) with
    the given slow area fraction (the source bundle's mean fibre area, so its total area at 19 fibres; fibre
    counts in proportion, at least one per type present),
    with ``area_scale`` (type -> factor, e.g. ``{"fast": 0.7}`` for 30 % fast atrophy) applied
    to the per-type areas afterwards (the total then shrinks).

    Examples
    --------
    >>> n, a = composition(0.25)
    >>> n, {t: round(v, 1) for t, v in a.items()}
    ({'fast': 14, 'slow': 5}, {'fast': 19888.0, 'slow': 6629.3})
    >>> composition(0.519, n_fibres=169)[0]
    {'fast': 81, 'slow': 88}
    """
    s = float(slow_area_fraction)
    if not 0.0 <= s <= 1.0:
        raise ValueError(f"slow_area_fraction = {slow_area_fraction!r} violates rule 0 <= s <= 1")
    n_total = int(n_fibres)
    total = sum(TARGET_AREA_UM2.values()) * (n_total / sum(N_FIBRES.values()))
    n_slow = int(round(n_total * s))
    n_slow = min(max(n_slow, 1 if s > 0 else 0), n_total - (1 if s < 1 else 0))
    counts = {t: c for t, c in (("fast", n_total - n_slow), ("slow", n_slow)) if c > 0}
    areas = {t: total * (s if t == "slow" else 1.0 - s) for t in counts}
    for t, f in (area_scale or {}).items():
        if t not in TARGET_AREA_UM2:
            raise ValueError(f"area_scale: unknown fibre type {t!r}; types {sorted(TARGET_AREA_UM2)}")
        if not (np.isfinite(f) and f > 0):
            raise ValueError(f"area_scale[{t}] = {f!r} violates rule > 0")
        if t in areas:
            areas[t] *= float(f)
    return counts, areas


def make_synthetic_labels(pixel_size_um: float = DEFAULT_PIXEL_UM, seed: int = DEFAULT_SEED,
                          jitter: float = 0.15, area_spread: float = 0.2, boundary_wobble: float = 0.03,
                          max_iter: int = 400, rtol: float = 2e-4, n_fibres: dict | None = None,
                          target_area_um2: dict | None = None, arrangement: str = "intermingled"):
    """Generate the synthetic label image.

    Parameters
    ----------
    pixel_size_um : pixel edge, um
    seed : seed of :func:`numpy.random.default_rng`
    jitter : seed jitter, fraction of the lattice spacing (standard deviation)
    area_spread : standard deviation of log(fibre area / type mean)
    boundary_wobble : relative amplitude of each harmonic (modes 2-5) of the bundle outline
    max_iter, rtol : weight iteration limit and per-fibre relative area tolerance
    n_fibres, target_area_um2 : fibres per type and per-type total areas (default the source bundle's 9 fast /
        10 slow, 12,752.3 / 13,765.0 um^2; 19 fibres in all; see :func:`composition`); the fibre
        count must be a centred hexagonal number (7, 19, 37, 61, 91, 127, 169, ...: the seeds' rings)
    arrangement : 'intermingled' (random types, redrawn until every fibre has a neighbour of
        the other type, where the composition allows; best of 2000 draws otherwise) or
        'clustered' (the slow fibres on the seeds nearest one side of the bundle)

    Returns
    -------
    labels : (n, n) int32 image (row 0 at the top), fibre ids 1..n_fibres, background 0
    fibre_types : fibre id -> 'fast' or 'slow'
    """
    n_fib = dict(N_FIBRES if n_fibres is None else n_fibres)
    areas = dict(TARGET_AREA_UM2 if target_area_um2 is None else target_area_um2)
    if set(n_fib) != set(areas):
        raise ValueError(f"make_synthetic_labels: n_fibres {n_fib} must name the types of target_area_um2 "
                         f"{sorted(areas)}")
    n_rings = hex_ring_count(sum(n_fib.values()))
    if arrangement not in ("intermingled", "clustered"):
        raise ValueError(f"arrangement = {arrangement!r}: choose 'intermingled' or 'clustered'")
    rng = np.random.default_rng(seed)
    n_total = sum(n_fib.values())
    total_um2 = sum(areas.values())
    spacing = np.sqrt(2.0 * total_um2 / n_total / np.sqrt(3.0))
    seeds = hex_seeds(spacing, n_rings)
    seeds = seeds + rng.normal(0.0, jitter * spacing, seeds.shape)
    kinds = np.array([t for t in ("fast", "slow") if t in n_fib for _ in range(n_fib[t])])
    if arrangement == "clustered":
        types = np.empty(n_total, dtype=kinds.dtype)
        order = np.argsort(seeds[:, 0] + 1e-3 * seeds[:, 1])      # slow from the left (-x) side
        n_slow = n_fib.get("slow", 0)
        types[order[:n_slow]] = "slow"
        types[order[n_slow:]] = "fast"
    else:
        # intermingled types: random draw, redrawn until no fibre has only its own type around it
        near = np.linalg.norm(seeds[:, None] - seeds[None], axis=-1) < 1.3 * spacing
        np.fill_diagonal(near, False)
        best, best_n = None, -1
        for _ in range(2000):
            types = rng.permutation(kinds)
            n_mixed = int((near & (types[None, :] != types[:, None])).any(axis=1).sum())
            if n_mixed == n_total:
                break
            if n_mixed > best_n:
                best, best_n = types, n_mixed
        else:
            types = best
    target = np.empty(n_total)
    for t in n_fib:
        sel = types == t
        f = np.exp(rng.normal(0.0, area_spread, sel.sum()))
        target[sel] = areas[t] * f / f.sum()
    # irregular outline r(theta) = R0 (1 + sum a_m cos(m theta + phi_m)) of the exact total area
    modes = np.arange(2, 6)
    amp = boundary_wobble * rng.uniform(0.3, 1.0, modes.size)
    phase = rng.uniform(0.0, 2 * np.pi, modes.size)
    theta = np.linspace(0, 2 * np.pi, 4096, endpoint=False)
    wob = 1.0 + (amp[:, None] * np.cos(modes[:, None] * theta + phase[:, None])).sum(0)
    R0 = np.sqrt(total_um2 / (0.5 * np.mean(wob ** 2) * 2 * np.pi))
    half = R0 * (1 + amp.sum()) + 4 * pixel_size_um
    n = int(np.ceil(2 * half / pixel_size_um))
    c = (np.arange(n) + 0.5) * pixel_size_um - 0.5 * n * pixel_size_um
    X, Y = np.meshgrid(c, -c)                        # row 0 at the top, y up
    th = np.arctan2(Y, X)
    r_out = R0 * (1.0 + (amp[:, None, None] * np.cos(modes[:, None, None] * th + phase[:, None, None])).sum(0))
    inside = np.hypot(X, Y) <= r_out
    P = np.column_stack([X[inside], Y[inside]])
    px2 = pixel_size_um ** 2
    # two half Lloyd steps keep jittered seeds from crowding
    for _ in range(2):
        owner = np.argmin(((P[:, None, :] - seeds[None]) ** 2).sum(-1), axis=1)
        cnt = np.bincount(owner, minlength=n_total)
        cen = np.column_stack([np.bincount(owner, P[:, k], n_total) for k in (0, 1)]) / cnt[:, None]
        seeds = 0.5 * (seeds + cen)
    # power-diagram weights, per-cell step halved whenever its area error changes sign
    d2 = ((P[:, None, :] - seeds[None]) ** 2).sum(-1)
    w = np.zeros(n_total)
    gain = np.full(n_total, 0.5)
    err_old = np.zeros(n_total)
    for _ in range(max_iter):
        owner = np.argmin(d2 - w, axis=1)
        area = np.bincount(owner, minlength=n_total) * px2
        err = target - area
        if np.abs(err / target).max() < rtol:
            break
        flip = err * err_old < 0
        gain = np.where(flip, 0.5 * gain, np.minimum(1.1 * gain, 1.0))
        w += gain * err
        err_old = err
    labels = np.zeros((n, n), dtype=np.int32)
    labels[inside] = owner + 1
    return labels, {i + 1: str(types[i]) for i in range(n_total)}
