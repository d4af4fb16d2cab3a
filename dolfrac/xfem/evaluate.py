"""Pointwise evaluation of the enriched displacement of Eq. (7) (output, verification,
the apertures of the time control), exact inside each sub-cell (numpy, no quadrature),
and of the fluid pressure on the crack faces."""

from __future__ import annotations

import numpy as np
from dolfinx import fem

from dolfrac.xfem import cut


def in_cells(es, w: fem.Function, cells: np.ndarray, x: np.ndarray):
    """u (n, 2) and ∇u (n, 2, 2) of Eq. (7) at points x (n, 2) inside the local
    cut-mesh cells ``cells`` (n,), evaluated exactly (numpy, no quadrature)."""
    cm = es.cmesh
    vx = cm.geometry.x[:, :2][cm.geometry.dofmaps[0][cells]]  # (n, 3, 2)
    lam = cut.barycentric(vx, x[:, None, :])[:, 0, :]  # (n, 3)
    bsW = es.W.dofmap.index_map_bs
    wv = w.x.array.reshape(-1, bsW)[es.W.dofmap.list[cells]][..., : 2 * es.n_fields]  # (n, 3, 2nf)
    T = np.stack([vx[:, 1] - vx[:, 0], vx[:, 2] - vx[:, 0]], axis=2)  # (n, 2, 2)
    dlam = np.linalg.solve(np.transpose(T, (0, 2, 1)), np.array([[-1.0, 1.0, 0.0], [-1.0, 0.0, 1.0]])[None])
    fv = wv.reshape(len(cells), 3, es.n_fields, 2)
    val = np.einsum("nj,njfk->nfk", lam, fv)  # (n, nf, 2)
    grad = np.einsum("ndj,njfk->nfkd", dlam, fv)  # (n, nf, 2, 2): ∂(a_f)_k/∂x_d
    u, g = val[:, 0].copy(), grad[:, 0].copy()
    cent = vx.mean(axis=1)
    for si, s in enumerate(es.slots):
        for ii, inst in enumerate(s.instances):
            on = es.cell_instance[cells, si] == ii
            if not on.any():
                continue
            if s.kind.constant_per_cell:
                F = s.kind.values(es.ctx, inst, cent[on])
                dF = np.zeros(F.shape + (2,))
            else:
                F = s.kind.values(es.ctx, inst, x[on])
                dF = s.kind.gradients(es.ctx, inst, x[on])
            for li, fld in enumerate(s.fields):
                a, da = val[on, fld], grad[on, fld]
                u[on] += F[:, li, None] * a
                g[on] += F[:, li, None, None] * da + a[:, :, None] * dF[:, li, None, :]
    return u, g


def at_points(es, w: fem.Function, u_bg: fem.Function, x: np.ndarray):
    """u and ∇u at arbitrary points (n, 2) owned by this rank's cells; NaN where
    a point is in no local cell or inside a cavity."""
    from dolfinx import geometry

    n = len(x)
    u = np.full((n, 2), np.nan)
    g = np.full((n, 2, 2), np.nan)
    bgm = es.bg.mesh
    x3 = np.column_stack([x, np.zeros(n)])
    tree = geometry.bb_tree(bgm, 2, entities=np.arange(es.bg.n_owned, dtype=np.int32))
    coll = geometry.compute_colliding_cells(bgm, geometry.compute_collisions_points(tree, x3), x3)
    in_region = np.zeros(es.bg.n_owned, dtype=bool)
    in_region[es.imesh.region] = True
    sub_of = {}
    for c, p in enumerate(es.parent):
        sub_of.setdefault(int(p), []).append(c)
    cm = es.cmesh
    CX = cm.geometry.x[:, :2][cm.geometry.dofmaps[0]]
    std_pts, std_cells, cut_pts, cut_cells = [], [], [], []
    for i in range(n):
        cand = coll.links(i)
        if len(cand) == 0:
            continue
        c = int(cand[0])
        if not in_region[c]:
            if not es.cls.inside[c]:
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
        vx = es.bg.cells_x(cells)
        lam = cut.barycentric(vx, x[idx][:, None, :])[:, 0]
        uv = u_bg.x.array.reshape(-1, 2)[es.bg.cell_nodes[cells]]  # (n, 3, 2)
        T = np.stack([vx[:, 1] - vx[:, 0], vx[:, 2] - vx[:, 0]], axis=2)
        dlam = np.linalg.solve(np.transpose(T, (0, 2, 1)), np.array([[-1.0, 1.0, 0.0], [-1.0, 0.0, 1.0]])[None])
        u[idx] = np.einsum("nj,njk->nk", lam, uv)
        g[idx] = np.einsum("ndj,njk->nkd", dlam, uv)
    if cut_pts:
        idx = np.array(cut_pts)
        u[idx], g[idx] = in_cells(es, w, np.array(cut_cells), x[idx])
    return u, g


def trace_points(degree: int = 4) -> np.ndarray:
    """The Gauss–Legendre points (nq,) on [0, 1] of each facet in ``crack_traces``."""
    import basix

    return basix.make_quadrature(basix.CellType.interval, degree)[0][:, 0]


