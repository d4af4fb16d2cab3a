"""Stress intensity factors that converge under refinement (issue 12): the interaction
integral over a domain of fixed size in metres (``ElasticModel.sif_domain_radius``),
crack ends on or inside a cavity as mouths, the ``[numerics]`` case settings, and the
refinement studies of ``dolfrac verify --study NAME`` against the conforming-mesh
reference (``verification.sif_reference``).

Fast tests: geometry and settings without a solve, and the moderate meshes (tip element
a/15) of Sneddon's crack and of a crack at a void. The ``slow`` tests run the whole
studies (uniform and graded meshes, a/15, a/30, a/60) and print their tables
(``pytest -m slow -s tests/test_sif_convergence.py``).
"""

from __future__ import annotations

import dataclasses

import pytest

from dolfrac import meshing, verification
from dolfrac.case import CaseError, parse_case
from dolfrac.driver.setup import build, crack_geometry
from dolfrac.forms.elasticity import Loads, Material
from dolfrac.models.elastic import ElasticModel
from dolfrac.xfem.geometry import Cavity

MODERATE = verification.sif_tolerance(15)  # |K error| / K_I at h = a/15 (issue 12)
SPREAD = 1e-3  # path independence over the domain radii
BOX = (-10.0, -10.0, 10.0, 10.0)
VOID = [Cavity.circle((0.0, 0.0), 1.0)]


@pytest.mark.parametrize("start", [(1.0, 0.0), (0.5, 0.0), (0.0, 0.0)], ids=["wall", "inside", "centre"])
def test_crack_end_on_or_inside_a_cavity_is_a_mouth(start):
    """A crack from the wall of a cavity, or from inside it, has one tip, in the rock:
    the other end is penetrated (no tip, no SIF, never 'active')."""
    geo = crack_geometry([[start, (2.0, 0.0)]], ["HF"], BOX, [], VOID)
    assert geo.penetrated == {(0, 0): 0}
    assert [(t.crack, t.end) for t in geo.tips()] == [(0, -1)]
    assert geo.cracks[0].state == ["penetrated", "active"]
    assert not geo.cracks[0].tip_start and geo.cracks[0].tip_end


def test_crack_ends_in_the_rock_on_the_boundary_and_of_natural_fractures():
    geo = crack_geometry([[(1.001, 0.0), (2.0, 0.0)], [(-10.0, 5.0), (-8.0, 5.0)], [(3.0, 3.0), (4.0, 4.0)]],
                         ["HF", "HF", "NF"], BOX, [], VOID)
    assert geo.penetrated == {}
    assert [c.state for c in geo.cracks] == [["active", "active"], ["none", "active"], ["natural", "natural"]]
    assert len(geo.tips()) == 5


def _void_case(**numerics):
    case = {"case": {"name": "void", "kind": "static"},
            "mesh": {"generator": "plate", "params": {"width": 20.0, "height": 20.0, "h": 2.0}},
            "material": {"E": 30e9, "nu": 0.2},
            "traction": [{"boundary": "top", "value": [0.0, 1e6]}, {"boundary": "bottom", "value": [0.0, -1e6]}],
            "bc": [{"type": "point_fixed", "point": [-10.0, -10.0]}, {"type": "point_roller_y", "point": [10.0, -10.0]}],
            "crack": [{"points": [[1.0, 0.0], [2.0, 0.0]]}],
            "cavity": [{"center": [0.0, 0.0], "radius": 1.0}]}
    return case | ({"numerics": numerics} if numerics else {})


def test_case_file_crack_from_a_cavity_wall_and_the_numerics_settings():
    """``dolfrac run`` builds the crack written from the cavity wall with its wall end
    penetrated; ``[numerics] sif_radius`` (m) and ``tip_radius_factor`` reach the model
    (defaults: None, the crack scale, and 8 tip elements)."""
    setup = build(parse_case(_void_case()))
    assert setup.geometry.penetrated == {(0, 0): 0}
    assert [t.end for t in setup.geometry.tips()] == [-1]
    assert setup.model.sif_radius is None and setup.model.tip_radius_factor == 8.0
    setup = build(parse_case(_void_case(sif_radius=0.3, tip_radius_factor=4)))
    assert setup.model.sif_radius == 0.3 and setup.model.tip_radius_factor == 4
    for bad in ({"sif_radius": -1.0}, {"tip_radius_factor": 0.5}, {"radius": 1.0}):
        with pytest.raises(CaseError, match="numerics"):
            parse_case(_void_case(**bad))


def test_sif_domain_radius_is_fixed_in_metres_and_capped_by_the_neighbours():
    """R_max = min(R_0, 0.9·clearance, max(0.9·straight, 2h)): R_0 the crack scale a
    whatever h < a/8 (8h on coarser meshes), or ``sif_radius``; the cavity wall, the
    crack's own length and the other crack cap it."""
    md = meshing.build("plate", width=20.0, height=20.0, h=2.0)
    model = ElasticModel(md, Material(30e9, 0.2), Loads(), [])
    griffith = crack_geometry([[(-1.0, 5.0), (1.0, 5.0)]], ["HF"], BOX, [], [])
    tip = griffith.tips()[1]
    assert [model.sif_domain_radius(griffith, tip, h) for h in (0.1, 0.01)] == [1.0, 1.0]
    assert model.sif_domain_radius(griffith, tip, 0.2) == pytest.approx(1.6)  # at least 8 tip elements
    assert model.sif_domain_radius(griffith, tip, 0.5) == pytest.approx(1.8)  # 0.9 × the crack length
    assert ElasticModel(md, Material(30e9, 0.2), Loads(), [], sif_radius=0.4).sif_domain_radius(
        griffith, tip, 0.01) == 0.4
    void = crack_geometry([[(1.0, 0.0), (2.0, 0.0)]], ["HF"], BOX, [], VOID)
    assert model.sif_domain_radius(void, void.tips()[0], 0.01) == pytest.approx(0.9)
    stacked = crack_geometry([[(-1.0, 0.25), (1.0, 0.25)], [(-1.0, -0.25), (1.0, -0.25)]], ["HF", "HF"], BOX, [], [])
    assert model.sif_domain_radius(stacked, stacked.tips()[0], 0.01) == pytest.approx(0.45)
    with pytest.raises(ValueError, match="sif_radius"):
        ElasticModel(md, Material(30e9, 0.2), Loads(), [], sif_radius=0.0)


