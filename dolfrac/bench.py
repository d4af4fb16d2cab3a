"""``dolfrac bench``: wall time per phase of a static XFEM solve, against a plain solve
(``--propagation``/``--hydraulic``/``--two-hf``: per step of whole driver runs, ``run_steps``;
``--voids``: the cost of the void dofs and a quasi-static run with three voids,
``run_voids``; ``--scaling``: the static Griffith case and the two-stage wellbore at
several sizes on 1 and 2 ranks, ``run_scaling``).

The Griffith case of ``verification.griffith`` (plate 10 m × 30 m, centre crack
(−1, 0)–(1, 0), E = 30 GPa, ν = 0.2, plane strain, 1 MPa on top, bottom roller and one
point fixed in x) is built on a uniform mesh at each requested cell count and solved
once. Phases (seconds, max over MPI ranks):

- ``meshing``: ``meshing.build`` (gmsh on rank 0 + distribution), uniform size h chosen
  for the cell count (within ±15 %, rebuilt with a corrected h if it misses);
- ``model setup``: ``ElasticModel`` (background vector P1 space, edge tags, constraints);
- ``classify+node sets``, ``cut+integration mesh``, ``P``: ``EnrichedSpace.timings``;
- ``forms (cold JIT)``: the four ``fem.form`` calls of ``EnrichedProblem`` with a fresh,
  empty FFCx cache directory (measured once per run, at the first size: the kernels do
  not depend on the mesh); ``forms (cached)``: the same calls again, default cache;
- ``assembly``, ``PtAP``: ``EnrichedProblem.timings`` per Jacobian assembly (the mean
  over the constructor's assembly and any inside the SNES solve: none for a linear
  problem, whose K is reused; ``assemblies`` counts them);
- ``solve``: a standalone KSP solve of the final system K (preonly + LU/MUMPS, from a
  fresh KSP: symbolic + numeric factorisation + solve), best of ``repeat``; ``snes`` is
  the wall time of ``EnrichedProblem.solve`` for reference (residual assembly, KSP solve
  and any Jacobian re-assembly; ``snes_minus_assembly`` without the latter);
- ``SIF``: ``ElasticModel.sifs`` (3 radii, both tips);
- ``plain solve`` (the floor): vector P1 elasticity on the same background mesh without
  crack, assembled with ``dolfinx.fem.petsc`` and solved by exactly the same KSP code.

Target (issue item 10): at the largest size, cut + integration mesh + P + assembly +
PtAP ≤ 1.5 × plain solve (``overhead_ratio``, ``target_met``). Non-zeros of the stacked
matrix A = [background | cut] and of K = Pᵀ A P are reported as ``nnz``; ``nnz_ratio``
= nnz(A)/nnz(K). ``nnz_ratio_cut`` compares the cut-mesh block of A with the part of K
it maps to (the rows and columns of K that P couples to the cut mesh): the layout
measure of ``docs/architecture.md`` (34× for the all-fields layout, 1.2–1.5× for the split one).
"""

from __future__ import annotations

import json
import math
import resource
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from dolfrac import analytic, meshing
from dolfrac import xfem
from dolfrac import solver as slv
from dolfrac.forms import elasticity as el
from dolfrac.xfem.geometry import Crack
from dolfrac.models.elastic import Constraint, ElasticModel, State

E, NU = 30e9, 0.2
WIDTH, HEIGHT = 10.0, 30.0
BOTTOM, TOP = 3, 4
SIGMA = 1e6
TARGET_RATIO = 1.5
# triangles per unit of 2·area/h² of gmsh's Frontal-Delaunay "plate" mesh (measured:
# 1.161–1.169 for h = 0.1–0.4 m)
CELL_FACTOR = 1.163
SIZE_TOLERANCE = 0.15

PHASES = ("meshing", "model setup", "classify+node sets", "cut+integration mesh", "P",
          "forms (cold JIT)", "forms (cached)", "assembly", "PtAP", "solve", "SIF", "plain solve")
OVERHEAD = ("cut+integration mesh", "P", "assembly", "PtAP")
KSP_OPTIONS = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps", **slv.ONE_FACTORISATION}


def mesh_size(n_cells: int) -> float:
    """Uniform mesh size h (m) that gives about ``n_cells`` triangles on the plate."""
    return float(np.sqrt(2 * WIDTH * HEIGHT * CELL_FACTOR / n_cells))


def _max(comm, t: float) -> float:
    return float(comm.allreduce(t, op=MPI.MAX))


def _nnz(A: PETSc.Mat) -> int:
    return int(A.getInfo(PETSc.Mat.InfoType.GLOBAL_SUM)["nz_used"])


def build_mesh(n_cells: int, comm=MPI.COMM_WORLD):
    """The plate mesh with n_cells ± 15 % triangles: (MeshData, h, seconds of the last
    build). The size estimate is corrected and the mesh rebuilt if it misses."""
    h = mesh_size(n_cells)
    for _ in range(3):
        comm.Barrier()
        t0 = time.perf_counter()
        md = meshing.build("plate", comm=comm, width=WIDTH, height=HEIGHT, h=h)
        t = _max(comm, time.perf_counter() - t0)
        n = md.mesh.topology.index_map(2).size_global
        if abs(n - n_cells) <= SIZE_TOLERANCE * n_cells:
            break
        h *= np.sqrt(n / n_cells)
    return md, h, t


