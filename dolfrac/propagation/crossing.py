"""What an HF tip does when its next segment reaches a natural fracture: cross it or be
arrested (paper Section 2.4: the extended Renshaw–Pollard criterion, ``criteria.
renshaw_pollard``), with the stresses of the current solution at the intersection.

Stresses (tension positive, Pa). The solution's stress σ(x) at the intersection point x
(recovered, ``models.elastic.stress_at``) contains the near field of the approaching tip
itself, at r = |x − x_tip|; the criterion adds that field explicitly (the K-dominant
mode-I field up to the crossing load), so the remote stress it takes is

    σ_r = λ σ(x) − σ_K(x),   σ_K = the leading (Williams) K_I, K_II terms of the tip at x (in
the tip's frame),

λ the load factor of the step (1 in a fluid-driven run), K = λ K of the solution. In the
HF frame (x' along the HF direction d, y' normal to it) σH = −σ_r,x'x', σh = −σ_r,y'y'
(the criterion takes the principal stresses aligned with the HF; the shear σ_r,x'y' is
recorded, not used). β is the angle from d to the NF segment at x. The record also
holds the normal and shear stress of σ_r on the NF, σ_n = n·σ_r·n, τ = t·σ_r·n, the NF's
friction coefficient μ = tan φ_f against the critical one μ_c (``critical_friction``).

Placement. Crossing: the HF continues on its own line, its new tip one increment past
the NF (x + Δa d), so the polyline crosses the NF at x (an X-junction: both cracks keep
their Heaviside, the junction function H_NF H_HF is added around x). Arrest: the HF's
new end is x itself, no longer a tip (a T-junction, J of Eq. (7)), state "arrested".
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dolfrac.propagation.criteria import _tip_field, renshaw_pollard

MU_MAX = 100.0  # μ_c above this is reported as inf (the NF slips under any friction)


@dataclass(frozen=True)
class Decision:
    """One crossing decision (a row of junctions.csv). Units: m, Pa, degrees. σ_n, τ: of
    the remote stress σ_r on the NF; σ_n, τ of the solution: of λσ(x) itself."""

    step: int
    crack: int
    end: int
    nf: int
    x: float
    y: float
    beta_deg: float
    sigma_n: float
    tau: float
    sigma_n_solution: float
    tau_solution: float
    sigma_H: float
    sigma_h: float
    shear_hf: float
    mu: float
    mu_c: float
    c_f: float
    T0: float
    margin: float
    decision: str
    reason: str

    def row(self) -> dict:
        return asdict(self)


def tip_stress(KI: float, KII: float, r: float, theta: float) -> np.ndarray:
    """Leading near-tip stress (2×2, tip frame, Pa) of K_I, K_II (Pa·m^½) at polar
    coordinates r (m), θ (rad) of the tip frame (Williams; mode I as in
    ``criteria._tip_field``)."""
    fxx, fyy, fxy = _tip_field(theta)
    c, s = np.cos(0.5 * theta), np.sin(0.5 * theta)
    c3, s3 = np.cos(1.5 * theta), np.sin(1.5 * theta)
    gxx, gyy, gxy = -s * (2.0 + c * c3), s * c * c3, c * (1.0 - s * s3)
    a = 1.0 / np.sqrt(2.0 * np.pi * r)
    sxx, syy, sxy = a * (KI * fxx + KII * gxx), a * (KI * fyy + KII * gyy), a * (KI * fxy + KII * gxy)
    return np.array([[sxx, sxy], [sxy, syy]])


def critical_friction(sigma_H: float, sigma_h: float, beta: float, c_f: float, T0: float) -> float:
    """The NF friction coefficient μ_c above which the HF crosses (``renshaw_pollard``
    crosses iff μ > μ_c: its reserves grow with μ where the NF is compressed): 0 if it
    crosses without friction, inf if not even with μ = ``MU_MAX``; bisection to 1e-6."""
    def crosses(mu):
        return renshaw_pollard(sigma_H, sigma_h, beta, mu, c_f, T0).cross

    if crosses(0.0):
        return 0.0
    if not crosses(MU_MAX):
        return np.inf
    lo, hi = 0.0, MU_MAX
    while hi - lo > 1e-6 * max(hi, 1e-3):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if crosses(mid) else (mid, hi)
    return hi


def _rotation(d: np.ndarray) -> np.ndarray:
    """Rows: the unit vectors of the frame (x' = d, y' = e_z × d)."""
    return np.array([d, [-d[1], d[0]]])


def decide(step: int, tip, x: np.ndarray, direction: np.ndarray, nf: int, nf_dir: np.ndarray, sigma: np.ndarray,
           KI: float, KII: float, load_factor: float, mu: float, c_f: float, T0: float) -> Decision:
    """The decision for ``tip`` (``geometry.Tip``) whose next segment, in the unit
    ``direction``, reaches NF ``nf`` (unit tangent ``nf_dir`` there) at x (m), given the
    solution's stress ``sigma`` (2×2, Pa) at x and the tip's K_I, K_II at load factor 1
    (see the module docstring for λ and the remote stress)."""
    sig = sol = load_factor * np.asarray(sigma, float)
    r = float(np.linalg.norm(x - tip.position))
    if r > 0.0:
        Rt = _rotation(tip.direction)
        local = Rt @ (x - tip.position)
        sig = sig - Rt.T @ tip_stress(load_factor * KI, load_factor * KII, r, float(np.arctan2(local[1], local[0]))) @ Rt
    R = _rotation(direction)
    s_loc = R @ sig @ R.T
    t = R @ nf_dir
    beta = float(np.arctan2(t[1], t[0]) % np.pi)
    n = np.array([-t[1], t[0]])
    s_sol = R @ sol @ R.T
    sH, sh = -float(s_loc[0, 0]), -float(s_loc[1, 1])
    res = renshaw_pollard(sH, sh, beta, mu, c_f, T0)
    return Decision(step, tip.crack, tip.end, nf, float(x[0]), float(x[1]), float(np.degrees(beta)),
                    float(n @ s_loc @ n), float(t @ s_loc @ n), float(n @ s_sol @ n), float(t @ s_sol @ n), sH, sh, float(s_loc[0, 1]), float(mu),
                    float(critical_friction(sH, sh, beta, c_f, T0)), float(c_f), float(T0), res.margin,
                    "cross" if res.cross else "arrest", res.reason)
