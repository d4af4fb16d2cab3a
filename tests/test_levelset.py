"""Level-set geometry (dolfrac.levelset): crack signed distance and its sign convention,
kinks, the prolongation ahead of a tip, gradients, tips, cavity level sets and the exact
segment/boundary crossings. Pure numpy: no mesh, no MPI."""

import numpy as np
import pytest

from dolfrac.xfem.geometry import Cavity, Crack, Tip, segment_cavity_hit


def _seg_dist(x, a, b):
    """Unsigned distance from points x (n, 2) to the segment a-b."""
    ab = b - a
    t = np.clip((x - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(x - (a + t[:, None] * ab), axis=1)


def _left_sector(x, v, a, b):
    """True where points x (near the vertex v of the path a -> v -> b) are on the left
    of the direction of travel: the sector swept counter-clockwise from the outgoing
    ray (towards b) to the incoming ray (towards a)."""
    ang = lambda d: np.arctan2(d[..., 1], d[..., 0])  # noqa: E731
    a_out, a_back = ang(b - v), ang(a - v)
    th = ang(x - v)
    width = np.mod(a_back - a_out, 2 * np.pi)
    return np.mod(th - a_out, 2 * np.pi) < width


# -- straight crack -------------------------------------------------------------------

def test_straight_crack_sign_convention_and_distance():
    # travel along +x: the left (positive) side is +y
    c = Crack([[-1.0, 0.0], [1.0, 0.0]])
    x = np.array([[0.0, 0.5], [0.0, -0.5], [0.3, 2.0], [-0.7, -1e-3], [2.0, 0.5], [-4.0, 3.0], [1.0, 1.0]])
    phi = c.signed_distance(x)
    ref = np.array([0.5, -0.5, 2.0, -1e-3, np.hypot(1.0, 0.5), np.hypot(3.0, 3.0), 1.0])
    np.testing.assert_allclose(phi, ref, rtol=1e-14, atol=1e-16)
    # reversing the polyline reverses the sign and nothing else
    r = Crack([[1.0, 0.0], [-1.0, 0.0]])
    np.testing.assert_allclose(r.signed_distance(x), -ref, rtol=1e-14, atol=1e-16)
    # on the crack: zero
    np.testing.assert_array_equal(c.signed_distance(np.array([[0.25, 0.0], [-1.0, 0.0]])), 0.0)


def test_rotated_crack_matches_cross_product():
    rng = np.random.default_rng(1)
    a, b = np.array([0.3, -0.2]), np.array([1.7, 0.9])
    c = Crack([a, b])
    x = rng.uniform(-2, 3, size=(500, 2))
    t = (b - a) / np.linalg.norm(b - a)
    side = np.sign(t[0] * (x[:, 1] - a[1]) - t[1] * (x[:, 0] - a[0]))  # +1 on the left
    phi = c.signed_distance(x)
    np.testing.assert_allclose(np.abs(phi), _seg_dist(x, a, b), rtol=1e-12, atol=1e-15)
    # beside the segment (projection inside it) the sign is the side of the line
    s = (x - a) @ t
    beside = (s > 0) & (s < np.linalg.norm(b - a))
    np.testing.assert_array_equal(np.sign(phi[beside]), side[beside])


# -- kinked polyline ------------------------------------------------------------------

@pytest.mark.parametrize("turn_deg", [30.0, 90.0, -90.0, 150.0, -150.0, 170.0])
def test_kink_sign_from_pseudo_normal(turn_deg):
    """Points in a small ball around a kink: |φ| is the distance to the polyline and
    the sign is the side of the path, on the convex side (nearest point = the kink
    vertex) and the concave side alike."""
    v = np.array([0.4, 0.1])
    a = v - np.array([1.0, 0.0])
    th = np.radians(turn_deg)
    b = v + np.array([np.cos(th), np.sin(th)])
    c = Crack([a, v, b])
    rng = np.random.default_rng(int(abs(turn_deg)))
    r = 0.2 * np.sqrt(rng.random(4000))
    ang = 2 * np.pi * rng.random(4000)
    x = v + np.column_stack([r * np.cos(ang), r * np.sin(ang)])
    phi = c.signed_distance(x)
    dist = np.minimum(_seg_dist(x, a, v), _seg_dist(x, v, b))
    np.testing.assert_allclose(np.abs(phi), dist, rtol=1e-12, atol=1e-15)
    left = _left_sector(x, v, a, b)
    clear = dist > 1e-9  # the sign of a point on the crack is not defined
    np.testing.assert_array_equal(phi[clear] > 0, left[clear])
    # points whose nearest crack point is the kink vertex (convex side) are present
    at_vertex = np.isclose(np.linalg.norm(x - v, axis=1), dist, rtol=1e-12) & clear
    assert at_vertex.sum() > 50
    convex_left = turn_deg < 0  # a right turn puts the convex side on the left
    assert np.all((phi[at_vertex] > 0) == convex_left)


def test_kink_convex_and_concave_points():
    # a left turn of 90°: (0,0) -> (1,0) -> (1,1); the convex (outer) side is the right
    c = Crack([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    x = np.array([[1.3, -0.4],   # outside the corner: nearest point is the vertex, right side
                  [0.8, 0.15],   # inside the corner (concave), left
                  [0.95, 0.02],  # inside, very close to the corner
                  [1.02, -0.01]])  # outside, very close to the corner
    phi = c.signed_distance(x)
    np.testing.assert_allclose(phi, [-0.5, 0.15, 0.02, -np.hypot(0.02, 0.01)], rtol=1e-13)


# -- prolongation ahead of a tip ------------------------------------------------------

@pytest.mark.parametrize("pts", [
    [[-1.0, 0.0], [1.0, 0.0]],
    [[-0.8, -0.3], [0.1, 0.2], [0.9, 0.1]],  # kinked
    [[0.0, 0.0], [0.5, 0.5], [0.5, 1.2], [1.5, 1.6]],
])
def test_extend_ahead_of_tip_is_local_y(pts):
    c = Crack(pts)
    tips = c.tips()
    assert [t.end for t in tips] == [0, -1]
    rng = np.random.default_rng(7)
    for tip in tips:
        # points ahead of the tip, within a 30° cone, up to 3 crack lengths away
        s = c.length * 3 * rng.random(300) + 1e-3
        ang = np.radians(30) * (2 * rng.random(300) - 1)
        x = tip.position + (np.cos(ang) * s)[:, None] * tip.direction + (np.sin(ang) * s)[:, None] * tip.normal
        xl, yl = tip.local(x)
        assert np.all(xl > 0)
        phi = c.signed_distance(x, extend=True)
        # end tip: φ = y_loc; start tip: its frame runs against the polyline, φ = −y_loc
        # (enrichment.TipBranch._polar flips φ for end == 0 for this reason)
        sign = 1.0 if tip.end == -1 else -1.0
        np.testing.assert_allclose(phi, sign * yl, rtol=1e-12, atol=1e-14 * c.length)
        # without the prolongation φ is the distance to the tip there, not y_loc
        np.testing.assert_allclose(np.abs(c.signed_distance(x)), np.hypot(xl, yl), rtol=1e-12)


def test_extend_does_not_change_phi_beside_the_crack():
    c = Crack([[-0.8, -0.3], [0.1, 0.2], [0.9, 0.1]])
    rng = np.random.default_rng(3)
    x = rng.uniform(-0.6, 0.7, size=(400, 2)) * [1.0, 0.1] + [0.0, 0.05]
    # points whose nearest point is inside the polyline (not at an end) are unaffected
    phi, phie = c.signed_distance(x), c.signed_distance(x, extend=True)
    ends = (np.linalg.norm(x - c.points[0], axis=1) <= np.abs(phi) * (1 + 1e-12)) | \
           (np.linalg.norm(x - c.points[-1], axis=1) <= np.abs(phi) * (1 + 1e-12))
    assert (~ends).sum() > 300
    np.testing.assert_allclose(phie[~ends], phi[~ends], rtol=1e-14, atol=1e-16)


# -- gradient -------------------------------------------------------------------------

@pytest.mark.parametrize("extend", [False, True])
def test_gradient_matches_finite_differences(extend):
    c = Crack([[-1.0, -0.2], [0.0, 0.3], [1.0, 0.1], [1.6, 0.9]])
    rng = np.random.default_rng(11)
    x = rng.uniform([-2.0, -1.5], [2.5, 2.0], size=(2000, 2))
    phi, g = c.signed_distance_gradient(x, extend=extend)
    np.testing.assert_allclose(phi, c.signed_distance(x, extend=extend), rtol=0, atol=0)
    np.testing.assert_allclose(np.linalg.norm(g, axis=1), 1.0, rtol=1e-12)  # |∇φ| = 1 off the crack
    hfd = 1e-6
    fd = np.column_stack([(c.signed_distance(x + [hfd, 0], extend) - c.signed_distance(x - [hfd, 0], extend)),
                          (c.signed_distance(x + [0, hfd], extend) - c.signed_distance(x - [0, hfd], extend))]) / (2 * hfd)
    # φ is smooth away from the crack itself, the medial axis and (without extend) the
    # sign jump on the prolongations: keep points where the FD stencil is consistent
    fd_b = np.column_stack([(c.signed_distance(x + [2 * hfd, 0], extend) - c.signed_distance(x - [2 * hfd, 0], extend)),
                            (c.signed_distance(x + [0, 2 * hfd], extend) - c.signed_distance(x - [0, 2 * hfd], extend))]
                           ) / (4 * hfd)
    smooth = (np.abs(phi) > 1e-3) & (np.abs(fd - fd_b).max(axis=1) < 1e-6)
    assert smooth.sum() > 1800
    np.testing.assert_allclose(g[smooth], fd[smooth], atol=1e-7)


def test_gradient_on_crack_is_the_normal():
    c = Crack([[0.0, 0.0], [2.0, 1.0]])
    x = np.array([[0.5, 0.25], [1.6, 0.8]])
    phi, g = c.signed_distance_gradient(x)
    np.testing.assert_allclose(phi, 0.0, atol=1e-16)
    n = np.array([-1.0, 2.0]) / np.sqrt(5.0)  # left normal of the direction (2, 1)
    np.testing.assert_allclose(g, np.tile(n, (2, 1)), rtol=1e-14)


# -- tips -----------------------------------------------------------------------------

@pytest.mark.parametrize("start,end", [(True, True), (True, False), (False, True), (False, False)])
def test_tips_flags(start, end):
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]])
    c = Crack(pts, tip_start=start, tip_end=end)
    tips = c.tips(index=3)
    assert [t.end for t in tips] == ([0] if start else []) + ([-1] if end else [])
    for t in tips:
        assert isinstance(t, Tip) and t.crack == 3
        assert np.linalg.norm(t.direction) == pytest.approx(1.0, rel=1e-15)
        if t.end == 0:
            np.testing.assert_array_equal(t.position, pts[0])
            np.testing.assert_allclose(t.direction, [-1.0, 0.0], atol=1e-16)  # outwards, away from pts[1]
        else:
            np.testing.assert_array_equal(t.position, pts[-1])
            np.testing.assert_allclose(t.direction, np.array([1.0, 1.0]) / np.sqrt(2), rtol=1e-15)
            assert t.angle == pytest.approx(np.pi / 4, rel=1e-15)
        # local frame: right-handed, normal = e_z × t
        assert t.direction[0] * t.normal[1] - t.direction[1] * t.normal[0] == pytest.approx(1.0, rel=1e-15)
        xl, yl = t.local(np.array([t.position + 2 * t.direction + 3 * t.normal]))
        assert (xl[0], yl[0]) == (pytest.approx(2.0, rel=1e-14), pytest.approx(3.0, rel=1e-14))
    # tip positions are copies: moving the polyline does not move an existing tip
    if tips:
        p0 = tips[0].position.copy()
        c.points[:] += 1.0
        np.testing.assert_array_equal(tips[0].position, p0)


def test_advance_and_validation():
    c = Crack([[0.0, 0.0], [1.0, 0.0]])
    c.advance(-1, [1.5, 0.5])
    c.advance(0, [-0.5, 0.0])
    np.testing.assert_array_equal(c.points, [[-0.5, 0.0], [0.0, 0.0], [1.0, 0.0], [1.5, 0.5]])
    assert c.length == pytest.approx(1.5 + np.sqrt(0.5), rel=1e-15)
    t = {t.end: t for t in c.tips()}
    np.testing.assert_allclose(t[-1].direction, np.array([1.0, 1.0]) / np.sqrt(2), rtol=1e-15)
    np.testing.assert_allclose(t[0].direction, [-1.0, 0.0], atol=1e-16)
    with pytest.raises(ValueError):
        Crack([[0.0, 0.0]])
    with pytest.raises(ValueError):
        Crack([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0]])