def time_ksp(K: PETSc.Mat, b: PETSc.Vec, x: PETSc.Vec, prefix: str, repeat: int = 1) -> float:
    """Best wall time (max over ranks) of a fresh KSP (preonly + LU/MUMPS) set up on K
    and solving K x = b: symbolic + numeric factorisation + triangular solves."""
    comm = K.getComm().tompi4py()
    best = np.inf
    for _ in range(repeat):
        ksp = PETSc.KSP().create(comm)
        ksp.setOptionsPrefix(prefix)
        ksp.setOperators(K)
        with slv.options_set(prefix, KSP_OPTIONS):  # MUMPS reads its options in setUp
            ksp.setFromOptions()
            comm.Barrier()
            t0 = time.perf_counter()
            ksp.setUp()
            ksp.solve(b, x)
            t = _max(comm, time.perf_counter() - t0)
        reason = ksp.getConvergedReason()
        ksp.destroy()
        if reason <= 0:
            raise RuntimeError(f"benchmark KSP ({prefix}) failed, reason {reason}")
        best = min(best, t)
    return best


def plain_solve(model: ElasticModel, repeat: int = 1) -> tuple[float, int]:
    """The floor: standard vector P1 elasticity on the background mesh (no crack), with
    the Griffith loads and constraints, assembled by dolfinx.fem.petsc; returns the KSP
    solve time and nnz of its matrix."""
    bg, md = model.bg, model.md
    V = bg.V
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    ds = ufl.Measure("ds", domain=bg.mesh, subdomain_data=md.facet_tags)
    a = fem.form(ufl.inner(model.sigma_bg(el.epsilon(u)), el.epsilon(v)) * ufl.dx)
    L = fem.form(ufl.dot(fem.Constant(bg.mesh, np.array([0.0, SIGMA])), v) * ds(TOP))
    bcs = [fem.dirichletbc(PETSc.ScalarType(0), (2 * n + k).astype(np.int32), V.sub(k))
           for k, n in enumerate(model.constrained_nodes)]
    A = fpetsc.assemble_matrix(a, bcs=bcs)
    A.assemble()
    b = fpetsc.assemble_vector(L)
    fpetsc.apply_lifting(b, [a], [bcs])
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    fpetsc.set_bc(b, bcs)
    x = A.createVecRight()
    t = time_ksp(A, b, x, "dolfrac_bench_plain_", repeat)
    nnz = _nnz(A)
    for o in (A, b, x):
        o.destroy()
    return t, nnz


def _create_forms(F_bg, F_cut, u_bg, w, jit: dict) -> float:
    """The fem.form calls of EnrichedProblem.__init__ (residual and Jacobian blocks)."""
    t0 = time.perf_counter()
    fem.form(F_bg, jit_options=jit), fem.form(F_cut, jit_options=jit)
    fem.form(ufl.derivative(F_bg, u_bg), jit_options=jit)
    fem.form(ufl.derivative(F_cut, w), jit_options=jit)
    return time.perf_counter() - t0


def cold_jit_time(comm, create) -> float:
    """Seconds (max over ranks) of ``create(jit_options)`` with a fresh, empty FFCx
    cache directory (made on rank 0, shared by all ranks, removed afterwards)."""
    path = tempfile.mkdtemp(prefix="dolfrac-bench-jit-") if comm.rank == 0 else None
    path = comm.bcast(path, root=0)
    try:
        comm.Barrier()
        t0 = time.perf_counter()
        create({"cache_dir": path})
        return _max(comm, time.perf_counter() - t0)
    finally:
        comm.Barrier()
        if comm.rank == 0:
            shutil.rmtree(path, ignore_errors=True)


def _cut_region_nnz(problem: slv.EnrichedProblem) -> int:
    """nnz of K restricted to the columns that P couples to cut-mesh rows."""
    P, K = problem.P, problem.K
    indptr, cols, _ = P.getValuesCSR()
    touched = np.unique(cols[indptr[problem.nb]:])
    mark = P.createVecRight()
    mark.set(0.0)
    mark.setValues(touched.astype(PETSc.IntType), np.ones(len(touched)), addv=PETSc.InsertMode.INSERT_VALUES)
    mark.assemble()
    c0 = mark.getOwnershipRange()[0]
    own = (np.nonzero(mark.array_r > 0)[0] + c0).astype(PETSc.IntType)
    iset = PETSc.IS().createGeneral(own, comm=mark.getComm())
    sub = K.createSubMatrix(iset, iset)
    n = _nnz(sub)
    for o in (sub, iset, mark):
        o.destroy()
    return n


