"""HF–NF junctions: the junction enrichment J of Eq. (7) at T- and X-junctions checked
against the conforming-mesh P2 solution of the same geometry (``verification.t_junction``,
``x_junction``: opening profiles within 2 %, SIFs of the free tips within 1 %), junctions
in case files, and the crossing decision of the driver (extended Renshaw–Pollard with the
stresses of the solution at the intersection).
"""

from __future__ import annotations

import numpy as np
import pytest

from dolfrac import analytic, verification
from dolfrac.propagation import advance as adv
from dolfrac.propagation.crossing import critical_friction, decide
from dolfrac.xfem.geometry import Crack, Geometry, crack_junctions

T_CRACKS, X_CRACKS = verification.JUNCTION_CRACKS["t-junction"], verification.JUNCTION_CRACKS["x-junction"]


def _print(rows):
    print()
    for r in rows:
        err = r.get("rel_error", r.get("abs_error"))
        print(f"[{r['case']}{', h = ' + str(r['h']) if 'h' in r else ''}] {r['quantity']}: {r['value']:.6g} "
              f"(error {err:.3%}, tolerance {r['tolerance']:.0%})")


@pytest.mark.parametrize("name", ["t-junction", "x-junction"])
def test_junction_against_conforming(name, verification_rows):
    """Opening profiles within 2 %, SIFs of the free tips within 1 % of the conforming P2
    solution (the rows of ``dolfrac verify t-junction``, computed once per session)."""
    rows = verification_rows(name)
    _print(rows)
    assert len([r for r in rows if r["quantity"].startswith("opening")]) == 2
    assert len([r for r in rows if r["quantity"].startswith("K_I ")]) == (3 if name == "t-junction" else 4)
    assert all(r["pass"] for r in rows)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["t-junction", "x-junction"])
def test_junction_refinement(name):
    """``dolfrac verify --study``: h = 0.04, 0.02, 0.01 m along the cracks (printed): the
    opening error halves with h (2.0–2.3 % at 0.04, to 0.5 % at 0.01), the SIF errors stay
    within 1 % (they level off at ~0.5 %: the far field, h = 0.1 m, not h)."""
    rows = list(verification.study(name))
    _print(rows)
    assert all(r["pass"] for r in rows if r["h"] < 0.04 or not r["quantity"].startswith("opening"))  # 2.3 % at 0.04
    worst = [max(r["abs_error"] for r in rows if r["h"] == h and r["quantity"].startswith("opening"))
             for h in (0.04, 0.02, 0.01)]
    assert worst[0] > 1.6 * worst[1] > 2.56 * worst[2] and worst[2] < 0.01


def test_junction_enrichment_replaces_the_branch_heaviside():
    """At the T (h = 0.04), J enriches the nodes around the junction point and the stem's
    Heaviside is not there; at the X, J is beside both Heavisides."""
    for cracks, kind in ((T_CRACKS, "T"), (X_CRACKS, "X")):
        _, st = verification.junction_xfem(cracks, 0.04, h_far=0.5, width=1.0)
        es = st.es
        nodes = es.enriched_nodes()
        (j,) = es.geo.junctions()
        assert j.kind == kind and len(nodes["junction"]) > 0
        assert np.linalg.norm(es.bg.xn[nodes["junction"]] - j.point, axis=1).max() < 0.15
        stem = next(s for s in es.slots if s.kind.name == "heaviside" and 1 in s.instances)
        on = np.nonzero(stem.masks[stem.instances.index(1)])[0]
        assert (len(np.intersect1d(on, nodes["junction"])) == 0) == (kind == "T")


