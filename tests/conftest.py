"""Shared fixtures.

``verification_rows(name)``: the rows of ``dolfrac.verification.run([name])``, computed
once per session (test_verification checks them, test_mpi compares MPI runs with them).

``structured_plate(...)``: a ``MeshData`` on a structured DOLFINx rectangle mesh
(``create_rectangle``) with the boundary ids of ``meshes.generators`` (left 1, right 2,
bottom 3, top 4), for problems whose crack must run exactly through mesh nodes or
along mesh edges.

Generated meshes are cached in a temporary folder of the session
(``DOLFRAC_MESH_CACHE``). After every test the garbage collector runs: meshes and PETSc objects caught in
reference cycles each hold a duplicated MPI communicator until they are collected,
and MPICH allows 2048 per process (the whole suite in one process ran out of them).
"""

from __future__ import annotations

import gc
import os
import tempfile

import numpy as np
import pytest
from mpi4py import MPI

# the session's meshes are cached in a folder of its own (meshing.cache_dir), shared with
# the mpiexec runs the tests launch; a user's cache is left alone
os.environ.setdefault("DOLFRAC_MESH_CACHE", tempfile.mkdtemp(prefix="dolfrac-meshes-"))


@pytest.fixture(autouse=True)
def _collect_garbage():
    yield
    gc.collect()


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
