"""Studies: a base case and its variations, run in parallel and collected (``dolfrac study``).

A study file (TOML) names a base case and the runs, each the base with overrides::

    [study]
    name = "section_4_1"
    base = "base_case_one_wing.toml"      # relative to the study file
    workers = 2                          # processes at once (default: the cores)

    [[run]]
    name = "base"

    [[run]]
    name = "case1"
    label = "Case 1, λ = 0.9"
    overrides = {insitu = {sigma_H_MPa = 100.0, sigma_h_MPa = 90.0}}

    [[figure]]
    name = "fig15_stresses"              # paths of these runs on one figure
    runs = ["base", "case1", "case2", "case3"]

An override is merged into the base case's tables key by key (a table replaces a table's
keys, an array of tables such as ``cavity`` is replaced whole). Each run goes to
``OUT/<run name>`` (its own summary, tables, figures, restart states) and runs in its own
process, or, under ``mpiexec -n N``, on a group of R ranks (N/R runs at once); a study
whose runs were interrupted resumes: a run with a finished summary is kept, an
interrupted one is restarted from its last saved step (on as many ranks). The study writes
``OUT/study.csv`` (one row per run: status, stop reason, steps, time, pressures, path
metrics) and the figures (``OUT/<figure>_paths.png``, ``OUT/<figure>_pressure.png``).
"""

from __future__ import annotations

import copy
import json
import math
import os
import sys
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from dolfrac.case import CaseError, parse_case

_STUDY_KEYS = {"name", "base", "workers"}
_RUN_KEYS = {"name", "label", "overrides"}
_FIGURE_KEYS = {"name", "runs", "title", "bounds"}


@dataclass
class Run:
    name: str
    label: str
    case: dict  # the merged case (validated once when the study is loaded)


@dataclass
class Figure:
    name: str
    runs: list[str]
    title: str = ""
    bounds: tuple | None = None


@dataclass
class Study:
    name: str
    runs: list[Run]
    figures: list[Figure] = field(default_factory=list)
    workers: int = 0


def merge(base: dict, overrides: dict) -> dict:
    """The base case with ``overrides`` merged in, table by table (a new value replaces
    the old; a table is merged into a table)."""
    out = copy.deepcopy(base)
    for k, v in overrides.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def load_study(path) -> Study:
    """Read and validate a study file: every run's case is validated (CaseError names
    the run and the field)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise CaseError(f"cannot read the study: {exc}", source=path) from None
    issues = []

    def unknown(table, allowed, where):
        issues.extend((f"{where}.{k}", f"unknown key (allowed: {', '.join(sorted(allowed))})")
                      for k in table if k not in allowed)

    head = data.get("study")
    if not isinstance(head, dict) or "base" not in head or "name" not in head:
        raise CaseError([("study", "a [study] table with `name` and `base` is required")], source=path)
    unknown(head, _STUDY_KEYS, "study")
    for k in data:
        if k not in ("study", "run", "figure"):
            issues.append((k, "unknown table (allowed: study, run, figure)"))
    base_path = (path.parent / head["base"]).resolve()
    try:
        base = tomllib.loads(base_path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise CaseError([("study.base", f"cannot read {base_path}: {exc}")], source=path) from None
    runs, names = [], set()
    for i, r in enumerate(data.get("run", [])):
        where = f"run[{i}]"
        unknown(r, _RUN_KEYS, where)
        name = r.get("name")
        if not isinstance(name, str) or not name.replace("_", "").replace("-", "").isalnum():
            issues.append((f"{where}.name", "required: letters, digits, '_' or '-'"))
            continue
        if name in names:
            issues.append((f"{where}.name", f"{name!r} is already a run"))
        names.add(name)
        case = merge(base, r.get("overrides", {}))
        case.setdefault("case", {})["name"] = f"{head['name']}_{name}"
        try:
            parse_case(case, source=f"{path} run {name!r}")
        except CaseError as exc:
            issues.extend((f"{where}.overrides{('.' + p) if p else ''}", m) for p, m in exc.issues)
            continue
        runs.append(Run(name, r.get("label", name), case))
    if not runs and not issues:
        issues.append(("run", "at least one [[run]] is required"))
    figures = []
    for i, f in enumerate(data.get("figure", [])):
        unknown(f, _FIGURE_KEYS, f"figure[{i}]")
        missing = [n for n in f.get("runs", []) if n not in names]
        if missing:
            issues.append((f"figure[{i}].runs", f"no such run(s): {', '.join(missing)}"))
        figures.append(Figure(f.get("name", f"figure{i}"), list(f.get("runs", [])), f.get("title", ""),
                              tuple(f["bounds"]) if "bounds" in f else None))
    if issues:
        raise CaseError(issues, source=path, what="study")
    workers = head.get("workers", 0)
    return Study(head["name"], runs, figures, int(workers) if workers else 0)


def _status(out: Path) -> tuple[str, Path | None]:
    """("done" | "restart" | "new", the state to restart from) of a run's folder."""
    s = out / "summary.json"
    if s.exists():
        try:
            status = json.loads(s.read_text()).get("status")
        except json.JSONDecodeError:
            status = None
        if status in ("completed", "failed"):
            return "done", None
    states = sorted((out / "steps").glob("state_*.json")) if (out / "steps").exists() else []
    return ("restart", states[-1]) if states else ("new", None)


