"""The UFL of Eq. (7) on the cut-mesh field space W of an ``EnrichedSpace``.

A W-function (or argument) holds, per cut-mesh vertex, the values of the P1 fields:
field 0 the standard displacement, then one 2-vector per (kind, slot, function l),
and the scaled fluid pressure last. In the sub-cells the displacement is
u = u_std + Σ_e F_e a_e with F_e the enrichment functions at the quadrature points
(``G``); on crack facets each kind's ``facet_functions`` give the traces. ε(u), σ(u)
and all derivatives then come from UFL.
"""

from __future__ import annotations

import ufl


def split(es, w):
    """Fields of a W-function or argument: list of 2-vectors."""
    return [ufl.as_vector([w[2 * f], w[2 * f + 1]]) for f in range(es.n_fields)]


def pressure(es, w):
    """The fluid pressure (Pa) of a W-function or argument: S·w_p, the unknown w_p
    being p/S. With S ≈ E' the pressure unknowns are commensurate with the
    displacements (m) and, since the test function is scaled alike, the fluid
    rows of the residual with the force rows: the SNES norms, the step test
    Eq. (14) and the line search then weigh both physics (unscaled, ‖U‖ would be
    the pressure in Pa alone)."""
    return es.p_scale * w[2 * es.n_fields]


def cell_integrals(es):
    """(tag, quadrature degree, G) of each group of cut-mesh cells: integrate a
    cut-mesh cell term as Σ term(G)·dx(tag, degree=degree). G is None on the cells
    without enrichment (``kinds.CUT_STD``): there u = u_std, and the kernel is that of
    plain P1 elasticity."""
    return [(tag, deg, es.G.get(tag)) for tag, deg in es.quadrature.items()]


def displacement(es, w, G):
    """UFL displacement of Eq. (7) in the cut-mesh cells (G: ``cell_integrals``;
    None: no enrichment, u = u_std)."""
    fields = split(es, w)
    u = fields[0]
    for e, a in enumerate(fields[1:] if G is not None else ()):
        u = u + G[3 * e] * a
    return u


def displacement_gradient(es, w, G):
    """∇u of Eq. (7) in the cut-mesh cells: ∇u_std + Σ_e (F_e ∇a_e + a_e ⊗ ∇F_e)
    (G None: ∇u_std)."""
    fields = split(es, w)
    g = ufl.grad(fields[0])
    for e, a in enumerate(fields[1:] if G is not None else ()):
        dF = ufl.as_vector([G[3 * e + 1], G[3 * e + 2]])
        g = g + G[3 * e] * ufl.grad(a) + ufl.outer(a, dF)
    return g


def facet_displacement(es, w, side: str | None, boundary: bool = False):
    """Displacement on one side ('+'/'-') of a crack facet, or (``boundary``,
    side None) on an exterior facet, where only kinds with ``on_boundary`` count.
    The expression is built unrestricted and restricted as a whole, so that
    ``ufl.grad`` can be taken of ``facet_displacement(w, None)``."""
    fields = split(es, w)
    x = ufl.SpatialCoordinate(es.cmesh)
    cd = es.cell_data
    u = fields[0]
    for s in es.slots:
        if boundary and not s.kind.on_boundary:
            continue
        cds = [cd[s.data_offset + i] for i in range(s.kind.n_data)]
        for F, fld in zip(s.kind.facet_functions(cds, x), s.fields):
            if not (isinstance(F, int) and F == 0):
                u = u + F * fields[fld]
    return u(side) if side else u


def jump(es, w):
    """u('+') − u('-') on crack facets."""
    return facet_displacement(es, w, "+") - facet_displacement(es, w, "-")
