"""Figures (matplotlib, Agg backend): fields over the cut geometry, tip paths, series.

Axes are in m, stresses in MPa (tension positive unless ``compression_positive``),
displacements in mm. ``plot_state`` is collective (data are gathered to rank 0);
every figure is written by rank 0 only.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402
from matplotlib.tri import Triangulation  # noqa: E402
from mpi4py import MPI  # noqa: E402

from dolfrac import io  # noqa: E402
from dolfrac.models.elastic import ElasticModel, State, std_stresses  # noqa: E402

STRESS_LABELS = {"sxx": "σxx", "syy": "σyy", "sxy": "σxy", "vm": "von Mises stress",
                 "s1": "max principal stress"}
DISPLACEMENT_LABELS = {"ux": ("$u_x$", 0), "uy": ("$u_y$", 1)}
KIND_STYLE = {"heaviside": ("s", "tab:blue"), "tip": ("^", "tab:orange"), "penetration": ("D", "tab:green")}
REFERENCE_STYLES = ["--", ":", "-.", (0, (5, 1, 1, 1, 1, 1))] * 4  # dashed variants, black
OTHER_STYLES = [("v", "tab:purple"), ("P", "tab:brown"), ("X", "tab:pink"), ("*", "tab:olive")]


def _gather(comm: MPI.Comm, a: np.ndarray) -> np.ndarray | None:
    """Concatenation of the ranks' arrays on rank 0 (None elsewhere)."""
    parts = comm.gather(a, root=0)
    return np.concatenate(parts) if comm.rank == 0 else None


def _save(fig, path: Path) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix) atomically, and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with io.atomic_write(path, "wb") as f:
        fig.savefig(f, format=path.suffix.lstrip(".") or None, dpi=150, bbox_inches="tight")
    plt.close(fig)
    return path


def _field_values(model: ElasticModel, field: str, sig: np.ndarray, u: np.ndarray, compression_positive: bool):
    """Per-triangle (MPa) or per-vertex (mm) values of ``field`` and the colour-bar label."""
    if field in STRESS_LABELS:
        s = -sig if compression_positive else sig
        sense = "compression positive" if compression_positive else "tension positive"
        return io.stress_components(s, model.material)[field] / 1e6, f"{STRESS_LABELS[field]} (MPa, {sense})"
    name, k = DISPLACEMENT_LABELS[field]
    return u[..., k] * 1e3, f"{name} (mm)"


def _local_triangles(model: ElasticModel, state: State):
    """Vertices, vertex displacements and stresses of the owned standard cells and sub-cells."""
    xs, us, ss = std_stresses(model, state)
    xc, uc, sc = io.cut_cells(model, state)
    return np.concatenate([xs, xc]), np.concatenate([us, uc]), np.concatenate([ss, sc])


def _enriched_points(state: State) -> dict[str, np.ndarray]:
    """Coordinates of the owned enriched nodes per kind (registry order)."""
    es = state.es
    nodes = es.enriched_nodes()
    return {k.name: es.bg.xn[nodes.get(k.name, np.empty(0, int))] for k in es.registry}


def _draw_geometry(ax, geo, holes=(), tips=()) -> None:
    """Cracks (black), cavity outlines, meshed holes and tips (red dots)."""
    for k, c in enumerate(geo.cracks):
        ax.plot(*c.points.T, "k-", lw=1.5, label="crack" if k == 0 else None)
    for cav in geo.cavities:
        ax.add_patch(Polygon(cav.boundary_points(), closed=True, fill=False, ec="0.2", lw=1.0))
    for (cx, cy), r in holes:
        ax.add_patch(Circle((cx, cy), r, fill=False, ec="0.2", lw=1.0, ls="--"))
    if len(tips):
        p = np.array([t.position for t in tips])
        ax.plot(p[:, 0], p[:, 1], "o", color="red", ms=5, zorder=5, label="tip")


