"""Output: ParaView fields, CSV tables and JSON (SI units: m, Pa).

Per run, ``FieldWriter`` (or ``write_fields`` once per step) writes

- ``fields.xdmf`` + ``fields.h5``: the background mesh (written once) and a time series
  of ``u`` (P1 vector, the nodal displacement, m), ``sxx``, ``syy``, ``sxy``, ``vm``
  (DG0, Pa, tension positive; in cut cells the area-weighted mean over the solid
  sub-cells, NaN in cells entirely inside a cavity) and ``enrichment`` (P1: 0 none,
  else the 1-based index of the node's kind in ``es.registry``: 1 heaviside, 2 tip,
  3 penetration; a node of several kinds gets the highest index);
- ``cut_NNNN.bp`` (ADIOS2 VTX; ``cut_NNNN.pvd`` + ``.vtu`` when DOLFINx has no
  ADIOS2) per step: the cut mesh of that step with the discontinuous displacement
  ``u`` (DG1, Eq. (7) evaluated inside each sub-cell, so ParaView shows the crack
  opening), the sub-cell stresses ``sxx``, ``syy``, ``sxy``, ``vm`` (DG0, Pa) and
  the contact state of the crack faces ``contact`` (DG0: 0 none, 1 open, 2 stick,
  3 slip; ``contact_code``).

``write_table`` and ``write_json`` write on rank 0 only, atomically (``atomic_write``):
a run killed at any instant leaves each of their files complete or absent.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import uuid
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from dolfinx import common, fem, io as dio
from mpi4py import MPI

from dolfrac.forms.contact import STATES, face_states
from dolfrac.models.elastic import ElasticModel, State, cut_stresses, std_stresses
from dolfrac.xfem import cut, evaluate

STRESS_NAMES = ("sxx", "syy", "sxy", "vm")
CUT_CELL_NAMES = STRESS_NAMES + ("contact",)  # the DG0 fields of ``write_cut``
HAS_ADIOS2 = common.has_adios2


def _mkdir(path: Path, comm: MPI.Comm = MPI.COMM_WORLD) -> None:
    """Create directory ``path`` on rank 0; all ranks wait for it."""
    if comm.rank == 0:
        Path(path).mkdir(parents=True, exist_ok=True)
    comm.barrier()


# -- field sampling (local to each rank) -----------------------------------------------

def von_mises(sig: np.ndarray, material) -> np.ndarray:
    """Von Mises stress (Pa) of in-plane stresses (n, 2, 2), with σzz = ν(σxx + σyy)
    in plane strain and 0 in plane stress."""
    sxx, syy, sxy = sig[:, 0, 0], sig[:, 1, 1], sig[:, 0, 1]
    szz = material.nu * (sxx + syy) if material.plane == "strain" else 0.0
    return np.sqrt(0.5 * ((sxx - syy) ** 2 + (syy - szz) ** 2 + (szz - sxx) ** 2) + 3 * sxy**2)


def stress_components(sig: np.ndarray, material) -> dict[str, np.ndarray]:
    """``sxx``, ``syy``, ``sxy``, ``vm``, ``s1`` (the maximum in-plane principal stress)
    (Pa) of stresses (n, 2, 2)."""
    mean, rad = 0.5 * (sig[:, 0, 0] + sig[:, 1, 1]), np.hypot(0.5 * (sig[:, 0, 0] - sig[:, 1, 1]), sig[:, 0, 1])
    return {"sxx": sig[:, 0, 0], "syy": sig[:, 1, 1], "sxy": sig[:, 0, 1], "vm": von_mises(sig, material),
            "s1": mean + rad}


def _cut_vertices(state: State):
    """DG1 space on the cut mesh, its dofs (nc, 3) on the owned sub-cells, their
    vertices (nc, 3, 2) (m) and the displacement of Eq. (7) there (nc, 3, 2) (m),
    evaluated 1e-9·(cell size) inside each sub-cell so each crack side gets its own."""
    es = state.es
    cm = es.cmesh
    V1 = fem.functionspace(cm, ("DG", 1, (2,)))
    nc = cm.topology.index_map(2).size_local
    dofs = V1.dofmap.list[:nc]
    x = V1.tabulate_dof_coordinates()[:, :2][dofs]
    d = x.mean(axis=1, keepdims=True) - x
    size = np.sqrt(2 * np.abs(cut.triangle_area(x)))
    xp = x + 1e-9 * size[:, None, None] * d / np.linalg.norm(d, axis=2, keepdims=True)
    u, _ = evaluate.in_cells(es, state.w, np.repeat(np.arange(nc), 3), xp.reshape(-1, 2))
    return V1, dofs, x, u.reshape(nc, 3, 2)


def cut_cells(model: ElasticModel, state: State):
    """Vertices (nc, 3, 2), discontinuous vertex displacements (nc, 3, 2) and centroid
    stresses (nc, 2, 2) of the owned sub-cells (m, m, Pa), without the copies of a
    neighbour rank's cells (``intmesh``)."""
    _, _, x, u = _cut_vertices(state)
    own = state.es.imesh.own
    return x[own], u[own], cut_stresses(state)[1][own]


