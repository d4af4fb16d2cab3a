"""Tests of the meshing layer (meshes.generators + dolfrac.meshing)."""

import math

import numpy as np
import pytest

from dolfrac import meshing

import dolfinx.fem
import dolfinx.mesh
import gmsh
import ufl
from mpi4py import MPI

PAPER_TRIANGLES = {"panel": 3400, "base_case": 5600, "two_stage": 10300, "frictional_plate": 2200}
SIDES = {"panel": (3.0, 3.0), "base_case": (10.0, 5.0), "two_stage": (100.0, 100.0),
         "frictional_plate": (20.0, 20.0)}


@pytest.fixture(scope="module")
def defaults():
    return {name: meshing.build(name) for name in PAPER_TRIANGLES}


def num_cells(md):
    return md.mesh.topology.index_map(md.mesh.topology.dim).size_global


def measure(md, dmeasure):
    """Global integral of 1 over dmeasure (area or boundary length, m^2 or m)."""
    one = dolfinx.fem.Constant(md.mesh, 1.0)
    local = dolfinx.fem.assemble_scalar(dolfinx.fem.form(one * dmeasure))
    return md.mesh.comm.allreduce(local, op=MPI.SUM)


def boundary_length(md, name):
    ds = ufl.Measure("ds", domain=md.mesh, subdomain_data=md.facet_tags)
    return measure(md, ds(md.boundary_ids[name]))


def cell_sizes_near(md, point, radius):
    """Diameters of the cells whose midpoint lies within radius of point."""
    tdim = md.mesh.topology.dim
    cells = np.arange(md.mesh.topology.index_map(tdim).size_local, dtype=np.int32)
    mid = dolfinx.mesh.compute_midpoints(md.mesh, tdim, cells)[:, :2]
    near = cells[np.linalg.norm(mid - np.asarray(point), axis=1) < radius]
    return md.mesh.h(tdim, near)


@pytest.mark.parametrize("name", sorted(PAPER_TRIANGLES))
def test_default_element_count_matches_paper(defaults, name):
    assert num_cells(defaults[name]) == pytest.approx(PAPER_TRIANGLES[name], rel=0.2)


@pytest.mark.parametrize("name", sorted(PAPER_TRIANGLES))
def test_mesh_is_2d_triangles(defaults, name):
    mesh = defaults[name].mesh
    assert mesh.geometry.dim == 2
    assert mesh.topology.cell_type == dolfinx.mesh.CellType.triangle
    assert mesh.geometry.cmaps[0].degree == 1


@pytest.mark.parametrize("name", sorted(PAPER_TRIANGLES))
def test_bounds_and_side_lengths(defaults, name):
    md = defaults[name]
    width, height = SIDES[name]
    x = md.mesh.geometry.x
    assert md.bounds == pytest.approx((*x[:, :2].min(axis=0), *x[:, :2].max(axis=0)))
    for side, length in (("left", height), ("right", height), ("bottom", width), ("top", width)):
        assert boundary_length(md, side) == pytest.approx(length, rel=1e-12)


def test_facet_tags_and_boundary_ids(defaults):
    expected = {"left": 1, "right": 2, "bottom": 3, "top": 4}
    for name, md in defaults.items():
        ids = expected | {"wellbore": 5} if name == "base_case" else expected
        assert md.boundary_ids == ids
        assert set(np.unique(md.facet_tags.values)) == set(ids.values())
        assert set(np.unique(md.cell_tags.values)) == {1}


def test_base_case_wellbore_and_refinement(defaults):
    md = defaults["base_case"]
    assert md.holes == [((0.0, 0.0), 0.1)]
    assert boundary_length(md, "wellbore") == pytest.approx(2 * math.pi * 0.1, rel=0.01)
    path = cell_sizes_near(md, (2.0, 0.0), 0.05).max()
    cavity = cell_sizes_near(md, (1.25, -0.6), 0.05).max()
    far = cell_sizes_near(md, (-4.0, 2.0), 0.5).min()
    assert path < far / 2 and cavity < far / 2
    assert md.info["cavity"] == ((1.25, -0.25), 0.5)


def test_two_stage_zone_refined(defaults):
    md = defaults["two_stage"]
    zone, far = cell_sizes_near(md, (0.0, 0.0), 10.0), cell_sizes_near(md, (40.0, 40.0), 5.0)
    assert zone.max() < far.min()
    assert md.info["initial_fractures"] == [((-5.0, -1.25), (-5.0, 1.25)),
                                            ((5.0, -1.25), (5.0, 1.25))]