def measure(n_cells: int, comm=MPI.COMM_WORLD, cold_jit: bool = True, repeat: int = 2) -> dict:
    """Build and solve the Griffith case at about ``n_cells`` cells; one result row."""
    t: dict[str, float | None] = {}
    md, h, t["meshing"] = build_mesh(n_cells, comm)
    comm.Barrier()
    t0 = time.perf_counter()
    mat = el.Material(E, NU, plane="strain")
    loads = el.Loads(tractions={TOP: (0.0, SIGMA)})
    model = ElasticModel(md, mat, loads, [Constraint((1,), boundary=BOTTOM),
                                          Constraint((0,), point=(0.0, -HEIGHT / 2))])
    t["model setup"] = _max(comm, time.perf_counter() - t0)

    # enriched space: the same calls as ElasticModel.solve
    geo = xfem.Geometry([Crack([[-1.0, 0.0], [1.0, 0.0]])])
    comm.Barrier()
    es = model.space(geo)
    for k in ("classify+node sets", "cut+integration mesh", "P"):
        t[k] = _max(comm, es.timings[k])
    cm = es.cmesh
    sigma_cut = model.constitutive(fem.Constant(cm, mat.E), fem.Constant(cm, mat.nu), mat.plane)
    lc_cut = el.LoadConstants.create(cm, loads, model.boundary_ids)
    u_bg, w = fem.Function(model.bg.V, name="u"), fem.Function(es.W, name="w")
    F_bg, F_cut = el.residuals(es, u_bg, w, model.sigma_bg, sigma_cut, loads, model.lc_bg, lc_cut)
    t["forms (cold JIT)"] = cold_jit_time(comm, lambda jit: _create_forms(F_bg, F_cut, u_bg, w, jit)) \
        if cold_jit else None
    _create_forms(F_bg, F_cut, u_bg, w, {})  # fills the default cache if it is empty
    comm.Barrier()
    t["forms (cached)"] = _max(comm, _create_forms(F_bg, F_cut, u_bg, w, {}))
    problem = slv.EnrichedProblem(es, F_bg, F_cut, u_bg, w, petsc_options_prefix=model.prefix,
                                  constraints=slv.Constraints(model.constrained_dofs(es)),
                                  petsc_options=model.petsc_options, linear=True)
    n_assemble = [1]  # the constructor assembles K once
    assemble = problem._assemble_K

    def counted(x):
        n_assemble[0] += 1
        assemble(x)

    problem._assemble_K = counted
    comm.Barrier()
    t0 = time.perf_counter()
    problem.solve()
    t_snes = _max(comm, time.perf_counter() - t0)
    na = n_assemble[0]
    t["assembly"] = _max(comm, problem.timings["assembly"] / na)
    t["PtAP"] = _max(comm, problem.timings["PtAP"] / na)

    # standalone solve of the final system (right-hand side K·U, U the SNES solution)
    K = problem.K
    b, x = K.createVecLeft(), K.createVecRight()
    K.mult(problem.x, b)
    t["solve"] = time_ksp(K, b, x, "dolfrac_bench_enriched_", repeat)
    x.axpy(-1.0, problem.x)
    solve_error = x.norm() / max(problem.x.norm(), 1e-300)

    state = State(es, u_bg, w, problem, model.sigma_bg, sigma_cut)
    comm.Barrier()
    t0 = time.perf_counter()
    sifs = model.sifs(state)
    t["SIF"] = _max(comm, time.perf_counter() - t0)

    nnz = {"A": sum(_nnz(p.A) for p in problem._parts), "K": _nnz(K)}
    Acut = fpetsc.create_matrix(problem.J[1][1])
    nnz["A_cut"] = int(Acut.getInfo(PETSc.Mat.InfoType.GLOBAL_SUM)["nz_allocated"])
    Acut.destroy()
    nnz["K_cut_region"] = _cut_region_nnz(problem)
    t["plain solve"], nnz["plain"] = plain_solve(model, repeat)
    for o in (b, x):
        o.destroy()
    problem.destroy()

    overhead = sum(t[k] for k in OVERHEAD)
    ratio = overhead / t["plain solve"]
    ref = analytic.griffith_tada(SIGMA, 1.0, WIDTH)
    return {
        "target_cells": int(n_cells),
        "cells": int(md.mesh.topology.index_map(2).size_global),
        "h": h,
        "ranks": comm.size,
        "cut_cells": int(comm.allreduce(int(es.imesh.own.sum()), op=MPI.SUM)),
        "dofs": int(es.columns.size_global),
        "enriched_dofs": int(es.n_enriched_global),
        "fields_per_cut_vertex": 2 * es.n_fields,
        "times": t,
        "assemblies": na,
        "snes": t_snes,
        "snes_minus_assembly": t_snes - (na - 1) * (t["assembly"] + t["PtAP"]),
        "solve_rel_diff": float(solve_error),
        "nnz": nnz,
        "nnz_ratio": nnz["A"] / nnz["K"],
        "nnz_ratio_cut": nnz["A_cut"] / nnz["K_cut_region"],
        "overhead": overhead,
        "overhead_ratio": ratio,
        "overhead_ratio_with_classify": (overhead + t["classify+node sets"]) / t["plain solve"],
        "target_met": bool(ratio <= TARGET_RATIO),
        "KI": [s["KI"] for s in sifs],
        "KI_rel_error": [abs(s["KI"] - ref) / ref for s in sifs],
    }


