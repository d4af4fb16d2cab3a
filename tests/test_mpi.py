"""Results must not depend on the number of ranks (docs/architecture.md, "Parallel layout"): the CLI under
``mpiexec -n 2`` gives the values of the serial in-process run to 1e-8 relative.

The serial rows come from the session cache (conftest.verification_rows), so running
this file with test_verification.py costs only the 2-rank run.

``mpiexec`` and the ``dolfrac`` console script are taken from ``$DOLFRAC_MPIEXEC`` and
``$DOLFRAC_CLI`` (a path or a name on PATH) if set, else from next to ``sys.executable``
(a virtualenv's bin), else from PATH (``shutil.which``: Debian's pip puts ``dolfrac`` in
/usr/local/bin), else from the base Python's bin (a venv on a conda env). If one is
missing the tests fail and say how to point at it; ``DOLFRAC_SKIP_MPI=1`` skips them
instead. As root under Open MPI, its run-as-root variables are set for the launched
``mpiexec``."""

from __future__ import annotations

import functools
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from mpi4py import MPI

from dolfrac import io
from dolfrac.case import parse_case

pytestmark = pytest.mark.mpi

PROBLEMS = ["griffith", "sneddon", "kirsch"]
BIN = Path(sys.executable).parent
TIMEOUT = 1200


def _find(var: str, name: str) -> tuple[Path | None, str]:
    """The executable ``name``: ``$var`` if set, else next to sys.executable, else on
    PATH, else in sys.base_prefix/bin. Returns (path or None, where it was looked for)."""
    given = os.environ.get(var)
    if given:
        found = shutil.which(given)
        return (Path(found) if found else None), f"${var}={given}"
    if (BIN / name).exists():
        return BIN / name, str(BIN)
    found = shutil.which(name)
    if found:
        return Path(found), "PATH"
    base = Path(sys.base_prefix) / "bin" / name  # a --system-site-packages venv's base (conda env)
    if base.exists():
        return base, str(base.parent)
    return None, f"${var} (unset), {BIN}, PATH, {base.parent}"


MPIEXEC, MPIEXEC_WHERE = _find("DOLFRAC_MPIEXEC", "mpiexec")
DOLFRAC, DOLFRAC_WHERE = _find("DOLFRAC_CLI", "dolfrac")


def _require(*tools: str) -> None:
    """Skip under mpiexec and with DOLFRAC_SKIP_MPI=1; otherwise fail (never skip
    silently) unless the executables named in ``tools`` ("mpiexec", "dolfrac") exist."""
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("launches its own mpiexec: run this file without mpiexec")
    if os.environ.get("DOLFRAC_SKIP_MPI") == "1":
        pytest.skip("DOLFRAC_SKIP_MPI=1")
    missing = []
    if "mpiexec" in tools and MPIEXEC is None:
        missing.append(f"no mpiexec found (looked at {MPIEXEC_WHERE}): set DOLFRAC_MPIEXEC to the mpiexec of "
                       "the MPI that mpi4py and DOLFINx are built with")
    if "dolfrac" in tools and DOLFRAC is None:
        missing.append(f"no dolfrac console script found (looked at {DOLFRAC_WHERE}): `pip install -e .` "
                       "installs it, or set DOLFRAC_CLI to its path")
    if missing:
        pytest.fail("; ".join(missing) + ". DOLFRAC_SKIP_MPI=1 skips the MPI tests instead.", pytrace=False)


@functools.lru_cache(maxsize=None)
def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", "1")
    if MPIEXEC is not None and hasattr(os, "geteuid") and os.geteuid() == 0:
        # Open MPI refuses to start as root without these (MPICH ignores them)
        root_ok = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1"}
        try:
            out = subprocess.run([str(MPIEXEC), "--version"], capture_output=True, text=True, timeout=60,
                                 env={**env, **root_ok})
            version = out.stdout + out.stderr
        except (OSError, subprocess.SubprocessError):
            version = ""
        if re.search(r"open\s*mpi|open\s*rte|\bprte|prrte", version, re.IGNORECASE):
            for k, v in root_ok.items():
                env.setdefault(k, v)
    return env


def _run(cmd):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT, env=_env(),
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
    _require("mpiexec", "dolfrac")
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


