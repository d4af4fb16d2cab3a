"""Conforming-mesh reference solutions: cracks as slits in a gmsh mesh, P2 displacement.

A rectangle [x0, x1] × [y0, y1] with circular holes (voids with a meshed wall) and polyline
cracks. The cracks are curves of the mesh, made into slits (duplicated nodes) by gmsh's
Crack plugin; a crack end is classified from the geometry as

- a *tip* (inside the material): the faces meet there, the node is not duplicated;
- a *mouth* on the outer boundary or on a hole wall: the node is duplicated;
- a *junction* on another crack's interior (T-junction): three sectors meet there.

Two cracks may cross at interior points (X-junction: four sectors). Linear elasticity
(Eq. (2)/(5) of the paper, total stress, tension positive, no body force)

    ∫_Ω σ(ε(u)) : ε(v) dΩ = Σ_sides ∫ (σ0·n + t_side)·v dΓ − Σ_cracks ∫ p_k n·v dΓ
                            − Σ_holes ∫ p_h n·v dΓ,

on a P2 (by default) vector Lagrange space, solved by LU (MUMPS). Stress-intensity factors
at every tip by the domain-form interaction integral with the Williams auxiliary fields
(:class:`InteractionIntegral`, deliberately independent of the XFEM's ``forms/sif.py``),
the J-integral as a cross-check, and the opening and slip along each crack
(:func:`opening`). SI units throughout (m, Pa).

Only the geometry is built on rank 0 (gmsh); the mesh is distributed with
``dolfinx.io.gmsh.model_to_mesh``, the integrals are summed over ranks.
"""

from __future__ import annotations

import graphlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import dolfinx.io.gmsh
import gmsh
import numpy as np
import ufl
from dolfinx import fem, mesh as dmesh
from dolfinx.fem.petsc import LinearProblem
from mpi4py import MPI
from scipy.spatial import cKDTree

from dolfrac.forms.elasticity import Material, linear_elastic

__all__ = [
    "SIDES", "Hole", "Crack", "Geometry", "Tip", "MeshSizes", "CrackMesh", "Supports", "Loads",
    "ElasticProblem", "SIF", "InteractionIntegral", "Opening",
    "end_kinds", "crossings", "slit_order", "tips", "default_radii", "build_mesh", "face_tag", "opening",
]

SIDES = ("left", "right", "bottom", "top")
_SIDE_TAGS = {"left": 1, "right": 2, "bottom": 3, "top": 4}
_HOLE_TAG0 = 11
_SURFACE_TAG = 1
_ROOT = 0


def face_tag(k: int, side: int) -> int:
    """Facet tag of crack k's face on its left (side = +1) or right (side = −1), looking
    along the crack from its first point to its last: 101, 102 for crack 0, 103, 104, ..."""
    return 101 + 2 * k + (0 if side > 0 else 1)


# --- geometry -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Hole:
    """Circular hole (a void with a meshed wall): centre (m), radius (m)."""

    center: tuple[float, float]
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "center", (float(self.center[0]), float(self.center[1])))
        if self.radius <= 0:
            raise ValueError(f"hole radius must be > 0 (got {self.radius})")


@dataclass(frozen=True)
class Crack:
    """Polyline crack through ``points`` (m, ≥ 2, straight segments, kinks allowed)."""

    points: tuple[tuple[float, float], ...]

    def __post_init__(self):
        pts = np.asarray(self.points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ValueError(f"a crack needs >= 2 points (x, y), got {self.points!r}")
        if np.any(np.linalg.norm(np.diff(pts, axis=0), axis=1) == 0):
            raise ValueError("a crack has a zero-length segment")
        object.__setattr__(self, "points", tuple(map(tuple, pts.tolist())))

    @property
    def xy(self) -> np.ndarray:
        """The points as an (n, 2) array (m)."""
        return np.array(self.points)


@dataclass(frozen=True)
class Geometry:
    """Rectangle ``bounds`` = (x0, y0, x1, y1) (m) with ``holes`` and ``cracks``.

    Interior crack points lie strictly inside the material; a crack end lies in the
    material (a tip), on the outer boundary or a hole wall (a mouth), or on the interior
    of another crack (a T-junction). Cracks may cross each other (X-junctions), not
    themselves; two crack ends must not meet (give such a pair as one polyline)."""

    bounds: tuple[float, float, float, float]
    cracks: tuple[Crack, ...] = ()
    holes: tuple[Hole, ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "bounds", tuple(float(b) for b in self.bounds))
        object.__setattr__(self, "cracks", tuple(self.cracks))
        object.__setattr__(self, "holes", tuple(self.holes))
        x0, y0, x1, y1 = self.bounds
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"bounds must be (x0, y0, x1, y1) with x1 > x0, y1 > y0 (got {self.bounds})")
        for h in self.holes:
            c = np.array(h.center)
            if np.any(c - h.radius <= (x0, y0)) or np.any(c + h.radius >= (x1, y1)):
                raise ValueError(f"hole {h} must lie strictly inside the rectangle")
        for i, hi in enumerate(self.holes):
            for hj in self.holes[i + 1:]:
                if np.hypot(*np.subtract(hi.center, hj.center)) <= hi.radius + hj.radius:
                    raise ValueError(f"holes {hi} and {hj} overlap")
        for k, c in enumerate(self.cracks):
            xy = c.xy
            inner = xy[1:-1]
            if len(inner) and not np.all(self.inside(inner)):
                raise ValueError(f"crack {k}: interior points must lie strictly inside the material")
            if np.any(self.inside(xy[[0, -1]], closed=True) == 0):
                raise ValueError(f"crack {k}: an end lies outside the material")
        end_kinds(self)  # refuses ends that meet
        crossings(self)  # refuses self-crossing and overlapping cracks
        try:
            slit_order(self)
        except graphlib.CycleError as exc:
            raise ValueError(f"cracks {exc.args[1]} end on each other: no order to slit them in") from exc

    @property
    def tol(self) -> float:
        """Geometric tolerance (m): 1e-9 of the rectangle's diagonal."""
        x0, y0, x1, y1 = self.bounds
        return 1e-9 * np.hypot(x1 - x0, y1 - y0)

    def inside(self, p, closed: bool = False) -> np.ndarray:
        """Whether the points p (n, 2) lie in the material (open set; ``closed``: the
        boundary and hole walls count as inside, within ``tol``)."""
        p = np.atleast_2d(p)
        t = self.tol if closed else -self.tol
        x0, y0, x1, y1 = self.bounds
        ok = (p[:, 0] >= x0 - t) & (p[:, 0] <= x1 + t) & (p[:, 1] >= y0 - t) & (p[:, 1] <= y1 + t)
        for h in self.holes:
            ok &= np.hypot(*(p - h.center).T) >= h.radius - t
        return ok

    def on_boundary(self, p) -> np.ndarray:
        """Which points p (n, 2) lie on the outer boundary (0), a hole wall (1 + hole
        index) or neither (−1)."""
        p = np.atleast_2d(p)
        x0, y0, x1, y1 = self.bounds
        t = self.tol
        where = np.full(len(p), -1)
        outer = ((np.abs(p[:, 0] - x0) < t) | (np.abs(p[:, 0] - x1) < t)
                 | (np.abs(p[:, 1] - y0) < t) | (np.abs(p[:, 1] - y1) < t))
        where[outer] = 0
        for i, h in enumerate(self.holes):
            where[np.abs(np.hypot(*(p - h.center).T) - h.radius) < t] = 1 + i
        return where


