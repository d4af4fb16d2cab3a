"""The geometric part of a propagation step: where a tip goes, and what stops it.

A tip advances by a given length in its kinked direction (``advance``); a new segment
that leaves the solid is cut where it does: at a level-set cavity the tip penetrates
(Eq. (9) enrichment from then on), at the outer boundary or a meshed hole it leaves
the domain (``grow`` records the state). A new segment that reaches a natural
fracture is cut there and the crossing decision is taken (``crossing``: extended
Renshaw–Pollard with the stresses of the solution): the HF crosses (it continues one
increment past the NF on its line: an X-junction) or is arrested (its end is the
intersection point, no longer a tip: a T-junction). Another hydraulic or propped
fracture is an obstacle of the same kind (``fractures``), decided with its own contact
law.
"""

from dataclasses import dataclass, field

import numpy as np

from dolfrac.xfem.geometry import Cavity


@dataclass
class Obstacles:
    """What stops a tip: the domain rectangle (xmin, ymin, xmax, ymax), meshed holes
    ((cx, cy), r), level-set cavities (``levelset.Cavity``) and natural fractures
    (crack index → polyline points (n, 2), m)."""

    bounds: tuple[float, float, float, float]
    holes: list
    cavities: list
    natural: dict[int, np.ndarray] = field(default_factory=dict)


def segment_polyline_hit(p: np.ndarray, q: np.ndarray, pts: np.ndarray) -> float:
    """The first t ∈ (0, 1] at which the segment p + t(q − p) meets the polyline
    ``pts`` (a crossing or a touch), inf if it does not."""
    a, b = pts[:-1], pts[1:]
    d, e = q - p, b - a
    den = d[0] * e[:, 1] - d[1] * e[:, 0]
    ap = a - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ap[:, 0] * e[:, 1] - ap[:, 1] * e[:, 0]) / den
        u = (ap[:, 0] * d[1] - ap[:, 1] * d[0]) / den
    hit = (den != 0) & (t > 0) & (t <= 1) & (u >= 0) & (u <= 1)
    return float(t[hit].min()) if hit.any() else np.inf


def kinked_direction(direction: np.ndarray, alpha: float) -> np.ndarray:
    """The tip direction rotated by the kink angle α (counter-clockwise positive)."""
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([c * direction[0] - s * direction[1], s * direction[0] + c * direction[1]])


def _exit_parameter(p: np.ndarray, q: np.ndarray, obs: Obstacles) -> tuple[float, str, int]:
    """First t ∈ (0, 1] where p + t(q − p) leaves the solid: (t, event, index)."""
    best = (np.inf, "", -1)
    d = q - p
    x0, y0, x1, y1 = obs.bounds
    for k, (lo, hi) in enumerate(((x0, x1), (y0, y1))):
        for bound in (lo, hi):
            if d[k] != 0.0:
                t = (bound - p[k]) / d[k]
                if 0.0 < t <= 1.0 and t < best[0]:
                    best = (t, "left-domain", -1)
    for i, ((cx, cy), r) in enumerate(obs.holes):
        ts = Cavity.circle((cx, cy), r).segment_intersections(p, q)
        if len(ts) and ts[0] < best[0]:
            best = (float(ts[0]), "left-domain", -1)
    for j, cav in enumerate(obs.cavities):
        ts = cav.segment_intersections(p, q)
        if len(ts) and ts[0] < best[0]:
            best = (float(ts[0]), "penetrated", j)
    for k, pts in obs.natural.items():
        t = segment_polyline_hit(p, q, pts)
        if t < best[0]:
            best = (t, "reached", k)
    return best


def advance(p: np.ndarray, direction: np.ndarray, alpha: float, increment: float, obs: Obstacles,
            overshoot: float) -> tuple[np.ndarray, str, int]:
    """New tip position after a fixed ``increment`` in the kinked direction.

    If the new segment leaves the solid, it is cut where it does: for a cavity the
    crack is prolonged by ``overshoot`` (m) into it (the tip then lies inside the
    cavity boundary; event "penetrated", cavity index), for the outer boundary or a
    meshed hole by ``overshoot`` beyond it (event "left-domain"). If it first meets a
    natural fracture, the point where it does (event "reached", the NF's crack index).
    Otherwise the event is "active"."""
    dnew = kinked_direction(direction, alpha)
    q = p + increment * dnew
    t, event, j = _exit_parameter(p, q, obs)
    if not np.isfinite(t):
        return q, "active", -1
    if event == "reached":
        return p + t * increment * dnew, event, j
    return p + (t * increment + overshoot) * dnew, event, j