def _run_one(case: dict, out: str, restart: str | None, comm=None) -> dict:
    """One run: in a worker process (its own MPI world of one rank), or on ``comm``."""
    from mpi4py import MPI

    from dolfrac import driver

    try:
        return driver.run_case(parse_case(case), Path(out), restart=Path(restart) if restart else None,
                               progress=False, comm=comm or MPI.COMM_WORLD)
    except driver.RunError as exc:
        return {"status": "failed", "stop_reason": str(exc)}


def groups(ranks: int, ranks_per_run: int) -> int:
    """The number of rank groups of ``ranks_per_run`` ranks in ``ranks`` (ValueError
    unless it divides them)."""
    if ranks_per_run < 1 or ranks % ranks_per_run:
        raise ValueError(f"{ranks_per_run} ranks per run do not divide the {ranks} MPI rank(s): launch with "
                         f"mpiexec -n N, N a multiple of {ranks_per_run}")
    return ranks // ranks_per_run


def run_study(study: Study, out: Path, workers: int | None = None, progress: bool = True, comm=None,
              ranks_per_run: int = 1) -> list[dict]:
    """Run (or resume) every run of ``study`` into ``out``; returns the summaries, in the
    order of the runs. Without ``comm`` (or with one rank): ``workers`` processes at
    once. With ``comm`` of N > 1 ranks (under mpiexec): N // ``ranks_per_run`` groups
    (``comm.Split``), group g running the g-th, (g + groups)-th, ... run to do on its own
    communicator; rank 0 of ``comm`` collects after a barrier (every rank returns the
    summaries)."""
    out = Path(out)
    mpi = comm is not None and comm.size > 1
    todo = {}
    if not mpi or comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        for r in study.runs:
            state, restart = _status(out / r.name)
            if state != "done":
                todo[r.name] = (r, restart)
    if mpi:
        _run_groups(out, comm.bcast(todo, root=0), comm, ranks_per_run, progress)
        comm.barrier()
    else:
        _run_pool(study, out, todo, workers or study.workers or os.cpu_count() or 1, progress)
    summaries = None
    if not mpi or comm.rank == 0:
        summaries = [json.loads((out / r.name / "summary.json").read_text())
                     if (out / r.name / "summary.json").exists()
                     else {"status": "failed", "stop_reason": "no summary written"} for r in study.runs]
        collect(study, out, summaries)
    return comm.bcast(summaries, root=0) if mpi else summaries


def run_demo(path: Path, argv=None, description: str = "") -> tuple[Study, list[dict], dict[str, dict], Path]:
    """The command line of a study demo (``--out``, default results/<study name>;
    ``--workers``; ``--max-steps`` N, fewer steps per run for a smoke test): runs (or
    resumes) the study of ``path``; returns (study, summaries, the rows of study.csv by
    run, the output folder)."""
    import argparse

    from dolfrac import io

    study = load_study(path)
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--out", type=Path, default=Path("results") / study.name)
    ap.add_argument("--workers", type=int, default=None, help="runs at once (default: the cores)")
    ap.add_argument("--max-steps", type=int, default=None, help="fewer steps per run (smoke test)")
    args = ap.parse_args(argv)
    if args.max_steps is not None:
        for r in study.runs:
            r.case["propagation"]["max_steps"] = min(args.max_steps, r.case["propagation"].get("max_steps", 40))
    summaries = run_study(study, args.out, args.workers)
    rows = {r["run"]: r for r in io.read_table(args.out / "study.csv")}
    return study, summaries, rows, args.out


def _run_pool(study: Study, out: Path, todo: dict, workers: int, progress: bool) -> None:
    """The runs ``todo`` (name → (run, restart state)) in ``workers`` spawned processes."""
    import multiprocessing as mp

    n = min(workers, max(len(todo), 1))
    with ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn")) as pool:
        futures = {name: pool.submit(_run_one, r.case, str(out / name), str(rs) if rs else None)
                   for name, (r, rs) in todo.items()}
        _watch(study, out, futures, progress)
        for f in futures.values():
            f.result()


