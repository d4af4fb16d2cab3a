"""Runs of validated cases: ``run_case(case, out_dir)``.

- ``setup``: case → mesh, model, geometry, obstacles (and the hydraulic model);
- ``strategies``: what a step solves and which tips advance (load-controlled,
  fluid-driven);
- ``loop``: the one run loop, its outputs and the restart states.

``run_case`` writes into the output folder ``summary.json`` (with ``stop_reason``),
``case.json``, ``tips.csv``, ``pressure.csv`` (fluid-driven), ``steps/`` (SIFs per
domain radius and the restart state of every step), ParaView fields and figures.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from dolfrac import metrics
from dolfrac.driver import loop as lp
from dolfrac.driver.setup import RunError, Setup, Timer, build, hydraulic_model
from dolfrac.driver.strategies import FluidDriven, LoadControlled, Stage
from dolfrac.solver import SolveError

__all__ = ["FluidDriven", "LoadControlled", "RunError", "Setup", "build", "run", "run_case"]


def strategy_for(case, setup: Setup):
    """The step strategy of a case (and its summary fields)."""
    if case.kind != "hydraulic":
        return LoadControlled(setup.model, setup.increment), {}
    from dolfrac.models import hydraulic

    hm = hydraulic_model(case, setup)
    fs = None
    try:
        if case.propagation.start == "moving":
            fs = hydraulic.moving_start(hm, setup.geometry, setup.obstacles, setup.increment)
    except ValueError as exc:
        raise RunError(str(exc)) from exc
    fields = {"control": hm.control, "tip_asymptote": hm.tip.kind,
              "K_m": hydraulic.Km(hm, setup.geometry),
              "K_m_convention": "K'(E'³μ'Q)^(-1/4) with Q the total rate of a two-wing fracture: "
                                "2 Q_inj / (number of growing wings of the injected crack)",
              "injections": [{"name": i.name, "point": list(i.point), "crack": i.crack,
                              "schedule": {"times": list(i.schedule.times), "rates": list(i.schedule.rates)}}
                             for i in hm.injections],
              "t_start": fs.t if fs else 0.0}
    stages = tuple(Stage(name, inj.crack, t0, t1) for (_, name, *_), inj, (t0, t1)
                   in zip(case.injections(), hm.injections, case.stage_times())) if case.stage else ()
    if stages:
        fields["stages"] = [{"name": st.name, "crack": st.crack, "t_start": st.t_start, "t_end": st.t_end}
                            for st in stages]
    st = FluidDriven(hm, setup.increment, fs or hydraulic.initial_state(hm, setup.geometry),
                     dt0=0.1 * fs.t if fs else 1.0, stop_past_cavities=case.propagation.stop_past_cavities,
                     stages=stages)
    return st, fields


def run(setup: Setup, strategy, out_dir: Path | None = None, on_step=None) -> tuple[str, lp.Recorder]:
    """Run a set-up built in code (no case file) with ``strategy``; with ``out_dir`` the
    tables and restart states are written there. Returns (stop reason, recorder: the
    rows of every step in ``tip_rows`` and ``step_rows``). ``on_step(solved, recorder)``
    sees every step (a string it returns stops the run with that reason)."""
    comm = setup.model.md.mesh.comm
    if out_dir is not None and comm.rank == 0:
        (Path(out_dir) / "steps").mkdir(parents=True, exist_ok=True)
    rec = lp.Recorder(Path(out_dir) if out_dir is not None else None, setup, strategy, comm=comm)
    return lp.loop(setup, strategy, rec, on_step=on_step), rec


def run_case(case, out_dir: Path, restart: Path | None = None, progress: bool = True, md=None,
             comm=MPI.COMM_WORLD) -> dict:
    """Run a validated case on the ranks of ``comm``; write everything into ``out_dir``;
    return the summary. A failed step ends the run with ``status = "failed"`` and its
    ``stop_reason`` (what is on disk is kept) and raises ``RunError``. ``md``: a mesh
    built in code on ``comm`` (``meshing.MeshData``, e.g. ``meshing.tensor_mesh``)
    instead of the case's generator."""
    from dolfrac import io as dio

    out_dir = Path(out_dir)
    timer = Timer()
    t_start = time.perf_counter()
    setup = build(case, comm, timer, md)
    strategy, fields = strategy_for(case, setup)
    if comm.rank == 0:
        (out_dir / "steps").mkdir(parents=True, exist_ok=True)
        dio.write_json(out_dir / "case.json", case.model_dump(mode="json"), comm)
    comm.barrier()
    if restart:
        from dolfrac.case import CaseError, read_state, validate_state

        try:
            validate_state(case, read_state(restart))
        except CaseError as exc:
            raise RunError(str(exc)) from exc
    start, kinks, corrections = (lp.load_state(restart, setup, strategy, comm) if restart else (0, {}, 0))
    # a restart writes its own ParaView series (the first one may hold later steps)
    writer = dio.FieldWriter(out_dir, setup.model, name=f"fields_restart_{start:04d}" if restart else "fields") \
        if case.output.xdmf else None
    rec = lp.Recorder(out_dir, setup, strategy, writer, comm, lp.previous_rows(out_dir, start) if restart else ([], [], [], []))
    summary = {"case": case.name, "kind": case.kind, "status": "running", "steps": start,
               "cells": setup.model.md.mesh.topology.index_map(2).size_global,
               "restart_from": start if restart else None, **fields}
    failed = None
    try:
        with _progress(progress and comm.rank == 0, setup.max_steps - start) as bar:
            try:
                summary["stop_reason"] = lp.loop(setup, strategy, rec, timer, start, kinks, corrections,
                                                 on_step=lambda s, r: bar.step(s.step))
                summary["status"] = "completed"
            except SolveError as exc:
                failed = exc
                summary.update(status="failed", stop_reason=lp.failure(exc, rec, out_dir),
                               residual_history=exc.history)
            except RunError as exc:  # a step the model refuses (e.g. a too acute HF–NF junction)
                summary.update(status="failed", stop_reason=str(exc))
                raise
            bar.stop(summary.get("stop_reason", ""))
    finally:
        if writer is not None:
            writer.close()
        _summarise(summary, setup, strategy, rec, timer, t_start)
        if rec.last is not None and summary["status"] == "completed":
            summary["field_range"] = _field_range(setup, rec, case)
        if comm.rank == 0:
            dio.write_json(out_dir / "summary.json", summary, comm)
    if failed is not None:
        raise RunError(summary["stop_reason"]) from failed
    _figures(setup, rec, out_dir, case)
    return summary