def plot_state(model: ElasticModel, state: State, path: Path, field: str = "syy", title: str = "",
               scale: float | None = None, compression_positive: bool = False) -> Path:
    """Tripcolor of ``field`` (``sxx``, ``syy``, ``sxy``, ``vm``: constant per cell, MPa;
    ``ux``, ``uy``: per vertex, mm) over the standard cells and the cut sub-cells,
    with cracks, cavities, meshed holes, enriched nodes by kind and tips. ``scale``
    draws the deformed shape x + scale·u. Collective; rank 0 writes the PNG."""
    if field not in STRESS_LABELS and field not in DISPLACEMENT_LABELS:
        raise ValueError(f"unknown field {field!r}; choose from {[*STRESS_LABELS, *DISPLACEMENT_LABELS]}")
    comm = state.es.comm
    x, u, sig = _local_triangles(model, state)
    x, u, sig = (_gather(comm, a) for a in (x, u, sig))
    enriched = {k: _gather(comm, v) for k, v in _enriched_points(state).items()}
    if comm.rank != 0:
        return Path(path)
    values, label = _field_values(model, field, sig, u, compression_positive)
    xy = (x + scale * u if scale else x).reshape(-1, 2)
    tri = Triangulation(xy[:, 0], xy[:, 1], np.arange(len(xy)).reshape(-1, 3))
    fig, ax = plt.subplots(figsize=(8, 6))
    lo, hi = np.nanpercentile(values, [1, 99]) if values.size else (0.0, 1.0)
    kw = {"cmap": "viridis", "vmin": lo, "vmax": hi}
    if values.ndim == 1:
        pc = ax.tripcolor(tri, facecolors=values, **kw)
    else:
        pc = ax.tripcolor(tri, values.ravel(), shading="gouraud", **kw)
    fig.colorbar(pc, ax=ax, label=label, extend="both")
    _draw_geometry(ax, state.es.geo, model.md.holes, state.es.tips)
    for i, (kind, p) in enumerate(enriched.items()):
        if len(p):
            m, c = KIND_STYLE.get(kind, OTHER_STYLES[i % len(OTHER_STYLES)])
            ax.plot(p[:, 0], p[:, 1], m, mfc="none", mec=c, ms=4, label=f"{kind} nodes")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    shape = f", deformed ×{scale:g}" if scale else ""
    ax.set_title(f"{title}{' — ' if title else ''}{label}{shape}", fontsize=10)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    return _save(fig, path)


def plot_paths(path: Path, tip_paths: dict[str, np.ndarray], cavities=(), bounds=None,
               reference: np.ndarray | dict[str, np.ndarray] | None = None, title: str = "",
               comm: MPI.Comm = MPI.COMM_WORLD, holes=()) -> Path:
    """Tip positions per step (line + dots) for each tip (label → (n, 2) array, m),
    cavity outlines (``levelset.Cavity``, filled grey), meshed holes (``((cx, cy), r)``,
    white with a dark outline), optional reference path(s) (dashed) and axis limits
    ``bounds`` = (xmin, ymin, xmax, ymax) (m). Rank 0 writes."""
    if comm.rank != 0:
        return Path(path)
    fig, ax = plt.subplots(figsize=(7, 5))
    for cav in cavities:
        ax.add_patch(Polygon(cav.boundary_points(), closed=True, fc="0.9", ec="0.3", lw=1.0))
    for (cx, cy), r in holes:
        ax.add_patch(Circle((cx, cy), r, fc="white", ec="0.1", lw=1.2))
    refs = reference if isinstance(reference, dict) else {"reference": reference} if reference is not None else {}
    for (name, p), ls in zip(refs.items(), REFERENCE_STYLES):
        p = np.asarray(p, float)
        ax.plot(p[:, 0], p[:, 1], color="k", ls=ls, lw=1.0, label=name)
    for name, p in tip_paths.items():
        p = np.asarray(p, float)
        ax.plot(p[:, 0], p[:, 1], "-o", ms=3, lw=1.2, label=name)
    if bounds is not None:
        ax.set_xlim(bounds[0], bounds[2])
        ax.set_ylim(bounds[1], bounds[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or "crack tip paths", fontsize=10)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_series(path: Path, x, ys: dict[str, np.ndarray], xlabel: str, ylabel: str, title: str = "",
                reference: dict | None = None, comm: MPI.Comm = MPI.COMM_WORLD) -> Path:
    """Lines ``ys`` (label → values over ``x``, or an (x_line, y_line) tuple) and
    dashed references (the same). Rank 0 writes."""
    if comm.rank != 0:
        return Path(path)
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, y in ys.items():
        ax.plot(*(y if isinstance(y, tuple) else (x, y)), "-o", ms=3, label=name)
    for (name, r), ls in zip((reference or {}).items(), REFERENCE_STYLES):
        xr, yr = r if isinstance(r, tuple) else (x, r)
        ax.plot(xr, yr, color="k", ls=ls, lw=1.0, label=name)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)