def _segment_distance(p, a, b) -> np.ndarray:
    """Distances (n, m) from points p (n, 2) to the segments [a_j, b_j] (m, 2)."""
    d = b - a
    t = np.einsum("nmk,mk->nm", p[:, None, :] - a[None], d) / np.einsum("mk,mk->m", d, d)
    q = a[None] + np.clip(t, 0, 1)[..., None] * d[None]
    return np.linalg.norm(p[:, None, :] - q, axis=2)


def _on_crack(geo: Geometry, p, k: int) -> bool:
    xy = geo.cracks[k].xy
    return bool(_segment_distance(np.atleast_2d(p), xy[:-1], xy[1:]).min() < geo.tol)


def end_kinds(geo: Geometry) -> list[tuple[str, str]]:
    """Kind of the first and last end of each crack: "tip", "boundary" (outer boundary
    mouth), "hole" (mouth on a hole wall) or "junction" (on another crack's interior)."""
    kinds = []
    ends = [c.xy[[0, -1]] for c in geo.cracks]
    for k, e in enumerate(ends):
        row = []
        for p in e:
            where = geo.on_boundary(p)[0]
            others = [j for j in range(len(geo.cracks)) if j != k and _on_crack(geo, p, j)]
            if any(np.linalg.norm(ends[j] - p, axis=1).min() < geo.tol for j in others):
                raise ValueError(f"crack {k}: an end meets the end of crack {others}; give them as one polyline")
            row.append("boundary" if where == 0 else "hole" if where > 0 else "junction" if others else "tip")
        kinds.append(tuple(row))
    return kinds


def slit_order(geo: Geometry) -> list[int]:
    """Crack indices in the order they are slit: a crack after those its ends lie on
    (the through crack of a T-junction before its stem; see ``_crack_plugin``)."""
    parents = {k: {j for p in c.xy[[0, -1]] for j in range(len(geo.cracks)) if j != k and _on_crack(geo, p, j)}
               for k, c in enumerate(geo.cracks)}
    return list(graphlib.TopologicalSorter(parents).static_order())


def crossings(geo: Geometry) -> np.ndarray:
    """Points (m, 2) where two cracks cross at interior points of both (X-junctions).

    Raises ValueError for a crack crossing itself and for overlapping (collinear) cracks."""
    segs = [(k, i, c.xy[i], c.xy[i + 1]) for k, c in enumerate(geo.cracks) for i in range(len(c.points) - 1)]
    found = []
    for m, (k, i, a, b) in enumerate(segs):
        for l, j, c, d in segs[m + 1:]:
            if k == l and abs(i - j) < 2:
                continue
            r, s = b - a, d - c
            den = r[0] * s[1] - r[1] * s[0]
            if abs(den) < 1e-12 * np.linalg.norm(r) * np.linalg.norm(s):
                if _segment_distance(np.array([c, d]), a[None], b[None]).min() < geo.tol:
                    raise ValueError(f"cracks {k} and {l} overlap")
                continue
            t = ((c - a)[0] * s[1] - (c - a)[1] * s[0]) / den
            u = ((c - a)[0] * r[1] - (c - a)[1] * r[0]) / den
            if -1e-12 <= t <= 1 + 1e-12 and -1e-12 <= u <= 1 + 1e-12:
                if k == l:
                    raise ValueError(f"crack {k} crosses itself")
                x = a + t * r
                is_end = [np.linalg.norm(geo.cracks[q].xy[[0, -1]] - x, axis=1).min() < geo.tol for q in (k, l)]
                if not any(is_end):
                    found.append(x)
    if not found:
        return np.empty((0, 2))
    pts = np.array(found)
    keep = [i for i in range(len(pts)) if np.all(np.linalg.norm(pts[:i] - pts[i], axis=1) > geo.tol)]
    return pts[keep]


@dataclass(frozen=True)
class Tip:
    """A crack tip: crack index, ``end`` (0: first point, 1: last point), position (m),
    unit ``direction`` x₁ (outwards from the crack along its last segment) and ``r_max``
    (m), the largest interaction-integral domain radius: the distance to the nearest
    other crack, hole wall, outer boundary, kink or far end of the tip's own crack."""

    crack: int
    end: int
    position: np.ndarray
    direction: np.ndarray
    r_max: float

    @property
    def normal(self) -> np.ndarray:
        """x₂ = e_z × x₁."""
        return np.array([-self.direction[1], self.direction[0]])


def tips(geo: Geometry) -> list[Tip]:
    """The tips of all cracks, in crack order (first end before last end)."""
    out = []
    x0, y0, x1, y1 = geo.bounds
    for k, kinds in enumerate(end_kinds(geo)):
        for end, kind in enumerate(kinds):
            if kind != "tip":
                continue
            xy = geo.cracks[k].xy if end else geo.cracks[k].xy[::-1]
            p, q = xy[-1], xy[-2]
            d = [np.linalg.norm(p - q), p[0] - x0, x1 - p[0], p[1] - y0, y1 - p[1]]
            d += [np.hypot(*(p - h.center)) - h.radius for h in geo.holes]
            if len(xy) > 2:
                d.append(_segment_distance(p[None], xy[:-2], xy[1:-1]).min())
            d += [_segment_distance(p[None], c.xy[:-1], c.xy[1:]).min()
                  for j, c in enumerate(geo.cracks) if j != k]
            out.append(Tip(k, end, p, (p - q) / np.linalg.norm(p - q), float(min(d))))
    return out


