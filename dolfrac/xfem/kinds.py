"""Enrichment kinds of Eq. (7) (the registry) and the tags of both meshes.

Each enrichment *kind* (Heaviside H, tip branch functions F_1..F_4 of Eq. (8),
penetration P of Eq. (9), ...) is an object in ``REGISTRY`` that says which nodes it
enriches (``node_masks``), what its functions are worth at points (``values``,
``gradients``, evaluated in numpy at the quadrature points), on crack facets
(``facet_functions`` in UFL, ``facet_values`` its numpy twin) and at a node (the
shift of shifted enrichment). A new kind (the T-junction J) is a new class appended
to the registry: the space, P and the forms loop over the registry and do not change;
the junction function J of Eq. (7) is one (``Junction``).

The cavity (void) enrichment C(x) of Eq. (7) is the integration domain itself:
sub-cells inside a cavity are dropped and nodes whose support is all inside a cavity
carry no stiffness (their dofs are pinned); a separate b_I would be linearly
dependent on u_I on the solid part, so none is added.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import ufl

from dolfrac.xfem import cut
from dolfrac.xfem.background import Background
from dolfrac.xfem.geometry import Geometry, Junction as JunctionPoint, Tip
from dolfrac.xfem.layout import node_forward, node_sum

# Tags used on both meshes (boundary ids come from meshing: 1..5).
STD_REGION = 1
CUT_PLAIN = 1  # cut-mesh cells without branch functions (degree-2 quadrature)
CUT_TIP = 2  # cut-mesh cells where a branch function lives (high degree)
CUT_STD = 3  # cut-mesh cells of a parent without enriched nodes (only a cavity cuts it): u = u_std;
#             on the background, the tag of those parents (integrated with their solid fraction)
CUT_COPY = 4  # cut-mesh copies of a neighbour rank's cells, for the second side of crack facets on
#              a partition edge (``intmesh``): face terms only, no cell integral
FACE_TAG = 100  # the faces of crack k are tagged face_tag(k) = FACE_TAG + k


def face_tag(k: int) -> int:
    """Cut-mesh facet tag of the faces of crack k (its index in ``Geometry.cracks``):
    every crack has its own, so that each carries its own pressure, fluid or friction."""
    return FACE_TAG + k


# tip enrichment radius in tip elements (``TipBranch.radius``): on the Sneddon crack at
# h = a/15 (``verification.sif_study``, uniform) the path-independence spread of K_I is
# 0.19 % with 2, 0.17 % with 4 and 0.03 % with 8, the K_I error −0.27, −0.25 and −0.20 %
TIP_RADIUS_FACTOR = 8.0


@dataclass
class NodeContext:
    """What node selection needs: the background, the cell classification and the
    geometry. Node sums are across ranks (``layout.node_sum``)."""

    bg: Background
    geo: Geometry
    cls: cut.CellClassification
    tips: list[Tip]
    tip_h: list[float]  # size √(2·area) of each tip's cell (m)
    tip_radius_factor: float = TIP_RADIUS_FACTOR  # tip enrichment radius / tip_h, at most ½ a_tip (``TipBranch.radius``)

    @cached_property
    def junctions(self) -> list[JunctionPoint]:
        """The junctions of the cracks (``Geometry.junctions``), found once per space."""
        return self.geo.junctions()

    def sum_over_support(self, values: np.ndarray) -> np.ndarray:
        return node_sum(self.bg.imap, self.bg.cell_nodes[: self.bg.n_owned], values)


# ---------------------------------------------------------------------------------
# Enrichment kinds (the registry)


class _SignKind:
    """Shared part of the ±1 kinds (Heaviside, penetration): one function, constant
    on each sub-cell (evaluated at its centroid), zero gradient, the DG0 cell data is
    the value itself and the same value serves on crack facets."""

    n_functions = 1
    n_data = 1
    constant_per_cell = True
    on_boundary = True
    persistent = True  # an instance means the same thing after the level sets move

    def crack_of(self, inst) -> int:
        return inst

    def values(self, ctx: NodeContext, inst, x: np.ndarray) -> np.ndarray:
        phi = ctx.geo.cracks[self.crack_of(inst)].signed_distance(x, extend=self.extend_end(inst))
        return np.where(phi >= 0, 1.0, -1.0)[:, None]

    def extend_end(self, inst):
        return False

    def gradients(self, ctx: NodeContext, inst, x: np.ndarray) -> np.ndarray:
        return np.zeros((len(x), 1, 2))

    def cell_data(self, ctx: NodeContext, inst, x: np.ndarray) -> np.ndarray:
        return self.values(ctx, inst, x)

    def inactive_data(self, n: int) -> np.ndarray:
        return np.zeros((n, 1))

    def facet_functions(self, cd, x):
        return [cd[0]]

    def facet_values(self, cd: np.ndarray, x: np.ndarray) -> np.ndarray:
        """numpy twin of ``facet_functions``: cell data cd (n, n_data) of the cell on
        one side, points x (n, 2) of its crack facet → (n, n_functions)."""
        return cd[:, :1].copy()


class Heaviside(_SignKind):
    """H(x) = ±1 on either side of crack k (sign of φ_k); Eq. (7), second sum.

    Nodes: support touched by crack k, no tip of crack k in it, and the smaller side
    holds more than ``min_area_fraction`` of the support (else the dof is dropped: it
    would make K near singular)."""

    name = "heaviside"
    min_area_fraction = 1e-4

    def instances(self, geo: Geometry) -> list[int]:
        return list(range(len(geo.cracks)))

    def node_masks(self, ctx: NodeContext) -> list[np.ndarray]:
        masks = []
        tip_nodes = TipBranch.tip_node_masks(ctx)
        for k, _ in enumerate(ctx.geo.cracks):
            touched = ctx.cls.piece[k][: ctx.bg.n_owned].astype(float)
            s = ctx.sum_over_support(np.column_stack([touched, ctx.cls.area_side[k]]))
            small = np.minimum(s[:, 1], s[:, 2])
            ok = (s[:, 0] > 0) & (small > self.min_area_fraction * (s[:, 1] + s[:, 2]))
            for t, tip in enumerate(ctx.tips):
                if tip.crack == k:
                    ok &= ~tip_nodes[t]
            for j in ctx.junctions:
                if j.kind == "T" and j.branch == k:
                    ok &= ~Junction.candidates(ctx, j)  # J replaces H of the branch there
            for (kc, _end), j in ctx.geo.penetrated.items():
                if kc == k:
                    ok &= ~Penetration.support_masks(ctx, k, j)
            masks.append(ok)
        return masks


class Penetration(_SignKind):
    """P(x) of Eq. (9) for a crack that has entered a cavity: H on the solid side, 0
    inside (the sub-cells there are dropped). H is the side of the crack prolonged
    into the cavity. Nodes: support contains both the crack and the cavity boundary."""

    name = "penetration"

    def instances(self, geo: Geometry) -> list[tuple[int, int, int]]:
        return [(k, end, j) for (k, end), j in sorted(geo.penetrated.items())]

    def crack_of(self, inst) -> int:
        return inst[0]

    def extend_end(self, inst):
        return inst[1]  # prolonged into the cavity it entered

    @staticmethod
    def support_masks(ctx: NodeContext, k: int, j: int) -> np.ndarray:
        n = ctx.bg.n_owned
        both = np.column_stack([ctx.cls.piece[k][:n], ctx.cls.cavity_cut[j][:n]])
        s = ctx.sum_over_support(both.astype(float))
        return (s[:, 0] > 0) & (s[:, 1] > 0)

    def node_masks(self, ctx: NodeContext) -> list[np.ndarray]:
        out = []
        for k, _, j in self.instances(ctx.geo):
            s = ctx.sum_over_support(ctx.cls.area_side[k][: ctx.bg.n_owned])
            ok = np.minimum(s[:, 0], s[:, 1]) > Heaviside.min_area_fraction * s.sum(axis=1)
            out.append(self.support_masks(ctx, k, j) & ok)
        return out


class TipBranch:
    """Crack-tip branch functions of Eq. (8) in the tip's polar frame (r, θ).

    r = |x − x_tip| and θ = atan2(φ, ψ), with φ the signed distance to the crack
    (prolonged ahead of the tip) and ψ = (x − x_tip)·t: θ = ±π exactly on the crack
    faces behind the tip, also where the crack is kinked, and θ is the polar angle of
    the tip frame near the tip. Values and gradients are evaluated in numpy at the
    quadrature points (no symbolic atan2 in the kernels). On crack facets φ = 0, so
    F = (S√r, 0, 0, 0) with S = ±1 the side of the restricted cell.

    Nodes: those of the cell containing the tip, plus all nodes within the enrichment
    radius r_e = min(``tip_radius_factor``·h_tip, ½ a_tip, the straight part behind the tip,
    the clearance to cavities) of it (``radius``; a_tip the
    crack scale, ``crack_scale``): a disk of r_e/h_tip tip elements, geometrical (fixed
    in metres) where ½ a_tip is the smaller. With the tip cell alone (topological) the
    SIFs converge visibly slower; the cost grows as (r_e/h_tip)² enriched nodes.
    Limitation: θ jumps across the whole ray behind the tip, so a crack shorter than
    about two cells (the tip supports reach past the other tip) gets a spurious
    discontinuity beyond its far tip; such cracks are not resolved by the mesh anyway.
    Cell data: (x_tip, y_tip, S).
    """

    name = "tip"
    n_functions = 4
    n_data = 3
    constant_per_cell = False
    on_boundary = False
    persistent = False  # tips are renumbered and move

    def instances(self, geo: Geometry) -> list[int]:
        return list(range(len(geo.tips())))

    @staticmethod
    def crack_scale(geo: Geometry, tip: Tip) -> float:
        """a_tip (m): the length of the tip's crack from the tip to its other end, or half
        of it if that end is a tip too (the half-length a of a Griffith crack, the depth
        a of an edge crack or of a crack from a cavity: the length of the K field)."""
        crack = geo.cracks[tip.crack]
        other = -1 if tip.end == 0 else 0
        two_tips = (crack.tip_end if other == -1 else crack.tip_start) and (tip.crack, other) not in geo.penetrated
        return crack.length / (2.0 if two_tips else 1.0)

    @staticmethod
    def radius(ctx: NodeContext, t: int) -> float:
        """The enrichment radius r_e = min(tip_radius_factor·h_tip, ½ a_tip,
        max(straight, min(2, tip_radius_factor)·h_tip)) (m) of tip t. The branch cut of θ
        is a ray behind the tip: half the crack scale keeps the disk behind the tip on the
        crack (beyond the far tip the ray is not a crack). The branch functions are the
        field of a straight crack: beyond the first kink behind the tip (``straight``, the
        straight part, ``Crack.straight_length``) they are no longer the asymptote, and on
        a path that kinks at every step (a fluid-driven tip beside a cavity, 8 tip elements
        across three kinks of 20-60°) they left Newton cycling at every Δt of a step. Nor
        do they hold across a void: the disk also stays within 0.9 of the clearance to the
        nearest cavity (at least one tip element; a tip 8 cm from a cavity had
        tip-enriched nodes in the void and Newton failed). Another crack within the disk is
        taken by the junction enrichment (``Junction``), so it does not bound it."""
        tip, h = ctx.tips[t], ctx.tip_h[t]
        geo = ctx.geo
        straight = geo.cracks[tip.crack].straight_length(tip.end)
        x = tip.position[None]
        clear = min((abs(float(c.levelset(x)[0])) for c in geo.cavities), default=np.inf)
        floor = min(2.0, ctx.tip_radius_factor) * h
        return min(ctx.tip_radius_factor * h, 0.5 * TipBranch.crack_scale(geo, tip), max(straight, floor),
                   max(0.9 * clear, h))

    @staticmethod
    def tip_node_masks(ctx: NodeContext) -> list[np.ndarray]:
        out = []
        for t, tip in enumerate(ctx.tips):
            mark = np.zeros((ctx.bg.n_owned, 1))
            c = ctx.cls.tip_cell[t]
            if 0 <= c < ctx.bg.n_owned:
                mark[c] = 1.0
            m = ctx.sum_over_support(mark)[:, 0] > 0
            # the disk: nodes at exactly r_e (a structured mesh and r_e = 8 h) are in it, and
            # each node is decided by its owner (round-off in the distance must not give a
            # ghost another answer than its owner: the space would differ across ranks)
            d = np.linalg.norm(ctx.bg.xn - tip.position, axis=1)
            disk = (d < TipBranch.radius(ctx, t) * (1 + 1e-9)).astype(float)[:, None]
            m |= node_forward(ctx.bg.imap, disk)[:, 0] > 0
            out.append(m)
        return out

    def node_masks(self, ctx: NodeContext) -> list[np.ndarray]:
        return self.tip_node_masks(ctx)

    @staticmethod
    def _polar(ctx: NodeContext, t: int, x: np.ndarray):
        tip = ctx.tips[t]  # prolong the crack beyond this tip only (not past the other one)
        phi, dphi = ctx.geo.cracks[tip.crack].signed_distance_gradient(x, extend=tip.end)
        if tip.end == 0:  # the polyline runs away from this tip: flip φ's sign
            phi, dphi = -phi, -dphi
        d = x - tip.position
        r = np.maximum(np.linalg.norm(d, axis=1), 1e-300)
        psi = d @ tip.direction
        th = np.arctan2(phi, psi)
        rho2 = np.maximum(phi**2 + psi**2, 1e-300)
        dth = (psi[:, None] * dphi - phi[:, None] * tip.direction[None, :]) / rho2[:, None]
        return r, d / r[:, None], th, dth

    def values(self, ctx: NodeContext, t: int, x: np.ndarray) -> np.ndarray:
        r, _, th, _ = self._polar(ctx, t, x)
        sr = np.sqrt(r)
        return np.column_stack([sr * np.sin(th / 2), sr * np.cos(th / 2),
                                sr * np.sin(th) * np.sin(th / 2), sr * np.sin(th) * np.cos(th / 2)])

    def gradients(self, ctx: NodeContext, t: int, x: np.ndarray) -> np.ndarray:
        r, dr, th, dth = self._polar(ctx, t, x)
        sr = np.sqrt(r)
        s2, c2, s1, c1 = np.sin(th / 2), np.cos(th / 2), np.sin(th), np.cos(th)
        a = np.column_stack([s2, c2, s1 * s2, s1 * c2]) / (2 * sr[:, None])  # ∂F/∂r
        b = sr[:, None] * np.column_stack([c2 / 2, -s2 / 2, c1 * s2 + s1 * c2 / 2, c1 * c2 - s1 * s2 / 2])
        return a[:, :, None] * dr[:, None, :] + b[:, :, None] * dth[:, None, :]

    def cell_data(self, ctx: NodeContext, t: int, x: np.ndarray) -> np.ndarray:
        tip = ctx.tips[t]
        phi = ctx.geo.cracks[tip.crack].signed_distance(x, extend=tip.end)
        S = np.where(phi > 0, 1.0, -1.0) * (-1.0 if tip.end == 0 else 1.0)
        return np.column_stack([np.broadcast_to(tip.position, (len(x), 2)), S])

    def inactive_data(self, n: int) -> np.ndarray:
        return np.tile([1e30, 1e30, 0.0], (n, 1))

    def facet_functions(self, cd, x):
        d = x - ufl.as_vector([cd[0], cd[1]])
        sr = ufl.sqrt(ufl.sqrt(ufl.dot(d, d)))
        return [cd[2] * sr, 0, 0, 0]

    def facet_values(self, cd: np.ndarray, x: np.ndarray) -> np.ndarray:
        """numpy twin of ``facet_functions`` (S√r, 0, 0, 0); an inactive cell (S = 0,
        a far-away tip) gives 0."""
        sr = np.sqrt(np.linalg.norm(x - cd[:, :2], axis=1))
        return np.column_stack([cd[:, 2] * sr, np.zeros((len(x), 3))])


class Junction(_SignKind):
    """The junction function J(x) of Eq. (7) where two cracks meet (``geometry.Junction``).

    T-junction (crack b ends on crack m, Fig. 3): J = H_b on b's side of m and 0 beyond
    it, so J takes 1, −1 and 0 in the three sub-domains of the support; with the
    Heaviside H_m of the main crack it spans every function constant in them. It
    replaces H_b at its nodes (H_b would jump along b prolonged beyond m). X-junction
    (m and b cross): J = H_m H_b, ±1 in the four quadrants, beside H_m and H_b.

    Nodes (the paper's Fig. 3): those whose support is touched by both cracks, nearer to
    this junction than to any other of the same two cracks, whose support splits into
    sub-domains that each hold more than ``Heaviside.min_area_fraction`` of its solid
    area (T: the two sides of b on its side of m; X: the four quadrants), else J would
    be nearly a combination of 1, H_m (and H_b). The sub-cells of the cut quadrature
    conform to both crack lines (``cut.subdivide_cell``), so J is constant on each."""

    name = "junction"

    def instances(self, geo: Geometry) -> list[JunctionPoint]:
        return geo.junctions()

    @staticmethod
    def regions(ctx: NodeContext, j: JunctionPoint, x: np.ndarray) -> np.ndarray:
        """Sub-domain index of points x (n, 2): T: 0 beyond the main crack, 1 and 2 on
        the branch's side with φ_b < 0 and ≥ 0; X: 2·[φ_m ≥ 0] + [φ_b ≥ 0]."""
        pm = ctx.geo.cracks[j.main].signed_distance(x) >= 0
        pb = ctx.geo.cracks[j.branch].signed_distance(x) >= 0
        if j.kind == "T":
            near = pm == (j.side > 0)
            return np.where(near, 1 + pb.astype(int), 0)
        return 2 * pm.astype(int) + pb.astype(int)

    def values(self, ctx: NodeContext, inst: JunctionPoint, x: np.ndarray) -> np.ndarray:
        r = self.regions(ctx, inst, x)
        if inst.kind == "T":
            return np.select([r == 1, r == 2], [-1.0, 1.0], 0.0)[:, None]
        return np.where((r == 0) | (r == 3), 1.0, -1.0)[:, None]  # H_m H_b

    @staticmethod
    def candidates(ctx: NodeContext, j: JunctionPoint) -> np.ndarray:
        """Nodes whose support both cracks touch, nearer to j than to any other junction
        of the same two cracks (before the area test)."""
        n = ctx.bg.n_owned
        both = np.column_stack([ctx.cls.piece[j.main][:n], ctx.cls.piece[j.branch][:n]]).astype(float)
        s = ctx.sum_over_support(both)
        ok = (s[:, 0] > 0) & (s[:, 1] > 0)
        d = np.linalg.norm(ctx.bg.xn - np.asarray(j.point), axis=1)
        for o in ctx.junctions:
            if o != j and {o.main, o.branch} == {j.main, j.branch}:
                ok &= d < np.linalg.norm(ctx.bg.xn - np.asarray(o.point), axis=1)
        return ok

    def region_areas(self, ctx: NodeContext, j: JunctionPoint, cells: np.ndarray) -> np.ndarray:
        """Solid area (m²) of each sub-domain (``regions``) in the owned background
        ``cells``: (len(cells), 3 or 4), from sub-cells conforming to both cracks."""
        nreg = 3 if j.kind == "T" else 4
        out = np.zeros((len(cells), nreg))
        cx = ctx.bg.cells_x(cells)
        for i, c in enumerate(cells):
            if ctx.cls.inside[c]:
                continue
            lines = cut.crack_lines(ctx.geo.cracks[j.main], cx[i]) + cut.crack_lines(ctx.geo.cracks[j.branch], cx[i])
            cavs = [cav for q, cav in enumerate(ctx.geo.cavities) if ctx.cls.cavity_cut[q][c]]
            sub = cut.subdivide_cell(cx[i], lines, [], cavs,
                                     cut.CutOptions(0, 0.3, cut.CutOptions.cavity_levels if cavs else 0))
            if len(sub):
                np.add.at(out[i], self.regions(ctx, j, sub.mean(axis=1)), np.abs(cut.triangle_area(sub)))
        return out

    def node_masks(self, ctx: NodeContext) -> list[np.ndarray]:
        n = ctx.bg.n_owned
        cn = ctx.bg.cell_nodes[:n]
        masks = []
        for j in ctx.junctions:
            cand = self.candidates(ctx, j)
            cells = np.nonzero(cand[cn].any(axis=1))[0]
            areas = np.zeros((n, 3 if j.kind == "T" else 4))
            areas[cells] = self.region_areas(ctx, j, cells)
            a = ctx.sum_over_support(areas)
            split = a[:, 1:] if j.kind == "T" else a
            masks.append(cand & (split.min(axis=1) > Heaviside.min_area_fraction * a.sum(axis=1)))
        return masks


REGISTRY: list = [Heaviside(), TipBranch(), Penetration(), Junction()]
