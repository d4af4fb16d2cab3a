"""Propagation criteria: maximum hoop stress (Eqs. (17)–(18)) and HF–NF crossing.

Pure functions of stress intensity factors and stresses (NumPy, SI units, angles in radians).
Sign convention of the kink angle α: measured in the tip frame (x₁ ahead of the tip, x₂ its
normal rotated by +90°), positive counter-clockwise; a positive K_II gives a negative
(clockwise) kink.
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["kink_angle", "equivalent_sif", "fluid_driven_sif", "critical_load_factor", "CrossingDecision",
           "renshaw_pollard"]


def kink_angle(KI, KII):
    """Propagation direction α of the maximum hoop-stress criterion, Eq. (18) [rad].

        α = 2 arctan( −2(K_II/K_I) / (1 + √(1 + 8(K_II/K_I)²)) )               (18)

    evaluated in the equivalent, division-free forms (s = √(K_I² + 8K_II²))

        α = 2 arctan( −2K_II / (K_I + s) )      for K_I > 0,
        α = 2 arctan( (K_I − s) / (4K_II) )     for K_I ≤ 0, K_II ≠ 0,
        α = 0                                   for K_I ≤ 0, K_II = 0,

    which are identical to Eq. (18) for K_I > 0, continuous through K_I = 0 and free of
    cancellation as K_II → 0. For every K_II ≠ 0 the result is the root of
    K_I sin α + K_II(3 cos α − 1) = 0 that maximises the hoop stress (Erdogan & Sih 1963).
    Pure mode II (K_I = 0, K_II > 0): α = −arccos(1/3) = −70.53°.
    """
    KI, KII = np.broadcast_arrays(np.asarray(KI, dtype=float), np.asarray(KII, dtype=float))
    s = np.sqrt(KI**2 + 8.0 * KII**2)
    pos = KI > 0.0
    num = np.where(pos, -2.0 * KII, KI - s)
    den = np.where(pos, KI + s, 4.0 * KII)
    safe = den != 0.0
    alpha = 2.0 * np.arctan(np.divide(num, den, out=np.zeros_like(s), where=safe))
    return alpha[()] if alpha.ndim == 0 else alpha


def equivalent_sif(KI, KII, alpha=None):
    """Equivalent SIF of the maximum hoop-stress criterion, Eq. (17) [Pa·m^½].

        K_e = cos(α/2)·( K_I cos²(α/2) − (3/2) K_II sin α )                     (17)

    i.e. the hoop stress √(2πr)·σθθ in the direction α, by default the kink angle of Eq. (18)
    (``kink_angle``), where it is maximal. K_e = K_I in pure mode I, K_e = (2/√3)|K_II| in pure
    mode II. The tip advances when K_e ≥ K_IC.
    """
    KI, KII = np.asarray(KI, dtype=float), np.asarray(KII, dtype=float)
    alpha = kink_angle(KI, KII) if alpha is None else np.asarray(alpha, dtype=float)
    c = np.cos(0.5 * alpha)
    return c * (KI * c**2 - 1.5 * KII * np.sin(alpha))


def fluid_driven_sif(KI, KII):
    """K_e of Eq. (17) for a fluid-driven tip, 0 where K_I ≤ 0: a tip whose faces
    are pressed together (under the in-situ stress, before the fluid opens it) does
    not grow as a hydraulic fracture."""
    KI = np.asarray(KI, float)
    return np.where(KI > 0, equivalent_sif(np.maximum(KI, 0.0), KII), 0.0)


def critical_load_factor(Ke: np.ndarray, K_IC: float) -> float:
    """Load factor λ = K_IC / max K_e that brings the critical tip of a linear
    (load-controlled) problem to K_e = K_IC."""
    kmax = float(np.max(Ke)) if len(Ke) else 0.0
    if kmax <= 0.0:
        return np.inf
    return K_IC / kmax


@dataclass(frozen=True)
class CrossingDecision:
    """Outcome of the HF–NF crossing criterion.

    cross:  True if the HF crosses the NF, False if it is arrested (T-junction).
    margin: the NF's smallest shear-strength reserve c_f + μ_f(−σn) − |τ| [Pa] while the HF tip
            field builds up to the crossing load; > 0 exactly when ``cross``.
    reason: one line saying which condition decided.
    """

    cross: bool
    margin: float
    reason: str


def _tip_field(theta):
    """Angular functions f_ij(θ) of the mode-I near-tip stress σ_ij = K_I f_ij(θ)/√(2πr)."""
    c, s = np.cos(0.5 * theta), np.sin(0.5 * theta)
    s3, c3 = np.sin(1.5 * theta), np.cos(1.5 * theta)
    return c * (1.0 - s * s3), c * (1.0 + s * s3), s * c * c3


def renshaw_pollard(sigma_H, sigma_h, beta, mu_f, c_f, T0):
    """Extended Renshaw–Pollard criterion: does an HF cross a frictional NF at angle β?

    Inputs: in-situ principal stresses σH, σh [Pa] (compressive magnitudes; the HF runs along
    σH and opens against σh), angle β between HF and NF [rad] (0 < β < π; β and π − β are
    mirror images), NF friction coefficient μ_f = tan φf, NF cohesion c_f [Pa], rock tensile
    strength T0 [Pa].

    Model (Renshaw & Pollard 1995, IJRMMS 32(3); extended to non-orthogonal angles by Gu &
    Weng 2010, ARMA 10-198, and Gu, Weng, Lund, Mack, Ganguly & Suarez-Rivera 2012, "Hydraulic
    fracture crossing natural fracture at nonorthogonal angles: a criterion and its
    validation", SPE Prod. & Oper. 27(1)). The HF tip sits on the NF. In the HF tip frame
    (x along the HF, tension positive) the stress is the remote field plus the K-dominant
    mode-I field,

        σxx = −σH + A f_xx(θ),  σyy = −σh + A f_yy(θ),  σxy = A f_xy(θ),  A = K_I/√(2πr),
        f_xx, f_yy = cos(θ/2)[1 ∓ sin(θ/2) sin(3θ/2)],  f_xy = sin(θ/2) cos(θ/2) cos(3θ/2),

    evaluated on the two NF branches θ = β and θ = β − π, whose unit tangent and normal are
    t = (cos β, sin β), n = (−sin β, cos β): σn = n·σ·n, τ = t·σ·n.

    1. Crossing load. A fracture re-initiates across the NF, in the HF's own orientation, when
       the stress that opens it, σyy, reaches T0 on the NF. This first happens on the branch
       with the larger f_yy, at the critical radius r_c where A = A_c:
           A_c = (T0 + σh) / max(f_yy(β), f_yy(β − π))       (A_c = 0 if T0 + σh ≤ 0).
    2. No slip before that. The NF slips (and arrests the HF) if on either branch
           |τ| ≥ c_f + μ_f·(−σn)
       for some 0 ≤ A ≤ A_c, i.e. anywhere along the NF beyond r_c at the crossing instant.
       σn and τ are affine in A, so the reserve c_f + μ_f(−σn) − |τ| is concave in A and its
       minimum over [0, A_c] is at A = 0 (remote stress only) or A = A_c: both are checked.
    The HF crosses iff every reserve is > 0; ``margin`` is the smallest reserve.

    Orthogonal case (β = π/2): f_xx = −f_xy = √2/4, f_yy = 3√2/4, so at A_c
    |τ| = (T0 + σh)/3 and −σn = σH − (T0 + σh)/3, and with c_f = 0 the HF crosses iff
    μ_f > 1/(3R − 1), R = σH/(T0 + σh): Renshaw & Pollard's (0.35 + 0.35/μ)/1.06 with its
    rounded coefficients made exact (``analytic.renshaw_pollard_critical_friction``).

    Decision taken here: Gu et al. write condition 1 with the maximum principal stress σ1 of
    this field. With σ1 the orthogonal limit depends on σh and T0 separately, not on R alone,
    and is not R&P's criterion. Condition 1 uses σyy instead, the stress normal to the HF
    plane, which is where R&P's 1.06 = 3√2/4 comes from. This keeps the orthogonal limit exact
    and still gives Gu et al.'s trend that smaller approach angles need more friction or a
    higher stress ratio to cross.
    """
    beta = float(beta) % np.pi
    if beta == 0.0:
        raise ValueError("beta = 0: the HF runs parallel to the NF and never meets it")
    A_c = max(0.0, (T0 + sigma_h) / max(_tip_field(beta)[1], _tip_field(beta - np.pi)[1]))

    t = np.array([np.cos(beta), np.sin(beta)])
    n = np.array([-np.sin(beta), np.cos(beta)])
    checks = []  # (reserve, where), in order of increasing load A
    for A, stage in ((0.0, "under the remote stress"), (A_c, "at the crossing load")):
        for theta in (beta, beta - np.pi):
            fxx, fyy, fxy = _tip_field(theta)
            sig = np.array([[-sigma_H + A * fxx, A * fxy], [A * fxy, -sigma_h + A * fyy]])
            sn, tau = n @ sig @ n, t @ sig @ n
            where = f"{stage} on the NF branch at θ = {np.degrees(theta):.1f}°"
            checks.append((c_f + mu_f * (-sn) - abs(tau), where))

    margin = min(reserve for reserve, _ in checks)
    if margin > 0.0:
        where = min(checks)[1]
        reason = f"cross: σyy reaches T0 before the NF slips (least reserve {where})"
    else:
        where = next(w for reserve, w in checks if reserve <= 0.0)
        reason = f"arrest: the NF slips {where} before σyy reaches T0"
    return CrossingDecision(cross=bool(margin > 0.0), margin=float(margin), reason=reason)