def cut_displacement(state: State) -> fem.Function:
    """The discontinuous displacement (DG1 vector on ``es.cmesh``, m) of Eq. (7)."""
    V1, dofs, _, u = _cut_vertices(state)
    f = fem.Function(V1, name="u")
    f.x.array.reshape(-1, 2)[dofs.ravel()] = u.reshape(-1, 2)
    f.x.scatter_forward()
    return f


def background_stress(model: ElasticModel, state: State) -> np.ndarray:
    """Stress (n_owned_cells, 2, 2) (Pa) per owned background cell: P1 stress in the
    standard region, area-weighted mean over the sub-cells in the cut region, NaN in
    cells with no solid part."""
    es = state.es
    n = es.bg.n_owned
    out = np.full((n, 2, 2), np.nan)
    out[es.imesh.std_cells] = std_stresses(model, state)[2]
    own = es.imesh.own
    _, sig, area = cut_stresses(state)
    par, sig, area = es.parent[own], sig[own], area[own]
    wsum = np.bincount(par, area, minlength=n)
    mean = np.stack([np.bincount(par, area * s, minlength=n) for s in sig.reshape(-1, 4).T], axis=1)
    has = np.unique(par)
    out[has] = (mean[has] / wsum[has, None]).reshape(-1, 2, 2)
    return out


def enrichment_code(state: State) -> np.ndarray:
    """Per local background node: 0, or the 1-based registry index of its enrichment
    kind (highest index if several); ghost nodes are 0."""
    es = state.es
    code = np.zeros(len(es.bg.xn))
    nodes = es.enriched_nodes()
    for i, kind in enumerate(es.registry, start=1):
        code[nodes.get(kind.name, np.empty(0, int))] = i
    return code


# -- ParaView output --------------------------------------------------------------------

def _dg0(msh, name: str) -> fem.Function:
    return fem.Function(fem.functionspace(msh, ("DG", 0)), name=name)


def _set_cells(f: fem.Function, values: np.ndarray) -> None:
    """Set a DG0 scalar on the first len(values) (owned) cells and update ghosts."""
    f.x.array[f.function_space.dofmap.list[: len(values), 0]] = values
    f.x.scatter_forward()


def contact_code(state: State) -> np.ndarray:
    """Per owned cut-mesh cell: 0, or 1 + the index in ``contact.STATES`` (1 open,
    2 stick, 3 slip) of the contact state of the crack facets it borders (the highest
    if several), from ``contact.face_states``."""
    cm = state.es.cmesh
    code = np.zeros(cm.topology.index_map(2).size_local)
    if state.contact is not None:
        fs = face_states(state.es, state.w, state.contact)
        for j in (0, 1):
            c = fs["cells"][:, j].astype(int)
            own = c < len(code)
            np.maximum.at(code, c[own], fs["state"][own] + 1.0)
    return code