def table(rows: list[dict]):
    """A rich Table: one column per size, one row per phase."""
    from rich.table import Table

    tab = Table(title="dolfrac bench: static Griffith case, wall time (s)",
                caption=f"max over {rows[0]['ranks']} rank(s); * overhead phases; solve = standalone "
                        f"KSP (LU/MUMPS) of K, timed as the plain solve")
    tab.add_column("phase")
    for r in rows:
        tab.add_column(f"{r['cells']} cells", justify="right")

    def fmt(v, spec=".3f"):
        return "–" if v is None else format(v, spec)

    for p in PHASES:
        tab.add_row(p + (" *" if p in OVERHEAD else ""), *(fmt(r["times"][p]) for r in rows))
    tab.add_section()
    tab.add_row("snes (whole solve)", *(fmt(r["snes"]) for r in rows))
    tab.add_row("* overhead", *(fmt(r["overhead"]) for r in rows))
    tab.add_row(f"overhead / plain solve (≤ {TARGET_RATIO:g})",
                *(("[green]" if r["target_met"] else "[red]") + fmt(r["overhead_ratio"], ".2f") for r in rows))
    tab.add_row("  with classify+node sets", *(fmt(r["overhead_ratio_with_classify"], ".2f") for r in rows))
    tab.add_section()
    tab.add_row("dofs (enriched)", *(f"{r['dofs']} ({r['enriched_dofs']})" for r in rows))
    tab.add_row("cut-mesh cells", *(str(r["cut_cells"]) for r in rows))
    tab.add_row("nnz A / K", *(f"{r['nnz']['A']} / {r['nnz']['K']}" for r in rows))
    tab.add_row("nnz ratio A/K", *(fmt(r["nnz_ratio"], ".2f") for r in rows))
    tab.add_row("nnz ratio A_cut/K_cut", *(fmt(r["nnz_ratio_cut"], ".2f") for r in rows))
    tab.add_row("nnz plain", *(str(r["nnz"]["plain"]) for r in rows))
    tab.add_row("K_I error (max of tips)", *(fmt(max(r["KI_rel_error"]), ".2%") for r in rows))
    return tab


def run(sizes=(5000, 20000, 80000), propagation: bool = False, hydraulic: bool = False,
        json_path: Path | str | None = None, comm=MPI.COMM_WORLD, cold_jit: bool = True,
        repeat: int = 2, warmup: bool = True, quiet: bool = False, voids: bool = False,
        two_hf: bool = False) -> dict:
    """Run the static benchmark at each size (about that many cells); print the table
    (rank 0, stderr) and write the JSON document to ``json_path``; return it.

    ``warmup``: first run the smallest size once, unreported, so that one-time costs
    (imports, first calls, filling the default FFCx cache) stay out of the table.
    ``cold_jit``: measure form creation with an empty FFCx cache at the first size (it
    compiles every kernel: about a minute or more). ``repeat``: KSP solves timed per
    size (best kept). ``propagation``/``hydraulic``/``two_hf``: instead, time propagation
    steps (``run_steps``); ``voids``: instead, the cost of the void dofs (``run_voids``)."""
    if voids:
        return run_voids(json_path, comm, quiet)
    if propagation or hydraulic or two_hf:
        return run_steps(propagation, hydraulic, json_path, comm, quiet, two_hf=two_hf)
    from rich.console import Console

    import sys

    console = Console(stderr=True, width=None if sys.stderr.isatty() else 120)
    say = (lambda m: None) if quiet or comm.rank != 0 else (lambda m: console.print(m, markup=False))
    if warmup and sizes:
        say(f"bench: warm-up run at ~{min(sizes)} cells (not reported) ...")
        measure(int(min(sizes)), comm, cold_jit=False, repeat=1)
    rows = []
    for i, n in enumerate(sizes):
        say(f"bench: ~{n} cells ...")
        rows.append(measure(int(n), comm, cold_jit=cold_jit and i == 0, repeat=repeat))
        r = rows[-1]
        say(f"bench: {r['cells']} cells, overhead/plain solve = {r['overhead_ratio']:.2f}")
    last = rows[-1]
    doc = {
        "case": "griffith (static)",
        "ranks": comm.size,
        "phases": list(PHASES),
        "overhead_phases": list(OVERHEAD),
        "target_ratio": TARGET_RATIO,
        "solve_timing": "standalone KSP (preonly + LU/MUMPS, fresh factorisation) of K; plain: the same KSP code",
        "sizes": rows,
        "overhead_ratio": last["overhead_ratio"],
        "target_at_cells": last["cells"],
        "target_met": last["target_met"],
    }
    if comm.rank == 0:
        if not quiet:
            console.print(table(rows))
        if json_path is not None:
            path = Path(json_path)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(doc, indent=2) + "\n")
    return doc


# -- propagation and hydraulic steps ---------------------------------------------------

STEP_PHASES = {
    "rebuild": ("classify+node sets", "cut+integration mesh", "P", "forms"),
    "Newton": ("Newton",),  # of which:
    "assembly+PtAP": ("assembly", "PtAP"),
    "residual": ("residual",),
    "solve": ("linear solve",),
    "SIF": ("SIF",),
    "output": ("output",),
}


