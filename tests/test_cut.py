"""Level-set-cut sub-triangulation (dolfrac.cut): sub-triangles tile their parent,
conform to the discontinuities (no straddling, no slivers, no hanging vertices), tip
fans are graded, cavity cuts remove the right area; cell classification on a small
DOLFINx mesh; vertex merging."""

import numpy as np
import pytest
from mpi4py import MPI

from dolfrac.xfem import cut
from dolfrac.xfem.geometry import GEOM_TOL, Cavity, Crack

TRI = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
TRI2 = np.array([[0.2, -0.1], [1.3, 0.4], [0.1, 1.1]])  # a generic (non-right) triangle


def _area(t):
    return float(np.abs(cut.triangle_area(np.asarray(t)[None] if np.ndim(t) == 2 else t)).sum())


def _sub(tri, cracks=(), tips=(), cavities=(), opts=None):
    lines = [ln for c in cracks for ln in cut.crack_lines(c, tri)]
    tps = [(t.position, t.normal) for t in tips]
    return cut.subdivide_cell(tri, lines, tps, list(cavities), opts or cut.CutOptions())


def _assert_tiles(sub, tri, rel=1e-13):
    """Positive orientation, area sum = parent, all vertices inside the parent."""
    a = cut.triangle_area(sub)
    assert np.all(a > 0), "sub-triangles must be counter-clockwise"
    assert a.sum() == pytest.approx(_area(tri), rel=rel)
    lam = cut.barycentric(np.broadcast_to(tri, (1, 3, 2)).copy(), sub.reshape(1, -1, 2))[0]
    assert lam.min() > -1e-12


def _assert_no_straddle(sub, crack, h, extend=False):
    """The crack never passes through the interior of a sub-triangle: φ has one sign
    at the three vertices, up to the geometric tolerance. In a tip cell use the
    prolonged φ (``extend``): the plain φ jumps sign on the line ahead of the tip,
    which is a cut line too, and is ±|x − x_tip| (not 0) on it."""
    phi = crack.signed_distance(sub.reshape(-1, 2), extend=extend).reshape(-1, 3)
    tol = 10 * GEOM_TOL * h
    straddle = (phi.max(axis=1) > tol) & (phi.min(axis=1) < -tol)
    assert not straddle.any(), f"{straddle.sum()} sub-triangles straddle the crack"


def _assert_conforming(sub, tol=1e-12):
    """No vertex of a sub-triangle lies inside an edge of another (no hanging nodes)."""
    v = np.unique(np.round(sub.reshape(-1, 2), 14), axis=0)
    e = np.concatenate([sub[:, [0, 1]], sub[:, [1, 2]], sub[:, [2, 0]]])  # (ne, 2, 2)
    p, d = e[:, 0], e[:, 1] - e[:, 0]
    L2 = np.einsum("ij,ij->i", d, d)
    w = v[:, None, :] - p[None]
    t = np.einsum("vej,ej->ve", w, d) / L2
    dist = np.linalg.norm(w - t[..., None] * d[None], axis=2)
    hang = (dist < tol) & (t > 1e-9) & (t < 1 - 1e-9)
    assert not hang.any(), f"{hang.sum()} hanging vertices"


def _segment_disk_area(p, q, r):
    """Signed area of triangle (0, p, q) ∩ disk(0, r) (exact: triangles + sectors)."""
    d = q - p
    a, b, c = d @ d, 2 * p @ d, p @ p - r * r
    pts = [p]
    disc = b * b - 4 * a * c
    if disc > 0:
        s = np.sqrt(disc)
        for t in sorted(((-b - s) / (2 * a), (-b + s) / (2 * a))):
            if 0 < t < 1:
                pts.append(p + t * d)
    pts.append(q)
    out = 0.0
    for u, v in zip(pts[:-1], pts[1:]):
        cr = u[0] * v[1] - u[1] * v[0]
        if np.linalg.norm(0.5 * (u + v)) <= r:
            out += 0.5 * cr
        else:
            out += 0.5 * r * r * np.arctan2(cr, u @ v)
    return out


def _tri_ellipse_area(tri, cav):
    """Exact area of triangle ∩ ellipse (affine map of the ellipse to the unit disk)."""
    q = cav.to_local(tri) / (cav.A, cav.B)
    return abs(sum(_segment_disk_area(q[i], q[(i + 1) % 3], 1.0) for i in range(3))) * cav.A * cav.B