def test_junctions_found():
    """T where a crack end lies on another crack (side of the branch), X where two cracks
    cross at interior points, and crack ends that meet refused."""
    t = crack_junctions([Crack(c) for c in T_CRACKS])
    assert [(j.kind, j.main, j.branch, j.point, j.end, j.side) for j in t] == [("T", 0, 1, (0.0, 0.0), 0, 1.0)]
    x = crack_junctions([Crack(c) for c in X_CRACKS])
    assert [(j.kind, j.main, j.branch) for j in x] == [("X", 0, 1)]
    assert x[0].point == pytest.approx((0.3, 0.0))
    with pytest.raises(ValueError, match="crack ends may not meet"):
        crack_junctions([Crack([(0, 0), (1, 0)]), Crack([(1, 0), (1, 1)])])


# ------------------------------------------------------------------ crossing decision
def test_remote_stress_and_critical_friction():
    """The remote stress is the constant term of the tip's near field, (T − p, −p) in the
    tip frame, scaled by the load factor: for a pressurised crack under σH along it and σh
    across it (T = σh − σH) with p = σh, the in-situ σH, σh; μ_c of an orthogonal NF is
    then R&P's 1/(3R − 1), R = σH/(T0 + σh); just below it arrest, just above cross. The
    recovered stress at x is recorded, not used."""
    tip = Geometry([Crack([(-1.0, 0.0), (0.0, 0.0)], tip_start=False)]).tips()[0]
    x, lam = np.array([0.1, 0.0]), 0.5
    T, p = (2e6 - 6e6) / lam, 2e6 / lam  # at load factor 1
    sig = np.array([[1.0, 2.0], [2.0, 3.0]])
    mu_c = analytic.renshaw_pollard_critical_friction(6e6, 2e6, 0.5e6)
    for mu, expected in ((0.95 * mu_c, "arrest"), (1.05 * mu_c, "cross")):
        d = decide(0, tip, x, tip.direction, 1, np.array([0.0, 1.0]), sig, T, p, lam, mu, 0.0, 0.5e6)
        assert (d.sigma_H, d.sigma_h, d.sigma_n, d.tau) == pytest.approx((6e6, 2e6, -6e6, 0.0), abs=1e-3)
        assert (d.T, d.p_tip, d.sigma_n_solution, d.tau_solution) == pytest.approx((-4e6, 2e6, 0.5, -1.0))
        assert d.beta_deg == pytest.approx(90.0) and d.mu_c == pytest.approx(mu_c, rel=1e-5)
        assert d.decision == expected
    # a tip running at 30° to the next segment: σ_r rotates with the tip frame
    tip30 = Geometry([Crack([(-np.cos(np.pi / 6), -0.5), (0.0, 0.0)], tip_start=False)]).tips()[0]
    d = decide(0, tip30, x, np.array([1.0, 0.0]), 1, np.array([0.0, 1.0]), sig, T, p, lam, 0.5, 0.0, 0.0)
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    assert (d.sigma_H, d.sigma_h, d.shear_hf) == pytest.approx((6e6 * c * c + 2e6 * s * s, 6e6 * s * s + 2e6 * c * c,
                                                                 -4e6 * s * c), rel=1e-9)


def test_crossing_places_the_tip_past_the_nf():
    """Across: the new tip is one increment past the NF on the HF's line (the polyline
    crosses it: an X-junction); arrested: the HF ends on the NF, no longer a tip (a
    T-junction), state "arrested"; the decider is asked once, with the intersection."""
    for crosses in (True, False):
        hf = Crack(np.array([[-1.0, 0.0], [0.0, 0.0]]), tip_start=False)
        nf = Crack(np.array([[0.1, -0.5], [0.1, 0.5]]), kind="NF")
        geo = Geometry([hf, nf])
        obs = adv.Obstacles((-5.0, -5.0, 5.0, 5.0), [], [], natural={1: nf.points})
        asked = []
        adv.advance_tips(geo, geo.tips()[:1], [{"KI": 1e6, "KII": 0.0}], np.array([0.2]), obs, [0.05],
                         cross=lambda t, x, d, k: asked.append((t, x.tolist(), d.tolist(), k)) or crosses)
        assert asked == [(0, [0.1, 0.0], [1.0, 0.0], 1)]
        j = geo.junctions()
        if crosses:
            assert np.allclose(hf.points[-1], [0.3, 0.0]) and hf.tip_end and hf.state[1] == "active"
            assert [(x.kind, x.point) for x in j] == [("X", (0.1, 0.0))]
        else:
            assert np.allclose(hf.points[-1], [0.1, 0.0]) and not hf.tip_end and hf.state[1] == "arrested"
            assert [(x.kind, x.main, x.branch) for x in j] == [("T", 1, 0)]


