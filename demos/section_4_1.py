"""The Section 4.1 study of the paper (Figs. 13-18): the base case and its variations.

    python demos/section_4_1.py [--out results/section_4_1] [--workers 2] [--max-steps N]

The runs are those of ``demos/section_4_1.toml`` (a study file: the one-winged base case
``base_case_one_wing.toml`` and overrides), run by ``dolfrac.study`` in parallel processes
(an interrupted study resumes). The figures:

- Fig. 13: the base path over σy, compression positive (``base/field.png``, copied to
  ``fig13_path_sigma_y.png``);
- Fig. 14: the injection pressure with and without the cavity (``fig14_pressure_pressure.png``);
- Figs. 15-18: the paths of each factor's runs over one another
  (``fig15_in_situ_stress_paths.png``, ...);

and ``study.csv``, one row per run with its path metrics (``dolfrac.metrics``): the
largest deflection from the initial line, the closest distance to the cavity and the side
the tip passed it, the tortuosity, the pressure drop after the cavity. ``trends`` checks
the paper's findings against those metrics and writes them to ``trends.json``.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import dolfrac  # noqa: F401  (imports dolfinx_solver first when present)
from dolfrac import io
from dolfrac.study import run_demo

HERE = Path(__file__).resolve().parent


def _deflection(row) -> float:
    """The largest |deflection| (m) of the growing wing of the HF."""
    return abs(row.get("crack0_end_max_deflection_m") or 0.0)


def trends(rows: dict[str, dict]) -> list[dict]:
    """The paper's qualitative findings (docs/model.md), each with the numbers that decide
    it and whether dolfrac reproduces it."""
    d = {k: _deflection(r) for k, r in rows.items()}
    out = []

    def check(name, holds, **numbers):
        out.append({"trend": name, "holds": bool(holds), **numbers})

    if {"base", "case1"} <= d.keys():
        check("λ = 0.9 (Case 1) deflects more than λ = 0.8 (base)", d["case1"] > d["base"],
              case1=d["case1"], base=d["base"])
    if {"case3", "base"} <= d.keys():
        side, closest = rows["case3"].get("crack0_end_cavity0_side"), rows["case3"].get("crack0_end_cavity0_closest_m")
        check("a low stress difference (Case 3, 1/5 MPa) runs towards the cavity",
              side == "penetrated" or (closest is not None and closest < (rows["base"].get(
                  "crack0_end_cavity0_closest_m") or 0.0)), case3_side=side, case3_closest=closest)
    for run, what in (("viscous", "a more viscous fluid"), ("high_rate", "a higher rate")):
        if {run, "base"} <= d.keys():
            check(f"{what} gives a less deflected path", d[run] < d["base"], **{run: d[run], "base": d["base"]})
    if {"small_cavity", "base"} <= d.keys():
        check("the 0.3 m cavity deflects less", d["small_cavity"] < d["base"], small=d["small_cavity"], base=d["base"])
    if {"horizontal_ellipse", "vertical_ellipse", "base"} <= d.keys():
        h, v = d["horizontal_ellipse"], d["vertical_ellipse"]
        check("the ellipses deflect more than the circle", min(h, v) > d["base"], horizontal=h, vertical=v,
              base=d["base"])
        check("the horizontal ellipse deflects most", h > v, horizontal=h, vertical=v)
    return out


def main(argv=None) -> dict:
    study, summaries, rows, out = run_demo(HERE / "section_4_1.toml", argv, __doc__.splitlines()[0])
    if (out / "base" / "field.png").exists():
        shutil.copyfile(out / "base" / "field.png", out / "fig13_path_sigma_y.png")
    found = trends(rows)
    io.write_json(out / "trends.json", found)
    for t in found:
        print(f"{'holds' if t['holds'] else 'DOES NOT HOLD'}: {t['trend']}  "
              + json.dumps({k: v for k, v in t.items() if k not in ("trend", "holds")}))
    failed = [r.name for r, s in zip(study.runs, summaries) if s.get("status") != "completed"]
    print(f"{len(study.runs) - len(failed)} of {len(study.runs)} runs completed; results in {out}")
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
        raise SystemExit(1)
    return {"rows": rows, "trends": found}


if __name__ == "__main__":
    main(sys.argv[1:])
