"""The quasi-static XFEM elasticity model: background mesh + material + loads + BCs.

``ElasticModel.solve(geometry)`` builds the enriched space on the current level sets,
the UFL residuals (``forms.elasticity``), the monolithic SNES (``solver``) and solves;
``ElasticModel.sifs`` evaluates K_I, K_II (and J) at every tip over three domain radii.
The constitutive law is a factory ``constitutive(E, nu, plane) -> sigma(eps)``
(default ``forms.elasticity.linear_elastic``): pass another one to experiment.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import basix.ufl
import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from dolfrac import solver as slv
from dolfrac.forms import elasticity as el
from dolfrac.forms.contact import ContactLaws, FaceContact
from dolfrac.forms.sif import SIFEvaluator
from dolfrac.meshing import MeshData
from dolfrac.xfem import cut, evaluate
from dolfrac.xfem.background import Background
from dolfrac.xfem.geometry import Geometry
from dolfrac.xfem.kinds import TIP_RADIUS_FACTOR, TipBranch
from dolfrac.xfem.space import EnrichedSpace


SIF_MIN_CELLS = 8.0  # the default SIF domain radius in tip elements, at least (``sif_domain_radius``)


@dataclass(frozen=True)
class Constraint:
    """Zero displacement of components ``comps`` (0: x, 1: y) on boundary ``boundary``
    (a facet tag id) or at the node nearest to ``point``."""

    comps: tuple[int, ...]
    boundary: int | None = None
    point: tuple[float, float] | None = None


@dataclass
class State:
    """A solved state: enriched space, fields, and the problem that produced them."""

    es: EnrichedSpace
    u_bg: fem.Function
    w: fem.Function
    problem: slv.EnrichedProblem
    sigma_bg: Callable
    sigma_cut: Callable
    timings: dict = field(default_factory=dict)
    sif_evaluator: SIFEvaluator | None = None  # built on the first ``sifs`` (its forms serve every re-solve)
    contact: FaceContact | None = None  # the contact law on crack faces the state was solved with


class ElasticModel:
    """Linear elastic rock on a background mesh, under ``loads`` and ``constraints``."""

    def __init__(self, md: MeshData, material: el.Material, loads: el.Loads,
                 constraints: list[Constraint], constitutive: Callable = el.linear_elastic,
                 petsc_options: dict | None = None, prefix: str = "dolfrac_",
                 cut_options: cut.CutOptions | None = None, tip_radius_factor: float = TIP_RADIUS_FACTOR,
                 quadrature_degree: int = 8, sif_radius: float | None = None):
        """``tip_radius_factor``: the tip enrichment radius in tip elements
        (``kinds.TipBranch.radius``); ``sif_radius``: the largest interaction-integral
        domain radius (m) before the caps of ``sif_domain_radius`` (None: the crack
        scale a_tip of each tip)."""
        if sif_radius is not None and not (np.isfinite(sif_radius) and sif_radius > 0):
            raise ValueError(f"sif_radius must be a length > 0 (m) or None (got {sif_radius!r})")
        self.sif_radius = sif_radius
        self.md, self.material, self.loads = md, material, loads
        self.bg = Background(md.mesh, md.facet_tags)
        self.constitutive = constitutive
        self.petsc_options, self.prefix = petsc_options or {}, prefix
        self.cut_options = cut_options or cut.CutOptions()
        self.tip_radius_factor = tip_radius_factor
        self.quadrature_degree = quadrature_degree
        self.boundary_ids = sorted(set(md.boundary_ids.values()))
        self.constrained_nodes = self._constrained_nodes(constraints)
        m = self.bg.mesh
        self.sigma_bg = constitutive(fem.Constant(m, material.E), fem.Constant(m, material.nu), material.plane)
        self.lc_bg = el.LoadConstants.create(m, loads, self.boundary_ids)
        self._affine: bool | None = None  # is the elastic law affine (``with_face_terms``)?
        # the contact laws of the crack faces (natural fractures, closed HF faces) that the
        # run strategies solve with (``driver.setup`` sets them from the case)
        self.contact = ContactLaws()

    def _constrained_nodes(self, constraints: list[Constraint]) -> list[np.ndarray]:
        """Local node indices constrained in x and in y."""
        V, comm = self.bg.V, self.bg.mesh.comm
        out = [[], []]
        no = self.bg.imap.size_local
        for c in constraints:
            if c.boundary is not None:
                facets = self.md.facet_tags.find(c.boundary)
                nodes = fem.locate_dofs_topological(V, 1, facets)
            else:
                d = np.linalg.norm(self.bg.xn[:no] - np.asarray(c.point), axis=1)
                dmin = d.min() if no else np.inf
                best = comm.allreduce((dmin, comm.rank), op=MPI.MINLOC)
                nodes = np.array([int(np.argmin(d))]) if comm.rank == best[1] else np.empty(0, int)
            for k in c.comps:
                out[k].append(np.asarray(nodes, dtype=np.int64))
        return [np.unique(np.concatenate(o)) if o else np.empty(0, np.int64) for o in out]

    def constrained_dofs(self, es: EnrichedSpace) -> np.ndarray:
        """Global indices of the unknowns held at zero by the constraints: the standard
        dof and, where the node is enriched, its enriched dofs of that component, so
        that u_k = 0 holds along a constrained boundary also where a crack meets it
        (the enrichment functions do not vanish there)."""
        return np.union1d(*(es.node_dofs(n, (k,)) for k, n in enumerate(self.constrained_nodes)))

    def space(self, geo: Geometry) -> EnrichedSpace:
        return EnrichedSpace(self.bg, geo, opts=self.cut_options, quadrature_degree=self.quadrature_degree,
                                 tip_radius_factor=self.tip_radius_factor)

    def fields(self, es: EnrichedSpace):
        """The unknown fields and the residuals of Eq. (5) on ``es``:
        (u_bg, w, sigma_cut, F_bg, F_cut), the cut-mesh law and loads as Constants."""
        cm, mat = es.cmesh, self.material
        sigma_cut = self.constitutive(fem.Constant(cm, mat.E), fem.Constant(cm, mat.nu), mat.plane)
        lc_cut = el.LoadConstants.create(cm, self.loads, self.boundary_ids)
        u_bg, w = fem.Function(self.bg.V, name="u"), fem.Function(es.W, name="w")
        F_bg, F_cut = el.residuals(es, u_bg, w, self.sigma_bg, sigma_cut, self.loads, self.lc_bg, lc_cut)
        return u_bg, w, sigma_cut, F_bg, F_cut

    def solve(self, geo: Geometry, face_terms: FaceContact | None = None) -> State:
        """Build the enriched system on ``geo`` and solve it (SolveError on failure).
        ``face_terms``: the contact law on crack faces (``forms.contact.FaceContact``:
        penalty contact and Coulomb friction of natural fractures and closed
        hydraulic-fracture faces), a nonlinear face term ``face_terms(es, w, z, dS)``
        (test z): then Newton, with the affine elasticity's Jacobian assembled once;
        its tractions load the faces in the interaction integral (``sifs``)."""
        t = {}
        t0 = time.perf_counter()
        es = self.space(geo)
        t["cut+space+P"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        u_bg, w, sigma_cut, F_bg, F_cut = self.fields(es)
        pinned = self.constrained_dofs(es)
        F_faces = None
        if face_terms is not None:
            F_cut, F_faces = self.with_face_terms(F_bg, u_bg, F_cut, w,
                                                  face_terms(es, w, ufl.TestFunction(es.W), el.cut_measures(es)[2]))
        problem = slv.EnrichedProblem(es, F_bg, F_cut, u_bg, w, petsc_options_prefix=self.prefix, F_faces=F_faces,
                                      constraints=slv.Constraints(pinned), petsc_options=self.petsc_options,
                                      linear=face_terms is None, source=self.point_source(es))
        t["forms+assembly"] = time.perf_counter() - t0
        problem.solve()
        return State(es, u_bg, w, problem, self.sigma_bg, sigma_cut, t, contact=face_terms)

    def point_source(self, es: EnrichedSpace) -> PETSc.Vec | None:
        """The point forces of ``loads.point_forces`` as the source s of ``EnrichedProblem``
        (None without any): s = −Pᵀ f with f the nodal forces on the stacked rows, the
        work F·δu(x_p) of each force F (N/m) at x_p through the displacement basis there:
        f_(I,k) = N_I(x_p) F_k on the background P1 rows in a standard-region cell (exact
        for P1), and on the cut-mesh rows of the sub-cell holding x_p in the cut region,
        N_j(x_p) F_k on the standard field and N_j(x_p) F_e(x_p) F_k on each enriched
        field e (Eq. (7), the field the forms integrate), so that the enriched dofs of
        nodes near the point get their share. Each force is taken by one rank."""
        forces = self.loads.point_forces
        if not forces:
            return None
        comm = es.comm
        x = np.array([p for p, _ in forces], float)
        F = np.array([f for _, f in forces], float)
        rows, weights, found = _point_rows(es, x)
        mine = np.where(found, comm.rank, comm.size).astype(np.int32)
        owner = np.empty_like(mine)
        comm.Allreduce(mine, owner, op=MPI.MIN)
        missing = np.nonzero(owner == comm.size)[0]
        if len(missing):
            i = int(missing[0])
            raise ValueError(f"load[{i}].point: {x[i].tolist()} lies in no solid cell of the mesh "
                             "(inside a hole or cavity, or off the mesh)")
        f = es.P.createVecLeft()
        f.zeroEntries()
        for i in np.nonzero(owner == comm.rank)[0]:
            for k in range(2):
                f.setValues(rows[i][k].astype(PETSc.IntType), weights[i] * F[i, k], addv=PETSc.InsertMode.ADD_VALUES)
        f.assemble()
        s = es.P.createVecRight()
        es.P.multTranspose(f, s)
        s.scale(-1.0)
        f.destroy()
        return s

    def with_face_terms(self, F_bg, u_bg, F_cut, w, F_faces):
        """(F_cut, F_faces) for ``EnrichedProblem``: the nonlinear face terms kept
        apart when the elastic law is affine (checked once per model: the law is the
        same on every geometry), so that its Jacobian is assembled once; else merged."""
        if self._affine is None:
            self._affine = slv.is_affine(F_bg, u_bg) and slv.is_affine(F_cut, w)
        return (F_cut, F_faces) if self._affine else (F_cut + F_faces, None)

    def sifs(self, state: State, radii: tuple[float, ...] = (0.6, 0.8, 1.0)) -> list[dict]:
        """K_I, K_II (Pa·m^½), T (Pa, ``SIFEvaluator.evaluate``) and J (J/m²) at each tip for the domain radii
        R = f·R_max (f in ``radii``), R_max from ``sif_domain_radius``. The reported K
        is that of the largest radius; ``spread`` is the largest relative deviation of
        K_I between the radii (path independence)."""
        es = state.es
        if state.sif_evaluator is None:
            state.sif_evaluator = SIFEvaluator(es, self.material, state.u_bg, state.w, state.sigma_bg,
                                               state.sigma_cut, pressures=self.loads.pressures,
                                               contact=state.contact)
        ev = state.sif_evaluator
        faces = ev.contact_faces()
        out = []
        for t, tip in enumerate(es.tips):
            R_max = self.sif_domain_radius(es.geo, tip, es.tip_h[t])
            rows = ev.evaluate(tip, [f * R_max for f in radii], es.tip_h[t], faces)
            KI = np.array([r["KI"] for r in rows])
            ref = max(abs(KI[-1]), 1e-300)
            out.append({"tip": t, "crack": tip.crack, "end": tip.end, "position": tip.position.tolist(),
                        "direction": tip.direction.tolist(), "KI": rows[-1]["KI"], "KII": rows[-1]["KII"],
                        "T": rows[-1]["T"],
                        "J": rows[-1]["J"], "J_from_K": rows[-1]["J_from_K"],
                        "spread": float(np.abs(KI - KI[-1]).max() / ref), "radii": rows})
        return out

    def face_pressure(self, state: State, tip) -> float:
        """The pressure (Pa) on the faces of ``tip``'s crack at the tip: the fluid
        pressure there in a fluid-driven state, else the crack's pressure load."""
        if state.es.with_pressure:
            return evaluate.face_pressure(state.es, state.w, tip.crack, tip.position)
        return float(self.loads.pressures.get(tip.crack, 0.0))

    def sif_domain_radius(self, geo: Geometry, tip, h: float) -> float:
        """The largest interaction-integral domain radius R_max (m) of ``tip``, whose
        cell has the size h (m):

            R_max = min(R_0, 0.9·clearance, max(0.9·straight, 2h)),

        R_0 = ``sif_radius``, or by default max(a_tip, 8h): the crack scale a_tip
        (``kinds.TipBranch.crack_scale``: the half-length of a crack with two tips, the
        depth of an edge crack or of a crack from a cavity), but at least
        ``SIF_MIN_CELLS`` tip elements on meshes too coarse for the crack (there K is a
        few % off anyway; with R = a = 4h the K_I of a crack 1e-7 h off a grid line
        differed by 0.31 % from the one on it). The clearance is the distance to the
        nearest other discontinuity (``_clearance``); the straight part behind the tip
        (to the first kink) keeps the faces in the disk straight, as the auxiliary
        fields assume, but not below 2h.

        The domain has a fixed size in metres once h < a_tip/8: with R ∝ h (before,
        10h) the disk held the same elements on every mesh and the error of K did not
        fall under refinement; with R = a_tip the worst K_I error falls 2–3.2× from
        h = a/15 to a/30 and 1.3–4.8× from a/30 to a/60 on the problems of
        ``verification.SIF_PROBLEMS`` (README, "SIF convergence")."""
        R0 = self.sif_radius if self.sif_radius is not None else max(TipBranch.crack_scale(geo, tip),
                                                                      SIF_MIN_CELLS * h)
        straight = geo.cracks[tip.crack].straight_length(tip.end)
        return min(R0, 0.9 * self._clearance(geo, tip), max(0.9 * straight, 2.0 * h))

    def _clearance(self, geo: Geometry, tip) -> float:
        """Distance (m) from the tip to the nearest other discontinuity: a cavity, another
        crack, the outer boundary, a meshed hole, or the length of its own crack."""
        p = tip.position
        d = [geo.cracks[tip.crack].length]
        for cav in geo.cavities:
            d.append(abs(cav.levelset(p[None])[0]))
        for k, c in enumerate(geo.cracks):
            if k != tip.crack:
                d.append(abs(c.signed_distance(p[None])[0]))
        x0, y0, x1, y1 = self.md.bounds
        d += [p[0] - x0, x1 - p[0], p[1] - y0, y1 - p[1]]
        for (cx, cy), r in self.md.holes:
            d.append(np.hypot(p[0] - cx, p[1] - cy) - r)
        for q, _ in self.loads.point_forces:  # the domain integral assumes no force inside the disk
            d.append(np.hypot(p[0] - q[0], p[1] - q[1]))
        return float(min(d))


