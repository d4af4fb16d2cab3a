"""The universal HF tip asymptote (``dolfrac.asymptote``): its three vertices, its
monotonicity in the tip speed and the inverse ``tip_speed``."""

import numpy as np
import pytest

from dolfrac.propagation.asymptote import BETA_M, BETA_MT, TipCondition, tip_speed, universal_aperture

E_P = 30e9 / (1 - 0.2**2)
K_P = np.sqrt(32 / np.pi)


def test_toughness_vertex():
    """V → 0 (or a very tough rock): w = (K'/E')√s."""
    for s in (1e-3, 0.05, 1.0):
        w_k = K_P * 1e6 * np.sqrt(s) / E_P
        assert universal_aperture(s, 0.0, E_P, 1e6, 0.01) == pytest.approx(w_k, rel=1e-14)
        assert universal_aperture(s, 1e-9, E_P, 1e6, 0.01) == pytest.approx(w_k, rel=1e-6)


def test_viscosity_vertex():
    """K_IC → 0, no leak-off: w = β_m (μ'V/E')^⅓ s^⅔, β_m = 2^⅓ 3^⅚ = (18√3)^⅓ ≈ 3.1473
    (Desroches et al. 1994)."""
    assert BETA_M == pytest.approx(3.1473, abs=1e-4)
    for s, V in ((0.05, 4.0), (0.2, 0.1)):
        w_m = BETA_M * (12 * 0.01 * V / E_P) ** (1 / 3) * s ** (2 / 3)
        assert universal_aperture(s, V, E_P, 1e-3, 0.01) == pytest.approx(w_m, rel=1e-6)


def test_leakoff_vertex():
    """Large leak-off, K_IC → 0: w = β̃_m (2C'μ'/E')^¼ V^⅛ s^⅝ with C' = 2C_L."""
    s, V, C_L = 0.05, 4.0, 1e-1
    w_mt = BETA_MT * (2 * 2 * C_L * 12 * 0.01 / E_P) ** 0.25 * V**0.125 * s**0.625
    assert universal_aperture(s, V, E_P, 1e-3, 0.01, C_L) == pytest.approx(w_mt, rel=0.01)


def test_paper_base_case_is_viscosity_dominated_at_the_element_scale():
    """E = 30 GPa, ν = 0.2, K_IC = 1 MPa·m^½, μ = 0.01 Pa·s, a tip at 4 m/s read 5 cm
    behind it: the toughness length ℓ_mk = (K'³/(E'²μ'V))² ≈ 5 mm, and w_a is within
    1 % of the viscosity vertex, 4.7 times the LEFM aperture."""
    s, V = 0.05, 4.0
    w = universal_aperture(s, V, E_P, 1e6, 0.01)
    w_m = BETA_M * (12 * 0.01 * V / E_P) ** (1 / 3) * s ** (2 / 3)
    assert w / w_m == pytest.approx(1.0, abs=0.01)
    assert w / (K_P * 1e6 * np.sqrt(s) / E_P) == pytest.approx(4.67, abs=0.01)


def test_aperture_grows_with_speed_and_tip_speed_inverts_it():
    s = 0.05
    Vs = np.geomspace(1e-4, 1e2, 13)
    for C_L in (0.0, 1e-4):
        ws = [universal_aperture(s, V, E_P, 1e6, 0.01, C_L) for V in Vs]
        assert np.all(np.diff(ws) > 0)
        for V, w in zip(Vs, ws):
            # the round trip holds in w; in V only as far as w − w_k resolves it
            V_back = tip_speed(w, s, E_P, 1e6, 0.01, C_L)
            assert universal_aperture(s, V_back, E_P, 1e6, 0.01, C_L) == pytest.approx(w, rel=1e-9)
            assert V_back == pytest.approx(V, rel=1e-4)
    # at or below the LEFM aperture the tip is stagnant
    w_k = K_P * 1e6 * np.sqrt(s) / E_P
    assert tip_speed(w_k, s, E_P, 1e6, 0.01) == 0.0
    assert tip_speed(0.5 * w_k, s, E_P, 1e6, 0.01) == 0.0


def test_bad_input_names_the_field():
    with pytest.raises(ValueError, match="tip_asymptote"):
        TipCondition("viscous")
    with pytest.raises(ValueError, match="s: must be > 0"):
        universal_aperture(0.0, 1.0, E_P, 1e6, 0.01)