def _step_case(kind: str, refine: int):
    """The benchmark cases: the Section 3 panel (propagation), a one-wing KGD
    (hydraulic) and two HFs pumped at once (two_hf), at the default mesh (refine = 1)
    or with half the element size (refine = 2: 4× the cells).

    two_hf: the two parallel cracks of tests/test_stages.py (plate 20 m × 20 m, 0.5 m
    cells, 2a = 1 m at y = ±0.5 m in a box of 0.05 m cells), each with its own
    [[injection]] at its centre pumping 1e-4 m²/s from t = 0: one fluid network over
    two fractures, each with its own pressure, face tag and injection point (issue 11's
    many-fracture step); 8 steps of 0.1 m, or 10 of 0.05 m in 0.025 m cells."""
    from dolfrac.case import load_case, parse_case

    if kind == "two_hf":
        h_box, increment, steps = (0.05, 0.1, 8) if refine == 1 else (0.025, 0.05, 10)
        return parse_case({
            "case": {"name": f"bench_two_hf_{refine}", "kind": "hydraulic"},
            "mesh": {"generator": "plate", "params": {"width": 20.0, "height": 20.0, "h": 0.5, "refine": [
                {"box": [-1.4, -0.8, 1.4, 0.8], "h": h_box, "width": 1.0}]}},
            "material": {"E_GPa": 30.0, "nu": 0.2, "K_IC_MPa_sqrtm": 2.0},
            "bc": [{"type": "point_fixed", "point": [-10.0, -10.0]},
                   {"type": "point_roller_y", "point": [10.0, -10.0]}],
            "crack": [{"points": [[-0.5, -0.5], [0.5, -0.5]]}, {"points": [[-0.5, 0.5], [0.5, 0.5]]}],
            "fluid": {"mu": 1e-5},
            "injection": [{"name": "lower", "point": [0.0, -0.5], "schedule": [[0.0, 1e-4]]},
                          {"name": "upper", "point": [0.0, 0.5], "schedule": [[0.0, 1e-4]]}],
            "propagation": {"increment": increment, "max_steps": steps},
            "output": {"xdmf": False, "figure": False},
        })
    if kind == "propagation":
        case = load_case(Path(__file__).parents[1] / "demos" / "panel_crack_to_cavity.toml")
        if refine > 1:
            case = case.model_copy(update={"mesh": case.mesh.model_copy(update={"params": {"h": 0.078 / refine}})})
        return case
    # one-wing KGD in the viscosity regime (K_m = 0.031): the left edge is the symmetry
    # plane (u_x = 0), the fluid enters at the crack mouth; 0.5 m cells along the path
    # (35 steps of 0.5 m), or 0.25 m (30 steps of 0.25 m, 4× the cells)
    h_path, steps = (0.5, 35) if refine == 1 else (0.25, 30)
    return parse_case({
        "case": {"name": f"bench_kgd_one_wing_{refine}", "kind": "hydraulic"},
        "mesh": {"generator": "plate", "params": {"width": 100.0, "height": 155.5, "center": [50.0, 0.0], "h": 5.0,
                                                   "refine": [{"box": [0.0, -3.5, 30.0, 3.5], "h": h_path,
                                                               "width": 10.0}]}},
        "material": {"E_GPa": 20.0, "nu": 0.2, "K_IC_MPa_sqrtm": 0.1},
        "bc": [{"boundary": "left", "type": "roller_x"}, {"type": "point_roller_y", "point": [0.0, -77.75]}],
        "crack": [{"points": [[-0.1, 0.0], [2.75, 0.0]]}],
        "fluid": {"mu": 0.1, "Q_inj": 5e-4, "injection_point": [0.0, 0.0]},
        "propagation": {"increment": h_path, "max_steps": steps, "start": "moving"},
        "output": {"xdmf": False, "figure": False},
    })


def run_steps(propagation: bool, hydraulic: bool, json_path=None, comm=MPI.COMM_WORLD, quiet=False,
              two_hf: bool = False) -> dict:
    """Wall time per step (rebuild = cut + integration mesh + P + forms, assembly +
    PtAP, solve, SIF, output; for fluid-driven runs also the Δt search) of full driver
    runs of the ``_step_case`` kinds switched on (propagation, hydraulic, two_hf), at
    the default mesh and a 4× finer one. A warm-up run at the default mesh fills the
    FFCx cache first (not reported)."""
    import tempfile

    from dolfrac import driver

    kinds = [k for k, on in (("propagation", propagation), ("hydraulic", hydraulic), ("two_hf", two_hf)) if on]
    out = {"ranks": comm.size, "runs": []}
    for kind in kinds:
        for refine in (0, 1, 2):  # 0: warm-up
            case = _step_case(kind, max(refine, 1))
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                s = driver.run_case(case, Path(comm.bcast(tmp, root=0)), progress=False)
                wall = time.perf_counter() - t0
            if refine == 0:
                continue
            n = s["steps"] + 1  # solves (the last step solves the final geometry)
            ph = s["wall_time_s"]
            row = {"kind": kind, "case": case.name, "refine": refine, "steps": s["steps"], "solves": n,
                   "cells": s.get("cells"), "wall_s": wall, "per_step_s": wall / n,
                   "peak_rss_MiB": comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, op=MPI.MAX)
                   / 1024.0,
                   **{f"{k}_per_step_s": sum(ph.get(p, 0.0) for p in v) / n for k, v in STEP_PHASES.items()}}
            if case.kind == "hydraulic":
                row["dt_search_per_step_s"] = ph.get("dt search", 0.0) / n
                row["newton_iterations"] = s.get("newton_iterations")
                row["newton_per_step"] = s.get("newton_iterations", 0) / n
                row["dt_search_solves"] = s.get("dt_search_solves")
            out["runs"].append(row)
    if comm.rank == 0 and not quiet:
        from rich.console import Console
        from rich.table import Table

        tab = Table(title="dolfrac bench: wall time per propagation step (s); Newton = assembly+PtAP + "
                          "residual + linear solves")
        for col in ("case", "refine", "cells", "steps", "wall", "per step", "rebuild", "Newton", "assembly+PtAP",
                    "residual", "linear solves", "SIF", "Δt search", "Newton its/step", "peak RSS (MiB)"):
            tab.add_column(col, justify="right")
        for r in out["runs"]:
            tab.add_row(r["case"], f"{r['refine']}×h⁻¹", str(r["cells"]), str(r["steps"]), f"{r['wall_s']:.1f}",
                        *(f"{r[k]:.3f}" for k in ("per_step_s", "rebuild_per_step_s", "Newton_per_step_s",
                                                   "assembly+PtAP_per_step_s", "residual_per_step_s",
                                                   "solve_per_step_s", "SIF_per_step_s")),
                        f"{r.get('dt_search_per_step_s', 0.0):.3f}", f"{r.get('newton_per_step', 0.0):.1f}",
                        f"{r['peak_rss_MiB']:.0f}")
        Console(stderr=True).print(tab)
        if json_path is not None:
            Path(json_path).parent.mkdir(parents=True, exist_ok=True)
            Path(json_path).write_text(json.dumps(out, indent=2) + "\n")
    return out


