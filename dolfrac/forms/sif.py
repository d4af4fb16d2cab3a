"""Stress-intensity factors: interaction integral (domain form) and J-integral, UFL.

In the tip frame (x₁ along the crack direction e, origin at the tip), with the weight
q(r) = (1 − r²/R²)² for r < R (q = 1 at the tip, C¹ at r = R),

    I = ∫_A (σ_ij u^aux_i,1 + σ^aux_ij u_i,1 − σ_ik ε^aux_ik δ_1j) q,_j dA
        − ∫_{Γ+ ∪ Γ−} t_i u^aux_i,1 q dΓ,
    K_I = E' I(mode I, K^aux = 1)/2,   K_II = E' I(mode II)/2,   T = E' I(point force, f = 1),

where t = σ·ν is the traction on the loaded crack faces (outward normal ν): −p ν of a
pressure, the contact tractions of closed faces (``forms.contact``, t⁻ = −t⁺); the
auxiliary Williams fields are traction free there. T = σ⁰₁₁ − σ⁰₂₂ is the stress
difference of the constant term σ⁰ of the near-tip field (Kfouri 1986: the T-stress when
the faces are traction free; with a face pressure p, σ⁰₂₂ = −p and σ⁰₁₁ = T − p). The J-integral
J = ∫_A (σ_ij u_i,1 − W δ_1j) q,_j dA − ∫ t_i u_i,1 q dΓ cross-checks
J = (K_I² + K_II²)/E'. The crack faces inside A are assumed straight (along e).

The face terms are integrated by parts along the faces (``face_term``): u^aux,1 ∝ r^(−½)
on the faces, and Gauss quadrature of r^(−½) on the facet at the tip is ~12 % off
(3 points), which left K_I of a pressurised crack 0.3–0.7 % low on every mesh (the tip
facet is a fixed fraction of the tip cell: the error does not fall with h). With q = 0
at r = R and u^aux = 0 at the tip (and, for J, u continuous there, where t⁻ = −t⁺),

    ∫_{Γ±} t_i u_i,1 q dΓ = −∫_{Γ±} ∂₁(t_i q) u_i dΓ,

whose integrand is ∝ √r at the tip for a constant pressure (t = −p ν, ν constant on a
straight face). The fluid pressure field keeps the direct form (``face_term_direct``).

The penalty contact traction of closed faces is wrong at a closed tip: it vanishes where
the jump does (the tip element holds no constant interpenetration), overshoots in the
graded sub-cells next to it (±60 % within h/3 of the tip at h = a/25) and oscillates from
facet to facet (±10 %). Weighted by ∂₁u^aux ∝ r^(−½), that left |K_I| of a closed sliding
crack 1.4–7 % of |K_II| at every h. Behind a closed tip the traction is recovered
(``recover_traction``): the contact tractions of the facets between r = h (the tip
cell) and the end r_f of the contact zone (at most R) are fitted by t̂(x₁) = A + B x₁
(least squares, weighted by facet length), and the face term takes

    t = χ t̂ + (1 − χ) t_h,    χ = (1 − r²/ρ²)² for r < ρ = min(r_f, 3h),

the fitted part by parts (t̂ is smooth), the penalty traction t_h directly ((1 − χ) ∝ r²
removes the singularity). The rigid-contact traction is smooth at a closed tip (no
singular σ₂₂ or σ₁₂ on the faces of a mode-II tip in stick or Coulomb slip), so the
fit is its estimate there; an open tip (the facets next to it apart) keeps t_h alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem, mesh as dmesh
from mpi4py import MPI

from dolfrac.forms.elasticity import Material, cut_measures, epsilon, linear_elastic
from dolfrac.xfem import fields, kinds


# the recovered contact traction replaces the penalty one within this many tip cells of a
# closed tip (``recover_traction``). The worst |K_I|/|K_II| of ``verification.closed`` at
# h = a/25, a/50, a/100: 0.42, 0.01, 0.46 % with 2 cells; 0.08, 0.24, 0.18 % with 3; 0.26,
# 0.23, 0.26 % with 4. The penalty traction overshoots up to ~2h from the tip. Beyond that it is
# a valid equilibrium traction: replacing it by the fit over the whole disk gave 0.79, 0.70 %
# at a/25, a/50, and K_I then moved with the domain radius.
RECOVERY_BLEND = 3.0


@dataclass
class _TipConstants:
    tip: fem.Constant  # x_tip (m)
    e: fem.Constant  # unit crack direction
    R: fem.Constant  # domain radius (m)
    mode: fem.Constant  # (c_I, c_II, c_T) weights of the auxiliary fields
    rho2: fem.Constant  # ρ² of the recovered contact traction (m², 0: none; ``recover_traction``)
    fit: fem.Constant  # (A, B) of the recovered traction t̂ = A + B x₁ of the upper face (Pa, Pa/m)

    @classmethod
    def create(cls, msh):
        return cls(fem.Constant(msh, np.zeros(2)), fem.Constant(msh, np.array([1.0, 0.0])),
                   fem.Constant(msh, 1.0), fem.Constant(msh, np.array([1.0, 0.0, 0.0])),
                   fem.Constant(msh, 0.0), fem.Constant(msh, np.zeros((2, 2))))

    def set(self, tip_pos, e, R, mode, recovery=None):
        self.tip.value[:] = tip_pos
        self.e.value[:] = e
        self.R.value = R
        self.mode.value[:] = mode
        rho, A, B = recovery if recovery is not None else (0.0, np.zeros(2), np.zeros(2))
        self.rho2.value = rho**2
        self.fit.value[:] = np.stack([A, B], axis=1)


def _frame(x, c: _TipConstants):
    e = c.e
    n = ufl.as_vector([-e[1], e[0]])
    d = x - c.tip
    return e, n, ufl.dot(d, e), ufl.dot(d, n)


def aux_displacement(x, c: _TipConstants, mat: Material):
    """The auxiliary displacement in global axes, weights c.mode: the Williams mode-I/II
    fields (K^aux = 1) and the field of a unit point force f = 1 N/m at the tip
    (Kim & Paulino 2003, IJNME 58; σ₁₁ = −f cos³θ/πr, σ₂₂ = −f cosθ sin²θ/πr,
    σ₁₂ = −f cos²θ sinθ/πr; traction free on the faces), whose interaction integral is
    I = (σ⁰₁₁ − σ⁰₂₂)/E' for the constant term σ⁰ of the near-tip expansion (``T_stress``)."""
    e, n, x1, x2 = _frame(x, c)
    r2 = x1**2 + x2**2
    r = ufl.sqrt(r2)
    th = ufl.atan2(x2, x1)
    mu, kap = mat.shear_modulus, mat.kappa
    f = ufl.sqrt(r / (2 * np.pi)) / (2 * mu)
    s2, c2 = ufl.sin(th / 2), ufl.cos(th / 2)
    u1 = c.mode[0] * f * c2 * (kap - 1 + 2 * s2**2) + c.mode[1] * f * s2 * (kap + 1 + 2 * c2**2)
    u2 = c.mode[0] * f * s2 * (kap + 1 - 2 * c2**2) - c.mode[1] * f * c2 * (kap - 1 - 2 * s2**2)
    u1 += c.mode[2] * (-(1 + kap) * ufl.ln(r) / (8 * np.pi * mu) - x2**2 / r2 / (4 * np.pi * mu))
    u2 += c.mode[2] * (-(kap - 1) * th / (8 * np.pi * mu) + x1 * x2 / r2 / (4 * np.pi * mu))
    return u1 * e + u2 * n


