"""Fluid-driven runs through the case-file driver: a KGD case completes with exact
volume balance; an impossible case fails cleanly (step, time, residuals, files)."""

import json
from pathlib import Path

import pytest

import dolfrac  # noqa: F401
from dolfrac import driver, io
from dolfrac.case import parse_case


def _kgd_case(name, **solver):
    return parse_case(_kgd_dict(name, **solver))


def _kgd_dict(name, **solver):
    return {
        "case": {"name": name, "kind": "hydraulic"},
        "mesh": {"generator": "plate", "params": {
            "width": 20.0, "height": 20.0, "h": 0.25,
            "refine": [{"segment": [[-2.0, 0.0], [2.0, 0.0]], "h": 0.04, "width": 1.0}]}},
        "material": {"E_GPa": 30.0, "nu": 0.2, "K_IC_MPa_sqrtm": 2.0},
        "bc": [{"type": "point_fixed", "point": [-10.0, -10.0]},
               {"type": "point_roller_y", "point": [10.0, -10.0]}],
        "crack": [{"points": [[-0.5, 0.0], [0.5, 0.0]]}],
        "fluid": {"mu": 1e-5, "Q_inj": 1e-4, "injection_point": [0.0, 0.0]},
        "propagation": {"increment": 0.1, "max_steps": 2},
        "solver": {"petsc_options": solver},
    }


def test_kgd_case_runs_with_exact_volume_balance(tmp_path):
    s = driver.run_case(_kgd_case("kgd_small"), tmp_path, progress=False)
    assert s["status"] == "completed" and s["steps"] == 2
    assert s["max_volume_balance_error"] < 1e-6
    rows = io.read_table(tmp_path / "pressure.csv")
    assert len(rows) == 3 and {"step", "t", "dt", "p_inj", "w_inj", "balance_error", "dt_outcome"} <= set(rows[0])
    assert s["stop_reason"] == "step limit (2)"
    assert all(t["state"] == "active" for t in s["tips"])
    assert {t["end"] for t in s["tips"]} == {0, 1}
    # each step the critical tip (and any tip within 1 % of K_IC) advanced by 0.1 m
    x = sorted(abs(t["position"][0]) for t in s["tips"])
    assert x[1] == pytest.approx(0.7, abs=1e-3) and x[0] in (pytest.approx(0.5, abs=1e-3),
                                                             pytest.approx(0.6, abs=1e-3),
                                                             pytest.approx(0.7, abs=1e-3))


def test_impossible_case_fails_cleanly(tmp_path):
    """One Newton iteration allowed: every Δt trial fails, the time increment is cut
    and retried (bounded), then the run stops naming the step and time."""
    with pytest.raises(driver.RunError) as err:
        driver.run_case(_kgd_case("kgd_impossible", snes_max_it=1), tmp_path, progress=False)
    msg = str(err.value)
    assert "step 0" in msg and "t = 0 s" in msg and "Newton failures" in msg and str(tmp_path) in msg
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["stop_reason"].startswith("failed: step 0")
    assert "Newton failures" in summary["stop_reason"]


def test_mass_balance_control(tmp_path):
    """``control = "mass-balance"``: after the breakdown step, every tip advances by
    the increment each step and Δt is the time to inject what the advanced crack holds
    at the previous pressure (K_IC unused). The output says which control ran; the
    balance is exact; Δt matches (V(p_n) − V_n)/Q_inj, so the wellbore pressure stays
    at its breakdown value while K_e/K_IC grows past 1 (the toughness control lets it
    fall as the KGD does)."""
    case = _kgd_case("kgd_mb")
    case = case.model_copy(update={"propagation": case.propagation.model_copy(update={"control": "mass-balance",
                                                                                      "max_steps": 3})})
    s = driver.run_case(case, tmp_path, progress=False)
    assert s["status"] == "completed" and s["control"] == "mass-balance"
    assert s["max_volume_balance_error"] < 1e-9
    assert sorted(abs(t["position"][0]) for t in s["tips"]) == pytest.approx([0.8, 0.8], abs=1e-3)
    rows = io.read_table(tmp_path / "pressure.csv")
    assert [r["dt_outcome"] for r in rows] == ["critical"] + ["mass-balance"] * 3
    p0 = rows[0]["p_inj"]
    assert all(r["p_inj"] == pytest.approx(p0, rel=0.01) for r in rows)
    ratios = [r["tip_ratio"] for r in rows]
    assert ratios[0] == pytest.approx(1.0, abs=0.003) and all(b > a for a, b in zip(ratios[1:], ratios[2:]))
    assert ratios[-1] > 1.1


