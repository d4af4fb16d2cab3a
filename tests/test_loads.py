"""Loads from case files: pressure and tractions on meshed holes (plate_with_holes), point
forces ([[load]]) and rigid pins ([[bc]] on a hole's wall), against closed forms.

- Lamé: a hole of radius a under internal pressure p in a large plate: u_r(a) = (1 + ν)
  p a / E and σθ(r) = −σr(r) = p a²/r² (plane strain and plane stress alike).
- Point forces: the reaction of the fixed edge is the force (exactly: the nodal forces
  of the basis at the point sum to it, also through the enriched basis of a cut cell),
  and Betti's reciprocity u_A(F_B)·F_A = u_B(F_A)·F_B holds between a point of a
  standard cell and points of Heaviside- and tip-enriched cells.
- A pin: a point force on the rim of one hole, the other hole's wall fixed: the
  reaction on the pin is the force.
"""

import numpy as np
import pytest

pytest.importorskip("dolfinx")

from dolfrac import driver  # noqa: E402
from dolfrac.case import CaseError, parse_case  # noqa: E402
from dolfrac.models.elastic import stress_at  # noqa: E402
from dolfrac.xfem import evaluate  # noqa: E402

E, NU = 30e9, 0.25


def base(**extra):
    case = {"case": {"name": "loads", "kind": "static"},
            "mesh": {"generator": "plate", "params": {"width": 2.0, "height": 2.0, "h": 0.1}},
            "material": {"E": E, "nu": NU},
            "bc": [{"boundary": "bottom", "type": "fixed"}]}
    case.update(extra)
    return case


def solve(case_dict, loads=None):
    """(setup, state) of a static case; ``loads`` replaces the point forces."""
    setup = driver.build(parse_case(case_dict))
    if loads is not None:
        setup.model.loads.point_forces = tuple(loads)
    return setup, setup.model.solve(setup.geometry)


def internal_forces(state):
    """f_int = Pᵀ r(PU) at the solution (the residual without the point forces)."""
    pb = state.problem
    pb.update_fields(pb.x)
    pb._assemble_r()
    f = pb.P.createVecRight()
    pb.P.multTranspose(pb._r, f)
    return f.array_r.copy()


def reaction(setup, state, comps=(0, 1)):
    """Σ f_int over the standard dofs of the constrained nodes, per component (N/m)."""
    f = internal_forces(state)
    es = state.es
    std = es.columns.indices("u")
    r0 = state.problem.x.getOwnershipRange()[0]
    return np.array([f[std[2 * setup.model.constrained_nodes[k] + k] - r0].sum() for k in comps])


# -- pressure on a meshed hole ---------------------------------------------------------
A, P = 0.1, 1e6


@pytest.fixture(scope="module")
def pressurised_hole():
    case = base(mesh={"generator": "plate_with_holes",
                      "params": {"width": 4.0, "height": 4.0, "h": 0.2,
                                 "holes": [{"center": [0.0, 0.0], "radius": A, "h": 2 * np.pi * A / 128,
                                            "width": 2.0}]}},
                traction=[{"boundary": "hole0", "pressure": P}],
                bc=[{"type": "point_fixed", "point": [-2.0, -2.0]}, {"type": "point_roller_y", "point": [2.0, -2.0]}])
    return solve(case)


def test_lame_wall_displacement(pressurised_hole):
    setup, state = pressurised_hole
    bg = setup.model.bg
    r = np.hypot(*bg.xn.T)
    wall = np.abs(r - A) < 1e-9
    u = state.u_bg.x.array.reshape(-1, 2)[wall]
    u = u - u.mean(axis=0)  # the corner supports translate the plate's centre (its expansion)
    ur = np.einsum("ij,ij->i", u, bg.xn[wall] / r[wall, None])
    exact = (1 + NU) * P * A / E
    assert wall.sum() >= 128
    assert ur.mean() == pytest.approx(exact, rel=0.005)  # measured +0.05 % (7.8k cells)
    assert ur.std() < 0.01 * exact


