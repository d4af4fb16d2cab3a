"""Enriched spaces (dolfrac.enrichment): node sets, the prolongation P, the displacement
of Eq. (7) it produces, crack-facet tags, and solves on awkward geometries (crack through
nodes and along edges, crack within 1e-7·h of nodes, two tips in one cell, crack + cavity).

Everything runs on MPI.COMM_SELF meshes, so the file also passes under mpiexec."""

from __future__ import annotations

import numpy as np
import pytest
from dolfinx import fem, mesh as dmesh
from mpi4py import MPI
from scipy import sparse
from scipy.sparse.linalg import LinearOperator, eigsh, splu

from dolfrac import analytic, meshing
from dolfrac.xfem import cut, evaluate
from test_cut import _clip_length, _halfplane_area  # exact (tolerance-free) oracles
from dolfrac import xfem
from dolfrac.forms.elasticity import Loads, Material
from dolfrac.models.elastic import Constraint, ElasticModel
from dolfrac.xfem.geometry import Cavity, Crack

E, NU = 30e9, 0.2
E_PRIME = E / (1 - NU**2)
SIGMA = 1e6
BOTTOM, TOP = 3, 4


# -- helpers --------------------------------------------------------------------------

def _plate(h=0.25, h_fine=0.1, y=0.03):
    return meshing.build("plate", comm=MPI.COMM_SELF, width=4.0, height=4.0, h=h,
                         refine=[{"segment": [[-1.0, y], [1.0, y]], "h": h_fine, "width": 0.5}])


def _csr(M):
    ia, ja, a = M.getValuesCSR()
    return sparse.csr_matrix((a, ja, ia), shape=M.getSize())


def _prolong(es, U):
    """u_bg (background V) and w (cut-mesh W) of the background unknowns U = P·U."""
    P = es.P
    x = P.createVecRight()
    x.array[:] = U
    y = P.createVecLeft()
    P.mult(x, y)
    nb = 2 * es.bg.imap.size_local
    nw = es.W.dofmap.index_map.size_local * es.W.dofmap.index_map_bs
    u_bg, w = fem.Function(es.bg.V), fem.Function(es.W)
    u_bg.x.array[:nb] = y.array_r[:nb]
    w.x.array[:nw] = y.array_r[nb:nb + nw]
    u_bg.x.scatter_forward()
    w.x.scatter_forward()
    return u_bg, w


def _enriched_columns(es, kind_name, li=0):
    """(node, component) -> column of the enriched dof of function li of ``kind``."""
    nb = 2 * es.bg.imap.size_local
    out = {}
    for s in es.slots:
        if s.kind.name != kind_name:
            continue
        for node in np.nonzero(s.dof_first >= 0)[0]:
            for k in range(2):
                out[(int(node), k)] = nb + int(s.dof_first[node]) + 2 * li + k
    return out


def _cut_cells_x(es):
    cm = es.cmesh
    nc = cm.topology.index_map(2).size_local
    return cm.geometry.x[:, :2][cm.geometry.dofmaps[0][:nc]]


def _crack_facets(es, tag=xfem.face_tag(0)):
    """Crack facets of the cut mesh: indices, vertex coordinates (n, 2, 2), cells (n, 2)."""
    cm = es.cmesh
    f = es.imesh.facet_tags.find(tag)
    fx = cm.geometry.x[:, :2][dmesh.entities_to_geometry(cm, 1, f)]
    f2c = cm.topology.connectivity(1, 2)
    cells = np.array([f2c.links(i) for i in f]) if len(f) else np.empty((0, 2), int)
    return f, fx, cells


def _crossed_cells(cx, crack):
    """Cells whose intersection with the crack polyline has positive length."""
    a, b = crack.segments
    L = np.array([[_clip_length(t, a[k], b[k]) for k in range(len(a))] for t in cx]).sum(axis=1)
    return np.nonzero(L > 1e-9 * np.sqrt(np.abs(cut.triangle_area(cx))))[0]


def _tip_nodes_reference(es, t):
    """The tip cell's nodes and those within min(factor·h_t, a/2) of the tip (a: the half
    length of the crack, whose two ends are tips)."""
    tip = es.tips[t]
    c = es.cls.tip_cell[t]
    h_t = np.sqrt(2 * es.cls.area[c])
    radius = min(es.ctx.tip_radius_factor * h_t, 0.25 * es.geo.cracks[tip.crack].length)
    near = np.linalg.norm(es.bg.xn - tip.position, axis=1) < radius
    near[es.bg.cell_nodes[c]] = True
    return set(np.nonzero(near)[0].tolist()), h_t