OFF_WALL = 0.02  # how far (barycentric) a point force may lie off the cell that takes it


def _point_rows(es: EnrichedSpace, x: np.ndarray):
    """Where the displacement at points x (n, 2) comes from on this rank: for each point,
    (rows, weights) with rows[k] the global stacked-row indices (P's rows: background V
    | cut W) of component k and weights their basis values at the point (the same for
    both components), and whether this rank's cells hold it (``point_source``). In a
    cut cell the sub-cell holding the point is used. A point on a curved wall lies a
    little off the straight sides that stand for it (a meshed hole's wall between its
    nodes, a cavity's chords): it goes to the nearest cell or sub-cell, its basis
    extrapolated, if its barycentric coordinates there are ≥ −``OFF_WALL``."""
    from dolfinx import geometry

    bg, n = es.bg, len(x)
    x3 = np.column_stack([x, np.zeros(n)])
    tree = geometry.bb_tree(bg.mesh, 2, entities=np.arange(bg.n_owned, dtype=np.int32))
    coll = geometry.compute_colliding_cells(bg.mesh, geometry.compute_collisions_points(tree, x3), x3)
    in_region = np.zeros(bg.n_owned, dtype=bool)
    in_region[es.imesh.region] = True
    row_u, row_w = es.rows.indices("u"), es.rows.indices("cut")
    bsW = es.W.dofmap.index_map_bs
    cm = es.cmesh
    CX = cm.geometry.x[:, :2][cm.geometry.dofmaps[0]]
    rows, weights, found = [None] * n, [None] * n, np.zeros(n, dtype=bool)
    centroid = bg.cells_x().mean(axis=1)
    solid = np.nonzero(~es.cls.inside[: bg.n_owned])[0]
    for i in range(n):
        cand = [int(c) for c in coll.links(i) if not es.cls.inside[c]]
        if not cand and len(solid):  # off a curved wall: the nearest solid cells
            near = solid[np.argsort(np.linalg.norm(centroid[solid] - x[i], axis=1))[:6]]
            lam = cut.barycentric(bg.cells_x(near), np.broadcast_to(x[i], (len(near), 1, 2)).copy())[:, 0]
            cand = [int(near[np.argmax(lam.min(axis=1))])] if lam.min(axis=1).max() >= -OFF_WALL else []
        if not cand:
            continue
        c = cand[0]
        if not in_region[c]:
            lam = cut.barycentric(bg.cells_x(np.array([c])), x[i][None, None])[0, 0]
            nodes = bg.cell_nodes[c]
            rows[i] = [row_u[2 * nodes + k] for k in range(2)]
            weights[i] = lam
            found[i] = True
            continue
        subs = np.nonzero(es.parent == c)[0]
        if not len(subs):
            continue
        lam = cut.barycentric(CX[subs], np.broadcast_to(x[i], (len(subs), 1, 2)).copy())[:, 0]
        best = int(np.argmax(lam.min(axis=1)))
        if lam[best].min() < -OFF_WALL:
            continue
        sub, lam = subs[best], lam[best]
        fields = [(0, lam)]
        for si, s in enumerate(es.slots):
            ii = es.cell_instance[sub, si]
            if ii < 0:
                continue
            at = CX[sub].mean(axis=0)[None] if s.kind.constant_per_cell else x[i][None]
            Fv = s.kind.values(es.ctx, s.instances[ii], at)[0]
            fields += [(fld, lam * Fv[li]) for li, fld in enumerate(s.fields)]
        dofs = es.W.dofmap.list[sub]
        rows[i] = [np.concatenate([row_w[dofs * bsW + 2 * fld + k] for fld, _ in fields]) for k in range(2)]
        weights[i] = np.concatenate([wgt for _, wgt in fields])
        found[i] = True
    return rows, weights, found


