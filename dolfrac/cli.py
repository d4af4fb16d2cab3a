"""The ``dolfrac`` command line: run a case file, verify against closed forms, benchmark.

Heavy modules (DOLFINx, PETSc, the solver) are imported inside the commands, so that
``dolfrac --help`` and case validation stay fast. Messages go to stderr; machine-readable
results (JSON lines of ``verify``) go to stdout, from MPI rank 0 only.

Exit codes: 0 success, 1 failed run / failed verification, 2 invalid input (case file,
options).
"""

import importlib
import json
import os
import shlex
import stat
import sys
import tempfile
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.table import Table
from rich.text import Text

app = typer.Typer(
    name="dolfrac",
    help="XFEM hydraulic fractures in fracture-cavity reservoirs (2D, DOLFINx).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

_err = Console(stderr=True, soft_wrap=True)


def _rank() -> int:
    """MPI rank of this process, without initialising MPI just to find out.

    Uses mpi4py if it is already imported (DOLFINx imports it), else the launcher's
    environment (MPICH/Hydra, Open MPI, PMIx); 0 when not under MPI.
    """
    mpi = sys.modules.get("mpi4py.MPI")
    if mpi is not None:
        return mpi.COMM_WORLD.rank
    for var in ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK"):
        if os.environ.get(var, "").isdigit():
            return int(os.environ[var])
    return 0


def _size() -> int:
    """The number of MPI ranks this process was launched with (as ``_rank``); 1 when not
    under MPI."""
    mpi = sys.modules.get("mpi4py.MPI")
    if mpi is not None:
        return mpi.COMM_WORLD.size
    for var in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE"):
        if os.environ.get(var, "").isdigit():
            return int(os.environ[var])
    return 1


def _say(message, style: str | None = None) -> None:
    """Print to stderr (rank 0 only); ``message`` is plain text, never rich markup."""
    if _rank() == 0:
        _err.print(Text(str(message), style=style or ""))


def _fail(message, code: int):
    _say(message, "red")
    raise typer.Exit(code)


def _fail_option(option: str, exc) -> None:
    """Exit 2 with one line per issue of CaseError ``exc``, each naming ``option``."""
    _fail("\n".join(f"{option}: {p}: {m}" if p else f"{option}: {m}" for p, m in exc.issues), 2)


def _folder_problem(folder: Path) -> str | None:
    """Why ``folder`` could not be created or written in, or None. Its nearest existing
    part must be a folder that takes a file: a probe file is created there and removed
    again, so that nothing is left behind (every MPI rank may probe: the names differ)."""
    existing = folder
    while True:
        try:
            info = os.stat(existing)
            break
        except (FileNotFoundError, NotADirectoryError):
            existing = existing.parent
        except OSError as exc:
            return f"cannot access {existing}: {exc.strerror or exc}"
    if not stat.S_ISDIR(info.st_mode):
        return f"{existing} exists and is not a folder"
    try:
        fd, probe = tempfile.mkstemp(dir=existing, prefix=".dolfrac-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return f"cannot create files in {existing} ({exc.strerror or exc})"
    return None


def _check_out(out_dir: Path) -> None:
    """Exit 2 naming --out unless the run can create and write ``out_dir`` and its
    ``steps`` folder (before anything is computed)."""
    for folder in (out_dir, out_dir / "steps"):
        problem = _folder_problem(folder)
        if problem is not None:
            _fail(f"--out {out_dir}: {problem}", 2)


_SOLVER_STACK = ("dolfinx", "petsc4py", "mpi4py", "basix", "ufl", "ffcx")


def _import(name: str):
    """Import a dolfrac submodule lazily (picks up test doubles placed in sys.modules).

    A missing DOLFINx/PETSc stack is reported as a message (exit 1), not a traceback.
    """
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if (exc.name or "").split(".")[0] not in _SOLVER_STACK:
            raise
        _fail(f"{name} needs DOLFINx >= 0.10 with petsc4py and mpi4py ({exc.name!r} is not "
              f"installed): pip install -e \".[wheels]\", or install dolfrac into the "
              f"environment of your own DOLFINx", 1)


def _jsonable(obj):
    if hasattr(obj, "tolist"):  # numpy scalars and arrays
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, (set, tuple)):
        return list(obj)
    return str(obj)


def _version(value: bool):
    if value:
        from dolfrac import __version__

        typer.echo(f"dolfrac {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[Optional[bool], typer.Option(
        "--version", callback=_version, is_eager=True, help="Print the version and exit.")] = None,
):
    """XFEM hydraulic fractures in fracture-cavity reservoirs (2D, DOLFINx)."""


