"""Output layer: ParaView files, the DG1 crack opening, CSV/JSON and the figures.

A coarse Griffith plate (h = 0.2 m at the crack, 1 m away) solves in about a second.
Also runs under mpiexec (the output folder is rank 0's tmp_path).
"""

import json
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import dolfrac  # noqa: F401  (before dolfinx)
import matplotlib.image as mpimg
import numpy as np
import pytest
from dolfinx import mesh as dmesh
from dolfinx.io import XDMFFile
from mpi4py import MPI

from dolfrac import analytic, io, meshing, plot
from dolfrac import xfem
from dolfrac.forms.elasticity import Loads, Material
from dolfrac.xfem.geometry import Cavity, Crack
from dolfrac.models.elastic import Constraint, ElasticModel

pytestmark = pytest.mark.mpi

E, NU, SIGMA, A = 30e9, 0.2, 1e6, 1.0
COMM = MPI.COMM_WORLD


@pytest.fixture(scope="module")
def griffith():
    md = meshing.build("plate", width=10.0, height=30.0, h=1.0,
                       refine=[{"segment": [[-1.5, 0.0], [1.5, 0.0]], "h": 0.2, "width": 2.0}])
    model = ElasticModel(md, Material(E, NU), Loads(tractions={4: (0.0, SIGMA)}),
                         [Constraint((1,), boundary=3), Constraint((0,), point=(0.0, -15.0))])
    return model, model.solve(xfem.Geometry([Crack([[-A, 0.0], [A, 0.0]])]))


@pytest.fixture
def out(tmp_path):
    return Path(COMM.bcast(str(tmp_path), root=0))


def _nonempty(p: Path) -> bool:
    return (p.is_file() and p.stat().st_size > 0) or (p.is_dir() and any(f.stat().st_size > 0 for f in p.iterdir()))


def test_field_writer_series(griffith, out):
    model, st = griffith
    with io.FieldWriter(out, model) as fw:
        files = fw.write(st, 0) + fw.write(st, 1, t=2.5)
        with pytest.raises(ValueError, match="does not increase"):
            fw.write(st, 2, t=2.5)
    files += io.write_fields(out, model, st, 2, t=4.0)
    assert all(_nonempty(f) for f in files)
    assert {f.name for f in files} == {"fields.xdmf", "fields.h5", "cut_0000.bp", "cut_0001.bp", "cut_0002.bp"}
    root = ET.parse(out / "fields.xdmf").getroot()
    msh = model.bg.mesh
    n_nodes = msh.geometry.index_map().size_global
    n_cells = msh.topology.index_map(2).size_global
    geo = root.find(".//Grid[@Name='mesh']/Geometry/DataItem")
    assert int(geo.get("Dimensions").split()[0]) == n_nodes
    assert int(root.find(".//Grid[@Name='mesh']/Topology").get("NumberOfElements")) == n_cells
    with XDMFFile(COMM, str(out / "fields.xdmf"), "r") as f:
        assert f.read_mesh(name="mesh").topology.index_map(2).size_global == n_cells
    for name, centre, n in [("u", "Node", n_nodes), ("enrichment", "Node", n_nodes), ("syy", "Cell", n_cells),
                            ("vm", "Cell", n_cells)]:
        series = root.find(f".//Grid[@Name='{name}'][@CollectionType='Temporal']")
        assert [float(t.get("Value")) for t in series.iter("Time")] == [0.0, 2.5, 4.0]
        att = series.find("Grid/Attribute")
        assert att.get("Center") == centre
        assert int(att.find("DataItem").get("Dimensions").split()[0]) == n
    if io.HAS_ADIOS2:
        md0 = (out / "cut_0002.bp" / "md.0").read_bytes().decode("latin-1")
        vtk = ET.fromstring(md0[md0.index("<?xml"):md0.index("</VTKFile>") + len("</VTKFile>")])
        assert "u" in [d.get("Name") for d in vtk.find(".//PointData")]
        assert [d.get("Name") for d in vtk.find(".//CellData")] == list(io.CUT_CELL_NAMES)


def test_background_values(griffith):
    model, st = griffith
    es = st.es
    code = io.enrichment_code(st)
    for i, kind in enumerate(es.registry, start=1):
        assert np.all(code[es.enriched_nodes().get(kind.name, [])] == i)
    assert COMM.allreduce(int((code == 2).sum()), op=MPI.SUM) > 0
    sig = io.background_stress(model, st)
    far = np.linalg.norm(model.bg.cells_x().mean(axis=1), axis=1) > 6.0
    assert np.allclose(sig[far, 1, 1], SIGMA, rtol=0.1)
    assert np.isfinite(sig).all()


