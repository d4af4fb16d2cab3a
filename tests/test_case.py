"""Case files: validation errors name the offending field; units convert to SI exactly."""

import copy
import inspect
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dolfrac.case import (GENERATOR_PARAMS, GENERATORS, MAX_CASE_BYTES, MAX_CRACK_POINTS, CaseError,
                          crossing_cracks, load_case, parse_case, parse_petsc_args, read_state,
                          validate_state, with_petsc_options)

ROOT = Path(__file__).resolve().parents[1]


def griffith():
    """A valid static case (the demo's Griffith plate) as a TOML-like dict."""
    return {
        "case": {"name": "griffith", "kind": "static"},
        "mesh": {"generator": "plate", "params": {"width": 10.0, "height": 30.0, "h": 0.25}},
        "material": {"E": 30e9, "nu": 0.2},
        "traction": [{"boundary": "top", "value": [0.0, 1e6]}],
        "bc": [{"boundary": "bottom", "type": "roller_y"},
               {"type": "point_fixed", "point": [0.0, -15.0]}],
        "crack": [{"points": [[-1.0, 0.0], [1.0, 0.0]]}],
    }


def base_case():
    """A valid hydraulic case on the Section 4.1 mesh (wellbore r = 0.1 m at the origin)."""
    return {
        "case": {"name": "base", "kind": "hydraulic"},
        "mesh": {"generator": "base_case"},
        "material": {"E_GPa": 30, "nu": 0.2, "K_IC_MPa_sqrtm": 1.0},
        "insitu": {"sigma_H_MPa": 50, "sigma_h_MPa": 40},
        "bc": [{"boundary": "left", "type": "roller_x"}, {"boundary": "bottom", "type": "roller_y"}],
        "crack": [{"points": [[-0.25, 0.0], [0.25, 0.0]]}],
        "cavity": [{"center": [1.25, -0.25], "radius": 0.5}],
        "fluid": {"mu": 0.01, "Q_inj": 1e-3, "C_L": 1e-5},
        "propagation": {"increment": 0.15},
    }


def error_of(data) -> str:
    with pytest.raises(CaseError) as info:
        parse_case(data)
    return str(info.value)


def edited(make, edit):
    data = copy.deepcopy(make())
    edit(data)
    return data


# ---------------------------------------------------------------------------- valid cases
def test_griffith_demo_file_is_valid():
    case = load_case(ROOT / "demos" / "griffith.toml")
    assert case.name == "griffith" and case.kind == "static"
    assert case.domain_bounds() == (-5.0, -15.0, 5.0, 15.0)
    assert case.wellbore() is None
    assert case.material.E == 30e9 and case.material.nu == 0.2
    assert case.material.plane == "strain"
    assert case.traction[0].value == (0.0, 1e6)
    assert case.crack[0].points == ((-1.0, 0.0), (1.0, 0.0))


def test_defaults():
    case = parse_case(griffith())
    assert case.material.K_IC == 1e6 and case.material.plane == "strain"
    assert (case.insitu.sigma_H, case.insitu.sigma_h, case.insitu.sigma_H_direction) == (0, 0, "x")
    assert case.crack[0].kind == "HF" and case.crack[0].pressure == 0.0
    assert case.solver.prefix == "dolfrac_" and dict(case.solver.petsc_options) == {}
    assert case.output.xdmf and case.output.figure
    assert case.fluid is None and case.propagation is None and case.cavity == ()


def test_unit_keys_convert_to_si_exactly():
    case = parse_case(base_case())
    assert case.material.E == 30e9
    assert case.material.K_IC == 1e6
    assert case.insitu.sigma_H == 50e6 and case.insitu.sigma_h == 40e6
    data = edited(griffith, lambda d: (d["material"].pop("E"),
                                       d["material"].update(E_GPa=30),
                                       d["traction"][0].pop("value"),
                                       d["traction"][0].update(value_MPa=[0.3, 1.1])))
    case = parse_case(data)
    assert case.material.E == 30e9
    assert case.traction[0].value == (300000.0, 1100000.0)
    nf = {"points": [[-1.0, 1.0], [1.0, 1.0]], "kind": "NF", "phi_f_deg": 18.0,
          "cf_MPa": 0.5, "kN_GPa_per_m": 1e4, "kT_GPa_per_m": 1e4}
    crack = parse_case(edited(griffith, lambda d: d["crack"].append(nf))).crack[1]
    assert (crack.cf, crack.kN, crack.kT) == (0.5e6, 1e13, 1e13)
    hf = {"points": [[-1.0, 1.0], [1.0, 1.0]], "pressure_MPa": 10}
    assert parse_case(edited(griffith, lambda d: d["crack"].append(hf))).crack[1].pressure == 1e7