def weight(x, c: _TipConstants):
    d = x - c.tip
    rr = ufl.dot(d, d) / c.R**2
    return ufl.conditional(ufl.lt(rr, 1.0), (1 - rr) ** 2, 0.0)


def domain_integrand(grad_u, sigma, x, c: _TipConstants, mat: Material):
    """Interaction-integral integrand for the actual field (∇u, σ)."""
    ua = aux_displacement(x, c, mat)
    ga = ufl.grad(ua)
    sa = linear_elastic(mat.E, mat.nu, mat.plane)(epsilon(ua))
    gq = ufl.grad(weight(x, c))
    e = c.e
    return (ufl.dot(ga * e, sigma * gq) + ufl.dot(grad_u * e, sa * gq)
            - ufl.inner(sigma, epsilon(ua)) * ufl.dot(e, gq))


def j_integrand(grad_u, sigma, x, c: _TipConstants):
    gq = ufl.grad(weight(x, c))
    W = 0.5 * ufl.inner(sigma, ufl.sym(grad_u))
    return ufl.dot(grad_u * c.e, sigma * gq) - W * ufl.dot(c.e, gq)


def recovery_weight(x, c: _TipConstants):
    """χ = (1 − r²/ρ²)² for r < ρ, else 0 (none when ρ = 0): the share of the
    recovered contact traction in the face term (module docstring)."""
    d = x - c.tip
    r2 = ufl.dot(d, d)
    return ufl.conditional(ufl.lt(r2, c.rho2), (1 - r2 / c.rho2) ** 2, 0.0)


