"""Enriched spaces: enrichment registry, enriched node sets, dof layout and the
prolongation P of Eq. (7).

The displacement of Eq. (7) is, with shifted enrichment,

    u(x) = Σ_I N_I u_I + Σ_kinds Σ_I N_I(x) Σ_l (F_l(x) − F_l(x_I)) a_I^l .

Each enrichment *kind* (Heaviside H, tip branch functions F_1..F_4 of Eq. (8),
penetration P of Eq. (9), ...) is an object in ``REGISTRY`` that says which nodes it
enriches, what its functions are (as UFL on the cut mesh) and what they are worth at a
node (the shift). A new kind (the T-junction J) is a new class appended to the
registry: the assembler, P and the forms loop over the registry and do not change.

Instances of a kind (one per crack, per tip, ...) whose supports touch get different
*slots*; each (kind, slot, function l) is one vector P1 field on the cut mesh, and the
instance data (H sign, tip frame) is DG0 cell data, so the UFL form only depends on
the number of slots per kind, and FFCx kernels are reused from step to step.

The cavity (void) enrichment C(x) of Eq. (7) is the integration domain itself:
sub-cells inside a cavity are dropped and nodes whose support is all inside a cavity
carry no stiffness (they are pinned by the solver); a separate b_I would be linearly
dependent on u_I on the solid part, so none is added.

P maps the background unknowns [u_std (vector P1 nodes) | enriched dofs] to the
stacked field values [u_std on the background mesh | all fields on the cut mesh]; the
shift terms −N_I F_l(x_I) are folded into P, and K = Pᵀ A P.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import basix
import basix.ufl
import numpy as np
import ufl
from dolfinx import common, fem, mesh as dmesh
from mpi4py import MPI
from petsc4py import PETSc
from scipy import sparse
from scipy.spatial import cKDTree

from dolfrac import cut
from dolfrac.layout import BlockLayout, node_forward, node_sum
from dolfrac.levelset import GEOM_TOL, Cavity, Crack, Tip

# Tags used on both meshes (boundary ids come from meshing: 1..5).
STD_REGION = 1
CUT_PLAIN = 1  # cut-mesh cells without branch functions (degree-2 quadrature)
CUT_TIP = 2  # cut-mesh cells where a branch function lives (high degree)
HF_FACE = 100  # crack faces of hydraulic fractures
NF_FACE = 101  # faces of natural fractures: crack k's are tagged nf_face(k)


def nf_face(k: int) -> int:
    """Cut-mesh facet tag of the faces of natural fracture k (its index in
    ``Geometry.cracks``), so that each NF carries its own friction parameters."""
    return NF_FACE + k


@dataclass
class Geometry:
    """All discontinuities: cracks (polylines) and cavities. ``penetrated`` maps a
    (crack, end) pair to the cavity its tip has entered."""

    cracks: list[Crack]
    cavities: list[Cavity] = field(default_factory=list)
    penetrated: dict[tuple[int, int], int] = field(default_factory=dict)

    def tips(self) -> list[Tip]:
        """The singular (enriched) tips, in a fixed order."""
        return [t for k, c in enumerate(self.cracks) for t in c.tips(k)
                if (k, t.end) not in self.penetrated]


class Background:
    """The background mesh with its vector P1 space and node geometry.

    ``xn`` (n_nodes, 2) node coordinates (owned + ghost), ``cell_nodes`` (n_cells, 3)
    nodes of the local cells (owned first), ``edge_tag`` (n_owned, 3) the boundary id
    of the cell edge opposite local node j (0 if interior).
    """

    def __init__(self, msh: dmesh.Mesh, facet_tags: dmesh.MeshTags | None):
        self.mesh = msh
        self.V = fem.functionspace(msh, ("Lagrange", 1, (2,)))
        self.imap = self.V.dofmap.index_map
        self.xn = self.V.tabulate_dof_coordinates()[:, :2].copy()
        self.cell_nodes = self.V.dofmap.list.astype(np.int64)
        self.n_owned = msh.topology.index_map(2).size_local
        self.facet_tags = facet_tags
        self.cavity_cache = cut.CavityCache()
        tdim = 2
        msh.topology.create_connectivity(1, tdim)
        msh.topology.create_connectivity(tdim, 1)
        self.edge_tag = np.zeros((self.n_owned, 3), dtype=np.int32)
        if facet_tags is not None and len(facet_tags.indices):
            fx = dmesh.entities_to_geometry(msh, 1, facet_tags.indices)
            mid = msh.geometry.x[fx][:, :, :2].mean(axis=1)
            tree = cKDTree(mid)
            cx = self.cells_x()
            emid = 0.5 * (cx[:, [1, 2, 0]] + cx[:, [2, 0, 1]])  # edge opposite node j
            h = np.sqrt(np.abs(cut.triangle_area(cx))).min()
            d, idx = tree.query(emid.reshape(-1, 2), distance_upper_bound=1e-6 * h)
            hit = np.isfinite(d)
            tags = np.zeros(len(d), dtype=np.int32)
            tags[hit] = facet_tags.values[idx[hit]]
            self.edge_tag = tags.reshape(-1, 3)

    def cells_x(self, cells: np.ndarray | None = None) -> np.ndarray:
        """Vertex coordinates (n, 3, 2) of local cells (default: the owned cells)."""
        c = np.arange(self.n_owned) if cells is None else cells
        return self.xn[self.cell_nodes[c]]

    @property
    def hmin(self) -> float:
        return float(self.mesh.comm.allreduce(np.sqrt(np.abs(cut.triangle_area(self.cells_x())).min()),
                                              op=MPI.MIN))


@dataclass
class NodeContext:
    """What node selection needs: the background, the cell classification and the
    geometry. Node sums are across ranks (``layout.node_sum``)."""

    bg: Background
    geo: Geometry
    cls: cut.CellClassification
    tips: list[Tip]
    tip_h: list[float]  # size √(2·area) of each tip's cell (m)
    tip_radius_factor: float = 2.0  # tip enrichment radius / tip_h (0: tip cell only)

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

    Nodes: those of the cell containing the tip, plus all nodes within
    ``tip_radius_factor``·h_tip of it (geometrical enrichment: with the topological
    set alone the SIFs converge visibly slower), at most half the crack length.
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
    def tip_node_masks(ctx: NodeContext) -> list[np.ndarray]:
        out = []
        for t, tip in enumerate(ctx.tips):
            mark = np.zeros((ctx.bg.n_owned, 1))
            c = ctx.cls.tip_cell[t]
            if 0 <= c < ctx.bg.n_owned:
                mark[c] = 1.0
            m = ctx.sum_over_support(mark)[:, 0] > 0
            # the branch cut of θ is a ray behind the tip: keep the geometrical set
            # within half the crack (beyond the far tip the ray is not a crack)
            radius = min(ctx.tip_radius_factor * ctx.tip_h[t], 0.5 * ctx.geo.cracks[tip.crack].length)
            m |= np.linalg.norm(ctx.bg.xn - tip.position, axis=1) < radius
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


REGISTRY: list = [Heaviside(), TipBranch(), Penetration()]


def _color(conflict: np.ndarray) -> np.ndarray:
    """Greedy colouring of instances (conflict: symmetric boolean matrix)."""
    n = len(conflict)
    color = -np.ones(n, dtype=int)
    for i in range(n):
        used = set(color[np.nonzero(conflict[i])[0]]) - {-1}
        c = 0
        while c in used:
            c += 1
        color[i] = c
    return color


def _keep_local(comm, nparts, cell_types, cells):
    from dolfinx import graph

    n = sum(len(c) for c in cells) // 3
    return graph.adjacencylist(np.full((n, 1), comm.rank, dtype=np.int32))._cpp_object


@dataclass
class Slot:
    """One (kind, slot) pair: its instances on this slot and the field indices."""

    kind: object
    slot: int
    instances: list
    masks: list[np.ndarray]
    fields: list[int]  # field index on the cut mesh, one per function l
    data_offset: int
    dof_first: np.ndarray = None  # (n_nodes,) local enriched dof of (node, this slot), -1


class EnrichedSpace:
    """The enriched space on the current level sets (rebuilt after each step).

    Owns the cut mesh ``cmesh`` (sub-cells with ``parent``), its field space ``W``
    (vector P1 with 2·n_fields components: field 0 = u_std, then one per
    (kind, slot, l)), DG0 ``cell_data`` (instance data for facet terms), the
    quadrature function ``G`` (value and gradient of every enrichment function at the
    quadrature points of each sub-cell), the tags on both meshes, the column layout of
    the background unknowns and the prolongation ``P``.
    """

    def __init__(self, bg: Background, geo: Geometry, registry: list | None = None,
                 opts: cut.CutOptions | None = None, quadrature_degree: int = 8,
                 tip_radius_factor: float = 2.0, pressure: bool = False,
                 fluid_points: list[tuple[int, np.ndarray]] = (), pressure_scale: float = 1.0,
                 holes=()):
        """``pressure``: add the fluid pressure of the HF cracks (``fluid.FluidNetwork``)
        as a last component of W and a last block of the unknowns; ``fluid_points``:
        (crack, point) pairs that must be fluid nodes (injection points);
        ``pressure_scale`` S (Pa): the pressure unknowns are p/S (see ``pressure``);
        ``holes``: (centre, radius) of meshed wellbores (``fluid.FluidNetwork``)."""
        self.bg, self.geo = bg, geo
        self.with_pressure = pressure
        self.pressure_scale = float(pressure_scale)
        self.holes = list(holes)
        self.fluid_points = [(k, np.asarray(p, float)) for k, p in fluid_points]
        self.registry = REGISTRY if registry is None else registry
        self.opts = opts or cut.CutOptions()
        self.quadrature_degree = quadrature_degree
        comm = bg.mesh.comm
        self.comm = comm
        self.tips = geo.tips()
        self.timings: dict[str, float] = {}
        t0 = time.perf_counter()
        cx = bg.cells_x()
        self.cls = cut.classify(cx, geo.cracks, geo.cavities, self.tips, bg.cavity_cache)
        area = self.cls.area
        tip_h = [comm.allreduce(np.sqrt(2 * area[c]) if 0 <= c < bg.n_owned else 0.0, op=MPI.MAX)
                 for c in self.cls.tip_cell]
        for t, hh in enumerate(tip_h):
            if hh == 0.0:
                raise ValueError(f"tip {t} at {self.tips[t].position} lies in no cell of the mesh")
        self.tip_h = tip_h
        ctx = NodeContext(bg, geo, self.cls, self.tips, tip_h, tip_radius_factor)
        self.ctx = ctx
        self._build_slots()
        self._number_enriched()
        self.timings["classify+node sets"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        self._build_cut_mesh(cx)
        self._build_fluid()
        self._build_data()
        self.timings["cut+integration mesh"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        self._build_P()
        self.timings["P"] = time.perf_counter() - t0

    # -- node sets and slots ------------------------------------------------------
    def _build_slots(self):
        """Node sets per instance; instances of a kind that enrich nodes of a common
        cell get different slots (greedy colouring, identical on every rank)."""
        self.slots: list[Slot] = []
        nf, nd = 1, 0
        cn = self.bg.cell_nodes[: self.bg.n_owned]
        for kind in self.registry:
            insts = kind.instances(self.geo)
            if not insts:
                continue
            masks = kind.node_masks(self.ctx)
            on = np.array([m[cn].any(axis=1) for m in masks], dtype=np.int32)  # (ninst, ncells)
            conflict = self.comm.allreduce(on @ on.T, op=MPI.SUM) > 0
            np.fill_diagonal(conflict, False)
            color = _color(conflict)
            for s in range(color.max() + 1):
                idx = np.nonzero(color == s)[0]
                fields = list(range(nf, nf + kind.n_functions))
                self.slots.append(Slot(kind, s, [insts[i] for i in idx], [masks[i] for i in idx], fields, nd))
                nf += kind.n_functions
                nd += kind.n_data
        self.n_fields, self.n_data = nf, nd
        self.signature = tuple((s.kind.name, s.slot) for s in self.slots)

    def _number_enriched(self):
        """Enriched dofs: each (node, slot) pair holds 2·n_functions scalar dofs,
        numbered on the node's owner; ghosts learn the owner's global number."""
        imap = self.bg.imap
        n_local = imap.size_local + imap.num_ghosts
        no = imap.size_local
        sizes = [2 * s.kind.n_functions for s in self.slots]
        on = np.zeros((n_local, len(self.slots)), dtype=bool)
        for j, s in enumerate(self.slots):
            for m in s.masks:
                on[:, j] |= m
        counts = on[:no] * np.array(sizes)[None, :] if self.slots else np.zeros((no, 0))
        n_owned_dofs = int(counts.sum())
        first_owned = (np.cumsum(counts.ravel()) - counts.ravel()).reshape(counts.shape)
        start = self.comm.exscan(n_owned_dofs) or 0
        glob = np.where(on[:no], first_owned + start, -1).astype(float)
        glob_all = node_forward(imap, np.vstack([glob, np.zeros((n_local - no, len(self.slots)))])) \
            if self.slots else np.zeros((n_local, 0))
        glob_all[no:][~on[no:]] = -1
        ghosts, owners, local_first = [], [], -np.ones((n_local, len(self.slots)), dtype=np.int64)
        local_first[:no][on[:no]] = first_owned[on[:no]]
        nxt = n_owned_dofs
        ghost_owner_node = imap.owners
        for i in range(no, n_local):
            for j in range(len(self.slots)):
                if on[i, j]:
                    g = int(glob_all[i, j])
                    local_first[i, j] = nxt
                    ghosts += range(g, g + sizes[j])
                    owners += [ghost_owner_node[i - no]] * sizes[j]
                    nxt += sizes[j]
        self.enr_imap = common.IndexMap(self.comm, n_owned_dofs, np.array(ghosts, dtype=np.int64),
                                        np.array(owners, dtype=np.int32), 7391)
        for j, s in enumerate(self.slots):
            s.dof_first = local_first[:, j]
        self.n_enriched_global = self.enr_imap.size_global

    def transfer(self, old: "EnrichedSpace", x_old: PETSc.Vec, x: PETSc.Vec) -> None:
        """x ← a solution x_old on an older space of the same background, as an
        initial guess: the standard dofs and the dofs of persistent kinds (same kind,
        instance and node on both) are copied, the others set to 0."""
        x.zeroEntries()
        xa, xo = x.array, x_old.array_r
        r, ro = x.getOwnershipRange()[0], x_old.getOwnershipRange()[0]
        n = 2 * self.bg.imap.size_local
        xa[self.columns.global_indices(0)[:n] - r] = xo[old.columns.global_indices(0)[:n] - ro]
        no = self.bg.imap.size_local
        g_new, g_old = self.columns.global_indices(1), old.columns.global_indices(1)
        for s in self.slots:
            if not getattr(s.kind, "persistent", False):
                continue
            for inst, mask in zip(s.instances, s.masks):
                for so in old.slots:
                    if so.kind.name == s.kind.name and inst in so.instances:
                        nodes = np.nonzero(mask[:no] & so.masks[so.instances.index(inst)][:no])[0]
                        k = np.arange(2 * s.kind.n_functions)
                        new_j = (s.dof_first[nodes][:, None] + k).ravel()
                        old_j = (so.dof_first[nodes][:, None] + k).ravel()
                        xa[g_new[new_j] - r] = xo[g_old[old_j] - ro]

    def enriched_nodes(self) -> dict[str, np.ndarray]:
        """Owned enriched node indices per kind name."""
        no = self.bg.imap.size_local
        out: dict[str, np.ndarray] = {}
        for s in self.slots:
            idx = np.nonzero(s.dof_first[:no] >= 0)[0]
            out[s.kind.name] = np.union1d(out.get(s.kind.name, np.empty(0, int)), idx)
        return out

    # -- cut mesh -----------------------------------------------------------------
    def _build_cut_mesh(self, cx: np.ndarray):
        bg, cls = self.bg, self.cls
        n = bg.n_owned
        enriched_cell = np.zeros(n, dtype=bool)
        for s in self.slots:
            enriched_cell |= (s.dof_first[bg.cell_nodes[:n]] >= 0).any(axis=1)
        region = enriched_cell.copy()
        for k in range(len(self.geo.cracks)):
            region |= cls.piece[k][:n]
        for c in cls.cavity_cut:
            region |= c[:n]
        for c in cls.tip_cell:
            if 0 <= c < n:
                region[c] = True
        region &= ~cls.inside[:n]
        self.region = np.nonzero(region)[0]
        splits = [(p, self.geo.cracks[k]) for k, p in self.fluid_points]
        sub = cut.build_subcells(cx, self.region, cls, self.geo.cracks, self.geo.cavities, self.tips, self.opts,
                                 bg.cavity_cache, splits)
        self.std_cells = np.nonzero(~region & ~cls.inside[:n])[0].astype(np.int32)
        comm = self.comm
        nv = len(sub.x)
        voff = comm.exscan(nv) or 0
        el = ufl.Mesh(basix.ufl.element("Lagrange", "triangle", 1, shape=(2,)))
        cells = sub.cells + voff
        self.cmesh = dmesh.create_mesh(comm, cells, el, sub.x,
                                       partitioner=_keep_local if comm.size > 1 else None)
        coff = comm.exscan(len(sub.cells)) or 0
        order = self.cmesh.topology.original_cell_index - coff
        nc = self.cmesh.topology.index_map(2).size_local
        assert nc == len(sub.cells) and np.all((order >= 0) & (order < nc)), "cut mesh cells moved rank"
        self.parent = sub.parent[order]
        self._tag_cut_mesh()

    def _tag_cut_mesh(self):
        cm = self.cmesh
        tdim = 2
        cm.topology.create_connectivity(1, 0)
        cm.topology.create_connectivity(1, 2)
        cm.topology.create_connectivity(2, 1)
        nf = cm.topology.index_map(1).size_local + cm.topology.index_map(1).num_ghosts
        fv = dmesh.entities_to_geometry(cm, 1, np.arange(nf, dtype=np.int32))
        X = cm.geometry.x[:, :2]
        p0, p1 = X[fv[:, 0]], X[fv[:, 1]]
        mid = 0.5 * (p0 + p1)
        f2c = cm.topology.connectivity(1, 2)
        ncell = np.diff(f2c.offsets)
        # a crack facet lies on the crack up to the snapping of cut.subdivide_cell
        # (relative to the longest edge of its parent cell)
        cell0 = f2c.array[f2c.offsets[:-1]]
        par_x = self.bg.cells_x(self.parent[cell0])
        h_par = np.max(np.linalg.norm(par_x - np.roll(par_x, 1, axis=1), axis=2), axis=1)
        tol = 1.01 * cut.SNAP_TOL * h_par + 1e3 * GEOM_TOL * self.bg.hmin
        facets, values = [], []
        self.crack_facets: dict[int, np.ndarray] = {}
        self.crack_facet_vertices: dict[int, np.ndarray] = {}
        f2v = cm.topology.connectivity(1, 0)
        two = ncell == 2
        cell1 = np.where(two, f2c.array[np.minimum(f2c.offsets[:-1] + 1, len(f2c.array) - 1)], cell0)
        cent = cm.geometry.x[:, :2][cm.geometry.dofmaps[0]].mean(axis=1)
        for k, crack in enumerate(self.geo.cracks):
            on = (np.abs(crack.signed_distance(mid)) < tol) & (np.abs(crack.signed_distance(p0)) < tol) \
                & (np.abs(crack.signed_distance(p1)) < tol) & two
            # ... and it separates the two sides (not a small sub-cell edge near the crack)
            cand = np.nonzero(on)[0]
            side0 = crack.signed_distance(cent[cell0[cand]]) > 0
            side1 = crack.signed_distance(cent[cell1[cand]]) > 0
            f = cand[side0 != side1]
            self.crack_facets[k] = f
            self.crack_facet_vertices[k] = np.unique(f2v.array.reshape(-1, 2)[f].ravel()) if len(f) else \
                np.empty(0, dtype=np.int64)
            facets.append(f)
            values.append(np.full(len(f), HF_FACE if crack.kind == "HF" else nf_face(k), dtype=np.int32))
        # boundary facets: exterior facets on a tagged edge of the parent cell
        ext = np.nonzero(ncell == 1)[0]
        if len(ext):
            cell_of = f2c.array[f2c.offsets[ext]]
            par = self.parent[cell_of]
            tri = self.bg.cells_x(par)
            lam = cut.barycentric(tri, np.stack([p0[ext], p1[ext]], axis=1))
            on_edge = np.all(np.abs(lam) < 1e-8, axis=1)  # (n, 3): λ_j = 0 at both ends
            has = on_edge.any(axis=1)
            j = np.argmax(on_edge, axis=1)
            tag = self.bg.edge_tag[par, j]
            sel = has & (tag > 0)
            facets.append(ext[sel])
            values.append(tag[sel])
        f = np.concatenate(facets).astype(np.int32) if facets else np.empty(0, np.int32)
        v = np.concatenate(values).astype(np.int32) if values else np.empty(0, np.int32)
        order = np.argsort(f, kind="stable")
        f, v = f[order], v[order]
        uniq, first = np.unique(f, return_index=True)
        self.cut_facet_tags = dmesh.meshtags(cm, 1, uniq, v[first])
        # background: standard region cells and boundary facets of those cells
        bgm = self.bg.mesh
        self.std_cell_tags = dmesh.meshtags(bgm, 2, self.std_cells, np.full(len(self.std_cells), STD_REGION,
                                                                               dtype=np.int32))
        ft = self.bg.facet_tags
        if ft is not None and len(ft.indices):
            bf2c = bgm.topology.connectivity(1, 2)
            is_std = np.zeros(bgm.topology.index_map(2).size_local + bgm.topology.index_map(2).num_ghosts, bool)
            is_std[self.std_cells] = True
            c0 = bf2c.array[bf2c.offsets[ft.indices]]
            keep = is_std[c0]
            self.std_facet_tags = dmesh.meshtags(bgm, 1, ft.indices[keep], ft.values[keep])
        else:
            self.std_facet_tags = dmesh.meshtags(bgm, 1, np.empty(0, np.int32), np.empty(0, np.int32))

    # -- fluid network --------------------------------------------------------------
    def _build_fluid(self):
        """The field space W, the fluid nodes of the HF cracks and the column layout
        of the unknowns [u_std | enriched (| pressure)]."""
        cm = self.cmesh
        self.W = fem.functionspace(cm, ("Lagrange", 1, (2 * self.n_fields + int(self.with_pressure),)))
        blocks = [(self.bg.imap, 2), (self.enr_imap, 1)]
        self.fluid = None
        self.p_scale = fem.Constant(cm, self.pressure_scale)
        if self.with_pressure:
            from dolfrac.fluid import FluidNetwork, arc_length

            hf = [k for k, c in enumerate(self.geo.cracks) if c.kind == "HF"]
            nc = cm.topology.index_map(2).size_local
            c2v = cm.topology.connectivity(2, 0).array.reshape(-1, 3)[:nc]
            v2d = np.zeros(cm.topology.index_map(0).size_local + cm.topology.index_map(0).num_ghosts, dtype=np.int64)
            v2d[c2v.ravel()] = self.W.dofmap.list[:nc].ravel()
            fv = {k: v2d[v] for k, v in self.crack_facet_vertices.items()}
            wx = self.W.tabulate_dof_coordinates()[:, :2]
            # crack vertices on an edge of their parent background cell: the fluid nodes
            v2c = np.zeros(len(v2d), dtype=np.int64)
            v2c[c2v.ravel()] = np.repeat(np.arange(nc), 3)
            primary = {}
            for k, v in self.crack_facet_vertices.items():
                par = self.parent[v2c[v]]
                lam = cut.barycentric(self.bg.cells_x(par), wx[v2d[v]][:, None, :])[:, 0]
                primary[k] = np.abs(lam).min(axis=1) < 1e-9
            extra = {}
            for k, p in self.fluid_points:
                extra.setdefault(k, []).append(float(arc_length(self.geo.cracks[k], p[None])[0]))
            self.fluid = FluidNetwork(self.comm, self.geo.cracks, hf, fv, wx, primary, self.bg.hmin, extra,
                                      self.holes)
            blocks.append((self.fluid.imap, 1))
        self.columns = BlockLayout(blocks)

    # -- data on the cut mesh -----------------------------------------------------
    def _build_data(self):
        """W (fields), DG0 cell data, and G = (F_e, ∂F_e/∂x, ∂F_e/∂y) for every
        enriched field e at the quadrature points: degree ``quadrature_degree`` on the
        cells where a branch function lives (tag CUT_TIP), degree 2 elsewhere
        (CUT_PLAIN: H and P are constant per sub-cell, P1 gradients constant)."""
        cm = self.cmesh
        nf = self.n_fields
        nd = max(self.n_data, 1)
        self.D = fem.functionspace(cm, ("DG", 0, (nd,)))
        self.cell_data = fem.Function(self.D, name="cell_data")
        ncell = cm.topology.index_map(2).size_local
        X = cm.geometry.x[:, :2]
        vx = X[cm.geometry.dofmaps[0][:ncell]]  # (nc, 3, 2)
        centroid = vx.mean(axis=1)
        cd = np.zeros((ncell, nd))
        on_cells = []
        self.cell_instance = -np.ones((ncell, len(self.slots)), dtype=int)
        for si, s in enumerate(self.slots):
            cols = slice(s.data_offset, s.data_offset + s.kind.n_data)
            cd[:, cols] = s.kind.inactive_data(ncell)
            for ii, (inst, m) in enumerate(zip(s.instances, s.masks)):
                on = m[self.bg.cell_nodes[self.parent]].any(axis=1)
                if on.any():
                    self.cell_instance[on, si] = ii
                    cd[on, cols] = s.kind.cell_data(self.ctx, inst, centroid[on])
                    on_cells.append((s, inst, on))
        self.cell_data.x.array.reshape(-1, nd)[self.D.dofmap.list[:ncell, 0]] = cd
        self.cell_data.x.scatter_forward()
        tip = np.zeros(ncell, dtype=bool)
        for s, _, on in on_cells:
            if not s.kind.constant_per_cell:
                tip |= on
        tags = np.where(tip, CUT_TIP, CUT_PLAIN).astype(np.int32)
        self.cut_cell_tags = dmesh.meshtags(cm, 2, np.arange(ncell, dtype=np.int32), tags)
        ne = max(nf - 1, 1)
        self.G: dict[int, fem.Function] = {}
        self.quadrature = {CUT_PLAIN: 2, CUT_TIP: self.quadrature_degree}
        for tag, deg in self.quadrature.items():
            pts, wts = basix.make_quadrature(basix.CellType.triangle, deg)
            Q = fem.functionspace(cm, basix.ufl.quadrature_element("triangle", (3 * ne,), points=pts, weights=wts))
            G = fem.Function(Q, name=f"enrichment_functions_{tag}")
            nq = len(pts)
            sel = np.nonzero(tags == tag)[0]
            xq = vx[sel, None, 0] + np.einsum("qk,ckd->cqd", pts, np.stack([vx[sel, 1] - vx[sel, 0],
                                                                              vx[sel, 2] - vx[sel, 0]], 1))
            vals = np.zeros((len(sel), nq, ne, 3))
            for s, inst, on in on_cells:
                loc = np.nonzero(on[sel])[0]
                if not len(loc):
                    continue
                e0, nfun = s.fields[0] - 1, s.kind.n_functions
                if s.kind.constant_per_cell:
                    vals[loc, :, e0:e0 + nfun, 0] = s.kind.values(self.ctx, inst, centroid[sel[loc]])[:, None, :]
                else:
                    xx = xq[loc].reshape(-1, 2)
                    vals[loc, :, e0:e0 + nfun, 0] = s.kind.values(self.ctx, inst, xx).reshape(-1, nq, nfun)
                    vals[loc, :, e0:e0 + nfun, 1:] = s.kind.gradients(self.ctx, inst, xx).reshape(-1, nq, nfun, 2)
            G.x.array.reshape(-1, 3 * ne)[Q.dofmap.list[sel].ravel()] = vals.reshape(-1, 3 * ne)
            self.G[tag] = G

    # -- prolongation -------------------------------------------------------------
    def _build_P(self):
        """P: columns = [u_std | enriched], rows = [u_std (background V) | W (cut)]."""
        bg = self.bg
        W = self.W
        bsW = W.dofmap.index_map_bs
        self.rows = BlockLayout([(bg.imap, 2), (W.dofmap.index_map, bsW)])
        col_std = self.columns.global_indices(0)
        col_enr = self.columns.global_indices(1)
        row_std = self.rows.global_indices(0)
        row_W = self.rows.global_indices(1)
        nbo = bg.imap.size_local
        R, C, V = [row_std[: 2 * nbo]], [col_std[: 2 * nbo]], [np.ones(2 * nbo)]
        # one representative cut-mesh cell per W dof
        wdm = W.dofmap.list
        nW = W.dofmap.index_map.size_local
        rep_cell = np.full(nW + W.dofmap.index_map.num_ghosts, -1)
        rep_cell[wdm.ravel()] = np.repeat(np.arange(len(wdm)), 3)
        dofs = np.arange(nW)
        cells = rep_cell[dofs]
        par = self.parent[cells]
        wx = W.tabulate_dof_coordinates()[:nW, :2]
        lam = cut.barycentric(bg.cells_x(par), wx[:, None, :])[:, 0, :]  # (nW, 3)
        nodes = bg.cell_nodes[par]  # (nW, 3)
        for k in range(2):
            for j in range(3):
                R.append(row_W[dofs * bsW + k])
                C.append(col_std[nodes[:, j] * 2 + k])
                V.append(lam[:, j])
        for s in self.slots:
            df = s.dof_first[nodes]  # (nW, 3)
            for inst, m in zip(s.instances, s.masks):
                for j in range(3):
                    sel = (df[:, j] >= 0) & m[nodes[:, j]]
                    if not sel.any():
                        continue
                    g = s.kind.values(self.ctx, inst, bg.xn[nodes[sel, j]])  # (n, nfun)
                    for li, fld in enumerate(s.fields):
                        for k in range(2):
                            col = col_enr[df[sel, j] + 2 * li + k]
                            R.append(row_W[dofs[sel] * bsW + 2 * fld + k])
                            C.append(col)
                            V.append(lam[sel, j])
                            R.append(row_W[dofs[sel] * bsW + k])
                            C.append(col)
                            V.append(-lam[sel, j] * g[:, li])
        if self.fluid is not None:
            col_p = self.columns.global_indices(2)
            for v, fdof, wgt in self.fluid.rows:
                sel = (v < nW) & (wgt != 0)
                R.append(row_W[v[sel] * bsW + 2 * self.n_fields])
                C.append(col_p[self.fluid.local[fdof[sel]]])
                V.append(wgt[sel])
        R, C, V = np.concatenate(R), np.concatenate(C), np.concatenate(V)
        r0 = self.rows.global_indices(0)[0] if nbo else self.rows._offset[self.comm.rank, 0]
        nrow = self.rows.size_local
        coo = sparse.coo_matrix((V, (R - r0, C)), shape=(nrow, self.columns.size_global)).tocsr()
        coo.sum_duplicates()
        coo.sort_indices()
        P = PETSc.Mat().createAIJ(((nrow, self.rows.size_global), (self.columns.size_local, self.columns.size_global)),
                                  csr=(coo.indptr.astype(PETSc.IntType), coo.indices.astype(PETSc.IntType), coo.data),
                                  comm=self.comm)
        P.assemble()
        self.P = P

    # -- UFL ----------------------------------------------------------------------
    def split(self, w):
        """Fields of a W-function or argument: list of 2-vectors."""
        return [ufl.as_vector([w[2 * f], w[2 * f + 1]]) for f in range(self.n_fields)]

    def pressure(self, w):
        """The fluid pressure (Pa) of a W-function or argument: S·w_p, the unknown w_p
        being p/S. With S ≈ E' the pressure unknowns are commensurate with the
        displacements (m) and, since the test function is scaled alike, the fluid
        rows of the residual with the force rows: the SNES norms, the step test
        Eq. (14) and the line search then weigh both physics (unscaled, ‖U‖ would be
        the pressure in Pa alone)."""
        return self.p_scale * w[2 * self.n_fields]

    def cell_integrals(self):
        """(tag, quadrature degree, G) of each group of cut-mesh cells: integrate a
        cut-mesh cell term as Σ term(G)·dx(tag, degree=degree)."""
        return [(tag, deg, self.G[tag]) for tag, deg in self.quadrature.items()]

    def displacement(self, w, G):
        """UFL displacement of Eq. (7) in the cut-mesh cells (G: ``cell_integrals``)."""
        fields = self.split(w)
        u = fields[0]
        for e, a in enumerate(fields[1:]):
            u = u + G[3 * e] * a
        return u

    def displacement_gradient(self, w, G):
        """∇u of Eq. (7) in the cut-mesh cells: ∇u_std + Σ_e (F_e ∇a_e + a_e ⊗ ∇F_e)."""
        fields = self.split(w)
        g = ufl.grad(fields[0])
        for e, a in enumerate(fields[1:]):
            dF = ufl.as_vector([G[3 * e + 1], G[3 * e + 2]])
            g = g + G[3 * e] * ufl.grad(a) + ufl.outer(a, dF)
        return g

    def facet_displacement(self, w, side: str | None, boundary: bool = False):
        """Displacement on one side ('+'/'-') of a crack facet, or (``boundary``,
        side None) on an exterior facet, where only kinds with ``on_boundary`` count.
        The expression is built unrestricted and restricted as a whole, so that
        ``ufl.grad`` can be taken of ``facet_displacement(w, None)``."""
        fields = self.split(w)
        x = ufl.SpatialCoordinate(self.cmesh)
        cd = self.cell_data
        u = fields[0]
        for s in self.slots:
            if boundary and not s.kind.on_boundary:
                continue
            cds = [cd[s.data_offset + i] for i in range(s.kind.n_data)]
            for F, fld in zip(s.kind.facet_functions(cds, x), s.fields):
                if not (isinstance(F, int) and F == 0):
                    u = u + F * fields[fld]
        return u(side) if side else u

    def jump(self, w):
        """u('+') − u('-') on crack facets."""
        return self.facet_displacement(w, "+") - self.facet_displacement(w, "-")

    # -- pointwise evaluation (output, verification) -------------------------------
    def evaluate_cut(self, w: fem.Function, cells: np.ndarray, x: np.ndarray):
        """u (n, 2) and ∇u (n, 2, 2) of Eq. (7) at points x (n, 2) inside the local
        cut-mesh cells ``cells`` (n,), evaluated exactly (numpy, no quadrature)."""
        cm = self.cmesh
        vx = cm.geometry.x[:, :2][cm.geometry.dofmaps[0][cells]]  # (n, 3, 2)
        lam = cut.barycentric(vx, x[:, None, :])[:, 0, :]  # (n, 3)
        bsW = self.W.dofmap.index_map_bs
        wv = w.x.array.reshape(-1, bsW)[self.W.dofmap.list[cells]][..., : 2 * self.n_fields]  # (n, 3, 2nf)
        T = np.stack([vx[:, 1] - vx[:, 0], vx[:, 2] - vx[:, 0]], axis=2)  # (n, 2, 2)
        dlam = np.linalg.solve(np.transpose(T, (0, 2, 1)), np.array([[-1.0, 1.0, 0.0], [-1.0, 0.0, 1.0]])[None])
        fv = wv.reshape(len(cells), 3, self.n_fields, 2)
        val = np.einsum("nj,njfk->nfk", lam, fv)  # (n, nf, 2)
        grad = np.einsum("ndj,njfk->nfkd", dlam, fv)  # (n, nf, 2, 2): ∂(a_f)_k/∂x_d
        u, g = val[:, 0].copy(), grad[:, 0].copy()
        cent = vx.mean(axis=1)
        for si, s in enumerate(self.slots):
            for ii, inst in enumerate(s.instances):
                on = self.cell_instance[cells, si] == ii
                if not on.any():
                    continue
                if s.kind.constant_per_cell:
                    F = s.kind.values(self.ctx, inst, cent[on])
                    dF = np.zeros(F.shape + (2,))
                else:
                    F = s.kind.values(self.ctx, inst, x[on])
                    dF = s.kind.gradients(self.ctx, inst, x[on])
                for li, fld in enumerate(s.fields):
                    a, da = val[on, fld], grad[on, fld]
                    u[on] += F[:, li, None] * a
                    g[on] += F[:, li, None, None] * da + a[:, :, None] * dF[:, li, None, :]
        return u, g

    def evaluate(self, w: fem.Function, u_bg: fem.Function, x: np.ndarray):
        """u and ∇u at arbitrary points (n, 2) owned by this rank's cells; NaN where
        a point is in no local cell or inside a cavity."""
        from dolfinx import geometry

        n = len(x)
        u = np.full((n, 2), np.nan)
        g = np.full((n, 2, 2), np.nan)
        bgm = self.bg.mesh
        x3 = np.column_stack([x, np.zeros(n)])
        tree = geometry.bb_tree(bgm, 2, entities=np.arange(self.bg.n_owned, dtype=np.int32))
        coll = geometry.compute_colliding_cells(bgm, geometry.compute_collisions_points(tree, x3), x3)
        in_region = np.zeros(self.bg.n_owned, dtype=bool)
        in_region[self.region] = True
        sub_of = {}
        for c, p in enumerate(self.parent):
            sub_of.setdefault(int(p), []).append(c)
        cm = self.cmesh
        CX = cm.geometry.x[:, :2][cm.geometry.dofmaps[0]]
        std_pts, std_cells, cut_pts, cut_cells = [], [], [], []
        for i in range(n):
            cand = coll.links(i)
            if len(cand) == 0:
                continue
            c = int(cand[0])
            if not in_region[c]:
                if not self.cls.inside[c]:
                    std_pts.append(i)
                    std_cells.append(c)
                continue
            subs = np.array(sub_of.get(c, []), dtype=int)
            if len(subs):
                lam = cut.barycentric(CX[subs], np.broadcast_to(x[i], (len(subs), 1, 2)).copy())[:, 0]
                hit = np.nonzero(np.all(lam >= -1e-10, axis=1))[0]
                if len(hit):
                    cut_pts.append(i)
                    cut_cells.append(subs[hit[0]])
        if std_pts:
            idx, cells = np.array(std_pts), np.array(std_cells)
            vx = self.bg.cells_x(cells)
            lam = cut.barycentric(vx, x[idx][:, None, :])[:, 0]
            uv = u_bg.x.array.reshape(-1, 2)[self.bg.cell_nodes[cells]]  # (n, 3, 2)
            T = np.stack([vx[:, 1] - vx[:, 0], vx[:, 2] - vx[:, 0]], axis=2)
            dlam = np.linalg.solve(np.transpose(T, (0, 2, 1)), np.array([[-1.0, 1.0, 0.0], [-1.0, 0.0, 1.0]])[None])
            u[idx] = np.einsum("nj,njk->nk", lam, uv)
            g[idx] = np.einsum("ndj,njk->nkd", dlam, uv)
        if cut_pts:
            idx = np.array(cut_pts)
            u[idx], g[idx] = self.evaluate_cut(w, np.array(cut_cells), x[idx])
        return u, g