def default_radii(tip: Tip, fractions=(0.3, 0.5, 0.7)) -> list[float]:
    """Interaction-integral domain radii (m): ``fractions`` of the tip's r_max."""
    return [f * tip.r_max for f in fractions]


# --- meshing --------------------------------------------------------------------------------


@dataclass(frozen=True)
class MeshSizes:
    """Element sizes (m): ``h`` far from the cracks, ``h_tip`` at the tips, junctions
    and kinks, ``h_line`` along cracks and hole walls (default h); ``grading`` is the
    size gradient g: the size grows as h(d) = h_tip + g·d with the distance d from the
    nearest tip (and likewise from the lines), up to h. ``scaled(f)`` multiplies every
    size and g by f, so that all elements shrink by f (a new, not nested mesh); for
    convergence studies prefer the nested family ``build_mesh(..., refine=n)``."""

    h: float
    h_tip: float
    h_line: float | None = None
    grading: float = 0.25

    def __post_init__(self):
        if not (0 < self.h_tip <= self.h) or self.grading <= 0 or (self.h_line is not None and self.h_line <= 0):
            raise ValueError(f"sizes must be > 0 with h_tip <= h (got {self})")

    def scaled(self, f: float) -> MeshSizes:
        return MeshSizes(self.h * f, self.h_tip * f, None if self.h_line is None else self.h_line * f,
                         self.grading * f)


@dataclass
class CrackMesh:
    """A distributed slit mesh: ``facet_tags`` carry the outer sides (``tags["left"]``,
    ...), the hole walls (``tags["hole0"]``, ...) and both faces of every crack
    (``face_tag(k, ±1)``, also ``tags["crack0+"]``, ``tags["crack0-"]``);
    ``num_cells`` is the global number of triangles."""

    mesh: dmesh.Mesh
    facet_tags: dmesh.MeshTags
    tags: dict[str, int]
    geometry: Geometry
    sizes: MeshSizes
    num_cells: int


def _occ_model(geo: Geometry) -> None:
    """Rectangle minus the holes, fragmented by the crack segments (rank 0, gmsh)."""
    occ = gmsh.model.occ
    x0, y0, x1, y1 = geo.bounds
    surf = [(2, occ.addRectangle(x0, y0, 0, x1 - x0, y1 - y0))]
    if geo.holes:
        disks = [(2, occ.addDisk(h.center[0], h.center[1], 0, h.radius, h.radius)) for h in geo.holes]
        surf, _ = occ.cut(surf, disks)
    lines = []
    for c in geo.cracks:
        p = [occ.addPoint(x, y, 0) for x, y in c.points]
        lines += [(1, occ.addLine(a, b)) for a, b in zip(p[:-1], p[1:])]
    if lines:
        occ.fragment(surf, lines)
    occ.synchronize()


def _curve_point(tag: int) -> np.ndarray:
    """A point half-way along curve ``tag`` (parametrically)."""
    lo, hi = gmsh.model.getParametrizationBounds(1, tag)
    return np.array(gmsh.model.getValue(1, tag, [0.5 * (lo[0] + hi[0])])[:2])


def _classify_curves(geo: Geometry) -> tuple[dict, dict, dict]:
    """gmsh curves of each side, of each hole and of each crack."""
    sides, holes, cracks = {s: [] for s in SIDES}, {i: [] for i in range(len(geo.holes))}, {}
    x0, y0, x1, y1 = geo.bounds
    t = geo.tol
    for _, tag in gmsh.model.getEntities(1):
        p = _curve_point(tag)
        where = geo.on_boundary(p)[0]
        if where > 0:
            holes[where - 1].append(tag)
        elif where == 0:
            side = ("left" if abs(p[0] - x0) < t else "right" if abs(p[0] - x1) < t
                    else "bottom" if abs(p[1] - y0) < t else "top")
            sides[side].append(tag)
        else:
            k = next((k for k in range(len(geo.cracks)) if _on_crack(geo, p, k)), None)
            if k is None:
                raise RuntimeError(f"gmsh curve {tag} at {p} is neither boundary nor crack")
            cracks.setdefault(k, []).append(tag)
    return sides, holes, cracks


def _singular_points(geo: Geometry) -> np.ndarray:
    """Tips, T- and X-junctions and kinks: where the mesh is graded to h_tip."""
    pts = [t.position for t in tips(geo)]
    for kinds, c in zip(end_kinds(geo), geo.cracks):
        pts += [p for kind, p in zip(kinds, c.xy[[0, -1]]) if kind == "junction"]
        pts += list(c.xy[1:-1])
    pts += list(crossings(geo))
    return np.array(pts).reshape(-1, 2)


def _size_field(geo: Geometry, sizes: MeshSizes, line_curves: list[int]) -> None:
    """Background size: min over Threshold(Distance) from the singular points (h_tip)
    and from the crack and hole curves (h_line), both growing with gradient g to h."""
    fld = gmsh.model.mesh.field
    fields = []
    pts = _singular_points(geo)
    h_line = sizes.h if sizes.h_line is None else min(sizes.h_line, sizes.h)

    def threshold(dist, h0):
        f = fld.add("Threshold")
        fld.setNumber(f, "InField", dist)
        fld.setNumber(f, "SizeMin", h0)
        fld.setNumber(f, "SizeMax", sizes.h)
        fld.setNumber(f, "DistMin", 0.0)
        fld.setNumber(f, "DistMax", max((sizes.h - h0) / sizes.grading, 1e-12))
        return f

    if len(pts):
        vertices = [t for _, t in gmsh.model.getEntities(0)]
        vxy = np.array([gmsh.model.getValue(0, t, [])[:2] for t in vertices])
        tags = [vertices[i] for i in np.unique(cKDTree(vxy).query(pts)[1])]
        d = fld.add("Distance")
        fld.setNumbers(d, "PointsList", tags)
        fields.append(threshold(d, sizes.h_tip))
    if line_curves and h_line < sizes.h:
        d = fld.add("Distance")
        fld.setNumbers(d, "CurvesList", line_curves)
        lengths = [gmsh.model.occ.getMass(1, c) for c in line_curves]
        fld.setNumber(d, "Sampling", int(min(2e4, max(20, 4 * max(lengths) / h_line))))
        fields.append(threshold(d, h_line))
    if fields:
        m = fld.add("Min")
        fld.setNumbers(m, "FieldsList", fields)
        fld.setAsBackgroundMesh(m)
    gmsh.option.setNumber("Mesh.MeshSizeMax", sizes.h)


