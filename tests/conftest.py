"""Shared fixtures.

``verification_rows(name)``: the rows of ``dolfrac.verification.run([name])``, computed
once per session (test_verification checks them, test_mpi compares MPI runs with them).

``structured_plate(...)``: a ``MeshData`` on a structured DOLFINx rectangle mesh
(``create_rectangle``) with the boundary ids of ``meshes.generators`` (left 1, right 2,
bottom 3, top 4), for problems whose crack must run exactly through mesh nodes or
along mesh edges.
"""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI


@pytest.fixture(scope="session")
def verification_rows():
    from dolfrac import verification

    cache: dict[str, list[dict]] = {}

    def rows(name: str) -> list[dict]:
        if name not in cache:
            cache[name] = list(verification.run([name]))
        return cache[name]

    return rows


def make_structured_plate(x0, y0, x1, y1, nx, ny, comm=MPI.COMM_SELF, diagonal="right"):
    """MeshData of the rectangle [x0, x1] × [y0, y1] split into nx × ny squares, each
    cut into two triangles along ``diagonal`` (``meshing.tensor_mesh``)."""
    from dolfrac.meshing import tensor_mesh

    return tensor_mesh(np.linspace(x0, x1, nx + 1), np.linspace(y0, y1, ny + 1), comm, diagonal)


@pytest.fixture(scope="session")
def structured_plate():
    return make_structured_plate