# -- void dofs ---------------------------------------------------------------------------

# Three circular level-set voids of radius 0.5 m in a 3 m square (centred at the origin);
# the dofs of the nodes inside them have no stiffness and are held (``EnrichedProblem``).
VOIDS = (((-0.8, 0.6), 0.5), ((0.8, 0.6), 0.5), ((0.0, -0.7), 0.5))
# mesh size inside the voids (m) for about 4k, 17k, 36k and 70k held dofs; 0.06 m outside
VOID_SIZES = (0.0327, 0.0156, 0.0107, 0.00765)
VOID_PHASES = ("classify+node sets", "cut+integration mesh", "P", "forms", "assembly", "PtAP", "constraints",
               "residual", "linear solve")
VOID_STEP_TARGET = 1.0  # s per step of the quasi-static run at ≈30k cells (issue 16, item 7)


def void_case(h_void: float | None = None, crack: bool = False, steps: int = 0) -> dict:
    """The voids benchmark case (a dict for ``case.parse_case``): the 3 m square under 5 kPa
    on top, bottom fixed, the three ``VOIDS``. With ``h_void`` the mesh is 0.06 m outside and
    ``h_void`` inside the voids (a disk 0.1 m inside each wall, back to 0.06 m at the
    wall): a static case whose held dofs grow as h_void⁻². Without it, the quasi-static
    run: a uniform 0.0265 m mesh (≈30k cells), an edge crack from the left edge at
    y = 0.1 m, ``steps`` steps of 0.06 m."""
    params = {"width": 3.0, "height": 3.0, "h": 0.06 if h_void else 0.0265}
    if h_void:
        params["refine"] = [{"disk": [list(c), r - 0.1], "h": h_void, "width": 0.1} for c, r in VOIDS]
    case = {"case": {"name": "bench_voids", "kind": "propagation" if crack else "static"},
            "mesh": {"generator": "plate", "params": params},
            "material": {"E_GPa": 30.0, "nu": 0.2, "K_IC_MPa_sqrtm": 1.0, "plane": "stress"},
            "traction": [{"boundary": "top", "value": [0.0, 5000.0]}],
            "bc": [{"boundary": "bottom", "type": "fixed"}],
            "cavity": [{"center": list(c), "radius": r} for c, r in VOIDS],
            "output": {"xdmf": False, "figure": False}}
    if crack:
        case["crack"] = [{"points": [[-1.55, 0.1], [-0.6, 0.1]]}]
        case["propagation"] = {"increment": 0.06, "max_steps": steps}
    return case


def measure_voids(h_void: float, comm=MPI.COMM_WORLD) -> dict:
    """One static solve of ``void_case(h_void)``: held dofs, the phases of the solve (s,
    max over ranks; ``constraints`` is holding the held dofs in K) and its wall time."""
    from dolfrac import driver
    from dolfrac.case import parse_case

    setup = driver.build(parse_case(void_case(h_void)), comm)
    comm.Barrier()
    t0 = time.perf_counter()
    state = setup.model.solve(setup.geometry)
    wall = _max(comm, time.perf_counter() - t0)
    es, pb = state.es, state.problem
    t = {**es.timings, **pb.timings}
    row = {"h_void": h_void, "cells": int(setup.model.md.mesh.topology.index_map(2).size_global),
           "held_dofs": int(comm.allreduce(len(pb.constraints.dofs), op=MPI.SUM)),
           "void_dofs": int(comm.allreduce(len(es.void_dofs()), op=MPI.SUM)),
           "dofs": int(es.columns.size_global), "solve_s": wall,
           "times": {k: _max(comm, t.get(k, 0.0)) for k in VOID_PHASES}}
    pb.destroy()
    return row


def step_times(case, comm=MPI.COMM_WORLD) -> tuple[list[dict], int]:
    """Wall time (s, max over ranks) and phases of every step of a run of ``case`` (the
    driver's loop, no output folder): ([{"step", "wall_s", "phases": {phase: s}}], cells).
    The meshing is not in any step."""
    from dolfrac import driver
    from dolfrac.driver import loop as lp

    timer = driver.setup.Timer()
    setup = driver.build(case, comm, timer)
    strategy, _ = driver.strategy_for(case, setup)
    rows, seen = [], dict(timer.phases)
    last = [time.perf_counter()]

    def on_step(solved, recorder):
        now = time.perf_counter()
        phases = {k: v - seen.get(k, 0.0) for k, v in timer.phases.items()}
        seen.update(timer.phases)
        rows.append({"step": solved.step, "wall_s": _max(comm, now - last[0]),
                     "phases": {k: _max(comm, v) for k, v in phases.items()}})
        last[0] = now

    lp.loop(setup, strategy, lp.Recorder(None, setup, strategy, comm=comm), timer, on_step=on_step)
    return rows, int(setup.model.md.mesh.topology.index_map(2).size_global)