def test_disk_area_helper():
    # the reference itself: a triangle inside the disk, a disk inside a triangle
    cav = Cavity.circle((0.0, 0.0), 1.0)
    small = np.array([[0.1, 0.1], [0.3, 0.1], [0.1, 0.4]])
    assert _tri_ellipse_area(small, cav) == pytest.approx(_area(small), rel=1e-14)
    big = np.array([[-10.0, -10.0], [10.0, -10.0], [0.0, 10.0]])
    assert _tri_ellipse_area(big, cav) == pytest.approx(np.pi, rel=1e-14)
    half = np.array([[-5.0, 0.0], [5.0, 0.0], [0.0, 5.0]])  # upper half disk
    assert _tri_ellipse_area(half, cav) == pytest.approx(np.pi / 2, rel=1e-14)


# -- straight cuts --------------------------------------------------------------------

@pytest.mark.parametrize("tri", [TRI, TRI2])
def test_straight_through_cut(tri):
    c = Crack([[-1.0, 0.35], [2.0, 0.45]])
    sub = _sub(tri, [c])
    assert len(sub) >= 3  # a triangle and a quadrilateral (fanned)
    _assert_tiles(sub, tri)
    _assert_no_straddle(sub, c, 1.0)
    _assert_conforming(sub)
    # the two sides hold the exact half-plane areas
    phi_c = c.signed_distance(sub.mean(axis=1))
    a = cut.triangle_area(sub)
    n = np.array([-0.1, 3.0]) / np.hypot(0.1, 3.0)
    ref_pos = _halfplane_area(tri, n, n @ np.array([-1.0, 0.35]))
    assert a[phi_c > 0].sum() == pytest.approx(ref_pos, rel=1e-13)


def _clip_length(tri, p, q):
    """Exact length of the segment p-q inside the closed triangle tri (Liang–Barsky,
    no tolerance)."""
    t0, t1 = 0.0, 1.0
    d = q - p
    sgn = 1.0 if cut.triangle_area(tri[None])[0] > 0 else -1.0
    for i in range(3):
        a, b = tri[i], tri[(i + 1) % 3]
        e = b - a
        n = sgn * np.array([e[1], -e[0]])  # outward normal
        num, den = -(p - a) @ n, d @ n
        if den == 0.0:
            if num < 0:
                return 0.0
            continue
        t = num / den
        if den > 0:
            t1 = min(t1, t)
        else:
            t0 = max(t0, t)
        if t0 >= t1:
            return 0.0
    return (t1 - t0) * np.linalg.norm(d)


def _halfplane_area(tri, n, c):
    """Area of the part of polygon tri with n·x > c (Sutherland–Hodgman clip)."""
    f = tri @ n - c
    out = []
    k = len(tri)
    for i in range(k):
        j = (i + 1) % k
        if f[i] >= 0:
            out.append(tri[i])
        if f[i] * f[j] < 0:
            out.append(tri[i] + f[i] / (f[i] - f[j]) * (tri[j] - tri[i]))
    if len(out) < 3:
        return 0.0
    P = np.array(out)
    return 0.5 * abs(np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1]))


@pytest.mark.parametrize("offset", [0.0, 1e-12, -1e-12, 1e-10])
def test_cut_through_vertex_no_sliver(offset):
    """A crack through (or within GEOM_TOL·h of) a vertex splits the cell into two
    triangles, never into a triangle and a sliver."""
    # through vertex (0, 0) and the midpoint of the opposite edge, shifted by offset
    n = np.array([1.0, -1.0]) / np.sqrt(2)
    c = Crack(np.array([[-0.5, -0.5], [1.0, 1.0]]) + offset * n)
    sub = _sub(TRI, [c])
    _assert_tiles(sub, TRI)
    _assert_no_straddle(sub, c, 1.0)
    _assert_conforming(sub)
    a = cut.triangle_area(sub)
    assert a.min() > 1e-6 * _area(TRI)
    assert len(sub) == 2
    # a crack through two vertices (a diagonal of the cell) does not split it at all
    c2 = Crack([[1.5, -0.5], [-0.5, 1.5]])  # along the hypotenuse
    sub2 = _sub(TRI, [c2])
    assert len(sub2) == 1 and _area(sub2) == pytest.approx(0.5, rel=1e-15)