def test_bad_injection_point_names_the_field(tmp_path):
    bad = _kgd_case("kgd_inj")
    bad = bad.model_copy(update={"fluid": bad.fluid.model_copy(update={"injection_point": (0.0, 1.0)})})
    with pytest.raises(driver.RunError, match="fluid.injection_point"):
        driver.run_case(bad, Path(tmp_path) / "b", progress=False)


def _wellbore_case(name):
    """A short HF through a meshed wellbore (r = 0.1 m): the fluid enters the hole."""
    return parse_case({
        "case": {"name": name, "kind": "hydraulic"},
        "mesh": {"generator": "plate_with_hole", "params": {
            "width": 8.0, "height": 8.0, "h": 0.5, "hole_radius": 0.1,
            "refine": [{"segment": [[-1.0, 0.0], [1.0, 0.0]], "h": 0.05, "width": 0.5}]}},
        "material": {"E_GPa": 30.0, "nu": 0.2, "K_IC_MPa_sqrtm": 2.0},
        "insitu": {"sigma_H_MPa": 5.0, "sigma_h_MPa": 4.0},
        "bc": [{"type": "point_fixed", "point": [-4.0, -4.0]},
               {"type": "point_roller_y", "point": [4.0, -4.0]}],
        "crack": [{"points": [[-0.4, 0.0], [0.4, 0.0]]}],
        "fluid": {"mu": 1e-5, "Q_inj": 1e-4},
        "propagation": {"increment": 0.1, "max_steps": 1},
    })


def test_wellbore_nodes_share_one_pressure_dof():
    """The fluid nodes of the crack inside a meshed hole (its wall crossings and the
    injection point at the centre) are one dof: the wellbore pressure."""
    from mpi4py import MPI

    import numpy as np

    from dolfrac import meshing, xfem
    from dolfrac.xfem.geometry import Crack

    c = _wellbore_case("w").mesh.params
    md = meshing.build("plate_with_hole", comm=MPI.COMM_SELF, **c)
    es = xfem.EnrichedSpace(xfem.Background(md.mesh, md.facet_tags), xfem.Geometry([Crack([[-0.4, 0.0], [0.4, 0.0]])]),
                           pressure=True, fluid_points=[(0, np.zeros(2))], holes=md.holes)
    fl = es.fluid
    inside = np.hypot(*fl.node_x(0).T) <= 0.1 * (1 + 1e-6)
    assert inside.sum() == 3  # the two wall crossings and the centre
    assert len(set(fl.dof[0][inside])) == 1
    assert fl.n == len(fl.s[0]) - 2


def test_wellbore_fed_fracture_grows_both_wings(tmp_path):
    """Fluid pumped into the wellbore opens both wings: they grow alike, the
    wellbore pressure exceeds σ_h, and the volume balance is exact."""
    s = driver.run_case(_wellbore_case("wellbore"), tmp_path, progress=False)
    assert s["status"] == "completed" and s["max_volume_balance_error"] < 1e-9
    rows = (tmp_path / "pressure.csv").read_text().splitlines()
    head = rows[0].split(",")
    last = dict(zip(head, rows[-1].split(",")))
    assert float(last["p_inj"]) > 4e6
    tips = [t["position"] for t in s["tips"]]
    assert abs(abs(tips[0][0]) - abs(tips[1][0])) < 0.02 and min(abs(tips[0][0]), abs(tips[1][0])) > 0.45