def _assert_enriched_diagonal_not_small(st):
    """No free enriched dof of K has a diagonal below 1e-4 of the median standard one."""
    d = st.problem.K.getDiagonal().array_r
    free = np.ones(len(d), bool)
    free[st.problem.constraints.dofs] = False
    nb = 2 * st.es.bg.imap.size_local
    assert d[nb:][free[nb:]].min() > 1e-4 * np.median(d[:nb][free[:nb]])


# -- node sets, P and Eq. (7) on a centre crack --------------------------------------

CENTRE = [[-0.71, 0.031], [0.73, 0.029]]


@pytest.fixture(scope="module")
def centre():
    md = _plate()
    bg = xfem.Background(md.mesh, md.facet_tags)
    crack = Crack(CENTRE)
    es = xfem.EnrichedSpace(bg, xfem.Geometry([crack]))
    return md, bg, crack, es


def test_tip_nodes(centre):
    _, bg, crack, es = centre
    assert len(es.tips) == 2
    tip_sets = [s for s in es.slots if s.kind.name == "tip"]
    assert len(tip_sets) == 1 and len(tip_sets[0].instances) == 2  # the two tips are far apart: one slot
    nodes = es.enriched_nodes()["tip"]
    expected = set()
    for t, tip in enumerate(es.tips):
        c = es.cls.tip_cell[t]
        lam = cut.barycentric(bg.cells_x(np.array([c])), tip.position[None, None])[0, 0]
        assert lam.min() >= -1e-12, "the tip cell contains the tip"
        ref, h_t = _tip_nodes_reference(es, t)
        assert es.tip_h[t] == pytest.approx(h_t, rel=1e-14)
        assert set(bg.cell_nodes[c].tolist()) <= ref
        # the instance mask of this tip is exactly its node set
        m = tip_sets[0].masks[t]
        assert set(np.nonzero(m)[0].tolist()) == ref
        expected |= ref
    assert set(nodes.tolist()) == expected


def test_heaviside_nodes(centre):
    """Heaviside nodes = nodes of the cells the crack crosses, minus the tip nodes,
    minus the nodes whose support has less than 1e-4 of its area on one side."""
    _, bg, crack, es = centre
    cx = bg.cells_x()
    crossed = _crossed_cells(cx, crack)
    np.testing.assert_array_equal(np.nonzero(es.cls.piece[0])[0], crossed)
    tip_nodes = set(es.enriched_nodes()["tip"].tolist())
    candidates = set(bg.cell_nodes[crossed].ravel().tolist()) - tip_nodes
    # independent side areas of every candidate's support (exact half-plane clips)
    d = (crack.points[1] - crack.points[0]) / crack.length
    nn = np.array([-d[1], d[0]])
    c0 = nn @ crack.points[0]
    expected = set()
    for node in candidates:
        sup = np.nonzero((bg.cell_nodes[: bg.n_owned] == node).any(axis=1))[0]
        pos = sum(_halfplane_area(cx[c], nn, c0) for c in sup)
        tot = np.abs(cut.triangle_area(cx[sup])).sum()
        frac = min(pos, tot - pos) / tot
        assert abs(frac / 1e-4 - 1) > 0.1, "test geometry too close to the criterion"
        if frac > 1e-4:
            expected.add(node)
    assert set(es.enriched_nodes()["heaviside"].tolist()) == expected
    assert len(expected) > 10


def test_P_identity_on_background_block(centre):
    _, bg, _, es = centre
    P = _csr(es.P)
    nb = 2 * bg.imap.size_local
    assert P.shape == (es.rows.size_global, es.columns.size_global)
    assert es.columns.size_global == nb + es.n_enriched_global
    top = P[:nb]
    assert (top[:, :nb] - sparse.eye(nb)).count_nonzero() == 0
    assert top[:, nb:].count_nonzero() == 0
    # every field-0 row of the cut block is a barycentric combination of the
    # standard dofs of its component: the weights sum to one (partition of unity)
    bsW = es.W.dofmap.index_map_bs
    W = P[nb:]
    for k in range(2):
        rows = W[k::bsW]
        std = rows[:, k:nb:2]
        np.testing.assert_allclose(np.asarray(std.sum(axis=1)).ravel(), 1.0, rtol=0, atol=1e-14)
        assert rows[:, 1 - k:nb:2].count_nonzero() == 0


