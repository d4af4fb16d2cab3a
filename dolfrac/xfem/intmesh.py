"""The integration mesh: the level-set-cut quadrature of the cut region as a mesh.

The integration mesh M_cut holds only the *cut region*: the background cells that are
cut by a crack or a cavity boundary, contain a tip, or lie in the support of an
enriched node. Each such cell is split into sub-triangles that conform to every
discontinuity in it (``cut.build_subcells``); sub-cells inside a cavity are dropped.
Cells outside the cut region (the "standard region") are integrated on the
background mesh itself, so FFCx's standard rules on both meshes are the cut
quadrature. Sub-cells live on the rank that owns their parent; M_cut shares vertices
between sub-cells of one rank (so crack facets, including crack segments that run
along a background edge, are interior facets for ``dS``) and none across ranks.

Under MPI a crack can run along a background edge whose two cells are owned by
different ranks (a crack on a node row of a structured mesh, or snapped onto an
edge): neither rank would see both faces, and the pressure, fluid and contact terms
of those facets would be lost (measured before this was handled: K_I 17 % low on
2 ranks for a pressurised crack on a node row). The lower rank therefore also
sub-divides the neighbour's cell (a ghost of the background: ``_facet_partners``)
as *copies*: they give the crack facets on that edge their second side and carry no
cell integral (tag ``kinds.CUT_COPY``), and the higher rank's facet there stays
exterior and untagged, so every face is integrated once.

Tags: the faces of crack k on M_cut (``kinds.face_tag(k)``), outer-boundary facets of M_cut with the background's boundary
ids, the standard-region cells and their boundary facets on the background mesh.
"""

from __future__ import annotations

from dataclasses import dataclass

import basix.ufl
import numpy as np
import ufl
from dolfinx import mesh as dmesh

from dolfrac.xfem import cut
from dolfrac.xfem.background import Background
from dolfrac.xfem.geometry import GEOM_TOL, Geometry
from dolfrac.xfem.kinds import STD_REGION, face_tag


@dataclass
class IntegrationMesh:
    """The cut region as a mesh and the tags of both meshes.

    ``mesh``: M_cut; ``parent`` (nc,): local background cell of each sub-cell;
    ``own`` (nc,): False on the copies of a neighbour rank's cells (module docstring),
    whose parents are ghosts; ``region``: the owned background cells of the cut region;
    ``std_cells``: the others
    (outside every cavity); ``crack_facets[k]`` / ``crack_facet_vertices[k]``: the
    M_cut facets on crack k and their vertices; ``facet_tags``: crack faces and outer
    boundary on M_cut; ``std_cell_tags``, ``std_facet_tags``: the standard region
    and its boundary facets on the background mesh.
    """

    mesh: dmesh.Mesh
    parent: np.ndarray
    own: np.ndarray
    region: np.ndarray
    std_cells: np.ndarray
    crack_facets: dict[int, np.ndarray]
    crack_facet_vertices: dict[int, np.ndarray]
    facet_tags: dmesh.MeshTags
    std_cell_tags: dmesh.MeshTags
    std_facet_tags: dmesh.MeshTags


def _keep_local(comm, nparts, cell_types, cells):
    from dolfinx import graph

    n = sum(len(c) for c in cells) // 3
    return graph.adjacencylist(np.full((n, 1), comm.rank, dtype=np.int32))._cpp_object


def _check_subcells(sub) -> None:
    """Refuse sub-cells that ``create_mesh`` cannot take (it does not check: a vertex index
    out of range corrupts the heap): indices within the vertices, finite coordinates,
    three distinct vertices per cell."""
    c, x = np.asarray(sub.cells), np.asarray(sub.x)
    bad = []
    if c.size and (c.min() < 0 or c.max() >= len(x)):
        bad.append(f"vertex indices in [{c.min()}, {c.max()}] for {len(x)} vertices")
    if not np.all(np.isfinite(x)):
        bad.append(f"{int(np.sum(~np.isfinite(x).all(axis=1)))} vertices with non-finite coordinates")
    if c.size and np.any(cut.repeated_vertex(c)):
        bad.append("cells with a repeated vertex")
    if bad:
        raise RuntimeError("cut sub-cells are invalid (" + "; ".join(bad) + "): the integration mesh "
                           "cannot be built for this geometry")


