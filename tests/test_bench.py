"""The benchmark machinery (dolfrac.bench) at one tiny size.

Runs the static Griffith benchmark at ~3000 cells (one tip slot, so the kernels are
the ones the Griffith verification and the full benchmark use; with the FFCx cache
warm this takes a few seconds). The cold-JIT phase compiles every kernel from scratch
(a minute or more), so here it is switched off in the benchmark and its timer is
checked on a one-line form instead.
"""

import json
from pathlib import Path

import pytest

pytest.importorskip("dolfinx")

import ufl  # noqa: E402
from dolfinx import fem, mesh  # noqa: E402
from mpi4py import MPI  # noqa: E402

from dolfrac import bench  # noqa: E402

SIZE = 3000


@pytest.fixture(scope="module")
def doc(tmp_path_factory):
    path = tmp_path_factory.mktemp("bench") / "bench.json"
    out = bench.run(sizes=[SIZE], json_path=path if MPI.COMM_WORLD.rank == 0 else None,
                    cold_jit=False, repeat=1, quiet=True)
    if MPI.COMM_WORLD.rank == 0:
        assert json.loads(path.read_text()) == json.loads(json.dumps(out))
    return out


def test_json_has_every_phase_with_a_positive_time(doc):
    (row,) = doc["sizes"]
    assert abs(row["cells"] - SIZE) <= bench.SIZE_TOLERANCE * SIZE
    assert set(row["times"]) == set(bench.PHASES)
    for phase, t in row["times"].items():
        if phase == "forms (cold JIT)":
            assert t is None  # not measured with cold_jit=False (see the module docstring)
        else:
            assert t > 0, phase
    assert row["overhead"] == pytest.approx(sum(row["times"][p] for p in bench.OVERHEAD))
    assert row["overhead_ratio"] == pytest.approx(row["overhead"] / row["times"]["plain solve"])
    assert row["target_met"] == (row["overhead_ratio"] <= bench.TARGET_RATIO)
    assert doc["overhead_ratio"] == row["overhead_ratio"] and doc["target_met"] == row["target_met"]


def test_stacked_matrix_is_not_the_naive_all_fields_layout(doc):
    (row,) = doc["sizes"]
    nnz = row["nnz"]
    assert nnz["K"] > 0 and nnz["A"] > 0
    assert row["nnz_ratio"] == pytest.approx(nnz["A"] / nnz["K"])
    assert row["nnz_ratio"] < 5  # 34× with every field on every M_int vertex (docs/architecture.md)


def test_the_solve_is_the_problem_and_the_answer_is_griffith(doc):
    (row,) = doc["sizes"]
    assert row["solve_rel_diff"] < 1e-8  # the standalone KSP reproduces the SNES solution
    assert row["assemblies"] >= 1
    assert max(row["KI_rel_error"]) < 0.03  # Tada's K_I on a coarse uniform mesh


def test_cold_jit_timer_uses_a_fresh_cache_and_cleans_up():
    comm = MPI.COMM_WORLD
    msh = mesh.create_unit_square(comm, 2, 2)
    V = fem.functionspace(msh, ("Lagrange", 1))
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    seen = []

    def create(jit):
        seen.append(jit["cache_dir"])
        fem.form(ufl.inner(u, v) * ufl.dx(metadata={"quadrature_degree": 3}), jit_options=jit)

    t = bench.cold_jit_time(comm, create)
    assert t > 0 and len(seen) == 1
    comm.Barrier()
    assert not Path(seen[0]).exists()


def test_step_benchmark_reports_phases_per_step(monkeypatch, tmp_path):
    """``bench --propagation --hydraulic --two-hf`` machinery on 2-step panel, one-wing
    KGD and two-HF runs (the real benchmark runs them to the end at two mesh sizes):
    every phase is timed, and the Newton time is its assembly, residual and linear
    solves."""
    real = bench._step_case

    def short(kind, refine):
        case = real(kind, 1)
        if kind == "two_hf":  # 0.1 m cells in the box: the same forms, a third of the cells
            params = case.mesh.params | {"refine": [r | {"h": 0.1} for r in case.mesh.params["refine"]]}
            case = case.model_copy(update={"mesh": case.mesh.model_copy(update={"params": params})})
        return case.model_copy(update={"propagation": case.propagation.model_copy(update={"max_steps": 2}),
                                       "output": case.output.model_copy(update={"xdmf": False, "figure": False})})

    monkeypatch.setattr(bench, "_step_case", short)
    doc = bench.run(propagation=True, hydraulic=True, two_hf=True, json_path=tmp_path / "steps.json", quiet=True)
    assert [(r["kind"], r["refine"]) for r in doc["runs"]] == [(k, i) for k in ("propagation", "hydraulic", "two_hf")
                                                                for i in (1, 2)]
    for r in doc["runs"]:
        assert r["steps"] == 2 and r["solves"] == 3
        for k in ("per_step_s", "rebuild_per_step_s", "Newton_per_step_s", "assembly+PtAP_per_step_s",
                  "residual_per_step_s", "solve_per_step_s", "SIF_per_step_s"):
            assert r[k] > 0, k
        assert r["rebuild_per_step_s"] + r["Newton_per_step_s"] < r["per_step_s"]
        # Newton = residual + linear solves (+ Jacobian assembly, none inside a linear
        # solve); the summary's phase times are rounded to 1e-4 s
        inner, rounding = r["residual_per_step_s"] + r["solve_per_step_s"], 3e-4 / r["solves"]
        assert inner - rounding <= r["Newton_per_step_s"] <= inner + r["assembly+PtAP_per_step_s"] + rounding
    hyd = [r for r in doc["runs"] if r["kind"] != "propagation"]
    assert all(r["dt_search_solves"] >= 3 and r["newton_per_step"] >= 1 for r in hyd)
    assert all(r["dt_search_per_step_s"] > r["Newton_per_step_s"] / 2 for r in hyd)
