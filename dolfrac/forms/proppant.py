"""Propped fractures (Section 4.2), in UFL: faces held apart by the proppant pack.

When a stage stops pumping, the proppant carried by the fluid (volume concentration c)
settles into a pack of packing density η: the propped width is w_p = w_o·c/η, with w_o
the opening before the pressure drops, per point of the fracture. The fluid then drains,
and the faces close onto the pack: they resist an opening below w_p with the penalty

    σ_N = k_p·max(w_p − w, 0)        (compression on the faces, Pa),

a contact with offset w_p (``pack``). The residual term on the faces of the propped
fracture is −∫ σ_N [[δu]]·n dΓ, the same shape as the fluid load of an open HF. To try
another pack law (a nonlinear pack stiffness, proppant crushing), pass
``law(gap, k_p) -> σ_N`` instead of ``pack``.
"""

from __future__ import annotations

from collections.abc import Callable

import ufl

from dolfrac.forms.elasticity import opening
from dolfrac.xfem import fields


def propped_width(w_o, c: float, eta: float):
    """w_p = w_o·c/η (m): the width the pack keeps (c: proppant volume concentration of
    the fluid, η: packing density)."""
    return w_o * c / eta


def pack(gap, k_p):
    """Penalty pack: σ_N = k_p·max(gap, 0) with gap = w_p − w (Pa; k_p in Pa/m)."""
    return k_p * ufl.max_value(gap, 0.0)


def proppant_terms(es, w, z, dS, tags, k_p, w_p, law: Callable = pack):
    """Residual terms of the pack on the faces ``tags`` (test z): −∫ σ_N(w_p − w) [[δu]]·n dΓ,
    w_p a field on the cut mesh (m; continuous across the faces)."""
    n = ufl.FacetNormal(es.cmesh)("+")
    w_open = opening(fields.jump(es, w), n)
    sigma_n = law(w_p("+") - w_open, k_p)
    return -sigma_n * opening(fields.jump(es, z), n) * dS(tags)