# μ_c of the run below, as measured (the NF sticks: the same for both frictions). The
# remote stress is that of the tip, (T − p, −p) at λ: the plate (point supports only)
# bends, T = −12.3 MPa at load factor 1 against σh − σH = −2 MPa of a crack in an infinite
# body, so μ_c is below the in-situ 1/(3R − 1) = 0.125.
MU_C_RUN = 0.1085


def _rp_case(phi_deg):
    return {"case": {"name": "rp", "kind": "propagation"},
            "mesh": {"generator": "plate", "params": {"width": 4.0, "height": 4.0, "h": 0.2,
                                                      "refine": [{"box": [-2.0, -0.6, 0.6, 0.6], "h": 0.05,
                                                                  "width": 0.5}]}},
            "material": {"E": 20e9, "nu": 0.2},
            "insitu": {"sigma_H": 3e6, "sigma_h": 1e6},
            "bc": [{"type": "point_fixed", "point": [2.0, 0.0]}, {"type": "point_roller_x", "point": [2.0, 2.0]}],
            "crack": [{"points": [[-2.0, 0.0], [-0.15, 0.0]], "pressure": 5e6},
                      {"kind": "NF", "points": [[0.0, -0.5], [0.0, 0.5]], "phi_f_deg": phi_deg, "kN": 1e13,
                       "kT": 1e13}],
            "propagation": {"increment": 0.2, "max_steps": 3}, "output": {"xdmf": False, "figure": False}}


@pytest.mark.parametrize("ratio, decision", [(0.9, "arrest"), (1.1, "cross")])
def test_hf_meets_an_orthogonal_nf(tmp_path, ratio, decision):
    """An edge HF (pressure 5 MPa, in-situ σH = 3 MPa along it, σh = 1 MPa) reaches an
    orthogonal NF in its first step: with μ = 0.9 μ_c it is arrested (a T-junction on the
    NF, the run stops saying so), with 1.1 μ_c it crosses (an X-junction, the tip one
    increment past the NF, then on); the decision and its numbers are in junctions.csv
    and summary.json."""
    from dolfrac import driver, io
    from dolfrac.case import parse_case

    summary = driver.run_case(parse_case(_rp_case(np.degrees(np.arctan(ratio * MU_C_RUN)))), tmp_path,
                              progress=False)
    (d,) = summary["junctions"]["decisions"]
    print(f"\nμ = {d['mu']:.4f}, μ_c = {d['mu_c']:.4f} (β = {d['beta_deg']:.2f}°, σ_n = {d['sigma_n']:.4g} Pa, "
          f"τ = {d['tau']:.4g} Pa, σH = {d['sigma_H']:.4g}, σh = {d['sigma_h']:.4g}): {d['decision']}")
    assert d["decision"] == decision and d["mu_c"] == pytest.approx(MU_C_RUN, rel=0.02)
    assert d["beta_deg"] == pytest.approx(90.0, abs=0.5)
    # the recorded μ_c is the criterion's at the recorded β (89.89°: the first segment kinks by
    # 0.11°; at R = σH/σh = 3.4 that moves μ_c 1.4 % off the orthogonal 1/(3R − 1))
    assert d["mu_c"] == pytest.approx(critical_friction(d["sigma_H"], d["sigma_h"], np.radians(d["beta_deg"]), 0.0, 0.0),
                                      rel=1e-6)
    rows = io.read_table(tmp_path / "junctions.csv")
    assert [r["decision"] for r in rows] == [decision]
    (final,) = summary["junctions"]["final"]
    tip = [t for t in summary["tips"] if t["crack"] == 0][0]
    if decision == "arrest":
        assert final["kind"] == "T" and (final["main"], final["branch"]) == (1, 0)
        assert tip["state"] == "arrested" and abs(tip["position"][0]) < 1e-12
        assert summary["stop_reason"].startswith("no active tip: 1 arrested (an arrested tip ends on a natural")
    else:
        assert final["kind"] == "X" and abs(final["point"][0]) < 1e-12
        assert tip["state"] == "active" and tip["position"][0] == pytest.approx(0.6, abs=1e-3)
        assert summary["stop_reason"] == "step limit (3)"



