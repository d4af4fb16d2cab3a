"""Global numbering of stacked ("blocked") dof layouts across MPI ranks, by block name.

A layout is an ordered set of named blocks ``name -> (IndexMap, bs)``. As in DOLFINx's
blocked matrices and vectors, rank r owns one contiguous global range that holds its
owned dofs of the first block, then of the second, and so on. ``indices(name)`` maps
the local dofs of a block (owned then ghosts, blocked by bs) to that global numbering.
The unknowns of an enriched problem are the blocks ``"u"`` (standard displacement),
``"enriched"`` and, with a fluid, ``"p"``; the rows of the prolongation P are ``"u"``
(background) and ``"cut"`` (the cut-mesh fields).
"""

from __future__ import annotations

import numpy as np
from dolfinx import common, la


class BlockLayout:
    """Stacked layout of named blocks (IndexMap, bs) on one communicator."""

    def __init__(self, blocks: dict[str, tuple[common.IndexMap, int]]):
        self.blocks = dict(blocks)
        self.names = list(self.blocks)
        ims = list(self.blocks.values())
        comm = ims[0][0].comm
        self.comm = comm
        sizes = np.array([im.size_local * bs for im, bs in ims], dtype=np.int64)
        all_sizes = np.array(comm.allgather(sizes))  # (nranks, nblocks)
        rank_total = all_sizes.sum(axis=1)
        rank_start = np.concatenate([[0], np.cumsum(rank_total)[:-1]])
        # offset of block b on rank r
        self._offset = rank_start[:, None] + np.concatenate(
            [np.zeros((len(all_sizes), 1), dtype=np.int64), np.cumsum(all_sizes, axis=1)[:, :-1]], axis=1)
        self._range_start = np.array(comm.allgather([im.local_range[0] for im, _ in ims]))
        self.size_local = int(sizes.sum())
        self.size_global = int(rank_total.sum())
        self.first = int(rank_start[comm.rank])  # the first global index this rank owns

    def __contains__(self, name: str) -> bool:
        return name in self.blocks

    def size(self, name: str) -> int:
        """Number of owned dofs of block ``name`` on this rank (blocked)."""
        im, bs = self.blocks[name]
        return im.size_local * bs

    def indices(self, name: str) -> np.ndarray:
        """Global indices of all local dofs (owned + ghost, blocked) of block ``name``."""
        b = self.names.index(name)
        im, bs = self.blocks[name]
        r = self.comm.rank
        owned = self._offset[r, b] + np.arange(im.size_local * bs, dtype=np.int64)
        g = np.asarray(im.ghosts, dtype=np.int64)
        o = np.asarray(im.owners, dtype=np.int64)
        ghost_nodes = self._offset[o, b] + (g - self._range_start[o, b]) * bs
        ghosts = (ghost_nodes[:, None] + np.arange(bs)[None, :]).ravel()
        return np.concatenate([owned, ghosts])

    def to_global(self, name: str, g: np.ndarray) -> np.ndarray:
        """Global indices (the same on every rank) of the dofs ``g`` of block ``name``,
        given by their global index in the block's IndexMap (bs 1)."""
        b = self.names.index(name)
        g = np.asarray(g, dtype=np.int64)
        o = np.searchsorted(self._range_start[:, b], g, side="right") - 1  # empty ranks share the next one's start
        return self._offset[o, b] + g - self._range_start[o, b]

    def owned(self, name: str) -> np.ndarray:
        """Global indices of the owned dofs of block ``name``."""
        return self.indices(name)[: self.size(name)]


def node_sum(imap: common.IndexMap, cell_nodes: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Sum per-cell values onto the nodes of the cells, across ranks.

    ``cell_nodes`` (nc, 3) local node indices of the cells this rank contributes
    (its owned cells), ``values`` (nc, m). Returns (n_local_nodes, m) totals, equal on
    the owner and on every rank that has the node as a ghost.
    """
    m = values.shape[1]
    v = la.vector(imap, m, dtype=np.float64)
    arr = v.array.reshape(-1, m)
    arr[:] = 0.0
    for j in range(cell_nodes.shape[1]):
        np.add.at(arr, cell_nodes[:, j], values)
    v.scatter_reverse(la.InsertMode.add)
    v.scatter_forward()
    return arr.copy()


def node_forward(imap: common.IndexMap, owned_values: np.ndarray) -> np.ndarray:
    """Owner values (n_local_nodes, m) copied to the ghosts; returns the full array."""
    m = owned_values.shape[1]
    v = la.vector(imap, m, dtype=np.float64)
    arr = v.array.reshape(-1, m)
    arr[:] = owned_values
    v.scatter_forward()
    return arr.copy()
