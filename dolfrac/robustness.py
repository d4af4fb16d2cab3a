"""The robustness study of the fluid-driven core: KGD fractures in both vertices on meshes
and paths that no verification case chose.

Each run is a plane-strain KGD fracture (no far field, E = 20 GPa, ν = 0.2), one-winged
(the left edge x = 0 is the symmetry plane, a roller; the fluid enters at the crack mouth)
or two-winged (fed at its centre), grown by 40 steps of one tip element each from an
initial half-length l0 = 1 m, on

- ``mesh = "gmsh"``: an unstructured gmsh mesh graded from h along the path to l_final/2;
- ``mesh = "rows"``: a structured mesh (``meshing.tensor_mesh``) uniform (h) around the
  path and graded away from it, the crack line on a node row (crack facets along element
  edges, the hardest case for the cut quadrature);
- ``mesh = "between"``: the same with the crack line half-way between two node rows;

with l0/h = 4, 10 or 20. The vertices:

- ``"M"``: viscosity dominated, K_IC = 0.1 MPa·m^½, μ = 0.1 Pa·s, two-wing rate
  Q0 = 10⁻³ m²/s (K_m = 0.031), the universal tip asymptote, from the moving M-vertex
  opening (``start = "moving"``);
- ``"K"``: toughness dominated, K_IC = 2.56 MPa·m^½, μ = 10⁻⁵ Pa·s, Q0 = 10⁻³ m²/s
  (K_m = 8.0), K_e = K_IC, from a closed crack at t = 0.

The domain is 16 final lengths wide (its finite size changes the KGD solution by ≲ 1 %).
Every run must complete, keep injected = stored + leaked to 10⁻⁸, stay within 3 / 3 / 5 %
of the vertex solution in l, w(0), p(0) at every step after the first 10 % of the run
time, take no step longer than the time control's growth bound (and none capped,
jumping or supercritical), and kink by less than 0.1° (the problems are symmetric about
the crack line).
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np

from dolfrac import analytic

E, NU = 20e9, 0.2
VERTICES = {"M": {"K_IC": 0.1e6, "mu": 0.1, "Q0": 1e-3, "start": "moving"},
            "K": {"K_IC": 2.56e6, "mu": 1e-5, "Q0": 1e-3, "start": "closed"}}
L0, STEPS = 1.0, 40
TOLERANCES = {"l": 0.03, "w(0)": 0.03, "p(0)": 0.05, "balance": 1e-8, "kink_deg": 0.1}
# the matrix run by ``study``: every vertex and wing count on three gmsh meshes, and on the
# structured meshes with the crack on and between node rows
MATRIX = [(v, w, m, r) for v in ("M", "K") for w in (1, 2)
          for m, r in (("gmsh", 4), ("gmsh", 10), ("gmsh", 20), ("rows", 10), ("between", 10))]


def reference(vertex: str, t: np.ndarray) -> dict:
    """l, w0, p0 of the vertex solution at times t (s) for the two-wing rate Q0."""
    c = VERTICES[vertex]
    if vertex == "M":
        return analytic.kgd_viscosity(t, E, NU, c["mu"], c["Q0"])
    return analytic.kgd_toughness(t, E, NU, c["K_IC"], c["Q0"])


def case(vertex: str, wings: int, mesh: str, ratio: float, steps: int = STEPS):
    """(case, y of the crack line, mesh data or None): the validated case of one run
    (``mesh`` "gmsh" is a case-file mesh; the structured ones are built in code and
    returned)."""
    from dolfrac import meshing
    from dolfrac.case import parse_case

    c = VERTICES[vertex]
    h = L0 / ratio
    l_final = L0 + (steps + 1) * h
    W = 16.0 * l_final
    path = l_final + 5 * h
    y_line = 0.0
    x0, x1 = (0.0, W) if wings == 1 else (-W, W)
    md = None
    if mesh in ("rows", "between"):
        shift = 0.0 if mesh == "rows" else 0.5 * h
        xs = meshing.graded_nodes(0.0 if wings == 1 else -path, path, h, x0, x1)
        ys = meshing.graded_nodes(-4 * h - shift, 4 * h - shift, h, -W, W)
        md = meshing.tensor_mesh(xs, ys)
        params = {"width": x1 - x0, "height": 2 * W, "h": l_final / 2, "center": [(x0 + x1) / 2, 0.0]}
    elif mesh == "gmsh":
        params = {"width": x1 - x0, "height": 2 * W, "h": l_final / 2, "center": [(x0 + x1) / 2, 0.0],
                  "refine": [{"box": [0.0 if wings == 1 else -path, -4 * h, path, 4 * h], "h": h,
                              "width": l_final}]}
    else:
        raise ValueError(f"mesh: 'gmsh', 'rows' or 'between' (got {mesh!r})")
    crack = [[-0.1 * h, y_line], [L0, y_line]] if wings == 1 else [[-L0, y_line], [L0, y_line]]
    bcs = ([{"type": "roller_x", "boundary": "left"}, {"type": "point_roller_y", "point": [x1, -W]}]
           if wings == 1 else
           [{"type": "point_fixed", "point": [x0, -W]}, {"type": "point_roller_y", "point": [x1, -W]}])
    q = c["Q0"] / 2 if wings == 1 else c["Q0"]
    d = {"case": {"name": f"kgd_{vertex}_{wings}wing_{mesh}_{ratio:g}", "kind": "hydraulic"},
         "mesh": {"generator": "plate", "params": params},
         "material": {"E": E, "nu": NU, "K_IC": c["K_IC"]},
         "bc": bcs, "crack": [{"points": crack}],
         "fluid": {"mu": c["mu"], "Q_inj": q, "injection_point": [0.0, y_line]},
         "propagation": {"increment": h, "max_steps": steps, "start": c["start"]},
         "output": {"xdmf": False, "figure": False}}
    return parse_case(d), y_line, md


def run(vertex: str, wings: int, mesh: str, ratio: float, steps: int = STEPS, out=None) -> dict:
    """One run of the study and its checks (a row: configuration, worst errors, balance,
    largest kink and Δt ratio, the outcomes of the time control, ``pass``)."""
    import tempfile
    from pathlib import Path

    from dolfrac import driver, io

    cs, y_line, md = case(vertex, wings, mesh, ratio, steps)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = Path(out) if out is not None else Path(tmp)
        try:
            s = driver.run_case(cs, out_dir, progress=False, md=md)
        except driver.RunError as exc:
            s = {"status": "failed", "stop_reason": str(exc)}
        rows = io.read_table(out_dir / "pressure.csv") if (out_dir / "pressure.csv").exists() else []
        tips = io.read_table(out_dir / "tips.csv") if (out_dir / "tips.csv").exists() else []
    return _row(vertex, wings, mesh, ratio, s, rows, tips, y_line, time.perf_counter() - t0)


def _row(vertex, wings, mesh, ratio, s, rows, tips, y_line, wall) -> dict:
    row = {"case": "robustness", "vertex": vertex, "wings": wings, "mesh": mesh, "l0/h": ratio,
           "status": s.get("status"), "stop_reason": s.get("stop_reason"), "steps": len(rows),
           "cells": s.get("cells"), "K_m": s.get("K_m"), "wall_s": round(wall, 1)}
    if not rows:
        return {**row, "pass": False}
    t = np.array([r["t"] for r in rows])
    late = t >= 0.1 * t[-1]
    ref = reference(vertex, t)
    l_num = np.array([r["length"] for r in rows]) - (0.1 * L0 / ratio if wings == 1 else 0.0)
    l_num = l_num if wings == 1 else l_num / 2
    errs = {"l": l_num / ref["l"] - 1, "w(0)": np.array([r["w_inj"] for r in rows]) / ref["w0"] - 1,
            "p(0)": np.array([r["p_inj"] for r in rows]) / ref["p0"] - 1}
    for k, e in errs.items():
        row[f"err_{k}"] = float(np.max(np.abs(e[late])))
    row["balance"] = max(abs(r["balance_error"]) for r in rows)
    # the kinks the paths kept (a kink overshot is turned back by the local symmetry)
    row["max_kink_deg"] = max((w["max_kink_deg"] for c in (s.get("path_metrics") or {}).values() for w in c.values()),
                              default=0.0)
    row["max_offset_m"] = max((abs(r["y"] - y_line) for r in tips), default=0.0)
    dt = np.array([r["dt"] for r in rows])
    row["max_dt_ratio"] = float(np.max(dt[1:] / dt[:-1])) if len(dt) > 1 else 1.0
    row["outcomes"] = sorted({r["dt_outcome"] for r in rows})
    row["pass"] = bool(row["status"] == "completed" and len(rows) == STEPS + 1
                       and all(row[f"err_{k}"] <= TOLERANCES[k] for k in errs)
                       and row["balance"] <= TOLERANCES["balance"] and row["max_kink_deg"] < TOLERANCES["kink_deg"]
                       and row["outcomes"] == ["critical"])
    return row


def study(matrix=MATRIX) -> Iterator[dict]:
    """Every run of ``matrix`` ((vertex, wings, mesh, l0/h) tuples), one row each."""
    for vertex, wings, mesh, ratio in matrix:
        yield run(vertex, wings, mesh, ratio)
