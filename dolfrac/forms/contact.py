"""Frictional contact on closed crack faces, Eqs. (10), (11) and (16), in UFL.

On the facets of a crack of the cut mesh, with the normal gap g_N = [[u]]·n (opening
positive, ``elasticity.opening``) and the tangential slip g_T = [[u]]·m, the faces
transmit

    σ_N = k_N max(−g_N, 0)                         (penalty normal contact, Eq. (10)),
    τ   = 0                          if σ_N = 0           (open: no traction),
    τ   = k_T g_T                    if |k_T g_T| ≤ τ_c   (stick, F_f < 0 of Eq. (11)),
    τ   = τ_c sign(g_T)              otherwise            (Coulomb slip, F_f = 0),
    τ_c = c_f + tan φ_f σ_N                        (cohesion c_f, friction angle φ_f),

for one load step from the unloaded state (the slip direction is that of the trial
traction k_T g_T; its Newton tangent is Eq. (16): k_N n⊗n + k_T m⊗m when stuck,
k_N n⊗n + tan φ_f k_N sign(g_T) m⊗n when slipping). The traction on the '+' face is
t⁺ = −σ_N ν⁺ − τ m (ν⁺ = n('+') its outward normal; t⁻ = −t⁺), and the residual term
is −∫ t⁺·[[δu]] dΓ = ∫ (−σ_N δg_N + τ δg_T) dΓ. To try another friction law, pass
``strength(sigma_N) -> τ_c`` instead of ``coulomb``.

With an ``offset`` w_0 the faces touch at the gap w_0 instead of 0: σ_N = k_N max(w_0 − g_N, 0),
the faces of a propped fracture closing onto its pack (``forms.proppant``).

``FaceContact`` puts the law on the faces of chosen cracks (natural fractures; closed
hydraulic-fracture faces; propped fractures, with their pack width as offset): its
residual for the Newton solve, its face tractions for the interaction integral
(``forms.sif``), and the contact state (open / stick / slip) per crack facet for the
outputs (``face_states``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import ufl
from dolfinx import fem
from dolfinx import mesh as dmesh

from dolfrac.forms.elasticity import opening
from dolfrac.xfem import evaluate, fields, kinds

HF_FRICTION_ANGLE = np.radians(30.0)  # default φ_f of closed HF faces (the case's [hf_contact] phi_f_deg)
# default k_T/k_N of closed HF faces: with k_T = k_N (100 E'/h_min) plain Newton cycles between
# stick and slip on the shut faces behind a kinked tip (demos/base_case_nf.toml, step 1: 12 of
# 12 solves failed); k_T = k_N/286 converged (156 iterations in 18 Δt trials)
HF_TANGENTIAL_FRACTION = 0.01
STATES = ("open", "stick", "slip")  # contact states; codes 1, 2, 3 in the ParaView field (0: no contact face)


def coulomb(tan_phi, c_f) -> Callable:
    """Coulomb strength τ_c(σ_N) = c_f + tan φ_f σ_N (Pa), Eq. (11) with cohesion."""
    return lambda sigma_n: c_f + tan_phi * sigma_n


def slip(jump_u, n_plus):
    """Tangential slip g_T = [[u]]·m, m = (n₂, −n₁) of n = n('+') (m)."""
    return ufl.dot(jump_u, tangent(n_plus))


def tangent(n_plus):
    """The unit tangent m = (ν₂, −ν₁) of a crack facet, ν = n('+')."""
    return ufl.as_vector([n_plus[1], -n_plus[0]])


def positive_part(x, eps):
    """Smooth max(x, 0): (x + √(x² + ε²))/2, within ε/2 of it (Newton needs no kink)."""
    return 0.5 * (x + ufl.sqrt(x**2 + eps**2))


def penalty(gap, kN, smooth=None):
    """σ_N = k_N·max(gap, 0) (Pa) for the closure gap = w_0 − g_N (m) past the touching
    gap w_0; with ``smooth`` (m, a ``fem.Constant``) > 0 the ramp rounded over that width,
    k_N·``positive_part``(gap, ε) (σ_N = k_N ε/2 at gap 0; a Newton homotopy), exact at 0."""
    ramp = ufl.max_value(gap, 0.0)
    if smooth is None:
        return kN * ramp
    return kN * ufl.conditional(ufl.gt(smooth, 0.0), positive_part(gap, smooth), ramp)


def contact_law(jump_u, n_plus, kN, kT, strength: Callable, offset=0.0, normal: Callable = penalty, smooth=None):
    """(σ_N, τ) (Pa) of the penalty contact and Coulomb friction of the module
    docstring for the jump [[u]] across a facet with normal n('+'): compression σ_N ≥ 0
    (``normal(w_0 − g_N, k_N)``, w_0 = ``offset``, m; ``normal(gap, k_N, smooth)`` with
    a smoothing width) and the tangential traction τ along m, zero where the faces are
    apart (gap ≤ 0: so a rounded ramp leaves open faces free of friction and cohesion)."""
    gap = offset - opening(jump_u, n_plus)
    sigma_n = normal(gap, kN) if smooth is None else normal(gap, kN, smooth)
    trial = kT * slip(jump_u, n_plus)
    tau_c = strength(sigma_n)
    stuck_or_slipping = ufl.conditional(ufl.le(abs(trial), tau_c), trial, tau_c * ufl.sign(trial))
    return sigma_n, ufl.conditional(ufl.gt(gap, 0.0), stuck_or_slipping, 0.0)


def face_traction(sigma_n, tau, n_plus):
    """Traction t⁺ = −σ_N ν⁺ − τ m (Pa) of the faces on the '+' side (t⁻ = −t⁺)."""
    return -sigma_n * n_plus - tau * tangent(n_plus)


@dataclass(frozen=True)
class ContactParameters:
    """Contact and friction of the faces of one crack: penalties k_N, k_T (Pa/m),
    friction angle φ_f (rad), cohesion c_f (Pa)."""

    kN: float
    kT: float
    phi_f: float
    c_f: float = 0.0

    def __post_init__(self):
        for name in ("kN", "kT"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0 (got {getattr(self, name)})")
        if not 0 <= self.phi_f < np.pi / 2:
            raise ValueError(f"phi_f: must be in [0, π/2) rad (got {self.phi_f})")
        if not self.c_f >= 0:
            raise ValueError(f"c_f: must be >= 0 (got {self.c_f})")

    def tau(self, sigma_n: np.ndarray, g_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(τ, τ_c) (Pa) of the law for compressions σ_N and slips g_T (numpy)."""
        tau_c = self.c_f + np.tan(self.phi_f) * sigma_n
        trial = self.kT * g_t
        tau = np.where(np.abs(trial) <= tau_c, trial, tau_c * np.sign(trial))
        return np.where(sigma_n > 0, tau, 0.0), tau_c