def crack_traces(es, w: fem.Function, k: int, degree: int = 4):
    """The opening of crack k at the Gauss points of its cut-mesh facets, exactly as the
    UFL facet integrals see it (the same trace formula, ``kinds.facet_values`` being
    the numpy twin of ``facet_functions``, and the same rule: Gauss–Legendre of
    ``degree``, that of the ``dS`` measure): nothing is evaluated off the facet, so no
    point can land on the wrong side of the crack, however thin the sub-cell.

    Returns (x (n, 2) points, m; w (n,) openings, m; weights (n,), m) over the facets
    this rank owns, facet by facet (``trace_points`` on each, in order): Σ w·weights =
    ∫ w dΓ of the assembled forms. The opening is the
    jump across each facet along the facet's own normal (from one of its cells into
    the other: −n('+') of UFL), so it is positive where the faces separate, whatever
    the orientation of the crack polyline."""
    import basix

    cm = es.cmesh
    f = es.imesh.crack_facets.get(k, np.empty(0, np.int32))
    pts, wts = basix.make_quadrature(basix.CellType.interval, degree)
    nq = len(wts)
    if not len(f):
        return np.empty((0, 2)), np.empty(0), np.empty(0)
    from dolfinx import mesh as dmesh

    X = cm.geometry.x[:, :2]
    gv = dmesh.entities_to_geometry(cm, 1, f.astype(np.int32))
    a, b = X[gv[:, 0]], X[gv[:, 1]]
    xq = (a[:, None] + (b - a)[:, None] * pts[None, :, 0, None]).reshape(-1, 2)  # (nf·nq, 2)
    L = np.linalg.norm(b - a, axis=1)
    weights = (L[:, None] * wts[None, :]).ravel()
    f2c = cm.topology.connectivity(1, 2)
    cells = np.stack([f2c.array[f2c.offsets[f]], f2c.array[f2c.offsets[f] + 1]], axis=1)  # (nf, 2)
    # the facet normal pointing into cells[:, 0]: towards its vertex off the facet
    nu = np.stack([-(b - a)[:, 1], (b - a)[:, 0]], axis=1) / L[:, None]
    off = X[cm.geometry.dofmaps[0][cells[:, 0]]].sum(axis=1) - a - b
    nu *= np.sign(np.einsum("ij,ij->i", off - a, nu))[:, None]
    u = [facet_trace(es, w, np.repeat(cells[:, j], nq), xq) for j in range(2)]
    return xq, np.einsum("ij,ij->i", u[0] - u[1], np.repeat(nu, nq, axis=0)), weights


def facet_trace(es, w: fem.Function, cells: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The displacement (n, 2) (m) at points x (n, 2) on crack facets, as seen from the
    cut-mesh cells ``cells`` (n,) on one side: the P1 fields at x and the kinds'
    ``facet_values`` of that cell's data (the trace of ``fields.facet_displacement``)."""
    cm = es.cmesh
    vx = cm.geometry.x[:, :2][cm.geometry.dofmaps[0][cells]]
    lam = cut.barycentric(vx, x[:, None, :])[:, 0, :]  # (n, 3)
    bsW = es.W.dofmap.index_map_bs
    wv = w.x.array.reshape(-1, bsW)[es.W.dofmap.list[cells]][..., : 2 * es.n_fields]
    fv = np.einsum("nj,njfk->nfk", lam, wv.reshape(len(cells), 3, es.n_fields, 2))  # (n, nf, 2)
    cd = es.cell_data.x.array.reshape(-1, max(es.n_data, 1))[es.cell_data.function_space.dofmap.list[cells, 0]]
    u = fv[:, 0].copy()
    for s in es.slots:
        F = s.kind.facet_values(cd[:, s.data_offset: s.data_offset + s.kind.n_data], x)
        for li, fld in enumerate(s.fields):
            u += F[:, li, None] * fv[:, fld]
    return u


def face_pressure(es, w: fem.Function, k: int, x: np.ndarray) -> float:
    """The fluid pressure (Pa) of a fluid-driven ``es`` at the point x (2,) of crack k's
    faces (a tip, a vertex): the P1 pressure of the crack facet nearest to x (over all
    ranks), interpolated at x. Collective."""
    from dolfinx import mesh as dmesh

    cm = es.cmesh
    f = es.imesh.crack_facets.get(k, np.empty(0, np.int32))
    best = (np.inf, 0.0)
    if len(f):
        X = cm.geometry.x[:, :2]
        gv = dmesh.entities_to_geometry(cm, 1, f.astype(np.int32))
        a, b = X[gv[:, 0]], X[gv[:, 1]]
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", x - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
        d = np.linalg.norm(a + t[:, None] * ab - x, axis=1)
        i = int(np.argmin(d))
        cm.topology.create_connectivity(1, 2)
        f2c = cm.topology.connectivity(1, 2)
        cell = f2c.array[f2c.offsets[f[i]]]
        lam = cut.barycentric(X[cm.geometry.dofmaps[0][cell]][None], (a[i] + t[i] * ab[i])[None, None])[0, 0]
        bsW = es.W.dofmap.index_map_bs
        p = w.x.array.reshape(-1, bsW)[es.W.dofmap.list[cell], 2 * es.n_fields]
        best = (float(d[i]), es.pressure_scale * float(lam @ p))
    return min(es.comm.allgather(best))[1]