@pytest.mark.parametrize("shift", [0.0, 1e-11])
def test_crack_along_edge_no_split(shift):
    c = Crack([[-1.0, shift], [2.0, shift]])  # along the edge y = 0
    assert cut.crack_lines(c, TRI), "a crack along an edge touches the cell"
    sub = _sub(TRI, [c])
    assert len(sub) == 1
    _assert_tiles(sub, TRI)
    # the sub-cell is the parent itself (up to the snap of GEOM_TOL·h)
    np.testing.assert_allclose(np.sort(sub[0], axis=0), np.sort(TRI, axis=0), atol=1e-10)


def test_crack_grazing_cell_from_outside_does_not_touch():
    c = Crack([[-1.0, -1e-3], [2.0, -1e-3]])
    assert cut.crack_lines(c, TRI) == []
    # and a crack that stops before reaching the cell does not touch it either
    assert cut.crack_lines(Crack([[-1.0, 0.3], [-0.01, 0.3]]), TRI) == []


# -- kinks and tips -------------------------------------------------------------------

def test_kinked_crack_kink_inside_cell():
    c = Crack([[-1.0, 0.2], [0.3, 0.3], [0.45, 1.5]])  # kink at (0.3, 0.3) inside TRI
    lines = cut.crack_lines(c, TRI)
    assert len(lines) == 2
    sub = _sub(TRI, [c])
    _assert_tiles(sub, TRI)
    _assert_no_straddle(sub, c, 1.0)
    _assert_conforming(sub)
    # the kink is a vertex of the sub-triangulation
    assert np.min(np.linalg.norm(sub.reshape(-1, 2) - [0.3, 0.3], axis=1)) < 1e-14
    # the positive (left) side is the polygon entry → kink → exit → (0, 1)
    entry = np.array([0.0, 0.2 + 0.1 / 1.3])  # segment 0 crosses x = 0
    s1 = 0.4 / 1.35  # segment 1 from the kink, direction (0.15, 1.2), meets x + y = 1
    exit_ = np.array([0.3 + 0.15 * s1, 0.3 + 1.2 * s1])
    P = np.array([entry, [0.3, 0.3], exit_, [0.0, 1.0]])
    left = 0.5 * abs(np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1]))
    phi = c.signed_distance(sub.mean(axis=1))
    a = cut.triangle_area(sub)
    assert a[phi > 0].sum() == pytest.approx(left, rel=1e-13)
    assert a[phi < 0].sum() == pytest.approx(0.5 - left, rel=1e-13)
    for X in (entry, exit_):  # crossings of the cell boundary are vertices
        assert np.min(np.linalg.norm(sub.reshape(-1, 2) - X, axis=1)) < 1e-14


@pytest.mark.parametrize("tri,pts", [
    (TRI, [[-1.0, 0.3], [0.3, 0.3]]),
    (TRI2, [[-1.0, 0.1], [0.45, 0.4]]),
    (TRI2, [[-0.5, 1.5], [0.2, 0.8], [0.5, 0.35]]),  # kinked, tip in the cell
])
def test_tip_cell_graded_fan(tri, pts):
    c = Crack(pts, tip_start=False)
    (tip,) = c.tips()
    assert cut._cells_containing(tri[None], tip.position).size == 1
    for p in c.points[1:-1]:  # the kink of the kinked case is inside the cell too
        assert cut._cells_containing(tri[None], p).size == 1
    opts = cut.CutOptions(tip_levels=2, tip_grading=0.3)
    sub = _sub(tri, [c], [tip], opts=opts)
    _assert_tiles(sub, tri)
    _assert_no_straddle(sub, c, 1.0, extend=True)
    _assert_conforming(sub)
    v = sub.reshape(-1, 3, 2)
    at_tip = np.min(np.linalg.norm(v - tip.position, axis=2), axis=1) < 1e-14
    assert at_tip.sum() >= 3, "the tip is a vertex of the fan"
    # grading: each fan triangle (T, B, C) of the ungraded fan keeps only its inner
    # s^levels copy at the tip, so the tip triangles hold s^(2·levels) of their area
    sub0 = _sub(tri, [c], [tip], opts=cut.CutOptions(tip_levels=0))
    _assert_tiles(sub0, tri)
    at_tip0 = np.min(np.linalg.norm(sub0 - tip.position, axis=2), axis=1) < 1e-14
    assert at_tip0.sum() == at_tip.sum()
    assert cut.triangle_area(sub[at_tip]).sum() == pytest.approx(0.3**4 * cut.triangle_area(sub0[at_tip0]).sum(),
                                                                 rel=1e-12)
    if len(pts) == 2:  # a straight crack: the four wedges at the tip fill the cell
        assert cut.triangle_area(sub[at_tip]).sum() == pytest.approx(0.3**4 * _area(tri), rel=1e-12)
    # the line normal to the crack through the tip is honoured (ψ has one sign)
    psi = ((sub.reshape(-1, 2) - tip.position) @ tip.direction).reshape(-1, 3)
    assert not ((psi.max(axis=1) > 1e-12) & (psi.min(axis=1) < -1e-12)).any()
    assert len(sub0) + 2 * 2 * at_tip0.sum() == len(sub)  # two triangles more per level and fan triangle


