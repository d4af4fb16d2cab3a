"""The monolithic nonlinear problem on an enriched space, solved by PETSc SNES.

The unknown is the vector U of an ``EnrichedSpace``'s named blocks ("u" standard
displacement, "enriched", and "p" fluid pressure with a fluid). The residual and
Jacobian are assembled by DOLFINx on the background standard region and on the cut
mesh from UFL forms, stacked as [background V | cut W] rows, and pulled back with the
prolongation P:

    F(U) = Pᵀ r(P U) + s + Σ_j c_j U_j b_j,     K(U) = Σ_parts Pᵀ A(P U) P + Σ_j c_j b_j e_jᵀ,

with s a source vector and b_j the load columns of single unknowns (e.g. the wellbore
pressure on the wellbore wall). Constrained dofs (Dirichlet, and the void dofs of the
enriched space: nodes whose support lies inside cavities) are held at their values:
F_i = U_i − value_i, K_ii = 1. Convergence is the paper's Eq. (14),
‖δU‖ ≤ 10⁻⁶‖U‖ (``-snes_stol``), or a small residual.

The shape follows ``dolfinx.fem.petsc.NonlinearProblem``: the problem takes its forms,
unknown fields, source, load columns and constraints as arguments, needs an options
prefix, sets its PETSc options (defaults only where the caller set nothing), calls
``setFromOptions`` and removes them from the global database again, and frees its
PETSc objects in ``destroy`` (or as a context manager).
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from dolfrac import jitcache

jitcache.configure()

DEFAULT_OPTIONS = {
    "snes_type": "newtonls",
    "snes_linesearch_type": "basic",
    "snes_stol": 1e-6,
    "snes_rtol": 1e-10,
    "snes_atol": 1e-12,
    "snes_max_it": 30,
    "ksp_type": "preonly",
    "pc_type": "lu",
    "pc_factor_mat_solver_type": "mumps",
}
# a linear problem factorises each matrix once: there MUMPS's analysis dominates, and AMD
# (ICNTL(7) = 0) analyses much faster than the default (METIS), though its factors take longer
# to compute. Measured on the enriched Griffith system (one rank, analysis + factorisation +
# solve): 0.25 s against 0.39 s at 50k cells, 1.32 s against 1.84 s at 200k (2 ranks: 1.13 s
# against 1.82 s); a Newton solve refactorises with the analysis kept, where METIS is faster
# at 200k (0.93 s against 1.39 s a factorisation), so it keeps the default.
ONE_FACTORISATION = {"mat_mumps_icntl_7": 0}


@contextmanager
def options_set(prefix: str, options: dict):
    """PETSc ``options`` (names without the leading "-") set in the global database under
    ``prefix`` while the block runs (call ``setFromOptions`` inside it), removed again
    afterwards, so that they reach only the objects configured there."""
    db = PETSc.Options()
    for k, v in options.items():
        db[f"{prefix}{k}"] = v
    try:
        yield
    finally:
        for k in options:
            db.delValue(f"{prefix}{k}")



def global_values(comm, x: PETSc.Vec, j: np.ndarray) -> np.ndarray:
    """The entries of x at the global indices ``j`` (the same on every rank), on every
    rank (each summed from its owner)."""
    lo, hi = x.getOwnershipRange()
    j = np.asarray(j, dtype=np.int64)
    mine = (j >= lo) & (j < hi)
    out = np.zeros(len(j))
    out[mine] = x.array_r[j[mine] - lo]
    return comm.allreduce(out, op=MPI.SUM)

class SolveError(RuntimeError):
    """A solve that did not converge; ``history`` holds the residual norms."""

    def __init__(self, message: str, reason: int, history: list[float]):
        super().__init__(message)
        self.reason, self.history = reason, history


@dataclass
class Constraints:
    """Unknowns held at given values: global indices ``dofs`` (owned by this rank) and
    their ``values`` (zero unless set; the caller may change the values between
    solves, not the dofs)."""

    dofs: np.ndarray
    values: np.ndarray | None = None

    def __post_init__(self):
        self.dofs = np.unique(np.asarray(self.dofs, dtype=PETSc.IntType))
        self.values = np.zeros(len(self.dofs)) if self.values is None else np.asarray(self.values, float)


@dataclass
class ColumnLoad:
    """A load proportional to one unknown: F += scale·U_column·Pᵀ[b_bg; b_cut], with b
    the linear forms ``L_bg`` (test: the background V) and ``L_cut`` (test: the cut W)."""

    column: int
    L_bg: object
    L_cut: object
    scale: float = 1.0


@dataclass
class _JacobianPart:
    """One term of K = Σ Pᵣᵀ A Pᵣ: the matrix A of the bilinear form(s) J, the rows Pᵣ of
    P they act on, the pulled-back PᵣᵀAPᵣ (None until assembled) and whether it is
    constant (assembled once)."""

    A: PETSc.Mat
    J: object
    P: PETSc.Mat
    constant: bool
    K: PETSc.Mat | None = None


def is_affine(F, u: fem.Function) -> bool:
    """Whether the form F is affine in u (its second derivative vanishes)."""
    from ufl.algorithms import expand_derivatives

    return expand_derivatives(ufl.derivative(ufl.derivative(F, u), u)).empty()


@dataclass
class Counters:
    """Every Newton solve of a problem, failed ones included: solves, iterations."""

    solves: int = 0
    iterations: int = 0
    failures: int = 0


class EnrichedProblem:
    """Residual/Jacobian of (F_bg, F_cut [+ F_faces]) on an ``EnrichedSpace``, solved by SNES.

    ``u_bg`` (Function on bg.V) and ``w`` (Function on es.W) are the coefficient fields
    the forms are written in. ``F_faces`` (a cut-mesh form, test on es.W) is added to
    F_cut; given it, F_bg and F_cut must be affine in the unknowns (``is_affine``):
    their Jacobian is assembled once, and only F_faces' (crack faces: few facets) at
    each Newton iteration. ``source``: a vector (layout of U, owned by the caller, who
    may change its values between solves) added to F. ``column_loads``: loads
    proportional to single unknowns. ``constraints``: held unknowns (the void dofs of
    the space are added, held at 0). ``linear``: one linear solve (``ksponly``).
    ``jit_options``: of the cut-mesh forms (default: the space's ``jit_options``).
    """

    def __init__(self, es, F_bg, F_cut, u_bg: fem.Function, w: fem.Function, *, petsc_options_prefix: str,
                 F_faces=None, source: PETSc.Vec | None = None, column_loads: tuple[ColumnLoad, ...] = (),
                 constraints: Constraints | None = None, petsc_options: dict | None = None,
                 linear: bool = False, jit_options: dict | None = None):
        if not petsc_options_prefix:
            raise ValueError("EnrichedProblem: petsc_options_prefix is required")
        self.es, self.u_bg, self.w = es, u_bg, w
        # wall times (s): Jacobian assembly, PᵀAP (and the sum of the parts), residual
        # assembly, the constraints, Newton solves and the rest of them (the linear solves)
        self.timings = {"assembly": 0.0, "PtAP": 0.0, "residual": 0.0, "constraints": 0.0, "Newton": 0.0,
                        "linear solve": 0.0}
        self.counters = Counters()
        t0 = time.perf_counter()
        jit = es.jit_options if jit_options is None else jit_options  # the cut-mesh forms'
        F_all = F_cut if F_faces is None else F_cut + F_faces
        self.F = [fem.form(F_bg), fem.form(F_all, jit_options=jit)]
        J = [[fem.form(ufl.derivative(F_bg, u_bg)), None],
             [None, fem.form(ufl.derivative(F_cut, w), jit_options=jit)]]
        P = es.P
        self.P = P
        self.J = J  # the Jacobian forms of the [background | cut] blocks
        # one part per block, each with its own matrix and rows of P: a matrix per form
        # keeps the block size of its space (creating the stacked [background | cut]
        # matrix instead cost 0.2-0.5 s per geometry at 30k cells)
        nb = 2 * es.bg.imap.size_local
        nw = es.W.dofmap.index_map.size_local * es.W.dofmap.index_map_bs
        P_bg, P_cut = self._row_blocks(P, ((0, nb), (nb, nw)))
        self._parts = [_JacobianPart(fpetsc.create_matrix(J[0][0]), J[0][0], P_bg, constant=F_faces is not None),
                       _JacobianPart(fpetsc.create_matrix(J[1][1]), J[1][1], P_cut, constant=F_faces is not None)]
        if F_faces is not None:
            J_nl = fem.form(ufl.derivative(F_faces, w), jit_options=jit)
            self._parts.append(_JacobianPart(fpetsc.create_matrix(J_nl), J_nl, P_cut, constant=False))
        self.timings["forms"] = time.perf_counter() - t0
        self.x = P.createVecRight()
        self._y = P.createVecLeft()
        self._r = P.createVecLeft()
        self.b = [fpetsc.create_vector(f.function_spaces[0]) for f in self.F]
        self.nb = 2 * es.bg.imap.size_local
        self.nw = es.W.dofmap.index_map.size_local * es.W.dofmap.index_map_bs
        self.source = source
        self.linear = linear
        c = constraints or Constraints(np.empty(0, PETSc.IntType))
        void = np.setdiff1d(es.void_dofs(), c.dofs)
        self.constraints = Constraints(np.concatenate([c.dofs, void]), np.concatenate([c.values, np.zeros(len(void))]))
        self._columns = [(cl.column, self._column_vector(cl), cl.scale) for cl in column_loads]
        self.K = None
        self._fixed = self._fixed_part()
        self._assemble_K(self.x)
        self._check_stiffness()
        self._K_current = True  # K holds the Jacobian at self.x (reused once if linear)
        self.snes = PETSc.SNES().create(es.comm)
        self.f = P.createVecRight()
        self.snes.setFunction(self._F, self.f)
        self.snes.setJacobian(self._J, self.K)
        self.prefix = petsc_options_prefix
        self._set_options(petsc_options or {})
        self.history: list[float] = []
        self.snes.setMonitor(lambda s, it, norm: self.history.append(norm))

    @staticmethod
    def _row_blocks(P: PETSc.Mat, blocks) -> list[PETSc.Mat]:
        """The rows [start, start + n) (local, on every rank) of P for each (start, n)."""
        r0 = P.getOwnershipRange()[0]
        comm = P.getComm()
        cols = PETSc.IS().createStride(P.getLocalSize()[1], P.getOwnershipRangeColumn()[0], 1, comm=comm)
        out = []
        for start, n in blocks:
            rows = PETSc.IS().createStride(n, r0 + start, 1, comm=comm)
            out.append(P.createSubMatrix(rows, cols))
            rows.destroy()
        cols.destroy()
        return out

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.destroy()
        return False

    def _set_options(self, options: dict) -> None:
        """Set the options (defaults where the caller set nothing) under the prefix and
        ``setFromOptions`` (``options_set``); they are set again around each solve."""
        opts = dict(DEFAULT_OPTIONS)
        if self.linear:
            opts.update(snes_type="ksponly", **ONE_FACTORISATION)
            opts.pop("snes_linesearch_type")
        opts.update(options)
        self.damping = float(opts.get("snes_linesearch_maxlambda", opts.get("snes_linesearch_damping", 1.0)))
        self.options = opts
        self.snes.setOptionsPrefix(self.prefix)
        with options_set(self.prefix, opts):
            self.snes.setFromOptions()

    def _set_damping(self, damping: float) -> None:
        """The line search's largest (the basic one's fixed) step length
        (``-snes_linesearch_maxlambda``; ``-snes_linesearch_damping`` before PETSc 3.24)."""
        with options_set(self.prefix, {"snes_linesearch_maxlambda": damping, "snes_linesearch_damping": damping}):
            self.snes.getLineSearch().setFromOptions()

    # -- field transfer -----------------------------------------------------------
    def update_fields(self, x: PETSc.Vec) -> None:
        """u_bg, w ← P x."""
        self.P.mult(x, self._y)
        y = self._y.array_r
        self.u_bg.x.array[: self.nb] = y[: self.nb]
        self.w.x.array[: self.nw] = y[self.nb: self.nb + self.nw]
        self.u_bg.x.scatter_forward()
        self.w.x.scatter_forward()

    def _assemble_r(self, forms=None) -> None:
        """self._r ← [b_bg; b_cut] of the residual forms (or of other linear forms)."""
        for b, F in zip(self.b, forms or self.F):
            with b.localForm() as loc:
                loc.set(0.0)
            fpetsc.assemble_vector(b, F)
            b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        r = self._r.array
        r[: self.nb] = self.b[0].array_r[: self.nb]
        r[self.nb:] = self.b[1].array_r[: self.nw]

    def _column_vector(self, cl: ColumnLoad) -> PETSc.Vec:
        """Pᵀ[b_bg; b_cut] of a column load, zero on the constrained rows."""
        self._assemble_r([fem.form(cl.L_bg), fem.form(cl.L_cut)])
        b = self.P.createVecRight()
        self.P.multTranspose(self._r, b)
        b.array[self.constraints.dofs - b.getOwnershipRange()[0]] = 0.0
        return b

    def _fixed_part(self) -> PETSc.Mat:
        """The Jacobian terms that do not change: the load columns c_j b_j e_jᵀ, and a
        unit diagonal on the constrained dofs so that K's pattern has every diagonal
        they need (holding them then never reallocates K)."""
        from scipy import sparse

        n_loc, n_glob = self.P.getSizes()[1]
        r0 = self.x.getOwnershipRange()[0]
        d = self.constraints.dofs
        R, C, V = [d - r0], [d], [np.ones(len(d))]
        for j, b, scale in self._columns:
            rows = np.nonzero(b.array_r)[0]
            R.append(rows)
            C.append(np.full(len(rows), j))
            V.append(scale * b.array_r[rows])
        csr = sparse.coo_matrix((np.concatenate(V), (np.concatenate(R), np.concatenate(C))),
                                shape=(n_loc, n_glob)).tocsr()
        csr.sum_duplicates()
        csr.sort_indices()
        M = PETSc.Mat().createAIJ(((n_loc, n_glob), (n_loc, n_glob)), comm=self.es.comm,
                                  csr=(csr.indptr.astype(PETSc.IntType), csr.indices.astype(PETSc.IntType), csr.data))
        M.assemble()
        return M

    def _column_value(self, x: PETSc.Vec, j: int) -> float:
        return global_values(self.es.comm, x, np.array([j]))[0]

    def _assemble_K(self, x: PETSc.Vec) -> None:
        """K ← Σ PᵀAP over the Jacobian's parts (a constant part only once) + the fixed
        part, then the constraints (K_ii = 1, row and column i zero otherwise)."""
        ta = tp = 0.0
        self.update_fields(x)
        for part in self._parts:
            if part.K is not None and part.constant:
                continue
            t0 = time.perf_counter()
            part.A.zeroEntries()
            fpetsc.assemble_matrix(part.A, part.J)
            part.A.assemble()
            t1 = time.perf_counter()
            if part.K is None:
                part.K = part.A.PtAP(part.P)
            else:
                part.A.PtAP(part.P, result=part.K)
            ta, tp = ta + t1 - t0, tp + time.perf_counter() - t1
        t1 = time.perf_counter()
        if self.K is None:  # own pattern: the union of the parts' and the fixed part's
            self.K = self._fixed.duplicate(copy=True)
            for part in self._parts:
                self.K.axpy(1.0, part.K, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
            self.K.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        else:
            self.K.zeroEntries()
            self.K.axpy(1.0, self._fixed, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
            for part in self._parts:
                self.K.axpy(1.0, part.K, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        t2 = time.perf_counter()
        self.K.zeroRowsColumns(self.constraints.dofs, diag=1.0)
        self.timings["constraints"] += time.perf_counter() - t2
        self.timings["assembly"] += ta
        self.timings["PtAP"] += tp + t2 - t1

    def _check_stiffness(self) -> None:
        """Every displacement unknown that is not held has stiffness: a zero diagonal
        would be a dof the cut classification should have dropped (a singular K, which
        MUMPS would only report as a failed factorisation)."""
        d = np.abs(self.K.getDiagonal().array_r)
        es = self.es
        r0 = self.x.getOwnershipRange()[0]
        cols = np.setdiff1d(np.concatenate([es.columns.owned("u"), es.columns.owned("enriched")]),
                            self.constraints.dofs) - r0
        scale = es.comm.allreduce(d.max() if len(d) else 0.0, op=MPI.MAX)
        bad = cols[d[cols] <= 1e-12 * scale] + r0
        n = es.comm.allreduce(len(bad), op=MPI.SUM)
        if n:
            raise SolveError(f"{n} displacement unknowns without stiffness (global indices "
                             f"{bad[:5].tolist()}...): the enriched space has dofs the cut classification "
                             "should have dropped", -3, [])

    # -- SNES callbacks ---------------------------------------------------------
    def _F(self, snes, x, f):
        t0 = time.perf_counter()
        self.update_fields(x)
        self._assemble_r()
        self.P.multTranspose(self._r, f)
        if self.source is not None:
            f.axpy(1.0, self.source)
        for j, b, scale in self._columns:
            f.axpy(scale * self._column_value(x, j), b)
        r0 = f.getOwnershipRange()[0]
        c = self.constraints
        f.array[c.dofs - r0] = x.array_r[c.dofs - r0] - c.values
        self.timings["residual"] += time.perf_counter() - t0

    def _J(self, snes, x, J, Pm):
        if self.linear and self._K_current:
            return  # a linear problem's Jacobian does not depend on x
        self._assemble_K(x)
        self._K_current = True

    def solve(self, x0: PETSc.Vec | None = None, linesearch: str | None = None, damping: float | None = None,
              max_it: int | None = None) -> PETSc.Vec:
        """Solve F(U) = 0 from x0 (default: the current ``x``); raises SolveError.
        For this solve only: ``linesearch``, a PETSc line-search type (e.g. "l2");
        ``damping``, the fixed step length of the line search (``-snes_linesearch_damping``);
        ``max_it``, the Newton iteration limit."""
        if x0 is not None:
            x0.copy(self.x)
        if linesearch is not None or damping is not None or max_it is not None:
            ls = self.snes.getLineSearch()
            old_type, old_it = ls.getType(), self.snes.getTolerances()[3]
            ls.setType(linesearch or old_type)
            if damping is not None:
                self._set_damping(damping)
            self.snes.setTolerances(max_it=old_it if max_it is None else max_it)
            try:
                return self.solve()
            finally:
                ls.setType(old_type)
                if damping is not None:
                    self._set_damping(self.damping)
                self.snes.setTolerances(max_it=old_it)
        self.history.clear()
        tm = self.timings
        t0, inner = time.perf_counter(), tm["assembly"] + tm["PtAP"] + tm["residual"] + tm["constraints"]
        self.counters.solves += 1
        try:
            # set again while solving: the factorisation reads its options (e.g. MUMPS's
            # mat_mumps_icntl_*) when PCSetUp creates it, inside the solve
            with options_set(self.prefix, self.options):
                self.snes.solve(None, self.x)
        except PETSc.Error as exc:  # e.g. a singular factorisation inside MUMPS
            self.counters.iterations += self.snes.getIterationNumber()
            self.counters.failures += 1
            self.x = self.x.duplicate()  # the failed solve leaves x locked read-only
            raise SolveError(f"linear solver failed inside SNES (PETSc error {exc.ierr}) after "
                             f"{self.snes.getIterationNumber()} iterations", -3, list(self.history)) from exc
        finally:
            wall = time.perf_counter() - t0
            tm["Newton"] += wall
            tm["linear solve"] += wall - (tm["assembly"] + tm["PtAP"] + tm["residual"] + tm["constraints"] - inner)
        reason = self.snes.getConvergedReason()
        self.counters.iterations += self.snes.getIterationNumber()
        if reason <= 0:
            self.counters.failures += 1
            raise SolveError(f"SNES did not converge (reason {reason}) after "
                             f"{self.snes.getIterationNumber()} iterations", reason, list(self.history))
        self.update_fields(self.x)
        return self.x

    def destroy(self):
        parts = [o for p in self._parts for o in (p.A, p.K, p.P)]
        cols = [b for _, b, _ in self._columns]
        objs = (self.snes, self.K, self._fixed, *parts, *cols, self.x, self._y, self._r, self.f, *self.b)
        for o in {id(o): o for o in objs if o is not None}.values():
            o.destroy()