def law_stress(law: Callable, msh, cells: np.ndarray, grad: np.ndarray) -> np.ndarray:
    """Stress (n, 2, 2) (Pa) of the constitutive law ``law`` (a UFL function of ε whose
    parameters are Constants on ``msh``) for displacement gradients ``grad`` (n, 2, 2),
    ∂u_k/∂x_d, one per cell of ``cells``: the law is compiled (FFCx) and evaluated at a
    one-point quadrature function holding the gradients, so any law the model solves
    with is the law its stresses are written with. Collective (the law is JIT-compiled
    on every rank), also on a rank with no cells."""
    pt = np.array([[1.0 / 3.0, 1.0 / 3.0]])
    Q = fem.functionspace(msh, basix.ufl.quadrature_element("triangle", (2, 2), points=pt, weights=np.array([0.5])))
    g = fem.Function(Q)
    g.x.array.reshape(-1, 4)[Q.dofmap.list[cells, 0]] = grad.reshape(-1, 4)
    expr = fem.Expression(law(ufl.sym(g)), pt)
    if len(cells) == 0:
        return np.empty((0, 2, 2))
    return expr.eval(msh, np.asarray(cells, dtype=np.int32)).reshape(-1, 2, 2)


def p1_gradients(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Gradients (n, 2, 2), ∂u_k/∂x_d, of the P1 fields u (n, 3, 2) on triangles x (n, 3, 2)."""
    T = np.stack([x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]], axis=2)
    dlam = np.linalg.solve(np.transpose(T, (0, 2, 1)), np.array([[-1.0, 1.0, 0.0], [-1.0, 0.0, 1.0]])[None])
    return np.einsum("ndj,njk->nkd", dlam, u)


def std_stresses(model: ElasticModel, state: State):
    """Vertices (n, 3, 2) (m), vertex displacements (n, 3, 2) (m) and stresses (n, 2, 2)
    (Pa) of the owned standard-region background cells."""
    es = state.es
    bg, cells = es.bg, es.imesh.std_cells
    x = bg.cells_x(cells)
    u = state.u_bg.x.array.reshape(-1, 2)[bg.cell_nodes[cells]]
    return x, u, law_stress(model.sigma_bg, bg.mesh, cells, p1_gradients(x, u))


def cut_stresses(state: State) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centroids (nc, 2) (m), stresses (nc, 2, 2) (Pa) and areas (nc,) (m²) of the owned
    sub-cells (the field of Eq. (7) is evaluated exactly at each centroid)."""
    es = state.es
    cm = es.cmesh
    nc = cm.topology.index_map(2).size_local
    vx = cm.geometry.x[:, :2][cm.geometry.dofmaps[0][:nc]]
    cent = vx.mean(axis=1)
    _, g = evaluate.in_cells(es, state.w, np.arange(nc), cent)
    return cent, law_stress(state.sigma_cut, cm, np.arange(nc, dtype=np.int32), g), np.abs(cut.triangle_area(vx))


def cell_stresses(model: ElasticModel, state: State, gathered: bool = False):
    """Sample points (n, 2), stresses (n, 2, 2) (Pa) and cell sizes √(2·area) (m):
    one sample per standard-region background cell (its centroid), per cut sub-cell
    with enrichment, and per cavity-cut cell without enrichment (its field is linear
    over the whole parent: one sample at the centroid of its solid part). ``gathered``:
    the samples of every rank, on every rank (collective), so that ``stress_at`` gives
    the serial run's fit anywhere (a rank's own samples alone would give another fit
    near its partition boundary)."""
    es = state.es
    cx, _, s_std = std_stresses(model, state)
    own = es.imesh.own  # not the copies of a neighbour rank's cells (``intmesh``)
    cent, s_cut, area = (a[own] for a in cut_stresses(state))
    nc = len(cent)
    plain = (es.cell_instance[own] < 0).all(axis=1) if es.cell_instance.size else np.ones(nc, bool)
    par = es.parent[own]
    size_parent = np.sqrt(2 * es.cls.area[par])
    keys, inv = np.unique(par[plain], return_inverse=True)
    wsum = np.bincount(inv, area[plain])
    pc = np.stack([np.bincount(inv, area[plain] * cent[plain, k]) for k in range(2)], axis=1) / wsum[:, None]
    first = np.unique(inv, return_index=True)[1]
    x = np.vstack([cx.mean(axis=1), pc, cent[~plain]])
    sig = np.vstack([s_std, s_cut[plain][first], s_cut[~plain]])
    size = np.concatenate([np.sqrt(2 * np.abs(cut.triangle_area(cx))), size_parent[plain][first],
                           size_parent[~plain]])
    if gathered:
        return tuple(np.concatenate(es.comm.allgather(a)) for a in (x, sig, size))
    return x, sig, size


def stress_at(model: ElasticModel, state: State, x: np.ndarray, samples=None) -> np.ndarray:
    """Recovered Cauchy stress (n, 2, 2) (Pa, tension positive) at points x (n, 2).

    P1 elements have a constant stress per (sub-)cell, exact near its centroid; the
    value at a point is the affine least-squares fit of the centroid stresses within
    2.5 local cell sizes (superconvergent patch-type recovery, second order for
    smooth fields). Points with no local cell nearby get NaN (reduce across ranks).
    ``samples``: the output of ``cell_stresses`` (recomputed if None).
    """
    from scipy.spatial import cKDTree

    xc, sig, size = samples if samples is not None else cell_stresses(model, state)
    x = np.atleast_2d(np.asarray(x, float))
    out = np.full((len(x), 2, 2), np.nan)
    if len(xc) == 0:
        return out
    tree = cKDTree(xc)
    dist, near = tree.query(x)
    for i, (p, k) in enumerate(zip(x, near)):
        if dist[i] > 2.0 * size[k]:
            continue
        idx = tree.query_ball_point(p, 2.5 * size[k])
        if len(idx) < 4:
            out[i] = sig[k]
            continue
        d = xc[idx] - p
        A = np.column_stack([np.ones(len(idx)), d])
        coef, *_ = np.linalg.lstsq(A, sig[idx].reshape(len(idx), 4), rcond=None)
        out[i] = coef[0].reshape(2, 2)
    return out
