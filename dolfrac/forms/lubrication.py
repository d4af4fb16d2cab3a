"""Reynolds lubrication in the HF, Eq. (6), in UFL, and the fluid load on the faces.

On the HF facets of the cut mesh, with the aperture w = [[u]]·n, the fluid pressure p
(P1 along the crack, one dof per fluid node) and its tangential derivative ∂p/∂s,
backward Euler over a step Δt, written in volumes (m² per unit thickness):

    ∫_Γ q (w − w_n) dΓ + Δt ∫_Γ k(w) ∂q/∂s ∂p/∂s dΓ + ∫_Γ q ΔL dΓ − q(0) Q_inj Δt = 0,

k(w) = w³/(12μ) (cubic law, ``cubic_law``) and ΔL the Carter leak-off volume per unit
length over the step (Eq. (4), integrated exactly). The old storage ∫ q w_n, the
leak-off and the injection do not depend on the unknowns: they are assembled in numpy
on the fluid nodes (``hydraulic``). The fluid pushes the faces apart with p, and a
penalty k_N·max(−w, 0) keeps them from interpenetrating (a closed HF under in-situ
compression, before it is pressurised); where they touch, Coulomb friction keeps them
from sliding freely (``forms.contact``).

To try another flow law (a power-law fluid, a different aperture law), pass a function
``law(w, mu) -> conductivity`` instead of ``cubic_law``: nothing else changes.
"""

from __future__ import annotations

from collections.abc import Callable

import ufl

from dolfrac.forms.contact import contact_law, penalty as normal_penalty, positive_part, slip
from dolfrac.forms.elasticity import opening
from dolfrac.xfem import fields


def cubic_law(w, mu):
    """Poiseuille conductivity k(w) = w³/(12μ) (m³/(Pa·s)) of Eq. (3) (w ≥ 0 here)."""
    return w**3 / (12.0 * mu)


def tangential_derivative(f, n_plus):
    """∂f/∂s along a crack facet: ∇f('+')·t, t ⟂ n('+'). For P1 f only the facet's
    own vertex values enter, so it is exact for the fluid-node pressure."""
    t = ufl.as_vector([-n_plus[1], n_plus[0]])
    return ufl.dot(ufl.grad(f)("+"), t)


def hydraulic_aperture(w, w_res, w_eps):
    """Aperture (m) seen by the flow law: (max(w, 0)³ + w_r³)^(1/3), max smoothed by
    ``positive_part``. The residual hydraulic aperture w_r of closed fracture walls
    keeps the conductivity positive where the faces touch (tips of a sub-critical
    crack, new crack length not yet reached by the fluid), so that the pressure stays
    defined there; with w_r ≪ w it changes k(w) by (w_r/w)³."""
    return (positive_part(w, w_eps) ** 3 + w_res**3) ** (1.0 / 3.0)


def fluid_terms(es, w, z, dS, dt, mu, penalty, law: Callable = cubic_law, w_res=0.0, w_eps=1e-12,
                stab=0.0, friction: tuple | None = None, smooth=None):
    """Residual terms of the coupled problem on the HF faces: the lubrication of
    Eq. (6) (test: pressure component of z) and the face load of Eq. (5) (test: the
    displacement of z): −∫ (p + k_N max(−w, 0)) [[δu]]·n dΓ; with ``friction`` =
    (k_T, strength), the Coulomb friction of the closed faces, ∫ τ [[δu]]·m dΓ
    (``contact.contact_law``: τ = 0 where the faces are apart, Eqs. (11), (16)). The conductivity is
    ``law`` of the ``hydraulic_aperture`` (residual aperture ``w_res``, m; ``w_eps``,
    m, smooths max(w, 0)). ``stab`` (m³/Pa) adds ∫ stab ∂q/∂s ∂p/∂s, a pressure-Laplacian
    stabilisation (β h³/E′, as for equal-order mixed problems): where the faces are
    closed the pressure is the multiplier of w = w_n and, unstabilised, oscillates from
    node to node (the fluid nodes are as dense as the aperture dofs). It moves no volume
    overall (the hats sum to 1) and is ~β·h³·12μ/(E′Δt w³) of the physical flux where
    the crack is open. ``smooth`` (m, a Constant): the width over which the contact
    ramp max(−w, 0) is rounded (``contact.penalty``; the Newton homotopy of
    ``HydraulicModel``)."""
    n = ufl.FacetNormal(es.cmesh)
    p, q = fields.pressure(es, w), fields.pressure(es, z)
    aperture = opening(fields.jump(es, w), n("+"))
    lub = (q("+") * aperture + (dt * law(hydraulic_aperture(aperture, w_res, w_eps), mu) + stab)
           * tangential_derivative(q, n("+")) * tangential_derivative(p, n("+")))
    load = -(p("+") + normal_penalty(-aperture, penalty, smooth)) * opening(fields.jump(es, z), n("+"))
    if friction is not None:
        _, tau = contact_law(fields.jump(es, w), n("+"), penalty, *friction, smooth=smooth)
        load = load + tau * slip(fields.jump(es, z), n("+"))
    return (lub + load) * dS(es.hf_tags)