@app.command()
def run(
    case_file: Annotated[Path, typer.Argument(metavar="CASE.toml", help="Case file (TOML).")],
    out: Annotated[Optional[Path], typer.Option(
        "--out", "-o", help="Output folder (default: results/<case.name>).")] = None,
    restart: Annotated[Optional[Path], typer.Option(
        "--restart", metavar="STATE.json",
        help="Continue from a saved step (OUT/steps/state_XXXX.json of an earlier run).")] = None,
    petsc: Annotated[Optional[list[str]], typer.Option(
        "--petsc", metavar="OPTIONS",
        help="PETSc options, e.g. \"-ksp_monitor -snes_rtol 1e-9\" (over the case file's "
             "solver.petsc_options).")] = None,
    petsc_args: Annotated[Optional[list[str]], typer.Argument(
        metavar="-- PETSC_OPTIONS", help="PETSc options after `--`, as for --petsc.",
        show_default=False)] = None,
):
    """Validate a case file, then run it, writing results to the output folder."""
    from dolfrac.case import CaseError, load_case, parse_petsc_args, read_state, validate_state, \
        with_petsc_options

    try:
        case = load_case(case_file)
    except CaseError as exc:
        _fail(exc, 2)
    try:
        tokens = [t for text in petsc or [] for t in shlex.split(text)] + list(petsc_args or [])
    except ValueError as exc:  # an unclosed quote
        _fail(f"--petsc: {exc}", 2)
    try:
        case = with_petsc_options(case, parse_petsc_args(tokens))
    except CaseError as exc:
        _fail_option("--petsc", exc)
    out_dir = out if out is not None else Path("results") / case.name
    if restart is not None:
        try:
            validate_state(case, read_state(restart))
        except CaseError as exc:
            _fail_option(f"--restart {restart}", exc)
    _check_out(out_dir)
    driver = _import("dolfrac.driver")
    try:
        summary = driver.run_case(case, out_dir, restart=restart)
    except driver.RunError as exc:
        _fail(f"run of {case_file} failed: {exc}", 1)
    if _rank() == 0:
        table = Table(title=f"{case.name}: results in {out_dir}", show_header=False)
        for key, value in (summary or {}).items():
            if isinstance(value, (str, int, float, bool)) or value is None:
                table.add_row(str(key), str(value))
        _err.print(table)
    if summary and summary.get("stop_reason"):
        _say(f"stopped: {summary['stop_reason']}", "green")


