"""The run loop: a validated case → model → (propagation steps) → outputs.

One loop serves every kind of case. A static case is a propagation run with no step.
A propagation step (quasi-static, load controlled) is:

1. solve the enriched elasticity problem on the current level sets;
2. K_I, K_II at every singular tip (interaction integral), K_e and the kink angle α
   (Eqs. (17)–(18));
3. the load factor λ = K_IC / max K_e (the problem is linear: every K scales with λ);
   each active tip with λ·K_e ≥ (1 − tol)·K_IC advances by the fixed increment in
   the direction α; a tip that meets a cavity is cut at the boundary and penetrates
   (Eq. (9) enrichment), a tip that meets the outer boundary or a meshed hole stops;
4. the crack polylines, hence the level sets, are updated; the next step rebuilds the
   enriched space on them.

Every step appends to ``tips.csv`` and saves the geometry (``state_XXXX.json``), so a
run restarted from step k reproduces steps k+1, ... exactly. ``summary.json`` holds the
case, status, steps, each tip's final position and state, and the wall time per phase.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mpi4py import MPI

from dolfrac import analytic, meshing, xfem
from dolfrac import propagation as prop
from dolfrac.forms.elasticity import Loads, Material
from dolfrac.models.elastic import Constraint, ElasticModel
from dolfrac.propagation import advance as adv
from dolfrac.solver import SolveError
from dolfrac.xfem.geometry import Cavity, Crack

BOUNDARY_NAMES = ("left", "right", "bottom", "top")
ADVANCE_TOL = 1e-2  # tips within 1 % of the critical K_e advance together


class RunError(RuntimeError):
    """A run that could not finish; the message says where, why, and what is on disk."""


@dataclass
class Setup:
    """Everything a run needs, built from a case."""

    model: ElasticModel
    geometry: xfem.Geometry
    obstacles: adv.Obstacles
    increment: float = 0.0
    max_steps: int = 0


@dataclass
class Timer:
    """Accumulated wall time per phase (s)."""

    phases: dict[str, float] = field(default_factory=dict)

    def add(self, name: str, dt: float) -> None:
        self.phases[name] = self.phases.get(name, 0.0) + dt


def _inside(p, bounds, holes, tol=1e-12) -> bool:
    x0, y0, x1, y1 = bounds
    if not (x0 + tol < p[0] < x1 - tol and y0 + tol < p[1] < y1 - tol):
        return False
    return all(np.hypot(p[0] - c[0], p[1] - c[1]) > r + tol for c, r in holes)


def build(case, comm=MPI.COMM_WORLD, timer: Timer | None = None) -> Setup:
    """Mesh, material, loads, constraints, cracks and cavities of a validated case."""
    nf = [i for i, c in enumerate(case.crack) if c.kind == "NF"]
    if nf:
        raise RunError(f"crack[{nf[0]}].kind = 'NF': natural fractures do not run from case files yet (their "
                       "frictional contact is dolfrac.forms.contact, verified by `dolfrac verify friction stick`; "
                       "the driver's load stepping and HF-NF coupling are later work)")
    t0 = time.perf_counter()
    md = meshing.build(case.mesh.generator, comm=comm, **dict(case.mesh.params))
    if timer:
        timer.add("meshing", time.perf_counter() - t0)
    ids = md.boundary_ids
    m = case.material
    mat = Material(m.E, m.nu, m.K_IC, m.plane)
    s = case.insitu
    sxx, syy = (s.sigma_H, s.sigma_h) if s.sigma_H_direction == "x" else (s.sigma_h, s.sigma_H)
    pressures = {c.pressure for c in case.crack if c.kind == "HF"}
    if len(pressures) > 1:
        raise RunError("crack[*].pressure: all HF cracks of a static case must carry the same pressure "
                       f"(got {sorted(pressures)})")
    loads = Loads(insitu=-np.diag([sxx, syy]) if (sxx or syy) else None,
                  insitu_boundaries=tuple(ids[b] for b in BOUNDARY_NAMES if b in ids),
                  tractions={ids[t.boundary]: tuple(t.value) for t in case.traction},
                  face_pressure=pressures.pop() if pressures else 0.0)
    comps = {"fixed": (0, 1), "roller_x": (0,), "roller_y": (1,), "point_fixed": (0, 1),
             "point_roller_x": (0,), "point_roller_y": (1,)}
    cons = [Constraint(comps[b.type], boundary=ids[b.boundary] if b.boundary else None,
                       point=tuple(b.point) if b.point else None) for b in case.bc]
    opts = dict(case.solver.petsc_options)
    model = ElasticModel(md, mat, loads, cons, petsc_options=opts, prefix=case.solver.prefix)
    cracks = []
    for c in case.crack:
        pts = np.asarray(c.points, float)
        cracks.append(Crack(pts, tip_start=_inside(pts[0], md.bounds, md.holes),
                            tip_end=_inside(pts[-1], md.bounds, md.holes), kind=c.kind))
        for e, flag in ((0, cracks[-1].tip_start), (1, cracks[-1].tip_end)):
            cracks[-1].state[e] = "active" if flag else "none"
    cavities = [Cavity(np.asarray(c.center, float), *c.axes, np.radians(c.angle_deg)) for c in case.cavity]
    obstacles = adv.Obstacles(md.bounds, list(md.holes), cavities)
    p = case.propagation
    return Setup(model, xfem.Geometry(cracks, cavities), obstacles,
                 p.increment if p else 0.0, p.max_steps if p else 0)


# -- geometry state (restart) ---------------------------------------------------------

def save_geometry(path: Path, geo: xfem.Geometry, step: int, comm) -> None:
    if comm.rank == 0:
        data = {"step": step,
                "cracks": [{"points": c.points.tolist(), "tip_start": c.tip_start, "tip_end": c.tip_end,
                            "kind": c.kind, "state": list(c.state)} for c in geo.cracks],
                "penetrated": [[k, e, j] for (k, e), j in sorted(geo.penetrated.items())]}
        path.write_text(json.dumps(data))


def load_geometry(path: Path, geo: xfem.Geometry) -> int:
    """Replace the cracks of ``geo`` by those saved in ``path``; returns the step."""
    data = json.loads(Path(path).read_text())
    geo.cracks[:] = [Crack(np.array(c["points"]), c["tip_start"], c["tip_end"], c["kind"], list(c["state"]))
                     for c in data["cracks"]]
    geo.penetrated.clear()
    geo.penetrated.update({(k, e): j for k, e, j in data["penetrated"]})
    return int(data["step"])


# -- the loop -----------------------------------------------------------------------------

def _end_index(end: int) -> int:
    return 0 if end == 0 else 1


def _nudge(model: ElasticModel, p: np.ndarray, d: np.ndarray, h: float) -> np.ndarray:
    """Move a new tip slightly along its direction if it lies within 1e-3·h of a
    background edge or node (robust tip cells; the shift is at most 5e-3·h)."""
    bg = model.bg
    cx = bg.cells_x()
    near = np.nonzero(np.linalg.norm(cx.mean(axis=1) - p, axis=1) < 2 * h)[0]
    comm = bg.mesh.comm
    for k in range(6):
        q = p + k * 1e-3 * h * d
        from dolfrac.xfem.cut import barycentric

        lam = barycentric(cx[near], np.broadcast_to(q, (len(near), 1, 2)).copy())[:, 0] if len(near) else np.ones((0, 3))
        inside = np.all(lam >= -1e-12, axis=1)
        margin = lam[inside].min(axis=1).max() if inside.any() else -1.0
        margin = comm.allreduce(margin, op=MPI.MAX)
        if margin > 1e-3 or margin < 0:
            return q
    return q


def run_case(case, out_dir: Path, restart: Path | None = None, progress: bool = True) -> dict:
    """Run a validated case; write everything into ``out_dir``; return the summary."""
    from dolfrac import io as dio

    comm = MPI.COMM_WORLD
    out_dir = Path(out_dir)
    if case.kind == "hydraulic":
        return run_hydraulic(case, out_dir, restart, progress)
    timer = Timer()
    t_start = time.perf_counter()
    setup = build(case, comm, timer)
    model, geo = setup.model, setup.geometry
    if comm.rank == 0:
        (out_dir / "steps").mkdir(parents=True, exist_ok=True)
        dio.write_json(out_dir / "case.json", case.model_dump(mode="json"))
    comm.barrier()
    start = load_geometry(restart, geo) if restart else 0
    # a restart writes its own ParaView series (the first one may hold later steps)
    writer = dio.FieldWriter(out_dir, model, name=f"fields_restart_{start:04d}" if restart else "fields") \
        if case.output.xdmf else _NoWriter()
    summary = {"case": case.name, "kind": case.kind, "status": "running", "steps": start,
               "cells": setup.model.md.mesh.topology.index_map(2).size_global,
               "restart_from": start if restart else None,
               "tip_rows": _previous_rows(out_dir / "tips.csv", start) if restart else []}
    steps = setup.max_steps if case.kind == "propagation" else 0
    last = None
    try:
        with _progress(progress and comm.rank == 0, steps - start) as bar:
            step = start
            while True:  # the last step solves the final geometry and does not advance
                more = step < steps and any(c.state[e] == "active" for c in geo.cracks for e in (0, 1))
                last = _step(setup, step, out_dir, writer, timer, summary, advance=more)
                bar(step)
                if not more:
                    break
                step += 1
        summary["status"] = "completed"
    except SolveError as exc:
        summary.update(status="failed", error=str(exc), residual_history=exc.history)
        raise RunError(f"step {summary['steps']}: {exc}; residual norms {exc.history}; "
                       f"results so far are in {out_dir}") from exc
    finally:
        writer.close()
        summary.pop("tip_rows")
        summary["tips"] = [{"crack": k, "end": e, "position": (c.points[0] if e == 0 else c.points[-1]).tolist(),
                            "state": c.state[e]} for k, c in enumerate(geo.cracks) for e in (0, 1)
                           if c.state[e] != "none"]
        summary["wall_time_s"] = {**{k: round(v, 4) for k, v in timer.phases.items()},
                                  "total": round(time.perf_counter() - t_start, 4)}
        if comm.rank == 0:
            dio.write_json(out_dir / "summary.json", summary)
    if last is not None:
        _figures(setup, last, out_dir, case)
    return summary


def _step(setup: Setup, step: int, out_dir: Path, writer, timer: Timer, summary: dict, advance: bool):
    """Solve, SIFs, outputs and (if ``advance``) the tip advance of one step."""
    from dolfrac import io as dio

    model, geo = setup.model, setup.geometry
    comm = model.bg.mesh.comm
    state = model.solve(geo)
    for k, v in state.timings.items():
        timer.add(k, v)
    for k, v in state.es.timings.items():
        timer.add(k, v)
    for k, v in state.problem.timings.items():
        timer.add(k, v)
    t0 = time.perf_counter()
    sifs = model.sifs(state)
    timer.add("SIF", time.perf_counter() - t0)
    KI = np.array([s["KI"] for s in sifs])
    KII = np.array([s["KII"] for s in sifs])
    alpha = prop.kink_angle(KI, KII) if len(sifs) else np.empty(0)
    Ke = prop.equivalent_sif(KI, KII, alpha) if len(sifs) else np.empty(0)
    tips = state.es.tips
    active = np.array([geo.cracks[t.crack].state[_end_index(t.end)] == "active" for t in tips], dtype=bool)
    lam = prop.critical_load_factor(Ke[active], model.material.K_IC) if active.any() else np.inf
    rows = []
    for t, (tip, s) in enumerate(zip(tips, sifs)):
        rows.append({"step": step, "tip": t, "crack": tip.crack, "end": tip.end, "x": tip.position[0],
                     "y": tip.position[1], "KI": s["KI"], "KII": s["KII"], "Ke": Ke[t],
                     "kink_deg": np.degrees(alpha[t]), "load_factor": lam, "sif_spread": s["spread"],
                     "state": geo.cracks[tip.crack].state[_end_index(tip.end)]})
    t0 = time.perf_counter()
    writer.write(state, step, float(step))
    summary["tip_rows"] += rows
    dio.write_table(out_dir / "tips.csv", summary["tip_rows"])
    dio.write_table(out_dir / "steps" / f"sifs_{step:04d}.csv",
                    [{"tip": s["tip"], **{k: v for k, v in r.items()}} for s in sifs for r in s["radii"]])
    save_geometry(out_dir / "steps" / f"state_{step:04d}.json", geo, step, comm)
    timer.add("output", time.perf_counter() - t0)
    if advance and active.any():
        t0 = time.perf_counter()
        crit = active & (lam * Ke >= (1 - ADVANCE_TOL) * model.material.K_IC)
        for t in np.nonzero(crit)[0]:
            tip = tips[t]
            h = state.es.tip_h[t]
            q, event, j = adv.advance(tip.position, tip.direction, float(alpha[t]), setup.increment,
                                       setup.obstacles, overshoot=0.1 * h)
            if event == "active":
                q = _nudge(model, q, adv.kinked_direction(tip.direction, float(alpha[t])), h)
            adv.grow(geo, tip, q, event, j)
        timer.add("advance", time.perf_counter() - t0)
        summary["steps"] = step + 1
    summary["last_sifs"] = [{k: v for k, v in s.items() if k != "radii"} for s in sifs]
    nodes = state.es.enriched_nodes()
    summary["enriched_nodes"] = {k: int(comm.allreduce(len(v))) for k, v in nodes.items()}
    summary["load_factor"] = lam if np.isfinite(lam) else None
    state.problem.destroy()
    return state


def _previous_rows(path: Path, step: int) -> list[dict]:
    """The ``tips.csv`` rows of steps < ``step`` (a restart recomputes ``step``)."""
    import csv

    if not path.exists():
        return []
    with open(path) as f:
        return [r for r in csv.DictReader(f) if int(r["step"]) < step]


class _NoWriter:
    """Stands in for ``io.FieldWriter`` when ``[output] xdmf = false``."""

    def write(self, *args):
        return []

    def close(self):
        pass


class _progress:
    """A rich progress bar over the steps (no-op when disabled)."""

    def __init__(self, enabled: bool, total: int):
        self.enabled, self.total = enabled and total > 0, total

    def __enter__(self):
        if not self.enabled:
            return lambda step: None
        from rich.progress import Progress

        self.p = Progress(transient=False)
        self.p.start()
        task = self.p.add_task("propagation steps", total=self.total + 1)
        return lambda step: self.p.update(task, advance=1, description=f"step {step}")

    def __exit__(self, *exc):
        if self.enabled:
            self.p.stop()
        return False


def _figures(setup: Setup, state, out_dir: Path, case) -> None:
    from dolfrac import plot

    if not case.output.figure:
        return
    plot.plot_state(setup.model, state, out_dir / "field.png", field="uy" if case.kind == "propagation" else "syy",
                    title=f"{case.name}: last step")
    if case.kind == "propagation":
        paths = {f"crack {k}": c.points for k, c in enumerate(setup.geometry.cracks)}
        plot.plot_paths(out_dir / "path.png", paths, setup.geometry.cavities, bounds=setup.obstacles.bounds,
                        title=f"{case.name}: crack path")


# -- fluid-driven runs ------------------------------------------------------------------

def _Km(case, setup: Setup) -> float:
    """The dimensionless toughness K_m = K'(E'³μ'Q_inj)^(−¼) of the case."""
    mat = setup.model.material
    return float(analytic.kgd_Km(mat.E, mat.nu, mat.K_IC, case.fluid.mu, case.fluid.Q_inj))