# -- cavities -------------------------------------------------------------------------

def test_circle_levelset_is_signed_distance():
    cav = Cavity.circle((0.3, -0.2), 0.5)
    assert cav.is_circle
    rng = np.random.default_rng(5)
    x = rng.uniform(-2, 2, size=(1000, 2))
    np.testing.assert_allclose(cav.levelset(x), np.linalg.norm(x - [0.3, -0.2], axis=1) - 0.5,
                               rtol=1e-13, atol=1e-15)
    assert cav.levelset(np.array([[0.3, -0.2]]))[0] == pytest.approx(-0.5, rel=1e-15)
    np.testing.assert_allclose(cav.levelset(cav.boundary_points(64)), 0.0, atol=1e-15)
    np.testing.assert_array_equal(cav.contains(x), np.linalg.norm(x - [0.3, -0.2], axis=1) < 0.5)


@pytest.mark.parametrize("A,B", [(0.7071, 0.3536), (0.3, 0.9)])
def test_rotated_ellipse_levelset(A, B):
    ang = np.radians(35.0)
    c0 = np.array([1.0, -0.5])
    cav = Cavity(c0, A, B, ang)
    assert not cav.is_circle
    bp = cav.boundary_points(257)
    np.testing.assert_allclose(cav.levelset(bp), 0.0, atol=1e-14 * max(A, B))
    assert cav.levelset(c0[None])[0] == pytest.approx(-min(A, B), rel=1e-15)
    # along the rotated axes the level set is exact; inside negative, outside positive
    ex = np.array([np.cos(ang), np.sin(ang)])
    ey = np.array([-np.sin(ang), np.cos(ang)])
    assert cav.levelset((c0 + A * ex)[None])[0] == pytest.approx(0.0, abs=1e-15)
    assert cav.levelset((c0 - B * ey)[None])[0] == pytest.approx(0.0, abs=1e-15)
    s = np.linspace(0.0, 0.999, 50)
    assert np.all(cav.levelset(c0 + s[:, None] * (bp[7] - c0)) < 0)
    assert np.all(cav.levelset(c0 + (1.001 + s)[:, None] * (bp[7] - c0)) > 0)
    # the major axis must lie along the rotated x' axis, not x
    np.testing.assert_allclose(cav.to_local((c0 + 0.2 * ex)[None]), [[0.2, 0.0]], atol=1e-15)
    with pytest.raises(ValueError):
        Cavity(c0, 0.0, 1.0)


