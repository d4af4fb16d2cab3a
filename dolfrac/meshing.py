"""Build distributed DOLFINx meshes from the gmsh generators in :mod:`meshes.generators`.

The mesh is generated on rank 0 only and distributed over ``comm`` with shared-facet
ghosting (so interior-facet integrals work in parallel). Lengths are in metres.

:func:`estimate_cells` predicts the number of triangles of a generator's mesh without
gmsh (case validation refuses huge meshes with it). gmsh, DOLFINx and MPI are imported
by :func:`build` only, so that importing this module for the estimate stays light.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import dolfinx.mesh
    import numpy as np
    from mpi4py import MPI

GENERATORS = ("plate", "plate_with_hole", "plate_with_holes", "panel", "base_case", "two_stage",
              "frictional_plate")
DEFAULT_MAX_CELLS = 2_000_000  # case validation refuses larger meshes unless [mesh] max_cells

_ROOT = 0


@dataclass
class MeshData:
    """A distributed 2D triangle mesh with its tags and domain description.

    ``boundary_ids`` maps boundary names ("left", "right", "bottom", "top", "wellbore",
    and the hole walls of ``plate_with_holes``: "hole0", ... or their given names) to
    facet tag values; ``bounds`` is (xmin, ymin, xmax, ymax); ``holes`` lists the
    ``((cx, cy), radius)`` of meshed holes; ``info`` holds generator-specific extras
    (e.g. ``crack_path``, ``cavity``, ``initial_fractures``, ``hole_names`` (in the
    order of ``holes``), ``num_triangles``).
    """

    mesh: dolfinx.mesh.Mesh
    cell_tags: dolfinx.mesh.MeshTags
    facet_tags: dolfinx.mesh.MeshTags
    boundary_ids: dict[str, int]
    bounds: tuple[float, float, float, float]
    holes: list[tuple[tuple[float, float], float]]
    info: dict = field(default_factory=dict)


def _run_generator(generator, params):
    """Run a generator in the current gmsh session; return (info, exception)."""
    from meshes import generators

    try:
        return getattr(generators, generator)(**params), None
    except Exception as exc:  # re-raised on every rank by build()
        return None, exc


def build(generator: str, comm: MPI.Comm | None = None, **params) -> MeshData:
    """Generate mesh ``generator`` (one of GENERATORS) with ``params`` on rank 0 of
    ``comm`` (default: COMM_WORLD) and return it distributed over ``comm``.

    Raises ValueError for an unknown generator or bad parameters (on all ranks).
    """
    import dolfinx.io.gmsh
    import dolfinx.mesh
    import gmsh
    from mpi4py import MPI

    comm = MPI.COMM_WORLD if comm is None else comm
    if generator not in GENERATORS:
        raise ValueError(f"generator: unknown generator {generator!r}; "
                         f"choose one of {sorted(GENERATORS)}")
    owns_session = comm.rank == _ROOT and not gmsh.isInitialized()
    if owns_session:
        gmsh.initialize(interruptible=False)
    try:
        info, error, num_models = None, None, 0
        if comm.rank == _ROOT:
            num_models = len(gmsh.model.list())
            terminal = gmsh.option.getNumber("General.Terminal")
            gmsh.option.setNumber("General.Terminal", 0)
            info, error = _run_generator(generator, params)
            gmsh.option.setNumber("General.Terminal", terminal)
        info, error = comm.bcast((info, error), root=_ROOT)
        if error is not None:
            raise error
        partitioner = dolfinx.mesh.create_cell_partitioner(dolfinx.mesh.GhostMode.shared_facet, 2)
        data = dolfinx.io.gmsh.model_to_mesh(
            gmsh.model if comm.rank == _ROOT else None, comm, _ROOT, gdim=2,
            partitioner=partitioner)
    finally:
        if comm.rank == _ROOT and gmsh.isInitialized():
            if owns_session:
                gmsh.finalize()
            elif len(gmsh.model.list()) > num_models:
                gmsh.model.remove()
    boundary_ids = {name: group.tag for name, group in data.physical_groups.items()
                    if group.dim == 1}
    extras = {k: v for k, v in info.items() if k not in ("bounds", "holes")}
    return MeshData(mesh=data.mesh, cell_tags=data.cell_tags, facet_tags=data.facet_tags,
                    boundary_ids=boundary_ids, bounds=tuple(float(b) for b in info["bounds"]),
                    holes=list(info["holes"]), info=extras)


BOUNDARY_IDS = {"left": 1, "right": 2, "bottom": 3, "top": 4}  # as in meshes/generators.py


def tensor_mesh(x_nodes, y_nodes, comm: MPI.Comm | None = None, diagonal: str = "right") -> MeshData:
    """A structured triangle mesh on the tensor grid ``x_nodes`` × ``y_nodes`` (m, two
    increasing arrays: graded spacing is allowed), each rectangle cut into two triangles
    along ``diagonal`` ("right", "left", "crossed"...: ``dolfinx.mesh.DiagonalType``), with
    the boundary ids of the gmsh generators (left 1, right 2, bottom 3, top 4). Every
    node row lies exactly on a line y = y_nodes[j] (a crack can be put on one, or between
    two)."""
    import dolfinx.mesh as dmesh
    import numpy as np
    from mpi4py import MPI

    comm = MPI.COMM_WORLD if comm is None else comm
    xs, ys = np.asarray(x_nodes, float), np.asarray(y_nodes, float)
    if xs.ndim != 1 or ys.ndim != 1 or len(xs) < 2 or len(ys) < 2 or np.any(np.diff(xs) <= 0) \
            or np.any(np.diff(ys) <= 0):
        raise ValueError("tensor_mesh: x_nodes and y_nodes must be increasing arrays of at least 2 values")
    nx, ny = len(xs) - 1, len(ys) - 1
    msh = dmesh.create_rectangle(comm, [np.array([0.0, 0.0]), np.array([float(nx), float(ny)])], [nx, ny],
                                 dmesh.CellType.triangle, diagonal=getattr(dmesh.DiagonalType, diagonal),
                                 ghost_mode=dmesh.GhostMode.shared_facet)
    g = msh.geometry.x
    g[:, 0] = xs[np.rint(g[:, 0]).astype(int)]
    g[:, 1] = ys[np.rint(g[:, 1]).astype(int)]
    tdim = 2
    msh.topology.create_connectivity(tdim - 1, tdim)
    x0, x1, y0, y1 = xs[0], xs[-1], ys[0], ys[-1]
    tol = 1e-12 * max(x1 - x0, y1 - y0)
    sides = {1: lambda x: np.abs(x[0] - x0) < tol, 2: lambda x: np.abs(x[0] - x1) < tol,
             3: lambda x: np.abs(x[1] - y0) < tol, 4: lambda x: np.abs(x[1] - y1) < tol}
    idx, val = [], []
    for tag, marker in sides.items():
        f = dmesh.locate_entities_boundary(msh, tdim - 1, marker)
        idx.append(f)
        val.append(np.full(len(f), tag, dtype=np.int32))
    idx, val = np.concatenate(idx), np.concatenate(val)
    order = np.argsort(idx, kind="stable")  # a corner facet keeps its first side's tag
    idx, val = idx[order], val[order]
    uniq, first = np.unique(idx, return_index=True)
    ft = dmesh.meshtags(msh, tdim - 1, uniq.astype(np.int32), val[first])
    nc = msh.topology.index_map(tdim).size_local + msh.topology.index_map(tdim).num_ghosts
    ct = dmesh.meshtags(msh, tdim, np.arange(nc, dtype=np.int32), np.ones(nc, dtype=np.int32))
    return MeshData(mesh=msh, cell_tags=ct, facet_tags=ft, boundary_ids=dict(BOUNDARY_IDS),
                    bounds=(float(x0), float(y0), float(x1), float(y1)), holes=[], info={})


def graded_nodes(a: float, b: float, h: float, lo: float, hi: float, growth: float = 1.2) -> np.ndarray:
    """Node coordinates (m) covering [lo, hi]: spacing h on [a, b], growing by ``growth``
    per cell outside it, up to the ends (the last cell stretched or shrunk to end there)."""
    import numpy as np

    n = max(int(round((b - a) / h)), 1)
    core = np.linspace(a, b, n + 1)

    def side(start, end, sign):
        out, x, d = [], start, h
        while sign * (end - x) > 1e-12 * abs(end - start + h):
            d *= growth
            x = x + sign * d
            out.append(x)
        if out:
            out[-1] = end
            if len(out) > 1 and sign * (out[-1] - out[-2]) < 0.5 * d / growth:  # too short a last cell
                out.pop(-2)
        return out

    left = side(a, lo, -1)[::-1] if lo < a else []
    right = side(b, hi, 1) if hi > b else []
    return np.concatenate([left, core, right])


# -- cell-count estimate (no gmsh) -------------------------------------------------------

_TRIANGLE = math.sqrt(3.0) / 4.0  # area of the equilateral triangle of unit side

# Defaults and built-in refinements of the generators in meshes/generators.py (a test
# keeps the defaults in sync with their signatures).
GENERATOR_DEFAULTS = {
    "plate": {"center": (0.0, 0.0), "refine": None},
    "plate_with_hole": {"hole_center": (0.0, 0.0), "hole_radius": 0.1, "h_hole": None, "refine": None},
    "plate_with_holes": {"center": (0.0, 0.0), "refine": None},
    "panel": {"h": 0.078, "h_crack": None, "crack_band": 0.3},
    "base_case": {"h": 0.2, "h_hole": 0.02, "h_path": 0.04, "path_band": 0.5, "h_cavity": 0.05,
                  "cavity_band": 0.5},
    "two_stage": {"h": 2.5, "h_zone": 0.8, "zone": (-15.0, -25.0, 15.0, 25.0), "zone_band": 10.0},
    "frictional_plate": {"h": 0.65, "refine": None},
}


def _as_plate(generator: str, params: dict) -> tuple[float, float, float, list]:
    """What ``generator`` meshes with ``params``, as a plate: width, height, h and the
    refinement specs (a meshed wellbore's wall is a ``{"wall": radius}`` spec)."""
    p = GENERATOR_DEFAULTS[generator] | dict(params)
    if generator in ("plate", "frictional_plate"):
        width, height = (20.0, 20.0) if generator == "frictional_plate" else (p["width"], p["height"])
        return width, height, p["h"], list(p["refine"] or [])
    if generator == "plate_with_hole":
        r = p["hole_radius"]
        h_hole = min(p["h"], 2 * math.pi * r / 32) if p["h_hole"] is None else p["h_hole"]
        wall = {"wall": r, "h": h_hole, "width": 10 * r}
        return p["width"], p["height"], p["h"], [wall, *(p["refine"] or [])]
    if generator == "plate_with_holes":
        walls = []
        for hole in p["holes"]:
            r = hole["radius"]
            h_wall = min(p["h"], 2 * math.pi * r / 32) if hole.get("h") is None else hole["h"]
            walls.append({"wall": r, "h": h_wall, "width": 10 * r if hole.get("width") is None else hole["width"]})
        return p["width"], p["height"], p["h"], [*walls, *(p["refine"] or [])]
    if generator == "panel":
        crack = {"segment": [[0.0, 1.5], [2.2, 1.6]], "h": p["h_crack"], "width": p["crack_band"]}
        return 3.0, 3.0, p["h"], [] if p["h_crack"] is None else [crack]
    if generator == "base_case":
        return 10.0, 5.0, p["h"], [
            {"wall": 0.1, "h": p["h_hole"], "width": 1.0},
            {"segment": [[-2.5, 0.0], [4.0, 0.0]], "h": p["h_path"], "width": p["path_band"]},
            {"disk": [[1.25, -0.25], 0.5], "h": p["h_cavity"], "width": p["cavity_band"]}]
    return 100.0, 100.0, p["h"], [{"box": list(p["zone"]), "h": p["h_zone"], "width": p["zone_band"]}]


def _extra(spec: dict, h: float) -> float:
    """Extra triangles (times the triangle-area constant) of one refinement spec over the
    uniform size ``h``: its fine size over its area, and the size growing linearly back
    to ``h`` over ``width`` (a band along its outline, a disk around its corners/ends)."""
    hf, width = float(spec["h"]), float(spec.get("width", h))
    if hf >= h:
        return 0.0
    band = width * (h - hf) / hf / h / h  # per unit length of outline, one side
    corners = math.pi * width * width * (2 * (math.log(h / hf) + hf / h - 1) / (h - hf) / (h - hf)
                                         - 1 / h / h)
    if "segment" in spec:
        (x0, y0), (x1, y1) = spec["segment"]
        return 2 * math.hypot(x1 - x0, y1 - y0) * band + corners
    if "wall" in spec:  # a meshed hole: the transition outside its wall only
        return 2 * math.pi * float(spec["wall"]) * band + corners
    if "disk" in spec:
        r = float(spec["disk"][1])
        return math.pi * (r / hf * (r / hf) - r / h * (r / h)) + 2 * math.pi * r * band + corners
    if "ring" in spec:  # the transition on both sides of the circle
        return 4 * math.pi * float(spec["ring"][1]) * band + corners
    x0, y0, x1, y1 = spec["box"]
    inside = (x1 - x0) / hf * (y1 - y0) / hf - (x1 - x0) / h * (y1 - y0) / h
    return inside + 2 * ((x1 - x0) + (y1 - y0)) * band + corners


def estimate_cells(generator: str, params: dict) -> int:
    """Estimated number of triangles of ``generator``'s mesh with ``params`` (valid, as
    case validation checks them), without gmsh: the domain at the uniform size ``h``
    (h²·√3/4 per triangle), plus each refinement (and a meshed wellbore's wall) at its
    fine size over its area and its linear transition, each at most the whole domain at
    the fine size (overlapping refinements are counted twice). Within 5 % of gmsh's
    counts for the generators' defaults, 15 % for the refined meshes of the tests."""
    width, height, h, specs = _as_plate(generator, params)
    h, area = float(h), float(width) * float(height)
    total = area / h / h
    for spec in specs:
        hf = float(spec["h"])
        cap = area * (1 / hf / hf - 1 / h / h) if hf < h else 0.0
        extra = _extra(spec, h)
        total += extra if extra <= cap else cap  # (also when extra is nan)
    cells = total / _TRIANGLE
    return int(cells) if cells < 1e18 else 10**18  # (also when cells is nan)
