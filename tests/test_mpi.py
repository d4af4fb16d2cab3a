"""Results must not depend on the number of ranks (design.md §5): the CLI under
``mpiexec -n 2`` gives the values of the serial in-process run to 1e-8 relative.

The serial rows come from the session cache (conftest.verification_rows), so running
this file with test_verification.py costs only the 2-rank run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from mpi4py import MPI

pytestmark = pytest.mark.mpi

PROBLEMS = ["griffith", "sneddon", "kirsch"]
BIN = Path(sys.executable).parent
MPIEXEC = BIN / "mpiexec"
DOLFRAC = BIN / "dolfrac"
TIMEOUT = 1200


def _run(cmd):
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", "1")
    return subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT, env=env,
                          cwd=Path(__file__).resolve().parents[1])


def _json_rows(stdout: str) -> list[dict]:
    rows = []
    for line in stdout.splitlines():
        line = line.strip()
        if line.startswith("{"):
            rows.append(json.loads(line))
    return rows


FALLBACK = """
import json, sys
from mpi4py import MPI
from dolfrac import verification
for row in verification.run(sys.argv[1:]):
    if MPI.COMM_WORLD.rank == 0:
        print(json.dumps(row, default=str), flush=True)
"""


@pytest.fixture(scope="module")
def mpi_run():
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("launches its own mpiexec: run this file without mpiexec")
    if not MPIEXEC.exists():
        pytest.skip(f"no mpiexec next to {sys.executable}")
    if not DOLFRAC.exists():
        pytest.skip(f"no dolfrac console script next to {sys.executable}")
    proc = _run([str(MPIEXEC), "-n", "2", str(DOLFRAC), "verify", *PROBLEMS, "--json-only"])
    rows = _json_rows(proc.stdout)
    via = "cli"
    if proc.returncode not in (0, 1) or not rows:
        # the CLI itself failed: fall back to verification.run under mpiexec so the
        # rank-independence check still runs, and report the CLI failure
        print(f"dolfrac verify under mpiexec failed (exit {proc.returncode}):\n{proc.stderr[-4000:]}")
        proc = _run([str(MPIEXEC), "-n", "2", sys.executable, "-c", FALLBACK, *PROBLEMS])
        rows = _json_rows(proc.stdout)
        via = "python -c"
        assert proc.returncode == 0 and rows, \
            f"verification.run under mpiexec failed too (exit {proc.returncode}):\n{proc.stderr[-4000:]}"
    return {"proc": proc, "rows": rows, "via": via}


def test_mpi_cli_runs(mpi_run):
    assert mpi_run["via"] == "cli", "the dolfrac CLI failed under mpiexec (fallback used)"
    assert mpi_run["proc"].returncode == 0, "some quantity failed its tolerance on 2 ranks"


def test_two_ranks_equal_serial(mpi_run, verification_rows):
    par = mpi_run["rows"]
    serial = [r for name in PROBLEMS for r in verification_rows(name)]
    key = lambda r: (r["case"], r["quantity"])  # noqa: E731
    # rank 0 prints each row once: same quantities, same order
    assert [key(r) for r in par] == [key(r) for r in serial]
    print()
    worst = 0.0
    for p, s in zip(par, serial):
        rel = abs(p["value"] - s["value"]) / max(abs(s["value"]), 1e-300)
        worst = max(worst, rel)
        print(f"[{p['case']}] {p['quantity']}: serial {s['value']:.12g} 2 ranks {p['value']:.12g} rel diff {rel:.2e}")
        assert p["value"] == pytest.approx(s["value"], rel=1e-8, abs=0.0), key(p)
        assert p["pass"] == s["pass"]
        if "reference" in s:  # some references are computed (J from K): same tolerance
            assert p["reference"] == pytest.approx(s["reference"], rel=1e-8, abs=0.0)
    print(f"worst relative difference 2 ranks vs serial: {worst:.2e}")


def test_cli_stdout_is_json_lines_only(mpi_run):
    """--json-only: stdout carries the JSON rows and nothing else (no PETSc
    unused-option warnings, no second copy from rank 1)."""
    lines = [ln for ln in mpi_run["proc"].stdout.splitlines() if ln.strip()]
    bad = [ln for ln in lines if not ln.lstrip().startswith("{")]
    assert not bad, f"non-JSON lines on stdout: {bad[:5]}"
    assert len(lines) == len(mpi_run["rows"])


WELLBORE = """
import json, sys
import dolfrac
from dolfrac import driver
from dolfrac.case import parse_case
driver.run_case(parse_case(json.load(open(sys.argv[1]))), sys.argv[2], progress=False)
"""


def test_wellbore_hydraulic_run_is_rank_independent(tmp_path):
    """The fluid-driven run from a meshed wellbore (fluid dofs on rank 0, the wall
    load column, the Δt search) gives the serial pressure history on 2 ranks."""
    if MPI.COMM_WORLD.size > 1 or not MPIEXEC.exists():
        pytest.skip("launches its own mpiexec")
    sys.path.insert(0, str(Path(__file__).parent))
    from test_hydraulic import _wellbore_case

    case = _wellbore_case("wellbore_mpi")
    case = case.model_copy(update={"propagation": case.propagation.model_copy(update={"max_steps": 2})})
    (tmp_path / "case.json").write_text(json.dumps(case.model_dump(mode="json")))
    rows = {}
    for n in (1, 2):
        out = tmp_path / f"n{n}"
        proc = _run([str(MPIEXEC), "-n", str(n), sys.executable, "-c", WELLBORE, str(tmp_path / "case.json"),
                     str(out)])
        assert proc.returncode == 0, proc.stderr[-4000:]
        lines = (out / "pressure.csv").read_text().splitlines()
        rows[n] = [dict(zip(lines[0].split(","), map(float, ln.split(",")))) for ln in lines[1:]]
    assert len(rows[1]) == len(rows[2]) == 3
    for a, b in zip(rows[1], rows[2]):
        for k in ("t", "p_inj", "w_inj", "stored"):
            assert b[k] == pytest.approx(a[k], rel=1e-8), k