def contact_rows(state: State) -> list[dict]:
    """The contact state of every crack facet with contact (``contact.face_states``),
    one row per facet, gathered on every rank: crack, x, y (m), s (arc length, m),
    length (m), state (open / stick / slip), g_N, g_T, w_0 (the touching gap: the
    propped width of a propped fracture) (m), sigma_N, tau, tau_c (Pa)."""
    if state.contact is None:
        return []
    fs = face_states(state.es, state.w, state.contact)
    comm = state.es.comm
    cols = {k: np.concatenate(comm.allgather(fs[k])) for k in ("crack", "s", "length", "state", "g_N", "g_T",
                                                                 "w_0", "sigma_N", "tau", "tau_c")}
    x = np.concatenate(comm.allgather(fs["x"]))
    order = np.lexsort((cols["s"], cols["crack"]))
    return [{"crack": int(cols["crack"][i]), "x": x[i, 0], "y": x[i, 1], "s": cols["s"][i],
             "length": cols["length"][i], "state": STATES[int(cols["state"][i])],
             **{k: cols[k][i] for k in ("g_N", "g_T", "w_0", "sigma_N", "tau", "tau_c")}} for i in order]


def write_cut(path: Path, model: ElasticModel, state: State, t: float) -> Path:
    """Write the cut mesh of ``state`` with the DG1 displacement ``u`` (m), DG0
    ``sxx``, ``syy``, ``sxy``, ``vm`` (Pa) and ``contact`` (``contact_code``: 0 no
    contact face, 1 open, 2 stick, 3 slip) at time ``t``: an ADIOS2 VTX folder
    ``path`` (.bp) or, without ADIOS2, ``path`` with suffix .pvd (+ .pvtu/.vtu)."""
    path = Path(path)
    cm = state.es.cmesh
    _mkdir(path.parent, cm.comm)
    u = cut_displacement(state)
    comps = stress_components(cut_stresses(state)[1], model.material)
    fields = [u]
    for name in STRESS_NAMES:
        fields.append(_dg0(cm, name))
        _set_cells(fields[-1], comps[name])
    fields.append(_dg0(cm, "contact"))
    _set_cells(fields[-1], contact_code(state))
    if HAS_ADIOS2:
        with dio.VTXWriter(cm.comm, str(path), fields) as w:
            w.write(t)
        return path
    path = path.with_suffix(".pvd")
    with dio.VTKFile(cm.comm, str(path), "w") as f:
        f.write_function(fields, t)
    return path


def _last_time(path: Path, comm: MPI.Comm) -> float:
    """Largest time value in an existing XDMF file (−inf if none)."""
    t = -math.inf
    if comm.rank == 0:
        t = max((float(e.get("Value")) for e in ET.parse(path).getroot().iter("Time")), default=-math.inf)
    return comm.bcast(t, root=0)


TIME_NUDGE = 1e-9  # relative: the output time of a step of Δt = 0 after the last one