# -- cavity cuts ----------------------------------------------------------------------

@pytest.mark.parametrize("cav", [Cavity.circle((0.0, 0.0), 0.5), Cavity((0.1, -0.05), 0.7071, 0.3536, 0.4)],
                         ids=["circle", "rotated-ellipse"])
def test_cavity_cut_area(cav):
    """Cells with h ≈ R/20 crossed by the boundary: solid area = parent − exact cavity
    part within 1e-3 of the parent area, and no kept sub-cell lies inside."""
    h = 0.05 * min(cav.A, cav.B)
    rng = np.random.default_rng(4)
    bp = cav.boundary_points(41)[:-1]
    n_cut = 0
    for p in bp:
        for _ in range(3):
            ang = 2 * np.pi * rng.random()
            base = h * np.array([[0.0, 0.0], [1.0, 0.0], [0.4, 0.9]])
            R = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
            tri = p + (base - base.mean(axis=0) + h * rng.uniform(-0.3, 0.3, 2)) @ R.T
            if not cut._touches(cav, tri):
                continue
            n_cut += 1
            sub = _sub(tri, cavities=[cav])
            parent = _area(tri)
            exact = parent - _tri_ellipse_area(tri, cav)
            got = float(cut.triangle_area(sub).sum()) if len(sub) else 0.0
            assert np.all(cut.triangle_area(sub) > 0)
            assert abs(got - exact) <= 1e-3 * parent, (got, exact, parent)
            # kept sub-cells are outside the cavity up to the chord sagitta (no
            # sub-cell inside is kept; the chords cut the arc's caps)
            assert np.all(cav.levelset(sub.mean(axis=1)) > -1e-2 * h)
            # the boundary's crossings of the parent edges are vertices of the sub-cells
            for i in range(3):
                for t in cav.segment_intersections(tri[i], tri[(i + 1) % 3]):
                    X = tri[i] + t * (tri[(i + 1) % 3] - tri[i])
                    assert np.min(np.linalg.norm(sub.reshape(-1, 2) - X, axis=1)) < 1e-12
    assert n_cut > 60


def test_cavity_crack_and_tip_in_one_cell():
    cav = Cavity.circle((0.0, -2.0), 2.05)  # boundary crosses TRI near y = 0.05
    c = Crack([[-1.0, 0.4], [0.3, 0.45]], tip_start=False)
    (tip,) = c.tips()
    sub = _sub(TRI, [c], [tip], [cav])
    exact = 0.5 - _tri_ellipse_area(TRI, cav)
    assert cut.triangle_area(sub).sum() == pytest.approx(exact, rel=2e-3)
    _assert_no_straddle(sub, c, 1.0, extend=True)
    assert np.all(cav.levelset(sub.mean(axis=1)) > -1e-3)
    # the tip is a vertex of the sub-triangulation
    assert np.min(np.linalg.norm(sub.reshape(-1, 2) - tip.position, axis=1)) < 1e-14


# -- classification on a DOLFINx mesh -------------------------------------------------

@pytest.fixture(scope="module")
def square_cells():
    from dolfinx import mesh as dmesh

    msh = dmesh.create_unit_square(MPI.COMM_SELF, 8, 8, dmesh.CellType.triangle, diagonal=dmesh.DiagonalType.right)
    x = msh.geometry.x[:, :2]
    cells = msh.geometry.dofmaps[0]
    return x[cells]