def build(bg: Background, geo: Geometry, cls: cut.CellClassification, tips: list, enriched_cell: np.ndarray,
          opts: cut.CutOptions, splits=()) -> IntegrationMesh:
    """The integration mesh of the cut region: the cells touched by a crack, cut by a
    cavity, holding a tip, or ``enriched_cell`` (owned cells with an enriched node);
    ``splits``: (point, crack) pairs that must be sub-cell vertices (``cut.build_subcells``)."""
    n = bg.n_owned
    region = enriched_cell.copy()
    for k in range(len(geo.cracks)):
        region |= cls.piece[k][:n]
    for c in cls.cavity_cut:
        region |= c[:n]
    for c in cls.tip_cell:
        if 0 <= c < n:
            region[c] = True
    region &= ~cls.inside[:n]
    region_cells = np.nonzero(region)[0]
    sub = cut.build_subcells(bg.cells_x(), region_cells, cls, geo.cracks, geo.cavities, tips, opts,
                             bg.cavity_cache, splits)
    comm = bg.mesh.comm
    partners = _facet_partners(bg, geo, region_cells) if comm.size > 1 else np.empty(0, np.int64)
    if len(partners):
        pcls = cut.classify(bg.cells_x(partners), geo.cracks, geo.cavities, tips)
        keep = np.nonzero(~pcls.inside)[0]
        psub = cut.build_subcells(bg.cells_x(partners), keep, pcls, geo.cracks, geo.cavities, tips, opts,
                                  None, splits)
        psub.parent = partners[psub.parent].astype(np.int32)
    if len(sub.cells):
        h = np.sqrt(np.abs(cut.triangle_area(bg.cells_x(np.concatenate([region_cells, partners])))).min())
        merge_tol = GEOM_TOL * h * 10  # that of ``cut.build_subcells``
        if len(partners):
            sub = cut.join_subcells(sub, psub, merge_tol)
        # the vertices of crack facets are on the crack to round-off (snapped or cut there):
        # the merging tolerance, not the wider facet test (a crack 1e-7 h off a node row
        # is not on it)
        sub = cut.conform_on_cracks(sub, geo.cracks, merge_tol)
    std_cells = np.nonzero(~region & ~cls.inside[:n])[0].astype(np.int32)
    _check_subcells(sub)
    voff = comm.exscan(len(sub.x)) or 0
    el = ufl.Mesh(basix.ufl.element("Lagrange", "triangle", 1, shape=(2,)))
    cm = dmesh.create_mesh(comm, sub.cells + voff, el, sub.x, partitioner=_keep_local if comm.size > 1 else None)
    coff = comm.exscan(len(sub.cells)) or 0
    order = cm.topology.original_cell_index - coff
    nc = cm.topology.index_map(2).size_local
    assert nc == len(sub.cells) and np.all((order >= 0) & (order < nc)), "cut mesh cells moved rank"
    parent = sub.parent[order]
    own = parent < n  # the copies have ghost parents
    crack_facets, crack_vertices, facet_tags = _crack_and_boundary_tags(bg, geo, cm, parent, own)
    std_cell_tags, std_facet_tags = _standard_region_tags(bg, std_cells)
    return IntegrationMesh(cm, parent, own, region_cells, std_cells, crack_facets, crack_vertices, facet_tags,
                           std_cell_tags, std_facet_tags)


def _crack_tolerance(h: np.ndarray, hmin: float) -> np.ndarray:
    """Distance (m) within which a facet of cells of longest edge h lies on a crack: the
    snapping of ``cut.subdivide_cell``, relative to h, and round-off."""
    return 1.01 * cut.SNAP_TOL * h + 1e3 * GEOM_TOL * hmin


def _facet_partners(bg: Background, geo: Geometry, region_cells: np.ndarray) -> np.ndarray:
    """Ghost background cells (local indices) owned by a higher rank that share an edge
    with an owned cell of the cut region, where a crack may run along that edge (its
    ends within the crack tolerance of the crack's prolonged line, and their arc lengths
    on the crack apart: the edge overlaps the crack, not only its prolongation beyond a
    tip): copied here so that the crack facets on the edge have both sides on one rank
    (module docstring). A superset is harmless: copies carry no cell integral, and only
    their facets on a crack against an owned sub-cell are crack facets."""
    msh = bg.mesh
    n = bg.n_owned
    hmin = bg.hmin  # collective
    cim = msh.topology.index_map(2)
    c2f = msh.topology.connectivity(2, 1).array.reshape(-1, 3)
    f2c = msh.topology.connectivity(1, 2)
    facets = np.unique(c2f[region_cells])
    two = np.diff(f2c.offsets)[facets] == 2
    facets = facets[two]
    cells = np.stack([f2c.array[f2c.offsets[facets]], f2c.array[f2c.offsets[facets] + 1]], axis=1)
    other = cells.max(axis=1)
    ghost = (cells.min(axis=1) < n) & (other >= n)
    facets, other = facets[ghost], other[ghost]
    higher = cim.owners[other - n] > msh.comm.rank
    facets, other = facets[higher], other[higher]
    if not len(facets):
        return np.empty(0, np.int64)
    X = msh.geometry.x[:, :2]
    fx = X[dmesh.entities_to_geometry(msh, 1, facets.astype(np.int32))]  # (m, 2, 2)
    px = bg.cells_x(other)
    tol = 2 * _crack_tolerance(np.max(np.linalg.norm(px - np.roll(px, 1, axis=1), axis=2), axis=1), hmin)
    hit = np.zeros(len(facets), dtype=bool)
    for crack in geo.cracks:
        along = np.all([np.abs(crack.signed_distance(fx[:, j], extend=True)) < tol for j in range(2)], axis=0)
        overlap = np.abs(crack.arc_length(fx[:, 0]) - crack.arc_length(fx[:, 1])) > tol
        hit |= along & overlap
    return np.unique(other[hit]).astype(np.int64)


