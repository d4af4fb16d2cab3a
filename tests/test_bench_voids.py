"""dolfrac bench --voids: held void dofs cost no reallocation (the `constraints` phase
stays at a millisecond where it took 0.19 s for 4k held dofs and grew quadratically),
and the benchmark cases are valid."""

import pytest

pytest.importorskip("dolfinx")

from dolfrac import bench  # noqa: E402
from dolfrac.case import parse_case  # noqa: E402
from dolfrac.meshing import estimate_cells  # noqa: E402


def test_void_cases_are_valid_and_sized():
    sizes = [estimate_cells("plate", parse_case(bench.void_case(h)).mesh.params) for h in bench.VOID_SIZES]
    assert sizes == sorted(sizes)
    run = parse_case(bench.void_case(crack=True, steps=3))
    assert run.kind == "propagation" and len(run.cavity) == 3
    assert 25_000 < estimate_cells("plate", run.mesh.params) < 35_000  # the issue's ≈30k cells


def test_held_void_dofs_cost_no_reallocation():
    row = bench.measure_voids(bench.VOID_SIZES[0])
    assert 3_500 < row["held_dofs"] < 5_000 and row["void_dofs"] <= row["held_dofs"]
    assert set(row["times"]) == set(bench.VOID_PHASES)
    assert row["times"]["constraints"] < 0.02  # measured 0.2 ms (the reallocating path: 0.19 s CPU)