def test_classify_crack(square_cells):
    cx = square_cells
    c = Crack([[0.11, 0.47], [0.63, 0.52]])
    tips = c.tips()
    cls = cut.classify(cx, [c], [], tips)
    n = len(cx)
    area = np.abs(cut.triangle_area(cx))
    np.testing.assert_allclose(cls.area, area, rtol=1e-15)
    # touched cells = cells with a positive-length intersection (exact clip)
    hit = np.array([_clip_length(t, c.points[0], c.points[1]) > 1e-12 for t in cx])
    assert 8 < hit.sum() < n
    np.testing.assert_array_equal(cls.piece[0], hit)
    # tip cells contain the tips
    assert len(cls.tip_cell) == 2
    for t, c_t in zip(tips, cls.tip_cell):
        assert c_t >= 0 and cls.piece[0][c_t]
        l = cut.barycentric(cx[c_t][None], t.position[None, None])[0, 0]
        assert l.min() > -1e-12
    # side areas: exact half-plane split of every touched cell, all-one-side elsewhere
    sides = cls.area_side[0]
    np.testing.assert_allclose(sides.sum(axis=1), area, rtol=1e-12)
    d = (c.points[1] - c.points[0]) / c.length
    nn = np.array([-d[1], d[0]])
    for k in np.nonzero(hit)[0]:
        assert sides[k, 1] == pytest.approx(_halfplane_area(cx[k], nn, nn @ c.points[0]), rel=1e-10)
        assert sides[k].min() > 0
    pos = c.signed_distance(cx[~hit].mean(axis=1)) > 0
    np.testing.assert_array_equal(sides[~hit][pos, 0], 0.0)
    np.testing.assert_array_equal(sides[~hit][~pos, 1], 0.0)
    assert not cls.inside.any()
    np.testing.assert_allclose(cls.solid_area, area, rtol=1e-15)


def _edge_cells(cx, x0, x1, y):
    """Cells with an edge on the grid line y inside x0 < x < x1 (positive-length contact)."""
    out = np.zeros(len(cx), bool)
    for i, t in enumerate(cx):
        on = np.abs(t[:, 1] - y) < 1e-14
        if on.sum() == 2:
            xm = t[on, 0].mean()
            out[i] = x0 < xm < x1
    return out


def test_classify_crack_along_mesh_edges(square_cells):
    """A crack on the grid line y = 0.5 from node to node: the cells on both sides
    of it touch the crack, with all their area on one side."""
    cx = square_cells
    c = Crack([[0.125, 0.5], [0.75, 0.5]])
    cls = cut.classify(cx, [c], [], c.tips())
    expected = _edge_cells(cx, 0.125, 0.75, 0.5)
    assert expected.sum() == 10
    assert np.all(cls.piece[0][expected])
    sides = cls.area_side[0]
    touched = cls.piece[0]
    # every touched cell lies on one side of the crack line, all its area there
    assert np.all(np.min(sides[touched], axis=1) == 0.0)
    ymin = cx[:, :, 1].min(axis=1)
    above = ymin >= 0.5 - 1e-14
    np.testing.assert_allclose(sides[touched & above, 1], cls.area[touched & above], rtol=1e-14)
    np.testing.assert_allclose(sides[touched & ~above, 0], cls.area[touched & ~above], rtol=1e-14)
    # both tips are at nodes: each tip cell has the tip as a vertex
    for t, ct in zip(c.tips(), cls.tip_cell):
        assert np.min(np.linalg.norm(cx[ct] - t.position, axis=1)) < 1e-14


@pytest.mark.xfail(strict=True, reason="cut.classify/crack_lines count a crack that only touches a cell at a "
                   "vertex as a positive-length intersection (inflated clip >= 2·tol vs threshold tol)")
def test_classify_vertex_contact_is_not_a_piece(square_cells):
    """``piece[k]``: cells with a *positive-length* intersection with the crack. A
    cell that meets the crack at one vertex only does not qualify."""
    tri = np.array([[0.0, 0.0], [-0.5, -1.0], [0.5, -1.0]])  # apex (0, 0) on the crack
    assert cut.crack_lines(Crack([[-1.0, 0.0], [1.0, 0.0]]), tri) == []
    c = Crack([[0.125, 0.5], [0.75, 0.5]])
    cls = cut.classify(square_cells, [c], [], c.tips())
    np.testing.assert_array_equal(cls.piece[0], _edge_cells(square_cells, 0.125, 0.75, 0.5))