_MESH_OPTIONS = {"General.Terminal": 0, "Mesh.MeshSizeExtendFromBoundary": 0, "Mesh.MeshSizeFromPoints": 0,
                 "Mesh.MeshSizeFromCurvature": 0, "Mesh.Algorithm": 6}


def _orient(curves: list[int], xy: np.ndarray) -> None:
    """Orient the line elements of crack curves along the polyline (first to last
    point), so that the plugin sees one orientable crack."""
    for c in curves:
        _, _, nodes = gmsh.model.mesh.getElements(1, c)
        a, b = _node_xy(nodes[0][:2])
        d = _segment_distance(((a + b) / 2)[None], xy[:-1], xy[1:])[0].argmin()
        if np.dot(b - a, xy[d + 1] - xy[d]) < 0:
            gmsh.model.mesh.reverse([(1, c)])


def _line_corner_nodes(curves) -> np.ndarray:
    """(n, 2) corner node tags of the line elements of ``curves``."""
    out = []
    for c in curves:
        types, _, nodes = gmsh.model.mesh.getElements(1, c)
        for t, nd in zip(types, nodes):
            nn = gmsh.model.mesh.getElementProperties(t)[3]
            out.append(nd.reshape(-1, nn)[:, :2])
    return np.concatenate(out).astype(np.int64) if out else np.empty((0, 2), np.int64)


def _node_xy(tags) -> np.ndarray:
    """(n, 2) coordinates of the gmsh nodes ``tags``."""
    all_tags, x, _ = gmsh.model.mesh.getNodes()
    row = np.empty(int(all_tags.max()) + 1, dtype=np.int64)
    row[all_tags] = np.arange(len(all_tags))
    return x.reshape(-1, 3)[row[np.asarray(tags, dtype=np.int64)], :2]


def _crack_plugin(curves: list[int], open_nodes) -> None:
    """Slit the physical group of ``curves`` with gmsh's Crack plugin. Its end nodes are
    sealed (not duplicated) unless listed in ``open_nodes``: the plugin's
    OpenBoundaryPhysicalGroup gets the mouths and junction ends, never the tips. The
    open nodes are point elements of a temporary discrete point entity, because after
    an earlier slit a junction node of this crack may be a copy that no geometric
    point holds."""
    group = gmsh.model.addPhysicalGroup(1, curves)
    opened = point = 0
    if len(open_nodes):
        point = gmsh.model.addDiscreteEntity(0)
        gmsh.model.mesh.addElementsByType(point, 15, [], list(map(int, open_nodes)))
        opened = gmsh.model.addPhysicalGroup(0, [point])
    for name, value in (("Dimension", 1), ("PhysicalGroup", group), ("OpenBoundaryPhysicalGroup", opened),
                        ("NormalX", 0), ("NormalY", 0), ("NormalZ", 1), ("NewPhysicalGroup", 0),
                        ("DebugView", 0)):
        gmsh.plugin.setNumber("Crack", name, value)
    gmsh.plugin.run("Crack")
    gmsh.model.removePhysicalGroups([(1, group)] + ([(0, opened)] if opened else []))
    if point:
        gmsh.model.removeEntities([(0, point)])


def _triangle_corners() -> np.ndarray:
    """(n, 3) corner node tags of the triangles (3- or 6-node)."""
    (t,), _, (nodes,) = gmsh.model.mesh.getElements(2)
    return nodes.reshape(-1, gmsh.model.mesh.getElementProperties(t)[3])[:, :3].astype(np.int64)


def _edge_midpoints(edges) -> np.ndarray:
    return 0.5 * (_node_xy(edges[:, 0]) + _node_xy(edges[:, 1]))


def _check_slits(tri, crack_edges, boundary_edges, boundary_nodes, tol) -> None:
    """Check the slit mesh: the edges on one triangle only are exactly the outer and
    hole edges (once) and the crack edges (twice, one per face), and around every crack
    node there are as many node copies as sectors (rays of crack edges, + 1 on the
    outer boundary or a hole wall: 1 at a tip, 2 along a crack, 3 at a T, 4 at an X)."""
    edges = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(edges, axis=0, return_counts=True)
    expected = np.concatenate([_edge_midpoints(boundary_edges), _edge_midpoints(crack_edges)])
    want = np.concatenate([np.ones(len(boundary_edges), int), np.full(len(crack_edges), 2)])
    dist, idx = cKDTree(expected).query(_edge_midpoints(edges[counts == 1]))
    found = np.bincount(idx[dist < tol], minlength=len(want))
    if np.any(dist >= tol) or np.any(found != want):
        raise RuntimeError(f"the slit mesh is torn or closed: {np.sum(dist >= tol)} boundary edges off the "
                           f"boundary and the cracks, {np.sum(found != want)} boundary/crack edges wrong")
    nodes, rays = np.unique(crack_edges, return_counts=True)
    sectors = rays + np.isin(nodes, boundary_nodes)
    tree = cKDTree(_node_xy(np.unique(tri)))
    copies = tree.query_ball_point(_node_xy(nodes), tol, return_length=True)
    bad = copies != sectors
    if np.any(bad):
        raise RuntimeError(f"slit mesh: {np.sum(bad)} crack nodes with the wrong number of copies, e.g. at "
                           f"{_node_xy(nodes[bad][:3]).tolist()} ({copies[bad][:3]} instead of {sectors[bad][:3]})")