def test_cut_displacement_opens_across_the_crack(griffith):
    """At each vertex of a crack facet, the DG1 values of the sub-cells above and
    below differ by the opening of the Griffith crack (normal jump > 0, no slip)."""
    model, st = griffith
    es = st.es
    cm = es.cmesh
    u = io.cut_displacement(st)
    V1 = u.function_space
    dof_x = V1.tabulate_dof_coordinates()[:, :2]
    vals = u.x.array.reshape(-1, 2)
    cells_x = cm.geometry.x[:, :2][cm.geometry.dofmaps[0]]
    facets = es.imesh.facet_tags.find(xfem.face_tag(0))
    f2c = cm.topology.connectivity(1, 2)
    fx = cm.geometry.x[:, :2][dmesh.entities_to_geometry(cm, 1, facets)]
    crack = es.geo.cracks[0]
    xs, jumps = [], []
    for f, ends in zip(facets, fx):
        cells = f2c.links(f)
        above = crack.signed_distance(cells_x[cells].mean(axis=1)) > 0
        assert above.sum() == 1
        for p in ends:
            u_at = {}
            for c, up in zip(cells, above):
                dofs = V1.dofmap.list[c]
                j = dofs[np.argmin(np.linalg.norm(dof_x[dofs] - p, axis=1))]
                u_at[bool(up)] = vals[j]
            xs.append(p[0])
            jumps.append(u_at[True] - u_at[False])
    xs, jumps = np.array(xs), np.array(jumps).reshape(-1, 2)
    xs = np.concatenate(COMM.allgather(xs))
    jumps = np.concatenate(COMM.allgather(jumps))
    inner = np.abs(xs) < 0.8 * A
    assert inner.sum() >= 8
    ref = analytic.sneddon_opening(xs[inner], SIGMA, A, E, NU)
    assert np.all(jumps[inner, 1] > 0)
    assert np.allclose(jumps[inner, 1], ref, rtol=0.15)
    assert np.abs(jumps[inner, 0]).max() < 0.1 * ref.max()


def test_tables_and_json(out):
    rows = [{"step": np.int64(0), "KI": np.float64(1.5e6)}, {"step": 1, "KII": float("nan")}]
    csv_path = io.write_table(out / "t" / "sifs.csv", rows)
    json_path = io.write_json(out / "t" / "summary.json", {"x": np.arange(3), "ok": np.bool_(True),
                                                          "nan": np.nan, "path": out, "pair": (1, 2.0)})
    COMM.barrier()
    assert csv_path.read_text().splitlines() == ["step,KI,KII", "0,1500000.0,", "1,,"]
    assert json.loads(json_path.read_text()) == {"x": [0, 1, 2], "ok": True, "nan": None, "path": str(out),
                                                 "pair": [1, 2.0]}


def _png_ok(p: Path) -> bool:
    img = mpimg.imread(p)
    return img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100 and img.std() > 0


def test_figures(griffith, out):
    model, st = griffith
    pngs = [plot.plot_state(model, st, out / "syy.png", title="Griffith"),
            plot.plot_state(model, st, out / "uy.png", field="uy", scale=200.0),
            plot.plot_state(model, st, out / "sxx_c.png", field="sxx", compression_positive=True),
            plot.plot_paths(out / "paths.png", {"tip 0": np.array([[1.0, 0.0], [1.1, 0.05], [1.2, 0.12]])},
                            [Cavity.circle((1.6, 0.3), 0.2), Cavity((1.5, -0.4), 0.3, 0.1, 0.5)],
                            bounds=(0.5, -1.0, 2.0, 1.0), reference=np.array([[1.0, 0.0], [1.3, 0.1]])),
            plot.plot_series(out / "ki.png", [0, 1, 2], {"K_I": [1.0, 1.2, 1.5]}, "step", "K_I (MPa·m^½)",
                             reference={"K_IC": [1.1] * 3, "fit": ([0, 2], [1.0, 1.4])})]
    with pytest.raises(ValueError, match="unknown field"):
        plot.plot_state(model, st, out / "bad.png", field="szz")
    COMM.barrier()
    assert all(_png_ok(p) for p in pngs)


class _Boom:
    """A value whose text fails: the CSV writer raises in the middle of a file."""

    def __str__(self):
        raise RuntimeError("boom")


def test_a_failure_in_the_middle_of_writing_keeps_the_old_file(out):
    csv_path, json_path, png_path = out / "tips.csv", out / "summary.json", out / "path.png"
    io.write_table(csv_path, [{"step": 0, "KI": 1.0}])
    io.write_json(json_path, {"steps": 1})
    if COMM.rank == 0:
        with pytest.raises(RuntimeError, match="boom"):
            io.write_table(csv_path, [{"step": s, "KI": 2.0} for s in range(5000)] + [{"step": _Boom()}])
        with pytest.raises(RuntimeError, match="half"):
            with io.atomic_write(json_path) as f:
                f.write('{"steps": ')
                raise RuntimeError("half written")
        png_path.write_bytes(b"old")
        fig = plot.plt.figure()

        def savefig(f, **kwargs):
            f.write(b"\x89PNG partial")
            raise RuntimeError("disk full")

        fig.savefig = savefig
        with pytest.raises(RuntimeError, match="disk full"):
            plot._save(fig, png_path)
        plot.plt.close(fig)
    COMM.barrier()
    assert csv_path.read_text().splitlines() == ["step,KI", "0,1.0"]
    assert json.loads(json_path.read_text()) == {"steps": 1}
    assert png_path.read_bytes() == b"old"
    assert sorted(p.name for p in out.iterdir()) == ["path.png", "summary.json", "tips.csv"]  # no temporaries


def test_atomic_write_replaces_the_file_with_the_usual_mode(out):
    path = out / "a.json"
    if COMM.rank == 0:
        path.write_text("old")
        with io.atomic_write(path) as f:
            f.write("new")
    COMM.barrier()
    umask = os.umask(0)
    os.umask(umask)
    assert path.read_text() == "new" and (path.stat().st_mode & 0o777) == 0o666 & ~umask
    assert [p.name for p in out.iterdir()] == ["a.json"]