def test_classify_cavity(square_cells):
    cx = square_cells
    cav = Cavity.circle((0.5, 0.5), 0.3)
    cls = cut.classify(cx, [], [cav], [])
    chi = cav.levelset(cx.reshape(-1, 2)).reshape(-1, 3)
    area = cls.area
    exact_solid = np.array([a - _tri_ellipse_area(t, cav) for a, t in zip(area, cx)])
    crossed = exact_solid < area * (1 - 1e-12)
    crossed &= exact_solid > area * 1e-12
    np.testing.assert_array_equal(cls.cavity_cut[0], crossed)
    np.testing.assert_array_equal(cls.inside, np.all(chi < 0, axis=1) & ~crossed)
    np.testing.assert_array_equal(cls.solid_area[cls.inside], 0.0)
    free = ~crossed & ~cls.inside
    np.testing.assert_allclose(cls.solid_area[free], area[free], rtol=1e-15)
    # the solid area of the cut cells approximates the exact one (chords of the
    # twice-bisected children; h/R ≈ 0.4 here, so the chord error is larger)
    np.testing.assert_allclose(cls.solid_area[crossed], exact_solid[crossed], atol=5e-3 * area.max())
    # total solid area = square − disk, to the same order
    assert cls.solid_area.sum() == pytest.approx(1 - np.pi * 0.09, rel=2e-3)


# -- merge_points ---------------------------------------------------------------------

def test_merge_points():
    rng = np.random.default_rng(9)
    centres = rng.uniform(0, 1, size=(50, 2))
    centres = centres[np.min(np.linalg.norm(centres[:, None] - centres[None], axis=2) + 10 * np.eye(50), axis=1)
                      > 1e-3]
    tol = 1e-8
    idx = rng.integers(0, len(centres), 400)
    pts = centres[idx] + rng.uniform(-0.3, 0.3, size=(400, 2)) * tol
    x, inv = cut.merge_points(pts, tol)
    assert len(x) == len(np.unique(idx))
    np.testing.assert_allclose(x[inv], pts, atol=tol)
    # two points merge iff they came from the same centre
    same = idx[:, None] == idx[None]
    np.testing.assert_array_equal(inv[:, None] == inv[None], same)
    # a chain of points, each within tol of the next, is one cluster (union-find)
    chain = np.column_stack([np.arange(10) * 0.9 * tol, np.zeros(10)])
    xc, ic = cut.merge_points(chain, tol)
    assert len(xc) == 1 and np.all(ic == 0)
    # points farther apart than tol stay distinct
    xd, idd = cut.merge_points(np.array([[0.0, 0.0], [2 * tol, 0.0]]), tol)
    assert len(xd) == 2 and idd.tolist() == [0, 1]


