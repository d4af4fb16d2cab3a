"""Smoke tests of the demo scripts (each writes its figures and data)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

import dolfrac  # noqa: F401

DEMOS = Path(__file__).parents[1] / "demos"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, DEMOS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_constitutive_law_demo(tmp_path):
    """A user-written UFL law (E_y = E/2) runs through the same machinery and opens the
    crack more; Hooke's law gives 2πσa²/E' times the finite-width factor
    2∫₀¹ sec(πs a/W) s ds = 1.0254 (Feddersen's K_I² integrated over the crack length,
    W = 10 m, a = 1 m): measured +1.73 % over the infinite plate (+0.9 % with the tip
    enrichment of 2 tip elements, the default before issue 12)."""
    r = _load("constitutive_law").main(["--out", str(tmp_path)])
    hooke = r["hooke"]
    s = np.linspace(0.0, 1.0, 2001)
    finite_width = 2 * np.trapezoid(s / np.cos(np.pi * s / 10.0), s)
    assert hooke["opening_volume_m2"] == pytest.approx(finite_width * hooke["infinite_plate_reference_m2"], rel=0.015)
    assert hooke["opening_volume_m2"] > hooke["infinite_plate_reference_m2"]  # finite width opens more
    assert 1.3 < r["ratio layered/hooke"] < 2.0
    assert (tmp_path / "summary.json").exists()


def test_panel_demo_smoke(tmp_path):
    s = _load("panel_crack_to_cavity").main(["--out", str(tmp_path), "--max-steps", "1"])
    assert s["status"] == "completed" and s["steps"] == 1
    for f in ("summary.json", "tips.csv", "path.png", "field.png", "displacement.png", "fields.xdmf"):
        assert (tmp_path / f).stat().st_size > 0


def test_base_case_demo_smoke(tmp_path):
    """One step of each Section 4.1 run (one- and two-winged, with and without the
    cavity): the outputs of Figs. 13-14 are written, the volume balance is exact, the
    universal tip asymptote was chosen (K_m = 0.41 two-winged, 0.34 one-winged: the
    two-wing rate is 2 Q_inj), the one-winged HF has one tip and,
    as in Fig. 14, the wellbore pressure is higher with the cavity (its compressive
    stress concentration squeezes the HF line) than without it."""
    s = _load("base_case").main(["--out", str(tmp_path), "--max-steps", "1"])
    assert set(s) == {"one_wing", "two_wing"}
    for variant, runs in s.items():
        for run in ("cavity", "no_cavity"):
            r = runs[run]
            assert r["status"] == "completed" and r["steps"] == 1
            # K_m of the two-wing rate: Q_inj into two wings, 2 Q_inj into one (K_m ∝ Q^(−¼))
            Km = 0.41 * (2.0 ** -0.25 if variant == "one_wing" else 1.0)
            assert r["tip_asymptote"] == "universal" and r["K_m"] == pytest.approx(Km, abs=0.01)
            assert r["max_volume_balance_error"] < 1e-6
            assert len(r["tips"]) == (1 if variant == "one_wing" else 2)
            for f in ("pressure.csv", "tips.csv", "field.png", "fields.xdmf"):
                assert (tmp_path / variant / run / f).stat().st_size > 0
            assert r["p_inj_MPa"]["first"] > 40.0  # above σ_h: the HF is open
        assert runs["cavity"]["p_inj_MPa"]["first"] > runs["no_cavity"]["p_inj_MPa"]["first"] + 2.0
    for f in ("paths.png", "pressure.png", "pressure.csv", "summary.json"):
        assert (tmp_path / f).stat().st_size > 0
    head = (tmp_path / "one_wing" / "no_cavity" / "pressure.csv").read_text().splitlines()[0].split(",")
    assert {"t", "p_inj", "injected", "stored", "leaked"} <= set(head)


def test_frictional_crack_demo(tmp_path):
    """Section 3, Figs. 9-11: the frictional crack slides; on the 100 m plate its slip is
    the infinite-plate closed form (max within 3 %), the paper's 20 m plate lets it slide
    more, the faces stay closed, and at φf = 55° it sticks."""
    s = _load("frictional_crack").main(["--out", str(tmp_path)])
    ref = s["closed_form_max_slip_m"]
    assert s["100 m plate"]["max_slip_m"] == pytest.approx(ref, rel=0.03)
    assert s["20 m plate (paper)"]["max_slip_m"] > 1.05 * ref
    for plate in ("100 m plate", "20 m plate (paper)"):
        assert s[plate]["max_abs_normal_jump_m"] < 1e-3 * ref
    assert s["stick_max_slip_m"] < 1e-3 * ref
    for f in ("slip.png", "slip.csv", "s1.png", "summary.json"):
        assert (tmp_path / f).stat().st_size > 0
