"""Linear elasticity in UFL: constitutive law, in-situ tractions, crack-face pressure.

Quasi-static equilibrium, Eq. (2), in weak form, Eq. (5) (total stress, tension
positive):

    ∫_Ω σ(ε(u)) : ε(δu) dΩ − ∫_Γt t·δu dΓ − ∫_ΓHF p w(δu) dΓ − Σ_j F_j·δu(x_j) = 0,

with w(δu) = [[δu]]·n the opening of the crack faces. The outer boundaries carry the
in-situ traction t = σ0·n (σ0 = −diag(σH, σh) in the frame of the in-situ stresses)
and/or given tractions; any boundary (a hole's wall too) may carry a pressure p_b,
the traction t = −p_b n. The point forces F_j (N/m) at x_j are not a form: they are
nodal forces of the basis at x_j (``models.elastic.ElasticModel.point_source``).

The constitutive law is a plain function ``sigma(eps) -> stress`` built by
``linear_elastic``: pass any other UFL function of ε (the same on the background and
the cut mesh) to ``residual`` to experiment with another law — nothing else changes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import ufl
from dolfinx import fem

from dolfrac.xfem import fields, kinds


@dataclass(frozen=True)
class Material:
    """Rock: Young's modulus E (Pa), Poisson's ratio ν, toughness K_IC (Pa·m^½);
    ``plane`` = "strain" (Sections 2, 4) or "stress" (Section 3 panel)."""

    E: float
    nu: float
    K_IC: float = 1.0e6
    plane: str = "strain"

    def __post_init__(self):
        if self.E <= 0:
            raise ValueError(f"material.E: must be > 0 (got {self.E})")
        if not 0.0 <= self.nu < 0.5:
            raise ValueError(f"material.nu: must be in [0, 0.5) (got {self.nu})")
        if self.plane not in ("strain", "stress"):
            raise ValueError(f"material.plane: 'strain' or 'stress' (got {self.plane!r})")

    @property
    def E_prime(self) -> float:
        """E' = E/(1−ν²) in plane strain, E in plane stress (Pa)."""
        return self.E / (1 - self.nu**2) if self.plane == "strain" else self.E

    @property
    def kappa(self) -> float:
        """Kolosov constant κ = 3 − 4ν (strain) or (3 − ν)/(1 + ν) (stress)."""
        return 3 - 4 * self.nu if self.plane == "strain" else (3 - self.nu) / (1 + self.nu)

    @property
    def shear_modulus(self) -> float:
        return self.E / (2 * (1 + self.nu))


@dataclass
class Loads:
    """Boundary and crack-face loads (Pa).

    ``insitu``: in-situ stress tensor (2×2, tension positive) whose traction σ0·n is
    applied on the boundaries ``insitu_boundaries`` (ids); ``tractions``: boundary id
    → traction vector; ``pressures``: crack index → the fluid pressure on the faces of
    that HF (static cases); ``boundary_pressures``: boundary id → pressure p (Pa), the
    traction −p n (n the outward normal of the rock: on a hole's wall, an internal
    pressure); ``point_forces``: ((x, y) m, (fx, fy) N/m) pairs.
    """

    insitu: np.ndarray | None = None
    insitu_boundaries: tuple[int, ...] = ()
    tractions: dict[int, tuple[float, float]] = field(default_factory=dict)
    pressures: dict[int, float] = field(default_factory=dict)
    boundary_pressures: dict[int, float] = field(default_factory=dict)
    point_forces: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = ()


def epsilon(u):
    """Small strain ε(u) = sym ∇u."""
    return ufl.sym(ufl.grad(u))


def linear_elastic(E, nu, plane: str = "strain") -> Callable:
    """Hooke's law σ = λ tr(ε) I + 2μ ε for plane strain, with λ → 2λμ/(λ + 2μ) in
    plane stress. E, ν may be floats or ``fem.Constant``s."""
    mu = E / (2 * (1 + nu))
    lmbda = E * nu / ((1 + nu) * (1 - 2 * nu))
    if plane == "stress":
        lmbda = 2 * lmbda * mu / (lmbda + 2 * mu)

    def sigma(eps):
        return lmbda * ufl.tr(eps) * ufl.Identity(2) + 2 * mu * eps

    return sigma


