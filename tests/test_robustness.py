"""The fluid-driven core on meshes and paths no verification case chose
(``dolfrac.robustness``): KGD in both vertices, one- and two-winged, unstructured and
structured meshes (crack on and between node rows), l0/h from 4 to 20, 40 steps each.
The whole matrix is slow (``-m slow``)."""

from __future__ import annotations

import pytest

import dolfrac  # noqa: F401
from dolfrac import robustness as rb


def _check(row, steps):
    assert row["status"] == "completed" and row["steps"] == steps + 1, row["stop_reason"]
    for k in ("l", "w(0)", "p(0)"):
        assert row[f"err_{k}"] <= rb.TOLERANCES[k], (k, row)
    assert row["balance"] <= rb.TOLERANCES["balance"]
    assert row["max_kink_deg"] < rb.TOLERANCES["kink_deg"], row
    assert row["outcomes"] == ["critical"] and row["max_dt_ratio"] <= 4.0


@pytest.mark.slow
@pytest.mark.parametrize("vertex,wings,mesh,ratio", rb.MATRIX)
def test_robustness_matrix(vertex, wings, mesh, ratio):
    _check(rb.run(vertex, wings, mesh, ratio), rb.STEPS)
