"""The fluid network of the hydraulic fractures: fluid nodes, pressure dofs, and the
1D (arc-length) operations of the lubrication problem (the pressure block of the
enriched space).

Fluid nodes sit where each HF crosses the edges of the background mesh, at its
polyline vertices, tips and injection point (paper Fig. 3): exactly the vertices of
the HF crack facets of the cut mesh. They are numbered by arc length s along each
crack; the pressure is P1 in s. Each fluid dof is owned by the rank that owns its crack
vertex, the other ranks whose facets use it hold it as a ghost: the fluid unknowns are
spread over the ranks as the crack is.

The cut-mesh field space carries the pressure as one extra scalar component whose
value at a crack vertex is the pressure of its fluid node (a row of P with a single 1),
so that UFL facet integrals see p, its tangential derivative and the opening together.
"""

from __future__ import annotations

import numpy as np
from dolfinx import common

from dolfrac.xfem.geometry import Crack


class FluidNetwork:
    """Fluid nodes of every HF crack of an ``EnrichedSpace`` (built by it).

    One graph over all fluid-carrying cracks: ``s[k]`` the sorted arc lengths of the
    nodes of crack k, ``dof[k]`` the fluid dof of each node. Nodes inside one meshed
    hole share one dof, whichever crack they are on: the lumped wellbore pressure,
    which connects the wings on either side and the cracks that meet in the hole. So do
    the nodes of two fluid-carrying cracks at a junction point (``joints``: an HF ending
    on a fluid-filled NF or on another HF), where the flux of the branches balances.
    ``components``: the connected networks (lists of cracks that share a dof);
    ``imap``: the fluid dof IndexMap (``owner``, ``column``, ``local``: see
    ``_distribute``); ``rows``: (W dof, fluid dof, weight) triplets of the pressure rows
    of P.
    """

    def __init__(self, comm, cracks: list[Crack], hf: list[int], facet_vertices: dict[int, np.ndarray],
                 vertex_x: np.ndarray, primary: dict[int, np.ndarray], h: float,
                 extra_s: dict[int, list[float]] | None = None, holes=(), joints=(),
                 owned_vertices: int | None = None):
        """``facet_vertices[k]``: W dofs of the crack-k facet vertices; ``primary[k]``:
        boolean per entry of it, True where the vertex is a crossing with a background
        edge (or a polyline vertex); the other crack vertices (sub-cell refinement
        points) get the pressure interpolated linearly in s between fluid nodes.
        ``holes``: (centre, radius) of meshed wellbores the cracks run through;
        ``joints``: junction points (x, y) of fluid-carrying cracks (each crack there must
        have a node: a polyline vertex or an ``extra_s``); ``owned_vertices``: the number of W dofs this rank owns (all, if None)."""
        self.cracks, self.hf = cracks, hf
        tol = 1e-9 * h
        self.s, self.dof = {}, {}
        self.rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (W dof, fluid dof, weight)
        n = 0
        shared: dict[tuple[str, int], int] = {}  # the dof of each hole / joint
        joints = np.asarray(joints, float).reshape(-1, 2)
        seen = np.empty(0, dtype=np.int64)  # the W dofs that have their pressure rows
        for k in hf:
            v = facet_vertices.get(k, np.empty(0, dtype=np.int64))
            sv = cracks[k].arc_length(vertex_x[v]) if len(v) else np.empty(0)
            prim = sv[primary[k]] if len(v) else np.empty(0)
            allv = np.concatenate(comm.allgather(prim) + [np.asarray((extra_s or {}).get(k, []), float)])
            allv.sort()
            keep = np.concatenate([[True], np.diff(allv) > tol]) if len(allv) else np.empty(0, bool)
            nodes = allv[keep]
            self.s[k] = nodes
            x = cracks[k].point_at(nodes)
            group: list[tuple[str, int] | None] = [None] * len(nodes)
            for i, (c, r) in enumerate(holes):
                for j in np.nonzero(np.hypot(x[:, 0] - c[0], x[:, 1] - c[1]) <= r * (1 + 1e-6))[0]:
                    group[j] = ("hole", i)
            for i, q in enumerate(joints):
                d = np.hypot(x[:, 0] - q[0], x[:, 1] - q[1])
                if len(d) and d.min() <= 1e-6 * h:
                    group[int(np.argmin(d))] = ("joint", i)
            dof = np.empty(len(nodes), dtype=np.int64)
            for i, g in enumerate(group):
                if g is not None and g in shared:
                    dof[i] = shared[g]
                else:
                    dof[i], n = n, n + 1
                    if g is not None:
                        shared[g] = dof[i]
            self.dof[k] = dof
            if len(v):  # a vertex on two cracks (at a joint) takes its pressure once
                fresh = ~np.isin(v, seen)
                seen = np.union1d(seen, v)
                v, sv = v[fresh], sv[fresh]
                j = np.clip(np.searchsorted(nodes, sv) - 1, 0, len(nodes) - 2)
                t = np.clip((sv - nodes[j]) / (nodes[j + 1] - nodes[j]), 0.0, 1.0)
                t[np.abs(t) < 1e-12] = 0.0
                t[np.abs(1 - t) < 1e-12] = 1.0
                self.rows.append((v, self.dof[k][j], 1.0 - t))
                self.rows.append((v, self.dof[k][j + 1], t))
        self.n = n
        self.components = _components(hf, self.dof)
        self._distribute(comm, owned_vertices)

    def _distribute(self, comm, owned_vertices: int | None) -> None:
        """Ownership of the fluid dofs: each dof is owned by the lowest rank that owns
        a crack vertex carrying it (rank 0 for a dof no vertex carries), so that the
        fluid unknowns are spread as the cut mesh is; the other ranks whose facets use it
        hold it as a ghost.
        ``owner[d]``, ``column[d]``: owning rank and global index in ``imap`` of every
        dof d (the same on all ranks: owned dofs numbered by rank, then in network
        order); ``local[d]``: its local index here (owned, then ghosts), −1 if unused."""
        n = self.n
        used = np.unique(np.concatenate([r[1][r[2] != 0] for r in self.rows])) if self.rows else np.empty(0, int)
        nv = np.iinfo(np.int64).max if owned_vertices is None else owned_vertices
        carried = np.unique(np.concatenate([r[1][(r[2] == 1.0) & (r[0] < nv)] for r in self.rows])) \
            if self.rows else np.empty(0, int)
        self.owner = np.full(n, comm.size, dtype=np.int64)
        for r, u in enumerate(comm.allgather(carried)):
            self.owner[u] = np.minimum(self.owner[u], r)
        self.owner[self.owner == comm.size] = 0
        self.column = np.empty(n, dtype=np.int64)
        self.column[np.argsort(self.owner, kind="stable")] = np.arange(n)
        owned = np.nonzero(self.owner == comm.rank)[0]
        ghosts = np.setdiff1d(used, owned)
        self.imap = common.IndexMap(comm, len(owned), self.column[ghosts], self.owner[ghosts].astype(np.int32), 8411)
        self.local = -np.ones(n, dtype=np.int64)
        self.local[owned] = np.arange(len(owned))
        self.local[ghosts] = len(owned) + np.arange(len(ghosts))

    def to_dofs(self, k: int, node_values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(fluid dofs, values) of per-node values of crack k, summed over the nodes
        that share a dof."""
        dofs, inv = np.unique(self.dof[k], return_inverse=True)
        out = np.zeros(len(dofs))
        np.add.at(out, inv, node_values)
        return dofs, out

    def node_x(self, k: int) -> np.ndarray:
        """Coordinates (n, 2) of the fluid nodes of crack k."""
        return self.cracks[k].point_at(self.s[k])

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


def _components(cracks: list[int], dof: dict[int, np.ndarray]) -> list[list[int]]:
    """The connected networks: cracks joined by a shared fluid dof (union–find)."""
    parent = {k: k for k in cracks}

    def root(k):
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    owner: dict[int, int] = {}
    for k in cracks:
        for d in dof[k]:
            j = owner.setdefault(int(d), k)
            parent[root(k)] = root(j)
    groups: dict[int, list[int]] = {}
    for k in cracks:
        groups.setdefault(root(k), []).append(k)
    return list(groups.values())
