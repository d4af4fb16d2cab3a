"""Level-set geometry of cracks and cavities (nothing here is meshed).

A crack is a polyline ``points`` (m) whose ends are *tips* when they lie inside the
domain; its normal level set φ is the signed distance to the polyline (sign from the
angle-weighted pseudo-normal, so it is well defined at kinks) and, at each tip, the
tangential level set ψ = (x − x_tip)·t_tip.  A cavity is a circle or an ellipse
(centre, semi-axes A ≥ B or A < B, orientation) with the level set χ < 0 inside.
``Geometry`` holds all of them: the cracks, the cavities and which tips have
entered a cavity; where cracks meet (T- and X-junctions, ``crack_junctions``) is
derived from the polylines.

Everything is vectorised over points: arrays of shape (n, 2) in, (n,) out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# A point closer than this (relative to the local length scale) to a line is "on" it.
GEOM_TOL = 1e-9


@dataclass(frozen=True)
class Tip:
    """A crack tip: position (m), unit direction of growth, and its crack/end."""

    position: np.ndarray
    direction: np.ndarray
    crack: int
    end: int  # 0: first point of the polyline, -1: last point

    @property
    def normal(self) -> np.ndarray:
        """Unit normal n = e_z × t of the local tip frame (x_loc = t, y_loc = n)."""
        return np.array([-self.direction[1], self.direction[0]])

    @property
    def angle(self) -> float:
        """Angle of the tip direction to the x axis (rad)."""
        return float(np.arctan2(self.direction[1], self.direction[0]))

    def local(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Local tip coordinates (x_loc, y_loc) of points x, shape (n, 2)."""
        d = np.asarray(x, dtype=float) - self.position
        return d @ self.direction, d @ self.normal


@dataclass
class Crack:
    """A crack polyline with 0, 1 or 2 active tips.

    ``tip_start``/``tip_end`` say whether the first/last point is a tip (an end on or
    outside the domain boundary, or inside a meshed hole, is not). ``kind`` is "HF"
    (hydraulic, fluid-filled), "NF" (natural, frictional) or "PF" (a dry hydraulic
    fracture: propped, drained and its faces on the proppant pack, ``forms.proppant``;
    or waiting for its stage, no pack).
    """

    points: np.ndarray
    tip_start: bool = True
    tip_end: bool = True
    kind: str = "HF"
    state: list[str] = field(default_factory=lambda: ["active", "active"])

    def __post_init__(self):
        self.points = np.asarray(self.points, dtype=float).reshape(-1, 2)
        if len(self.points) < 2:
            raise ValueError("a crack needs at least two points")
        if np.any(np.linalg.norm(np.diff(self.points, axis=0), axis=1) == 0.0):
            raise ValueError("a crack has a zero-length segment")

    @property
    def segments(self) -> tuple[np.ndarray, np.ndarray]:
        """Segment start and end points, each (nseg, 2)."""
        return self.points[:-1], self.points[1:]

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())

    def straight_length(self, end: int, tol_deg: float = 2.0) -> float:
        """Length (m) of the part behind the tip at ``end`` (0 or −1) that is straight
        within ``tol_deg`` of the tip direction (up to the first kink)."""
        p = self.points if end == -1 else self.points[::-1]
        d = np.diff(p, axis=0)[::-1]  # from the tip backwards
        L = np.linalg.norm(d, axis=1)
        cos = d @ (d[0] / L[0]) / L
        bent = np.nonzero(cos < np.cos(np.radians(tol_deg)))[0]
        return float(L[: bent[0] if len(bent) else len(L)].sum())

    def tips(self, index: int = 0) -> list[Tip]:
        """The active tips (a tip whose state is not "active" is still listed if
        ``tip_start``/``tip_end`` say so; the driver filters on ``state``)."""
        out = []
        p = self.points
        if self.tip_start:
            d = p[0] - p[1]
            out.append(Tip(p[0].copy(), d / np.linalg.norm(d), index, 0))
        if self.tip_end:
            d = p[-1] - p[-2]
            out.append(Tip(p[-1].copy(), d / np.linalg.norm(d), index, -1))
        return out

    def signed_distance(self, x: np.ndarray, extend: bool | int = False) -> np.ndarray:
        """Normal level set φ(x) (m): signed distance to the polyline, positive on the
        left of the direction of travel (from the first point to the last).

        ``extend`` prolongs the polyline to infinity beyond its first point (0), its
        last point (−1) or both (True), so that φ ahead of the end tip is the local
        coordinate y_loc of its frame (−y_loc for the start tip: the polyline runs
        away from it).
        """
        return _polyline_signed_distance(np.asarray(x, float), self.points, extend)[0]

    def signed_distance_gradient(self, x: np.ndarray, extend: bool | int = False):
        """φ(x) and ∇φ(x) (unit vector from the nearest point; the normal on the crack)."""
        return _polyline_signed_distance(np.asarray(x, float), self.points, extend)

    def arc_length(self, x: np.ndarray) -> np.ndarray:
        """Arc length s (m) from the first point of the points x (n, 2) on the polyline."""
        a, b = self.segments
        ab = b - a
        L = np.linalg.norm(ab, axis=1)
        t = np.einsum("nsk,sk->ns", x[:, None, :] - a[None], ab) / L**2
        tc = np.clip(t, 0.0, 1.0)
        d = np.linalg.norm(x[:, None, :] - (a[None] + tc[..., None] * ab[None]), axis=2)
        k = np.argmin(d, axis=1)
        start = np.concatenate([[0.0], np.cumsum(L)[:-1]])
        return start[k] + tc[np.arange(len(x)), k] * L[k]

    def point_at(self, s: np.ndarray) -> np.ndarray:
        """Points (n, 2) at arc lengths s (m) from the first point."""
        a, b = self.segments
        L = np.linalg.norm(b - a, axis=1)
        start = np.concatenate([[0.0], np.cumsum(L)])
        k = np.clip(np.searchsorted(start, s, side="right") - 1, 0, len(L) - 1)
        t = (np.asarray(s) - start[k]) / L[k]
        return a[k] + t[:, None] * (b[k] - a[k])

    def advance(self, end: int, new_point: np.ndarray) -> None:
        """Append (end = −1) or prepend (end = 0) a tip position."""
        new_point = np.asarray(new_point, float).reshape(1, 2)
        if end == 0:
            self.points = np.vstack([new_point, self.points])
        else:
            self.points = np.vstack([self.points, new_point])


