"""The background mesh: its vector P1 space, node coordinates and boundary edge tags.

Everything of the XFEM model lives on this fixed mesh: the standard displacement is
its vector P1 field, enriched dofs sit on its nodes, and the cut quadrature refines
its cells (``cut``, ``intmesh``). It never sees the cracks or cavities.
"""

from __future__ import annotations

import numpy as np
from dolfinx import fem, mesh as dmesh
from mpi4py import MPI
from scipy.spatial import cKDTree

from dolfrac.xfem import cut


class Background:
    """The background mesh with its vector P1 space and node geometry.

    ``xn`` (n_nodes, 2) node coordinates (owned + ghost), ``cell_nodes`` (n_cells, 3)
    nodes of the local cells (owned first), ``edge_tag`` (n_owned, 3) the boundary id
    of the cell edge opposite local node j (0 if interior).
    """

    def __init__(self, msh: dmesh.Mesh, facet_tags: dmesh.MeshTags | None):
        self.mesh = msh
        self.V = fem.functionspace(msh, ("Lagrange", 1, (2,)))
        self.imap = self.V.dofmap.index_map
        self.xn = self.V.tabulate_dof_coordinates()[:, :2].copy()
        self.cell_nodes = self.V.dofmap.list.astype(np.int64)
        self.n_owned = msh.topology.index_map(2).size_local
        self.facet_tags = facet_tags
        self.cavity_cache = cut.CavityCache()
        tdim = 2
        msh.topology.create_connectivity(1, tdim)
        msh.topology.create_connectivity(tdim, 1)
        self.edge_tag = np.zeros((self.n_owned, 3), dtype=np.int32)
        if facet_tags is not None and len(facet_tags.indices):
            fx = dmesh.entities_to_geometry(msh, 1, facet_tags.indices)
            mid = msh.geometry.x[fx][:, :, :2].mean(axis=1)
            tree = cKDTree(mid)
            cx = self.cells_x()
            emid = 0.5 * (cx[:, [1, 2, 0]] + cx[:, [2, 0, 1]])  # edge opposite node j
            h = np.sqrt(np.abs(cut.triangle_area(cx))).min()
            d, idx = tree.query(emid.reshape(-1, 2), distance_upper_bound=1e-6 * h)
            hit = np.isfinite(d)
            tags = np.zeros(len(d), dtype=np.int32)
            tags[hit] = facet_tags.values[idx[hit]]
            self.edge_tag = tags.reshape(-1, 3)

    def cells_x(self, cells: np.ndarray | None = None) -> np.ndarray:
        """Vertex coordinates (n, 3, 2) of local cells (default: the owned cells)."""
        c = np.arange(self.n_owned) if cells is None else cells
        return self.xn[self.cell_nodes[c]]

    @property
    def hmin(self) -> float:
        return float(self.mesh.comm.allreduce(np.sqrt(np.abs(cut.triangle_area(self.cells_x())).min()),
                                              op=MPI.MIN))
