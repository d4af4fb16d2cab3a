"""What an HF tip does when its next segment reaches a natural fracture: cross it or be
arrested (paper Section 2.4: the extended Renshaw–Pollard criterion, ``criteria.
renshaw_pollard``), with the stresses of the current solution.

Stresses (tension positive, Pa). The criterion takes the stress at the NF as the tip's
own K field (which it adds itself, up to the crossing load) plus a remote stress σ_r.
That remote stress is the constant term σ⁰ of the near-tip expansion of the solution,
σ = K_I f_I/√(2πr) + K_II f_II/√(2πr) + σ⁰ + O(√r), in the tip frame (x₁ along the
crack, x₂ normal to it):

    σ⁰₁₁ = T − p_tip,   σ⁰₂₂ = −p_tip,   σ⁰₁₂ = 0,

T the stress difference of the interaction integral with the point-force auxiliary field
(``forms.sif``: domain form, as accurate as K) and p_tip the pressure on the faces at
the tip (``ElasticModel.face_pressure``: the fluid pressure, or the crack's pressure
load), which the faces impose on σ⁰₂₂ and σ⁰₁₂. For a pressurised crack under the
in-situ stresses σH along it and σh across it, T = σh − σH, so σ_r = (−σH − p_net,
−σh − p_net), p_net = p_tip − σh: the in-situ stress when the net pressure is small, as
in Renshaw & Pollard's setting, and the stress the tip really carries when it is not.
Cavities, other cracks and the outer boundary enter through T. σ_r is that of the
tip, taken for the NF one increment ahead (the criterion puts the tip on the NF); a
point-wise recovered stress at the NF (the first implementation) mixed both sides of
the NF and the K field, and was off by a factor of 4 (``README``).

λ σ⁰ with λ the load factor of the step (1 in a fluid-driven run). In the frame of
the next segment d (x' along d, y' normal to it) σH = −σ_r,x'x', σh = −σ_r,y'y' (the
criterion takes the principal stresses aligned with the HF; the shear σ_r,x'y', zero
unless the segment kinks, is recorded, not used). β is the angle from d to the NF
segment at x. The record also holds the normal and shear stress of σ_r on the NF,
σ_n = n·σ_r·n, τ = t·σ_r·n, those of the recovered stress λσ(x) of the solution at x,
T and p_tip, the NF's friction coefficient μ = tan φ_f against the critical one μ_c
(``critical_friction``).

Placement. Crossing: the HF continues on its own line, its new tip one increment past
the NF (x + Δa d), so the polyline crosses the NF at x (an X-junction: both cracks keep
their Heaviside, the junction function H_NF H_HF is added around x). Arrest: the HF's
new end is x itself, no longer a tip (a T-junction, J of Eq. (7)), state "arrested".
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dolfrac.propagation.criteria import renshaw_pollard

MU_MAX = 100.0  # μ_c above this is reported as inf (the NF slips under any friction)


@dataclass(frozen=True)
class Decision:
    """One crossing decision (a row of junctions.csv). Units: m, Pa, degrees. σ_n, τ: of
    the remote stress σ_r on the NF; σ_n, τ of the solution: of λσ(x) itself; T, p_tip:
    λT and λp_tip of the tip (module docstring)."""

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
    T: float
    p_tip: float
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
           T: float, p_tip: float, load_factor: float, mu: float, c_f: float, T0: float) -> Decision:
    """The decision for ``tip`` (``geometry.Tip``) whose next segment, in the unit
    ``direction``, reaches NF ``nf`` (unit tangent ``nf_dir`` there) at x (m), given the
    tip's T (Pa) and face pressure p_tip (Pa) at load factor 1 and the recovered stress
    ``sigma`` (2×2, Pa) of the solution at x, recorded (module docstring)."""
    T, p_tip = load_factor * float(T), load_factor * float(p_tip)
    sol = load_factor * np.asarray(sigma, float)
    Rt = _rotation(tip.direction)
    sig = Rt.T @ np.diag([T - p_tip, -p_tip]) @ Rt
    R = _rotation(direction)
    s_loc = R @ sig @ R.T
    t = R @ nf_dir
    beta = float(np.arctan2(t[1], t[0]) % np.pi)
    n = np.array([-t[1], t[0]])
    s_sol = R @ sol @ R.T
    sH, sh = -float(s_loc[0, 0]), -float(s_loc[1, 1])
    res = renshaw_pollard(sH, sh, beta, mu, c_f, T0)
    return Decision(step, tip.crack, tip.end, nf, float(x[0]), float(x[1]), float(np.degrees(beta)),
                    float(n @ s_loc @ n), float(t @ s_loc @ n), float(n @ s_sol @ n), float(t @ s_sol @ n), T, p_tip,
                    sH, sh, float(s_loc[0, 1]), float(mu), float(critical_friction(sH, sh, beta, c_f, T0)), float(c_f),
                    float(T0), res.margin, "cross" if res.cross else "arrest", res.reason)