def _polyline_signed_distance(x: np.ndarray, pts: np.ndarray, extend: bool) -> np.ndarray:
    a, b = pts[:-1], pts[1:]
    ab = b - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    ap = x[:, None, :] - a[None, :, :]
    t = np.einsum("nsk,sk->ns", ap, ab) / L2
    lo = np.zeros(len(a))
    hi = np.ones(len(a))
    if extend is True or (extend is not False and extend == 0):
        lo[0] = -np.inf
    if extend is True or (extend is not False and extend == -1):
        hi[-1] = np.inf
    tc = np.clip(t, lo, hi)
    proj = a[None] + tc[..., None] * ab[None]
    d = x[:, None, :] - proj
    dist = np.linalg.norm(d, axis=2)
    k = np.argmin(dist, axis=1)
    rows = np.arange(len(x))
    # pseudo-normal side test: at an interior vertex use the bisector of the two
    # adjacent segment normals, elsewhere the segment normal.
    nrm = np.stack([-ab[:, 1], ab[:, 0]], axis=1) / np.sqrt(L2)[:, None]
    n_pt = nrm[k].copy()
    tk = tc[rows, k]
    at_start = (tk <= 0.0) & (k > 0)
    at_end = (tk >= 1.0) & (k < len(a) - 1)
    n_pt[at_start] = nrm[k[at_start]] + nrm[k[at_start] - 1]
    n_pt[at_end] = nrm[k[at_end]] + nrm[k[at_end] + 1]
    dk = d[rows, k]
    side = np.einsum("ij,ij->i", dk, n_pt)
    sgn = np.where(side >= 0.0, 1.0, -1.0)
    dd = dist[rows, k]
    on = dd < 1e-12 * np.sqrt(L2[k])  # on the crack: x − proj is round-off, use the normal
    grad = np.where(on[:, None], n_pt / np.linalg.norm(n_pt, axis=1)[:, None],
                    sgn[:, None] * dk / np.where(on, 1.0, dd)[:, None])
    return sgn * dd, grad