def test_base_case_geometry_and_injection_point_default():
    case = parse_case(base_case())
    assert case.domain_bounds() == (-5.0, -2.5, 5.0, 2.5)
    assert case.wellbore() == ((0.0, 0.0), 0.1)
    assert case.injection_point() == (0.0, 0.0)
    assert case.propagation.max_steps == 40 and case.propagation.control == "toughness"
    assert case.propagation.dt_tol == 0.003 and case.propagation.tip_asymptote == "auto"


def test_case_is_frozen():
    case = parse_case(griffith())
    with pytest.raises(Exception):
        case.material.E = 1.0


# ------------------------------------------------------------------------------ errors
def test_unknown_key_is_named():
    msg = error_of(edited(griffith, lambda d: d.update(materail={"E": 1.0})))
    assert "unknown key 'materail'" in msg and "did you mean 'material'" in msg
    msg = error_of(edited(griffith, lambda d: d["material"].update(EE=1.0)))
    assert "material: unknown key 'EE'" in msg


def test_unit_in_a_string_is_an_error(tmp_path):
    toml = (ROOT / "demos" / "griffith.toml").read_text().replace("E_GPa = 30.0", 'E = "30 GPa"')
    assert 'E = "30 GPa"' in toml
    path = tmp_path / "string.toml"
    path.write_text(toml)
    with pytest.raises(CaseError) as info:
        load_case(path)
    msg = str(info.value)
    assert "material.E:" in msg and "30 GPa" in msg and "E_GPa" in msg and str(path) in msg


def test_both_si_and_unit_key_is_an_error():
    msg = error_of(edited(griffith, lambda d: d["material"].update(E_GPa=30)))
    assert "material.E_GPa:" in msg and "not both" in msg


def test_negative_modulus():
    msg = error_of(edited(griffith, lambda d: d["material"].update(E=-3e9)))
    assert "material.E: must be > 0 (got -3e9)" in msg


def test_poisson_ratio_one_half():
    msg = error_of(edited(griffith, lambda d: d["material"].update(nu=0.5)))
    assert "material.nu: must be < 0.5 (got 0.5)" in msg


def test_missing_modulus_hints_at_unit_key():
    msg = error_of(edited(griffith, lambda d: d["material"].pop("E")))
    assert "material.E: required" in msg and "E_GPa" in msg


def test_crack_point_outside_the_domain():
    msg = error_of(edited(griffith, lambda d: d["crack"][0].update(
        points=[[-1.0, 0.0], [12.0, 0.0], [3.0, 0.0]])))
    assert ("crack[0].points[1]: point (12.0, 0.0) lies outside the domain "
            "[-5, 5] x [-15, 15]") in msg


def test_edge_crack_end_may_lie_on_or_outside_the_boundary():
    for start in ([-5.0, 0.0], [-7.5, 0.0]):  # on the left edge; 2.5 m outside it
        parse_case(edited(griffith, lambda d: d["crack"][0].update(points=[start, [1.0, 0.0]])))
    msg = error_of(edited(griffith, lambda d: d["crack"][0].update(
        points=[[-11.0, 0.0], [1.0, 0.0]])))  # 6 m outside: more than half the width
    assert "crack[0].points[0]:" in msg and "too far outside" in msg
    msg = error_of(edited(griffith, lambda d: d["crack"][0].update(
        points=[[-6.0, 0.0], [-5.5, 0.0]])))
    assert "crack[0].points:" in msg and "segment 0" in msg