def _diagonal_case(name):
    """A mouth-fed HF along the diagonal of a uniform plate: any two-way partition of
    the plate cuts it, so that its fluid network is spread over the ranks."""
    return parse_case({
        "case": {"name": name, "kind": "hydraulic"},
        "mesh": {"generator": "plate", "params": {"width": 8.0, "height": 8.0, "h": 0.2}},
        "material": {"E_GPa": 30.0, "nu": 0.2, "K_IC_MPa_sqrtm": 2.0},
        "bc": [{"type": "point_fixed", "point": [-4.0, -4.0]}, {"type": "point_roller_y", "point": [4.0, -4.0]}],
        "crack": [{"points": [[-2.0, -2.0], [2.0, 2.0]]}],
        "fluid": {"mu": 1e-5, "Q_inj": 1e-3},
        "propagation": {"increment": 0.2, "max_steps": 2},
        "output": {"xdmf": False, "figure": False},
    })


@pytest.mark.parametrize("which", ["wellbore", "diagonal"])
def test_hydraulic_run_is_rank_independent(tmp_path, which):
    """Fluid-driven runs (a meshed wellbore: the wall load column, the lumped wellbore
    dof; a diagonal crack: a fluid network over both ranks) give the serial pressure
    history on 2 ranks, and every fluid dof is owned once (by the rank that owns its
    crack vertex)."""
    _require("mpiexec")
    sys.path.insert(0, str(Path(__file__).parent))
    from test_hydraulic import _wellbore_case

    case = _wellbore_case("wellbore_mpi") if which == "wellbore" else _diagonal_case("diagonal_mpi")
    case = case.model_copy(update={"propagation": case.propagation.model_copy(update={"max_steps": 2})})
    (tmp_path / "case.json").write_text(json.dumps(case.model_dump(mode="json")))
    rows, nets = {}, {}
    for n in (1, 2):
        out = tmp_path / f"n{n}"
        proc = _run([str(MPIEXEC), "-n", str(n), sys.executable, "-c", WELLBORE, str(tmp_path / "case.json"),
                     str(out)])
        assert proc.returncode == 0, proc.stderr[-4000:]
        rows[n] = io.read_table(out / "pressure.csv")
        nets[n] = json.loads((out / "summary.json").read_text())["fluid_dofs_per_rank"]
    assert len(rows[1]) == len(rows[2]) == 3
    assert len(nets[2]) == 2 and sum(nets[2]) == sum(nets[1])
    if which == "diagonal":
        assert min(nets[2]) > 0.25 * sum(nets[2]), nets[2]
    for a, b in zip(rows[1], rows[2]):
        for k in ("t", "p_inj", "w_inj", "stored"):
            assert b[k] == pytest.approx(a[k], rel=1e-8), k


NODE_ROW = """
import json, sys
import numpy as np
from mpi4py import MPI
import dolfrac
import dolfinx.mesh as dmesh
from dolfinx import graph
from dolfrac import driver, meshing
from dolfrac.case import parse_case

case, out, along = parse_case(json.load(open(sys.argv[1]))), sys.argv[2], sys.argv[3] == "along"
h, W, Hh = 0.1, case.mesh.params["width"] / 2, case.mesh.params["height"] / 2  # a plate centred at 0
xs = meshing.graded_nodes(-1.5, 1.5, h, -W, W)
ys = meshing.graded_nodes(-0.5, 0.5, h, -Hh, Hh)
nx = len(xs) - 1
ymid = 0.5 * (ys[:-1] + ys[1:])


def part(comm, nparts, g, ghosting):
    # the cells of create_rectangle are numbered row by row, two per rectangle: rank 0 owns
    # the rows above y = 0, rank 1 those below (the partition boundary is the crack line);
    # a cell is ghosted to the other rank if a facet neighbour is there (shared_facet)
    n = len(g.offsets) - 1
    row = ((comm.exscan(n) or 0) + np.arange(n)) // 2 // nx
    own = np.where(ymid[row] > 0, 0, 1) if nparts > 1 else np.zeros(n, int)
    every = np.concatenate(comm.allgather(own))
    dest = [[int(own[i])] + sorted({int(every[j]) for j in g.links(i)} - {int(own[i])}) for i in range(n)]
    off = np.cumsum([0] + [len(d) for d in dest]).astype(np.int32)
    return graph.adjacencylist(np.concatenate(dest).astype(np.int32), off)._cpp_object


if along:
    rectangle = dmesh.create_rectangle

    def create_rectangle(comm, pts, n, ct, **kw):
        kw.pop("ghost_mode")
        return rectangle(comm, pts, n, ct, partitioner=dmesh.create_cell_partitioner(
            part, dmesh.GhostMode.shared_facet, 2), **kw)

    dmesh.create_rectangle = create_rectangle
driver.run_case(case, out, progress=False, md=meshing.tensor_mesh(xs, ys))
"""