@pytest.mark.parametrize("angle", [0.0, 45.0, 90.0])
def test_lame_hoop_stress(pressurised_hole, angle):
    setup, state = pressurised_hole
    t = np.radians(angle)
    rr = 1.5 * A
    x = rr * np.array([[np.cos(t), np.sin(t)]])
    s = stress_at(setup.model, state, x)[0]
    n, e = np.array([np.cos(t), np.sin(t)]), np.array([-np.sin(t), np.cos(t)])
    exact = P * (A / rr) ** 2
    assert e @ s @ e == pytest.approx(exact, rel=0.03)  # σθ: measured within 0.8 %
    assert n @ s @ n == pytest.approx(-exact, rel=0.03)  # σr: within 0.8 %


# -- point forces ------------------------------------------------------------------------
CRACK = [[-0.5, 0.3], [0.5, 0.3]]
F = (3e5, -2e5)


@pytest.mark.parametrize("point", [(0.23, -0.41), (0.07, 0.3 + 0.013), (0.52, 0.31)],
                         ids=["standard cell", "heaviside cell", "tip cell"])
def test_point_force_reaction_is_the_force(point):
    setup, state = solve(base(crack=[{"points": CRACK}], load=[{"point": list(point), "force": list(F)}]))
    es = state.es
    if point[0] != 0.23:  # the point is in the cut region, enriched
        assert es.imesh.region.size and any(len(v) for v in es.enriched_nodes().values())
    assert reaction(setup, state) == pytest.approx(-np.array(F), rel=1e-9)


def test_betti_reciprocity_through_the_enriched_basis():
    a = np.array([0.23, -0.41])
    case = base(crack=[{"points": CRACK}], load=[{"point": list(a), "force": [1.0, 0.0]}])
    for b in ((0.07, 0.3 + 0.013), (0.52, 0.31)):  # a Heaviside and a tip-enriched cell
        b = np.array(b)
        fa, fb = np.array([1e5, 2e5]), np.array([-3e5, 1e5])
        _, sa = solve(case, [(tuple(a), tuple(fa))])
        _, sb = solve(case, [(tuple(b), tuple(fb))])
        ub = evaluate.at_points(sa.es, sa.w, sa.u_bg, b[None])[0][0]  # at B under F_A
        ua = evaluate.at_points(sb.es, sb.w, sb.u_bg, a[None])[0][0]  # at A under F_B
        assert ub @ fb == pytest.approx(ua @ fa, rel=1e-8)


def test_pin_reaction_is_the_point_force_on_the_other_hole():
    holes = [{"name": "pin", "center": [0.0, -0.5], "radius": 0.1},
             {"name": "pull", "center": [0.0, 0.5], "radius": 0.1}]
    case = base(mesh={"generator": "plate_with_holes", "params": {"width": 1.0, "height": 2.0, "h": 0.08,
                                                                  "holes": holes}},
                bc=[{"boundary": "pin", "type": "fixed"}],
                load=[{"point": [0.0, 0.6], "force_kN": [0.0, 10.0]}])
    setup, state = solve(case)
    assert set(setup.model.md.boundary_ids) >= {"pin", "pull"}
    assert reaction(setup, state) == pytest.approx([0.0, -1e4], abs=1e-6 * 1e4)


def test_a_load_off_the_mesh_names_its_field():
    setup, _ = solve(base(load=[{"point": [0.0, 0.0], "force": [1.0, 0.0]}]))
    setup.model.loads.point_forces = (((5.0, 5.0), (1.0, 0.0)),)
    with pytest.raises(ValueError, match=r"load\[0\]\.point: \[5\.0, 5\.0\] lies in no solid cell"):
        setup.model.solve(setup.geometry)


# -- case files --------------------------------------------------------------------------
def error_of(case_dict) -> str:
    with pytest.raises(CaseError) as info:
        parse_case(case_dict)
    return str(info.value)


HOLES = {"generator": "plate_with_holes",
         "params": {"width": 2.0, "height": 2.0, "h": 0.2,
                    "holes": [{"center": [0.5, 0.5], "radius": 0.2}, {"center": [-0.5, -0.5], "radius": 0.2,
                                                                       "name": "pin"}]}}


def test_hole_names_and_boundaries():
    case = parse_case(base(mesh=HOLES, bc=[{"boundary": "pin", "type": "fixed"}],
                           traction=[{"boundary": "hole0", "pressure_MPa": 2.0}]))
    assert case.holes() == [("hole0", (0.5, 0.5), 0.2), ("pin", (-0.5, -0.5), 0.2)]
    assert case.traction[0].pressure == 2e6 and case.wellbore() is None
    assert "bc[0].boundary: must be one of 'left', 'right', 'bottom', 'top', 'hole0', 'pin' (got 'hole1')" in \
        error_of(base(mesh=HOLES, bc=[{"boundary": "hole1", "type": "fixed"}]))
    assert "has no wellbore hole (its holes are 'hole0', 'pin')" in \
        error_of(base(mesh=HOLES, bc=[{"boundary": "wellbore", "type": "fixed"}]))