@dataclass(frozen=True)
class ContactLaws:
    """The contact laws of a model's crack faces: of each natural fracture (crack
    index → parameters) and of closed hydraulic-fracture faces (None: they carry no
    contact traction)."""

    nf: dict[int, ContactParameters] = field(default_factory=dict)
    hf: ContactParameters | None = None


class FaceContact:
    """The contact law on the faces of the cracks k of ``params`` (crack index →
    ``ContactParameters``; faces tagged ``kinds.face_tag(k)``), touching at the gap
    ``offsets[k]`` (a ``proppant.PackWidth``: the propped width along crack k; none: 0).
    Callable as the ``face_terms(es, w, z, dS)`` of ``ElasticModel.solve``. Its
    parameters become ``fem.Constant``s on each cut mesh, so one compiled form serves
    every value. ``normal``: the normal law of the offset cracks (``penalty``); the
    outputs (``face_states``) evaluate the penalty."""

    def __init__(self, params: dict[int, ContactParameters], offsets: dict | None = None,
                 normal: Callable = penalty):
        if not params:
            raise ValueError("FaceContact: needs the parameters of at least one crack")
        self.params = dict(sorted(params.items()))
        self.offsets = dict(offsets or {})
        if not set(self.offsets) <= set(self.params):
            raise ValueError("FaceContact: an offset for a crack without contact parameters")
        self.normal = normal

    def _law(self, es, w, k, smooth=None):
        p = self.params[k]
        kn, kt, tan_phi, cf = (fem.Constant(es.cmesh, float(v)) for v in (p.kN, p.kT, np.tan(p.phi_f), p.c_f))
        n = ufl.FacetNormal(es.cmesh)("+")
        if k not in self.offsets:
            return contact_law(fields.jump(es, w), n, kn, kt, coulomb(tan_phi, cf), smooth=smooth), n
        w0 = self.offsets[k].field(es, k)("+")
        return contact_law(fields.jump(es, w), n, kn, kt, coulomb(tan_phi, cf), w0, self.normal, smooth), n

    def _tractions_plus(self, es, w, smooth=None) -> list[tuple]:
        """[(t⁺, (tag,))]: the contact traction on the '+' faces of each crack (UFL, Pa)."""
        out = []
        for k in self.params:
            (sigma_n, tau), n = self._law(es, w, k, smooth)
            out.append((face_traction(sigma_n, tau, n), (kinds.face_tag(k),)))
        return out

    def tractions(self, es, w) -> list[tuple]:
        """[(t, (tag,))]: the contact traction t(side) on the faces of each crack (UFL,
        Pa; t⁺ on '+', −t⁺ on '−') and its face tag, for the interaction integral."""
        return [(lambda sd, t=t: t if sd == "+" else -t, tags) for t, tags in self._tractions_plus(es, w)]

    def __call__(self, es, w, z, dS, smooth=None):
        """The residual −∫ t⁺·[[δu]] dΓ over the faces of every crack (test z); ``smooth``:
        the smoothing width of the normal ramp (``penalty``; m, a Constant), if any."""
        jz = fields.jump(es, z)
        terms = [-ufl.dot(t, jz) * dS(tags) for t, tags in self._tractions_plus(es, w, smooth)]
        return sum(terms[1:], terms[0])


