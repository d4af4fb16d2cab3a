"""Closed-form reference solutions shared by the tests, the verification cases and the demos.

Pure NumPy, vectorised (arguments broadcast), SI units: Pa, m, s, Pa·s, m²/s per unit
thickness, angles in radians. Plane strain unless said, E' = E/(1 − ν²). Sign conventions are
stated per function: the solid-mechanics convention (tension positive) for stress fields that
are compared with computed ones, compression positive for in-situ stress magnitudes σH, σh as
in the paper and ``docs/verification.md``. Equation numbers are the paper's (``docs/model.md``).
"""

import numpy as np
from scipy.special import gamma

__all__ = [
    "plane_strain_modulus",
    "kolosov",
    "griffith_tada",
    "edge_crack",
    "inclined_crack",
    "sneddon_opening",
    "sneddon_volume",
    "sneddon_KI",
    "kirsch_hoop",
    "kirsch_stress",
    "inglis_peak",
    "kgd_viscosity",
    "kgd_toughness",
    "kgd_Km",
    "frictional_slip",
    "resolved_stresses",
    "effective_shear",
    "renshaw_pollard_critical_friction",
]


# --- elasticity -------------------------------------------------------------------------------


def plane_strain_modulus(E, nu):
    """Plane-strain modulus E' = E/(1 − ν²) [Pa]."""
    return np.asarray(E, dtype=float) / (1.0 - np.asarray(nu, dtype=float) ** 2)


def kolosov(nu, plane="strain"):
    """Kolosov constant κ = 3 − 4ν (plane strain) or (3 − ν)/(1 + ν) (plane stress)."""
    nu = np.asarray(nu, dtype=float)
    if plane == "strain":
        return 3.0 - 4.0 * nu
    if plane == "stress":
        return (3.0 - nu) / (1.0 + nu)
    raise ValueError(f"plane must be 'strain' or 'stress', got {plane!r}")


# --- stress intensity factors -----------------------------------------------------------------


def griffith_tada(sigma, a, W):
    """Centre crack 2a in a plate of width W under remote tension σ (Tada's width correction).

    K_I = σ√(πa)·[1 − 0.025(a/b)² + 0.06(a/b)⁴]·√sec(πa/W),  b = W/2   [Pa·m^½]

    Tada, Paris & Irwin, *The Stress Analysis of Cracks Handbook*, 3rd ed. (2000), centre
    crack in a finite-width strip (0.1 % for any a/b).
    a = 1 m, W = 10 m, σ = 1 MPa → 1.8159 MPa·m^½.
    """
    sigma, a, W = (np.asarray(v, dtype=float) for v in (sigma, a, W))
    ab = a / (0.5 * W)
    return (
        sigma
        * np.sqrt(np.pi * a)
        * (1.0 - 0.025 * ab**2 + 0.06 * ab**4)
        * np.sqrt(1.0 / np.cos(np.pi * a / W))
    )


def edge_crack(sigma, a, W):
    """Single edge crack of depth a in a strip of width W under remote tension σ.

    K_I = F(α)·σ√(πa),  F(α) = 1.12 − 0.231α + 10.55α² − 21.72α³ + 30.39α⁴,  α = a/W  [Pa·m^½]

    Brown & Srawley (1966), ASTM STP 410; also in Tada et al. (2000) (0.5 % for α ≤ 0.6).
    F(0.5) = 2.826, so a/W = 0.5, W = 1 m, σ = 1 gives K_I = 3.542.
    """
    sigma, a, W = (np.asarray(v, dtype=float) for v in (sigma, a, W))
    al = a / W
    F = 1.12 - 0.231 * al + 10.55 * al**2 - 21.72 * al**3 + 30.39 * al**4
    return F * sigma * np.sqrt(np.pi * a)


def inclined_crack(sigma, a, beta):
    """Centre crack 2a in an infinite plate, uniaxial remote tension σ.

    β is the angle between the crack and the plane normal to the load (β = 0: pure mode I).
    Returns (K_I, K_II) = σ√(πa)·(cos²β, sin β cos β)  [Pa·m^½] (Tada et al. 2000). Sign: for
    tension along y and the crack rotated counter-clockwise by β from x, both tips have
    K_II > 0 in their tip frame (x₁ outward along the crack, x₂ = x₁ rotated by +90°).
    """
    sigma, a, beta = (np.asarray(v, dtype=float) for v in (sigma, a, beta))
    K0 = sigma * np.sqrt(np.pi * a)
    return K0 * np.cos(beta) ** 2, K0 * np.sin(beta) * np.cos(beta)