def _run_node_row(tmp_path, case, partition):
    (tmp_path / "case.json").write_text(json.dumps(case.model_dump(mode="json")))
    for n in (1, 2):
        proc = _run([str(MPIEXEC), "-n", str(n), sys.executable, "-c", NODE_ROW, str(tmp_path / "case.json"),
                     str(tmp_path / f"n{n}"), partition])
        assert proc.returncode == 0, proc.stderr[-4000:]
    return tmp_path / "n1", tmp_path / "n2"


@pytest.mark.parametrize("partition", ["crossing", "along"])
def test_crack_on_a_node_row_is_rank_independent(tmp_path, partition):
    """A pressurised crack that runs along a node row of a structured mesh, with its tips
    on nodes (the degenerate geometry of every structured-mesh run), gives the serial
    SIFs on 2 ranks to 1e-8, both where the default partition crosses the crack and where
    the partition boundary is the crack line itself. Before: K_I 17 % low on 2 ranks for
    the first (the Heaviside shift H(x_I) of a node on the crack took the sign of
    round-off, differently per row of P: now evaluated once per node, by its owner),
    and 0 for the second (no rank saw both faces:
    ``intmesh`` copies the neighbour rank's cells now); serially the two tips differed
    by 3e-5 (the fan in only one of the cells that hold a tip on a node)."""
    _require("mpiexec")
    case = parse_case({
        "case": {"name": "node_row", "kind": "static"},
        "mesh": {"generator": "plate", "params": {"width": 10.0, "height": 30.0, "h": 1.0}},
        "material": {"E_GPa": 30.0, "nu": 0.2},
        "bc": [{"boundary": "bottom", "type": "roller_y"}, {"type": "point_fixed", "point": [0.0, -15.0]}],
        "crack": [{"points": [[-1.0, 0.0], [1.0, 0.0]], "pressure_MPa": 1.0}],
        "output": {"xdmf": False, "figure": False},
    })
    sifs = [json.loads((d / "summary.json").read_text())["last_sifs"] for d in _run_node_row(tmp_path, case, partition)]
    ref = 1.8159e6  # = the remote-tension K_I of demos/griffith.toml (Tada, width-corrected)
    for a, b in zip(*sifs):
        assert a["KI"] == pytest.approx(ref, rel=0.01)  # and a meaningful value
        for k in ("KI", "KII"):
            assert abs(b[k] - a[k]) <= 1e-8 * a["KI"], (k, a[k], b[k])
    # the mesh and crack are symmetric under a half turn, the supports (a roller at the bottom only)
    # are not: the tips differ by 9e-7 (by 3.5e-5 with the fan in one cell per tip, h = 0.05)
    assert sifs[0][0]["KI"] == pytest.approx(sifs[0][1]["KI"], rel=5e-6)


def test_fluid_driven_crack_along_the_partition_is_rank_independent(tmp_path):
    """A fluid-driven crack grown by one cell a step along a node row that is the
    partition boundary (each side on its own rank, the tips on nodes at every step):
    the serial pressure history on 2 ranks (measured: 3e-10 relative)."""
    _require("mpiexec")
    case = _diagonal_case("node_row_fluid").model_dump(mode="json")
    case["crack"][0]["points"] = [[-0.6, 0.0], [0.6, 0.0]]
    case["propagation"].update(increment=0.1, max_steps=3)
    rows = [io.read_table(d / "pressure.csv") for d in _run_node_row(tmp_path, parse_case(case), "along")]
    assert len(rows[0]) == len(rows[1]) == 4
    for a, b in zip(*rows):
        for k in ("t", "p_inj", "w_inj", "stored"):
            assert b[k] == pytest.approx(a[k], rel=1e-8), k


ONE_RANK_FAILS = """
import sys
import dolfrac
from mpi4py import MPI
from dolfrac import cli

def app(**kw):
    if MPI.COMM_WORLD.rank == 1:
        raise RuntimeError("boom on rank 1")
    MPI.COMM_WORLD.barrier()  # rank 0 waits for rank 1 in a collective

cli.app = app
cli.main()
"""


def test_a_failing_rank_brings_the_others_down():
    """An unexpected error on one rank of the CLI aborts every rank with the message
    (rank 0, waiting in a collective, would otherwise hang)."""
    _require("mpiexec")
    proc = subprocess.run([str(MPIEXEC), "-n", "2", sys.executable, "-c", ONE_RANK_FAILS], capture_output=True,
                          text=True, timeout=120, env=_env())
    assert proc.returncode != 0
    assert "boom on rank 1" in proc.stderr and "rank 1 of 2 failed" in proc.stderr