def _hydraulic_model(case, setup: Setup):
    """The HF fed at ``case.injection_point()``; errors name the case field."""
    from dolfrac.models.hydraulic import Fluid, HydraulicModel
    from dolfrac.propagation.asymptote import TipCondition

    p = case.propagation
    inj = np.asarray(case.injection_point(), float)
    geo = setup.geometry
    on = [k for k, c in enumerate(geo.cracks) if c.kind == "HF" and abs(c.signed_distance(inj[None])[0]) < 1e-9]
    if not on:
        raise RunError(f"fluid.injection_point: {inj.tolist()} is not on an HF crack (give a point of a "
                       "[[crack]] polyline)")
    f = case.fluid
    kind = p.tip_asymptote
    if kind == "auto":
        kind = "lefm" if _Km(case, setup) >= 4 else "universal"
    return HydraulicModel(setup.model, Fluid(f.mu, f.Q_inj, f.C_L), on[0], inj, dt_tol=p.dt_tol,
                          tip=TipCondition(kind, p.tip_distance), control=p.control)


def run_hydraulic(case, out_dir: Path, restart=None, progress: bool = True) -> dict:
    """A fluid-driven run: ``hydraulic.propagate`` with the outputs of every step:
    ``tips.csv`` (tips, SIFs), ``pressure.csv`` (time, injection pressure, injected,
    stored and leaked volume), ParaView fields, and ``summary.json`` (with the largest
    volume-balance error, Newton and Δt-search counts)."""
    from dolfrac import io as dio
    from dolfrac.models import hydraulic

    comm = MPI.COMM_WORLD
    if restart is not None:
        raise RunError("--restart: fluid-driven runs cannot be restarted yet (the fluid state is not saved)")
    timer = Timer()
    t_start = time.perf_counter()
    setup = build(case, comm, timer)
    hm = _hydraulic_model(case, setup)
    if comm.rank == 0:
        (out_dir / "steps").mkdir(parents=True, exist_ok=True)
        dio.write_json(out_dir / "case.json", case.model_dump(mode="json"))
    writer = dio.FieldWriter(out_dir, setup.model) if case.output.xdmf else _NoWriter()
    summary = {"case": case.name, "kind": case.kind, "status": "running", "steps": 0, "control": hm.control,
               "tip_asymptote": hm.tip.kind,
               "K_m": _Km(case, setup),
               "cells": setup.model.md.mesh.topology.index_map(2).size_global,
               "injection_point": hm.injection.tolist()}
    tips_rows, p_rows = [], []
    where = {"step": 0, "t": 0.0}
    last = {}

    def on_step(step, rec, row):
        where.update(step=step, t=row["t"])
        for t, s in enumerate(rec["sifs"]):
            tip = rec["es"].tips[t]
            tips_rows.append({"step": step, "t": row["t"], "tip": t, "end": tip.end, "x": tip.position[0],
                              "y": tip.position[1], "KI": s["KI"], "KII": s["KII"],
                              "Ke": float(prop.equivalent_sif(s["KI"], s["KII"])),
                              "kink_deg": float(np.degrees(prop.kink_angle(s["KI"], s["KII"])))})
        p_rows.append({k: row[k] for k in ("step", "t", "dt", "p_inj", "w_inj", "injected", "stored", "leaked",
                                           "balance_error", "tip_ratio", "dt_trials", "newton",
                                           "kink_corrections")})
        dio.write_table(out_dir / "tips.csv", tips_rows)
        dio.write_table(out_dir / "pressure.csv", p_rows)
        writer.write(rec["state"], step, row["t"])
        save_geometry(out_dir / "steps" / f"state_{step:04d}.json", setup.geometry, step, comm)
        summary["steps"] = step
        timer.add("dt search", rec["search_time"])
        for k, v in {**rec["es"].timings, **rec["state"].problem.timings, **rec["state"].timings}.items():
            timer.add(k, v)
        last["state"] = rec["state"]
        geo = setup.geometry
        on = [t for t in rec["es"].tips if geo.cracks[t.crack].state[0 if t.end == 0 else 1] == "active"]
        if case.propagation.stop_past_cavities and geo.cavities and all(
                adv.past_cavities(t, geo.cavities) for t in on):
            summary["stopped"] = "every active tip is past the cavities"
            return True
        return False

    try:
        fs = None
        if case.propagation.start == "moving":
            fs = hydraulic.moving_start(hm, setup.geometry, setup.obstacles, setup.increment)
            summary["t_start"] = fs.t
        hydraulic.propagate(hm, setup.geometry, setup.obstacles, setup.increment, setup.max_steps, on_step=on_step,
                            fs=fs, dt0=0.1 * fs.t if fs else 1.0)
        summary["status"] = "completed"
    except SolveError as exc:
        summary.update(status="failed", error=str(exc), residual_history=exc.history)
        raise RunError(f"step {where['step'] + (1 if p_rows else 0)} (t = {where['t']:.6g} s): {exc}; "
                       f"residual norms {exc.history}; results of the {len(p_rows)} completed steps are in "
                       f"{out_dir} (tips.csv, pressure.csv, summary.json)") from exc
    finally:
        writer.close()
        geo = setup.geometry
        summary["tips"] = [{"crack": k, "end": e, "position": (c.points[0] if e == 0 else c.points[-1]).tolist(),
                            "state": c.state[e]} for k, c in enumerate(geo.cracks) for e in (0, 1)
                           if c.state[e] != "none"]
        if p_rows:
            summary["max_volume_balance_error"] = max(abs(r["balance_error"]) for r in p_rows)
            summary["newton_iterations"] = int(sum(r["newton"] for r in p_rows))
            summary["dt_search_solves"] = int(sum(r["dt_trials"] for r in p_rows))
            summary["kink_corrections"] = int(p_rows[-1]["kink_corrections"])
            summary["time_s"] = p_rows[-1]["t"]
        summary["wall_time_s"] = {**{k: round(v, 4) for k, v in timer.phases.items()},
                                  "total": round(time.perf_counter() - t_start, 4)}
        if comm.rank == 0:
            dio.write_json(out_dir / "summary.json", summary)
    if comm.rank == 0 and p_rows and case.output.figure:
        from dolfrac import plot

        t = [r["t"] for r in p_rows]
        plot.plot_series(out_dir / "pressure.png", t, {"injection pressure (MPa)": [r["p_inj"] / 1e6 for r in p_rows]},
                         "time (s)", "pressure (MPa)", title=f"{case.name}: injection pressure")
    if p_rows and case.output.figure:
        from dolfrac import plot

        plot.plot_state(setup.model, last["state"], out_dir / "field.png", field="syy", compression_positive=True,
                        title=f"{case.name}, t = {p_rows[-1]['t']:.3g} s")
    return summary