def test_crack_geometry_errors():
    msg = error_of(edited(griffith, lambda d: d["crack"][0].update(points=[[1.0, 0.0]])))
    assert "crack[0].points: a crack needs at least 2 points" in msg
    msg = error_of(edited(griffith, lambda d: d["crack"][0].update(
        points=[[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]])))
    assert "crack[0].points[2]: zero-length segment" in msg
    msg = error_of(edited(griffith, lambda d: d["crack"][0].update(points=[[0.0, 0.0], [1.0]])))
    assert "crack[0].points[1]: must be a point [x, y]" in msg


def test_crack_ends_may_start_inside_the_wellbore_but_not_interior_points():
    ok = edited(base_case, lambda d: d["crack"].__setitem__(0, {"points": [[0.0, 0.0], [0.3, 0.0]]}))
    parse_case(ok)
    bad = edited(base_case, lambda d: d["crack"].__setitem__(
        0, {"points": [[-0.3, 0.0], [0.05, 0.0], [0.3, 0.0]]}))
    msg = error_of(bad)
    assert "crack[0].points[1]:" in msg and "inside the wellbore" in msg


def test_natural_fracture_needs_its_friction_parameters():
    nf = {"points": [[-1.0, 1.0], [1.0, 1.0]], "kind": "NF"}
    msg = error_of(edited(griffith, lambda d: d["crack"].append(nf)))
    for field in ("phi_f_deg", "kN", "kT"):
        assert f"crack[1].{field}: required for kind = 'NF'" in msg
    hf = {"points": [[-1.0, 1.0], [1.0, 1.0]], "kN": 1e13}
    assert "crack[1].kN: only for kind = 'NF'" in error_of(edited(griffith, lambda d: d["crack"].append(hf)))


def test_cavity_overlapping_the_wellbore():
    msg = error_of(edited(base_case, lambda d: d["cavity"].__setitem__(
        0, {"center": [0.5, 0.0], "radius": 0.45})))
    assert "cavity[0]: overlaps the wellbore" in msg
    msg = error_of(edited(base_case, lambda d: d["cavity"].__setitem__(
        0, {"center": [0.5, 0.0], "semi_axes": [0.45, 0.2], "angle_deg": 10.0})))
    assert "cavity[0]: overlaps the wellbore" in msg


def test_cavity_outside_the_domain():
    msg = error_of(edited(base_case, lambda d: d["cavity"].__setitem__(
        0, {"center": [4.8, 0.0], "radius": 0.5})))
    assert "cavity[0]: is not fully inside the domain [-5, 5] x [-2.5, 2.5]" in msg


def test_cavities_must_not_overlap():
    cavities = [{"center": [1.25, -0.25], "radius": 0.5},
                {"center": [2.0, -0.25], "semi_axes": [0.7071, 0.3536]}]
    msg = error_of(edited(base_case, lambda d: d.update(cavity=cavities)))
    assert "cavity[1]: overlaps cavity[0]" in msg
    msg = error_of(edited(base_case, lambda d: d["cavity"].__setitem__(
        0, {"center": [1.25, -0.25], "radius": 0.5, "semi_axes": [0.5, 0.3]})))
    assert "cavity[0]: give either `radius`" in msg


def test_reinitiation_is_for_quasi_static_runs():
    msg = error_of(edited(base_case, lambda d: d["propagation"].update(reinitiate=True)))
    assert "propagation.reinitiate: only for kind = 'propagation' (quasi-static)" in msg
    msg = error_of(edited(base_case, lambda d: d["fluid"].update(fill_natural_fractures="yes")))
    assert "fluid.fill_natural_fractures" in msg


def test_hydraulic_case_needs_fluid_and_propagation():
    msg = error_of(edited(base_case, lambda d: d.pop("fluid")))
    assert "fluid: required for kind = 'hydraulic'" in msg
    msg = error_of(edited(base_case, lambda d: d.pop("propagation")))
    assert "propagation: required for kind = 'hydraulic'" in msg


def test_cross_checks():
    assert "bc: at least one boundary condition" in error_of(edited(griffith, lambda d: d.update(bc=[])))
    msg = error_of(edited(griffith, lambda d: d["bc"][1].pop("point")))
    assert "bc[1].point: required for type = 'point_fixed'" in msg
    msg = error_of(edited(griffith, lambda d: d["traction"][0].update(boundary="wellbore")))
    assert "traction[0].boundary: generator 'plate' has no wellbore" in msg
    msg = error_of(edited(griffith, lambda d: d.update(traction={"boundary": "top", "value": [0, 1]})))
    assert "traction: must be an array of tables: write [[traction]]" in msg


