"""The Section 4.1 study (``demos/section_4_1.py``, ``-m slow``, about 11 min on two
cores): every run but the vertical ellipse completes with its fluid conserved, and the
paper's trends come out as the README reports them: the five that dolfrac reproduces
hold, and the two about the ellipses do not (the README says by how much and why)."""

from __future__ import annotations

import pytest

import dolfrac  # noqa: F401
from tests.test_demos import _load
from dolfrac import io

# trend → whether dolfrac reproduces it (README, "Section 4.1 study")
EXPECTED = {
    "λ = 0.9 (Case 1) deflects more than λ = 0.8 (base)": True,
    "a low stress difference (Case 3, 1/5 MPa) runs towards the cavity": True,
    "a more viscous fluid gives a less deflected path": True,
    "a higher rate gives a less deflected path": True,
    "the 0.3 m cavity deflects less": True,
    "the ellipses deflect more than the circle": False,
    "the horizontal ellipse deflects most": False,
}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    demo = _load("section_4_1")
    out = tmp_path_factory.mktemp("section_4_1")
    with pytest.raises(SystemExit):  # the vertical ellipse's run fails (README)
        demo.main(["--out", str(out)])
    rows = {r["run"]: r for r in io.read_table(out / "study.csv")}
    return out, rows, demo.trends(rows)


@pytest.mark.slow
def test_runs_complete_and_conserve(study):
    _, rows, _ = study
    assert {k for k, r in rows.items() if r["status"] != "completed"} == {"vertical_ellipse"}
    assert all(r["max_balance"] < 1e-8 for r in rows.values())
    assert rows["base"]["crack0_end_cavity0_side"] == "above"  # the base HF bypasses the cavity (Fig. 13)
    assert rows["base"]["pressure_drop_Pa"] > 0  # and the pressure falls after it (Fig. 14)
    assert abs(rows["no_cavity"]["crack0_end_max_deflection_m"]) < 0.05


@pytest.mark.slow
def test_trends_as_reported(study):
    out, _, found = study
    assert {t["trend"]: t["holds"] for t in found} == EXPECTED
    for name in ("fig13_path_sigma_y", "fig14_pressure_pressure", "fig15_in_situ_stress_paths",
                 "fig16_viscosity_rate_paths", "fig17_cavity_size_paths", "fig18_cavity_shape_paths"):
        assert (out / f"{name}.png").stat().st_size > 0