def test_kgd_k_on_a_coarse_mesh():
    """KGD-K with l0/h = 5 and one-element increments stays within 3 % over 8 steps:
    the tips kink by tiny angles, and the SIF face term must not depend on that
    (it once gave p(0) +25 %, see ``sif.SIFEvaluator.evaluate``)."""
    from dolfrac import analytic, verification

    rows = verification._kgd_run(0.1, 8, 1e-5, 1e-4, 2e6)
    for r in rows:
        ref = analytic.kgd_toughness(r["t"], verification.E, verification.NU, 2e6, 1e-4)
        assert r["p_inj"] == pytest.approx(ref["p0"], rel=0.03)
        assert r["length"] / 2 == pytest.approx(ref["l"], rel=0.03)


def test_local_symmetry_turns_an_overshooting_kink():
    """A kink α = 40° after K_II,prev = −3 that leaves K_II = +1 at the new tip is turned
    to α* = 40°·3/4 = 30° about the segment start (same length); a K_II of the same
    sign, or one below 10 % of K_I, leaves the tip alone."""
    import numpy as np

    from dolfrac import xfem
    from dolfrac.propagation import advance as adv
    from dolfrac.xfem.geometry import Crack

    start, d, L = np.array([0.5, 0.0]), np.array([1.0, 0.0]), 0.2
    a = np.radians(40.0)
    tip_x = start + L * np.array([np.cos(a), np.sin(a)])
    geo = xfem.Geometry([Crack([[-0.5, 0.0], start, tip_x], tip_start=False)])
    obstacles = adv.Obstacles((-5.0, -5.0, 5.0, 5.0), [], [])
    kinks = {(0, -1): adv.Kink(a, -3e6, start, d, L)}
    assert adv.local_symmetry(geo, geo.tips(), [{"KI": 5e6, "KII": 1e6}], kinks, obstacles, [0.05]) == 1
    new = geo.cracks[0].points[-1]
    assert np.degrees(np.arctan2(*(new - start)[::-1])) == pytest.approx(30.0, abs=1e-9)
    assert np.linalg.norm(new - start) == pytest.approx(L, rel=1e-12)
    for KII in (-1e6, 0.4e6):  # same sign; below 10 % of K_I
        assert adv.local_symmetry(geo, geo.tips(), [{"KI": 5e6, "KII": KII}], kinks, obstacles, [0.05]) == 0


def test_moving_start_from_a_wellbore(tmp_path):
    """``start = "moving"``: the HF through the wellbore starts as the M-vertex KGD of
    its length, none of the fluid inside the hole, both tips one increment further;
    the first step solves their advance with an exact volume balance."""
    case = _wellbore_case("wellbore_moving")
    case = case.model_copy(update={
        "fluid": case.fluid.model_copy(update={"mu": 0.01, "Q_inj": 1e-3}),
        "propagation": case.propagation.model_copy(update={"start": "moving", "max_steps": 0 + 1})})
    s = driver.run_case(case, tmp_path, progress=False)
    assert s["status"] == "completed" and s["tip_asymptote"] == "universal"
    assert s["t_start"] > 0 and s["max_volume_balance_error"] < 1e-9
    first = (tmp_path / "tips.csv").read_text().splitlines()[1:3]
    xs = sorted(abs(float(r.split(",")[4])) for r in first)
    assert xs == pytest.approx([0.5, 0.5], abs=1e-9)