def test_choices_and_types():
    msg = error_of(edited(griffith, lambda d: d["case"].update(kind="fracture")))
    assert "case.kind: must be one of 'static', 'propagation', 'hydraulic' (got 'fracture')" in msg
    msg = error_of(edited(griffith, lambda d: d["mesh"].update(generator="square")))
    assert "mesh.generator: must be one of 'plate'" in msg
    msg = error_of(edited(griffith, lambda d: d["material"].update(nu="0.2")))
    assert "material.nu: must be a number (got '0.2')" in msg
    msg = error_of(edited(griffith, lambda d: d["case"].update(name="a/b")))
    assert "case.name:" in msg


def test_mesh_params():
    msg = error_of(edited(griffith, lambda d: d["mesh"]["params"].update(h=-0.1)))
    assert "mesh.params.h: must be > 0 (got -0.1)" in msg
    msg = error_of(edited(griffith, lambda d: d["mesh"]["params"].pop("width")))
    assert "mesh.params.width: required by generator 'plate'" in msg
    msg = error_of(edited(griffith, lambda d: d["mesh"]["params"].update(hole_radius=0.2)))
    assert "mesh.params.hole_radius: unknown parameter 'hole_radius' for generator 'plate'" in msg
    msg = error_of(edited(griffith, lambda d: d["mesh"]["params"].update(
        refine=[{"segment": [[-1.0, 0.0], [1.0, 0.0]], "h": 0.05}])))
    assert "mesh.params.refine[0].width: required" in msg


def test_solver_options():
    data = edited(griffith, lambda d: d.update(solver={"petsc_options": {
        "snes_rtol": 1e-8, "pc_type": "lu", "snes_monitor": True}}))
    assert dict(parse_case(data).solver.petsc_options)["snes_rtol"] == 1e-8
    msg = error_of(edited(griffith, lambda d: d.update(solver={"petsc_options": {"-ksp_type": "cg"}})))
    assert "solver.petsc_options.-ksp_type:" in msg