def _gmsh_slit_model(geo: Geometry, sizes: MeshSizes, refine: int = 0) -> int:
    """Build, mesh and slit the gmsh model (rank 0) with physical groups for the
    surface, the sides and the holes; return the number of triangles.

    The cracks are slit one at a time in ``slit_order``."""
    _occ_model(geo)
    sides, holes, cracks = _classify_curves(geo)
    surfaces = [t for _, t in gmsh.model.getEntities(2)]
    line_curves = [c for cs in cracks.values() for c in cs] + [c for cs in holes.values() for c in cs]
    _size_field(geo, sizes, line_curves)
    gmsh.model.mesh.generate(2)
    for _ in range(refine):
        gmsh.model.mesh.refine()
    if geo.holes:
        gmsh.model.mesh.setOrder(2)
    for k, curves in cracks.items():
        _orient(curves, geo.cracks[k].xy)
    boundary_edges = _line_corner_nodes([c for cs in (*sides.values(), *holes.values()) for c in cs])
    crack_edges = _line_corner_nodes([c for cs in cracks.values() for c in cs])
    tip_xy = np.array([t.position for t in tips(geo)]).reshape(-1, 2)
    for k in slit_order(geo):
        ends, n = np.unique(_line_corner_nodes(cracks[k]), return_counts=True)
        ends = ends[n == 1]
        is_tip = (np.linalg.norm(_node_xy(ends)[:, None] - tip_xy[None], axis=2).min(axis=1) < geo.tol
                  if len(tip_xy) else np.zeros(len(ends), bool))
        _crack_plugin(cracks[k], ends[~is_tip])
    tri = _triangle_corners()
    _check_slits(tri, crack_edges, boundary_edges, np.unique(boundary_edges), geo.tol)
    gmsh.model.addPhysicalGroup(2, surfaces, _SURFACE_TAG)
    for s, cs in sides.items():
        gmsh.model.addPhysicalGroup(1, cs, _SIDE_TAGS[s], name=s)
    for i, cs in holes.items():
        gmsh.model.addPhysicalGroup(1, cs, _HOLE_TAG0 + i, name=f"hole{i}")
    gmsh.model.mesh.renumberNodes()  # the plugin leaves gaps; model_to_mesh wants 1..N
    return len(tri)


