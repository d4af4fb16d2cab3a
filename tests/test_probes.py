"""[[probe]] output: points and lines, written per step as steps/probes_XXXX.csv.

The probe values are the fields of the API (``xfem.evaluate.at_points`` for u,
``models.elastic.stress_at`` for σ), and the opening at the crossing of a line with a
crack is Sneddon's for a pressurised crack (2a = 2 m, p = 10 MPa, 30 m square:
w(x) = 4p(1 − ν²)/E·√(a² − x²)) and the opening the crack-face forms see
(``xfem.evaluate.crack_traces``).
"""

import csv

import numpy as np
import pytest

pytest.importorskip("dolfinx")

from dolfrac import analytic, driver, probes  # noqa: E402
from dolfrac.case import CaseError, parse_case  # noqa: E402
from dolfrac.models.elastic import stress_at  # noqa: E402
from dolfrac.xfem import evaluate  # noqa: E402

E, NU, P, A = 30e9, 0.2, 10e6, 1.0
LINES = [0.0, 0.5, -0.8]  # x of the vertical probe lines across the crack


def sneddon_case(**extra):
    case = {"case": {"name": "probes", "kind": "static"},
            "mesh": {"generator": "plate",
                     "params": {"width": 30.0, "height": 30.0, "h": 0.3,
                                "refine": [{"segment": [[-1.5, 0.0], [1.5, 0.0]], "h": 0.04, "width": 2.0}]}},
            "material": {"E": E, "nu": NU},
            "bc": [{"type": "point_fixed", "point": [-15.0, -15.0]}, {"type": "point_roller_y", "point": [15.0, -15.0]}],
            "crack": [{"points": [[-A, 0.0], [A, 0.0]], "pressure": P}],
            "probe": [{"name": f"x{x:g}", "line": [[x, -0.5], [x, 0.5]], "n": 11} for x in LINES]
            + [{"point": [0.3, 0.25]}, {"point": [1.4, 0.0]}]}
    case.update(extra)
    return case


@pytest.fixture(scope="module")
def solved():
    setup = driver.build(parse_case(sneddon_case()))
    state = setup.model.solve(setup.geometry)
    return setup, state, probes.sample(setup.model, state, setup.probes, 0)


def test_probe_rows_are_the_fields_of_the_api(solved):
    setup, state, rows = solved
    samples = [r for r in rows if r["kind"] != "crossing"]
    assert len(samples) == 3 * 11 + 2
    assert [r["probe"] for r in samples[-2:]] == ["probe3", "probe4"]
    x = np.array([[r["x"], r["y"]] for r in samples])
    u, _ = evaluate.at_points(state.es, state.w, state.u_bg, x)
    s = stress_at(setup.model, state, x)
    assert np.array([[r["ux"], r["uy"]] for r in samples]) == pytest.approx(u, rel=1e-12, abs=0.0)
    assert np.array([[r["sxx"], r["syy"], r["sxy"]] for r in samples]) == \
        pytest.approx(np.stack([s[:, 0, 0], s[:, 1, 1], s[:, 0, 1]], axis=1), rel=1e-12, abs=0.0)
    line = [r for r in samples if r["probe"] == "x0"]
    assert [r["s"] for r in line] == pytest.approx(np.linspace(0.0, 1.0, 11))


def test_opening_at_a_crossing_is_sneddon_and_the_face_trace(solved):
    setup, state, rows = solved
    cross = {r["probe"]: r for r in rows if r["kind"] == "crossing"}
    assert set(cross) == {f"x{x:g}" for x in LINES}
    xq, wq, _ = evaluate.crack_traces(state.es, state.w, 0)
    order = np.argsort(xq[:, 0])
    for x in LINES:
        r = cross[f"x{x:g}"]
        assert (r["x"], r["y"], r["s"], r["crack"]) == pytest.approx((x, 0.0, 0.5, 0))
        exact = analytic.sneddon_opening(np.array([x]), P, A, E, NU)[0]
        assert r["opening"] == pytest.approx(exact, rel=0.025)  # measured -0.46, -0.67, -1.8 % (26k cells)
        trace = np.interp(x, xq[order, 0], wq[order])  # the face trace between its Gauss points
        assert r["opening"] == pytest.approx(trace, rel=0.002)
        assert abs(r["slip"]) < 3e-3 * r["opening"]  # symmetric problem: measured ≤ 6e-4


def test_probes_in_a_run_are_written_per_step(tmp_path):
    case = parse_case(sneddon_case(output={"xdmf": False, "figure": False},
                                   probe=[{"name": "across", "line": [[0.2, -0.4], [0.2, 0.4]], "n": 5},
                                          {"point": [0.0, 2.0]}]))
    driver.run_case(case, tmp_path, progress=False)
    with open(tmp_path / "steps" / "probes_0000.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["kind"] for r in rows] == ["line"] * 5 + ["crossing", "point"]
    assert {"step", "probe", "s", "x", "y", "ux", "uy", "sxx", "syy", "sxy", "opening", "slip"} <= set(rows[0])
    assert float(rows[5]["opening"]) == pytest.approx(analytic.sneddon_opening(np.array([0.2]), P, A, E, NU)[0],
                                                      rel=0.02)


def test_crossings_of_a_polyline():
    from dolfrac.xfem.geometry import Crack, Geometry

    geo = Geometry([Crack(np.array([[-1.0, 0.0], [0.0, 0.0], [1.0, 1.0]]))], [])
    out = probes.crossings(geo, np.array([0.5, -1.0]), np.array([0.5, 2.0]))
    assert len(out) == 1 and out[0][1] == pytest.approx([0.5, 0.5]) and out[0][2] == pytest.approx(1.5)
    assert out[0][3] == pytest.approx(np.array([1.0, 1.0]) / np.sqrt(2))
    # through the kink: one crossing, not one per segment
    assert len(probes.crossings(geo, np.array([0.0, -1.0]), np.array([0.0, 1.0]))) == 1


@pytest.mark.parametrize("probe, message", [
    ({"point": [0.0, 0.0], "line": [[0, 0], [1, 1]]}, "probe[0]: give either `point`"),
    ({}, "probe[0]: give either `point`"),
    ({"point": [0.0, 0.0], "n": 5}, "probe[0].n: only for a `line`"),
    ({"line": [[0.0, 0.0], [0.0, 0.0]]}, "probe[0].line: the two ends are the same point"),
    ({"line": [[0.0, 0.0], [40.0, 0.0]]}, "probe[0].line[1]: point (40.0, 0.0) lies outside the domain"),
    ({"line": [[0.0, 0.0], [1.0, 0.0]], "n": 1}, "probe[0].n: must be >= 2"),
    ({"point": [0.0, 0.0], "name": "a b"}, "probe[0].name: must be a simple name"),
])
def test_bad_probes_name_the_field(probe, message):
    with pytest.raises(CaseError) as info:
        parse_case(sneddon_case(probe=[probe]))
    assert message in str(info.value), str(info.value)


def test_probe_names_are_distinct_and_samples_bounded():
    with pytest.raises(CaseError, match=r"probe\[1\]\.name: 'p' already names probe\[0\]"):
        parse_case(sneddon_case(probe=[{"name": "p", "point": [0.0, 1.0]}, {"name": "p", "point": [0.0, 2.0]}]))
    with pytest.raises(CaseError, match="at most 10000 are allowed"):
        parse_case(sneddon_case(probe=[{"line": [[0.0, 1.0], [1.0, 1.0]], "n": 6000}] * 2))