def recover_traction(r, x1, t_up, length, closed, h: float, R: float):
    """(ρ, A, B): the recovered contact traction t̂(x₁) = A + B x₁ (Pa; A, B vectors)
    on the upper face behind a closed tip and the radius ρ = min(r_f, ``RECOVERY_BLEND``·h)
    (m) of its weight χ, from the penalty tractions ``t_up`` (n, 2) at the midpoints of
    the facets of its crack, at the distances r from the tip and x₁ (tip frame, m),
    their lengths (m) and contact state ``closed`` (bool); h: the tip cell size (m); R:
    the largest domain radius (m). Fitted by weighted least squares over the closed
    facets at r in [h, r_f), r_f where the faces beyond h first stay open over a length
    h (at most R; a single open facet in contact is penalty noise): the whole contact
    zone, as a fit over a few cells is as noisy as the facets (±10 %); a constant when
    that window is shorter than h. None for an open tip (r_f < 2h, or no closed facet in
    the window)."""
    o = np.argsort(r)
    r, x1, t_up, length, closed = r[o], x1[o], t_up[o], length[o], closed[o]
    beyond = r >= h
    run = np.flatnonzero(np.diff(np.concatenate([[0], (beyond & ~closed).astype(int), [0]])))
    starts, ends = run[::2], run[1::2]  # the runs of open facets beyond h, in order of r
    long = [i for i, j in zip(starts, ends) if length[i:j].sum() >= h]
    rf = min(R, r[long[0]]) if long else R
    win = beyond & (r < rf) & closed
    if rf < 2 * h or not win.any():
        return None
    X = np.stack([np.ones(win.sum()), x1[win]], axis=1)
    if np.ptp(x1[win]) < h:
        X = X[:, :1]
    sw = np.sqrt(length[win])[:, None]
    coef = np.linalg.lstsq(X * sw, t_up[win] * sw, rcond=None)[0]
    return min(rf, RECOVERY_BLEND * h), coef[0], coef[1] if len(coef) > 1 else np.zeros(2)


def face_aux_displacement(x, c: _TipConstants, mat: Material, S):
    """u^aux on the crack face of side S = ±1 (θ = Sπ, straight face):
    S (κ + 1) √(r/2π)/(2μ) (c_I x₂ + c_II x₁) (m per unit K^aux, x₁ = e, x₂ = e_z × e).
    The point-force field has no face term for normal face tractions (its u₂ is constant
    along a straight face and t₁ = 0): shear face tractions (friction of closed faces)
    are left out of ``T_stress``."""
    e, n, x1, x2 = _frame(x, c)
    r = ufl.sqrt(x1**2 + x2**2)
    f = S * (mat.kappa + 1) * ufl.sqrt(r / (2 * np.pi)) / (2 * mat.shear_modulus)
    return f * (c.mode[0] * n + c.mode[1] * e)


def face_term(traction, u_face, x, c: _TipConstants, sd: str):
    """The integrand of ∫ t·∂₁u q dΓ on the face of side ``sd`` ('+'/'-') for the
    traction ``traction(sd)`` (Pa, UFL vector on that face, differentiable along it)
    and ``u_face`` the displacement of that face (restricted), integrated by parts along
    the straight face: −∂₁(t q)·u, regular where u ∝ √r (module docstring)."""
    return -ufl.dot(ufl.grad(traction(sd) * weight(x, c)(sd)) * c.e, u_face)


def face_term_direct(traction, u_face, x, c: _TipConstants, sd: str):
    """``face_term`` taken directly, t·∂₁u q, with ∂₁u^aux ∝ r^(−½). For the contact
    tractions, which oscillate near the tip (penalty): their derivative along the face
    made K_I of the closed crack of ``verification.closed`` 11 % of K_II at one tip
    (directly: 5 %, h = a/25). For the fluid pressure field: by parts, the first step
    of ``verification.kgd_k`` grew at 20 % too low a pressure (l = 0.6 m at t = 0.89 s,
    the K-vertex 0.54 m; directly: 0.598 m, as before); not understood yet."""
    return ufl.dot(traction(sd), ufl.grad(u_face) * c.e) * weight(x, c)(sd)