def _crack_face_tags(msh: dmesh.Mesh, geo: Geometry, known: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exterior facets not in ``known`` (sides, holes) are crack faces: each is given the
    tag of its crack and side (the side of its cell's midpoint)."""
    tdim = msh.topology.dim
    msh.topology.create_connectivity(tdim - 1, tdim)
    facets = np.setdiff1d(dmesh.exterior_facet_indices(msh.topology), known)
    if not geo.cracks:
        if len(facets):
            raise RuntimeError(f"{len(facets)} untagged boundary facets")
        return facets, np.empty(0, np.int32)
    f2c = msh.topology.connectivity(tdim - 1, tdim)
    cells = np.array([f2c.links(f)[0] for f in facets], dtype=np.int32)
    mid_f = dmesh.compute_midpoints(msh, tdim - 1, facets)[:, :2]
    mid_c = dmesh.compute_midpoints(msh, tdim, cells)[:, :2]
    seg_a = np.concatenate([c.xy[:-1] for c in geo.cracks])
    seg_b = np.concatenate([c.xy[1:] for c in geo.cracks])
    owner = np.concatenate([np.full(len(c.points) - 1, k) for k, c in enumerate(geo.cracks)])
    d = _segment_distance(mid_f, seg_a, seg_b)
    j = d.argmin(axis=1)
    if np.any(d[np.arange(len(facets)), j] > 10 * geo.tol):
        raise RuntimeError("boundary facets off the outer boundary, the holes and the cracks")
    t = seg_b[j] - seg_a[j]
    v = mid_c - mid_f
    side = np.where(t[:, 0] * v[:, 1] - t[:, 1] * v[:, 0] > 0, 1, -1)
    values = np.array([face_tag(k, s) for k, s in zip(owner[j], side)], dtype=np.int32)
    return facets, values


def build_mesh(geo: Geometry, sizes: MeshSizes, comm: MPI.Comm = MPI.COMM_WORLD, refine: int = 0) -> CrackMesh:
    """Mesh ``geo`` with gmsh on rank 0 (graded towards the tips, ``refine`` times split
    uniformly, each triangle in four: a nested family), slit the cracks and distribute
    the mesh over ``comm``. With holes the triangles are 6-node (curved walls), else
    3-node. Raises RuntimeError if the slit mesh fails its check (``_check_slits``)."""
    owns = comm.rank == _ROOT and not gmsh.isInitialized()
    if owns:
        gmsh.initialize(interruptible=False)
    result, error = None, None
    try:
        if comm.rank == _ROOT:
            saved = {k: gmsh.option.getNumber(k) for k in (*_MESH_OPTIONS, "Mesh.MeshSizeMax")}
            for k, v in _MESH_OPTIONS.items():
                gmsh.option.setNumber(k, v)
            gmsh.model.add("dolfrac_conforming")
            try:
                result = _gmsh_slit_model(geo, sizes, refine)
            except Exception as exc:  # re-raised on every rank below
                error = exc
            for k, v in saved.items():
                gmsh.option.setNumber(k, v)
        result, error = comm.bcast((result, error), root=_ROOT)
        if error is not None:
            raise error
        data = dolfinx.io.gmsh.model_to_mesh(gmsh.model if comm.rank == _ROOT else None, comm, _ROOT, gdim=2)
    finally:
        if comm.rank == _ROOT and gmsh.isInitialized():
            if "dolfrac_conforming" in gmsh.model.list():
                gmsh.model.setCurrent("dolfrac_conforming")
                gmsh.model.remove()
            if owns:
                gmsh.finalize()
    msh, ft = data.mesh, data.facet_tags
    facets, values = _crack_face_tags(msh, geo, ft.indices)
    idx = np.concatenate([ft.indices, facets])
    val = np.concatenate([ft.values, values]).astype(np.int32)
    order = np.argsort(idx)
    tags = dmesh.meshtags(msh, msh.topology.dim - 1, idx[order].astype(np.int32), val[order])
    names = {s: _SIDE_TAGS[s] for s in SIDES} | {f"hole{i}": _HOLE_TAG0 + i for i in range(len(geo.holes))}
    for k in range(len(geo.cracks)):
        names |= {f"crack{k}+": face_tag(k, 1), f"crack{k}-": face_tag(k, -1)}
    return CrackMesh(msh, tags, names, geo, sizes, result)


# --- elasticity -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Supports:
    """Displacement constraints (structure only; values are in ``Loads``).

    ``rollers``: (side, component) pairs, u_component = 0 on that side (0: x, 1: y);
    ``points``: ((x, y), components) pairs, those components of u = 0 at the mesh node
    nearest to (x, y) (m; not on a crack, where nodes are duplicated);
    ``prescribed``: sides where u = ``Loads.displacement`` (e.g. the exact far field)."""

    rollers: tuple[tuple[str, int], ...] = ()
    points: tuple[tuple[tuple[float, float], tuple[int, ...]], ...] = ()
    prescribed: tuple[str, ...] = ()

    def __post_init__(self):
        bad = [s for s, _ in self.rollers if s not in SIDES] + [s for s in self.prescribed if s not in SIDES]
        if bad:
            raise ValueError(f"unknown sides {bad}; choose from {SIDES}")


@dataclass(frozen=True)
class Loads:
    """Loads (Pa, tension positive). ``sigma0``: stress tensor (2×2) whose traction
    σ0·n acts on all four sides (in-situ or remote stress); ``tractions``: side → extra
    traction (tx, ty); ``crack_pressure``/``hole_pressure``: pressure on the faces of
    each crack / the wall of each hole, in order (missing entries are 0);
    ``displacement``: u(x) (m) on the ``Supports.prescribed`` sides, a function of the
    points x (2, n) returning (2, n)."""

    sigma0: tuple = ((0.0, 0.0), (0.0, 0.0))
    tractions: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    crack_pressure: tuple[float, ...] = ()
    hole_pressure: tuple[float, ...] = ()
    displacement: Callable[[np.ndarray], np.ndarray] | None = None


class ElasticProblem:
    """Linear elasticity on a ``CrackMesh`` (P``degree`` vector Lagrange), weak form

        ∫ σ(u):ε(v) dΩ = Σ_sides ∫ (σ0·n + t)·v dΓ − Σ_k p_k ∫_{faces k} n·v dΓ − Σ_h p_h ∫_{wall h} n·v dΓ,

    σ = λ tr(ε) I + 2με (plane stress: λ → 2λμ/(λ + 2μ)), n the outward normal. The
    material constants and every load are ``fem.Constant``s: ``solve`` with other values
    reuses the compiled forms. LU (MUMPS) through ``LinearProblem``."""

    def __init__(self, cm: CrackMesh, material: Material, supports: Supports = Supports(), degree: int = 2):
        self.cm, self.material, self.supports = cm, material, supports
        msh = cm.mesh
        self.V = fem.functionspace(msh, ("Lagrange", degree, (2,)))
        self.u = fem.Function(self.V, name="u")
        self.E, self.nu = fem.Constant(msh, material.E), fem.Constant(msh, material.nu)
        self.sigma0 = fem.Constant(msh, np.zeros((2, 2)))
        self.traction = {s: fem.Constant(msh, np.zeros(2)) for s in SIDES}
        self.crack_pressure = [fem.Constant(msh, 0.0) for _ in cm.geometry.cracks]
        self.hole_pressure = [fem.Constant(msh, 0.0) for _ in cm.geometry.holes]
        self.sigma = linear_elastic(self.E, self.nu, material.plane)
        self.u_prescribed = fem.Function(self.V)
        self._bcs = self._dirichlet()
        v, w = ufl.TestFunction(self.V), ufl.TrialFunction(self.V)
        # P2 on straight cells: degree 2 is exact; curved (hole) cells get 4
        qd = 2 * (degree - 1) + (2 if msh.geometry.cmaps[0].degree > 1 else 0)
        dx = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": qd})
        ds = ufl.Measure("ds", domain=msh, subdomain_data=cm.facet_tags)
        n = ufl.FacetNormal(msh)
        a = ufl.inner(self.sigma(ufl.sym(ufl.grad(w))), ufl.sym(ufl.grad(v))) * dx
        L = sum(ufl.dot(ufl.dot(self.sigma0, n) + self.traction[s], v) * ds(cm.tags[s]) for s in SIDES)
        for k, p in enumerate(self.crack_pressure):
            L -= p * ufl.dot(n, v) * (ds(face_tag(k, 1)) + ds(face_tag(k, -1)))
        for i, p in enumerate(self.hole_pressure):
            L -= p * ufl.dot(n, v) * ds(cm.tags[f"hole{i}"])
        self._problem = LinearProblem(
            a, L, bcs=self._bcs, u=self.u, petsc_options_prefix=f"dolfrac_conforming_{id(self)}_",
            petsc_options={"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"})

    def _dirichlet(self) -> list:
        """Rollers, point constraints and the prescribed sides."""
        cm, V = self.cm, self.V
        fdim = cm.mesh.topology.dim - 1
        bcs = []
        zero = np.float64(0.0)
        for side, comp in self.supports.rollers:
            dofs = fem.locate_dofs_topological(V.sub(comp), fdim, cm.facet_tags.find(cm.tags[side]))
            bcs.append(fem.dirichletbc(zero, dofs, V.sub(comp)))
        x = cm.mesh.geometry.x[:, :2]
        comm = cm.mesh.comm
        for point, comps in self.supports.points:
            d = np.linalg.norm(x - point, axis=1) if len(x) else np.array([np.inf])
            near = comm.allreduce((float(d.min()), comm.rank), op=MPI.MIN)
            target = x[d.argmin()] if comm.rank == near[1] else None
            target = comm.bcast(target, root=near[1])
            for comp in comps:
                Vc, _ = V.sub(comp).collapse()
                dofs = fem.locate_dofs_geometrical(
                    (V.sub(comp), Vc), lambda y: np.linalg.norm(y[:2].T - target, axis=1) < 1e-12 * (1 + np.abs(target).max()))
                bcs.append(fem.dirichletbc(zero, dofs[0], V.sub(comp)))
        if self.supports.prescribed:
            facets = np.concatenate([cm.facet_tags.find(cm.tags[s]) for s in self.supports.prescribed])
            bcs.append(fem.dirichletbc(self.u_prescribed, fem.locate_dofs_topological(V, fdim, facets)))
        return bcs

    def solve(self, loads: Loads, material: Material | None = None) -> fem.Function:
        """Solve for ``loads`` (and new E, ν of the same plane, if given); returns u (m)."""
        if material is not None:
            if material.plane != self.material.plane:
                raise ValueError("a new material must keep the plane (strain/stress) of the problem")
            self.material = material
            self.E.value, self.nu.value = material.E, material.nu
        geo = self.cm.geometry
        if len(loads.crack_pressure) > len(geo.cracks) or len(loads.hole_pressure) > len(geo.holes):
            raise ValueError("more pressures than cracks/holes")
        self.sigma0.value[:] = np.asarray(loads.sigma0, dtype=float)
        for s in SIDES:
            self.traction[s].value[:] = loads.tractions.get(s, (0.0, 0.0))
        for c, p in zip(self.crack_pressure, np.pad(np.asarray(loads.crack_pressure, float), (0, len(geo.cracks) - len(loads.crack_pressure)))):
            c.value = p
        for c, p in zip(self.hole_pressure, np.pad(np.asarray(loads.hole_pressure, float), (0, len(geo.holes) - len(loads.hole_pressure)))):
            c.value = p
        if self.supports.prescribed:
            if loads.displacement is None:
                raise ValueError("Supports.prescribed needs Loads.displacement")
            self.u_prescribed.interpolate(lambda x: loads.displacement(x[:2]))
        self._problem.solve()
        self.u.x.scatter_forward()
        return self.u


# --- stress-intensity factors ---------------------------------------------------------------


@dataclass(frozen=True)
class SIF:
    """K_I, K_II (Pa·m^½) from the interaction integral and J (J/m²) over the domain of
    radius R (m) around one tip; ``J_from_K`` = (K_I² + K_II²)/E'."""

    R: float
    KI: float
    KII: float
    J: float
    J_from_K: float


class InteractionIntegral:
    """Domain-form interaction and J-integrals at the tips of a solved ``ElasticProblem``.

    Tip frame: x₁ = tip direction, x₂ = e_z × x₁, r, θ ∈ (−π, π] (the crack faces behind
    the tip are θ = ±π). Weight q = (1 − r²/R²)² for r < R, 0 outside. With the Williams
    fields of K^aux = 1 (mode I or II),

        I = ∫_A (σ_ij u^aux_i,1 + σ^aux_ij u_i,1 − σ_ik ε^aux_ik δ_1j) q,_j dA − ∫_{Γ±} t·u^aux_,1 q dΓ,
        K = E' I / 2,       J = ∫_A (σ_ij u_i,1 − W δ_1j) q,_j dA − ∫_{Γ±} t·u_,1 q dΓ,

    t = −p n the traction of the pressurised faces (the auxiliary fields are traction free
    there; the face term of I is integrated in closed form, ``_face_term``, that of J by
    quadrature). The area terms use ``quadrature_degree`` on the cells meeting the disk.
    The faces inside the disk must be straight and no other crack, hole or side may
    reach it: R < ``Tip.r_max``. Positive K_II: the +x₂ face slides towards +x₁ relative
    to the other (pure mode II kinks by −70.5°). Tip, direction, radius and mode are
    ``fem.Constant``s: the forms, built per tip for the cells of its disk, compile once."""

    def __init__(self, problem: ElasticProblem, quadrature_degree: int = 8):
        self.problem = problem
        msh = problem.cm.mesh
        self.tip = fem.Constant(msh, np.zeros(2))
        self.e1 = fem.Constant(msh, np.array([1.0, 0.0]))
        self.R = fem.Constant(msh, 1.0)
        self.mode = fem.Constant(msh, np.array([1.0, 0.0]))  # weights of the mode I / II fields
        self.qd = quadrature_degree
        self._x = ufl.SpatialCoordinate(msh)

    def _frame(self):
        e1 = self.e1
        e2 = ufl.as_vector([-e1[1], e1[0]])
        d = self._x - self.tip
        return e1, e2, ufl.dot(d, e1), ufl.dot(d, e2)

    def _kolosov(self):
        p = self.problem
        mu = p.E / (2 * (1 + p.nu))
        kappa = 3 - 4 * p.nu if p.material.plane == "strain" else (3 - p.nu) / (1 + p.nu)
        return mu, kappa

    def aux_displacement(self):
        """Williams displacement (K^aux = 1; weights ``mode`` of modes I and II) in global axes:
        u₁ = f[c_I cos(θ/2)(κ − 1 + 2 sin²(θ/2)) + c_II sin(θ/2)(κ + 1 + 2 cos²(θ/2))],
        u₂ = f[c_I sin(θ/2)(κ + 1 − 2 cos²(θ/2)) − c_II cos(θ/2)(κ − 1 − 2 sin²(θ/2))], f = √(r/2π)/2μ."""
        e1, e2, x1, x2 = self._frame()
        r, th = ufl.sqrt(x1**2 + x2**2), ufl.atan2(x2, x1)
        mu, kappa = self._kolosov()
        f = ufl.sqrt(r / (2 * np.pi)) / (2 * mu)
        s, c = ufl.sin(th / 2), ufl.cos(th / 2)
        cI, cII = self.mode[0], self.mode[1]
        u1 = f * (cI * c * (kappa - 1 + 2 * s**2) + cII * s * (kappa + 1 + 2 * c**2))
        u2 = f * (cI * s * (kappa + 1 - 2 * c**2) - cII * c * (kappa - 1 - 2 * s**2))
        return u1 * e1 + u2 * e2

    def _weight(self):
        d = self._x - self.tip
        rr = ufl.dot(d, d) / self.R**2
        return ufl.conditional(ufl.lt(rr, 1.0), (1 - rr) ** 2, 0.0)

    def _forms(self, tip: Tip, cells: np.ndarray):
        """Forms of I (area terms) and J (area and face terms) over ``cells``."""
        p, cm = self.problem, self.problem.cm
        msh = cm.mesh
        u = p.u
        gu, sig = ufl.grad(u), p.sigma(ufl.sym(ufl.grad(u)))
        ua = self.aux_displacement()
        sa = p.sigma(ufl.sym(ufl.grad(ua)))
        q = self._weight()
        gq = ufl.grad(q)
        e1 = self.e1
        dx = ufl.Measure("dx", domain=msh, subdomain_data=[(1, cells)], metadata={"quadrature_degree": self.qd})
        ds = ufl.Measure("ds", domain=msh, subdomain_data=cm.facet_tags, metadata={"quadrature_degree": self.qd})
        n = ufl.FacetNormal(msh)
        t = -p.crack_pressure[tip.crack] * n
        I = (ufl.dot(ufl.grad(ua) * e1, sig * gq) + ufl.dot(gu * e1, sa * gq)
             - ufl.inner(sig, ufl.sym(ufl.grad(ua))) * ufl.dot(e1, gq)) * dx(1)
        W = 0.5 * ufl.inner(sig, ufl.sym(gu))
        J = (ufl.dot(gu * e1, sig * gq) - W * ufl.dot(e1, gq)) * dx(1)
        for side in (1, -1):
            J -= ufl.dot(t, gu * e1) * q * ds(face_tag(tip.crack, side))
        return fem.form(I), fem.form(J)

    def _face_term(self, tip: Tip, R: float) -> float:
        """The crack-face term of I for mode I, in closed form (uniform pressure p on
        straight faces: on both, −t·u^aux_,1 = p(κ + 1)/(4μ√(2πr)), and
        ∫₀^R r^(−½) q dr = (64/45)√R): p(κ + 1)(32/45)√R/(μ√(2π)). Gauss quadrature of
        the r^(−½) integrand would leave ~0.3 % in K_I on the meshes used here; mode II
        has no face term (t ⟂ x₁)."""
        m = self.problem.material
        p = float(self.problem.crack_pressure[tip.crack].value)
        return p * (m.kappa + 1) * 32 / 45 * np.sqrt(R) / (m.shear_modulus * np.sqrt(2 * np.pi))

    def _disk_cells(self, tip: Tip, R: float) -> np.ndarray:
        """Owned cells that meet the disk of radius R around the tip."""
        msh = self.problem.cm.mesh
        cells = np.arange(msh.topology.index_map(msh.topology.dim).size_local, dtype=np.int32)
        mid = dmesh.compute_midpoints(msh, msh.topology.dim, cells)[:, :2]
        h = msh.h(msh.topology.dim, cells)
        return cells[np.linalg.norm(mid - tip.position, axis=1) < R + h]

    def evaluate(self, tip: Tip, radii) -> list[SIF]:
        """K_I, K_II and J at ``tip`` for each domain radius in ``radii`` (m)."""
        if max(radii) >= tip.r_max:
            raise ValueError(f"domain radius {max(radii)} m reaches another crack, hole, side or kink "
                             f"(r_max = {tip.r_max} m)")
        comm = self.problem.cm.mesh.comm
        fI, fJ = self._forms(tip, self._disk_cells(tip, max(radii)))
        self.tip.value[:] = tip.position
        self.e1.value[:] = tip.direction
        m = self.problem.material
        out = []
        for R in radii:
            self.R.value = R
            K = []
            for mode, face in (((1.0, 0.0), self._face_term(tip, R)), ((0.0, 1.0), 0.0)):
                self.mode.value[:] = mode
                K.append((comm.allreduce(fem.assemble_scalar(fI), op=MPI.SUM) + face) * m.E_prime / 2)
            J = comm.allreduce(fem.assemble_scalar(fJ), op=MPI.SUM)
            out.append(SIF(R, K[0], K[1], J, (K[0] ** 2 + K[1] ** 2) / m.E_prime))
        return out


# --- opening --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Opening:
    """Displacement jump across a crack at arc length ``s`` (m, from its first point):
    ``normal`` = (u_left − u_right)·n (opening, > 0 when the faces separate) and
    ``slip`` = (u_left − u_right)·t (m), t the segment direction, n = e_z × t, left and
    right looking from the first point to the last. The samples are the P2 nodes of
    the faces; at an X-junction the two sides of the other crack give two samples."""

    s: np.ndarray
    normal: np.ndarray
    slip: np.ndarray


def _face_samples(problem: ElasticProblem, k: int, side: int):
    """(facet midpoint, key of the node pair's position on the facet, dof global index,
    dof value) of the P``degree`` dofs on crack k's face ``side``, owned cells only."""
    cm, V = problem.cm, problem.V
    msh = cm.mesh
    tdim = msh.topology.dim
    msh.topology.create_connectivity(tdim - 1, tdim)
    msh.topology.create_connectivity(tdim, tdim - 1)
    f2c, c2f = msh.topology.connectivity(tdim - 1, tdim), msh.topology.connectivity(tdim, tdim - 1)
    n_owned = msh.topology.index_map(tdim).size_local
    facets = cm.facet_tags.find(face_tag(k, side))
    facets = facets[np.array([f2c.links(f)[0] < n_owned for f in facets], dtype=bool)]
    X = V.tabulate_dof_coordinates()[:, :2]
    layout = V.dofmap.dof_layout
    bs = V.dofmap.index_map_bs
    values = problem.u.x.array.reshape(-1, bs)
    glob = V.dofmap.index_map.local_to_global
    mids, pts, gids, vals = [], [], [], []
    for f, m in zip(facets, dmesh.compute_midpoints(msh, tdim - 1, facets)[:, :2]):
        c = f2c.links(f)[0]
        local = int(np.flatnonzero(c2f.links(c) == f)[0])
        dofs = V.dofmap.cell_dofs(c)[layout.entity_closure_dofs(tdim - 1, local)]
        mids.append(np.repeat(m[None], len(dofs), axis=0))
        pts.append(X[dofs])
        gids.append(glob(dofs.astype(np.int32)))
        vals.append(values[dofs])
    empty = (np.empty((0, 2)), np.empty((0, 2)), np.empty(0, np.int64), np.empty((0, 2)))
    local = tuple(np.concatenate(a) if a else e for a, e in zip((mids, pts, gids, vals), empty))
    parts = msh.comm.allgather(local)
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(4))


def opening(problem: ElasticProblem, k: int) -> Opening:
    """Opening and slip along crack k of the solved ``problem`` (see ``Opening``)."""
    geo = problem.cm.geometry
    xy = geo.cracks[k].xy
    m_l, x_l, g_l, u_l = _face_samples(problem, k, 1)
    m_r, x_r, g_r, u_r = _face_samples(problem, k, -1)
    # pair the left and right dofs at the same point of the same facet position
    scale = np.abs(xy).max() + 1.0
    key_r = cKDTree(np.hstack([m_r, x_r]) / scale)
    dist, j = key_r.query(np.hstack([m_l, x_l]) / scale)
    if np.any(dist > 1e-9):
        raise RuntimeError(f"crack {k}: faces do not match")
    pairs = np.unique(np.stack([g_l, g_r[j]], axis=1), axis=0, return_index=True)[1]
    x, jump = x_l[pairs], u_l[pairs] - u_r[j[pairs]]
    seg = _segment_distance(x, xy[:-1], xy[1:]).argmin(axis=1)
    t = (xy[seg + 1] - xy[seg]) / np.linalg.norm(xy[seg + 1] - xy[seg], axis=1)[:, None]
    s0 = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    s = s0[seg] + np.einsum("ij,ij->i", x - xy[seg], t)
    normal = t[:, 0] * jump[:, 1] - t[:, 1] * jump[:, 0]
    slip = np.einsum("ij,ij->i", jump, t)
    order = np.argsort(s, kind="stable")
    return Opening(s[order], normal[order], slip[order])
