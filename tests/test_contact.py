"""Frictional contact on crack faces in runs (``forms.contact``, the driver): natural
fractures from case files, closed HF faces, contact outputs, tips arrested at an NF.

The runs share their compiled forms (the parameters are Constants): the first test
that solves a structure compiles it (about a minute cold), the others reuse it."""

from pathlib import Path

import numpy as np
import pytest

from dolfrac import analytic
from dolfrac.case import load_case, parse_case
from dolfrac.forms.contact import ContactParameters
from dolfrac.propagation import advance as adv
from dolfrac.xfem.geometry import Crack, Geometry

ROOT = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------ no finite elements
def test_contact_parameters_name_the_field():
    with pytest.raises(ValueError, match=r"kT: must be > 0"):
        ContactParameters(1e13, 0.0, 0.3)
    with pytest.raises(ValueError, match=r"phi_f: must be in \[0, π/2\)"):
        ContactParameters(1e13, 1e13, 2.0)
    with pytest.raises(ValueError, match=r"c_f: must be >= 0"):
        ContactParameters(1e13, 1e13, 0.3, -1.0)


def test_coulomb_law_in_numpy():
    """Eq. (11) with cohesion, Eq. (16)'s states: open faces carry nothing, stick below
    τ_c = c_f + tan φ_f σ_N, slip at τ_c in the sense of g_T."""
    p = ContactParameters(1e10, 1e10, np.radians(30.0), 1e5)
    sigma_n = np.array([0.0, 1e6, 1e6, 1e6])
    g_t = np.array([1e-3, 1e-5, -1e-3, 1e-3])
    tau, tau_c = p.tau(sigma_n, g_t)
    assert tau[0] == 0.0  # open (g_T would be 1e7 Pa of trial traction)
    assert tau[1] == pytest.approx(1e5)  # stick: k_T g_T = 1e5 Pa < τ_c
    assert tau_c[2] == pytest.approx(1e5 + np.tan(np.radians(30.0)) * 1e6)
    assert tau[2] == pytest.approx(-tau_c[2]) and tau[3] == pytest.approx(tau_c[3])


def test_recovered_contact_traction_behind_a_closed_tip():
    """``forms.sif.recover_traction``: a linear traction is recovered exactly from the
    facets beyond the tip cell (the spoiled values inside it ignored), a single open
    facet in the contact zone is noise, an open zone ends the fit, an open tip has none."""
    from dolfrac.forms.sif import RECOVERY_BLEND, recover_traction

    h, R = 0.1, 2.0
    r = np.linspace(0.01, 3.0, 300)
    L = np.full(len(r), r[1] - r[0])
    t = np.stack([1e6 + 2e5 * r, -3e5 - 1e4 * r], axis=1)  # at x₁ = −r
    t[r < h] *= 0.3  # the penalty traction spoiled in the tip cell
    closed = np.ones(len(r), bool)
    closed[150] = False  # one open facet at r ≈ 1.5 m
    rho, A, B = recover_traction(r, -r, t, L, closed, h, R)
    assert rho == pytest.approx(RECOVERY_BLEND * h)
    assert A == pytest.approx([1e6, -3e5], rel=1e-9) and B == pytest.approx([-2e5, 1e4], rel=1e-9)
    closed[(r > 0.6) & (r < 0.8)] = False  # an open zone 2h long: the fit stops at it
    t[r > 0.6] = 0.0
    rho, A, B = recover_traction(r, -r, t, L, closed, h, R)
    assert A == pytest.approx([1e6, -3e5], rel=1e-9) and B == pytest.approx([-2e5, 1e4], rel=1e-9)
    closed[(r > h) & (r < 0.25)] = False  # open next to the tip: no recovery
    assert recover_traction(r, -r, t, L, closed, h, R) is None


def test_a_tip_that_reaches_a_natural_fracture_is_arrested():
    """The new segment would cross the NF and nothing decides a crossing: the crack ends
    on the NF (a T-junction), no longer a tip, state "arrested"; short of it the tip
    advances."""
    hf = Crack(np.array([[-1.0, 0.0], [0.0, 0.0]]), tip_start=False, tip_end=True)
    hf.state[0] = "none"
    nf = Crack(np.array([[0.1, -0.5], [0.1, 0.5]]), tip_start=True, tip_end=True, kind="NF")
    geo = Geometry([hf, nf], [])
    obs = adv.Obstacles((-5.0, -5.0, 5.0, 5.0), [], [], natural={1: nf.points})
    tip = [t for t in geo.tips() if t.crack == 0]
    sifs = [{"KI": 1e6, "KII": 0.0}]
    kinks = adv.advance_tips(geo, tip, sifs, np.array([0.2]), obs, [0.05])
    assert kinks == {} and hf.state[1] == "arrested" and not hf.tip_end
    assert len(hf.points) == 3 and np.allclose(hf.points[-1], [0.1, 0.0])
    assert adv.advance(np.zeros(2), np.array([1.0, 0.0]), 0.0, 0.05, obs, 0.01)[1] == "active"  # short of it
    assert adv.segment_polyline_hit(np.zeros(2), np.array([0.2, 0.0]), nf.points) == pytest.approx(0.5)