def run_voids(json_path=None, comm=MPI.COMM_WORLD, quiet: bool = False, steps: int = 6) -> dict:
    """The void dofs' cost: static solves with about 4k, 17k, 34k and 65k held dofs
    (``VOID_SIZES``; a holding that reallocated K per held dof grew quadratically), and a
    quasi-static run with the three voids at ≈30k cells, per step by phase: the first
    step (which also cuts the cavities once: the cut is cached for the run) and the mean
    of the others, against ``VOID_STEP_TARGET``. A warm-up solve at the first size and a
    one-step warm-up run fill the FFCx cache."""
    from dolfrac.case import parse_case

    measure_voids(VOID_SIZES[0], comm)  # warm-up (not reported)
    static = [measure_voids(h, comm) for h in VOID_SIZES]
    step_times(parse_case(void_case(crack=True, steps=1)), comm)  # warm-up
    rows, cells = step_times(parse_case(void_case(crack=True, steps=steps)), comm)
    later = rows[1:]
    names = sorted({k for r in rows for k in r["phases"]}, key=lambda k: (k not in VOID_PHASES, k))
    run = {"cells": cells, "solves": len(rows), "steps": rows,
           "first_step_s": rows[0]["wall_s"], "per_step_s": sum(r["wall_s"] for r in later) / len(later),
           "mean_s": sum(r["wall_s"] for r in rows) / len(rows), "target_s": VOID_STEP_TARGET,
           "per_step_phases_s": {k: sum(r["phases"].get(k, 0.0) for r in later) / len(later) for k in names}}
    run["target_met"] = bool(run["per_step_s"] <= VOID_STEP_TARGET)
    out = {"ranks": comm.size, "static": static, "quasi_static": run}
    if comm.rank == 0 and not quiet:
        import sys

        from rich.console import Console
        from rich.table import Table

        console = Console(stderr=True, width=None if sys.stderr.isatty() else 200)
        tab = Table(title="dolfrac bench --voids: static solves with three voids, wall time (s)")
        for col in ("cells", "held dofs", "solve", *VOID_PHASES):
            tab.add_column(col, justify="right")
        for r in static:
            tab.add_row(str(r["cells"]), str(r["held_dofs"]), f"{r['solve_s']:.3f}",
                        *(f"{r['times'][k]:.4f}" for k in VOID_PHASES))
        console.print(tab)
        tab = Table(title=f"quasi-static run with three voids, {run['cells']} cells: wall time per step (s), "
                          f"target {VOID_STEP_TARGET:g} s after the first step")
        for col in ("step", "wall", *names):
            tab.add_column(col, justify="right")
        for r in rows:
            tab.add_row(str(r["step"]), f"{r['wall_s']:.3f}", *(f"{r['phases'].get(k, 0.0):.3f}" for k in names))
        tab.add_section()
        tab.add_row("mean of steps ≥ 1", ("[green]" if run["target_met"] else "[red]") + f"{run['per_step_s']:.3f}",
                    *(f"{run['per_step_phases_s'][k]:.3f}" for k in names))
        console.print(tab)
        if json_path is not None:
            Path(json_path).parent.mkdir(parents=True, exist_ok=True)
            Path(json_path).write_text(json.dumps(out, indent=2) + "\n")
    return out


# -- scaling: mesh size and MPI ranks ------------------------------------------------

SCALING_CASES = ("griffith", "two_stage")


def two_stage_case(n_cells: int, steps: int):
    """demos/wellbore_two_stage.toml with its fracture zone's cell size h_zone chosen
    for about ``n_cells`` cells (``meshing.estimate_cells``), ``steps`` steps, no output
    files."""
    from dolfrac.case import load_case

    case = load_case(Path(__file__).parents[1] / "demos" / "wellbore_two_stage.toml")
    params = dict(case.mesh.params)
    for _ in range(4):  # the zone holds most cells: n ∝ h_zone⁻²
        params["h_zone"] *= math.sqrt(meshing.estimate_cells("two_stage", params) / n_cells)
    params["h_zone"] = float(params["h_zone"])
    return case.model_copy(update={
        "mesh": case.mesh.model_copy(update={"params": params}),
        "propagation": case.propagation.model_copy(update={"max_steps": steps}),
        "output": case.output.model_copy(update={"xdmf": False, "figure": False})})


def _peak_mb(comm) -> float:
    """The largest peak resident memory over the ranks (MB)."""
    return comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, op=MPI.MAX)


def scaling_row(kind: str, n_cells: int, steps: int = 3, comm=MPI.COMM_WORLD) -> dict:
    """One row of the scaling benchmark on ``comm``: the static Griffith solve
    (``measure``) or ``steps`` steps of the two-stage case (``two_stage_case``, the
    driver's loop, ``step_times``): cells, ranks, the linear solver, meshing and set-up
    time, the mean time per step and its phases (s, max over ranks), peak memory (MB,
    the largest rank)."""
    if kind not in SCALING_CASES:
        raise ValueError(f"scaling case: one of {SCALING_CASES} (got {kind!r})")
    solver = KSP_OPTIONS["pc_factor_mat_solver_type"].upper() + " (LU)"
    if kind == "griffith":
        r = measure(n_cells, comm, cold_jit=False, repeat=1)
        t = {k: v for k, v in r["times"].items() if v is not None and k not in ("meshing", "plain solve")}
        return {"case": kind, "cells": r["cells"], "ranks": comm.size, "solver": solver,
                "meshing_s": r["times"]["meshing"], "setup_s": t.pop("model setup"),
                "step_s": sum(t.values()), "phases": t, "peak_MB": _peak_mb(comm)}
    case = two_stage_case(n_cells, steps)
    t0 = time.perf_counter()
    rows, cells = step_times(case, comm)
    total = _max(comm, time.perf_counter() - t0)
    later = rows[1:] or rows  # the first step also compiles and fills caches
    phases: dict[str, float] = {}
    for r in later:
        for k, v in r["phases"].items():
            if k != "meshing":
                phases[k] = phases.get(k, 0.0) + v / len(later)
    return {"case": kind, "cells": cells, "ranks": comm.size, "solver": solver,
            "meshing_s": rows[0]["phases"].get("meshing") if rows else None,
            "setup_s": total - sum(r["wall_s"] for r in rows), "first_step_s": rows[0]["wall_s"],
            "step_s": float(np.mean([r["wall_s"] for r in later])), "steps": len(rows), "phases": phases,
            "peak_MB": _peak_mb(comm)}