def test_invalid_toml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[case\nname = 1\n")
    with pytest.raises(CaseError, match="not valid TOML"):
        load_case(bad)
    with pytest.raises(CaseError, match="no such file"):
        load_case(tmp_path / "missing.toml")


# ------------------------------------------------- consistency with meshes/generators.py
def test_generator_table_matches_the_generators():
    generators = pytest.importorskip("meshes.generators")
    for name in GENERATORS:
        params = inspect.signature(getattr(generators, name)).parameters.values()
        required = tuple(p.name for p in params if p.default is inspect.Parameter.empty)
        optional = tuple(p.name for p in params if p.default is not inspect.Parameter.empty)
        assert GENERATOR_PARAMS[name] == {"required": required, "optional": optional}, name


def test_domain_bounds_match_the_generated_meshes():
    gmsh = pytest.importorskip("gmsh")
    generators = pytest.importorskip("meshes.generators")
    coarse = {
        "plate": {"width": 4.0, "height": 2.0, "h": 1.0, "center": [1.0, -1.0]},
        "plate_with_hole": {"width": 4.0, "height": 2.0, "h": 1.0, "hole_center": [0.5, 0.2],
                            "hole_radius": 0.3},
        "panel": {"h": 1.0},
        "base_case": {"h": 1.0, "h_hole": 0.05, "h_path": 0.5, "h_cavity": 0.5},
        "two_stage": {"h": 20.0, "h_zone": 10.0},
        "frictional_plate": {"h": 5.0},
    }
    owns = not gmsh.isInitialized()
    if owns:
        gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    try:
        for name, params in coarse.items():
            data = edited(griffith, lambda d: d.update(mesh={"generator": name, "params": params},
                                                       crack=[], traction=[],
                                                       bc=[{"boundary": "bottom", "type": "fixed"}]))
            case = parse_case(data)
            info = getattr(generators, name)(**params)
            gmsh.model.remove()
            assert case.domain_bounds() == pytest.approx(info["bounds"]), name
            holes = [((float(c[0]), float(c[1])), float(r)) for c, r in info["holes"]]
            assert ([case.wellbore()] if case.wellbore() else []) == holes, name
    finally:
        if owns:
            gmsh.finalize()


def test_nf_cracks_run_with_their_contact_law():
    """Natural fractures from a case file: the driver gives the model each NF's contact
    law (kN, kT, phi_f_deg, cf) and the HF faces theirs ([hf_contact]); NF tips do not
    grow (state "natural") and stop the HF tips that reach them."""
    from dolfrac import driver

    case = load_case(ROOT / "demos" / "griffith.toml")
    nf = case.crack[0].model_copy(update={"kind": "NF", "phi_f_deg": 18.0, "cf": 1e5, "kN": 1e13, "kT": 2e13})
    setup = driver.build(case.model_copy(update={"crack": (nf,)}))
    law = setup.model.contact.nf[0]
    assert (law.kN, law.kT, law.phi_f, law.c_f) == (1e13, 2e13, pytest.approx(np.pi / 10), 1e5)
    assert setup.model.contact.hf.phi_f == pytest.approx(np.radians(30.0))
    assert setup.geometry.cracks[0].state == ["natural", "natural"]
    assert list(setup.obstacles.natural) == [0]


# ------------------------------------------------------- hostile inputs (one clear error)
def propagation():
    """A valid propagation case: the Griffith plate with a [propagation] table."""
    return edited(griffith, lambda d: (d["case"].update(kind="propagation"),
                                       d.update(propagation={"increment": 0.1, "max_steps": 8})))


def test_case_file_must_be_a_regular_file(tmp_path):
    fifo = tmp_path / "case.fifo"
    os.mkfifo(fifo)  # no writer: opening it for reading would block
    for path in (fifo, Path("/dev/zero"), Path("/dev/null"), tmp_path):
        with pytest.raises(CaseError) as info:
            load_case(path)
        msg = str(info.value)
        assert msg.count("\n") == 0 and str(path) in msg
        assert ("is a directory" if path == tmp_path else "is not a regular file") in msg


def test_case_file_size_is_capped(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * MAX_CASE_BYTES + "\n")
    with pytest.raises(CaseError, match=r"at most 1 MiB is read"):
        load_case(big)


@pytest.mark.parametrize("text, message", [
    ("a = " + "[" * 5000 + "]" * 5000, "nested too deeply"),        # RecursionError in tomllib
    ("a = " + "{b = " * 40 + "1" + "}" * 40, "a.b.b"),               # parsed: too deep for a case
    ("E = " + "9" * 5000, "not valid TOML"),                           # integer string limit
    ("a = \"\xff\"", "not valid UTF-8"),
])
def test_unparsable_or_too_deep_toml(tmp_path, text, message):
    path = tmp_path / "case.toml"
    path.write_bytes(text.encode("latin-1"))
    with pytest.raises(CaseError, match=re.escape(message)):
        load_case(path)


def test_too_deep_or_self_containing_dicts():
    msg = error_of(edited(griffith, lambda d: d["mesh"]["params"].update(
        refine=[{"segment": [[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[0.0]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]}])))
    assert "mesh.params.refine[0].segment" in msg and "nested more than 32" in msg
    loop = griffith()
    loop["mesh"]["params"]["refine"] = [loop]
    assert "nested more than 32" in error_of(loop)


def test_huge_numbers_are_errors_not_overflows():
    msg = error_of(edited(griffith, lambda d: d["material"].update(E=10**400)))
    assert "material.E: must be a number (got an integer of about 400 digits)" in msg
    msg = error_of(edited(griffith, lambda d: d["crack"][0].update(points=[[-(10**400), 0.0], [1.0, 0.0]])))
    assert "crack[0].points[0]: must be finite" in msg
    msg = error_of(edited(griffith, lambda d: d["mesh"]["params"].update(
        refine=[{"box": [0, 0, 10**400, 1], "h": 0.1}])))
    assert "mesh.params.refine[0].box:" in msg


def test_long_strings_are_cut_in_messages():
    msg = error_of(edited(griffith, lambda d: d["case"].update(name="x" * 10**6)))
    assert "case.name:" in msg and "(1000000 characters)" in msg and len(msg) < 500


def test_crack_point_limits():
    many = [[-1.0 + 2.0 * i / 10**5, 0.0] for i in range(10**5)]
    msg = error_of(edited(griffith, lambda d: d["crack"][0].update(points=many)))
    assert f"crack[0].points: a crack may have at most {MAX_CRACK_POINTS} points (got 100000)" in msg
    line = lambda y, n: [[-4.0 + 8.0 * i / n, y] for i in range(n)]  # noqa: E731
    parse_case(edited(griffith, lambda d: d.update(crack=[{"points": line(0.0, 5000)},
                                                         {"points": line(1.0, 5000)}])))
    msg = error_of(edited(griffith, lambda d: d.update(crack=[{"points": line(0.0, 6000)},
                                                             {"points": line(1.0, 6000)}])))
    assert f"crack: the cracks have 12000 points in total; at most {MAX_CRACK_POINTS}" in msg


@pytest.mark.parametrize("second, message", [
    ([[2.0, 0.5], [1.0, 0.0]], "an end of crack[1] meets an end of crack[0] (segment 0 of crack[1] meets segment 0"),
    ([[0.5, 0.0], [2.0, 0.0]], "crack[1].points: meets crack[0] at (0.5, 0.0) at 0.0°: junctions more acute"),  # overlap
    ([[-0.5, -0.1], [0.5, 0.1]], "crack[1].points: meets crack[0] at (0.0, 0.0) at 11.3°: junctions more acute than 15°"),
])
def test_cracks_that_meet_without_a_junction_are_refused(second, message):
    assert message in error_of(edited(griffith, lambda d: d["crack"].append({"points": second})))


@pytest.mark.parametrize("second", [
    [[0.0, -1.0], [0.0, 1.0]],                               # X
    [[0.0, 0.0], [0.0, 1.0]],                                # T: an end on it
    [[1.5, 1.0], [1.5, 0.5], [-0.5, -0.5], [-0.5, -1.0]],    # kinked, crossing it (X)
])
def test_junctions_are_accepted(second):
    case = parse_case(edited(griffith, lambda d: d["crack"].append({"points": second})))
    assert len(crossing_cracks(case)) == 1


def test_cracks_apart_are_accepted():
    for second in ([[0.0, 1e-6], [0.0, 1.0]], [[-1.0, 1e-9], [1.0, 1e-9]], [[1.0 + 1e-9, 0.0], [2.0, 0.0]]):
        assert crossing_cracks(parse_case(edited(griffith, lambda d: d["crack"].append({"points": second})))) == []


def test_crossing_check_is_vectorised():
    x = np.linspace(-4.0, 4.0, 5000)
    a, b = np.c_[x, 0.3 * np.sin(5 * x)], np.c_[x, 0.3 * np.sin(5 * x) + 0.61]
    t0 = time.perf_counter()
    parse_case(edited(griffith, lambda d: d.update(crack=[{"points": a.tolist()}, {"points": b.tolist()}])))
    b[2500, 1] = 0.0  # one point of crack 1 pulled down across crack 0: two X-junctions
    case = parse_case(edited(griffith, lambda d: d.update(crack=[{"points": a.tolist()}, {"points": b.tolist()}])))
    assert [c[:3] for c in crossing_cracks(case)] == [(0, 1, 2499)]
    assert time.perf_counter() - t0 < 5.0


def test_mesh_cell_count_guard():
    msg = error_of(edited(griffith, lambda d: d["mesh"]["params"].update(h=1e-4)))
    assert "mesh: the mesh would have about 6.9e10 cells" in msg
    assert "more than max_cells = 2000000" in msg and "`max_cells = N` in [mesh]" in msg
    big = edited(griffith, lambda d: d["mesh"]["params"].update(h=0.005))  # ~1.4e7 cells
    assert "mesh: the mesh would have about 2.8e7 cells" in error_of(big)
    big["mesh"]["max_cells"] = 30_000_000
    assert parse_case(big).mesh.max_cells == 30_000_000
    for bad, expected in ((0, "must be > 0 (got 0)"), (-5, "must be > 0"), (1.5, "must be an integer"),
                          ("many", "must be an integer")):
        msg = error_of(edited(griffith, lambda d: d["mesh"].update(max_cells=bad)))
        assert f"mesh.max_cells: {expected}" in msg
    msg = error_of(edited(base_case, lambda d: d["mesh"].update(params={"h_path": 1e-5})))
    assert "mesh: the mesh would have about" in msg


@pytest.mark.parametrize("option, value, problem", [
    ("ksp_view", ":../elsewhere.txt", "writes to the file '../elsewhere.txt'"),
    ("ksp_view", "ascii:/tmp/out.txt", "writes to the file '/tmp/out.txt'"),
    ("snes_monitor", "ascii:monitor.txt", "writes to the file 'monitor.txt'"),
    ("log_view", ":log.txt", "writes to the file 'log.txt'"),
    ("ksp_converged_reason", ":reason.txt", "writes to the file 'reason.txt'"),
    ("ksp_view_mat", "binary", "'binary' is not the terminal or a draw window"),
    ("mat_view", "ascii,hdf5:m.h5", "writes to the file 'm.h5'"),
    ("ksp_monitor", False, "false does not turn a PETSc viewer off"),
    ("ksp_monitor", 2, "'2' is not the terminal"),
    ("options_file", "opts.txt", "names a file or folder"),
])
def test_petsc_viewer_options_may_not_write_files(option, value, problem):
    msg = error_of(edited(griffith, lambda d: d.update(solver={"petsc_options": {option: value}})))
    line = next(line for line in msg.splitlines() if f"solver.petsc_options.{option}: " in line)
    assert problem in line and "dolfrac writes files only into the output folder" in line


def test_petsc_viewer_options_to_the_terminal_are_allowed():
    options = {"ksp_monitor": True, "snes_monitor": "", "ksp_view": "::ascii_info_detail",
               "snes_converged_reason": "ascii", "ksp_view_pre": "ascii:stdout", "log_view": True,
               "mat_view": "draw", "snes_rtol": 1e-9, "pc_type": "lu", "ksp_error_if_not_converged": True}
    case = parse_case(edited(griffith, lambda d: d.update(solver={"petsc_options": options})))
    got = dict(case.solver.petsc_options)
    # a bare viewer option prints to the terminal; PETSc would read `true` as a viewer type
    assert got["ksp_monitor"] == "" and got["log_view"] == ""
    assert got["ksp_error_if_not_converged"] is True and got["snes_rtol"] == 1e-9
    # the rule applies to the full option name: prefix "log_" + "view" is -log_view
    msg = error_of(edited(griffith, lambda d: d.update(solver={"prefix": "log_",
                                                               "petsc_options": {"view": ":x.txt"}})))
    assert "solver.petsc_options.view: ':x.txt' writes to the file 'x.txt'" in msg


def test_petsc_options_from_the_command_line():
    assert parse_petsc_args(["-ksp_monitor", "-snes_rtol", "1e-9", "-snes_atol", "-1e-3", "-pc_type", "lu"]) \
        == {"ksp_monitor": "", "snes_rtol": "1e-9", "snes_atol": "-1e-3", "pc_type": "lu"}
    for tokens, bad in ((["snes_rtol", "1"], "'snes_rtol'"), (["--ksp_monitor"], "'--ksp_monitor'"),
                        (["-ksp.type", "cg"], "'-ksp.type'")):
        with pytest.raises(CaseError, match=f"expected a PETSc option -name, got {re.escape(bad)}"):
            parse_petsc_args(tokens)
    base = parse_case(edited(griffith, lambda d: d.update(solver={"petsc_options": {
        "snes_rtol": 1e-8, "pc_type": "lu"}})))
    case = with_petsc_options(base, {"snes_rtol": "1e-9", "ksp_monitor": ""})
    assert dict(case.solver.petsc_options) == {"snes_rtol": "1e-9", "pc_type": "lu", "ksp_monitor": ""}
    assert dict(base.solver.petsc_options)["snes_rtol"] == 1e-8  # frozen: a new case
    assert case.solver.prefix == base.solver.prefix and case.material == base.material
    with pytest.raises(CaseError) as info:
        with_petsc_options(base, {"ksp_view": "binary:a.bin"})
    assert info.value.issues[0][0] == "-ksp_view" and "writes to the file 'a.bin'" in info.value.issues[0][1]


# ----------------------------------------------------------------------- restart states
def state_of(case, step=3):
    """A restart state as the run loop writes it (``driver.loop.Recorder.save_state``), for
    ``case``'s cracks grown a bit."""
    return {"step": step, "kind": case.kind, "strategy": {}, "kinks": [], "kink_corrections": 0,
            "cracks": [{"points": [list(p) for p in c.points] + [[c.points[-1][0] + 0.1, c.points[-1][1]]],
                        "tip_start": True, "tip_end": True, "kind": c.kind, "state": ["active", "active"]}
                       for c in case.crack],
            "penetrated": []}


def state_error(case, data) -> str:
    with pytest.raises(CaseError) as info:
        validate_state(case, data)
    return str(info.value)


def test_valid_state_and_extra_keys():
    case = parse_case(propagation())
    validate_state(case, state_of(case))
    validate_state(case, state_of(case) | {"time": 1.5, "fluid": {"p": [1.0]}})  # the core may add fields


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.pop("penetrated"), "penetrated: required (a restart state has step, kind, cracks, penetrated, strategy, kinks, "
                                   "kink_corrections)"),
    (lambda s: s.pop("step"), "step: required"),
    (lambda s: s["cracks"][0].pop("state"), "cracks[0].state: required"),
    (lambda s: s.update(step=9), "step: must be an integer from 0 to propagation.max_steps = 8 (got 9)"),
    (lambda s: s.update(step=True), "step: must be an integer"),
    (lambda s: s.update(cracks=[]), "cracks: must be an array of 1 cracks"),
    (lambda s: s["cracks"][0]["points"].__setitem__(1, [float("nan"), 0.0]), "cracks[0].points[1]: must be finite"),
    (lambda s: s["cracks"][0]["points"].__setitem__(1, [9.0, 0.0]),
     "cracks[0].points[1]: point (9.0, 0.0) lies outside the domain [-5, 5] x [-15, 15]"),
    (lambda s: s["cracks"][0]["points"].__setitem__(-1, [-20.0, 0.0]), "cracks[0].points[2]: end point"),
    (lambda s: s["cracks"][0].update(points=[[0.0, 0.0]]), "cracks[0].points: a crack needs at least 2 points"),
    (lambda s: s["cracks"][0].update(kind="NF"), "cracks[0].kind: must be 'HF'"),
    (lambda s: s["cracks"][0].update(tip_end="yes"), "cracks[0].tip_end: must be true or false"),
    (lambda s: s["cracks"][0].update(state=["active", "gone"]), "cracks[0].state: must be two of"),
    (lambda s: s.update(penetrated=[[0, 1, 0]]), "penetrated[0]: must be [crack index, end 0 or -1, cavity index]"),
])
def test_invalid_states(edit, message):
    case = parse_case(propagation())
    data = state_of(case)
    edit(data)
    assert message in state_error(case, data)


def test_a_static_case_cannot_restart():
    case = parse_case(griffith())
    assert "a static case has no steps to restart from" in state_error(case, state_of(case))


def test_read_state(tmp_path):
    path = tmp_path / "state.json"
    path.write_text(json.dumps({"step": 0}))
    assert read_state(path) == {"step": 0}
    for text, message in (("not json", "not valid JSON"), ("[1, 2]", "must be a JSON object"),
                          ("[" * 100000 + "]" * 100000, "nested too deeply")):
        path.write_text(text)
        with pytest.raises(CaseError, match=message):
            read_state(path)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(CaseError, match="is not a regular file"):
        read_state(fifo)
    with pytest.raises(CaseError, match="no such file"):
        read_state(tmp_path / "missing.json")


def test_case_validation_imports_no_solver_stack():
    code = ("import sys\n"
            "from dolfrac.case import load_case\n"
            f"load_case({str(ROOT / 'demos' / 'griffith.toml')!r})\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dolfinx', 'gmsh', 'ufl', 'ffcx')))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