def test_plate_with_hole_off_centre():
    md = meshing.build("plate_with_hole", width=2.0, height=1.0, h=0.1, hole_center=(0.3, 0.1),
                       hole_radius=0.2)
    assert md.holes == [((0.3, 0.1), 0.2)]
    assert boundary_length(md, "wellbore") == pytest.approx(2 * math.pi * 0.2, rel=0.01)
    assert measure(md, ufl.dx(domain=md.mesh)) == pytest.approx(2.0 - math.pi * 0.04, rel=0.01)


def test_plate_refine_specs():
    segment = {"segment": [[-0.5, 0.0], [0.5, 0.0]], "h": 0.01, "width": 0.2}
    box = {"box": [0.2, 0.2, 0.4, 0.4], "h": 0.01}
    coarse = meshing.build("plate", width=1.0, height=1.0, h=0.1)
    fine = meshing.build("plate", width=1.0, height=1.0, h=0.1, refine=[segment, box])
    assert num_cells(fine) > 2 * num_cells(coarse)
    assert cell_sizes_near(fine, (0.0, 0.0), 0.02).max() < 0.03
    assert cell_sizes_near(fine, (0.3, 0.3), 0.05).max() < 0.03
    assert cell_sizes_near(fine, (-0.4, -0.4), 0.05).min() > 0.05


def test_panel_crack_path_refinement():
    md = meshing.build("panel", h_crack=0.02)
    assert cell_sizes_near(md, (1.1, 1.55), 0.05).max() < 0.04
    assert md.info["crack_path"] == ((0.0, 1.5), (2.2, 1.6))


def test_gmsh_session_is_left_clean():
    meshing.build("frictional_plate")
    assert not gmsh.isInitialized()
    gmsh.initialize(interruptible=False)
    try:
        models = gmsh.model.list()
        meshing.build("frictional_plate")
        assert gmsh.isInitialized() and gmsh.model.list() == models
    finally:
        gmsh.finalize()


@pytest.mark.parametrize("generator, params, parameter", [
    ("nope", {}, "generator"),
    ("plate", {"width": 1.0, "height": 1.0, "h": 0.0}, "h"),
    ("plate", {"width": -1.0, "height": 1.0, "h": 0.1}, "width"),
    ("plate_with_hole", {"width": 1.0, "height": 1.0, "h": 0.1, "hole_center": (0.45, 0.0)},
     "hole_center"),
    ("plate_with_hole", {"width": 1.0, "height": 1.0, "h": 0.1, "hole_radius": 0.0}, "hole_radius"),
    ("plate", {"width": 1.0, "height": 1.0, "h": 0.1, "refine": [{"h": 0.01}]}, "refine"),
    ("plate", {"width": 1.0, "height": 1.0, "h": 0.1,
               "refine": [{"segment": [[0, 0], [1, 0]], "h": 0.01, "width": -1}]}, "refine width"),
    ("base_case", {"h_path": -0.1}, "h_path"),
    ("two_stage", {"h_zone": 0}, "h_zone"),
    ("two_stage", {"zone": (15.0, -25.0, -15.0, 25.0)}, "zone"),
])
def test_bad_input_raises_value_error_naming_parameter(generator, params, parameter):
    with pytest.raises(ValueError, match=parameter):
        meshing.build(generator, **params)


def test_a_cached_mesh_is_the_generated_one(tmp_path, monkeypatch):
    """The second build of the same generator and parameters reads the mesh cache
    (meshing.cache_dir) and gives the same mesh: nodes, cells and tags bit for bit;
    other parameters make another entry; DOLFRAC_MESH_CACHE=off writes nothing."""
    monkeypatch.setenv("DOLFRAC_MESH_CACHE", str(tmp_path / "cache"))
    params = {"width": 2.0, "height": 1.0, "h": 0.2, "hole_radius": 0.2}
    first = meshing.build("plate_with_hole", **params)
    assert len(list((tmp_path / "cache").glob("plate_with_hole-*.msh"))) == 1
    again = meshing.build("plate_with_hole", **params)
    a, b = first, again
    assert np.array_equal(a.mesh.geometry.x, b.mesh.geometry.x)
    assert np.array_equal(a.mesh.geometry.dofmaps[0], b.mesh.geometry.dofmaps[0])
    assert np.array_equal(a.facet_tags.indices, b.facet_tags.indices)
    assert np.array_equal(a.facet_tags.values, b.facet_tags.values)
    assert a.boundary_ids == b.boundary_ids and a.holes == b.holes
    assert {k: v for k, v in a.info.items()} == b.info
    meshing.build("plate_with_hole", **{**params, "h": 0.25})
    assert len(list((tmp_path / "cache").glob("plate_with_hole-*.msh"))) == 2
    monkeypatch.setenv("DOLFRAC_MESH_CACHE", "off")
    assert meshing.cache_dir() is None