def past_cavities(tip, cavities) -> bool:
    """Whether the tip lies beyond every cavity along its direction of growth:
    (x_tip − x_c)·d > the cavity's larger semi-axis (it can no longer run into one)."""
    return all(float((tip.position - c.center) @ tip.direction) > max(c.A, c.B) for c in cavities)


def grow(geo, tip, q: np.ndarray, event: str, cavity: int, h: float = 0.0) -> None:
    """Apply an ``advance`` to the geometry (``enrichment.Geometry``): append the new
    tip position; a tip that penetrated a cavity, left the domain or was arrested at a
    natural fracture stops (it is no longer singular) and records its state. An arrest
    nearer than 0.1 h (m, the tip's cell size) to the old tip moves the end there instead
    of adding a sliver segment."""
    crack = geo.cracks[tip.crack]
    e = 0 if tip.end == 0 else 1
    if event == "arrested" and np.linalg.norm(q - tip.position) < 0.1 * h:
        crack.points[0 if tip.end == 0 else -1] = q
    else:
        crack.advance(tip.end, q)
    if event == "active":
        return
    crack.state[e] = event
    if e == 0:
        crack.tip_start = False
    else:
        crack.tip_end = False
    if event == "penetrated":
        geo.penetrated[(tip.crack, tip.end)] = cavity


# -- the tip advance of a step (every kind of run) ------------------------------------

ADVANCE_TOL = 1e-2  # tips within 1 % of the critical one advance together
LOCAL_SYMMETRY = 0.1  # |K_II|/|K_I| of flipped sign after a kink above which it is corrected (``local_symmetry``)


def critical_tips(ratio: np.ndarray, can_grow: np.ndarray, tol: float = ADVANCE_TOL) -> np.ndarray:
    """The tips that advance in a step: those that may grow with a propagation ratio
    (1: critical) within ``tol`` of 1 or of the largest one."""
    ratio, can_grow = np.asarray(ratio, float), np.asarray(can_grow, bool)
    if not can_grow.any():
        return can_grow
    return can_grow & (ratio >= min(1 - tol, float(np.max(np.where(can_grow, ratio, -np.inf)))))


@dataclass(frozen=True)
class Kink:
    """The last advance of a tip: kink angle α (rad), K_II before it (Pa·m^½), the old
    tip position, its direction, and the length advanced (m)."""

    alpha: float
    KII: float
    start: np.ndarray
    direction: np.ndarray
    length: float


def nudge(bg, p: np.ndarray, d: np.ndarray, h: float) -> np.ndarray:
    """Move a new tip slightly along its direction if it lies within 1e-3·h of a
    background edge or node (robust tip cells; the shift is at most 5e-3·h).
    ``bg``: ``xfem.Background``."""
    from mpi4py import MPI

    from dolfrac.xfem.cut import barycentric

    cx = bg.cells_x()
    near = np.nonzero(np.linalg.norm(cx.mean(axis=1) - p, axis=1) < 2 * h)[0]
    comm = bg.mesh.comm
    q = p
    for k in range(6):
        q = p + k * 1e-3 * h * d
        lam = barycentric(cx[near], np.broadcast_to(q, (len(near), 1, 2)).copy())[:, 0] if len(near) \
            else np.ones((0, 3))
        inside = np.all(lam >= -1e-12, axis=1)
        margin = comm.allreduce(lam[inside].min(axis=1).max() if inside.any() else -1.0, op=MPI.MAX)
        if margin > 1e-3 or margin < 0:
            return q
    return q


def fractures(obs: Obstacles, geo, k: int) -> Obstacles:
    """``obs`` with, for a tip of crack k, every other crack that is not a natural
    fracture (hydraulic, propped: they grow, so their current polylines) as an obstacle
    it may reach (``Obstacles.natural``: the crossing decision)."""
    others = {j: c.points.copy() for j, c in enumerate(geo.cracks) if j != k and c.kind != "NF"}
    return Obstacles(obs.bounds, obs.holes, obs.cavities, {**obs.natural, **others}) if others else obs


def _through(q: np.ndarray, d: np.ndarray, da: float, k: int, obs: Obstacles, overshoot: float,
             cross) -> tuple[np.ndarray, str, int]:
    """Where a tip goes that reached natural fracture k at q (m) along the unit d:
    ``cross(q, d, k)`` (True: it crosses) decides; across, it continues to q + da·d (an
    ``advance`` from q without that NF: a cavity, the boundary or a further NF on the
    way act as usual, a further NF decided again); arrested, it ends at q."""
    crossed = set()
    while cross(q, d, k):
        crossed.add(k)
        rest = Obstacles(obs.bounds, obs.holes, obs.cavities, {i: p for i, p in obs.natural.items() if i not in crossed})
        q, event, k = advance(q, d, 0.0, da, rest, overshoot)
        if event != "reached":
            return q, event, k
    return q, "arrested", k


