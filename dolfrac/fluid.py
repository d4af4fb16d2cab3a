"""The fluid network of the hydraulic fractures: fluid nodes, pressure dofs, and the
1D (arc-length) operations of the lubrication problem.

Fluid nodes sit where each HF crosses the edges of the background mesh, at its
polyline vertices, tips and injection point (paper Fig. 3): exactly the vertices of
the HF crack facets of the cut mesh. They are numbered by arc length s along each
crack; the pressure is P1 in s. Fluid dofs are few (hundreds): rank 0 owns them all,
the other ranks hold the ones their crack facets touch as ghosts.

The cut-mesh field space carries the pressure as one extra scalar component whose
value at a crack vertex is the pressure of its fluid node (a row of P with a single 1),
so that UFL facet integrals see p, its tangential derivative and the opening together.
"""

from __future__ import annotations

import numpy as np
from dolfinx import common

from dolfrac.levelset import Crack


def arc_length(crack: Crack, x: np.ndarray) -> np.ndarray:
    """Arc length s (m) along the polyline of the points x (n, 2) that lie on it."""
    a, b = crack.segments
    ab = b - a
    L = np.linalg.norm(ab, axis=1)
    t = np.einsum("nsk,sk->ns", x[:, None, :] - a[None], ab) / L**2
    tc = np.clip(t, 0.0, 1.0)
    d = np.linalg.norm(x[:, None, :] - (a[None] + tc[..., None] * ab[None]), axis=2)
    k = np.argmin(d, axis=1)
    start = np.concatenate([[0.0], np.cumsum(L)[:-1]])
    return start[k] + tc[np.arange(len(x)), k] * L[k]


class FluidNetwork:
    """Fluid nodes of every HF crack of an ``EnrichedSpace`` (built by it).

    ``s[k]``: sorted arc lengths of the nodes of crack k; ``dof[k]``: the fluid dof
    of each node (nodes inside one meshed hole share one: the lumped wellbore
    pressure, which connects the wings on either side); ``offset[k]``: first fluid dof
    of crack k; ``imap``: the fluid dof IndexMap (rank 0 owns all); ``rows``: (W dof,
    fluid dof, weight) triplets of the pressure rows of P.
    """

    def __init__(self, comm, cracks: list[Crack], hf: list[int], facet_vertices: dict[int, np.ndarray],
                 vertex_x: np.ndarray, primary: dict[int, np.ndarray], h: float,
                 extra_s: dict[int, list[float]] | None = None, holes=()):
        """``facet_vertices[k]``: W dofs of the crack-k facet vertices; ``primary[k]``:
        boolean per entry of it, True where the vertex is a crossing with a background
        edge (or a polyline vertex); the other crack vertices (sub-cell refinement
        points) get the pressure interpolated linearly in s between fluid nodes.
        ``holes``: (centre, radius) of meshed wellbores the cracks run through."""
        self.cracks, self.hf = cracks, hf
        tol = 1e-9 * h
        self.s, self.offset, self.dof = {}, {}, {}
        self.rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (W dof, fluid dof, weight)
        n = 0
        for k in hf:
            v = facet_vertices.get(k, np.empty(0, dtype=np.int64))
            sv = arc_length(cracks[k], vertex_x[v]) if len(v) else np.empty(0)
            prim = sv[primary[k]] if len(v) else np.empty(0)
            allv = np.concatenate(comm.allgather(prim) + [np.asarray((extra_s or {}).get(k, []), float)])
            allv.sort()
            keep = np.concatenate([[True], np.diff(allv) > tol]) if len(allv) else np.empty(0, bool)
            nodes = allv[keep]
            self.s[k], self.offset[k] = nodes, n
            x = point_at(cracks[k], nodes)
            hole = np.full(len(nodes), -1)
            for i, (c, r) in enumerate(holes):
                hole[np.hypot(x[:, 0] - c[0], x[:, 1] - c[1]) <= r * (1 + 1e-6)] = i
            new = np.concatenate([[True], (hole[1:] < 0) | (hole[1:] != hole[:-1])])
            local = np.cumsum(new) - 1
            self.dof[k] = n + local
            if len(v):
                j = np.clip(np.searchsorted(nodes, sv) - 1, 0, len(nodes) - 2)
                t = np.clip((sv - nodes[j]) / (nodes[j + 1] - nodes[j]), 0.0, 1.0)
                t[np.abs(t) < 1e-12] = 0.0
                t[np.abs(1 - t) < 1e-12] = 1.0
                self.rows.append((v, self.dof[k][j], 1.0 - t))
                self.rows.append((v, self.dof[k][j + 1], t))
            n += int(local[-1]) + 1 if len(nodes) else 0
        self.n = n
        used = np.unique(np.concatenate([r[1][r[2] != 0] for r in self.rows])) if self.rows else np.empty(0, int)
        if comm.rank == 0:
            self.imap = common.IndexMap(comm, n, np.empty(0, np.int64), np.empty(0, np.int32), 8411)
            self.local = np.arange(n)
        else:
            self.imap = common.IndexMap(comm, 0, used.astype(np.int64), np.zeros(len(used), np.int32), 8411)
            self.local = -np.ones(n, dtype=np.int64)
            self.local[used] = np.arange(len(used))

    def to_dofs(self, k: int, node_values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(fluid dofs, values) of per-node values of crack k, summed over the nodes
        that share a dof."""
        dofs, inv = np.unique(self.dof[k], return_inverse=True)
        out = np.zeros(len(dofs))
        np.add.at(out, inv, node_values)
        return dofs, out

    def node_x(self, k: int) -> np.ndarray:
        """Coordinates (n, 2) of the fluid nodes of crack k."""
        return point_at(self.cracks[k], self.s[k])

    def hat_integrals(self, k: int, s: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Σ_q values_q φ_i(s_q) for the P1 hat functions φ_i of crack k's nodes."""
        nodes = self.s[k]
        out = np.zeros(len(nodes))
        if len(nodes) < 2 or len(s) == 0:
            return out
        j = np.clip(np.searchsorted(nodes, s) - 1, 0, len(nodes) - 2)
        t = np.clip((s - nodes[j]) / (nodes[j + 1] - nodes[j]), 0.0, 1.0)
        np.add.at(out, j, (1 - t) * values)
        np.add.at(out, j + 1, t * values)
        return out


def point_at(crack: Crack, s: np.ndarray) -> np.ndarray:
    """Points (n, 2) at arc lengths s along the polyline."""
    a, b = crack.segments
    L = np.linalg.norm(b - a, axis=1)
    start = np.concatenate([[0.0], np.cumsum(L)])
    k = np.clip(np.searchsorted(start, s, side="right") - 1, 0, len(L) - 1)
    t = (np.asarray(s) - start[k]) / L[k]
    return a[k] + t[:, None] * (b[k] - a[k])


def carter_leakoff(C_L: float, t0: np.ndarray, t_n: float, t_np1: float) -> np.ndarray:
    """Leaked volume per unit crack length over [t_n, t_{n+1}] (m) of Eq. (4),
    g_L = 2C_L/√(t − t0), integrated exactly: 4C_L(√(t_{n+1} − t0) − √(t_n − t0)),
    with t − t0 clipped at 0 before the fluid arrives."""
    a = np.sqrt(np.maximum(t_np1 - t0, 0.0))
    b = np.sqrt(np.maximum(t_n - t0, 0.0))
    return 4.0 * C_L * (a - b)
