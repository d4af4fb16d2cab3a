"""The enriched space of Eq. (7): node sets per enrichment instance, the dof layout of the
unknowns, the fields of the cut mesh and the prolongation P.

With shifted enrichment the displacement is

    u(x) = Σ_I N_I u_I + Σ_kinds Σ_I N_I(x) Σ_l (F_l(x) − F_l(x_I)) a_I^l .

Instances of a kind (one per crack, per tip, ...) whose supports touch get different
*slots*; each (kind, slot, function l) is one vector P1 field on the cut mesh (W),
and the instance data (H sign, tip frame) is DG0 cell data, so the UFL forms only
depend on the number of slots per kind and FFCx kernels are reused from step to step.

P maps the unknowns [u_std (vector P1 nodes) | enriched dofs (| fluid pressure)] to the
stacked field values [u_std on the background mesh | all fields on the cut mesh]; the
shift terms −N_I F_l(x_I) are folded into P, and K = Pᵀ A P (the dolfinx_mpc pattern
u = P ũ applied to enrichment). The UFL of Eq. (7) on W is in ``fields``, pointwise
evaluation in ``evaluate``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import basix
import basix.ufl
import numpy as np
from dolfinx import common, fem, mesh as dmesh
from mpi4py import MPI
from petsc4py import PETSc
from scipy import sparse

from dolfrac.xfem import cut, intmesh
from dolfrac.xfem.background import Background
from dolfrac.xfem.geometry import Geometry
from dolfrac.xfem.kinds import (CUT_COPY, CUT_PLAIN, CUT_STD, CUT_TIP, REGISTRY, STD_REGION, TIP_RADIUS_FACTOR,
                                 NodeContext, face_tag)
from dolfrac.xfem.layout import BlockLayout, node_forward

O2_MAX_FIELDS = 6  # one crack: u_std, Heaviside, four branch functions (``jit_options``)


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

    Owns the integration mesh ``imesh`` (``intmesh.IntegrationMesh``: the cut mesh
    ``cmesh`` of sub-cells with their ``parent`` cells, and the tags of both meshes),
    the field space ``W`` on it (vector P1 with 2·n_fields components: field 0 = u_std,
    then one per (kind, slot, l), and the pressure last when there is a fluid), DG0
    ``cell_data`` (instance data for facet terms), the quadrature functions ``G`` (value
    and gradient of every enrichment function at the quadrature points of each
    sub-cell), the named layout of the unknowns ``columns`` ("u", "enriched", "p") and
    the prolongation ``P``.
    """

    def __init__(self, bg: Background, geo: Geometry, registry: list | None = None,
                 opts: cut.CutOptions | None = None, quadrature_degree: int = 8,
                 tip_radius_factor: float = TIP_RADIUS_FACTOR, pressure: bool = False,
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
        n = bg.n_owned
        enriched_cell = np.zeros(n, dtype=bool)
        for s in self.slots:
            enriched_cell |= (s.dof_first[bg.cell_nodes[:n]] >= 0).any(axis=1)
        splits = [(p, geo.cracks[k]) for k, p in self.fluid_points]
        self.imesh = intmesh.build(bg, geo, self.cls, self.tips, enriched_cell, self.opts, splits)
        self._build_fields_space()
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
        xa[self.columns.owned("u") - r] = xo[old.columns.owned("u") - ro]
        no = self.bg.imap.size_local
        g_new, g_old = self.columns.indices("enriched"), old.columns.indices("enriched")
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

    @property
    def cmesh(self) -> dmesh.Mesh:
        """The integration (cut) mesh."""
        return self.imesh.mesh

    @property
    def parent(self) -> np.ndarray:
        """The local background cell of each sub-cell of the cut mesh."""
        return self.imesh.parent

    @property
    def jit_options(self) -> dict:
        """FFCx/CFFI options for the forms on this space: the kernels of the cut mesh
        grow with the square of the number of fields, and beyond ``O2_MAX_FIELDS`` gcc -O2
        takes minutes per form (tens of seconds at -O0, for kernels ~5× slower): such
        spaces (several cracks whose enrichments touch) compile at -O0."""
        return {"cffi_extra_compile_args": ["-O0", "-g0"]} if self.n_fields > O2_MAX_FIELDS else {}

    @property
    def hf_tags(self) -> tuple[int, ...]:
        """The face tags of the hydraulic fractures (``kinds.face_tag``)."""
        return tuple(face_tag(k) for k, c in enumerate(self.geo.cracks) if c.kind == "HF")

    def void_dofs(self) -> np.ndarray:
        """Global indices (owned) of the unknowns without stiffness: the standard and
        enriched dofs of the nodes whose support lies entirely inside cavities (all
        their cells have no solid part, ``cut.CellClassification``)."""
        bg = self.bg
        solid = (self.cls.solid_area[: bg.n_owned] > 0).astype(float)[:, None]
        no = bg.imap.size_local
        void = np.nonzero(self.ctx.sum_over_support(solid)[:no, 0] == 0)[0]
        return self.node_dofs(void, (0, 1))

    def node_dofs(self, nodes: np.ndarray, comps=(0, 1)) -> np.ndarray:
        """Global indices of the unknowns of owned background ``nodes`` in the
        displacement components ``comps``: the standard dof and, where the node is
        enriched, its enriched dofs of that component (every function l)."""
        nodes = np.asarray(nodes, dtype=np.int64)
        nodes = nodes[nodes < self.bg.imap.size_local]
        std, enr = self.columns.indices("u"), self.columns.indices("enriched")
        out = [np.empty(0, np.int64)]
        for k in comps:
            out.append(std[2 * nodes + k])
            for s in self.slots:
                first = s.dof_first[nodes]
                first = first[first >= 0]
                for li in range(s.kind.n_functions):
                    out.append(enr[first + 2 * li + k])
        return np.unique(np.concatenate(out)).astype(PETSc.IntType)

    # -- fields and unknowns -----------------------------------------------------------
    def _build_fields_space(self):
        """The field space W, the fluid nodes of the HF cracks and the named layout of
        the unknowns: "u" (standard), "enriched" (| "p", pressure)."""
        cm = self.cmesh
        self.W = fem.functionspace(cm, ("Lagrange", 1, (2 * self.n_fields + int(self.with_pressure),)))
        blocks = {"u": (self.bg.imap, 2), "enriched": (self.enr_imap, 1)}
        self.fluid = None
        self.p_scale = fem.Constant(cm, self.pressure_scale)
        if self.with_pressure:
            from dolfrac.xfem.fluid import FluidNetwork

            hf = [k for k, c in enumerate(self.geo.cracks) if c.kind == "HF"]
            nc = cm.topology.index_map(2).size_local
            c2v = cm.topology.connectivity(2, 0).array.reshape(-1, 3)[:nc]
            v2d = np.zeros(cm.topology.index_map(0).size_local + cm.topology.index_map(0).num_ghosts, dtype=np.int64)
            v2d[c2v.ravel()] = self.W.dofmap.list[:nc].ravel()
            fv = {k: v2d[v] for k, v in self.imesh.crack_facet_vertices.items()}
            wx = self.W.tabulate_dof_coordinates()[:, :2]
            # crack vertices on an edge of their parent background cell: the fluid nodes
            v2c = np.zeros(len(v2d), dtype=np.int64)
            v2c[c2v.ravel()] = np.repeat(np.arange(nc), 3)
            primary = {}
            for k, v in self.imesh.crack_facet_vertices.items():
                par = self.parent[v2c[v]]
                lam = cut.barycentric(self.bg.cells_x(par), wx[v2d[v]][:, None, :])[:, 0]
                primary[k] = np.abs(lam).min(axis=1) < 1e-9
            extra = {}
            for k, p in self.fluid_points:
                extra.setdefault(k, []).append(float(self.geo.cracks[k].arc_length(p[None])[0]))
            joints = [j.point for j in self.geo.junctions() if j.main in hf and j.branch in hf]
            for q in joints:  # a node of both cracks at their junction
                for k in hf:
                    c = self.geo.cracks[k]
                    if abs(c.signed_distance(np.array([q]))[0]) <= 1e-9 * self.bg.hmin:
                        extra.setdefault(k, []).append(float(c.arc_length(np.array([q]))[0]))
            self.fluid = FluidNetwork(self.comm, self.geo.cracks, hf, fv, wx, primary, self.bg.hmin, extra,
                                      self.holes, joints, owned_vertices=self.W.dofmap.index_map.size_local)
            blocks["p"] = (self.fluid.imap, 1)
        self.columns = BlockLayout(blocks)

    # -- data on the cut mesh -----------------------------------------------------
    def _build_data(self):
        """W (fields), DG0 cell data, and G = (F_e, ∂F_e/∂x, ∂F_e/∂y) for every
        enriched field e at the quadrature points: degree ``quadrature_degree`` on the
        cells where a branch function lives (tag CUT_TIP), degree 2 elsewhere
        (CUT_PLAIN: H and P are constant per sub-cell, P1 gradients constant). The
        sub-cells of parents without enriched nodes (CUT_STD: cut by a cavity only)
        have no G: u = u_std there (most sub-cells of a cavity's boundary; the full
        kernel over them was 80 % of the cut-mesh assembly), and the elasticity of
        their parents is integrated on the background (``_solid_parents``)."""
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
        enriched = (self.cell_instance >= 0).any(axis=1)
        tags = np.where(tip, CUT_TIP, np.where(enriched, CUT_PLAIN, CUT_STD))
        tags = np.where(self.imesh.own, tags, CUT_COPY).astype(np.int32)
        self.cut_cell_tags = dmesh.meshtags(cm, 2, np.arange(ncell, dtype=np.int32), tags)
        self._solid_parents(tags, vx)
        ne = max(nf - 1, 1)
        self.G: dict[int, fem.Function] = {}
        self.quadrature = {CUT_PLAIN: 2, CUT_TIP: self.quadrature_degree, CUT_STD: 2}
        for tag in (CUT_PLAIN, CUT_TIP):
            deg = self.quadrature[tag]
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

    def _solid_parents(self, tags: np.ndarray, vx: np.ndarray) -> None:
        """The parents of the CUT_STD sub-cells (cut by cavities alone: no enriched node,
        so u is P1 over the whole parent and ε constant) are integrated on the
        background mesh, weighted by their solid fraction χ = Σ|sub-cells|/|parent|
        (exact for any law σ(ε): the integrand is constant over the parent). They are
        tagged CUT_STD in ``imesh.std_cell_tags``; ``solid_fraction`` is χ (DG0 on the
        background). The sub-cells stay on the cut mesh for outputs and SIF domains."""
        bg = self.bg
        par = self.parent[tags == CUT_STD]
        cells = np.unique(par)
        area = np.bincount(par, np.abs(cut.triangle_area(vx[tags == CUT_STD])), minlength=bg.n_owned)
        D = fem.functionspace(bg.mesh, ("DG", 0))
        self.solid_fraction = fem.Function(D, name="solid_fraction")
        self.solid_fraction.x.array[D.dofmap.list[cells, 0]] = area[cells] / self.cls.area[cells]
        self.solid_fraction.x.scatter_forward()
        std = self.imesh.std_cells
        idx = np.concatenate([std, cells]).astype(np.int32)
        val = np.concatenate([np.full(len(std), STD_REGION), np.full(len(cells), CUT_STD)]).astype(np.int32)
        order = np.argsort(idx)
        self.imesh.std_cell_tags = dmesh.meshtags(bg.mesh, 2, idx[order], val[order])

    # -- prolongation -------------------------------------------------------------
    def _build_P(self):
        """P: columns = [u_std | enriched], rows = [u_std (background V) | W (cut)]."""
        bg = self.bg
        W = self.W
        bsW = W.dofmap.index_map_bs
        self.rows = BlockLayout({"u": (bg.imap, 2), "cut": (W.dofmap.index_map, bsW)})
        col_std = self.columns.indices("u")
        col_enr = self.columns.indices("enriched")
        row_std = self.rows.indices("u")
        row_W = self.rows.indices("cut")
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
                # the shift F(x_I) of each node, evaluated once, by its owner: at a node on
                # a crack (a node row) F(x_I) takes the sign of round-off in φ, which differs
                # between batches of points; evaluated per row of P, the shifted function of
                # one node was not one function (K_I 17 % low on 2 ranks)
                shift = np.zeros((len(bg.xn), s.kind.n_functions))
                mine = np.nonzero(m[:nbo])[0]
                shift[mine] = s.kind.values(self.ctx, inst, bg.xn[mine])
                shift = node_forward(bg.imap, shift)
                for j in range(3):
                    sel = (df[:, j] >= 0) & m[nodes[:, j]]
                    if not sel.any():
                        continue
                    g = shift[nodes[sel, j]]  # (n, nfun)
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
            col_p = self.columns.indices("p")
            for v, fdof, wgt in self.fluid.rows:
                sel = (v < nW) & (wgt != 0)
                R.append(row_W[v[sel] * bsW + 2 * self.n_fields])
                C.append(col_p[self.fluid.local[fdof[sel]]])
                V.append(wgt[sel])
        R, C, V = np.concatenate(R), np.concatenate(C), np.concatenate(V)
        r0 = self.rows.first
        nrow = self.rows.size_local
        coo = sparse.coo_matrix((V, (R - r0, C)), shape=(nrow, self.columns.size_global)).tocsr()
        coo.sum_duplicates()
        coo.sort_indices()
        P = PETSc.Mat().createAIJ(((nrow, self.rows.size_global), (self.columns.size_local, self.columns.size_global)),
                                  csr=(coo.indptr.astype(PETSc.IntType), coo.indices.astype(PETSc.IntType), coo.data),
                                  comm=self.comm)
        P.assemble()
        self.P = P

