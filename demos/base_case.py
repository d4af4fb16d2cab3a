"""A hydraulic fracture from a wellbore passes a cavity: the paper's Section 4.1 base case (Figs. 12-14).

A 10 m x 5 m plane-strain block under sigma_H = 50 MPa (x) and sigma_h = 40 MPa (y) holds
a meshed wellbore (radius 0.1 m) at its centre. Fluid (mu = 0.01 Pa s) is pumped into
the wellbore at Q_inj = 0.001 m^2/s, with Carter leak-off C_L = 1e-5 m/s^0.5. A
circular cavity (radius 0.5 m, a level set the mesh does not see) sits below the HF
line, its left edge 0.5 m ahead of the right tip (docs/model.md fixes what the paper
leaves open). Two initial fractures, each with and without the cavity:

- two-winged (``base_case.toml``, ``base_case_no_cavity.toml``): the initial HF of
  docs/model.md, along x through the wellbore, 0.5 m tip to tip. The left wing, away
  from the cavity's compressive sigma_y, takes the fluid; the right tip, facing the
  cavity, is shut and stays short of it.
- one-winged (``base_case_one_wing.toml``, ``base_case_one_wing_no_cavity.toml``): the
  HF runs from the wellbore to the same right tip, the only one, which faces the
  cavity: it is deflected over the cavity's top and bypasses it, and the injection
  pressure, well above the no-cavity run at first, falls faster (Figs. 13-14).

Each step is one fully coupled solve of elasticity (Eq. (5)) + lubrication (Eq. (6)) in
the enriched space, at the time increment for which the tips are critical after a
0.15 m advance. The paper's rock and fluid give K_m = 0.41: viscosity-dominated, and
the toughness boundary layer at the tip (about 5 mm) is far below the 40 mm elements,
so the propagation condition is the universal tip asymptote (``dolfrac.asymptote``,
chosen by ``tip_asymptote = "auto"``) and a run starts from the initial HF already
propagating (``start = "moving"``, ``hydraulic.moving_start``). A cavity run ends when
every tip is past the cavity, when one has entered it, or after 40 steps; its
no-cavity run takes as many steps.

Outputs (``results/base_case`` or ``--out``): per run (``two_wing/cavity``,
``two_wing/no_cavity``, ``one_wing/...``) the driver's ``pressure.csv`` (time,
injection pressure, injected, stored and leaked volume), ``tips.csv``, ``summary.json``
(with the largest volume-balance error, Newton and Delta-t-search counts), ParaView
``fields.xdmf`` and ``cut_XXXX``, ``field.png`` (sigma_y with the path, like Fig. 13);
and at the top ``paths.png`` (all paths, Fig. 13), ``pressure.png`` and ``pressure.csv``
(all injection pressures against time, Fig. 14), ``summary.json``.

Run:  python demos/base_case.py [--wings 1|2|both] [--out DIR] [--max-steps N] [--plot-only]
(both: about 40 min on one core; --wings 1 about 10 min.)
Exit status 1 if a run fails (what was computed is kept, see the message).
"""

import argparse
import json
import sys
from pathlib import Path

import dolfrac  # noqa: F401  (imports dolfinx_solver first when present)
import numpy as np
from mpi4py import MPI

from dolfrac import driver, io, plot
from dolfrac.case import load_case
from dolfrac.xfem.geometry import Cavity

HERE = Path(__file__).parent


def _with_steps(case, n: int):
    return case.model_copy(update={"propagation": case.propagation.model_copy(update={"max_steps": n})})


def _path(out: Path) -> np.ndarray:
    """The HF polyline (n, 2) of the last solved step (``steps/state_XXXX.json``)."""
    last = sorted((out / "steps").glob("state_*.json"))[-1]
    return np.array(json.loads(last.read_text())["cracks"][0]["points"])


# variant -> (case file with the cavity, case file without it)
VARIANTS = {"two_wing": ("base_case.toml", "base_case_no_cavity.toml"),
            "one_wing": ("base_case_one_wing.toml", "base_case_one_wing_no_cavity.toml")}
LABEL = {"two_wing": "two wings", "one_wing": "one wing", "cavity": "cavity", "no_cavity": "no cavity"}
SUMMARY_KEYS = ("status", "stop_reason", "steps", "time_s", "tip_asymptote", "K_m", "max_volume_balance_error",
                "newton_iterations", "dt_search_solves", "kink_corrections", "held_steps", "tips")