def _run_groups(out: Path, todo: dict, comm, ranks_per_run: int, progress: bool) -> None:
    """The runs ``todo`` round-robin over the rank groups of ``comm``; with ``progress``,
    a line per run started and ended from the group's rank 0 (stderr)."""
    from dolfrac import driver  # noqa: F401 (PETSc initialises collectively on COMM_WORLD: on every rank, first)

    n = groups(comm.size, ranks_per_run)
    color = comm.rank // ranks_per_run
    group = comm.Split(color, comm.rank)
    first, last = color * ranks_per_run, (color + 1) * ranks_per_run - 1
    ranks = f"rank {first}" if first == last else f"ranks {first}-{last}"
    say = (lambda m: print(m, file=sys.stderr, flush=True)) if progress and group.rank == 0 else (lambda m: None)
    for name, (r, restart) in list(todo.items())[color::n]:
        say(f"{name}: {'restarted from ' + restart.name if restart else 'started'} on {ranks}")
        s = _run_one(r.case, str(out / name), str(restart) if restart else None, group)
        say(f"{name}: {s.get('status')}: {s.get('stop_reason', '')}")
    group.Free()


def _watch(study: Study, out: Path, futures: dict, progress: bool) -> None:
    """A progress bar per run (its saved steps over its step limit) until all are done."""
    if not progress:
        return
    from rich.progress import Progress

    with Progress(transient=False) as bar:
        tasks = {}
        for r in study.runs:
            total = r.case.get("propagation", {}).get("max_steps", 0) + 1
            tasks[r.name] = bar.add_task(r.name, total=total)
        while True:
            for r in study.runs:
                steps = len(list((out / r.name / "steps").glob("state_*.json"))) if (out / r.name / "steps").exists() \
                    else 0
                f = futures.get(r.name)
                done = f is None or f.done()
                desc = r.name if not done else f"{r.name}: {_stop_reason(out / r.name)}"
                bar.update(tasks[r.name], completed=bar.tasks[tasks[r.name]].total if done else steps,
                           description=desc[:80])
            if all(f.done() for f in futures.values()):
                return
            time.sleep(1.0)


def _stop_reason(d: Path) -> str:
    try:
        return json.loads((d / "summary.json").read_text()).get("stop_reason", "")
    except (OSError, json.JSONDecodeError):
        return ""


def _final_cracks(d: Path):
    """The crack polylines of a run's last saved state (m)."""
    import numpy as np

    states = sorted((d / "steps").glob("state_*.json"))
    if not states:
        return []
    return [np.array(c["points"]) for c in json.loads(states[-1].read_text())["cracks"]]


def collect(study: Study, out: Path, summaries: list[dict]) -> None:
    """study.csv and the overlay figures of the runs in ``out``."""
    from dolfrac import io, plot
    from dolfrac.xfem.cut import CavityCache
    from dolfrac.xfem.geometry import Cavity

    Cavity_key = CavityCache.key

    rows = []
    for r, s in zip(study.runs, summaries):
        row = {"run": r.name, "label": r.label, "status": s.get("status"), "stop_reason": s.get("stop_reason"),
               "steps": s.get("steps"), "time_s": s.get("time_s"), "K_m": s.get("K_m"),
               "max_balance": s.get("max_volume_balance_error")}
        for crack, wings in s.get("path_metrics", {}).items():
            for wing, m in wings.items():
                key = f"{crack.replace(' ', '')}_{wing}"
                row[f"{key}_max_deflection_m"] = m["max_deflection"]
                row[f"{key}_tortuosity"] = m["tortuosity"]
                row[f"{key}_max_kink_deg"] = m.get("max_kink_deg")  # None: a run summarised before it existed
                for j, c in enumerate(m["cavities"]):
                    row[f"{key}_cavity{j}_closest_m"] = c["closest"]
                    row[f"{key}_cavity{j}_side"] = c["side"]
        row["pressure_drop_Pa"] = s.get("pressure_drop")
        rows.append(row)
    io.write_table(out / "study.csv", rows)
    by_name = {r.name: r for r in study.runs}
    for fig in study.figures:
        paths, cavities, pressures = {}, {}, {}
        for name in fig.runs:
            run = by_name[name]
            for k, pts in enumerate(_final_cracks(out / name)):
                paths[run.label if k == 0 else f"{run.label}, crack {k}"] = pts
            for c in run.case.get("cavity", []):
                cav = Cavity.circle(c["center"], c["radius"]) if "radius" in c else \
                    Cavity(c["center"], *c["semi_axes"], math.radians(c.get("angle_deg", 0.0)))
                cavities[Cavity_key(cav)] = cav
            p = out / name / "pressure.csv"
            if p.exists():
                t = io.read_table(p)
                if t and "p_inj" in t[0]:
                    pressures[run.label] = ([r["t"] for r in t], [r["p_inj"] / 1e6 for r in t])
        plot.plot_paths(out / f"{fig.name}_paths.png", paths, list(cavities.values()), bounds=fig.bounds,
                        title=fig.title or f"{study.name}: {fig.name}")
        if pressures:
            plot.plot_series(out / f"{fig.name}_pressure.png", None, pressures, "time (s)",
                             "injection pressure (MPa)", title=fig.title or f"{study.name}: {fig.name}")