def advance_tips(geo, tips, sifs: list[dict], lengths: np.ndarray, obs: Obstacles, tip_h, bg=None,
                 cross=None) -> dict:
    """Advance every tip t by ``lengths[t]`` (m, 0: it stays) in the kink direction of
    its SIFs (Eq. (18)): cut at a cavity (penetrates), the boundary or a meshed hole
    (leaves the domain), a natural fracture or another fracture (``fractures``;
    ``cross(t, q, d, k)`` says whether tip t, reaching crack k at q (m) along the unit d,
    crosses it: see ``_through``; without it every such tip is arrested), moved off
    background edges (``nudge``, given ``bg``).
    Returns the ``Kink`` of each tip that is still active, by (crack, end)."""
    from dolfrac.propagation.criteria import kink_angle

    kinks = {}
    for t, (tip, s) in enumerate(zip(tips, sifs)):
        da = float(lengths[t])
        if da <= 0:
            continue
        alpha = float(kink_angle(s["KI"], s["KII"]))
        h = tip_h[t]
        d = kinked_direction(tip.direction, alpha)
        obs_t = fractures(obs, geo, tip.crack)
        q, event, j = advance(tip.position, tip.direction, alpha, da, obs_t, overshoot=0.1 * h)
        if event == "reached":
            q, event, j = _through(q, d, da, j, obs_t, 0.1 * h,
                                   (lambda x, e, k, t=t: cross(t, x, e, k)) if cross else (lambda x, e, k: False))
        if event == "active" and bg is not None:
            q = nudge(bg, q, d, h)
        grow(geo, tip, q, event, j, h)
        if event == "active":
            kinks[(tip.crack, tip.end)] = Kink(alpha, s["KII"], tip.position, tip.direction, da)
    return kinks


def local_symmetry(geo, tips, sifs: list[dict], kinks: dict, obs: Obstacles, tip_h) -> int:
    """The principle of local symmetry over a finite increment: a tip whose K_II
    changed sign after its last kink α overshot the curving path. Corrected are the
    overshoots that do not die out under Eq. (18) alone: a K_II of flipped sign above
    ``LOCAL_SYMMETRY`` K_I (a tip shut after its advance too: in a fluid-driven step the
    fluid has not filled the new segment yet, and the shear of a deviatoric in-situ
    stress on a segment that turned too far gives a K_II of opposite sign, several times
    K_IC, at any K_I), or one at least as large as the K_II before the kink, which would
    grow into a zigzag (a KGD in the viscosity vertex zigzagged about its line of
    symmetry, its kinks growing ×1.5 a step from 0.1° to 3°: the K_II computed just after
    a kink one element long is ~1.5× the Cotterell–Rice k_II = K_I α/2). A smaller
    overshoot (e.g. after the first kink of a mixed-mode crack) decays at the next kink
    as the paper's scheme has it.

    K_II varies about linearly with the kink angle, from K_II,prev at α = 0 (the
    straight continuation sees about the same field) to K_II at α, so K_II = 0 at
    α* = α K_II,prev/(K_II,prev − K_II): the last segment is turned to α* about its
    start (same length; in the zigzag α* = α/2.5). ``kinks``: the ``advance_tips`` of the
    last step; only active tips turn. Returns the number of tips turned (the step is then
    solved again)."""
    moved = 0
    for t, (tip, s) in enumerate(zip(tips, sifs)):
        k = kinks.get((tip.crack, tip.end))
        # a tip that stopped (arrested at an obstacle, propped) keeps its path
        if k is None or geo.cracks[tip.crack].state[0 if tip.end == 0 else 1] != "active":
            continue
        if s["KII"] * k.KII >= 0 or abs(s["KII"]) < min(LOCAL_SYMMETRY * abs(s["KI"]), abs(k.KII)):
            continue
        a_star = k.alpha * k.KII / (k.KII - s["KII"])
        q, event, _ = advance(k.start, k.direction, a_star, k.length, fractures(obs, geo, tip.crack), 0.1 * tip_h[t])
        if event == "active":
            geo.cracks[tip.crack].points[0 if tip.end == 0 else -1] = q
            moved += 1
    return moved