def _errors(name, sifs):
    """(tip, K_I error, K_II error, spread) per tip against the reference, relative to K_I."""
    ref = verification.sif_reference(name)["K"]
    return [((s["crack"], s["end"]), (s["KI"] - ref[(s["crack"], s["end"])][0]) / abs(ref[(s["crack"], s["end"])][0]),
             (s["KII"] - ref[(s["crack"], s["end"])][1]) / abs(ref[(s["crack"], s["end"])][0]), s["spread"])
            for s in sifs]


def test_sneddon_at_a_moderate_mesh():
    """Sneddon's crack, uniform mesh a/15: K_I within 0.3 % of the conforming
    reference (measured −0.17 %, −0.20 %), path independent within 0.1 % (0.02 %)."""
    for tip, eI, eII, spread in _errors("sneddon", verification.sif_solve(verification.SIF_PROBLEMS["sneddon"], 15)[0]):
        print(tip, f"K_I {eI:+.2e} K_II {eII:+.2e} spread {spread:.1e}")
        assert abs(eI) <= MODERATE and abs(eII) <= MODERATE and spread <= SPREAD


def test_crack_from_a_void_wall_is_as_accurate_as_one_from_inside():
    """The crack at a void (``void-crack``, uniform a/15), written from the cavity wall
    and from inside the cavity: the same K_I (the wall end was an 'active' tip with
    K = 0 and the real tip's K_I 8 % low), within 0.3 % of the conforming reference."""
    pb = verification.SIF_PROBLEMS["void-crack"]
    wall = verification.sif_solve(pb, 15)[0]
    inside = verification.sif_solve(dataclasses.replace(pb, cracks=(((0.5, 0.0), (2.0, 0.0)),)), 15)[0]
    assert len(wall) == len(inside) == 1
    (tip, eI, eII, spread), = _errors("void-crack", wall)
    print(f"wall: K_I {eI:+.2e} K_II {eII:+.2e} spread {spread:.1e}; inside: K_I {inside[0]['KI']:.6e}")
    assert abs(eI) <= MODERATE and abs(eII) <= MODERATE
    assert inside[0]["KI"] == pytest.approx(wall[0]["KI"], rel=1e-3)


# -- the refinement studies (slow) ----------------------------------------------------


def _table(rows):
    print()
    print(f"{'case':13} {'mesh':8} {'h':>6} {'tip':>8} {'K_I err':>10} {'K_II err':>10} {'spread':>9} {'R':>7}")
    for r in rows:
        print(f"{r['case']:13} {r['mesh']:8} a/{r['n']:<4} {str(tuple(r['tip'])):>8} {r['K_I']:+10.2e} "
              f"{r['K_II']:+10.2e} {r['spread']:9.1e} {r['R']:7.3g}")


NOISE = 2e-4  # errors below it need not fall: 3× the references' own change (≤ 6.5e-5 but for edge)
STUDY_FAILURES = {
    "edge": "the strip bends: P1 needs h ≈ W/80 for its bending stiffness (verification.edge); K_I −0.97 %, "
            "−0.37 %, −0.15 % at a/15, a/30, a/60 (uniform), −1.00 %, −0.43 %, −0.21 % (graded)",
    "finite-plate": "graded a/15: K_I −0.303 % at one tip (target 0.3 %); uniform −0.24 %",
}


@pytest.mark.slow
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=STUDY_FAILURES[n]))
                                  if n in STUDY_FAILURES else n for n in verification.SIF_PROBLEMS])
def test_sif_refinement_study(name):
    """K_I errors fall monotonically from a/15 to a/60 on uniform and graded meshes (and
    K_II errors where K_II is at least a tenth of K_I), down to ``NOISE``, to ≤ 0.3 % at
    a/15 and a/30 and ≤ 0.1 % at a/60 (``verification.sif_tolerance``); the spread over
    the radii ≤ 0.1 % from a/30 on; the reference is converged to ≤ 0.05 %."""
    ref = verification.sif_reference(name)
    assert ref["change"] <= 5e-4
    rows = {}
    for r in verification.study(name):
        key = (r["mesh"], tuple(r["tip"]), r["n"])
        rows.setdefault(key, {k: r[k] for k in ("case", "mesh", "n", "tip", "spread", "R")})
        rows[key][r["quantity"].split()[0]] = r["error"]
        assert r["pass"], r["quantity"]
    _table(rows.values())
    for (mesh, tip, n), r in rows.items():
        if n >= 30:
            assert r["spread"] <= SPREAD, (mesh, tip, n)
        coarser = rows.get((mesh, tip, n // 2))
        if coarser is None:
            continue
        modes = ["K_I"] + (["K_II"] if abs(ref["K"][tip][1]) >= 0.1 * abs(ref["K"][tip][0]) else [])
        for mode in modes:
            assert abs(r[mode]) < abs(coarser[mode]) or abs(r[mode]) <= NOISE, (mesh, tip, n, mode)