def test_partition_of_unity_translation(centre):
    _, bg, _, es = centre
    c = np.array([0.37, -1.25])
    U = np.zeros(es.columns.size_global)
    U[: 2 * bg.imap.size_local] = np.tile(c, bg.imap.size_local)
    u_bg, w = _prolong(es, U)
    bs = es.W.dofmap.index_map_bs
    fv = w.x.array.reshape(-1, bs)[:, : 2 * es.n_fields].reshape(-1, es.n_fields, 2)
    np.testing.assert_allclose(fv[:, 0], np.broadcast_to(c, fv[:, 0].shape), rtol=1e-14)
    np.testing.assert_array_equal(fv[:, 1:], 0.0)
    # u of Eq. (7) at every vertex of every cut cell (evaluated in that cell)
    cx = _cut_cells_x(es)
    nc = len(cx)
    cells = np.repeat(np.arange(nc), 3)
    u, g = evaluate.in_cells(es, w, cells, cx.reshape(-1, 2))
    np.testing.assert_allclose(u, np.broadcast_to(c, u.shape), rtol=1e-14)
    np.testing.assert_allclose(g, 0.0, atol=1e-12)


def test_linear_field_is_reproduced(centre):
    """u_std = A x + b at the nodes, enriched dofs 0: u = A x + b and ∇u = A at any
    point, on the background and on the cut mesh alike (P1 restricted to sub-cells)."""
    _, bg, _, es = centre
    A = np.array([[1.5e-3, -0.7e-3], [0.2e-3, 2.5e-3]])
    b = np.array([1e-3, -2e-3])
    U = np.zeros(es.columns.size_global)
    U[: 2 * bg.imap.size_local] = (bg.xn[: bg.imap.size_local] @ A.T + b).ravel()
    u_bg, w = _prolong(es, U)
    rng = np.random.default_rng(0)
    x = np.vstack([rng.uniform(-1.9, 1.9, size=(300, 2)),
                   np.column_stack([rng.uniform(-0.9, 0.9, 200), 0.03 + rng.uniform(-0.05, 0.05, 200)])])
    u, g = evaluate.at_points(es, w, u_bg, x)
    assert not np.isnan(u).any()
    np.testing.assert_allclose(u, x @ A.T + b, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(g, np.broadcast_to(A, g.shape), rtol=1e-9, atol=1e-15)


def test_shifted_enrichment_vanishes_at_nodes(centre):
    """With shifted enrichment u(x_I) = u_I at every node, whatever the enriched dofs."""
    _, bg, _, es = centre
    rng = np.random.default_rng(1)
    U = rng.standard_normal(es.columns.size_global)
    u_bg, w = _prolong(es, U)
    cx = _cut_cells_x(es)
    nodes = np.unique(bg.cell_nodes[es.imesh.region].ravel())
    xn = bg.xn[nodes]
    cells, pts, ref = [], [], []
    for i, node in enumerate(nodes):
        hit = np.nonzero(np.min(np.linalg.norm(cx - xn[i], axis=2), axis=1) < 1e-12)[0]
        assert len(hit) > 0
        cells += hit.tolist()
        pts += [xn[i]] * len(hit)
        ref += [U[2 * node: 2 * node + 2]] * len(hit)
    u, _ = evaluate.in_cells(es, w, np.array(cells), np.array(pts))
    np.testing.assert_allclose(u, np.array(ref), rtol=1e-12, atol=1e-12)


def test_heaviside_dofs_open_the_crack_by_2a(centre):
    """Only Heaviside dofs set (a at every Heaviside node): on every crack facet
    [[u]] = u(+) − u(−) = 2a·Σ_{I∈H} N_I, i.e. exactly 2a where all nodes of the
    cell are Heaviside nodes, and no jump where none is (near the tips)."""
    _, bg, crack, es = centre
    a = np.array([0.3, -0.7])
    U = np.zeros(es.columns.size_global)
    cols = _enriched_columns(es, "heaviside")
    for (node, k), col in cols.items():
        U[col] = a[k]
    u_bg, w = _prolong(es, U)
    f, fx, cells = _crack_facets(es)
    assert len(f) > 10
    x = fx.mean(axis=1)
    hnodes = np.array(sorted({n for n, _ in cols}))
    is_h = np.zeros(len(bg.xn), bool)
    is_h[hnodes] = True
    n_full = 0
    sides = []
    for j in range(2):
        u, _ = evaluate.in_cells(es, w, cells[:, j], x)
        cx = _cut_cells_x(es)[cells[:, j]]
        sides.append((u, np.sign(crack.signed_distance(cx.mean(axis=1)))))
    (u0, s0), (u1, s1) = sides
    assert np.all(s0 * s1 == -1), "the two cells of a crack facet are on opposite sides"
    jump = np.where(s0[:, None] > 0, u0 - u1, u1 - u0)
    par = es.parent[cells[:, 0]]
    lam = cut.barycentric(bg.cells_x(par), x[:, None, :])[:, 0, :]
    sumN = (lam * is_h[bg.cell_nodes[par]]).sum(axis=1)
    np.testing.assert_allclose(jump, 2 * sumN[:, None] * a, rtol=1e-12, atol=1e-14)
    n_full = np.sum(np.abs(sumN - 1) < 1e-14)
    assert n_full > 5  # facets where the jump is exactly 2a
    # the H-only field is rigid on each side, away from the crack cells it is zero
    far = np.array([[1.5, 1.5], [-1.5, -1.5], [0.0, 1.0]])
    u, _ = evaluate.at_points(es, w, u_bg, far)
    np.testing.assert_array_equal(u, 0.0)


@pytest.mark.parametrize("kind", ["HF", "NF"])
@pytest.mark.parametrize("pts", [CENTRE, [[-0.7, -0.2], [0.0, 0.05], [0.6, 0.4]]], ids=["straight", "kinked"])
def test_crack_facets_tagged(kind, pts):
    """The faces of crack k carry its own tag face_tag(k), whatever its kind; the crack
    listed second gets the next tag."""
    md = _plate(y=0.0)
    bg = xfem.Background(md.mesh, md.facet_tags)
    crack = Crack(pts, kind=kind)
    far = Crack([[-0.9, -0.9], [-0.6, -0.9]], kind=kind)
    es = xfem.EnrichedSpace(bg, xfem.Geometry([crack, far]))
    f, fx, cells = _crack_facets(es, xfem.face_tag(0))
    assert len(es.imesh.facet_tags.find(xfem.face_tag(1))) > 0
    assert not set(es.imesh.facet_tags.find(xfem.face_tag(0))) & set(es.imesh.facet_tags.find(xfem.face_tag(1)))
    L = np.linalg.norm(fx[:, 1] - fx[:, 0], axis=1)
    # the discrete crack passes through the nodes within cut.SNAP_TOL·h of it: it is the
    # polyline through the facet vertices, longer than the crack by at most twice the
    # sum of the vertices' distances to it (triangle inequality), and no shorter
    delta = np.abs(crack.signed_distance(np.unique(fx.reshape(-1, 2), axis=0)))
    assert crack.length * (1 - 1e-12) <= L.sum() <= crack.length + 2 * delta.sum() + 1e-12
    assert delta.max() <= cut.SNAP_TOL * 0.2
    assert np.all(L > 0)
    np.testing.assert_allclose(crack.signed_distance(fx.reshape(-1, 2)), 0.0, atol=cut.SNAP_TOL * 0.25)
    assert cells.shape == (len(f), 2), "crack facets are interior facets of the cut mesh"
    assert len(np.unique(f)) == len(f)
    # the cut mesh has no facet on the crack that is left untagged
    cm = es.cmesh
    nf = cm.topology.index_map(1).size_local
    allx = cm.geometry.x[:, :2][dmesh.entities_to_geometry(cm, 1, np.arange(nf, dtype=np.int32))]
    on = np.all(np.abs(crack.signed_distance(allx.reshape(-1, 2)).reshape(-1, 2)) < 1e-12, axis=1) \
        & (np.abs(crack.signed_distance(allx.mean(axis=1))) < 1e-12)
    assert np.isin(np.nonzero(on)[0], f).all()  # every facet exactly on the crack is tagged
    snapped = np.setdiff1d(f, np.nonzero(on)[0])  # the others pass through nodes snapped onto it
    assert np.abs(crack.signed_distance(allx[snapped].reshape(-1, 2))).max(initial=0) <= cut.SNAP_TOL * 0.25
    # the two cells of each crack facet lie on opposite sides
    cx = _cut_cells_x(es)
    side = np.sign(crack.signed_distance(cx[cells.ravel()].mean(axis=1))).reshape(-1, 2)
    assert np.all(side[:, 0] * side[:, 1] == -1)


def test_enriched_node_counts_are_deterministic(centre):
    md, bg, crack, es = centre
    counts = {k: len(v) for k, v in es.enriched_nodes().items()}
    es2 = xfem.EnrichedSpace(bg, xfem.Geometry([Crack(CENTRE)]))
    assert {k: len(v) for k, v in es2.enriched_nodes().items()} == counts
    for k in counts:
        np.testing.assert_array_equal(es2.enriched_nodes()[k], es.enriched_nodes()[k])
    assert es2.n_enriched_global == es.n_enriched_global
    assert es2.signature == es.signature
    P1, P2 = _csr(es.P), _csr(es2.P)
    assert abs(P1 - P2).max() == 0.0
    # a freshly generated mesh with the same parameters gives the same node counts
    md3 = _plate()
    es3 = xfem.EnrichedSpace(xfem.Background(md3.mesh, md3.facet_tags), xfem.Geometry([Crack(CENTRE)]))
    assert {k: len(v) for k, v in es3.enriched_nodes().items()} == counts
    assert es3.cmesh.topology.index_map(2).size_local == es.cmesh.topology.index_map(2).size_local


# -- solves on a structured mesh: crack through nodes / along edges / near nodes -----

H = 0.25  # structured mesh size (m); a = 1 m = 4 h


@pytest.fixture(scope="module")
def tension_model(structured_plate):
    """Griffith plate (10 m × 30 m, σ = 1 MPa, bottom roller) on a structured mesh of
    squares of side H: grid lines at y = 0 and x = ±1 (the crack of half-length 1)."""
    md = structured_plate(-5.0, -15.0, 5.0, 15.0, 40, 120)
    return ElasticModel(md, Material(E, NU), Loads(tractions={TOP: (0.0, SIGMA)}),
                        [Constraint((1,), boundary=BOTTOM), Constraint((0,), point=(0.0, -15.0))])


@pytest.fixture(scope="module")
def structured_solves(tension_model):
    cache = {}

    def solve(y):
        if y not in cache:
            st = tension_model.solve(xfem.Geometry([Crack([[-1.0, y], [1.0, y]])]))
            cache[y] = (st, tension_model.sifs(st))
        return cache[y]

    return solve


def _scaled_min_eig(K):
    """Smallest eigenvalue of the Jacobi-scaled stiffness D^-½ K D^-½."""
    A = _csr(K)
    d = A.diagonal()
    Dm = sparse.diags(1 / np.sqrt(d))
    lu = splu((Dm @ A @ Dm).tocsc())
    n = A.shape[0]
    vals = eigsh(LinearOperator((n, n), matvec=lu.solve, dtype=float), k=1, which="LM",
                 return_eigenvectors=False)
    return 1 / vals.max()


def _check_solution(st, sifs, ref_rel=0.02):
    ref = analytic.griffith_tada(SIGMA, 1.0, 10.0)
    x = st.problem.x.array_r
    assert np.all(np.isfinite(x))
    for s in sifs:
        assert np.isfinite(s["KI"]) and np.isfinite(s["KII"])
        assert s["KI"] == pytest.approx(ref, rel=ref_rel)
        # pure mode I up to the asymmetry of the right-diagonal mesh about y = 0
        assert abs(s["KII"]) < 1e-2 * ref
        assert s["spread"] < 0.02
    # the two tips agree (the right-diagonal mesh is not mirror symmetric)
    assert sifs[0]["KI"] == pytest.approx(sifs[1]["KI"], rel=5e-3)


def test_crack_through_nodes_along_edges(structured_solves):
    """Crack on the grid line y = 0 with both tips at nodes: non-singular, K_I right."""
    st, sifs = structured_solves(0.0)
    es = st.es
    # the crack runs along background edges: the crack facets are grid edges (split by the
    # graded tip fans next to the tips) and cover the whole crack (before the fans of every
    # cell holding a tip, the edges next to the tips had one cell each: 1.75 of the 2 m)
    f, fx, cells = _crack_facets(es)
    L = np.linalg.norm(fx[:, 1] - fx[:, 0], axis=1)
    whole = np.isclose(L, H, rtol=1e-12)
    assert whole.sum() == 8 - 2 and np.all(np.abs(fx[~whole, :, 0]) >= 1.0 - H - 1e-12)
    assert L.sum() == pytest.approx(2.0, rel=1e-12)
    np.testing.assert_allclose(fx[..., 1], 0.0, atol=1e-15)
    # the Heaviside nodes are the nodes on the crack (nodes off it have one side only)
    hx = es.bg.xn[es.enriched_nodes()["heaviside"]]
    assert len(hx) >= 3
    np.testing.assert_allclose(hx[:, 1], 0.0, atol=1e-15)
    for t, tip in enumerate(es.tips):  # each tip is a vertex of its tip cell
        assert np.min(np.linalg.norm(es.bg.cells_x(np.array([es.cls.tip_cell[t]]))[0] - tip.position,
                                     axis=1)) < 1e-14
    _check_solution(st, sifs)
    h = st.problem.history
    assert h[-1] <= 1e-10 * h[0]


@pytest.mark.parametrize("eps", [1e-7, -1e-7])
def test_crack_within_1e7h_of_nodes(structured_solves, eps):
    """The crack at y = ε = ±1e-7·h: the cells on one side of the grid line are cut
    into a sliver of relative area 1e-7. The nodes whose support sees only slivers on
    one side are dropped by the area criterion; no near-singular dof appears (the
    smallest eigenvalue of the scaled stiffness is the one of a well-cut crack), and
    K_I is that of the crack on the grid line."""
    st, sifs = structured_solves(eps * H)
    es = st.es
    hnodes = es.enriched_nodes()["heaviside"]
    hx = es.bg.xn[hnodes]
    # only the grid line y = 0 is enriched: the row at y = ±h sees slivers only
    np.testing.assert_allclose(hx[:, 1], 0.0, atol=1e-15)
    # the dropped candidates: nodes of touched cells off y = 0 and not tip nodes
    touched_nodes = np.unique(es.bg.cell_nodes[np.nonzero(es.cls.piece[0])[0]])
    tip = set(es.enriched_nodes()["tip"].tolist())
    dropped = [n for n in touched_nodes if n not in tip and abs(es.bg.xn[n, 1]) > 0.5 * H]
    assert len(dropped) >= 3
    _assert_enriched_diagonal_not_small(st)
    K = st.problem.K
    st_off, _ = structured_solves(0.37 * H)
    lam, lam_off = _scaled_min_eig(K), _scaled_min_eig(st_off.problem.K)
    assert lam > 0.9 * lam_off
    _check_solution(st, sifs)
    _, sifs0 = structured_solves(0.0)
    for s, s0 in zip(sifs, sifs0):
        assert s["KI"] == pytest.approx(s0["KI"], rel=3e-3)


@pytest.mark.xfail(strict=True, reason="sliver sub-cells (crack 1e-7·h off a grid line) make the assembled "
                   "residual at the solution unreliable (round-off cancellation on the slivers): 2.6e-7 of the "
                   "initial residual instead of ~1e-13; a nonlinear solve must stop on the step tolerance there")
def test_residual_at_solution_with_slivers(structured_solves):
    st, _ = structured_solves(1e-7 * H)
    h = st.problem.history
    assert h[-1] <= 1e-10 * h[0]


def _external_work_change(st):
    """ΔW = ∫_top σ u_y dx − W_0 (W_0: the uncracked plate, exact in P1). With dead
    loads the Galerkin solution on a subspace of H¹(Ω∖Γ) satisfies ΔW_h ≤ ΔW, and for
    a Griffith crack in a large plate ΔW = 2πσ²a²/E'."""
    xn = st.es.bg.xn
    top = np.abs(xn[:, 1] - 15.0) < 1e-9
    uy = st.u_bg.x.array.reshape(-1, 2)[top, 1]
    o = np.argsort(xn[top, 0])
    W = SIGMA * np.trapezoid(uy[o], xn[top, 0][o])  # exact for P1 along the edge
    W0 = SIGMA**2 / E_PRIME * 10.0 * 30.0
    return W - W0


def _opening(st, c, s):
    t = (c.points[1] - c.points[0]) / c.length
    n = np.array([-t[1], t[0]])
    x = c.points[0] + np.asarray(s)[:, None] * (c.points[1] - c.points[0])
    u1, _ = evaluate.at_points(st.es, st.w, st.u_bg, x + 1e-9 * n)
    u2, _ = evaluate.at_points(st.es, st.w, st.u_bg, x - 1e-9 * n)
    return (u1 - u2) @ n


def test_compliance_bound_griffith(structured_solves):
    """The external-work change of the 2 m crack is below, and close to, the exact
    2πσ²a²/E' (finite-width correction ~1 % here), and the opening is Griffith's."""
    st, _ = structured_solves(0.37 * H)
    ref = 2 * np.pi * SIGMA**2 * 1.0**2 / E_PRIME
    dW = _external_work_change(st)
    assert 0.9 * ref < dW <= 1.02 * ref
    c = Crack([[-1.0, 0.37 * H], [1.0, 0.37 * H]])
    s = np.array([0.3, 0.5, 0.7])
    w = _opening(st, c, s)
    w_ref = 4 * SIGMA * np.sqrt(1.0 - (2 * s - 1) ** 2) / E_PRIME
    np.testing.assert_allclose(w, w_ref, rtol=0.05)


SHORT = [[0.15, 0.06], [0.22, 0.07]]  # 0.07 m long, inside one cell of side 0.25 m


@pytest.fixture(scope="module")
def short_solve(tension_model):
    """Nearly all of this set-up is JIT: two tip slots make the cut-cell Jacobian a
    ~4 MB C file (10 fields, 60 dofs a cell) that no other test compiles. With an empty
    JIT cache the fixture took 498 s at gcc -O2 on a 2-core machine, 44 s at -O0 (solve +
    SIFs themselves: ~0.5 s; same K_I to the last digit). The forms are assembled on a
    handful of cut cells, so they are compiled at -O0 here."""
    from dolfinx import jit

    flags = jit.DOLFINX_DEFAULT_JIT_OPTIONS["cffi_extra_compile_args"]
    c = Crack(SHORT)
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(jit.DOLFINX_DEFAULT_JIT_OPTIONS, "cffi_extra_compile_args", (["-O0", "-g0"], flags[1]))
        st = tension_model.solve(xfem.Geometry([c]))
        sifs = tension_model.sifs(st)
    return c, st, sifs


def test_two_tips_in_one_cell(short_solve):
    """A crack shorter than a cell, both tips in the same cell: two tip slots,
    no singular system, finite fields, opening of the right sign."""
    c, st, sifs = short_solve
    es = st.es
    assert es.cls.tip_cell[0] == es.cls.tip_cell[1] >= 0
    tip_slots = [s for s in es.slots if s.kind.name == "tip"]
    assert len(tip_slots) == 2, "two tips enriching common cells get different slots"
    assert len(es.enriched_nodes().get("heaviside", [])) == 0  # every node of the cell is a tip node
    assert np.all(np.isfinite(st.problem.x.array_r))
    h = st.problem.history
    assert h[-1] <= 1e-8 * h[0]
    _assert_enriched_diagonal_not_small(st)
    assert np.all(_opening(st, c, [0.25, 0.5, 0.75]) > 0)
    for s in sifs:
        assert np.isfinite(s["KI"]) and s["KI"] > 0


@pytest.mark.xfail(strict=True, reason="known limitation (TipBranch docstring): θ jumps across the whole ray behind "
                   "a tip, so for a crack shorter than ~2 cells the tip supports reach past the other tip and the "
                   "branch functions open a spurious discontinuity there")
def test_two_tips_in_one_cell_energy_bound(short_solve):
    c, st, _ = short_solve
    a = c.length / 2
    dW = _external_work_change(st)
    assert dW <= 1.02 * 2 * np.pi * SIGMA**2 * a**2 / E_PRIME  # Galerkin bound
    w0 = _opening(st, c, [0.5])[0]
    assert w0 <= 1.1 * 4 * SIGMA * a / E_PRIME


def test_branch_functions_continuous_off_the_crack():
    """Only tip-A branch dofs set: u must be continuous everywhere except on the
    crack, in particular across the prolonged crack line ahead of tip B."""
    md = _plate()
    bg = xfem.Background(md.mesh, md.facet_tags)
    crack = Crack([[-0.08, 0.03], [0.08, 0.03]])  # shorter than the tip enrichment radius 2·h_tip
    es = xfem.EnrichedSpace(bg, xfem.Geometry([crack]))
    assert 2 * es.tip_h[0] > crack.length
    U = np.zeros(es.columns.size_global)
    nb = 2 * bg.imap.size_local
    (slot,) = [s for s in es.slots if s.kind.name == "tip" and 0 in s.instances]
    m = slot.masks[slot.instances.index(0)]  # tip 0 is the start tip at x = −0.08
    for node in np.nonzero(m & (slot.dof_first >= 0))[0]:
        U[nb + slot.dof_first[node] + 1] = 1e-3  # F1 = √r sin(θ/2), y component
    u_bg, w = _prolong(es, U)
    # just above/below the line y = 0.03 ahead of tip B (x > 0.08), inside tip A's patch
    xs = np.linspace(0.1, 0.08 + 0.8 * (2 * es.tip_h[0] - crack.length), 6)
    up, _ = evaluate.at_points(es, w, u_bg, np.column_stack([xs, np.full_like(xs, 0.03 + 1e-9)]))
    dn, _ = evaluate.at_points(es, w, u_bg, np.column_stack([xs, np.full_like(xs, 0.03 - 1e-9)]))
    assert not np.isnan(up).any() and np.abs(up).max() > 0
    np.testing.assert_allclose(up - dn, 0.0, atol=1e-6 * np.abs(up).max())


# -- crack + cavity -------------------------------------------------------------------

def test_crack_next_to_cavity_solves():
    """Kirsch-like: a level-set hole of radius 0.5 m and a crack on its axis under
    tension normal to the crack. The hole raises σyy along the axis, so K_I is
    higher with the hole, and more at the tip nearer the hole."""
    R = 0.5
    md = meshing.build("plate", comm=MPI.COMM_SELF, width=10.0, height=30.0, h=0.25,
                       refine=[{"segment": [[0.6, 0.0], [2.4, 0.0]], "h": 0.05, "width": 1.0},
                               {"ring": [[0.0, 0.0], R], "h": 0.05, "width": 1.0}])
    model = ElasticModel(md, Material(E, NU), Loads(tractions={TOP: (0.0, SIGMA)}),
                         [Constraint((1,), boundary=BOTTOM), Constraint((0,), point=(0.0, -15.0))])
    crack = [[1.0, 0.0], [2.0, 0.0]]
    cav = Cavity.circle((0.0, 0.0), R)
    st = model.solve(xfem.Geometry([Crack(crack)], [cav]))
    s = model.sifs(st)
    st0 = model.solve(xfem.Geometry([Crack(crack)]))
    s0 = model.sifs(st0)
    assert np.all(np.isfinite(st.problem.x.array_r))
    # no cut sub-cell is inside the cavity, and the solid area is the plate minus the hole
    cx = _cut_cells_x(st.es)
    assert np.all(cav.levelset(cx.mean(axis=1)) > -1e-3)
    solid = np.abs(cut.triangle_area(cx)).sum() + st.es.cls.area[st.es.imesh.std_cells].sum()
    assert solid == pytest.approx(300.0 - np.pi * R**2, rel=1e-5)
    # without the hole: a Griffith crack, a = 0.5 in W = 10 (the near-centre offset
    # of 1.5 m changes K by much less than the tolerance)
    ref = analytic.griffith_tada(SIGMA, 0.5, 10.0)
    for t in s0:
        assert t["KI"] == pytest.approx(ref, rel=0.03)
    near, far = (s[0], s[1]) if s[0]["position"][0] < s[1]["position"][0] else (s[1], s[0])
    near0 = min(s0, key=lambda t: t["position"][0])
    far0 = max(s0, key=lambda t: t["position"][0])
    assert near["KI"] > far["KI"] > far0["KI"]
    assert near["KI"] > 1.1 * near0["KI"]
    # σyy(x, 0) ≤ 3σ next to the hole (Kirsch): K_I stays below 3× the hole-free value
    assert near["KI"] < 3 * near0["KI"]
    for t in s:
        assert abs(t["KII"]) < 2e-2 * t["KI"]  # symmetric about the crack line


def test_transfer_keeps_standard_and_heaviside_dofs(centre):
    """The initial guess carried to the space of a grown crack: standard dofs and the
    Heaviside dofs of nodes enriched on both spaces are copied, tip dofs start at 0."""
    md, bg, crack, es = centre
    grown = Crack(CENTRE)
    grown.advance(-1, np.array([0.83, 0.029]))
    es2 = xfem.EnrichedSpace(bg, xfem.Geometry([grown]))
    x_old = es.P.createVecRight()
    x_old.array[:] = np.random.default_rng(1).standard_normal(len(x_old.array))
    x = es2.P.createVecRight()
    es2.transfer(es, x_old, x)
    nb = 2 * bg.imap.size_local
    assert np.array_equal(x.array[:nb], x_old.array[:nb])
    old_h, new_h = _enriched_columns(es, "heaviside"), _enriched_columns(es2, "heaviside")
    common = sorted(set(old_h) & set(new_h))
    assert len(common) > 10 and len(set(new_h) - set(old_h)) > 0
    assert all(x.array[new_h[key]] == x_old.array[old_h[key]] for key in common)
    assert all(x.array[c] == 0.0 for key, c in new_h.items() if key not in old_h)
    for li in range(4):
        assert all(x.array[c] == 0.0 for c in _enriched_columns(es2, "tip", li).values())
