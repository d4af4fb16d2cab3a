"""Level-set-cut quadrature: cut cells, conforming sub-cells and the integration mesh.

Design (``docs/architecture.md``: a cut region, not a copy of the mesh). The integration mesh M_cut holds
only the *cut region*: the background cells that are cut by a crack or a cavity
boundary, contain a tip, or lie in the support of an enriched node. Each such cell is
split into sub-triangles that conform to every discontinuity in it; sub-cells inside a
cavity are dropped. Cells outside the cut region are integrated on the background mesh
itself, so the ~all uncut cells are never copied (no 80k-cell ``create_mesh``, no
identity rows of P for them) and FFCx's standard rules on both meshes are the cut
quadrature. Sub-cells live on the rank that owns their parent; M_cut shares vertices
between sub-cells of one rank (so crack facets, including crack segments that run
along a background edge, are interior facets for ``dS``) and none across ranks
(nothing on M_cut needs ghosts: its fields are images of background fields under P).

Splitting rule (robustness): a cell is cut by the infinite *lines* of the crack
segments that touch it, by the line through each tip normal to the crack, and by the
chord of a cavity boundary in each of its ``cavity_levels``-times subdivided children.
Extra cuts are harmless (they only refine the quadrature). A polygon vertex within
``SNAP_TOL``·h of a crack line (``GEOM_TOL``·h of another line) is snapped onto it, so
no sliver is created when a crack passes through or near a node or along an edge. Tip sub-cells are fans around the tip, graded
towards it (``tip_levels``) for the √r branch functions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from dolfrac.xfem.geometry import GEOM_TOL, Cavity, Crack

# A vertex closer than SNAP_TOL·h to a crack line is put on it (no sliver sub-cell).
# Snapping wider (1e-2) removed ±1 % mesh noise from the SIFs but made the sub-cell
# sides (from the true crack) disagree with the snapped one, which left the coupled
# fluid system singular; it stays at round-off level until the sides are tracked.
SNAP_TOL = GEOM_TOL


@dataclass
class CutOptions:
    """Sub-triangulation parameters: ``tip_levels`` graded fan levels around a tip,
    ``tip_grading`` the radial ratio per level, ``cavity_levels`` uniform bisection
    levels of a cell cut by a cavity boundary before its chords are taken."""

    tip_levels: int = 2
    tip_grading: float = 0.3
    cavity_levels: int = 2


@dataclass
class CellClassification:
    """Per background cell (local owned cells), what the level sets do to it.

    ``piece[k]``: cells the crack k touches (positive-length intersection with the
    closed triangle); ``tip_cell[t]``: the cell that contains tip t (−1 if none on
    this rank); ``cavity_cut[j]``: cells crossed by the boundary of cavity j;
    ``inside``: cells entirely inside a cavity (dropped); ``area_side[k]``: (n, 2) solid
    areas (outside every cavity) of each cell on the φ_k < 0 and φ_k > 0 sides (m²),
    exact for cells the crack touches (an enrichment whose support is solid on one side
    only would carry no stiffness).
    """

    piece: list[np.ndarray]
    tip_cell: list[int]
    cavity_cut: list[np.ndarray]
    inside: np.ndarray
    area_side: list[np.ndarray]
    solid_area: np.ndarray
    area: np.ndarray


def triangle_area(t: np.ndarray) -> np.ndarray:
    """Signed areas of triangles t (..., 3, 2)."""
    a, b, c = t[..., 0, :], t[..., 1, :], t[..., 2, :]
    return 0.5 * ((b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1])
                  - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0]))


def barycentric(tri: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Barycentric coordinates of points x (n, m, 2) in triangles tri (n, 3, 2)."""
    a = tri[:, 0][:, None, :]
    T = np.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]], axis=2)  # (n, 2, 2)
    rhs = (x - a).transpose(0, 2, 1)  # (n, 2, m)
    l12 = np.linalg.solve(T, rhs).transpose(0, 2, 1)  # (n, m, 2)
    return np.concatenate([1.0 - l12.sum(axis=2, keepdims=True), l12], axis=2)