def mpiexec() -> str:
    """The mpiexec of the MPI mpi4py uses: ``$DOLFRAC_MPIEXEC``, next to the Python
    executable (a virtualenv's, with the MPICH wheel), else on PATH."""
    import os
    import sys

    found = os.environ.get("DOLFRAC_MPIEXEC") or (str(Path(sys.executable).parent / "mpiexec")
                                                  if (Path(sys.executable).parent / "mpiexec").exists()
                                                  else shutil.which("mpiexec"))
    if not found:
        raise NotImplementedError("dolfrac bench --scaling: no mpiexec found; set DOLFRAC_MPIEXEC to the mpiexec "
                                  "of the MPI that mpi4py and DOLFINx are built with")
    return found


def run_scaling(sizes=(10_000, 50_000, 200_000), ranks=(1, 2), cases=SCALING_CASES, steps: int = 3,
                json_path=None, quiet: bool = False) -> dict:
    """Every case at every size on every rank count, each in its own ``mpiexec -n R``
    (``python -m dolfrac.bench scaling CASE N STEPS``): the rows of ``scaling_row``
    with the speed-up against the smallest rank count, and the growth of the time per
    step with the cells (the exponent a of t ∝ N^a between the smallest and largest
    size). Prints the table (stderr), writes the JSON to ``json_path``."""
    import subprocess
    import sys

    from rich.console import Console
    from rich.table import Table

    console = Console(stderr=True)
    say = (lambda m: None) if quiet else (lambda m: console.print(m, markup=False))
    rows = []
    for kind in cases:
        for n in sizes:
            for r in ranks:
                say(f"bench --scaling: {kind}, ~{n} cells, {r} rank(s) ...")
                proc = subprocess.run([mpiexec(), "-n", str(r), sys.executable, "-m", "dolfrac.bench", "scaling",
                                       kind, str(n), str(steps)], capture_output=True, text=True)
                lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
                if proc.returncode != 0 or not lines:
                    raise RuntimeError(f"bench --scaling: {kind} at {n} cells on {r} ranks failed "
                                       f"(exit {proc.returncode}):\n{proc.stderr[-3000:]}")
                rows.append(json.loads(lines[-1]) | {"target_cells": n})
                say(f"  {rows[-1]['cells']} cells: {rows[-1]['step_s']:.2f} s per step, peak {rows[-1]['peak_MB']:.0f} MB")
                if json_path is not None:  # what was measured so far survives an interrupted run
                    Path(json_path).parent.mkdir(parents=True, exist_ok=True)
                    Path(json_path).write_text(json.dumps({"rows": rows, "complete": False}, indent=2) + "\n")
    for row in rows:
        base = next(x for x in rows if x["case"] == row["case"] and x["target_cells"] == row["target_cells"]
                    and x["ranks"] == min(ranks))
        row["speed_up"] = base["step_s"] / row["step_s"]
    growth = {}
    for kind in cases:
        for r in ranks:
            pts = sorted((x["cells"], x["step_s"]) for x in rows if x["case"] == kind and x["ranks"] == r)
            if len(pts) > 1:
                growth[f"{kind}, {r} rank(s)"] = math.log(pts[-1][1] / pts[0][1]) / math.log(pts[-1][0] / pts[0][0])
    doc = {"rows": rows, "complete": True, "time_per_step_exponent": growth,
           "note": "step_s: griffith, one static solve after meshing and model set-up; two_stage, the mean "
                   "wall time of the steps after the first"}
    if not quiet:
        t = Table(title="dolfrac bench --scaling (s, max over ranks)")
        for col in ("case", "cells", "ranks", "solver", "meshing", "set-up", "s/step", "speed-up", "peak MB"):
            t.add_column(col, justify="right")
        for x in rows:
            t.add_row(x["case"], str(x["cells"]), str(x["ranks"]), x["solver"], f"{x['meshing_s'] or 0:.2f}",
                      f"{x['setup_s']:.2f}", f"{x['step_s']:.2f}", f"{x['speed_up']:.2f}", f"{x['peak_MB']:.0f}")
        console.print(t)
        for k, a in growth.items():
            say(f"time per step ∝ N^{a:.2f} ({k})")
    if json_path is not None:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(doc, indent=2) + "\n")
    return doc


if __name__ == "__main__":
    import sys

    if len(sys.argv) == 5 and sys.argv[1] == "scaling":
        row = scaling_row(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]))
        if MPI.COMM_WORLD.rank == 0:
            print(json.dumps(row), flush=True)
    else:
        sys.exit("usage: python -m dolfrac.bench scaling CASE N_CELLS STEPS (dolfrac bench --scaling runs it)")