def test_segment_intersections_circle_exact():
    cav = Cavity.circle((0.0, 0.0), 1.0)
    t = cav.segment_intersections(np.array([-2.0, 0.0]), np.array([2.0, 0.0]))
    np.testing.assert_allclose(t, [0.25, 0.75], rtol=1e-15)
    t = cav.segment_intersections(np.array([0.0, 0.0]), np.array([0.0, 4.0]))  # from inside
    np.testing.assert_allclose(t, [0.25], rtol=1e-15)
    assert cav.segment_intersections(np.array([-2.0, 1.0]), np.array([2.0, 1.0])).size == 0  # tangent
    assert cav.segment_intersections(np.array([-0.5, 0.0]), np.array([0.5, 0.1])).size == 0  # inside
    assert cav.segment_intersections(np.array([2.0, 0.0]), np.array([3.0, 0.0])).size == 0  # outside
    assert cav.segment_intersections(np.array([-2.0, 0.0]), np.array([-1.5, 0.0])).size == 0  # line hits, segment not


def test_segment_intersections_rotated_ellipse():
    ang = np.radians(-20.0)
    c0 = np.array([0.5, 2.0])
    cav = Cavity(c0, 2.0, 1.0, ang)
    ex = np.array([np.cos(ang), np.sin(ang)])
    # along the major axis from −3 to +3: crossings at s = ±2, i.e. t = 1/6 and 5/6
    t = cav.segment_intersections(c0 - 3 * ex, c0 + 3 * ex)
    np.testing.assert_allclose(t, [1 / 6, 5 / 6], rtol=1e-14)
    # random segments: every crossing lies on the boundary, is sorted, and the level
    # set changes sign across it
    rng = np.random.default_rng(2)
    n_hits = 0
    for _ in range(300):
        p, q = c0 + rng.uniform(-3, 3, 2), c0 + rng.uniform(-3, 3, 2)
        ts = cav.segment_intersections(p, q)
        assert np.all(np.diff(ts) > 0) and np.all((ts > 0) & (ts < 1))
        for t in ts:
            x = p + t * (q - p)
            assert abs(cav.levelset(x[None])[0]) < 1e-14
            n_hits += 1
        # parity: the number of crossings matches the end-point signs
        assert (len(ts) % 2 == 1) == (cav.contains(p)[0] != cav.contains(q)[0])
    assert n_hits > 100


def test_segment_cavity_hit():
    cav = Cavity.circle((1.0, 0.0), 0.5)
    np.testing.assert_allclose(segment_cavity_hit(np.array([-1.0, 0.0]), np.array([3.0, 0.0]), cav), [0.5, 0.0],
                               rtol=1e-15)
    assert segment_cavity_hit(np.array([-1.0, 1.0]), np.array([3.0, 1.0]), cav) is None
    inside = np.array([1.1, 0.1])
    np.testing.assert_array_equal(segment_cavity_hit(inside, np.array([3.0, 0.0]), cav), inside)


def test_straight_length_stops_at_the_first_kink():
    c = Crack([[-1.0, 0.0], [0.0, 0.0], [0.1, 0.05], [0.2, 0.1]])
    assert c.straight_length(-1) == pytest.approx(np.hypot(0.2, 0.1))
    assert c.straight_length(0) == pytest.approx(1.0)
    # a kink below the tolerance does not count
    c = Crack([[0.0, 0.0], [1.0, 0.0], [2.0, 0.01]])
    assert c.straight_length(-1) == pytest.approx(1.0 + np.hypot(1.0, 0.01))
