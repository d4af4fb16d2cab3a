"""Two-stage sequential fracturing of a wellbore with a cavity between the stages: the paper's Section 4.2 (Figs. 22-24).

A 100 m x 100 m plane-strain block under sigma_h = 20 MPa (x) and sigma_H = 30 MPa (y)
holds a horizontal wellbore along the x axis (not meshed). Stage 1 at x = -5 m and
stage 2 at x = +5 m each start as a 2.5 m HF across the wellbore. Stage 1 is pumped
(Q = 0.001 m^2/s at the wellbore, mu = 0.01 Pa s, Carter leak-off C_L = 1e-5 m/s^0.5),
then propped: the pack width w_p = w_o c/eta (c = 0.3, eta = 0.74) of its opening at
the end of pumping is kept and its faces close onto the pack (contact with the offset
w_p); then stage 2 is pumped next to it, in its stress shadow. A circular cavity
(a = 2 m, a level set the mesh does not see) sits midway between the stages, d = 3 m
below the wellbore (``wellbore_two_stage.toml``); ``wellbore_two_stage_no_cavity.toml``
is the same case without it. Both tips of each stage grow by 0.85 m increments at the
time for which they are critical (the universal tip asymptote: K_m ~ 0.2).

Outputs (``results/wellbore_two_stage`` or ``--out``): per run (``cavity``,
``no_cavity``) the driver's files (``pressure.csv`` with a column per stage,
``tips.csv``, ``summary.json`` with a block per stage, ``steps/contact_XXXX.csv``,
ParaView ``fields.xdmf`` and ``cut_XXXX``) and ``field.png``: sigma_x in the central
50 m x 50 m, compression positive (Fig. 24); at the top ``paths.png`` (both stages of
both runs in the central zone, Fig. 23), ``pressure.png`` (the injection pressure of
each stage) and ``summary.json``: per run the largest sigma_x in the zone against the
paper's 36.1 MPa (no cavity) and 43.2 MPa (cavity), the path metrics of ``findings``
(lateral deviation of each wing, symmetry about the wellbore), and the paper's three
qualitative findings as booleans:

- without the cavity the paths are symmetric about the wellbore;
- stage 2 curves away from the propped stage 1 (its wings move to larger x);
- with the cavity the lower (y < 0) wings deviate more than the upper ones.

Run:  python demos/wellbore_two_stage.py [--only cavity|no_cavity] [--out DIR] [--plot-only]
      mpiexec -n 2 python demos/wellbore_two_stage.py   (the same results, to 1e-8)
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
RUNS = {"cavity": "wellbore_two_stage.toml", "no_cavity": "wellbore_two_stage_no_cavity.toml"}
PAPER_MAX_SIGMA_X = {"cavity": 43.2e6, "no_cavity": 36.1e6}  # Pa, compression positive, Fig. 24
ZONE = (-25.0, -25.0, 25.0, 25.0)  # the central 50 m x 50 m of Figs. 23-24
SUMMARY_KEYS = ("status", "stop_reason", "steps", "time_s", "tip_asymptote", "K_m", "max_volume_balance_error",
                "newton_iterations", "dt_search_solves", "kink_corrections", "stages", "field_range")


def stage_paths(out: Path) -> dict[str, np.ndarray]:
    """The polyline (n, 2) of each stage's fracture at the end of the run in ``out``
    (the stages of its ``summary.json``)."""
    summary = json.loads((out / "summary.json").read_text())
    return {st["name"]: np.array(st["points"]) for st in summary["stages"]}


def _wing(points: np.ndarray, x0: float, side: int) -> np.ndarray:
    """The wing of a stage's polyline on ``side`` (+1: y > 0, -1: y < 0) as (|y|, x - x0)
    ordered from the wellbore out."""
    p = points[side * points[:, 1] > 0]
    p = p[np.argsort(np.abs(p[:, 1]))]
    return np.column_stack([np.abs(p[:, 1]), p[:, 0] - x0])


def findings(paths: dict[str, np.ndarray], starts: dict[str, float]) -> dict:
    """Path metrics of each stage (``paths``: name -> polyline, m; ``starts``: name ->
    the x of its initial fracture): per wing (``upper`` y > 0, ``lower`` y < 0) its
    reach |y| (m), its largest lateral deviation |x - x0| (m), its mean signed deviation
    (x - x0 averaged over |y|, m) and that of its tip (m); the symmetry error (the
    largest |x_upper(|y|) - x_lower(|y|)| over the common reach, m). And the paper's
    findings: ``stage2_curves_away`` (both wings of the last stage lie on average at
    x > x0, away from the first at smaller x; the mean is not swayed by a last zigzag) and
    ``lower_more_curved`` (the lower wing of the first stage deviates more)."""
    out = {}
    for name, p in paths.items():
        x0 = starts[name]
        wings = {side: _wing(p, x0, s) for side, s in (("upper", 1), ("lower", -1))}
        row = {side: {"reach": float(w[-1, 0]), "max_deviation": float(np.abs(w[:, 1]).max()),
                      "mean_deviation": float(np.trapezoid(w[:, 1], w[:, 0]) / max(w[-1, 0] - w[0, 0], 1e-300)),
                      "tip_deviation": float(w[-1, 1])} for side, w in wings.items()}
        up, lo = wings["upper"], wings["lower"]
        reach = min(up[-1, 0], lo[-1, 0])
        y = np.linspace(0.0, reach, 200)
        row["symmetry_error"] = float(np.abs(np.interp(y, up[:, 0], up[:, 1]) - np.interp(y, lo[:, 0], lo[:, 1])).max())
        out[name] = row
    first, last = list(paths)[0], list(paths)[-1]
    out["stage2_curves_away"] = bool(all(out[last][s]["mean_deviation"] > 0 for s in ("upper", "lower")))
    out["lower_more_curved"] = bool(out[first]["lower"]["max_deviation"] > out[first]["upper"]["max_deviation"])
    return out


def _starts(case) -> dict[str, float]:
    return {st.name: float(np.mean([p[0] for p in case.crack[st.crack].points])) for st in case.stage}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/wellbore_two_stage"))
    ap.add_argument("--only", choices=tuple(RUNS), default=None, help="one of the two runs")
    ap.add_argument("--plot-only", action="store_true", help="redraw the figures of the runs already in --out")
    args = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    say = print if comm.rank == 0 else (lambda *a, **k: None)
    names = [args.only] if args.only else list(RUNS)

    summaries, failed = {}, []
    for name in names:
        case, d = load_case(HERE / RUNS[name]), args.out / name
        if not args.plot_only:
            say(f"== {case.name}: {case.case.description}")
            try:
                driver.run_case(case, d)
            except driver.RunError as exc:
                say(f"{case.name} failed: {exc}", file=sys.stderr)
                failed.append(name)
        s = json.loads((d / "summary.json").read_text())
        summaries[name] = {k: s.get(k) for k in SUMMARY_KEYS}
        if s.get("steps"):
            summaries[name]["findings"] = findings(stage_paths(d), _starts(case))
        if s.get("field_range"):
            top = s["field_range"]["max"] * 1e6
            summaries[name]["max_sigma_x"] = {"MPa": top / 1e6, "paper_MPa": PAPER_MAX_SIGMA_X[name] / 1e6,
                                              "relative_difference": top / PAPER_MAX_SIGMA_X[name] - 1}
    done = [n for n in names if summaries[n].get("findings")]
    if comm.rank == 0 and done:
        cavities = [Cavity.circle(c.center, c.radius) for c in load_case(HERE / RUNS["cavity"]).cavity]
        label = {"cavity": "with cavity", "no_cavity": "without cavity"}
        paths = {n: stage_paths(args.out / n) for n in done}
        solid = "cavity" if "cavity" in paths else done[0]
        plot.plot_paths(args.out / "paths.png", {f"{st}, {label[solid]}": p for st, p in paths[solid].items()},
                        cavities if solid == "cavity" else (), bounds=ZONE,
                        reference={f"{st}, {label[n]}": p for n in done if n != solid for st, p in paths[n].items()},
                        title="fracture paths of both stages in the central 50 m x 50 m (Fig. 23)")
        series = {}
        for n in done:
            rows = io.read_table(args.out / n / "pressure.csv")
            for st in paths[n]:
                pts = [(r["t"], r[f"p_{st}"] / 1e6) for r in rows if r.get(f"p_{st}") not in (None, "")]
                series[f"{st}, {label[n]}"] = tuple(np.array(pts).T) if pts else ([], [])
        plot.plot_series(args.out / "pressure.png", None, series, "time (s)", "injection pressure (MPa)",
                         "injection pressure of each stage")
    io.write_json(args.out / "summary.json", summaries, comm)
    for n, s in summaries.items():
        m = s.get("max_sigma_x")
        say(f"{n}: {s['status']}, {s['steps']} steps to t = {s.get('time_s')} s"
            + (f"; max sigma_x in the central zone {m['MPa']:.1f} MPa (paper {m['paper_MPa']} MPa)" if m else ""))
    say(f"output in {args.out}")
    if failed:
        raise SystemExit(1)
    return summaries


if __name__ == "__main__":
    main(sys.argv[1:])