def _summarise(summary: dict, setup: Setup, strategy, rec: lp.Recorder, timer: Timer, t_start: float) -> None:
    geo = setup.geometry
    last = rec.last
    if last is not None:
        summary["steps"] = last.step
        summary.update(strategy.summary(last))
        summary["last_sifs"] = [{k: v for k, v in s.items() if k != "radii"} for s in last.sifs]
        nodes = last.es.enriched_nodes()
        summary["enriched_nodes"] = {k: int(last.es.comm.allreduce(len(v))) for k, v in nodes.items()}
    summary["tips"] = [{"crack": k, "end": e, "position": (c.points[0] if e == 0 else c.points[-1]).tolist(),
                        "state": c.state[e]} for k, c in enumerate(geo.cracks) for e in (0, 1)
                       if c.state[e] != "none"]
    if setup.reinitiate:
        summary["reinitiations"] = rec.reinitiation_rows
    summary["junctions"] = {"decisions": rec.junction_rows,
                            "final": [{"kind": j.kind, "main": j.main, "branch": j.branch, "point": list(j.point)}
                                      for j in geo.junctions()]}
    summary["path_metrics"] = {f"crack {k}": metrics.crack_metrics(c.points, setup.initial[k], geo.cavities)
                               for k, c in enumerate(geo.cracks)}
    if rec.step_rows:
        summary["pressure_drop"] = metrics.pressure_drop(rec.step_rows, rec.tip_rows, geo.cavities)
    if rec.step_rows:
        rows = rec.step_rows
        summary["max_volume_balance_error"] = max(abs(float(r["balance_error"])) for r in rows)
        summary["kink_corrections"] = int(rows[-1]["kink_corrections"])
        summary["held_steps"] = sum(1 for r in rows if r["dt_outcome"] == "capped")
    advanced: dict[str, int] = {}
    for r in rec.tip_rows:
        key = f"crack {r['crack']} end {r['end']}"
        advanced[key] = advanced.get(key, 0) + int(float(r["advance"] or 0) > 0)
    summary["steps_advanced"] = advanced
    summary["wall_time_s"] = {**{k: round(v, 4) for k, v in timer.phases.items()},
                              **{k: round(v, 4) for k, v in strategy.timings.items()},
                              "total": round(time.perf_counter() - t_start, 4)}


