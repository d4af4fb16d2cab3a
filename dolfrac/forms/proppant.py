"""Propped fractures (Section 4.2): faces held apart by the proppant pack.

When a stage stops pumping, the proppant the fluid carried (volume concentration c)
settles into a pack of packing density η: the propped width is w_p = w_o·c/η, with w_o
the opening at the end of pumping (before the pressure drops), per point of the
fracture (``Proppant.width``). The fluid then drains, and the faces close onto the pack:
they resist an opening below w_p by the penalty contact of ``forms.contact`` with the
offset w_p,

    σ_N = k_p·max(w_p − g_N, 0)        (compression on the faces, Pa),

and the Coulomb friction of closed HF faces with that σ_N (``contact.contact_law`` with
``offset``). To try another pack law (a nonlinear pack stiffness, proppant crushing),
give ``FaceContact`` another ``normal(gap, k, smooth=None) -> σ_N`` (``smooth``: the rounding
width of the coupled solve, ``contact.penalty``) for the propped cracks, or another
``Proppant.width``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dolfinx import fem


@dataclass(frozen=True)
class Proppant:
    """The pack a stage leaves: proppant volume concentration c of the fluid, packing
    density η, pack stiffness k_p (Pa/m; None: the normal penalty of HF faces)."""

    concentration: float = 0.3
    packing: float = 0.74
    stiffness: float | None = None

    def __post_init__(self):
        if not 0 < self.concentration < 1:
            raise ValueError(f"proppant.concentration: must be in (0, 1) (got {self.concentration})")
        if not 0 < self.packing <= 1:
            raise ValueError(f"proppant.packing: must be in (0, 1] (got {self.packing})")
        if self.stiffness is not None and not self.stiffness > 0:
            raise ValueError(f"proppant.stiffness: must be > 0 (got {self.stiffness})")

    def width(self, w_o: np.ndarray) -> np.ndarray:
        """w_p = max(w_o, 0)·c/η (m) of the openings w_o (m) at the end of pumping."""
        return np.maximum(np.asarray(w_o, float), 0.0) * self.concentration / self.packing


@dataclass(frozen=True)
class PackWidth:
    """The propped width w_p (m) along a crack, as the opening was sampled: on each
    facet f of the crack at the end of pumping, spanning the arc lengths ``s[f]`` =
    (s_a, s_b) (m, from the crack's first polyline point; the crack no longer changes),
    the values ``w[f]`` at the Gauss points ``points`` (on [0, 1] from s_a,
    ``evaluate.trace_points``), and between them their interpolating polynomial; 0
    outside the facets. The faces are held at exactly these values at the Gauss points
    of the contact integral (``field``), so the pack holds c/η of the volume the
    fracture stored."""

    s: np.ndarray
    w: np.ndarray
    points: np.ndarray

    def __post_init__(self):
        t = np.asarray(self.points, float)
        object.__setattr__(self, "points", t)
        object.__setattr__(self, "s", np.asarray(self.s, float).reshape(-1, 2))
        object.__setattr__(self, "w", np.asarray(self.w, float).reshape(-1, len(t)))

    @classmethod
    def from_traces(cls, s: np.ndarray, w: np.ndarray, points: np.ndarray) -> PackWidth:
        """From values w (m) at arc lengths s (m) of the Gauss points of the facets, facet
        by facet (``evaluate.crack_traces``, ``points`` (nq,) on [0, 1] per facet)."""
        t = np.asarray(points, float)
        S = np.asarray(s, float).reshape(-1, len(t))
        ends = S[:, [0]] + (S[:, [-1]] - S[:, [0]]) / (t[-1] - t[0]) * (np.array([0.0, 1.0]) - t[0])
        return cls(ends, np.asarray(w, float).reshape(-1, len(t)), t)

    def _basis(self, t: np.ndarray) -> np.ndarray:
        """The Lagrange polynomials of ``points`` at t (n,): (n, nq)."""
        p = self.points
        return np.stack([np.prod([(t - p[j]) / (p[i] - p[j]) for j in range(len(p)) if j != i], axis=0)
                         for i in range(len(p))], axis=1)

    def facet_of(self, s) -> np.ndarray:
        """The index of the facet containing each arc length s (m); −1 outside them."""
        s = np.asarray(s, float)
        lo, hi = self.s.min(axis=1), self.s.max(axis=1)
        order = np.argsort(lo)
        i = np.clip(np.searchsorted(lo[order], s, side="right") - 1, 0, max(len(lo) - 1, 0))
        j = order[i] if len(lo) else np.zeros(len(s), int)
        tol = 1e-9 * max(float(hi.max() - lo.min()), 1.0) if len(lo) else 0.0
        inside = len(lo) > 0 and (lo[j] - tol <= s) & (s <= hi[j] + tol)
        return np.where(inside, j, -1)

    def at(self, s, facet=None) -> np.ndarray:
        """w_p (m) at arc lengths s (m), by the polynomial of ``facet`` (default: the facet
        containing each s; 0 outside the facets), clipped at 0."""
        s = np.asarray(s, float)
        j = self.facet_of(s) if facet is None else np.asarray(facet)
        jj = np.maximum(j, 0)
        if not len(self.s):
            return np.zeros_like(s)
        t = (s - self.s[jj, 0]) / (self.s[jj, 1] - self.s[jj, 0])
        val = np.einsum("nq,nq->n", self._basis(t), self.w[jj])
        return np.where(j >= 0, np.maximum(val, 0.0), 0.0)

    def field(self, es, k: int) -> fem.Function:
        """w_p on the faces of crack k of ``es`` as a DG2 field of its cut mesh: in the two
        cells of each crack facet, the polynomial of the sampled facet containing its
        midpoint, extended constant across the facet, so that its trace on the facet is
        that polynomial (exact on the facets the samples were taken on; the crack and
        the background mesh do not change)."""
        from dolfinx import mesh as dmesh

        cm = es.cmesh
        V = fem.functionspace(cm, ("DG", 2))
        f = fem.Function(V, name="w_p")
        facets = es.imesh.crack_facets.get(k, np.empty(0, np.int32)).astype(np.int32)
        if not len(facets):
            return f
        crack = es.geo.cracks[k]
        X = cm.geometry.x[:, :2]
        gv = dmesh.entities_to_geometry(cm, 1, facets)
        a, b = X[gv[:, 0]], X[gv[:, 1]]
        f2c = cm.topology.connectivity(1, 2)
        cells = np.stack([f2c.array[f2c.offsets[facets]], f2c.array[f2c.offsets[facets] + 1]], axis=1)
        dofs = V.dofmap.list[cells]  # (nf, 2, ndofs)
        xd = V.tabulate_dof_coordinates()[:, :2][dofs]
        ab = (b - a)[:, None, None]
        t = np.einsum("fcdk,fcdk->fcd", xd - a[:, None, None], np.broadcast_to(ab, xd.shape)) \
            / np.einsum("fk,fk->f", b - a, b - a)[:, None, None]
        proj = a[:, None, None] + t[..., None] * ab
        owner = self.facet_of(crack.arc_length(0.5 * (a + b)))
        s = crack.arc_length(proj.reshape(-1, 2))
        f.x.array[dofs.ravel()] = self.at(s, np.repeat(owner, dofs.shape[1] * dofs.shape[2]))
        return f

    def volume(self) -> float:
        """The pack's volume ∫ w_p ds (m²) by the Gauss rule of the facets (the
        Gauss–Legendre weights of ``points``)."""
        from numpy.polynomial.legendre import leggauss

        wts = leggauss(len(self.points))[1] / 2.0
        return float((self.w @ wts * np.abs(self.s[:, 1] - self.s[:, 0])).sum())

    def to_json(self) -> list:
        return [self.s.tolist(), self.w.tolist(), self.points.tolist()]