def _crack_and_boundary_tags(bg: Background, geo: Geometry, cm: dmesh.Mesh, parent: np.ndarray,
                             own: np.ndarray):
    """Crack facets of M_cut per crack (and their vertices), and the facet tags of M_cut:
    crack faces (not between two copies, ``own``), and exterior facets of owned
    sub-cells on a tagged edge of their parent cell."""
    cm.topology.create_connectivity(1, 0)
    cm.topology.create_connectivity(1, 2)
    cm.topology.create_connectivity(2, 1)
    nf = cm.topology.index_map(1).size_local + cm.topology.index_map(1).num_ghosts
    fv = dmesh.entities_to_geometry(cm, 1, np.arange(nf, dtype=np.int32))
    X = cm.geometry.x[:, :2]
    p0, p1 = X[fv[:, 0]], X[fv[:, 1]]
    mid = 0.5 * (p0 + p1)
    f2c = cm.topology.connectivity(1, 2)
    ncell = np.diff(f2c.offsets)
    # a crack facet lies on the crack up to the snapping of cut.subdivide_cell
    # (relative to the longest edge of its parent cell)
    cell0 = f2c.array[f2c.offsets[:-1]]
    par_x = bg.cells_x(parent[cell0])
    h_par = np.max(np.linalg.norm(par_x - np.roll(par_x, 1, axis=1), axis=2), axis=1)
    tol = _crack_tolerance(h_par, bg.hmin)
    facets, values = [], []
    crack_facets: dict[int, np.ndarray] = {}
    crack_vertices: dict[int, np.ndarray] = {}
    f2v = cm.topology.connectivity(1, 0)
    cell1 = np.where(ncell == 2, f2c.array[np.minimum(f2c.offsets[:-1] + 1, len(f2c.array) - 1)], cell0)
    two = (ncell == 2) & (own[cell0] | own[cell1])
    cent = cm.geometry.x[:, :2][cm.geometry.dofmaps[0]].mean(axis=1)
    for k, crack in enumerate(geo.cracks):
        on = (np.abs(crack.signed_distance(mid)) < tol) & (np.abs(crack.signed_distance(p0)) < tol) \
            & (np.abs(crack.signed_distance(p1)) < tol) & two
        # ... and it separates the two sides (not a small sub-cell edge near the crack)
        cand = np.nonzero(on)[0]
        side0 = crack.signed_distance(cent[cell0[cand]]) > 0
        side1 = crack.signed_distance(cent[cell1[cand]]) > 0
        f = cand[side0 != side1]
        crack_facets[k] = f
        crack_vertices[k] = np.unique(f2v.array.reshape(-1, 2)[f].ravel()) if len(f) else np.empty(0, dtype=np.int64)
        facets.append(f)
        values.append(np.full(len(f), face_tag(k), dtype=np.int32))
    ext = np.nonzero((ncell == 1) & own[cell0])[0]
    if len(ext):
        cell_of = f2c.array[f2c.offsets[ext]]
        par = parent[cell_of]
        lam = cut.barycentric(bg.cells_x(par), np.stack([p0[ext], p1[ext]], axis=1))
        on_edge = np.all(np.abs(lam) < 1e-8, axis=1)  # (n, 3): λ_j = 0 at both ends
        has = on_edge.any(axis=1)
        j = np.argmax(on_edge, axis=1)
        tag = bg.edge_tag[par, j]
        sel = has & (tag > 0)
        facets.append(ext[sel])
        values.append(tag[sel])
    f = np.concatenate(facets).astype(np.int32) if facets else np.empty(0, np.int32)
    v = np.concatenate(values).astype(np.int32) if values else np.empty(0, np.int32)
    order = np.argsort(f, kind="stable")
    f, v = f[order], v[order]
    uniq, first = np.unique(f, return_index=True)
    return crack_facets, crack_vertices, dmesh.meshtags(cm, 1, uniq, v[first])


def _standard_region_tags(bg: Background, std_cells: np.ndarray):
    """The standard-region cells and their tagged boundary facets on the background."""
    bgm = bg.mesh
    cell_tags = dmesh.meshtags(bgm, 2, std_cells, np.full(len(std_cells), STD_REGION, dtype=np.int32))
    ft = bg.facet_tags
    if ft is None or not len(ft.indices):
        return cell_tags, dmesh.meshtags(bgm, 1, np.empty(0, np.int32), np.empty(0, np.int32))
    bf2c = bgm.topology.connectivity(1, 2)
    is_std = np.zeros(bgm.topology.index_map(2).size_local + bgm.topology.index_map(2).num_ghosts, bool)
    is_std[std_cells] = True
    keep = is_std[bf2c.array[bf2c.offsets[ft.indices]]]
    return cell_tags, dmesh.meshtags(bgm, 1, ft.indices[keep], ft.values[keep])
