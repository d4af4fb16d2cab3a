"""Near-tip asymptotes of a fluid-driven fracture and the propagation conditions built
on them.

A hydraulic fracture tip moving at speed V in a Newtonian fluid is a multiscale
object (Garagash & Detournay 2000): the LEFM field w = (K'/E')√s holds only within
the toughness length ℓ_mk = (K'³/(E'²μ'V))² of the tip, the viscosity vertex
w = β_m (μ'V/E')^⅓ s^⅔ beyond it, and the leak-off vertex w ∝ s^⅝ further out where
Carter leak-off matters. On a mesh that cannot resolve ℓ_mk (the paper's base case:
ℓ_mk ≈ 5 mm on 50 mm elements), K_e = K_IC evaluated at the element scale misses the
viscous dissipation and the tip runs ahead. The universal asymptote w_a(s; V)
spans all three regimes; requiring the computed aperture to match it at a distance
s* from the tip is the multiscale propagation condition of Peirce & Detournay
(2008, CMAME 197) and Dontsov & Peirce (2017, CMAME 313).

Here w_a is the zeroth-order closed-form approximation of Dontsov & Peirce (2015,
J. Fluid Mech. 781 R1, Eqs. (3.4)–(3.6)): with K̂ = K'√s/(E'w), Ĉ = 2C'√s/(√V w),
ŝ = μ'V s²/(E'w³),

    ŝ = f(K̂, (3β̃_m⁴/(4β_m³)) Ĉ, β_m³/3),
    f(K, C, c) = [1 − K³ − (3/2)C(1 − K²) + 3C²(1 − K) − 3C³ ln((1 + C)/(K + C))]/(3c)
               = (1/c) ∫_K^1 t³/(t + C) dt,

K' = √(32/π) K_IC, μ' = 12μ, C' = 2C_L. It is exact in the three vertices and within
about 1 % of the numerical solution between them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

BETA_M = 2 ** (1 / 3) * 3 ** (5 / 6)  # viscosity vertex w = β_m (μ'V/E')^⅓ s^⅔
BETA_MT = 4 / (15 ** 0.25 * (2 ** 0.5 - 1) ** 0.25)  # leak-off vertex w = β̃_m (2C'μ'/E')^¼ V^⅛ s^⅝


_GAUSS = np.polynomial.legendre.leggauss(16)


def _f(K, C, c):
    """f(K, C, c) by its integral form: the closed form loses all digits to
    cancellation at large C (the leak-off vertex)."""
    x, wq = _GAUSS
    t = 0.5 * (1 + K) + 0.5 * (1 - K) * x
    return 0.5 * (1 - K) * np.sum(wq * t**3 / (t + C)) / c


def universal_aperture(s: float, V: float, E_p: float, K_IC: float, mu: float, C_L: float = 0.0) -> float:
    """Aperture w_a (m) at distance s (m) behind a tip moving at V (m/s): E' (Pa),
    K_IC (Pa·m^½), viscosity μ (Pa·s), Carter coefficient C_L (m/s^½). V = 0 (or μ = 0)
    gives the LEFM asymptote (K'/E')√s."""
    if s <= 0:
        raise ValueError(f"s: must be > 0 (got {s})")
    K_p, mu_p, C_p = np.sqrt(32 / np.pi) * K_IC, 12.0 * mu, 2.0 * C_L
    w_k = K_p * np.sqrt(s) / E_p
    if V <= 0 or mu_p == 0:
        return float(w_k)
    w_m = BETA_M * (mu_p * V / E_p) ** (1 / 3) * s ** (2 / 3)
    w_mt = BETA_MT * (2 * C_p * mu_p / E_p) ** 0.25 * V**0.125 * s**0.625 if C_p > 0 else 0.0
    c_leak = 3 * BETA_MT**4 / (4 * BETA_M**3)

    def residual(w):
        K = w_k / w
        C = c_leak * 2 * C_p * np.sqrt(s) / (np.sqrt(V) * w)
        return mu_p * V * s**2 / (E_p * w**3) - _f(K, C, BETA_M**3 / 3)

    if w_k == 0:
        lo = 1e-3 * max(w_m, w_mt)
    else:
        lo = w_k * (1 + 1e-12)
    hi = w_k + w_m + w_mt  # each vertex bounds w_a from below; their sum from above
    return float(brentq(residual, lo, hi, xtol=1e-14 * hi, rtol=1e-12))


def tip_speed(w: float, s: float, E_p: float, K_IC: float, mu: float, C_L: float = 0.0) -> float:
    """The tip speed V (m/s) for which the universal asymptote passes through the
    aperture w (m) at distance s (m) behind the tip: the inverse of
    ``universal_aperture`` in V; 0 where w is at or below the LEFM aperture (a
    stagnant tip)."""
    if w <= universal_aperture(s, 0.0, E_p, K_IC, mu, C_L):
        return 0.0
    # the viscosity vertex alone passes through w at V_m: w_a(V_m) ≥ w there
    V_m = E_p * (w / (BETA_M * s ** (2 / 3))) ** 3 / (12.0 * mu)
    return float(brentq(lambda V: universal_aperture(s, V, E_p, K_IC, mu, C_L) - w, 0.0, V_m,
                        xtol=1e-300, rtol=1e-12))


@dataclass(frozen=True)
class TipCondition:
    """When a fluid-driven tip propagates: the ratio returned by ``ratio`` reaches 1.

    ``"lefm"``: K_e/K_IC with K_e from the interaction-integral SIFs (Eq. (17)), the
    paper's condition, right when ℓ_mk is resolved (toughness-dominated, K_m ≳ 4).
    ``"universal"``: w_h(s*)/w_a(s*; V), the computed aperture at s* = ``distance`` ×
    (tip element size) behind the tip over the universal asymptote at the tip's mean
    speed V = (advance)/Δt over the step, right in every regime; and not above
    K_e/K_IC (the tip must be critical in LEFM too). Both read K_I ≤ 0 as a closed
    tip that does not grow. The kink direction is the hoop-stress one of the
    element-scale SIFs in both."""

    kind: str = "lefm"
    distance: float = 2.0

    def __post_init__(self):
        if self.kind not in ("lefm", "universal"):
            raise ValueError(f"propagation.tip_asymptote: must be 'lefm' or 'universal' (got {self.kind!r})")
        if self.distance <= 0:
            raise ValueError(f"tip distance factor: must be > 0 (got {self.distance})")
