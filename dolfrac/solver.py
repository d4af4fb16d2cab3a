"""Monolithic PETSc SNES on the enriched system.

The unknown is the background vector U = [u_std | enriched dofs (| pressure ...)]
(``EnrichedSpace.columns``). The residual and Jacobian are assembled by DOLFINx on
the background standard region and on the cut mesh from the UFL forms, stacked as
[background V | cut W] rows, and pulled back with the prolongation P:

    F(U) = Pᵀ r(P U),     K(U) = Pᵀ A(P U) P     (MatPtAP).

Dirichlet constraints (on standard dofs) and dofs without stiffness (nodes whose
support is all inside a cavity) are pinned: F_i = U_i, K_ii = 1. Convergence is the
paper's Eq. (14), ‖δU‖ ≤ 10⁻⁶‖U‖ (``-snes_stol``), or a small residual; every solver
knob is a PETSc option under the problem's prefix (default ``dolfrac_``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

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


class SolveError(RuntimeError):
    """A solve that did not converge; ``history`` holds the residual norms."""

    def __init__(self, message: str, reason: int, history: list[float]):
        super().__init__(message)
        self.reason, self.history = reason, history


def set_options(prefix: str, options: dict) -> None:
    opts = PETSc.Options()
    for k, v in options.items():
        opts[f"{prefix}{k}"] = v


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


class EnrichedProblem:
    """Residual/Jacobian of (F_bg, F_cut) on an ``EnrichedSpace``, solved by SNES.

    ``u_bg`` (Function on bg.V) and ``w`` (Function on es.W) are the coefficient
    fields the forms were written in; ``pinned`` are constrained columns (global
    indices of U owned by this rank), e.g. from ``dirichlet_dofs``, held at
    ``pin_values`` (zero unless set; start from x = those values).

    ``F_nonlinear`` (a cut-mesh form, test on es.W) is added to F_cut. Given it,
    F_bg and F_cut must be affine in the unknowns (``is_affine``): their Jacobian is
    assembled once, and only F_nonlinear's (the HF faces: few facets) at each Newton
    iteration.
    """

    def __init__(self, es, F_bg, F_cut, u_bg: fem.Function, w: fem.Function,
                 pinned: np.ndarray, prefix: str = "dolfrac_", options: dict | None = None,
                 linear: bool = False, jit_options: dict | None = None, F_nonlinear=None):
        self.es, self.u_bg, self.w = es, u_bg, w
        # wall times (s): Jacobian assembly and PᵀAP, residual assembly, Newton solves and
        # the rest of them (the linear solves)
        self.timings = {"assembly": 0.0, "PtAP": 0.0, "residual": 0.0, "Newton": 0.0, "linear solve": 0.0}
        t0 = time.perf_counter()
        jit = jit_options or {}
        F_all = F_cut if F_nonlinear is None else F_cut + F_nonlinear
        self.F = [fem.form(F_bg, jit_options=jit), fem.form(F_all, jit_options=jit)]
        J_bg = ufl.derivative(F_bg, u_bg)
        J_cut = ufl.derivative(F_cut, w)
        self.J = [[fem.form(J_bg, jit_options=jit), None], [None, fem.form(J_cut, jit_options=jit)]]
        self.A = fpetsc.create_matrix(self.J)
        P = es.P
        self.P = P
        # with F_nonlinear, F_bg and F_cut are affine (their part is assembled once) and
        # only F_nonlinear's (cut mesh, e.g. the HF faces) is re-assembled at each iteration
        self._parts = [_JacobianPart(self.A, self.J, P, constant=F_nonlinear is not None)]
        if F_nonlinear is not None:
            J_nl = fem.form(ufl.derivative(F_nonlinear, w), jit_options=jit)
            r0 = P.getOwnershipRange()[0]
            nb = 2 * es.bg.imap.size_local
            nw = es.W.dofmap.index_map.size_local * es.W.dofmap.index_map_bs
            rows = PETSc.IS().createStride(nw, r0 + nb, 1, comm=es.comm)
            cols = PETSc.IS().createStride(P.getLocalSize()[1], P.getOwnershipRangeColumn()[0], 1, comm=es.comm)
            self._parts.append(_JacobianPart(fpetsc.create_matrix(J_nl), J_nl, P.createSubMatrix(rows, cols),
                                             constant=False))
        self.timings["forms"] = time.perf_counter() - t0
        self.x = P.createVecRight()
        self._y = P.createVecLeft()
        self._r = P.createVecLeft()
        self.b = [fpetsc.create_vector(f.function_spaces[0]) for f in self.F]
        self.nb = 2 * es.bg.imap.size_local
        self.nw = es.W.dofmap.index_map.size_local * es.W.dofmap.index_map_bs
        self.prefix = prefix
        opts = dict(DEFAULT_OPTIONS)
        if linear:
            opts["snes_type"] = "ksponly"
            opts.pop("snes_linesearch_type")
        opts.update(options or {})
        set_options(prefix, opts)
        self.linear = linear
        self.rhs_extra: PETSc.Vec | None = None  # a constant added to F (fluid sources)
        self.column_loads: list[tuple[int, PETSc.Vec, float]] = []  # (j, b, scale): F += scale·U_j·b
        self.K = None
        self._assemble_K(self.x)
        self.pinned = self._with_void_dofs(np.asarray(pinned, dtype=PETSc.IntType))
        self.pin_values = np.zeros(len(self.pinned))  # F_i = U_i − value on the pinned dofs
        self._apply_pins(self.K)
        self._K_current = True  # K holds the Jacobian at self.x (reused once if linear)
        self.snes = PETSc.SNES().create(es.comm)
        self.snes.setOptionsPrefix(prefix)
        self.f = P.createVecRight()
        self.snes.setFunction(self._F, self.f)
        self.snes.setJacobian(self._J, self.K)
        self.snes.setFromOptions()
        self.history: list[float] = []
        self.snes.setMonitor(lambda s, it, norm: self.history.append(norm))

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

    def add_column_load(self, L_bg, L_cut, column: int, scale: float = 1.0) -> None:
        """A load proportional to one unknown: F += scale·U_j·Pᵀ[b_bg; b_cut], b the
        linear forms L_bg (test: bg.V) and L_cut (test: es.W), with its Jacobian
        column. E.g. the wellbore pressure (a fluid dof) on the meshed wellbore wall."""
        self._assemble_r([fem.form(L_bg), fem.form(L_cut)])
        b = self.P.createVecRight()
        self.P.multTranspose(self._r, b)
        r0 = b.getOwnershipRange()[0]
        b.array[self.pinned - r0] = 0.0
        self.column_loads.append((int(column), b, float(scale)))
        self._assemble_K(self.x)
        self._apply_pins(self.K)
        self.snes.setJacobian(self._J, self.K)

    def _column_value(self, x: PETSc.Vec, j: int) -> float:
        lo, hi = x.getOwnershipRange()
        return self.es.comm.allreduce(float(x.array_r[j - lo]) if lo <= j < hi else 0.0, op=MPI.SUM)

    def _assemble_K(self, x: PETSc.Vec) -> None:
        """K ← Σ PᵀAP over the Jacobian's parts (a constant part only once); K is the
        one part's PᵀAP itself when there is one part and no column load."""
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
                part.K.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)  # pins add diagonals
            else:
                part.A.PtAP(part.P, result=part.K)
            ta, tp = ta + t1 - t0, tp + time.perf_counter() - t1
        t1 = time.perf_counter()
        first = self._parts[0].K
        if len(self._parts) == 1 and not self.column_loads:
            self.K = first
        elif self.K is None or self.K is first:  # own pattern: the union of the parts'
            self.K = first.duplicate(copy=True)
            for part in self._parts[1:]:
                self.K.axpy(1.0, part.K, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
            self.K.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
        else:
            self.K.zeroEntries()
            for part in self._parts:
                self.K.axpy(1.0, part.K, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        self.timings["assembly"] += ta
        self.timings["PtAP"] += tp + time.perf_counter() - t1

    def _with_void_dofs(self, pinned: np.ndarray) -> np.ndarray:
        """Add the dofs with a (numerically) zero diagonal: no stiffness at all."""
        d = self.K.getDiagonal()
        a = np.abs(d.array_r)
        scale = self.es.comm.allreduce(a.max() if len(a) else 0.0, op=MPI.MAX)
        r0 = self.K.getOwnershipRange()[0]
        void = np.nonzero(a <= 1e-12 * scale)[0].astype(PETSc.IntType) + r0
        if len(self.es.columns.blocks) > 2:  # fluid dofs: a zero diagonal is a closed crack, not a void
            void = np.setdiff1d(void, self.es.columns.global_indices(2))
        return np.union1d(pinned, void).astype(PETSc.IntType)

    def _apply_pins(self, K: PETSc.Mat) -> None:
        K.zeroRowsColumns(self.pinned, diag=1.0)
        for j, b, scale in self.column_loads:
            lo = b.getOwnershipRange()[0]
            rows = np.nonzero(b.array_r)[0]
            K.setValues((rows + lo).astype(PETSc.IntType), [j], scale * b.array_r[rows][:, None],
                        addv=PETSc.InsertMode.ADD_VALUES)
        if self.column_loads:
            K.assemble()

    # -- SNES callbacks ---------------------------------------------------------
    def _F(self, snes, x, f):
        t0 = time.perf_counter()
        self.update_fields(x)
        self._assemble_r()
        self.P.multTranspose(self._r, f)
        if self.rhs_extra is not None:
            f.axpy(1.0, self.rhs_extra)
        for j, b, scale in self.column_loads:
            f.axpy(scale * self._column_value(x, j), b)
        r0 = f.getOwnershipRange()[0]
        fa = f.array
        fa[self.pinned - r0] = x.array_r[self.pinned - r0] - self.pin_values
        self.timings["residual"] += time.perf_counter() - t0

    def _J(self, snes, x, J, Pm):
        if self.linear and self._K_current:
            return  # a linear problem's Jacobian does not depend on x
        self._assemble_K(x)
        self._apply_pins(self.K)
        self._K_current = True

    def solve(self, x0: PETSc.Vec | None = None, linesearch: str | None = None) -> PETSc.Vec:
        """Solve F(U) = 0 from x0 (default: the current ``x``); raises SolveError.
        ``linesearch``: a PETSc line-search type for this solve only (e.g. "l2")."""
        if x0 is not None:
            x0.copy(self.x)
        if linesearch is not None:
            ls = self.snes.getLineSearch()
            old = ls.getType()
            ls.setType(linesearch)
            try:
                return self.solve()
            finally:
                ls.setType(old)
        self.history.clear()
        tm = self.timings
        t0, inner = time.perf_counter(), tm["assembly"] + tm["PtAP"] + tm["residual"]
        try:
            self.snes.solve(None, self.x)
        except PETSc.Error as exc:  # e.g. a singular factorisation inside MUMPS
            self.x = self.x.duplicate()  # the failed solve leaves x locked read-only
            raise SolveError(f"linear solver failed inside SNES (PETSc error {exc.ierr}) after "
                             f"{self.snes.getIterationNumber()} iterations", -3, list(self.history)) from exc
        finally:
            wall = time.perf_counter() - t0
            tm["Newton"] += wall
            tm["linear solve"] += wall - (tm["assembly"] + tm["PtAP"] + tm["residual"] - inner)
        reason = self.snes.getConvergedReason()
        if reason <= 0:
            raise SolveError(f"SNES did not converge (reason {reason}) after "
                             f"{self.snes.getIterationNumber()} iterations", reason, list(self.history))
        self.update_fields(self.x)
        return self.x

    def destroy(self):
        parts = [o for p in self._parts for o in (p.A, p.K, p.P if p.P is not self.P else None)]
        for o in {id(o): o for o in (self.snes, self.K, *parts, self.x, self._y, self._r, self.f, *self.b)
                  if o is not None}.values():
            o.destroy()


def dirichlet_dofs(es, nodes_by_component: list[np.ndarray]) -> np.ndarray:
    """Global U indices of the dofs (owned background nodes) constrained in component
    k (``nodes_by_component[k]``: local node indices): the standard dof and, where
    the node is enriched, the enriched dofs of that component, so that u_k = 0 holds
    along the constrained boundary also where a crack meets it (the enrichment
    functions do not vanish there)."""
    cols, enr_cols = es.columns.global_indices(0), es.columns.global_indices(1)
    no = es.bg.imap.size_local
    out = []
    for k, n in enumerate(nodes_by_component):
        n = n[n < no]
        out.append(cols[2 * n + k])
        for s in es.slots:
            first = s.dof_first[n]
            first = first[first >= 0]
            for li in range(s.kind.n_functions):
                out.append(enr_cols[first + 2 * li + k])
    return np.concatenate(out).astype(PETSc.IntType) if out else np.empty(0, PETSc.IntType)