# --- pressurised crack (Sneddon) --------------------------------------------------------------


def sneddon_opening(x, p, a, E, nu):
    """Opening of a crack 2a under uniform net pressure p in an infinite plane-strain body.

    w(x) = 4p√(a² − x²)/E' for |x| < a, 0 outside  [m]
    (Sneddon 1946; Sneddon & Lowengrub 1969). w(0) = 1.280 mm for p = 10 MPa, a = 1 m,
    E = 30 GPa, ν = 0.2.
    """
    x, p, a = (np.asarray(v, dtype=float) for v in (x, p, a))
    return 4.0 * p * np.sqrt(np.clip(a**2 - x**2, 0.0, None)) / plane_strain_modulus(E, nu)


def sneddon_volume(p, a, E, nu):
    """Volume (area per unit thickness) of the Sneddon crack V = ∫w dx = 2πpa²/E'  [m²]."""
    p, a = np.asarray(p, dtype=float), np.asarray(a, dtype=float)
    return 2.0 * np.pi * p * a**2 / plane_strain_modulus(E, nu)


def sneddon_KI(p, a):
    """Mode-I SIF of a crack 2a under uniform net pressure p: K_I = p√(πa)  [Pa·m^½]."""
    p, a = np.asarray(p, dtype=float), np.asarray(a, dtype=float)
    return p * np.sqrt(np.pi * a)


# --- cavities (Kirsch, Inglis) ----------------------------------------------------------------


def kirsch_hoop(r, theta, a, sigma_H, sigma_h):
    """Hoop stress around a traction-free circular hole of radius a, Eq. (1) (Kirsch 1898).

    σθ = (σH + σh)/2·(1 + a²/r²) − (σH − σh)/2·(1 + 3a⁴/r⁴)·cos 2θ  [Pa]

    Compression positive: σH (along x, θ = 0) and σh (along y) are compressive magnitudes and
    σθ > 0 is compressive. At the wall: σH[(1 + λ) − 2(1 − λ)cos 2θ], λ = σh/σH. NaN for r < a.
    """
    r, theta, a, sH, sh = (np.asarray(v, dtype=float) for v in (r, theta, a, sigma_H, sigma_h))
    q2, q4 = (a / r) ** 2, (a / r) ** 4
    s = 0.5 * (sH + sh) * (1.0 + q2) - 0.5 * (sH - sh) * (1.0 + 3.0 * q4) * np.cos(2.0 * theta)
    return np.where(r >= a, s, np.nan)


def kirsch_stress(x, y, a, sigma_H, sigma_h):
    """Cartesian stress (σxx, σyy, σxy) around a traction-free hole of radius a at the origin.

    Tension positive (solid-mechanics convention): the far field is σxx = −σH, σyy = −σh with
    σH, σh compressive magnitudes. With P = (σxx∞ + σyy∞)/2, Q = (σxx∞ − σyy∞)/2, ρ = a/r
    (Kirsch 1898; Timoshenko & Goodier, *Theory of Elasticity*, §35):

        σrr = P(1 − ρ²) + Q(1 − 4ρ² + 3ρ⁴)cos 2θ
        σθθ = P(1 + ρ²) − Q(1 + 3ρ⁴)cos 2θ
        σrθ = −Q(1 + 2ρ² − 3ρ⁴)sin 2θ

    rotated to x, y [Pa]; −σθθ is Eq. (1). NaN inside the hole (r < a).
    """
    x, y, a, sH, sh = (np.asarray(v, dtype=float) for v in (x, y, a, sigma_H, sigma_h))
    r = np.hypot(x, y)
    th = np.arctan2(y, x)
    P, Q = -0.5 * (sH + sh), -0.5 * (sH - sh)
    c2, s2 = np.cos(2.0 * th), np.sin(2.0 * th)
    with np.errstate(divide="ignore", invalid="ignore"):  # r = 0 lies inside: NaN below
        q2 = (a / r) ** 2
        q4 = q2**2
        srr = P * (1.0 - q2) + Q * (1.0 - 4.0 * q2 + 3.0 * q4) * c2
        stt = P * (1.0 + q2) - Q * (1.0 + 3.0 * q4) * c2
        srt = -Q * (1.0 + 2.0 * q2 - 3.0 * q4) * s2
    c, s = np.cos(th), np.sin(th)
    sxx = srr * c**2 + stt * s**2 - 2.0 * srt * s * c
    syy = srr * s**2 + stt * c**2 + 2.0 * srt * s * c
    sxy = (srr - stt) * s * c + srt * (c**2 - s**2)
    outside = r >= a
    return tuple(np.where(outside, v, np.nan) for v in (sxx, syy, sxy))