def test_hf_contact_table_defaults_and_errors():
    case = load_case(ROOT / "demos" / "griffith.toml")
    assert (case.hf_contact.phi_f_deg, case.hf_contact.cf, case.hf_contact.kN) == (30.0, 0.0, None)
    data = case.model_dump(mode="json", exclude_none=True)
    data["hf_contact"] = {"phi_f_deg": 95.0, "kT_GPa_per_m": -1.0}
    from dolfrac.case import CaseError

    with pytest.raises(CaseError) as err:
        parse_case(data)
    assert "hf_contact.phi_f_deg" in str(err.value) and "hf_contact.kT" in str(err.value)


# ------------------------------------------------------------------ runs (FEniCSx)
@pytest.fixture(scope="module")
def friction_run(tmp_path_factory):
    """``dolfrac run demos/frictional_crack.toml`` (the paper's Section 3 frictional crack)."""
    from dolfrac import driver

    out = tmp_path_factory.mktemp("frictional_crack")
    summary = driver.run_case(load_case(ROOT / "demos" / "frictional_crack.toml"), out, progress=False)
    return summary, out


def test_frictional_crack_case_slides_as_the_closed_form(friction_run):
    """The case file gives the verified numbers: the whole NF slips, the slip near the
    centre is the closed form 4(1 − ν²)/E τ_eff √(a² − s²) within 3 % (as `dolfrac
    verify friction`), the faces do not open; the contact CSV and the ParaView field
    are written."""
    from dolfrac import io
    from dolfrac.verification import FRICTIONAL, FRICTION_PHI

    summary, out = friction_run
    assert summary["status"] == "completed" and summary["stop_reason"] == "static solve"
    assert {t["state"] for t in summary["tips"]} == {"natural"}
    lengths = summary["contact"]["crack 0"]
    assert lengths["slip"] > 0.99 * 10.0 and lengths["stick"] == 0.0
    rows = io.read_table(out / "steps" / "contact_0000.csv")
    s = np.array([r["s"] for r in rows]) - FRICTIONAL["a"]
    g_t = np.abs([r["g_T"] for r in rows])
    sn, tau = analytic.resolved_stresses(FRICTIONAL["sigma_y"], FRICTIONAL["theta"])
    ref = analytic.frictional_slip(s, FRICTIONAL["a"], FRICTIONAL["E"], FRICTIONAL["nu"],
                                   analytic.effective_shear(tau, sn, FRICTION_PHI))
    centre = np.abs(s) < 0.4
    assert np.mean(g_t[centre]) == pytest.approx(np.mean(ref[centre]), rel=0.03)
    assert max(r["g_N"] for r in rows) < 1e-3 * g_t.max()  # closed (within the penalty)
    assert (out / "cut_0000.bp").exists()


def test_stick_case_through_the_driver(friction_run, tmp_path):
    """φ_f = 55°: the NF sticks (every facet in contact is stuck), its slip < 1e-3 of
    the sliding case's (as `dolfrac verify stick`)."""
    from dolfrac import driver, io

    case = load_case(ROOT / "demos" / "frictional_crack.toml")
    stuck = case.model_copy(update={"crack": (case.crack[0].model_copy(update={"phi_f_deg": 55.0}),)})
    summary = driver.run_case(stuck, tmp_path, progress=False)
    lengths = summary["contact"]["crack 0"]
    assert lengths["slip"] == 0.0 and lengths["stick"] > 0.99 * 10.0
    slip = sum(abs(r["g_T"]) * r["length"] for r in io.read_table(tmp_path / "steps" / "contact_0000.csv"))
    slide = sum(abs(r["g_T"]) * r["length"] for r in io.read_table(friction_run[1] / "steps" / "contact_0000.csv"))
    assert slip / slide < 1e-3


