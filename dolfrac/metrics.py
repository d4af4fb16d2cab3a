"""Path metrics of a run: how a fracture went past the cavities (Section 4.1's questions).

Pure functions of the crack polylines (m), the cavities and the pressure history; every
run writes them to ``summary.json`` (``path_metrics``), and ``dolfrac study`` tabulates
them across the runs of a study.

For a crack grown from an initial segment, per growing wing (an end that moved):

- ``max_deflection``: the largest distance of the wing's path from the line of the initial
  crack (m), signed (+ to the left of the initial direction of growth);
- ``tortuosity``: path length / distance between its ends (1 for a straight path);
- ``max_kink_deg``: the largest turn (°) between consecutive segments of the wing's path,
  the first against the initial direction (the kinks the path kept, after any
  local-symmetry correction);
- per cavity: ``closest``: the smallest distance from the path to the cavity wall (m, 0 if
  it entered), ``side``: ``"penetrated"``, ``"above"`` or ``"below"`` (where the wing passed
  the cavity's centre, relative to the initial line and its direction: "above" is the side
  the initial normal points to) or ``"short"`` (it never reached the cavity's abscissa);
- ``pressure_drop``: for a fluid-driven run, the fall of the injection pressure (Pa) from
  the step where the first growing tip reaches the cavity's abscissa to the last step
  (None if it never does).
"""

from __future__ import annotations

import numpy as np

from dolfrac.xfem.geometry import Cavity


def _wing(points: np.ndarray, initial: np.ndarray, end: int) -> np.ndarray:
    """The path grown at ``end`` (0: first point, −1: last) of a polyline whose initial
    polyline was ``initial``: the points from the initial end on, in order of growth."""
    n0 = len(initial)
    grown = len(points) - n0
    if grown <= 0:
        return points[[0]] if end == 0 else points[[-1]]
    if end == 0:
        # the wing grown at the start: prepended points, from the initial end outwards
        k = _prefix_length(points, initial)
        return points[: k + 1][::-1]
    k = _suffix_start(points, initial)
    return points[k:]


def _prefix_length(points, initial) -> int:
    """How many points were prepended (the initial first point's index in ``points``)."""
    d = np.linalg.norm(points - initial[0], axis=1)
    return int(np.argmin(d))


def _suffix_start(points, initial) -> int:
    """The index in ``points`` of the initial last point."""
    d = np.linalg.norm(points - initial[-1], axis=1)
    return int(np.argmin(d))


def wing_metrics(path: np.ndarray, origin: np.ndarray, direction: np.ndarray, cavities: list[Cavity]) -> dict:
    """Metrics of one wing ``path`` (n, 2) grown from ``origin`` in the initial unit
    ``direction``."""
    normal = np.array([-direction[1], direction[0]])
    rel = path - origin
    lateral = rel @ normal
    along = rel @ direction
    i = int(np.argmax(np.abs(lateral))) if len(lateral) else 0
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    chord = float(np.linalg.norm(path[-1] - path[0])) if len(path) > 1 else 0.0
    d = np.vstack([direction[None], np.diff(path, axis=0)[seg > 0]])
    turns = np.arctan2(d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0], np.einsum("ij,ij->i", d[:-1], d[1:]))
    out = {"max_deflection": float(lateral[i]) if len(lateral) else 0.0,
           "length": float(seg.sum()), "tortuosity": float(seg.sum() / chord) if chord > 0 else 1.0,
           "max_kink_deg": float(np.degrees(np.abs(turns).max())) if len(turns) else 0.0,
           "cavities": []}
    for cav in cavities:
        out["cavities"].append(_pass(path, cav, origin, direction, normal, along))
    return out


def _pass(path, cav: Cavity, origin, direction, normal, along) -> dict:
    """How a wing went past one cavity."""
    dense = _densify(path)
    chi = cav.levelset(dense)
    closest = float(max(chi.min(), 0.0))
    c_along = float((cav.center - origin) @ direction)
    if np.any(chi <= 0):
        side = "penetrated"
    elif along.max() < c_along:
        side = "short"
    else:
        j = int(np.searchsorted(np.maximum.accumulate(along), c_along))
        j = min(max(j, 0), len(path) - 1)
        side = "above" if float((path[j] - cav.center) @ normal) > 0 else "below"
    return {"closest": closest, "side": side}


def _densify(path: np.ndarray, n: int = 20) -> np.ndarray:
    """Points along the polyline (n per segment), for distances to curved walls."""
    if len(path) < 2:
        return path
    t = np.linspace(0.0, 1.0, n, endpoint=False)
    a, b = path[:-1], path[1:]
    pts = (a[:, None] + (b - a)[:, None] * t[None, :, None]).reshape(-1, 2)
    return np.vstack([pts, path[-1:]])


def crack_metrics(points: np.ndarray, initial: np.ndarray, cavities: list[Cavity]) -> dict:
    """Metrics of every wing of a crack that grew (its first/last point moved)."""
    points, initial = np.asarray(points, float), np.asarray(initial, float)
    out = {}
    for end, key in ((0, "start"), (-1, "end")):
        wing = _wing(points, initial, end)
        if len(wing) < 2:
            continue
        a, b = (initial[1], initial[0]) if end == 0 else (initial[-2], initial[-1])
        d = (b - a) / np.linalg.norm(b - a)
        out[key] = wing_metrics(wing, b, d, cavities)
    return out


def pressure_drop(rows: list[dict], tips: list[dict], cavities: list[Cavity], name: str = "inj") -> float | None:
    """The fall of the injection pressure ``p_<name>`` (Pa) from the first step at which a
    growing tip is past the first cavity's centre (along x) to the last step; None if none is."""
    if not rows or not cavities or f"p_{name}" not in rows[0]:
        return None
    cx = cavities[0].center[0]
    # rows carried over by a restart are the CSV's text
    past = sorted({int(float(r["step"])) for r in tips if float(r.get("advance") or 0.0) > 0 and float(r["x"]) >= cx})
    if not past:
        return None
    p = {int(float(r["step"])): float(r[f"p_{name}"]) for r in rows}
    return p[past[0]] - p[max(p)]