def inglis_peak(S, A, B):
    """Peak hoop stress at an elliptical hole, remote tension S perpendicular to semi-axis A.

    σ_max = S(1 + 2A/B) at the ends of A, B the other semi-axis (Inglis 1913). A = 2B gives
    5S; loading along the long axis, inglis_peak(S, B, A) = 2S; a circle gives 3S (Kirsch).
    """
    S, A, B = (np.asarray(v, dtype=float) for v in (S, A, B))
    return S * (1.0 + 2.0 * A / B)


# --- KGD hydraulic fracture (zero leak-off, no lag) -------------------------------------------


def kgd_viscosity(t, E, nu, mu, Q0):
    """Viscosity-dominated (M-vertex) plane-strain KGD fracture, zero toughness and leak-off.

    Q0 is the TOTAL injection rate into both wings [m²/s], μ' = 12μ, half-length l:

        l      = 0.616 (E'Q0³t⁴/μ')^(1/6)
        w(0)   = 1.134 (μ'Q0³t²/E')^(1/6)
        p_net(0) = 0.545 (μ'E'²/t)^(1/3)

    Prefactors of docs/verification.md (Spence & Sharp 1985; Adachi & Detournay 2002; they
    carry ~1–2 % spread in the literature). Returns dict(l=[m], w0=[m], p0=[Pa]).
    """
    t, mu, Q0 = (np.asarray(v, dtype=float) for v in (t, mu, Q0))
    Ep, mup = plane_strain_modulus(E, nu), 12.0 * mu
    return {
        "l": 0.616 * (Ep * Q0**3 * t**4 / mup) ** (1.0 / 6.0),
        "w0": 1.134 * (mup * Q0**3 * t**2 / Ep) ** (1.0 / 6.0),
        "p0": 0.545 * (mup * Ep**2 / t) ** (1.0 / 3.0),
    }


def kgd_viscosity_opening(x, t, E, nu, mu, Q0):
    """Aperture w(x, t) (m) of the M-vertex KGD at distance x from the injection point,
    to zeroth order w ∝ (1 − ξ²)^⅔, ξ = x/l (Adachi & Detournay 2002), scaled to hold
    the injected volume Q0 t (w(0) is then 3 % below 1.134 of ``kgd_viscosity``)."""
    m = kgd_viscosity(t, E, nu, mu, Q0)
    xi = np.clip(np.abs(np.asarray(x, float)) / m["l"], 0.0, 1.0)
    shape_volume = np.sqrt(np.pi) * gamma(5 / 3) / gamma(13 / 6)  # ∫₋₁¹ (1 − ξ²)^⅔ dξ
    return Q0 * t / (shape_volume * m["l"]) * (1 - xi**2) ** (2 / 3)


def kgd_toughness(t, E, nu, KIC, Q0):
    """Toughness-dominated (K-vertex) plane-strain KGD fracture, zero leak-off.

    Q0 is the TOTAL injection rate into both wings [m²/s], K' = √(32/π)·K_IC:

        l    = 0.9324 (E'Q0t/K')^(2/3)
        w(0) = 0.6828 (K'²Q0t/E'²)^(1/3)
        p_net = 0.1831 (K'⁴/(E'Q0t))^(1/3)   (uniform)

    The opening is the Sneddon ellipse, so πl·w(0)/2 = Q0t and p_net√(πl) = K_IC
    (Garagash 2006; Detournay 2016). Returns dict(l=[m], w0=[m], p0=[Pa]).
    """
    t, KIC, Q0 = (np.asarray(v, dtype=float) for v in (t, KIC, Q0))
    Ep, Kp = plane_strain_modulus(E, nu), np.sqrt(32.0 / np.pi) * KIC
    return {
        "l": 0.9324 * (Ep * Q0 * t / Kp) ** (2.0 / 3.0),
        "w0": 0.6828 * (Kp**2 * Q0 * t / Ep**2) ** (1.0 / 3.0),
        "p0": 0.1831 * (Kp**4 / (Ep * Q0 * t)) ** (1.0 / 3.0),
    }