class _progress:
    """A rich progress bar over the steps (no-op when disabled): ``step(n)`` after each
    step; ``stop(reason)`` shows why the run stopped as the bar's last description
    (the stop reason of summary.json, cut to ``REASON_WIDTH`` characters)."""

    REASON_WIDTH = 100

    def __init__(self, enabled: bool, total: int):
        self.enabled, self.total = enabled and total > 0, total

    def __enter__(self):
        if self.enabled:
            from rich.progress import Progress

            self.p = Progress(transient=False)
            self.p.start()
            self.task = self.p.add_task("propagation steps", total=self.total + 1)
        return self

    def step(self, n: int) -> None:
        if self.enabled:
            self.p.update(self.task, advance=1, description=f"step {n}")

    def stop(self, reason: str) -> None:
        if self.enabled and reason:
            text = reason if len(reason) <= self.REASON_WIDTH else reason[: self.REASON_WIDTH - 1] + "…"
            self.p.update(self.task, description=f"stopped: {text}")

    def __exit__(self, *exc):
        if self.enabled:
            self.p.stop()
        return False


def _field(case) -> str:
    """The field of field.png and of ``field_range`` (``[output] field``)."""
    return case.output.field or ("syy" if case.kind in ("hydraulic", "static") else "uy")


def _field_range(setup: Setup, rec: lp.Recorder, case) -> dict:
    """summary.json's ``field_range``: the min and max of the output field at the last
    step inside ``[output] view``."""
    from dolfrac import plot

    hydraulic = case.kind == "hydraulic"
    lo, hi = plot.field_range(setup.model, rec.last.state, _field(case), case.output.view, hydraulic)
    view = case.output.view
    return {"field": _field(case), "min": lo, "max": hi, "view": list(view) if view is not None else None,
            "units": "mm" if _field(case) in ("ux", "uy") else "MPa",
            "sense": "compression positive" if hydraulic else "tension positive"}


def _value(v) -> float:
    """A number of a step row (in memory, or read back from pressure.csv on a restart:
    an empty cell, e.g. the pressure of a stage not pumping, is NaN)."""
    return np.nan if v is None or v == "" else float(v)


def _figures(setup: Setup, rec: lp.Recorder, out_dir: Path, case) -> None:
    from dolfrac import plot

    if not case.output.figure or rec.last is None:
        return
    comm = rec.comm
    last = rec.last
    hydraulic = case.kind == "hydraulic"
    plot.plot_state(setup.model, last.state, out_dir / "field.png", field=_field(case),
                    compression_positive=hydraulic, title=f"{case.name}: last step", view=case.output.view)
    if case.kind != "static":
        paths = {f"crack {k}": c.points for k, c in enumerate(setup.geometry.cracks)}
        plot.plot_paths(out_dir / "path.png", paths, setup.geometry.cavities, bounds=setup.obstacles.bounds,
                        title=f"{case.name}: crack path", holes=setup.model.md.holes, comm=comm)
    if hydraulic and comm.rank == 0 and rec.step_rows:
        rows = rec.step_rows
        names = [i.name for i in rec.strategy.hm.injections]
        plot.plot_series(out_dir / "pressure.png", [float(r["t"]) for r in rows],
                         {f"p at {n} (MPa)": [_value(r.get(f"p_{n}")) / 1e6 for r in rows] for n in names},
                         "time (s)", "pressure (MPa)", title=f"{case.name}: injection pressure", comm=comm)