@dataclass
class LoadConstants:
    """The loads of one mesh as ``fem.Constant``s, so that new values never mean a
    new compile: in-situ stress tensor, one traction per boundary id, one pressure per
    pressurised crack."""

    insitu: fem.Constant
    tractions: dict[int, fem.Constant]
    pressures: dict[int, fem.Constant]
    boundary_pressures: dict[int, fem.Constant] = field(default_factory=dict)

    @classmethod
    def create(cls, msh, loads: Loads, boundary_ids) -> LoadConstants:
        s0 = np.zeros((2, 2)) if loads.insitu is None else np.asarray(loads.insitu, float)
        t = {b: fem.Constant(msh, np.asarray(loads.tractions.get(b, (0.0, 0.0)), dtype=float))
             for b in boundary_ids}
        return cls(fem.Constant(msh, s0), t, {k: fem.Constant(msh, float(p)) for k, p in loads.pressures.items()},
                   {b: fem.Constant(msh, float(p)) for b, p in loads.boundary_pressures.items()})


def boundary_work(v, ds, lc: LoadConstants, loads: Loads, n):
    """External work ∫ t·v ds of the in-situ and given tractions and of the boundary
    pressures (t = −p n)."""
    terms = [ufl.dot(ufl.dot(lc.insitu, n), v) * ds(b) for b in loads.insitu_boundaries]
    terms += [ufl.dot(lc.tractions[b], v) * ds(b) for b in loads.tractions]
    terms += [-lc.boundary_pressures[b] * ufl.dot(n, v) * ds(b) for b in loads.boundary_pressures]
    return sum(terms[1:], terms[0]) if terms else None


def opening(jump_u, n_plus):
    """Crack opening w = [[u]]·n with [[u]] = u('+') − u('-') and n = −n('+')
    (the normal from the '−' cell into the '+' cell): w > 0 when the faces separate."""
    return -ufl.dot(jump_u, n_plus)


def residuals(es, u_bg, w, sigma_bg: Callable, sigma_cut: Callable, loads: Loads,
              lc_bg: LoadConstants, lc_cut: LoadConstants):
    """Residual forms (F_bg, F_cut) of Eq. (5) on the background standard region and
    on the cut mesh. ``es``: ``EnrichedSpace``; ``u_bg``: Function on es.bg.V;
    ``w``: Function on es.W. Test functions are created here."""
    bg = es.bg
    v_bg = ufl.TestFunction(bg.V)
    dx_bg = ufl.Measure("dx", domain=bg.mesh, subdomain_data=es.imesh.std_cell_tags,
                        metadata={"quadrature_degree": 2})
    ds_bg = ufl.Measure("ds", domain=bg.mesh, subdomain_data=es.imesh.std_facet_tags,
                        metadata={"quadrature_degree": 2})
    energy_bg = ufl.inner(sigma_bg(epsilon(u_bg)), epsilon(v_bg))
    # the parents cut by cavities alone, weighted by their solid fraction (``EnrichedSpace._solid_parents``)
    F_bg = energy_bg * dx_bg(kinds.STD_REGION) + es.solid_fraction * energy_bg * dx_bg(kinds.CUT_STD)
    ext = boundary_work(v_bg, ds_bg, lc_bg, loads, ufl.FacetNormal(bg.mesh))
    if ext is not None:
        F_bg = F_bg - ext

    z = ufl.TestFunction(es.W)
    dx, ds, dS = cut_measures(es)
    F_cut = sum(ufl.inner(sigma_cut(ufl.sym(fields.displacement_gradient(es, w, G))),
                          ufl.sym(fields.displacement_gradient(es, z, G))) * dx(tag, degree=deg)
                for tag, deg, G in fields.cell_integrals(es) if G is not None)
    n = ufl.FacetNormal(es.cmesh)
    ext = boundary_work(fields.facet_displacement(es, z, None, boundary=True), ds, lc_cut, loads, n)
    if ext is not None:
        F_cut = F_cut - ext
    for k, p in lc_cut.pressures.items():
        F_cut = F_cut - p * opening(fields.jump(es, z), n("+")) * dS(kinds.face_tag(k))
    return F_bg, F_cut


def cut_measures(es):
    """dx, ds and dS (tagged) on the cut mesh; cell terms take the tag and degree of
    ``fields.cell_integrals(es)``."""
    cm = es.cmesh
    dx = ufl.Measure("dx", domain=cm, subdomain_data=es.cut_cell_tags)
    ds = ufl.Measure("ds", domain=cm, subdomain_data=es.imesh.facet_tags, metadata={"quadrature_degree": 4})
    dS = ufl.Measure("dS", domain=cm, subdomain_data=es.imesh.facet_tags, metadata={"quadrature_degree": 4})
    return dx, ds, dS