def _run_variant(variant: str, out: Path, max_steps, plot_only: bool, say) -> tuple[dict, list[str]]:
    """The cavity run, then the no-cavity run for as many steps (a like-for-like Fig. 14)."""
    summaries, failed = {}, []
    for name, file in zip(("cavity", "no_cavity"), VARIANTS[variant]):
        d = out / variant / name
        if plot_only:
            summaries[name] = json.loads((d / "summary.json").read_text())
            continue
        case = load_case(HERE / file)
        n = max_steps if name == "cavity" else max(summaries["cavity"]["steps"], 1)
        if n is not None:
            case = _with_steps(case, n)
        say(f"== {case.name}: {case.case.description}")
        try:
            summaries[name] = driver.run_case(case, d)
        except driver.RunError as exc:
            say(f"{case.name} failed: {exc}", file=sys.stderr)
            failed.append(f"{variant}/{name}")
            summaries[name] = json.loads((d / "summary.json").read_text())
            if name == "cavity" and not summaries[name].get("steps"):
                break
    return summaries, failed


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/base_case"))
    ap.add_argument("--wings", choices=("1", "2", "both"), default="both",
                    help="the one-winged, the two-winged initial HF, or both")
    ap.add_argument("--max-steps", type=int, default=None, help="stop earlier (smoke test)")
    ap.add_argument("--plot-only", action="store_true", help="redraw the figures of the runs already in --out")
    args = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    say = print if comm.rank == 0 else (lambda *a, **k: None)
    variants = {"1": ["one_wing"], "2": ["two_wing"], "both": ["one_wing", "two_wing"]}[args.wings]

    summaries, failed = {}, []
    for v in variants:
        summaries[v], f = _run_variant(v, args.out, args.max_steps, args.plot_only, say)
        failed += f
    runs = {(v, n): io.read_table(args.out / v / n / "pressure.csv") for v in summaries for n in summaries[v]
            if (args.out / v / n / "pressure.csv").exists()}
    if comm.rank == 0 and runs:
        label = {k: f"{LABEL[k[0]]}, {LABEL[k[1]]}" for k in runs}
        plot.plot_series(args.out / "pressure.png", None,
                         {label[k]: ([r["t"] for r in rows], [r["p_inj"] / 1e6 for r in rows])
                          for k, rows in runs.items()},
                         "time (s)", "injection pressure (MPa)", "injection pressure at the wellbore (Fig. 14)")
        io.write_table(args.out / "pressure.csv",
                       [{"run": f"{v}/{n}", "t": r["t"], "p_inj": r["p_inj"], "injected": r["injected"],
                         "stored": r["stored"], "leaked": r["leaked"]} for (v, n), rows in runs.items() for r in rows])
        cavities = [Cavity.circle(c.center, c.radius) for c in load_case(HERE / VARIANTS["two_wing"][0]).cavity]
        plot.plot_paths(args.out / "paths.png", {label[k]: _path(args.out / k[0] / k[1]) for k in runs}, cavities,
                        bounds=(-2.0, -1.5, 3.0, 1.5), title="fracture paths (Fig. 13)")
    summary = {v: {n: {k: s.get(k) for k in SUMMARY_KEYS} for n, s in ss.items()} for v, ss in summaries.items()}
    for (v, n), rows in runs.items():
        p = np.array([r["p_inj"] for r in rows])
        summary[v][n]["p_inj_MPa"] = {"first": p[0] / 1e6, "max": p.max() / 1e6, "last": p[-1] / 1e6}
    io.write_json(args.out / "summary.json", summary, comm)
    for v, ss in summary.items():
        for n, s in ss.items():
            say(f"{v}/{n}: {s['status']}, {s['steps']} steps to t = {s.get('time_s')} s"
                + (f", p_inj {s['p_inj_MPa']['first']:.2f} -> {s['p_inj_MPa']['last']:.2f} MPa"
                   if "p_inj_MPa" in s else ""))
    say(f"output in {args.out}")
    if failed:
        raise SystemExit(1)
    return summary


if __name__ == "__main__":
    main(sys.argv[1:])