def test_is_affine_tells_a_nonlinear_law():
    """The Jacobian of affine terms is assembled once per geometry (``F_faces``);
    ``solver.is_affine`` tells which terms are: Hooke's law yes, a user's cubic law no."""
    import ufl
    from dolfinx import fem, mesh as dmesh
    from mpi4py import MPI

    from dolfrac import solver as slv

    msh = dmesh.create_unit_square(MPI.COMM_SELF, 2, 2)
    V = fem.functionspace(msh, ("Lagrange", 1, (2,)))
    u, v = fem.Function(V), ufl.TestFunction(V)
    eps = ufl.sym(ufl.grad(u))
    c = fem.Constant(msh, 1.0)
    assert slv.is_affine(ufl.inner(c * eps, ufl.grad(v)) * ufl.dx + v[0] * ufl.dx, u)
    assert not slv.is_affine(ufl.inner(ufl.inner(eps, eps) * eps, ufl.grad(v)) * ufl.dx, u)


@pytest.mark.parametrize("control,C_L", [("toughness", 0.0), ("mass-balance", 0.0), ("toughness", 1e-4)])
def test_restart_reproduces_a_hydraulic_run_exactly(tmp_path, control, C_L):
    """A fluid-driven run restarted from a saved step (fluid state, previous solution,
    Δt and counters, with leak-off the exposure times t0(s) of the faces, in
    steps/state_XXXX.json + .npz) writes the rows of the uninterrupted run, to the last
    digit."""
    import shutil

    case = _kgd_case(f"kgd_restart_{control.replace('-', '_')}")
    case = case.model_copy(update={"propagation": case.propagation.model_copy(update={"control": control,
                                                                                      "max_steps": 3}),
                                   "fluid": case.fluid.model_copy(update={"C_L": C_L})})
    out, again = tmp_path / "run", tmp_path / "again"
    s = driver.run_case(case, out, progress=False)
    shutil.copytree(out, again)
    k = 2
    s2 = driver.run_case(case, again, restart=again / "steps" / f"state_{k:04d}.json", progress=False)
    assert s2["stop_reason"] == s["stop_reason"] and s2["tips"] == s["tips"]
    for name in ("tips.csv", "pressure.csv"):
        assert (again / name).read_text() == (out / name).read_text(), name
    if C_L > 0:
        last = io.read_table(out / "pressure.csv")[-1]
        assert last["leaked"] > 1e-3 * last["injected"]  # the restart carried a leak-off history that matters


def test_two_cracks_from_one_wellbore_are_one_fluid_network(tmp_path):
    """Two HFs that start inside one meshed wellbore share its lumped pressure dof: one
    fluid network over both cracks (``FluidNetwork.components``). One injection point on
    crack 0 feeds both; what is injected is stored in the two, to round-off, at every
    step; as crack 0 grows (it is the critical one), the common pressure falls and fluid
    flows back out of crack 1 through the wellbore into crack 0."""
    case = parse_case({
        "case": {"name": "two_from_one_hole", "kind": "hydraulic"},
        "mesh": {"generator": "plate_with_hole", "params": {
            "width": 8.0, "height": 8.0, "h": 0.5, "hole_radius": 0.1,
            "refine": [{"segment": [[0.0, 0.0], [1.0, 0.0]], "h": 0.05, "width": 0.5},
                       {"segment": [[0.0, 0.0], [-0.5, 0.866]], "h": 0.05, "width": 0.5}]}},
        "material": {"E_GPa": 30.0, "nu": 0.2, "K_IC_MPa_sqrtm": 2.0},
        "insitu": {"sigma_H_MPa": 4.0, "sigma_h_MPa": 4.0},
        "bc": [{"type": "point_fixed", "point": [-4.0, -4.0]}, {"type": "point_roller_y", "point": [4.0, -4.0]}],
        "crack": [{"points": [[0.03, 0.0], [0.4, 0.0]]}, {"points": [[-0.015, 0.026], [-0.2, 0.3464]]}],
        "fluid": {"mu": 1e-5, "Q_inj": 1e-4, "injection_point": [0.05, 0.0]},
        "propagation": {"increment": 0.1, "max_steps": 2},
        "output": {"xdmf": False, "figure": False},
    })
    s = driver.run_case(case, tmp_path, progress=False)
    assert s["status"] == "completed" and s["max_volume_balance_error"] < 1e-8
    rows = io.read_table(tmp_path / "pressure.csv")
    for r in rows:
        assert r["stored_0"] + r["stored_1"] == pytest.approx(r["injected"], rel=1e-10)
        assert r["stored_1"] > 0.25 * r["injected"]  # fed through the wellbore only
    assert rows[-1]["stored_0"] > rows[0]["stored_0"] and rows[-1]["stored_1"] < rows[0]["stored_1"]


