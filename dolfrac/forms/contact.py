"""Frictional contact on closed crack faces (natural fractures), Eq. (10)-(11), in UFL.

On the NF facets of the cut mesh, with the normal gap g_N = [[u]]·n (opening positive,
``elasticity.opening``) and the tangential slip g_T = [[u]]·t, the faces transmit

    σ_N = k_N max(−g_N, 0)                         (penalty normal contact, compression),
    τ   = k_T g_T                    if |k_T g_T| ≤ τ_c   (stick),
    τ   = τ_c sign(g_T)              otherwise            (Coulomb slip),
    τ_c = c_f + tan φ_f σ_N                        (cohesion c_f, friction angle φ_f),

for one load step from the unloaded state (the slip direction is that of the trial
traction k_T g_T). The residual term is ∫ (−σ_N δg_N + τ δg_T) dΓ: the stored energy
of the penalty springs, capped by the Coulomb strength. To try another friction law,
pass ``strength(sigma_N) -> τ_c`` instead of ``coulomb``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem

from dolfrac.forms.elasticity import opening
from dolfrac.xfem import fields, kinds


def coulomb(tan_phi, c_f) -> Callable:
    """Coulomb strength τ_c(σ_N) = c_f + tan φ_f σ_N (Pa), Eq. (11) with cohesion."""
    return lambda sigma_n: c_f + tan_phi * sigma_n


def slip(jump_u, n_plus):
    """Tangential slip g_T = [[u]]·t, t = (−n₂, n₁) of n = −n('+') (m)."""
    return ufl.dot(jump_u, ufl.as_vector([n_plus[1], -n_plus[0]]))


def friction_terms(es, w, z, dS, kN, kT, strength: Callable, tag: int):
    """Residual terms of the face tractions above on the NF faces tagged ``tag`` (test z)."""
    n = ufl.FacetNormal(es.cmesh)("+")
    jw, jz = fields.jump(es, w), fields.jump(es, z)
    gN, gT = opening(jw, n), slip(jw, n)
    sigma_n = kN * ufl.max_value(-gN, 0.0)
    trial = kT * gT
    tau_c = strength(sigma_n)
    tau = ufl.conditional(ufl.le(abs(trial), tau_c), trial, tau_c * ufl.sign(trial))
    return (-sigma_n * opening(jz, n) + tau * slip(jz, n)) * dS(tag)


@dataclass(frozen=True)
class NFParameters:
    """Contact and friction of one natural fracture: penalties k_N, k_T (Pa/m), friction
    angle φ_f (rad), cohesion c_f (Pa)."""

    kN: float
    kT: float
    phi_f: float
    c_f: float = 0.0


def nf_face_terms(params: dict[int, NFParameters]) -> Callable:
    """``face_terms(es, w, z, dS)`` for ``ElasticModel.solve``: ``friction_terms`` on the
    faces of each natural fracture k (crack index → ``NFParameters``), the parameters
    as Constants on each cut mesh."""
    def terms(es, w, z, dS):
        out = []
        for k, p in sorted(params.items()):
            kn, kt, tan_phi, cf = (fem.Constant(es.cmesh, float(v)) for v in (p.kN, p.kT, np.tan(p.phi_f), p.c_f))
            out.append(friction_terms(es, w, z, dS, kn, kt, coulomb(tan_phi, cf), kinds.face_tag(k)))
        return sum(out[1:], out[0])
    return terms