def _facet_frames(es, k: int):
    """The owned facets f of crack k on the cut mesh, their midpoints (n, 2) and lengths
    (m), their two cells (n, 2), the one on the crack's left first, and the unit normal
    (n, 2) towards that cell."""
    cm = es.cmesh
    cm.topology.create_connectivity(1, 2)
    f2c = cm.topology.connectivity(1, 2)
    X = cm.geometry.x[:, :2]
    f = es.imesh.crack_facets.get(k, np.empty(0, np.int32)).astype(np.int32)
    gv = dmesh.entities_to_geometry(cm, 1, f) if len(f) else np.empty((0, 2), int)
    a, b = X[gv[:, 0]], X[gv[:, 1]]
    xm, length = 0.5 * (a + b), np.linalg.norm(b - a, axis=1)
    cells = np.stack([f2c.array[f2c.offsets[f]], f2c.array[f2c.offsets[f] + 1]], axis=1) if len(f) \
        else np.empty((0, 2), np.int32)
    cent = X[cm.geometry.dofmaps[0][cells]].mean(axis=2) if len(f) else np.empty((0, 2, 2))
    left0 = es.geo.cracks[k].signed_distance(cent[:, 0]) > 0 if len(f) else np.empty(0, bool)
    cells = np.where(left0[:, None], cells, cells[:, ::-1])
    cent = np.where(left0[:, None, None], cent, cent[:, ::-1])
    n = np.stack([-(b - a)[:, 1], (b - a)[:, 0]], axis=1) / np.maximum(length, 1e-300)[:, None]
    n *= np.sign(np.einsum("ij,ij->i", cent[:, 0] - xm, n))[:, None]
    return f, xm, length, cells, n


def face_states(es, w: fem.Function, contact: FaceContact) -> dict[str, np.ndarray]:
    """The contact state at the midpoint of every owned facet of the cracks of
    ``contact``, oriented by each crack (n its left normal, m = (n₂, −n₁) its direction
    of increasing arc length): jump [[u]] = u(left) − u(right), gap g_N = [[u]]·n and
    slip g_T = [[u]]·m (m), the touching gap w_0 (its offset, m), σ_N (the penalty),
    the shear traction τ in the sense of g_T and τ_c (Pa), the traction σ_N n − τ m on
    the left face (Pa; the right one carries its opposite), and the state (index into
    ``STATES``: open where σ_N = 0, else stick where |k_T g_T| ≤ τ_c, else slip). Keys:
    "crack", "facet", "x" (n, 2), "s" (arc length, m), "length" (m), "g_N", "g_T",
    "w_0", "sigma_N", "tau", "tau_c", "t_left" (n, 2), "state", "cells" (n, 2) (the cut
    cells on either side)."""
    cols: dict[str, list] = {}
    for k, p in contact.params.items():
        f, xm, length, cells, n = _facet_frames(es, k)
        jump = evaluate.facet_trace(es, w, cells[:, 0], xm) - evaluate.facet_trace(es, w, cells[:, 1], xm)
        g_n, g_t = np.einsum("ij,ij->i", jump, n), jump[:, 0] * n[:, 1] - jump[:, 1] * n[:, 0]
        s = es.geo.cracks[k].arc_length(xm) if len(f) else np.empty(0)
        w0 = contact.offsets[k].at(s) if k in contact.offsets else np.zeros(len(f))
        sigma_n = p.kN * np.maximum(w0 - g_n, 0.0)
        tau, tau_c = p.tau(sigma_n, g_t)
        state = np.where(sigma_n <= 0, 0, np.where(np.abs(p.kT * g_t) <= tau_c, 1, 2))
        t_left = sigma_n[:, None] * n - tau[:, None] * np.stack([n[:, 1], -n[:, 0]], axis=1)
        for key, v in (("crack", np.full(len(f), k)), ("facet", f), ("x", xm), ("s", s), ("length", length),
                       ("g_N", g_n), ("g_T", g_t), ("w_0", w0), ("sigma_N", sigma_n), ("tau", tau),
                       ("tau_c", tau_c), ("t_left", t_left), ("state", state), ("cells", cells)):
            cols.setdefault(key, []).append(v)
    return {k: np.concatenate(v) for k, v in cols.items()}