@app.command()
def study(
    study_file: Annotated[Path, typer.Argument(metavar="STUDY.toml", help="Study file (TOML).")],
    out: Annotated[Optional[Path], typer.Option(
        "--out", "-o", help="Output folder (default: results/<study name>).")] = None,
    workers: Annotated[Optional[int], typer.Option(
        "--workers", "-j", min=1, help="Runs at once (default: the study's `workers`, else the cores; "
                                       "not under mpiexec).")] = None,
    ranks_per_run: Annotated[int, typer.Option(
        "--ranks-per-run", "-r", min=1, help="Under mpiexec -n N: MPI ranks per run (N/R runs at once; "
                                             "R must divide N).")] = 1,
):
    """Run the cases of a study (a base case and its variations) in parallel processes,
    or under ``mpiexec -n N`` on N/R groups of R ranks, resuming interrupted runs; write
    study.csv and the overlay figures."""
    from dolfrac.case import CaseError
    from dolfrac.study import groups, load_study, run_study

    try:
        st = load_study(study_file)
    except CaseError as exc:
        _fail(exc, 2)
    comm = None
    if _size() > 1:  # under mpiexec: rank groups (a process pool would spawn MPI processes from MPI processes)
        from mpi4py import MPI

        comm = MPI.COMM_WORLD
    try:
        groups(comm.size if comm else 1, ranks_per_run)
    except ValueError as exc:
        _fail(f"--ranks-per-run: {exc}", 2)
    out_dir = out if out is not None else Path("results") / st.name
    summaries = run_study(st, out_dir, workers, comm=comm, ranks_per_run=ranks_per_run)
    failed = [r.name for r, s in zip(st.runs, summaries) if s.get("status") != "completed"]
    _say(f"{len(st.runs) - len(failed)} of {len(st.runs)} runs completed; results in {out_dir}")
    if failed:
        _fail(f"failed runs: {', '.join(failed)}", 1)


@app.command()
def verify(
    names: Annotated[Optional[list[str]], typer.Argument(
        metavar="[NAME ...]", help="Problems to verify (default: all of --list).")] = None,
    study: Annotated[Optional[str], typer.Option(
        "--study", metavar="NAME", help="Run the mesh-refinement study of one problem.")] = None,
    json_only: Annotated[bool, typer.Option(
        "--json-only", help="Only JSON lines on stdout, no table on stderr.")] = False,
    list_names: Annotated[bool, typer.Option(
        "--list", help="List the verification problems and exit.")] = False,
):
    """Compare dolfrac with closed-form solutions; one JSON line per quantity on stdout.

    Exits with 1 if any quantity is outside its tolerance.
    """
    verification = _import("dolfrac.verification")
    available = list(getattr(verification, "NAMES", ()))
    if list_names:
        if _rank() == 0:
            for name in available:
                typer.echo(name)
        return
    if study is not None and names:
        _fail("give problem names or --study NAME, not both", 2)
    unknown = [n for n in (names or []) if available and n not in available]
    if unknown:
        _fail(f"unknown verification problem(s): {', '.join(unknown)} "
              f"(available: {', '.join(available)})", 2)
    rows = verification.study(study) if study is not None else verification.run(
        list(names) if names else available)
    results = []
    for row in rows:
        results.append(row)
        if _rank() == 0:
            sys.stdout.write(json.dumps(row, default=_jsonable) + "\n")
            sys.stdout.flush()
    if not results:
        _fail("no verification results were produced", 1)
    failed = [r for r in results if "pass" in r and not bool(r["pass"])]
    if not json_only and _rank() == 0:
        _err.print(_results_table(results))
    if failed:
        _fail(f"{len(failed)} of {len(results)} quantities outside tolerance", 1)
    _say(f"all {len(results)} quantities within tolerance", "green")


def _results_table(results) -> Table:
    columns = ["case", "quantity", "value", "reference", "rel_error", "tolerance", "pass"]
    columns += ["spread"] if any("spread" in r for r in results) else []  # refinement studies of the SIFs
    table = Table(title="dolfrac verify")
    for col in columns:
        table.add_column(col, justify="right" if col not in ("case", "quantity") else "left")
    for r in results:
        cells = []
        for col in columns:
            v = r.get(col, "")
            if col == "pass" and col in r:
                cells.append(Text("pass" if v else "FAIL", style="green" if v else "bold red"))
            elif isinstance(v, float):
                cells.append(f"{v:.6g}")
            else:
                cells.append(str(v))
        table.add_row(*cells)
    return table


