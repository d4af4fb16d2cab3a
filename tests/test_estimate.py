"""meshing.estimate_cells: the triangle count predicted without gmsh, against gmsh's."""

import inspect

import pytest

from dolfrac.case import GENERATORS
from dolfrac.meshing import GENERATOR_DEFAULTS, estimate_cells

CASES = [
    ("panel", {}),
    ("panel", {"h": 0.2, "h_crack": 0.02}),
    ("base_case", {}),
    ("two_stage", {}),
    ("frictional_plate", {}),
    ("plate", {"width": 10.0, "height": 30.0, "h": 0.25,
               "refine": [{"segment": [[-1.0, 0.0], [1.0, 0.0]], "h": 0.05, "width": 1.0}]}),
    ("plate", {"width": 4.0, "height": 4.0, "h": 0.2, "center": [1.0, 0.0],
               "refine": [{"disk": [[1.0, 0.0], 0.5], "h": 0.05, "width": 0.5},
                          {"ring": [[1.0, 1.0], 0.4], "h": 0.05, "width": 0.3}]}),
    ("plate_with_hole", {"width": 10.0, "height": 10.0, "h": 0.5}),
    ("plate_with_hole", {"width": 6.0, "height": 6.0, "h": 0.3, "hole_radius": 0.5, "h_hole": 0.05,
                         "refine": [{"box": [1.0, -1.0, 2.5, 1.0], "h": 0.1, "width": 0.5}]}),
]


def test_defaults_match_the_generators():
    generators = pytest.importorskip("meshes.generators")
    for name in GENERATORS:
        params = inspect.signature(getattr(generators, name)).parameters.values()
        defaults = {p.name: p.default for p in params if p.default is not inspect.Parameter.empty}
        assert {k: tuple(v) if isinstance(v, (list, tuple)) else v for k, v in defaults.items()} \
            == GENERATOR_DEFAULTS[name], name


def test_estimate_is_close_to_gmsh():
    gmsh = pytest.importorskip("gmsh")
    generators = pytest.importorskip("meshes.generators")
    owns = not gmsh.isInitialized()
    if owns:
        gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        for name, params in CASES:
            actual = getattr(generators, name)(**params)["num_triangles"]
            gmsh.model.remove()
            assert 0.85 <= estimate_cells(name, params) / actual <= 1.25, (name, params, actual)
    finally:
        if owns:
            gmsh.finalize()


def test_estimate_of_extreme_sizes_is_finite():
    assert estimate_cells("plate", {"width": 1e300, "height": 1e300, "h": 1e-300}) == 10**18
    huge = {"width": 1.0, "height": 1.0, "h": 1.0,
            "refine": [{"disk": [[0.0, 0.0], 1e100], "h": 1e-200, "width": 1e-300},
                       {"segment": [[0.0, 0.0], [1e300, 0.0]], "h": 1e-300, "width": 1e300},
                       {"box": [-1e300, -1e300, 1e300, 1e300], "h": 1e-300}]}
    assert estimate_cells("plate", huge) == 10**18
    tiny = {"width": 1.0, "height": 1.0, "h": 1.0, "refine": [{"disk": [[0.0, 0.0], 1e-300], "h": 1e-300,
                                                                "width": 1e-300}]}
    assert estimate_cells("plate", tiny) < 20