@pytest.mark.parametrize("holes, where, message", [
    ([], "mesh.params.holes", "non-empty array"),
    ([{"center": [0.0, 0.0]}], "mesh.params.holes[0].radius", "required"),
    ([{"center": [0.0, 0.0], "radius": -1.0}], "mesh.params.holes[0].radius", "> 0"),
    ([{"center": [0.0, 0.0], "radius": 0.1, "size": 0.1}], "mesh.params.holes[0]", "unknown key 'size'"),
    ([{"center": [0.0, 0.0], "radius": 0.1, "name": "top"}], "mesh.params.holes[0].name", "a side of the plate"),
    ([{"center": [0.0, 0.0], "radius": 0.1}, {"center": [0.5, 0.0], "radius": 0.1, "name": "hole0"}],
     "mesh.params.holes[1].name", "already names holes[0]"),
    ([{"center": [0.95, 0.0], "radius": 0.1}], "mesh.params.holes[0]", "not strictly inside the domain"),
    ([{"center": [0.0, 0.0], "radius": 0.3}, {"center": [0.5, 0.0], "radius": 0.3}], "mesh.params.holes[1]",
     "overlaps or touches holes[0]"),
])
def test_bad_holes_are_one_line_naming_the_field(holes, where, message):
    mesh = {"generator": "plate_with_holes", "params": {"width": 2.0, "height": 2.0, "h": 0.2, "holes": holes}}
    msg = error_of(base(mesh=mesh))
    line = next(ln for ln in msg.splitlines() if message in ln)
    assert line.strip().startswith(where + ":"), msg


@pytest.mark.parametrize("load, message", [
    ({"point": [0.5, 0.5], "force": [1.0, 0.0]}, "load[0].point: point (0.5, 0.5) lies inside hole 'hole0'"),
    ({"point": [3.0, 0.0], "force": [1.0, 0.0]}, "load[0].point: point (3.0, 0.0) lies outside the domain"),
    ({"point": [0.0, 0.0], "force": [1.0, 0.0]}, "load[0].point: point (0.0, 0.0) lies on crack[0]"),
    ({"point": [0.5, -0.5], "force": [1.0, 0.0]}, "load[0].point: point (0.5, -0.5) lies inside cavity[0]"),
    ({"point": [0.1, 0.1]}, "load[0].force: required"),
    ({"point": [0.1, 0.1], "force": [1.0]}, "load[0].force: must be a force [fx, fy]"),
])
def test_bad_loads_name_the_field(load, message):
    msg = error_of(base(mesh=HOLES, load=[load], crack=[{"points": [[-0.2, 0.0], [0.2, 0.0]]}],
                        cavity=[{"center": [0.5, -0.5], "radius": 0.1}]))
    assert message in msg, msg


def test_traction_needs_a_value_or_a_pressure():
    msg = error_of(base(traction=[{"boundary": "top"}]))
    assert "traction[0]: give either `value` = [tx, ty]" in msg
    msg = error_of(base(traction=[{"boundary": "top", "value": [0, 1], "pressure": 1.0}]))
    assert "traction[0]: give either" in msg


def test_fluid_driven_cases_refuse_point_forces_and_plate_with_holes():
    case = base(mesh=HOLES, load=[{"point": [0.1, 0.1], "force": [1.0, 0.0]}],
                crack=[{"points": [[-0.2, 0.0], [0.2, 0.0]]}], fluid={"mu": 1e-3, "Q_inj": 1e-4,
                                                                    "injection_point": [0.0, 0.0]},
                propagation={"increment": 0.05})
    case["case"]["kind"] = "hydraulic"
    msg = error_of(case)
    assert "mesh.generator: 'plate_with_holes' is for static and propagation cases" in msg
    assert "load: point forces are for static and propagation cases" in msg


def test_hole_keys_match_the_generator():
    generators = pytest.importorskip("meshes.generators")
    from dolfrac import case as case_module

    assert case_module.HOLE_KEYS == generators.HOLE_KEYS