@dataclass
class Cavity:
    """An elliptical (or circular, A = B) cavity: centre (m), semi-axes A along the
    rotated x' axis and B along y' (m), orientation ``angle`` (rad, x' to x)."""

    center: np.ndarray
    A: float
    B: float
    angle: float = 0.0

    def __post_init__(self):
        self.center = np.asarray(self.center, dtype=float).reshape(2)
        if self.A <= 0 or self.B <= 0:
            raise ValueError("cavity semi-axes must be positive")

    @classmethod
    def circle(cls, center, radius: float) -> Cavity:
        return cls(np.asarray(center, float), radius, radius, 0.0)

    @property
    def is_circle(self) -> bool:
        return self.A == self.B

    def to_local(self, x: np.ndarray) -> np.ndarray:
        """Coordinates in the cavity frame (x', y')."""
        c, s = np.cos(self.angle), np.sin(self.angle)
        d = np.asarray(x, float) - self.center
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)

    def boundary(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points (n, 2) of the boundary at the parameters t (n,) (rad: (A cos t, B sin t)
        in the cavity frame) and the outward unit normals there (n, 2)."""
        c, s = np.cos(self.angle), np.sin(self.angle)
        R = np.array([[c, -s], [s, c]])
        local = np.stack([self.A * np.cos(t), self.B * np.sin(t)], axis=1)
        n = np.stack([np.cos(t) / self.A, np.sin(t) / self.B], axis=1) @ R.T
        return self.center + local @ R.T, n / np.linalg.norm(n, axis=1)[:, None]

    def levelset(self, x: np.ndarray) -> np.ndarray:
        """χ(x) = min(A, B)·(√((x'/A)² + (y'/B)²) − 1): negative inside, zero on the
        boundary, the signed distance for a circle (m)."""
        q = self.to_local(x)
        return min(self.A, self.B) * (np.hypot(q[:, 0] / self.A, q[:, 1] / self.B) - 1.0)

    def segment_intersections(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Parameters t ∈ (0, 1) where the segment p + t(q − p) crosses the boundary
        (exact roots of the quadratic), sorted; p, q of shape (2,)."""
        t = self.edge_intersections(np.asarray(p, float)[None], np.asarray(q, float)[None])[0]
        return t[np.isfinite(t)]

    def edge_intersections(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Vectorised ``segment_intersections`` for segments p[i]→q[i] (n, 2): (n, 2)
        sorted parameters in (0, 1), NaN where there is no crossing."""
        P = self.to_local(p) / (self.A, self.B)
        d = self.to_local(q) / (self.A, self.B) - P
        a = np.einsum("ij,ij->i", d, d)
        b = 2 * np.einsum("ij,ij->i", P, d)
        c = np.einsum("ij,ij->i", P, P) - 1.0
        disc = b * b - 4 * a * c
        ok = (a > 0.0) & (disc > 0.0)
        sq = np.sqrt(np.where(ok, disc, 0.0))
        a2 = np.where(ok, 2 * a, 1.0)
        roots = np.stack([(-b - sq) / a2, (-b + sq) / a2], axis=1)
        valid = ok[:, None] & (roots > 0.0) & (roots < 1.0)
        return np.where(valid, roots, np.nan)

    def boundary_points(self, n: int = 200) -> np.ndarray:
        """n points on the boundary, for plotting (m)."""
        t = np.linspace(0, 2 * np.pi, n)
        c, s = np.cos(self.angle), np.sin(self.angle)
        xl, yl = self.A * np.cos(t), self.B * np.sin(t)
        return self.center + np.stack([c * xl - s * yl, s * xl + c * yl], axis=1)

    def contains(self, x: np.ndarray) -> np.ndarray:
        return self.levelset(np.atleast_2d(x)) < 0.0


def segment_cavity_hit(p: np.ndarray, q: np.ndarray, cavity: Cavity) -> np.ndarray | None:
    """The first point where the segment p→q enters the cavity, or None."""
    if cavity.contains(p)[0]:
        return p.copy()
    t = cavity.segment_intersections(p, q)
    return None if len(t) == 0 else p + t[0] * (q - p)


@dataclass(frozen=True)
class Junction:
    """Where two cracks meet (paper Fig. 3): a T-junction, the end ``end`` (0: first
    point, −1: last) of crack ``branch`` lies on the interior of crack ``main``; or an
    X-junction, ``main`` and ``branch`` cross at an interior point of both (``end`` is
    None). ``point`` (m) is where; ``side`` (T only) is the sign of φ_main on the
    branch's side of the main crack (±1). Frozen and compared by value: it is an
    enrichment instance (``kinds.Junction``) that keeps its identity across steps."""

    kind: str  # "T" or "X"
    main: int
    branch: int
    point: tuple[float, float]
    end: int | None = None
    side: float = 0.0


MIN_JUNCTION_DEG = 15.0  # smallest angle between two cracks at a junction (degrees)


def _candidate_pairs(a0, a1, b0, b1, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices (i, j) of the segment pairs of two polylines that may meet: midpoints
    closer than the two largest half-lengths plus ``tol`` (m) (a KD-tree query, so two
    long polylines cost about their number of segments, not its square)."""
    from scipy.spatial import cKDTree

    ma, mb = 0.5 * (a0 + a1), 0.5 * (b0 + b1)
    r = 0.5 * (np.linalg.norm(a1 - a0, axis=1).max() + np.linalg.norm(b1 - b0, axis=1).max()) + tol
    pairs = cKDTree(ma).query_ball_tree(cKDTree(mb), r)
    i = np.repeat(np.arange(len(pairs)), [len(p) for p in pairs])
    j = np.fromiter((k for p in pairs for k in p), dtype=int, count=len(i))
    return i, j


def segment_crossings(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray):
    """Parameters (s, t) of the crossing points a0 + s(a1 − a0) = b0 + t(b1 − b0) of
    segment pairs (each (n, 2)): arrays (n,), NaN where the segments are parallel."""
    d, e = a1 - a0, b1 - b0
    den = d[:, 0] * e[:, 1] - d[:, 1] * e[:, 0]
    ab = b0 - a0
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (ab[:, 0] * e[:, 1] - ab[:, 1] * e[:, 0]) / den
        t = (ab[:, 0] * d[:, 1] - ab[:, 1] * d[:, 0]) / den
    par = den == 0.0
    return np.where(par, np.nan, s), np.where(par, np.nan, t)


def segment_direction(crack: Crack, x: np.ndarray) -> np.ndarray:
    """Unit direction of the segment of ``crack`` nearest to the point x (2,)."""
    a, b = crack.segments
    ab = b - a
    t = np.clip(np.einsum("sk,sk->s", x - a, ab) / np.einsum("sk,sk->s", ab, ab), 0.0, 1.0)
    i = int(np.argmin(np.linalg.norm(a + t[:, None] * ab - x, axis=1)))
    return ab[i] / np.linalg.norm(ab[i])


def junction_angle(cracks: list[Crack], j: Junction) -> float:
    """Angle (degrees, 0..90) between the two cracks of junction ``j`` at its point."""
    x = np.asarray(j.point)
    d, e = (segment_direction(cracks[k], x) for k in (j.main, j.branch))
    return float(np.degrees(np.arcsin(min(1.0, abs(d[0] * e[1] - d[1] * e[0])))))


def _t_junctions(cracks: list[Crack], tol: float) -> list[Junction]:
    """T-junctions: a crack end within ``tol`` (m) of another crack's interior."""
    out = []
    for b, cb in enumerate(cracks):
        for m, cm in enumerate(cracks):
            if m == b:
                continue
            for end in (0, -1):
                p = cb.points[end]
                if abs(cm.signed_distance(p[None])[0]) > tol:
                    continue
                if min(np.linalg.norm(cm.points[[0, -1]] - p, axis=1)) <= tol:
                    raise ValueError(f"crack {b}'s end {p.tolist()} meets an end of crack {m}: crack ends may "
                                     "not meet (give them as one polyline)")
                inward = cb.points[1 if end == 0 else -2] - p
                q = p + 0.5 * inward  # a point of the branch off the main crack
                side = 1.0 if cm.signed_distance(q[None])[0] > 0 else -1.0
                out.append(Junction("T", m, b, (float(p[0]), float(p[1])), end, side))
    return out


def _x_junctions(cracks: list[Crack], tol: float) -> list[Junction]:
    """X-junctions: two segments crossing at a point interior to both polylines,
    farther than ``tol`` (m) from every crack end."""
    out = []
    for a, ca in enumerate(cracks):
        for b in range(a + 1, len(cracks)):
            cb = cracks[b]
            (a0, a1), (b0, b1) = ca.segments, cb.segments
            i, j = _candidate_pairs(a0, a1, b0, b1, tol)
            s, t = segment_crossings(a0[i], a1[i], b0[j], b1[j])
            la, lb = np.linalg.norm(a1 - a0, axis=1)[i], np.linalg.norm(b1 - b0, axis=1)[j]
            ok = (s * la > -tol) & ((1 - s) * la > -tol) & (t * lb > -tol) & ((1 - t) * lb > -tol)
            ends = np.vstack([ca.points[[0, -1]], cb.points[[0, -1]]])
            seen = []
            for n in np.nonzero(ok)[0]:
                x = a0[i[n]] + s[n] * (a1[i[n]] - a0[i[n]])
                if np.linalg.norm(ends - x, axis=1).min() <= tol or any(np.linalg.norm(x - y) <= tol for y in seen):
                    continue  # an end on the other crack (a T), or a vertex met twice
                seen.append(x)
                out.append(Junction("X", a, b, (float(x[0]), float(x[1]))))
    return out


def crack_junctions(cracks: list[Crack]) -> list[Junction]:
    """Every junction between the cracks (``Junction``), in a fixed order: T-junctions
    (a crack end within ``GEOM_TOL``·L of another crack's interior, L the larger of 1 m
    and the largest coordinate) and X-junctions (two segments crossing at a point
    interior to both polylines, farther than that from every end). Two crack ends that
    meet are refused (ValueError naming the cracks: give them as one polyline)."""
    scale = max([1.0] + [float(np.abs(c.points).max()) for c in cracks])
    tol = GEOM_TOL * scale
    return _t_junctions(cracks, tol) + _x_junctions(cracks, tol)


def close_t_ends(cracks: list[Crack], state: str = "junction") -> list[Junction]:
    """Make every crack end that lies on another crack (a T-junction) a non-tip with
    ``state``: it is not singular, the junction enrichment J spans the field there.
    Returns the T-junctions."""
    ts = [j for j in crack_junctions(cracks) if j.kind == "T"]
    for j in ts:
        c = cracks[j.branch]
        if j.end == 0:
            c.tip_start = False
        else:
            c.tip_end = False
        c.state[0 if j.end == 0 else 1] = state
    return ts


@dataclass
class Geometry:
    """All discontinuities: cracks (polylines) and cavities. ``penetrated`` maps a
    (crack, end) pair to the cavity its tip has entered; ``junctions()`` where the
    cracks meet (derived from the polylines, so a restart or a copy needs nothing more)."""

    cracks: list[Crack]
    cavities: list[Cavity] = field(default_factory=list)
    penetrated: dict[tuple[int, int], int] = field(default_factory=dict)

    def copy(self) -> Geometry:
        """An independent copy (cracks copied; cavities shared: they never change)."""
        cracks = [Crack(c.points.copy(), c.tip_start, c.tip_end, c.kind, list(c.state)) for c in self.cracks]
        return Geometry(cracks, list(self.cavities), dict(self.penetrated))

    def junctions(self) -> list[Junction]:
        """The T- and X-junctions of the cracks (``crack_junctions``)."""
        return crack_junctions(self.cracks)

    def tips(self) -> list[Tip]:
        """The singular (enriched) tips, in a fixed order."""
        return [t for k, c in enumerate(self.cracks) for t in c.tips(k)
                if (k, t.end) not in self.penetrated]