def segment_clip(tri: np.ndarray, p: np.ndarray, q: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """Length fractions (n, m) of the segments p→q (m, 2) inside the closed triangles
    tri (n, 3, 2), each edge pushed out by tol (n,) times its length (Liang–Barsky)."""
    n, m = len(tri), len(p)
    t0, t1 = np.zeros((n, m)), np.ones((n, m))
    outside = np.zeros((n, m), dtype=bool)
    d = q - p
    orient = np.sign(triangle_area(tri))[:, None]
    for i in range(3):
        a = tri[:, i]
        e = tri[:, (i + 1) % 3] - a
        nrm = np.stack([e[:, 1], -e[:, 0]], axis=1) * orient  # outward (n, 2)
        num = -np.einsum("nmk,nk->nm", p[None, :, :] - a[:, None, :], nrm) \
            + (tol * np.linalg.norm(e, axis=1))[:, None]
        den = nrm @ d.T
        par = np.abs(den) < 1e-300
        outside |= par & (num < 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / np.where(par, 1.0, den)
        t1 = np.where(~par & (den > 0), np.minimum(t1, t), t1)
        t0 = np.where(~par & (den < 0), np.maximum(t0, t), t0)
    return np.where(outside, 0.0, np.maximum(t1 - t0, 0.0))


def _split(poly: np.ndarray, f: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Split a convex polygon (k, 2) by the affine function values f (k,) (already
    snapped: |f| below tolerance set to 0) into its f ≤ 0 and f ≥ 0 parts."""
    if np.all(f >= 0):
        return None, poly
    if np.all(f <= 0):
        return poly, None
    neg, pos = [], []
    k = len(poly)
    for i in range(k):
        j = (i + 1) % k
        if f[i] <= 0:
            neg.append(poly[i])
        if f[i] >= 0:
            pos.append(poly[i])
        if f[i] * f[j] < 0:
            x = poly[i] + f[i] / (f[i] - f[j]) * (poly[j] - poly[i])
            neg.append(x)
            pos.append(x)
    return np.array(neg), np.array(pos)


def _split_all(polys: list[np.ndarray], n: np.ndarray, c: float, tol: float) -> list[np.ndarray]:
    out = []
    for P in polys:
        f = P @ n - c
        f[np.abs(f) < tol] = 0.0
        for part in _split(P, f):
            if part is not None and len(part) >= 3:
                out.append(part)
    return out


def _bisect(tri: np.ndarray, levels: int) -> list[np.ndarray]:
    tris = [tri]
    for _ in range(levels):
        nxt = []
        for t in tris:
            m01, m12, m20 = (t[0] + t[1]) / 2, (t[1] + t[2]) / 2, (t[2] + t[0]) / 2
            nxt += [np.array([t[0], m01, m20]), np.array([m01, t[1], m12]),
                    np.array([m20, m12, t[2]]), np.array([m01, m12, m20])]
        tris = nxt
    return tris


def _cavity_chords(polys: list[np.ndarray], cav: Cavity, tol: float, depth: int = 3):
    """Split polygons by the chord through their two boundary crossings; a polygon
    crossed more than twice is fan-split and bisected (up to ``depth`` times)."""
    out = []
    if not polys:
        return out
    # the crossings of every polygon's edges at once (one call: per polygon it was most
    # of a cavity-cut cell's subdivision)
    P_all = np.concatenate(polys)
    t_all = cav.edge_intersections(P_all, np.concatenate([np.concatenate([P[1:], P[:1]]) for P in polys]))
    ends = np.cumsum([len(P) for P in polys])
    for P, t, end in zip(polys, np.split(t_all, ends[:-1]), ends):
        Q = np.concatenate([P[1:], P[:1]])
        i, j = np.nonzero(np.isfinite(t))
        pts = P[i] + t[i, j, None] * (Q[i] - P[i])
        if len(pts) == 2 and np.linalg.norm(pts[1] - pts[0]) > tol:
            d = pts[1] - pts[0]
            n = np.array([-d[1], d[0]]) / np.linalg.norm(d)
            out += _split_all([P], n, n @ pts[0], tol)
        elif len(pts) > 2 and depth > 0:
            sub = []
            for t in _fan(P, 0):
                sub += _bisect(t, 1)
            out += _cavity_chords(sub, cav, tol, depth - 1)
        else:
            out.append(P)
    return out


def _fan(P: np.ndarray, apex: int) -> list[np.ndarray]:
    k = len(P)
    return [np.array([P[apex], P[(apex + i) % k], P[(apex + i + 1) % k]]) for i in range(1, k - 1)]


def _graded_fan(t: np.ndarray, levels: int, s: float) -> list[np.ndarray]:
    """Triangle (T, B, C) with apex T = tip, refined geometrically towards T."""
    out = []
    for _ in range(levels):
        T, B, C = t
        B1, C1 = T + s * (B - T), T + s * (C - T)
        out += [np.array([B1, B, C]), np.array([B1, C, C1])]
        t = np.array([T, B1, C1])
    return out + [t]


def subdivide_cell(tri: np.ndarray, lines: list[tuple[np.ndarray, float]], tips: list[np.ndarray],
                   cavities: list[Cavity], opts: CutOptions, splits=()) -> np.ndarray:
    """Conforming sub-triangles (k, 3, 2) of one background triangle ``tri``.

    ``lines``: (unit normal n, offset c) of each crack line f = n·x − c touching the
    cell; ``tips``: (tip point, crack normal) strictly inside it; ``splits``: (point,
    crack normal) to cut through normal to the crack; ``cavities``: cavities whose
    boundary crosses it. Sub-cells inside a cavity are dropped.
    """
    h = np.max(np.linalg.norm(tri - np.roll(tri, 1, axis=0), axis=1))
    tol = GEOM_TOL * h
    polys = _bisect(tri, opts.cavity_levels) if cavities else [tri]
    for n, c in lines:
        polys = _split_all(polys, n, c, SNAP_TOL * h)
    for T, n in list(tips) + list(splits):
        t = np.array([n[1], -n[0]])
        polys = _split_all(polys, t, t @ T, tol)
    for cav in cavities:
        polys = _cavity_chords(polys, cav, tol)
        if polys:
            solid = cav.levelset(np.array([P.mean(axis=0) for P in polys])) > 0.0
            polys = [P for P, keep in zip(polys, solid) if keep]
    out = []
    for P in polys:
        apex = 0
        tip_here = None
        for T, _ in tips:
            d = np.linalg.norm(P - T, axis=1)
            if d.min() < tol:
                apex, tip_here = int(np.argmin(d)), T
        for t in _fan(P, apex):
            if tip_here is not None and opts.tip_levels > 0:
                out += _graded_fan(t, opts.tip_levels, opts.tip_grading)
            else:
                out.append(t)
    if not out:
        return np.empty((0, 3, 2))
    sub = np.array(out)
    area = triangle_area(sub)
    keep = np.abs(area) > 1e-14 * abs(triangle_area(tri[None])[0])
    sub = sub[keep]
    flip = triangle_area(sub) < 0
    sub[flip] = sub[flip][:, [0, 2, 1]]
    return sub


class CavityCache:
    """Cavity cuts do not change from step to step: keep, per cavity, the cut-cell
    mask, the solid areas, and the sub-cells of the cells only a cavity cuts."""

    def __init__(self):
        self.masks: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.subcells: dict[tuple, np.ndarray] = {}

    @staticmethod
    def key(cav: Cavity) -> tuple:
        return (*cav.center.tolist(), cav.A, cav.B, cav.angle)

    @staticmethod
    def subcell_key(cell: int, opts: CutOptions, cavities) -> tuple:
        """The key of the sub-cells of ``cell`` cut by ``cavities`` alone with ``opts``."""
        return (int(cell), opts.tip_levels, opts.tip_grading, opts.cavity_levels,
                *(CavityCache.key(cav) for cav in cavities))


def _cavity_masks(cells_x, centroid, diam, cav: Cavity, cache: CavityCache | None = None):
    """(cut, inside, solid area) of every cell for one cavity; the sub-cells of the cut
    cells (default ``CutOptions``) are kept in ``cache`` for ``build_subcells``."""
    chi_c = cav.levelset(centroid)
    near = np.abs(chi_c) <= diam
    cut = np.zeros(len(cells_x), dtype=bool)
    for c in np.nonzero(near)[0]:
        cut[c] = _touches(cav, cells_x[c])
    solid = np.abs(triangle_area(cells_x))
    opts = CutOptions()
    for c in np.nonzero(cut)[0]:
        sub = subdivide_cell(cells_x[c], [], [], [cav], opts)
        if cache is not None:
            cache.subcells[CavityCache.subcell_key(c, opts, [cav])] = sub
        solid[c] = np.abs(triangle_area(sub)).sum() if len(sub) else 0.0
    return cut, (chi_c < 0) & ~cut, solid


def classify(cells_x: np.ndarray, cracks: list[Crack], cavities: list[Cavity], tips: list,
             cache: CavityCache | None = None) -> CellClassification:
    """Classify background cells (vertex coordinates ``cells_x`` (n, 3, 2)) for the
    cracks, cavities and (singular) ``tips``.

    Candidate cells are prefiltered by the distance of their centroid to the crack
    polyline or cavity boundary (vectorised); the exact tests run only on them.
    """
    n = len(cells_x)
    area = np.abs(triangle_area(cells_x))
    centroid = cells_x.mean(axis=1)
    diam = np.max(np.linalg.norm(cells_x - np.roll(cells_x, 1, axis=1), axis=2), axis=1)
    cavity_cut = []
    inside = np.zeros(n, dtype=bool)
    solid = area.copy()
    for cav in cavities:
        key = CavityCache.key(cav)
        if cache is None or key not in cache.masks:
            res = _cavity_masks(cells_x, centroid, diam, cav, cache)
            if cache is not None:
                cache.masks[key] = res
        cut, ins, sol = cache.masks[key] if cache is not None else res
        inside |= ins
        solid = np.minimum(solid, sol)
        cavity_cut.append(cut)
    solid[inside] = 0.0
    piece, tip_cell, area_side = [], [], []
    for k, crack in enumerate(cracks):
        phi_c = crack.signed_distance(centroid)
        cand = np.nonzero(np.abs(phi_c) <= diam)[0]
        touched = np.zeros(n, dtype=bool)
        a, b = crack.segments
        tol = GEOM_TOL * diam[cand]
        frac = segment_clip(cells_x[cand], a, b, tol)
        touched[cand] = np.any(frac * np.linalg.norm(b - a, axis=1)[None, :] > tol[:, None], axis=1)
        piece.append(touched)
        sides = np.zeros((n, 2))
        sides[np.arange(n), (phi_c > 0).astype(int)] = solid
        cut_cells = np.nonzero(touched & ~inside)[0]
        for c, lines in zip(cut_cells, crack_lines_of_cells(crack, cells_x[cut_cells])):
            cavs = [cav for j, cav in enumerate(cavities) if cavity_cut[j][c]]
            sub = subdivide_cell(cells_x[c], lines, [], cavs,
                                 CutOptions(0, 0.3, CutOptions.cavity_levels if cavs else 0))
            s = crack.signed_distance(sub.mean(axis=1)) > 0
            ar = np.abs(triangle_area(sub))
            sides[c] = [ar[~s].sum(), ar[s].sum()]
        area_side.append(sides)
    for tip in tips:
        near = np.nonzero(np.linalg.norm(centroid - tip.position, axis=1) <= diam)[0]
        inside_tip = _cells_containing(cells_x[near], tip.position)
        tip_cell.append(int(near[inside_tip[0]]) if len(inside_tip) else -1)
    return CellClassification(piece, tip_cell, cavity_cut, inside, area_side, solid, area)


def crack_lines(crack: Crack, tri: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """(unit normal, offset) of the lines of crack segments that touch triangle tri."""
    return crack_lines_of_cells(crack, tri[None])[0]


def crack_lines_of_cells(crack: Crack, tris: np.ndarray) -> list[list[tuple[np.ndarray, float]]]:
    """``crack_lines`` of each triangle of tris (n, 3, 2), clipped all at once (one
    ``segment_clip`` call: per cell it was half the time of the classification)."""
    h = np.max(np.linalg.norm(tris - np.roll(tris, 1, axis=1), axis=2), axis=1)
    tol = GEOM_TOL * h
    a, b = crack.segments
    L = np.linalg.norm(b - a, axis=1)
    d = (b - a) / L[:, None]
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)
    c = np.einsum("sk,sk->s", n, a)
    hit = segment_clip(tris, a, b, tol) * L[None, :] > tol[:, None]
    return [[(n[s], c[s]) for s in np.nonzero(row)[0]] for row in hit]


def _cells_containing(cells_x: np.ndarray, p: np.ndarray) -> np.ndarray:
    if len(cells_x) == 0:
        return np.empty(0, dtype=int)
    lam = barycentric(cells_x, np.broadcast_to(p, (len(cells_x), 1, 2)).copy())[:, 0, :]
    return np.nonzero(np.all(lam >= -1e-12, axis=1))[0]


@dataclass
class SubCells:
    """The sub-triangulation of the cut region on this rank.

    ``x`` (nv, 2) unique vertices; ``cells`` (nc, 3) vertex indices; ``parent`` (nc,)
    local background cell of each sub-cell."""

    x: np.ndarray
    cells: np.ndarray
    parent: np.ndarray


def repeated_vertex(cells: np.ndarray) -> np.ndarray:
    """Whether each triangle (n, 3 vertex indices) names a vertex twice (no area)."""
    return (cells[:, 0] == cells[:, 1]) | (cells[:, 1] == cells[:, 2]) | (cells[:, 0] == cells[:, 2])


def build_subcells(cells_x: np.ndarray, region: np.ndarray, cls: CellClassification,
                   cracks: list[Crack], cavities: list[Cavity], tips: list, opts: CutOptions,
                   cache: CavityCache | None = None, splits=()) -> SubCells:
    """Sub-triangulate the background cells ``region`` (local indices).

    ``tips``: the active tips (``levelset.Tip``);
    ``splits``: (point, crack) pairs: the cell containing the point is also cut by the
    line through it normal to the crack, so that the point is a sub-cell vertex
    (e.g. an injection point, which must be a fluid node).
    Cells that nothing cuts are kept whole. Vertices are merged within a rank
    (KD-tree, tolerance GEOM_TOL·h).
    """
    tri_list, parents = [], []
    tip_by_cell: dict[int, list] = {}
    for t in tips:
        # every cell that holds the tip gets its fan, not only ``cls.tip_cell`` (the first
        # found by the same test): a tip on a node or an edge (a structured mesh, a step of
        # exactly one cell) is in several, and which came first depended on the cell order
        # (the two tips of a symmetric crack differed by 3e-5 in K_I, 4 ranks from serial)
        for c in region[_cells_containing(cells_x[region], t.position)]:
            tip_by_cell.setdefault(int(c), []).append((t.position, t.normal))
    split_by_cell: dict[int, list] = {}
    for p, crack in splits:
        _, g = crack.signed_distance_gradient(np.asarray(p, float)[None])
        for c in region[_cells_containing(cells_x[region], np.asarray(p, float))]:
            split_by_cell.setdefault(int(c), []).append((np.asarray(p, float), g[0]))
    lines_of = {}  # (crack, cell) -> crack_lines
    for k, cr in enumerate(cracks):
        on = region[cls.piece[k][region]]
        lines_of.update(zip(((k, int(c)) for c in on), crack_lines_of_cells(cr, cells_x[on])))
    for c in region:
        lines = [ln for k in range(len(cracks)) if cls.piece[k][c] for ln in lines_of[(k, int(c))]]
        cavs = [cav for j, cav in enumerate(cavities) if cls.cavity_cut[j][c]]
        tps = tip_by_cell.get(int(c), [])
        spl = split_by_cell.get(int(c), [])
        if cavs and not (lines or tps or spl) and cache is not None:
            key = CavityCache.subcell_key(c, opts, cavs)
            if key not in cache.subcells:
                cache.subcells[key] = subdivide_cell(cells_x[c], [], [], cavs, opts)
            sub = cache.subcells[key]
        elif lines or tps or cavs or spl:
            sub = subdivide_cell(cells_x[c], lines, tps, cavs, opts, spl)
        else:
            sub = cells_x[c][None]
            if triangle_area(sub)[0] < 0:
                sub = sub[:, [0, 2, 1]]
        tri_list.append(sub)
        parents.append(np.full(len(sub), c, dtype=np.int32))
    if not tri_list:
        return SubCells(np.empty((0, 2)), np.empty((0, 3), dtype=np.int64), np.empty(0, dtype=np.int32))
    tris = np.concatenate(tri_list)
    parent = np.concatenate(parents)
    pts = tris.reshape(-1, 2)
    hmin = np.sqrt(np.abs(triangle_area(cells_x[region])).min())
    x, inv = merge_points(pts, GEOM_TOL * hmin * 10)
    cells = inv.reshape(-1, 3).astype(np.int64)
    # a sliver whose vertices merged (a crack within the tolerance of a node or an edge)
    # has no area: it is dropped, and the vertices only it used with it
    # (``dolfinx.mesh.create_mesh`` does not check for repeated vertices: they corrupt the heap)
    keep = ~repeated_vertex(cells)
    if not keep.all():
        used, cells = np.unique(cells[keep], return_inverse=True)
        x, cells, parent = x[used], cells.reshape(-1, 3).astype(np.int64), parent[keep]
    return SubCells(x, cells, parent)


def join_subcells(a: SubCells, b: SubCells, tol: float) -> SubCells:
    """The sub-cells of ``a`` then ``b`` as one triangulation: vertices closer than
    ``tol`` (m) merged, so that sub-cells of neighbouring parents share their edge."""
    x, inv = merge_points(np.vstack([a.x, b.x]), tol)
    cells = inv[np.vstack([a.cells, b.cells + len(a.x)])].astype(np.int64)
    return SubCells(x, cells, np.concatenate([a.parent, b.parent]).astype(np.int32))


def conform_on_cracks(sub: SubCells, cracks: list[Crack], tol: float) -> SubCells:
    """Split every sub-cell whose edge on a crack has a vertex of another sub-cell
    strictly inside it (a hanging node), so that each crack facet has one sub-cell on
    either side and is an interior facet of M_cut.

    The graded fan of a tip that sits on a node or an edge of its cell puts vertices
    along the cell's edges; where the crack runs along such an edge (a tip on a node
    row of a structured mesh) the neighbour cell across it has only the edge's end
    points, and that crack facet was lost (no pressure, flux or contact on the last
    element behind the tip). The sub-cell is replaced by the fan of triangles from its
    opposite vertex through the hanging vertices, in order along the edge. ``tol`` (m):
    distance within which a vertex lies on a crack. Vertex indices are kept."""
    x, cells, parent = sub.x, sub.cells, sub.parent
    if not len(cells):
        return sub
    for crack in cracks:
        on = np.abs(crack.signed_distance(x)) < tol
        if on.sum() < 3:
            continue
        iv = np.nonzero(on)[0]
        s_all = np.full(len(x), np.nan)
        s_all[iv] = crack.arc_length(x[iv])
        order = np.argsort(s_all[iv])
        sv, vid = s_all[iv][order], iv[order]
        out_c, out_p, keep = [], [], np.ones(len(cells), dtype=bool)
        for j in range(3):
            a_, b_ = cells[:, j], cells[:, (j + 1) % 3]
            cand = np.nonzero(on[a_] & on[b_] & keep)[0]
            lo = np.minimum(s_all[a_[cand]], s_all[b_[cand]])
            hi = np.maximum(s_all[a_[cand]], s_all[b_[cand]])
            i0, i1 = np.searchsorted(sv, lo + tol, "right"), np.searchsorted(sv, hi - tol, "left")
            for c, k0, k1 in zip(cand[i1 > i0], i0[i1 > i0], i1[i1 > i0]):  # vertices of the crack inside
                va, vb, vc = cells[c, j], cells[c, (j + 1) % 3], cells[c, (j + 2) % 3]
                mid = 0.5 * (x[va] + x[vb])
                if abs(crack.signed_distance(mid[None])[0]) >= tol:
                    continue  # a chord across a kink, not along the crack
                inner = vid[k0:k1]
                inner = inner[(inner != va) & (inner != vb) & (inner != vc)]  # a sliver's own apex
                # only vertices on the segment va–vb itself
                e = x[vb] - x[va]
                t = (x[inner] - x[va]) @ e / (e @ e)
                on_edge = np.linalg.norm(x[va] + t[:, None] * e - x[inner], axis=1) < tol
                if not on_edge.any():
                    continue
                chain = np.concatenate([[va], inner[on_edge][np.argsort(t[on_edge])], [vb]])
                out_c += [[vc, chain[i], chain[i + 1]] for i in range(len(chain) - 1)]
                out_p += [parent[c]] * (len(chain) - 1)
                keep[c] = False
        if out_c:
            cells = np.vstack([cells[keep], np.array(out_c, dtype=np.int64)])
            parent = np.concatenate([parent[keep], np.array(out_p, dtype=parent.dtype)])
            neg = triangle_area(x[cells]) < 0
            cells[neg] = cells[neg][:, [0, 2, 1]]
    return SubCells(x, cells, parent)


def _touches(cav: Cavity, tri: np.ndarray) -> bool:
    chi = cav.levelset(tri)
    if np.any(chi > 0) and np.any(chi < 0):
        return True
    return bool(np.isfinite(cav.edge_intersections(tri, np.roll(tri, -1, axis=0))).any()) \
        or _cells_containing(tri[None], cav.center).size > 0


def merge_points(pts: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge points closer than tol; returns unique points and the inverse map."""
    tree = cKDTree(pts)
    pairs = tree.query_pairs(tol, output_type="ndarray")
    rep = np.arange(len(pts))
    if len(pairs):
        # union-find by repeated min-propagation (pairs are few and short chains)
        i, j = pairs[:, 0], pairs[:, 1]
        while True:
            lo = np.minimum(rep[i], rep[j])
            changed = (rep[i] != lo) | (rep[j] != lo)
            if not changed.any():
                break
            np.minimum.at(rep, i, lo)
            np.minimum.at(rep, j, lo)
            rep = rep[rep]
    uniq, inv = np.unique(rep, return_inverse=True)
    return pts[uniq], inv