def _parse_sizes(text: str, option: str = "--sizes") -> list[int]:
    try:
        sizes = [int(s) for s in text.replace(" ", "").split(",") if s]
    except ValueError:
        sizes = []
    if not sizes or any(s <= 0 for s in sizes):
        _fail(f"{option}: expected comma-separated positive integers, got {text!r}", 2)
    return sizes


def _parse_cases(text: str, known: tuple[str, ...]) -> tuple[str, ...]:
    cases = tuple(c for c in text.replace(" ", "").split(",") if c)
    bad = [c for c in cases if c not in known]
    if not cases or bad:
        _fail(f"--cases: expected comma-separated names from {', '.join(known)}, got {text!r}", 2)
    return cases


@app.command()
def bench(
    sizes: Annotated[str, typer.Option(
        "--sizes", help="Comma-separated problem sizes.")] = "5000,20000,80000",
    propagation: Annotated[bool, typer.Option(
        "--propagation", help="Also benchmark propagation steps.")] = False,
    hydraulic: Annotated[bool, typer.Option(
        "--hydraulic", help="Also benchmark fluid-driven (hydraulic) steps.")] = False,
    two_hf: Annotated[bool, typer.Option(
        "--two-hf", help="Also benchmark fluid-driven steps of two HFs pumped at once.")] = False,
    voids: Annotated[bool, typer.Option(
        "--voids", help="Instead, the cost of the void dofs: static solves with 4k-70k held dofs and a "
                        "quasi-static run with three voids at 30k cells, per step by phase.")] = False,
    scaling: Annotated[bool, typer.Option(
        "--scaling", help="Instead, the static Griffith case and the two-stage wellbore at --sizes (default "
                          "10000,50000,200000) on --ranks, each in its own mpiexec: time per step by phase, "
                          "peak memory, speed-up.")] = False,
    ranks: Annotated[str, typer.Option("--ranks", help="Comma-separated MPI rank counts for --scaling.")] = "1,2",
    steps: Annotated[int, typer.Option("--steps", min=1, help="Two-stage steps per --scaling run.")] = 3,
    cases: Annotated[str, typer.Option("--cases", help="Comma-separated --scaling cases (griffith, two_stage).")]
    = "griffith,two_stage",
    json_path: Annotated[Optional[Path], typer.Option(
        "--json", metavar="FILE", help="Write the timings to FILE as JSON.")] = None,
):
    """Benchmark dolfrac at several problem sizes (see dolfrac.bench)."""
    bench_mod = _import("dolfrac.bench")
    try:
        if scaling:
            given = sizes != "5000,20000,80000"
            bench_mod.run_scaling(sizes=_parse_sizes(sizes) if given else (10_000, 50_000, 200_000),
                                  ranks=_parse_sizes(ranks, "--ranks"), steps=steps, json_path=json_path,
                                  cases=_parse_cases(cases, bench_mod.SCALING_CASES))
            return
        extra = {"voids": True} if voids else {}
        bench_mod.run(sizes=_parse_sizes(sizes), propagation=propagation, hydraulic=hydraulic, two_hf=two_hf,
                      json_path=json_path, **extra)
    except (NotImplementedError, RuntimeError) as exc:
        _fail(exc, 2)


def main() -> None:
    """Console-script entry point (``dolfrac``). Under MPI, an unexpected error on one
    rank (the others would wait for it in a collective call for ever) prints its
    traceback with the rank and aborts every rank with exit status 1."""
    try:
        app(prog_name="dolfrac")
    except Exception:
        mpi = sys.modules.get("mpi4py.MPI")
        if mpi is None or mpi.COMM_WORLD.size == 1:
            raise
        import traceback

        traceback.print_exc()
        print(f"dolfrac: rank {mpi.COMM_WORLD.rank} of {mpi.COMM_WORLD.size} failed (above); aborting all ranks",
              file=sys.stderr, flush=True)
        mpi.COMM_WORLD.Abort(1)


if __name__ == "__main__":
    main()