class SIFEvaluator:
    """K_I, K_II and J for the tips of an ``EnrichedSpace`` and a solved state.

    ``sigma_bg``/``sigma_cut``: the constitutive laws of the problem; ``u_bg``, ``w``:
    the solution fields. One compiled form per mesh and quantity serves every tip,
    radius and mode (all of them are ``fem.Constant``s)."""

    def __init__(self, es, mat: Material, u_bg, w, sigma_bg, sigma_cut, pressures: dict[int, float] | None = None,
                 contact=None):
        """The loaded crack faces: with a fluid, the pressure field on every HF
        (``fields.pressure``); else ``pressures``, crack index → pressure (Pa); and the
        contact tractions of ``contact`` (a ``forms.contact.FaceContact``), recovered
        behind closed tips (module docstring)."""
        self.es, self.mat, self.w, self.contact = es, mat, w, contact
        bg = es.bg
        self.cb, self.cc = _TipConstants.create(bg.mesh), _TipConstants.create(es.cmesh)
        xb = ufl.SpatialCoordinate(bg.mesh)
        xc = ufl.SpatialCoordinate(es.cmesh)
        gb = ufl.grad(u_bg)
        sb = sigma_bg(epsilon(u_bg))
        self._tags = dmesh.meshtags(bg.mesh, 2, np.empty(0, np.int32), np.empty(0, np.int32))
        self.side = fem.Function(fem.functionspace(es.cmesh, ("DG", 0)))
        dx, ds, dS = cut_measures(es)
        n = ufl.FacetNormal(es.cmesh)
        S = self.side
        if es.with_pressure:  # the fluid pressure field, directly (``face_term_direct``)
            loaded = [(fields.pressure(es, w), es.hf_tags, face_term_direct)] if es.hf_tags else []
        else:  # the constant pressure of each crack, by parts
            loaded = [(fem.Constant(es.cmesh, float(p)), (kinds.face_tag(k),), face_term)
                      for k, p in (pressures or {}).items()]
        loaded = [(lambda sd, p=p: -p(sd) * n(sd), tags, term) for p, tags, term in loaded]
        chi = recovery_weight(xc, self.cc)
        A, B = self.cc.fit[:, 0], self.cc.fit[:, 1]
        x1 = _frame(xc, self.cc)[2]
        for t, tags in contact.tractions(es, w) if contact is not None else ():
            loaded += [(lambda sd, t=t: t(sd) * (1 - chi(sd)), tags, face_term_direct),
                       (lambda sd: S(sd) * (A + B * x1(sd)) * chi(sd), tags, face_term)]
        I_cut = J_cut = 0
        for traction, tags, term in loaded:  # the face term: t = −p ν, contact, on the loaded faces inside the disk
            fcut = jcut = 0
            for sd in ("+", "-"):
                fcut += term(traction, face_aux_displacement(xc, self.cc, mat, S(sd)), xc, self.cc, sd)
                jcut += term(traction, fields.facet_displacement(es, w, sd), xc, self.cc, sd)
            I_cut, J_cut = I_cut - fcut * dS(tags), J_cut - jcut * dS(tags)
        self._ufl = {
            "I_bg": domain_integrand(gb, sb, xb, self.cb, mat),
            "J_bg": j_integrand(gb, sb, xb, self.cb),
        }
        for tag, deg, G in fields.cell_integrals(es):
            gc = fields.displacement_gradient(es, w, G)
            sc = sigma_cut(ufl.sym(gc))
            I_cut += domain_integrand(gc, sc, xc, self.cc, mat) * dx(tag, degree=deg)
            J_cut += j_integrand(gc, sc, xc, self.cc) * dx(tag, degree=deg)
        self.I_cut, self.J_cut = fem.form(I_cut, jit_options=es.jit_options), fem.form(J_cut, jit_options=es.jit_options)
        self._bg_forms: dict = {}

    def _bg(self, name, cells):
        tags = dmesh.meshtags(self.es.bg.mesh, 2, cells.astype(np.int32), np.full(len(cells), 1, np.int32))
        dx = ufl.Measure("dx", domain=self.es.bg.mesh, subdomain_data=tags, metadata={"quadrature_degree": 4})
        return fem.form(self._ufl[name] * dx(1))

    def contact_faces(self) -> dict[str, np.ndarray] | None:
        """The contact state at the midpoints of the facets of every crack with contact
        (``forms.contact.face_states``, every rank's): "crack", "x", "length", "t_left"
        (Pa) and "closed"; None without contact. Taken once per solved state for all its tips (``evaluate``)."""
        from dolfrac.forms.contact import face_states

        if self.contact is None:
            return None
        fs = face_states(self.es, self.w, self.contact)
        fs["closed"] = fs["state"] > 0
        return {k: np.concatenate(self.es.comm.allgather(fs[k])) for k in ("crack", "x", "length", "t_left", "closed")}

    @staticmethod
    def _recovery(faces, tip, s0: float, h: float, R: float):
        """``recover_traction`` behind ``tip`` from the contact ``faces`` of its crack;
        the upper face (side +1) is the crack's left one if s0 > 0."""
        if faces is None:
            return None
        k = faces["crack"] == tip.crack
        if not k.any():
            return None
        d = faces["x"][k] - tip.position
        return recover_traction(np.linalg.norm(d, axis=1), d @ tip.direction, s0 * faces["t_left"][k],
                                faces["length"][k], faces["closed"][k], h, R)

    def evaluate(self, tip, radii, h: float, faces) -> list[dict]:
        """[{"R", "KI", "KII", "T", "J", "J_from_K"}] for one ``levelset.Tip`` (its cell
        of size h, m) and each domain radius R (m) in ``radii``; T = σ⁰₁₁ − σ⁰₂₂ (Pa),
        the stress difference of the constant term of the near-tip field in the tip frame
        (the T-stress of a crack with traction-free faces). ``faces``: the
        ``contact_faces`` of the solved state."""
        comm = self.es.comm
        es = self.es
        # background cells of the standard region that meet the largest disk (the weight
        # vanishes outside each disk)
        cx = es.bg.cells_x(es.imesh.std_cells)
        d = np.linalg.norm(cx - tip.position, axis=2).min(axis=1)
        cells = es.imesh.std_cells[d < max(radii)]
        X = es.cmesh.geometry.x[:, :2]
        nc = es.cmesh.topology.index_map(2).size_local
        cent = X[es.cmesh.geometry.dofmaps[0][:nc]].mean(axis=1)
        # the face side of each cut cell: the sign of the crack's own signed distance,
        # oriented like the tip normal (the tip line would misplace slivers along an
        # earlier, slightly kinked segment)
        crack = es.geo.cracks[tip.crack]
        d = 1e-6 * min(radii)
        s0 = np.sign(crack.signed_distance((tip.position + d * (tip.normal - tip.direction))[None])[0])
        self.side.x.array[self.side.function_space.dofmap.list[:nc, 0]] = np.where(
            s0 * crack.signed_distance(cent) > 0, 1.0, -1.0)
        self.side.x.scatter_forward()
        recovery = self._recovery(faces, tip, s0, h, max(radii))
        fI, fJ = self._bg("I_bg", cells), self._bg("J_bg", cells)
        # the coefficients (fields, enrichment values, sides) are the same for every radius
        # and mode: packed once (packing them at each of the 18 assemblies was a third of it)
        packed = {id(f): fem.pack_coefficients(f) for f in (fI, fJ, self.I_cut, self.J_cut)}

        def integral(f):
            return fem.assemble_scalar(f, coeffs=packed[id(f)])

        rows = []
        for R in radii:
            out = {"R": R}
            for name, mode, scale in (("KI", (1.0, 0.0, 0.0), 0.5), ("KII", (0.0, 1.0, 0.0), 0.5),
                                      ("T", (0.0, 0.0, 1.0), 1.0)):
                for c in (self.cb, self.cc):
                    c.set(tip.position, tip.direction, R, mode, recovery)
                val = integral(fI) + integral(self.I_cut)
                out[name] = comm.allreduce(val, op=MPI.SUM) * self.mat.E_prime * scale
            J = integral(fJ) + integral(self.J_cut)
            out["J"] = comm.allreduce(J, op=MPI.SUM)
            out["J_from_K"] = (out["KI"] ** 2 + out["KII"] ** 2) / self.mat.E_prime
            rows.append(out)
        return rows
