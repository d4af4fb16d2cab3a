"""Probes: the stress and displacement at given points and along lines, and the opening
of the cracks a line crosses, at every step (``[[probe]]`` of a case file; the run
loop's ``Recorder`` writes them to ``steps/probes_XXXX.csv``).

A row per sample point (``kind`` = "point" or "line"): the displacement u (m) of
Eq. (7) at the point (``xfem.evaluate.at_points``: exact, the enriched field of its
sub-cell) and the recovered Cauchy stress σ (Pa, tension positive;
``models.elastic.stress_at``: the affine least-squares fit of the cell stresses within
2.5 cell sizes, over the samples of all ranks; near a crack the fit mixes the cells of
both faces). A point inside a cavity or a hole has no values (NaN: an empty cell).
A row per crossing of a line with a crack (``kind`` = "crossing"): the jump of the
displacement [[u]] = u(x + δn) − u(x − δn) across the crack at the crossing x (n the
unit normal of the crack segment there, δ = 10⁻⁶ of the smallest cell size), as the
opening w_n = [[u]]·n (> 0 when the faces separate) and the slip w_t = [[u]]·t
(t = the segment's direction, from the crack's first point towards its last).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

from dolfrac.models.elastic import ElasticModel, State, cell_stresses, stress_at
from dolfrac.xfem import evaluate

JUMP_OFFSET = 1e-6  # δ of the crack jump, in units of the smallest background cell size


@dataclass(frozen=True)
class Probe:
    """A named probe: the sample ``points`` (n, 2) (m) of a point (n = 1) or a line
    (``line`` True: n equally spaced points, ends included)."""

    name: str
    points: np.ndarray
    line: bool

    @classmethod
    def from_case(cls, case) -> tuple[Probe, ...]:
        """The ``[[probe]]`` tables of a validated case."""
        out = []
        for name, p in zip(case.probe_names(), case.probe):
            if p.line is None:
                out.append(cls(name, np.array([p.point], float), False))
            else:
                a, b = (np.asarray(q, float) for q in p.line)
                out.append(cls(name, a + np.linspace(0.0, 1.0, p.n)[:, None] * (b - a), True))
        return tuple(out)


def _combine(comm: MPI.Comm, a: np.ndarray) -> np.ndarray:
    """The value each rank found (NaN elsewhere) on every rank: the mean of the finite
    ones (a point on a rank boundary is found by both), NaN where none found one."""
    ok = np.isfinite(a)
    total, count = np.zeros_like(a), np.zeros(a.shape)
    comm.Allreduce(np.where(ok, a, 0.0), total, op=MPI.SUM)
    comm.Allreduce(ok.astype(float), count, op=MPI.SUM)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1.0), np.nan)


def displacement(state: State, x: np.ndarray) -> np.ndarray:
    """u (n, 2) (m) at points x (n, 2), on every rank (NaN inside cavities and holes)."""
    u, _ = evaluate.at_points(state.es, state.w, state.u_bg, np.asarray(x, float))
    return _combine(state.es.comm, u)


def crossings(geo, a: np.ndarray, b: np.ndarray) -> list[tuple[int, np.ndarray, float, np.ndarray]]:
    """Where segment a→b crosses the cracks of ``geo``: (crack, point, s = distance from
    a (m), unit direction t of the crack segment there), ordered by s. A crossing at a
    crack's polyline vertex is reported once."""
    out = []
    d = b - a
    for k, crack in enumerate(geo.cracks):
        p, q = crack.segments
        e = q - p
        den = d[0] * e[:, 1] - d[1] * e[:, 0]
        ok = np.abs(den) > 1e-300
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((p[:, 0] - a[0]) * e[:, 1] - (p[:, 1] - a[1]) * e[:, 0]) / den  # along a→b
            u = ((p[:, 0] - a[0]) * d[1] - (p[:, 1] - a[1]) * d[0]) / den  # along the crack segment
        seen: list[float] = []
        for j in np.nonzero(ok & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1))[0]:
            if any(abs(t[j] - s) < 1e-12 for s in seen):
                continue
            seen.append(t[j])
            out.append((k, a + t[j] * d, float(t[j] * np.linalg.norm(d)), e[j] / np.linalg.norm(e[j])))
    return sorted(out, key=lambda c: c[2])


def _inside(bounds, x) -> bool:
    return bounds[0] <= x[0] <= bounds[2] and bounds[1] <= x[1] <= bounds[3]


def sample(model: ElasticModel, state: State, probes, step: int) -> list[dict]:
    """The CSV rows of every probe at a solved step (collective: every rank returns
    them). Units: m, Pa."""
    if not probes:
        return []
    x = np.concatenate([p.points for p in probes])
    u = displacement(state, x)
    sig = stress_at(model, state, x, cell_stresses(model, state, gathered=True))
    rows, i = [], 0
    for p in probes:
        s = np.linalg.norm(p.points - p.points[0], axis=1)
        for j, xj in enumerate(p.points):
            rows.append({"step": step, "probe": p.name, "kind": "line" if p.line else "point", "index": j,
                         "s": s[j], "x": xj[0], "y": xj[1], "ux": u[i, 0], "uy": u[i, 1], "sxx": sig[i, 0, 0],
                         "syy": sig[i, 1, 1], "sxy": sig[i, 0, 1]})
            i += 1
        if p.line:
            rows += _crossing_rows(model, state, p, step)
    return rows


def _crossing_rows(model: ElasticModel, state: State, p: Probe, step: int) -> list[dict]:
    """The rows of the crack crossings of line probe ``p`` (inside the domain)."""
    found = [c for c in crossings(state.es.geo, p.points[0], p.points[-1]) if _inside(model.md.bounds, c[1])]
    if not found:
        return []
    delta = JUMP_OFFSET * state.es.bg.hmin
    xc = np.array([c[1] for c in found])
    t = np.array([c[3] for c in found])
    n = np.stack([-t[:, 1], t[:, 0]], axis=1)
    jump = displacement(state, xc + delta * n) - displacement(state, xc - delta * n)
    return [{"step": step, "probe": p.name, "kind": "crossing", "index": j, "s": s, "x": x[0], "y": x[1],
             "crack": k, "opening": float(jump[j] @ n[j]), "slip": float(jump[j] @ t[j])}
            for j, (k, x, s, _) in enumerate(found)]