def _closed_hf_case(phi_deg: float | None) -> dict:
    """A 2 m HF at 45° in a 20 m plate under 10 MPa biaxial-ish compression: it closes;
    with friction (``[hf_contact]``) it slips less than without."""
    case = {"case": {"name": "closed_hf", "kind": "static"},
            "mesh": {"generator": "plate", "params": {"width": 20.0, "height": 20.0, "h": 1.0,
                                                      "refine": [{"segment": [[-0.71, -0.71], [0.71, 0.71]],
                                                                  "h": 0.1, "width": 2.0}]}},
            "material": {"E": 20e9, "nu": 0.2},
            "insitu": {"sigma_H": 10e6, "sigma_h": 4e6, "sigma_H_direction": "y"},
            "bc": [{"boundary": "bottom", "type": "roller_y"}, {"boundary": "left", "type": "roller_x"}],
            "crack": [{"points": [[-0.7071, -0.7071], [0.7071, 0.7071]]}], "output": {"xdmf": False, "figure": False}}
    if phi_deg is not None:
        case["hf_contact"] = {"phi_f_deg": phi_deg}
    return case


def test_closed_hf_faces_carry_contact_and_friction(tmp_path):
    """A shut HF no longer interpenetrates or slides freely: the driver finds the faces
    interpenetrating, solves again with the HF contact law (Newton), and the friction
    lowers K_II towards (τ − tan φ_f σ_n)√(πa): with σ_n = 7, τ = 3 MPa and φ_f = 20°
    by a factor 0.15 (measured: 0.19 on this 0.1 m mesh, K_II of the frictionless
    crack 1.5 % below τ√(πa); |K_I| is 11–17 % of |K_II| there: the contact K_I error
    of the README's "natural fractures")."""
    from dolfrac import driver, io

    K = {}
    for phi in (0.0, 20.0):
        out = tmp_path / f"phi{phi:g}"
        summary = driver.run_case(parse_case(_closed_hf_case(phi)), out, progress=False)
        rows = io.read_table(out / "steps" / "contact_0000.csv")
        assert summary["contact"]["crack 0"]["slip"] > 0.99 * 2.0 and summary["newton_iterations"] >= 2
        assert min(r["g_N"] for r in rows) > -1e-2 * max(abs(r["g_T"]) for r in rows)  # held closed by the penalty
        K[phi] = summary["last_sifs"]
    for a, b in zip(K[0.0], K[20.0]):
        assert abs(a["KII"]) == pytest.approx(3e6 * np.sqrt(np.pi), rel=0.03)
        assert abs(b["KII"]) / abs(a["KII"]) < 0.2


def test_quasi_static_tip_is_arrested_at_a_natural_fracture(tmp_path):
    """An edge HF grows under tension towards an NF across its path: the step whose
    segment reaches the NF decides (extended Renshaw–Pollard: with T0 = 5 MPa the NF,
    open, slips long before the crossing load) to arrest it there, a T-junction, and
    the run stops saying why (with T0 = 0 the remote tension alone would cross it);
    every step wrote its contact CSV (the NF is open: no traction)."""
    from dolfrac import driver, io

    case = {"case": {"name": "arrest", "kind": "propagation"},
            "mesh": {"generator": "plate", "params": {"width": 4.0, "height": 4.0, "h": 0.2,
                                                      "refine": [{"box": [-2.0, -0.6, 0.4, 0.6], "h": 0.05,
                                                                  "width": 0.5}]}},
            "material": {"E": 20e9, "nu": 0.2, "T0": 5e6},
            "traction": [{"boundary": "top", "value": [0.0, 1e6]}],
            "bc": [{"boundary": "bottom", "type": "roller_y"}, {"type": "point_fixed", "point": [0.0, -2.0]}],
            "crack": [{"points": [[-2.0, 0.0], [-0.55, 0.0]]},
                      {"kind": "NF", "points": [[0.0, -0.5], [0.0, 0.5]], "phi_f_deg": 30.0, "kN": 1e13, "kT": 1e13}],
            "propagation": {"increment": 0.2, "max_steps": 6}, "output": {"xdmf": False, "figure": False}}
    summary = driver.run_case(parse_case(case), tmp_path, progress=False)
    assert summary["stop_reason"].startswith("no active tip: 1 arrested (an arrested tip ends on a natural fracture")
    tip = [t for t in summary["tips"] if t["crack"] == 0][0]
    assert tip["state"] == "arrested" and abs(tip["position"][0]) < 1e-12
    assert [d["decision"] for d in summary["junctions"]["decisions"]] == ["arrest"]
    rows = io.read_table(tmp_path / "tips.csv")
    assert [r["decision"] for r in io.read_table(tmp_path / "junctions.csv")] == ["arrest"]
    last = int(rows[-1]["step"])
    assert all((tmp_path / "steps" / f"contact_{k:04d}.csv").exists() for k in range(last + 1))
    assert {r["state"] for r in io.read_table(tmp_path / "steps" / f"contact_{last:04d}.csv")} == {"open"}