def kgd_Km(E, nu, KIC, mu, Q0):
    """Dimensionless toughness of the plane-strain KGD fracture (time independent).

    K_m = K'·(1/(E'³μ'Q0))^(1/4),  K' = √(32/π)K_IC,  μ' = 12μ,  Q0 the total rate.
    K_m ≲ 1 viscosity dominated (M-vertex exact at 0), K_m ≳ 4 toughness dominated
    (Detournay 2004, Int. J. Geomech. 4(1)). Paper base case (E = 30 GPa, ν = 0.2,
    K_IC = 1 MPa·m^½, μ = 0.01 Pa·s, Q0 = 0.001 m²/s): K_m = 0.410.
    """
    KIC, mu, Q0 = (np.asarray(v, dtype=float) for v in (KIC, mu, Q0))
    Ep, Kp = plane_strain_modulus(E, nu), np.sqrt(32.0 / np.pi) * KIC
    return Kp * (1.0 / (Ep**3 * 12.0 * mu * Q0)) ** 0.25


# --- frictional crack in compression ----------------------------------------------------------


def frictional_slip(x, a, E, nu, tau_eff):
    """Slip of a closed crack 2a sliding under a uniform effective shear τ_eff (plane strain).

    Δu_t(x) = 4(1 − ν²)/E·τ_eff·√(a² − x²) for |x| < a, 0 outside  [m]
    (the mode-II analogue of Sneddon's opening; e.g. Pollard & Segall 1987). Max slip 1.719 mm
    for a = 5 m, E = 20 GPa, ν = 0.2, τ_eff = 1.791 MPa.
    """
    x, a, tau_eff = (np.asarray(v, dtype=float) for v in (x, a, tau_eff))
    return 4.0 * tau_eff * np.sqrt(np.clip(a**2 - x**2, 0.0, None)) / plane_strain_modulus(E, nu)


def resolved_stresses(sigma_y, angle):
    """Normal and shear stress on a plane at ``angle`` to the x axis under uniaxial σy.

    σy is a compressive magnitude along y. Returns (σn, τ) = σy·(cos²θ, sin θ cos θ)  [Pa],
    σn compression positive, τ positive for 0 < θ < π/2. σy = 5 MPa, θ = 50° → (2.066, 2.462) MPa.
    """
    sigma_y, angle = np.asarray(sigma_y, dtype=float), np.asarray(angle, dtype=float)
    return sigma_y * np.cos(angle) ** 2, sigma_y * np.sin(angle) * np.cos(angle)


def effective_shear(tau, sigma_n, phi_f, c_f=0.0):
    """Shear stress in excess of the Coulomb strength, Eq. (11) with cohesion.

    τ_eff = sign(τ)·max(|τ| − c_f − tan φf·σn, 0)  [Pa],  σn compression positive.
    Zero means stick. τ = 2.462, σn = 2.066 MPa, φf = π/10, c_f = 0 → 1.791 MPa.
    """
    tau, sigma_n, phi_f, c_f = (np.asarray(v, dtype=float) for v in (tau, sigma_n, phi_f, c_f))
    excess = np.abs(tau) - c_f - np.tan(phi_f) * sigma_n
    return np.sign(tau) * np.maximum(excess, 0.0)


def renshaw_pollard_critical_friction(sigma_H, sigma_h, T0):
    """Critical NF friction coefficient for an HF meeting an NF orthogonally.

    The HF crosses iff μ > μc = 1/(3R − 1), R = σH/(T0 + σh), stresses compression positive
    (Renshaw & Pollard 1995, IJRMMS 32(3), whose (0.35 + 0.35/μ)/1.06 is exactly
    (1 + 1/μ)/3). No friction suffices (μc = inf) when 3R ≤ 1. R = 1.5 → μc = 0.286.
    """
    sH, sh, T0 = (np.asarray(v, dtype=float) for v in (sigma_H, sigma_h, T0))
    with np.errstate(divide="ignore", invalid="ignore"):
        d = 3.0 * sH / (T0 + sh) - 1.0
        return np.where(d > 0.0, 1.0 / d, np.inf)