class FieldWriter:
    """ParaView output of one run into ``out_dir``: ``fields.xdmf``/``.h5`` (the
    background mesh once, then one time step per ``write``) and ``cut_NNNN.bp`` per
    step. ``append`` continues an existing ``fields.xdmf`` (times must keep
    increasing). Collective; use as a context manager or call ``close``."""

    def __init__(self, out_dir: Path, model: ElasticModel, append: bool = False, name: str = "fields"):
        self.out_dir, self.model = Path(out_dir), model
        bg = model.bg
        comm = bg.mesh.comm
        _mkdir(self.out_dir, comm)
        self.path = self.out_dir / f"{name}.xdmf"
        append = comm.bcast(append and self.path.exists(), root=0)
        self._file = dio.XDMFFile(comm, str(self.path), "a" if append else "w")
        if append:
            self.last_time = _last_time(self.path, comm)
        else:
            self._file.write_mesh(bg.mesh)
            self.last_time = -math.inf
        self.u = fem.Function(bg.V, name="u")
        self.stress = {n: _dg0(bg.mesh, n) for n in STRESS_NAMES}
        Vs, sub = bg.V.sub(0).collapse()
        self.enrichment = fem.Function(Vs, name="enrichment")
        self._node_of = np.asarray(sub).ravel()[: Vs.dofmap.index_map.size_local] // 2

    def write(self, state: State, step: int, t: float | None = None) -> list[Path]:
        """Write step ``step`` at time ``t`` (s; default: the step number, which
        suits quasi-static growth). A step at the time of the last one (a step of Δt = 0:
        the closure of a staged run) is written ``TIME_NUDGE``·max(1, |t|) later, as the
        time axis must increase. Returns the files written."""
        time = float(step if t is None else t)
        if time == self.last_time:
            time += TIME_NUDGE * max(1.0, abs(time))
        if time <= self.last_time:
            raise ValueError(f"output time {time} does not increase (last written: {self.last_time})")
        self.u.x.array[:] = state.u_bg.x.array
        comps = stress_components(background_stress(self.model, state), self.model.material)
        for name, f in self.stress.items():
            _set_cells(f, comps[name])
        e = self.enrichment
        e.x.array[: len(self._node_of)] = enrichment_code(state)[self._node_of]
        e.x.scatter_forward()
        for f in (self.u, *self.stress.values(), e):
            self._file.write_function(f, time)
        self.last_time = time
        cut_path = write_cut(self.out_dir / f"cut_{step:04d}.bp", self.model, state, time)
        return [self.path, self.path.with_suffix(".h5"), cut_path]

    def close(self) -> None:
        self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def write_fields(out_dir: Path, model: ElasticModel, state: State, step: int, t: float | None = None) -> list[Path]:
    """ParaView output of one step (collective): appends to ``out_dir/fields.xdmf``
    (started afresh at step 0) and writes ``out_dir/cut_NNNN.bp``. ``t`` (s) defaults
    to the step number. Returns the files written."""
    with FieldWriter(out_dir, model, append=step > 0) as fw:
        return fw.write(state, step, t)


# -- tables and JSON (rank 0) -----------------------------------------------------------

@contextlib.contextmanager
def atomic_write(path: Path, mode: str = "w", **open_kwargs):
    """Open ``path`` for writing so that it is replaced whole or not at all: the file
    object writes a temporary ``.<name>.<random>.tmp`` in the same folder, which is
    flushed, fsynced and renamed onto ``path`` (``os.replace``) when the block ends; if
    the block raises, the temporary file is removed and ``path`` is left as it was.
    ``mode`` is "w" or "wb"; ``open_kwargs`` go to ``open`` (e.g. ``newline=""``)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, mode, **open_kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _plain(obj):
    """``obj`` with numpy scalars/arrays, paths and tuples made JSON-native; NaN and
    ±inf become None (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def read_table(path: Path) -> list[dict]:
    """The rows of a CSV written by ``write_table``: numbers as floats, empty cells as
    None, anything else as the text."""
    def value(v: str):
        if v == "":
            return None
        try:
            return float(v)
        except ValueError:
            return v

    with Path(path).open(newline="") as f:
        return [{k: value(v) for k, v in r.items()} for r in csv.DictReader(f)]


def write_table(path: Path, rows: list[dict], comm: MPI.Comm = MPI.COMM_WORLD) -> Path:
    """CSV with a header (the union of the keys, in order of first appearance) of
    flat dict rows; missing values are empty. Rank 0 writes (atomically)."""
    path = Path(path)
    if comm.rank == 0:
        path.parent.mkdir(parents=True, exist_ok=True)
        keys = list(dict.fromkeys(k for r in rows for k in r))
        with atomic_write(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys, restval="")
            w.writeheader()
            w.writerows(_plain(r) for r in rows)
    return path


def write_json(path: Path, obj, comm: MPI.Comm = MPI.COMM_WORLD) -> Path:
    """``obj`` as indented JSON (numpy types converted, non-finite numbers as null). Rank 0 writes."""
    path = Path(path)
    if comm.rank == 0:
        path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps(_plain(obj), indent=2) + "\n"
        with atomic_write(path) as f:
            f.write(text)
    return path