def test_t_junction_from_a_case_file(tmp_path):
    """A static case with the T's stem given ending on the through crack: the stem's end
    there is no tip (state "junction"), the junction is in summary.json, and the three
    tips' K_I are those of the conforming solution within 5 % on this coarse mesh (h =
    0.08 m along the cracks, 0.5 m elsewhere: the accuracy is checked above)."""
    from dolfrac import conforming as cf
    from dolfrac import driver
    from dolfrac.case import parse_case

    H, P = verification.JUNCTION_HALF, verification.JUNCTION_P
    case = {"case": {"name": "t", "kind": "static"},
            "mesh": {"generator": "plate", "params": {"width": 2 * H, "height": 2 * H, "h": 0.5, "refine": [
                {"segment": [list(c[0]), list(c[-1])], "h": 0.08, "width": 1.0} for c in T_CRACKS]}},
            "material": {"E": verification.E, "nu": verification.NU},
            "bc": [{"type": "point_fixed", "point": [-H, -H]}, {"type": "point_roller_y", "point": [H, -H]}],
            "crack": [{"points": [list(p) for p in c], "pressure": P} for c in T_CRACKS],
            "output": {"xdmf": False, "figure": False}}
    summary = driver.run_case(parse_case(case), tmp_path, progress=False)
    assert summary["junctions"]["final"] == [{"kind": "T", "main": 0, "branch": 1, "point": [0.0, 0.0]}]
    assert {(t["crack"], t["end"]): t["state"] for t in summary["tips"]}[(1, 0)] == "junction"
    prob, geo = verification.junction_reference(T_CRACKS)
    ii = cf.InteractionIntegral(prob)
    ref = {(t.crack, t.end): ii.evaluate(t, [0.3])[0].KI for t in cf.tips(geo)}
    got = {(s["crack"], 1 if s["end"] == -1 else 0): s["KI"] for s in summary["last_sifs"]}
    assert got.keys() == ref.keys()
    for k, K in ref.items():
        assert got[k] == pytest.approx(K, rel=0.05)


def test_hf_meets_another_hf(tmp_path):
    """An HF tip that reaches another (pressurised, fluid-filled) HF is arrested on it: a
    fracture full of fluid has no shear strength (μ = c_f = 0 in the criterion), so the
    tip ends there (a T-junction), the decision recorded as for an NF."""
    from dolfrac import driver
    from dolfrac.case import parse_case

    case = _rp_case(30.0)
    case["crack"][1] = {"points": [[0.0, -0.5], [0.0, 0.5]], "pressure": 1e6}
    summary = driver.run_case(parse_case(case), tmp_path, progress=False)
    first = summary["junctions"]["decisions"][0]
    assert (first["crack"], first["nf"], first["mu"], first["decision"]) == (0, 1, 0.0, "arrest")
    assert {(t["crack"], t["end"]): t["state"] for t in summary["tips"]}[(0, 1)] == "arrested"
    assert {"kind": "T", "main": 1, "branch": 0, "point": [0.0, pytest.approx(0.0, abs=1e-3)]} in \
        summary["junctions"]["final"]
