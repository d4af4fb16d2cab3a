"""A hydraulic fracture from a wellbore passes a cavity: the paper's Section 4.1 base case (Figs. 12-14).

A 10 m x 5 m plane-strain block under sigma_H = 50 MPa (x) and sigma_h = 40 MPa (y) holds
a meshed wellbore (radius 0.1 m) at its centre and an initial HF along x through it,
0.5 m tip to tip. Fluid (mu = 0.01 Pa s) is pumped into the wellbore at Q_inj =
0.001 m^2/s (shared by both wings), with Carter leak-off C_L = 1e-5 m/s^0.5. A circular
cavity (radius 0.5 m, a level set the mesh does not see) sits below the HF line, its
left edge 0.5 m ahead of the right tip (docs/model.md fixes what the paper leaves open).

Each step is one fully coupled solve of elasticity (Eq. (5)) + lubrication (Eq. (6)) in
the enriched space, at the time increment for which the tips are critical after a
0.15 m advance. The paper's rock and fluid give K_m = 0.41: viscosity-dominated, and
the toughness boundary layer at the tip (about 5 mm) is far below the 40 mm elements,
so the propagation condition is the universal tip asymptote (``dolfrac.asymptote``,
chosen by ``tip_asymptote = "auto"``) and the run starts from the initial HF already
propagating (``start = "moving"``, ``hydraulic.moving_start``).

Two runs: with the cavity (``base_case.toml``, until every tip is past the cavity, one
has entered it, or 40 steps) and without it (``base_case_no_cavity.toml``, as many
steps), for the injection pressures of Fig. 14.

Outputs (``results/base_case`` or ``--out``): per run (``cavity/``, ``no_cavity/``) the
driver's ``pressure.csv`` (time, injection pressure, injected, stored and leaked
volume), ``tips.csv``, ``summary.json`` (with the largest volume-balance error, Newton
and Delta-t-search counts), ParaView ``fields.xdmf`` and ``cut_XXXX``, ``field.png``
(sigma_y with the path, like Fig. 13); and at the top ``paths.png`` (both paths,
Fig. 13), ``pressure.png`` and ``pressure.csv`` (both injection pressures against time,
Fig. 14), ``summary.json``.

Run:  python demos/base_case.py [--out DIR] [--max-steps N] [--plot-only]
Exit status 1 if a run fails (what was computed is kept, see the message).
"""

import argparse
import csv
import json
import sys
from pathlib import Path

import dolfrac  # noqa: F401  (imports dolfinx_solver first when present)
import numpy as np
from mpi4py import MPI

from dolfrac import driver, io, plot
from dolfrac.case import load_case
from dolfrac.levelset import Cavity

HERE = Path(__file__).parent


def _with_steps(case, n: int):
    return case.model_copy(update={"propagation": case.propagation.model_copy(update={"max_steps": n})})


def _rows(path: Path) -> list[dict]:
    with path.open() as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def _path(out: Path) -> np.ndarray:
    """The HF polyline (n, 2) of the last solved step (``steps/state_XXXX.json``)."""
    last = sorted((out / "steps").glob("state_*.json"))[-1]
    return np.array(json.loads(last.read_text())["cracks"][0]["points"])


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/base_case"))
    ap.add_argument("--max-steps", type=int, default=None, help="stop earlier (smoke test)")
    ap.add_argument("--plot-only", action="store_true", help="redraw the figures of the runs already in --out")
    args = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    say = print if comm.rank == 0 else (lambda *a, **k: None)

    with_cavity = load_case(HERE / "base_case.toml")
    if args.max_steps is not None:
        with_cavity = _with_steps(with_cavity, args.max_steps)
    summaries, failed = {}, []
    for name, case in (("cavity", with_cavity), ("no_cavity", None)):
        if args.plot_only:
            summaries[name] = json.loads((args.out / name / "summary.json").read_text())
            continue
        if case is None:  # as many steps as the cavity run took, for a like-for-like Fig. 14
            case = _with_steps(load_case(HERE / "base_case_no_cavity.toml"), max(summaries["cavity"]["steps"], 1))
        say(f"== {case.name}: {case.case.description}")
        try:
            summaries[name] = driver.run_case(case, args.out / name)
        except driver.RunError as exc:
            say(f"{case.name} failed: {exc}", file=sys.stderr)
            failed.append(name)
            summaries[name] = json.loads((args.out / name / "summary.json").read_text())
            if name == "cavity" and not summaries[name].get("steps"):
                break

    runs = {n: _rows(args.out / n / "pressure.csv") for n in summaries if (args.out / n / "pressure.csv").exists()}
    if comm.rank == 0 and runs:
        label = {"cavity": "with the cavity", "no_cavity": "without the cavity"}
        plot.plot_series(args.out / "pressure.png", None,
                         {label[n]: ([r["t"] for r in rows], [r["p_inj"] / 1e6 for r in rows])
                          for n, rows in runs.items()},
                         "time (s)", "injection pressure (MPa)", "injection pressure at the wellbore (Fig. 14)")
        io.write_table(args.out / "pressure.csv",
                       [{"run": n, "t": r["t"], "p_inj": r["p_inj"], "injected": r["injected"], "stored": r["stored"],
                         "leaked": r["leaked"]} for n, rows in runs.items() for r in rows])
        paths = {label[n]: _path(args.out / n) for n in runs}
        cavities = [Cavity.circle(c.center, c.radius) for c in with_cavity.cavity]
        plot.plot_paths(args.out / "paths.png", paths, cavities,
                        bounds=(-2.0, -1.5, 3.0, 1.5), title="fracture paths (Fig. 13)")
    summary = {n: {k: s.get(k) for k in ("status", "steps", "stopped", "time_s", "tip_asymptote", "K_m",
                                         "max_volume_balance_error", "newton_iterations", "dt_search_solves",
                                         "kink_corrections", "tips", "error")}
               for n, s in summaries.items()}
    for n, rows in runs.items():
        p = np.array([r["p_inj"] for r in rows])
        summary[n]["p_inj_MPa"] = {"first": p[0] / 1e6, "max": p.max() / 1e6, "last": p[-1] / 1e6}
    io.write_json(args.out / "summary.json", summary, comm)
    for n, s in summary.items():
        say(f"{n}: {s['status']}, {s['steps']} steps to t = {s.get('time_s')} s"
            + (f", p_inj {s['p_inj_MPa']['first']:.2f} -> {s['p_inj_MPa']['last']:.2f} MPa" if "p_inj_MPa" in s
               else ""))
    say(f"output in {args.out}")
    if failed:
        raise SystemExit(1)
    return summary


if __name__ == "__main__":
    main(sys.argv[1:])