def test_build_subcells_shares_vertices(square_cells):
    """The sub-cells of the cut region form one conforming triangulation: crack
    facets are shared by two sub-cells, and the total area is preserved."""
    cx = square_cells
    c = Crack([[0.11, 0.47], [0.63, 0.52]])
    tips = c.tips()
    cls = cut.classify(cx, [c], [], tips)
    region = np.nonzero(cls.piece[0])[0]
    sc = cut.build_subcells(cx, region, cls, [c], [], tips, cut.CutOptions())
    tris = sc.x[sc.cells]
    assert np.all(cut.triangle_area(tris) > 0)
    np.testing.assert_allclose(np.bincount(sc.parent, cut.triangle_area(tris), minlength=len(cx))[region],
                               cls.area[region], rtol=1e-12)
    # conforming inside each parent (across parents the tip-normal line may end on
    # an edge of an uncut neighbour: allowed, only crack facets must be shared)
    for p in np.unique(sc.parent):
        _assert_conforming(tris[sc.parent == p])
    # every interior edge is shared by exactly two sub-cells
    e = np.sort(np.concatenate([sc.cells[:, [0, 1]], sc.cells[:, [1, 2]], sc.cells[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert counts.max() == 2
    # the crack is made of sub-cell edges, each shared by two sub-cells
    mid = 0.5 * (sc.x[e[:, 0]] + sc.x[e[:, 1]])
    on = (np.abs(c.signed_distance(mid)) < 1e-12) & (np.abs(c.signed_distance(sc.x[e[:, 0]])) < 1e-12) \
        & (np.abs(c.signed_distance(sc.x[e[:, 1]])) < 1e-12)
    ue, first, cnt = np.unique(e[on], axis=0, return_index=True, return_counts=True)
    L = np.linalg.norm(sc.x[ue[:, 0]] - sc.x[ue[:, 1]], axis=1).sum()
    assert L == pytest.approx(c.length, rel=1e-12)
    assert np.all(cnt == 2)


@pytest.mark.parametrize("cavity", [None, Cavity(center=np.array([0.44, 0.62]), A=0.1, B=0.1)])
def test_crack_along_a_node_row_is_all_facets(square_cells, cavity):
    """A crack along a node row with both tips on nodes, alone or with a cavity that cuts
    the cells on one side of it: the whole crack (to its tips) is made of sub-cell edges
    shared by two sub-cells. Every cell that holds a tip gets a graded fan (not only the
    first one found: the fans of the cells on either side of the crack then match), and
    ``conform_on_cracks`` splits a neighbour at the vertices that the other side put on
    their common edge (the cavity's bisection: measured without it, only 0.25 of the
    0.5 m crack was shared: the rest had no second side, so no pressure, flux or contact)."""
    cx = square_cells
    c = Crack([[0.125, 0.5], [0.625, 0.5]])  # nodes of the 8 × 8 mesh at both ends
    cavs = [cavity] if cavity is not None else []
    tips = c.tips()
    cls = cut.classify(cx, [c], cavs, tips)
    holds_tip = np.zeros(len(cx), bool)
    for t in tips:
        holds_tip[cut._cells_containing(cx, t.position)] = True
    assert holds_tip.sum() >= 6  # a node of the right-diagonal mesh is in 3 or 6 cells
    touched = cls.piece[0] | holds_tip | (cls.cavity_cut[0] if cavs else False)
    region = np.nonzero(touched & ~cls.inside)[0]
    sc = cut.build_subcells(cx, region, cls, [c], cavs, tips, cut.CutOptions())
    fans = {int(p) for p in sc.parent if np.sum(sc.parent == p) > 2}
    assert set(np.nonzero(holds_tip)[0].tolist()) <= fans
    sc = cut.conform_on_cracks(sc, [c], 1e-9)
    tris = sc.x[sc.cells]
    assert np.all(cut.triangle_area(tris) > 0)
    np.testing.assert_allclose(np.bincount(sc.parent, cut.triangle_area(tris), minlength=len(cx))[region],
                               cls.solid_area[region], rtol=1e-12)
    e = np.sort(np.concatenate([sc.cells[:, [0, 1]], sc.cells[:, [1, 2]], sc.cells[:, [2, 0]]]), axis=1)
    on = np.all([np.abs(c.signed_distance(sc.x[e[:, j]])) < 1e-12 for j in range(2)], axis=0)
    ue, cnt = np.unique(e[on], axis=0, return_counts=True)
    assert np.all(cnt == 2)
    assert np.linalg.norm(sc.x[ue[:, 0]] - sc.x[ue[:, 1]], axis=1).sum() == pytest.approx(c.length, rel=1e-12)


def test_segment_clip_fractions():
    """Length fractions of segments inside triangles (Liang–Barsky), vectorised over
    cells × segments: through, half-in, outside, along an edge (tolerance), parallel."""
    tri = np.array([[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], [[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]]])  # ccw, cw
    p = np.array([[-1.0, 0.25], [0.25, 0.25], [2.0, 2.0], [0.0, 0.0], [-1.0, 2.0]])
    q = np.array([[2.0, 0.25], [1.25, 0.25], [3.0, 3.0], [1.0, 0.0], [1.0, 2.0]])
    f = cut.segment_clip(tri, p, q, np.full(2, 1e-9))
    expect = [0.75 / 3.0, 0.5, 0.0, 1.0, 0.0]  # x in [0, 0.75] at y = 0.25; half of [0.25, 1.25]
    assert f[0] == pytest.approx(expect, abs=1e-8)
    assert f[1] == pytest.approx(expect, abs=1e-8)  # orientation does not matter