def test_fluid_enters_a_natural_fracture_that_arrests_the_hf(tmp_path):
    """``[fluid] fill_natural_fractures``: the right tip of a KGD (σH = 2, σh = 1 MPa) is
    arrested by an orthogonal NF (φ_f = 5°: μ < μ_c) in step 0; its pressure then exceeds
    the NF's mean normal stress and the fluid enters the NF: one fluid network over both
    cracks (the pressure dofs joined at the junction), the NF's tips active, the volume
    balance exact, its leak-off counted from the time it filled; a restart from the last
    step writes the same rows."""
    import shutil

    import numpy as np

    case = parse_case({**_kgd_dict("kgd_fill"),
                       "insitu": {"sigma_H": 2e6, "sigma_h": 1e6},
                       "crack": [{"points": [[-0.5, 0.0], [0.5, 0.0]]},
                                 {"kind": "NF", "points": [[0.55, -0.3], [0.55, 0.3]], "phi_f_deg": 5.0,
                                  "kN": 1e13, "kT": 1e13}],
                       "fluid": {"mu": 1e-5, "Q_inj": 1e-4, "injection_point": [0.0, 0.0], "C_L": 1e-5,
                                 "fill_natural_fractures": True},
                       "propagation": {"increment": 0.1, "max_steps": 2},
                       "output": {"xdmf": False, "figure": False}})
    out, again = tmp_path / "run", tmp_path / "again"
    s = driver.run_case(case, out, progress=False)
    assert s["status"] == "completed"
    (d,) = s["junctions"]["decisions"]
    assert (d["step"], d["decision"]) == (0, "arrest")
    (f,) = s["natural_fractures_filled"]
    assert (f["step"], f["nf"], f["hf"]) == (0, 1, 0) and f["p"] > f["sigma_N"] > 0
    states = {(t["crack"], t["end"]): t["state"] for t in s["tips"]}
    assert states[(0, 1)] == "arrested" and states[(1, 0)] == states[(1, 1)] == "active"
    rows = io.read_table(out / "pressure.csv")
    last = rows[-1]
    print(f"\nσH = {d['sigma_H']:.4g}, σh = {d['sigma_h']:.4g} Pa, μ_c = {d['mu_c']:.4f}; filled at t = {f['t']:.4g} s "
          f"(p = {f['p']:.4g} > σ_N = {f['sigma_N']:.4g} Pa); balance ≤ {max(r['balance_error'] for r in rows):.2e}, "
          f"NF stored {last['stored_1']:.4g}, leaked {last['leaked_1']:.4g} m²")
    assert max(r["balance_error"] for r in rows) <= 1e-8
    assert last["stored_1"] > 0 and last["leaked_1"] > 0
    # leak-off from the fill time t_f on (Carter, both faces, the whole NF): not from t = 0
    bound = 4 * 1e-5 * np.sqrt(last["t"] - f["t"]) * 0.6
    assert last["leaked_1"] <= bound * (1 + 1e-9)
    shutil.copytree(out, again)
    driver.run_case(case, again, restart=again / "steps" / "state_0002.json", progress=False)
    for name in ("tips.csv", "pressure.csv"):
        assert (again / name).read_text() == (out / name).read_text(), name
