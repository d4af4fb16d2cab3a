"""The one run loop, its outputs, and restarts.

Every kind of run is the same loop over steps; only the step strategy differs
(``strategies``: load-controlled for static and quasi-static cases, fluid-driven):

1. solve the current geometry (``strategy.solve``): fields, SIFs, propagation ratios;
2. a tip whose K_II changed sign after its last kink overshot the curving path: its
   last segment is turned to where K_II interpolates to 0 and the step is solved again
   (principle of local symmetry, ``advance.local_symmetry``);
3. record the step (tips.csv, pressure.csv, SIFs per radius, ParaView fields);
4. stop if there is a reason (``stop_reason`` in summary.json: step limit, no active
   tip, arrested, past the cavities, failed: ...);
5. advance the tips the strategy says (``advance.advance_tips``: kink direction of
   Eq. (18), cut at cavities, boundaries and holes, at a natural fracture crossed or
   arrested by the extended Renshaw–Pollard criterion with the stresses of this step,
   ``propagation.crossing``, every decision a row of junctions.csv), moved off mesh
   edges), keep what the next step needs, and save the restart state of the next step.

``steps/state_XXXX.json`` (+ ``.npz`` arrays) is everything step XXXX starts from: the
geometry, the strategy's state (the fluid state, the last Δt, the previous solution),
the last kinks and the counters, so a run restarted from any step reproduces the rows
of the uninterrupted run exactly (with the same number of MPI ranks).
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from dolfrac import propagation as prop
from dolfrac.driver.setup import RunError, Setup, Timer
from dolfrac.driver.strategies import Solved, _geometry_from_json, _geometry_json
from dolfrac.propagation import advance as adv
from dolfrac.solver import SolveError

STATE_VERSION = 2
ARRESTED = (" (an arrested tip ends on a natural fracture, a T-junction: the extended Renshaw–Pollard decision "
            "is in junctions.csv)")
NOT_REINITIATED = " (no crack re-initiated on the cavity wall: see reinitiations.csv)"
REINITIATION_SAMPLES = 360  # wall points tried per cavity
REINITIATION_NODES = 8  # Gauss–Chebyshev points along each trial crack
REINITIATION_CLEARANCE = 2.0  # wall points nearer than this many increments to a crack are not tried


class Recorder:
    """The outputs of a run: rows kept in memory (``tip_rows``, ``step_rows``,
    ``junction_rows``: the crossing decisions, ``reinitiation_rows``) and, with an output
    folder, tips.csv, pressure.csv, junctions.csv, reinitiations.csv, steps/sifs_XXXX.csv, steps/contact_XXXX.csv
    (the contact state of every crack facet with contact, ``io.contact_rows``), the probes
    of the set-up (steps/probes_XXXX.csv, ``dolfrac.probes``), the ParaView series and the
    restart states, written by rank 0 of the run's ``comm``."""

    def __init__(self, out_dir: Path | None, setup: Setup, strategy, writer=None, comm=MPI.COMM_WORLD,
                 previous: tuple[list, ...] = ([], [], [], [])):
        self.out, self.setup, self.strategy, self.writer, self.comm = out_dir, setup, strategy, writer, comm
        self.tip_rows, self.step_rows, self.junction_rows, self.reinitiation_rows = (list(p) for p in previous)
        self.last: Solved | None = None

    def step(self, s: Solved, lengths: np.ndarray, corrections: int, timer: Timer) -> None:
        """Record a solved step; ``lengths``: how far (m) each tip advances after it."""
        from dolfrac import io as dio

        st = self.strategy
        geo = self.setup.geometry
        KI = np.array([r["KI"] for r in s.sifs])
        KII = np.array([r["KII"] for r in s.sifs])
        alpha = prop.kink_angle(KI, KII) if len(s.sifs) else np.empty(0)
        Ke = prop.equivalent_sif(KI, KII, alpha) if len(s.sifs) else np.empty(0)
        for t, (tip, r) in enumerate(zip(s.es.tips, s.sifs)):
            row = {"step": s.step, "tip": t, "crack": tip.crack, "end": tip.end, "x": tip.position[0],
                   "y": tip.position[1], "KI": r["KI"], "KII": r["KII"], "T": r["T"], "Ke": Ke[t],
                   "kink_deg": np.degrees(alpha[t]), "sif_spread": r["spread"], **st.tip_columns(s, t)}
            row["state"] = geo.cracks[tip.crack].state[0 if tip.end == 0 else 1]
            row["advance"] = float(lengths[t])
            self.tip_rows.append(row)
        row = st.step_row(s)
        if row is not None:
            self.step_rows.append({**row, "kink_corrections": corrections})
        self.last = s
        if self.out is None:
            return
        t0 = time.perf_counter()
        dio.write_table(self.out / "tips.csv", self.tip_rows, self.comm)
        if self.step_rows:
            dio.write_table(self.out / "pressure.csv", self.step_rows, self.comm)
        dio.write_table(self.out / "steps" / f"sifs_{s.step:04d}.csv",
                        [{"tip": r["tip"], **rad} for r in s.sifs for rad in r["radii"]], self.comm)
        if s.state.contact is not None:
            dio.write_table(self.out / "steps" / f"contact_{s.step:04d}.csv", dio.contact_rows(s.state), self.comm)
        if self.setup.probes:
            from dolfrac import probes

            dio.write_table(self.out / "steps" / f"probes_{s.step:04d}.csv",
                            probes.sample(self.setup.model, s.state, self.setup.probes, s.step), self.comm)
        if self.writer is not None:
            self.writer.write(s.state, s.step, st.time(s))
        timer.add("output", time.perf_counter() - t0)

    def decision(self, d) -> None:
        """Record a crossing decision (``crossing.Decision``) and rewrite junctions.csv."""
        self.junction_rows.append(d.row())
        self._write("junctions.csv", self.junction_rows)

    def reinitiation(self, row: dict) -> None:
        """Record a re-initiation attempt (``_reinitiate``) and rewrite reinitiations.csv."""
        self.reinitiation_rows.append(row)
        self._write("reinitiations.csv", self.reinitiation_rows)

    def _write(self, name: str, rows: list[dict]) -> None:
        if self.out is not None:
            from dolfrac import io as dio

            dio.write_table(self.out / name, rows, self.comm)

    def save_state(self, step: int, kinks: dict, corrections: int) -> None:
        """The restart state of step ``step`` (what it starts from)."""
        if self.out is None:
            return
        data, arrays = self.strategy.snapshot()
        state = {"version": STATE_VERSION, "step": step, "kind": self.strategy.kind, "ranks": self.comm.size,
                 **_geometry_json(self.setup.geometry), "strategy": data,
                 "kinks": [[k, e, kk.alpha, kk.KII, list(kk.start), list(kk.direction), kk.length]
                           for (k, e), kk in kinks.items()], "kink_corrections": corrections}
        if self.comm.rank == 0:
            from dolfrac import io as dio

            path = self.out / "steps" / f"state_{step:04d}.json"
            if arrays:
                with dio.atomic_write(path.with_suffix(".npz"), "wb") as f:
                    np.savez(f, **arrays)
            dio.write_json(path, state, self.comm)


def load_geometry(path: Path, geo) -> dict:
    """Replace the cracks of ``geo`` by those of a saved state (in place); returns the
    state's data."""
    data = json.loads(Path(path).read_text())
    saved = _geometry_from_json(data, geo.cavities)
    geo.cracks[:] = saved.cracks
    geo.penetrated.clear()
    geo.penetrated.update(saved.penetrated)
    return data


def load_state(path: Path, setup: Setup, strategy, comm=MPI.COMM_WORLD) -> tuple[int, dict, int]:
    """Restore a run from ``steps/state_XXXX.json``: the geometry (in place), the
    strategy's state; returns (step, kinks, kink corrections)."""
    data = json.loads(Path(path).read_text())
    if data.get("kind") != strategy.kind:
        raise RunError(f"--restart: {path} is a state of a {data.get('kind')!r} run, not of this "
                       f"{strategy.kind!r} case")
    if data.get("ranks", comm.size) != comm.size:
        raise RunError(f"--restart: {path} was written by a run on {data['ranks']} MPI ranks; restart it on as "
                       f"many (this run has {comm.size})")
    load_geometry(path, setup.geometry)
    setup.initial += [c.points[:2].copy() for c in setup.geometry.cracks[len(setup.initial):]]  # re-initiated
    npz = Path(path).with_suffix(".npz")
    arrays = dict(np.load(npz)) if npz.exists() else {}
    strategy.restore(data["strategy"], arrays, setup)
    kinks = {(int(k), int(e)): adv.Kink(a, kii, np.array(st), np.array(d), ln)
             for k, e, a, kii, st, d, ln in data["kinks"]}
    return int(data["step"]), kinks, int(data["kink_corrections"])


def loop(setup: Setup, strategy, recorder: Recorder, timer: Timer | None = None, start: int = 0,
         kinks: dict | None = None, corrections: int = 0, on_step=None) -> str:
    """Run steps ``start``, ``start + 1``, ... until a stop reason (returned).
    ``on_step(solved, recorder)`` sees every recorded step; a string it returns stops
    the run with that reason."""
    timer = timer or Timer()
    geo, kinks = setup.geometry, dict(kinks or {})
    step = start
    recorder.save_state(step, kinks, corrections)
    while True:
        s = strategy.solve(geo, step)
        if setup.reinitiate and _reinitiate(setup, s, recorder):
            s.destroy()
            s = strategy.solve(geo, step)
        if kinks:
            turned = adv.local_symmetry(geo, s.es.tips, s.sifs, kinks, setup.obstacles, s.es.tip_h)
            if turned:
                s.destroy()
                s = strategy.solve(geo, step)
                corrections += turned
        _timings(timer, s)
        strategy.accept(s)
        lengths = strategy.advances(s)
        recorder.step(s, lengths, corrections, timer)
        reason = _stop(setup, s, step, on_step and (lambda s: on_step(s, recorder))) \
            or strategy.stop_reason(s, lengths)
        if reason is not None:
            return reason
        t0 = time.perf_counter()
        kinks = adv.advance_tips(geo, s.es.tips, s.sifs, lengths, setup.obstacles, s.es.tip_h, bg=setup.model.bg,
                                 cross=_crossing(setup, s, recorder))
        timer.add("advance", time.perf_counter() - t0)
        strategy.carry(s, geo)
        s.destroy()
        step += 1
        recorder.save_state(step, kinks, corrections)


def _crossing(setup: Setup, s: Solved, recorder: Recorder):
    """The crossing decision of the tips of solved step ``s`` (``advance.advance_tips``'s
    ``cross``): extended Renshaw–Pollard with the remote stress of the tip in ``s`` (its T
    and face pressure; ``propagation.crossing.decide``; the φ_f and c_f of the crack it
    meets: an NF's, a propped fracture's HF contact law, none for a fluid-filled HF, which
    always arrests it; the rock's T0), recorded with the stress of ``s`` at the
    intersection.
    A junction more acute than ``MIN_JUNCTION_DEG`` ends the run (RunError saying where).
    Collective: every rank takes the same decision (the stress samples of all ranks)."""
    from dolfrac.models.elastic import cell_stresses, stress_at
    from dolfrac.propagation.crossing import decide
    from dolfrac.xfem.geometry import MIN_JUNCTION_DEG, segment_direction

    model = setup.model
    lam = _load_factor(s)

    def cross(t: int, x: np.ndarray, d: np.ndarray, k: int) -> bool:
        sigma = stress_at(model, s.state, x[None], cell_stresses(model, s.state, gathered=True))[0]
        other = setup.geometry.cracks[k]
        tip, sif = s.es.tips[t], s.sifs[t]
        # a natural fracture's law, a propped fracture's HF contact law; a fluid-filled HF
        # (or frictionless closed faces) has no shear strength: the tip is arrested
        law = model.contact.nf.get(k, model.contact.hf) if other.kind != "HF" else None
        mu, c_f = (float(np.tan(law.phi_f)), law.c_f) if law is not None else (0.0, 0.0)
        dec = decide(s.step, tip, x, d, k, segment_direction(other, x), sigma, sif["T"],
                     model.face_pressure(s.state, tip), lam, mu, c_f, setup.tensile_strength)
        recorder.decision(dec)
        angle = 90.0 - abs(dec.beta_deg - 90.0)
        if angle < MIN_JUNCTION_DEG:
            raise RunError(f"crack[{tip.crack}] (its tip at {tip.position.tolist()}) reaches crack[{k}] (NF) at "
                           f"{x.tolist()} at {angle:.1f}°: junctions more acute than {MIN_JUNCTION_DEG:g}° are not "
                           f"modelled (the decision is in junctions.csv)")
        return dec.decision == "cross"

    return cross


def _load_factor(s: Solved) -> float:
    """The load factor λ of a quasi-static step (1 for a fluid-driven one, or where the
    step had none that is finite)."""
    lam = s.record.get("load_factor", 1.0) if isinstance(s.record, dict) else 1.0
    return float(lam) if np.isfinite(lam) else 1.0


def _reinitiate(setup: Setup, s: Solved, recorder: Recorder) -> bool:
    """``[propagation] reinitiate``: for each crack end that ran into a cavity (since the
    last attempt: not a mouth of the case's cracks nor of a re-initiated one), a new crack
    starts on that cavity's wall where a trial crack would open most in the solved step
    ``s`` (the first one with the crack inside the cavity, so that the stress is that of
    the crack through the cavity, not of its tip next to the wall). Returns whether a crack
    was added (the step is then solved again).

    A trial crack of length L (the increment) along the wall's outward normal n at each of
    ``REINITIATION_SAMPLES`` wall points sees the hoop stress σ_tt = t·λσ·t of ``s``
    (recovered: ``stress_at``) along its line; its K ≈ 1.1215 √(πL) σ̄, σ̄ the mean of σ_tt
    over the Gauss–Chebyshev points x = |cos((2m − 1)π/2M)| L of the line (the edge
    crack's weight 2/√(πL)/√(1 − x²/L²); exact for a uniform stress). Wall points nearer
    than ``REINITIATION_CLEARANCE`` increments to a crack are not tried (the mouth the crack
    entered by, earlier re-initiations). The new crack starts at the largest σ̄ if σ̄
    exceeds the rock's tensile strength T0 (``[material] T0``, default 0: any tension):
    one increment into the rock, its mouth inside the cavity (penetrated), no face load.
    Every attempt is a row of reinitiations.csv (summary.json). Collective."""
    from dolfrac.models.elastic import cell_stresses, stress_at
    from dolfrac.xfem.geometry import Crack

    geo = setup.geometry
    done = {(int(r["crack"]), int(r["end"])) for r in recorder.reinitiation_rows}
    done |= {(int(r["new_crack"]), 0) for r in recorder.reinitiation_rows}
    todo = [key for key in sorted(geo.penetrated) if key not in done and key not in setup.mouths]
    if not todo:
        return False
    model, da, lam = setup.model, setup.increment, _load_factor(s)
    samples = cell_stresses(model, s.state, gathered=True)
    xi = np.abs(np.cos((2 * np.arange(1, REINITIATION_NODES + 1) - 1) * np.pi / (2 * REINITIATION_NODES)))
    added = False
    for k, end in todo:
        j = geo.penetrated[(k, end)]
        cav = geo.cavities[j]
        x, n = cav.boundary(np.linspace(0.0, 2 * np.pi, REINITIATION_SAMPLES, endpoint=False))
        pts = x[:, None, :] + (xi[None, :, None] * da) * n[:, None, :]  # (wall points, nodes, 2)
        sig = lam * stress_at(model, s.state, pts.reshape(-1, 2), samples).reshape(len(x), len(xi), 2, 2)
        tang = np.stack([-n[:, 1], n[:, 0]], axis=1)
        hoop = np.einsum("ni,nmij,nj->nm", tang, sig, tang).mean(axis=1)
        near = np.min([np.abs(c.signed_distance(x)) for c in geo.cracks], axis=0) < REINITIATION_CLEARANCE * da
        hoop[near | np.isnan(hoop)] = -np.inf
        i = int(np.argmax(hoop))
        row = {"step": s.step, "crack": k, "end": end, "cavity": j, "x": float(x[i, 0]), "y": float(x[i, 1]),
               "normal_deg": float(np.degrees(np.arctan2(n[i, 1], n[i, 0]))), "sigma_tt": float(hoop[i]),
               "K_trial": float(1.1215 * np.sqrt(np.pi * da) * hoop[i]), "T0": setup.tensile_strength,
               "new_crack": -1}
        if hoop[i] > setup.tensile_strength:
            inside = min(0.25 * da, 0.5 * min(cav.A, cav.B))
            geo.cracks.append(Crack(np.array([x[i] - inside * n[i], x[i] + da * n[i]]), tip_start=False,
                                    kind="HF", state=["penetrated", "active"]))
            row["new_crack"] = len(geo.cracks) - 1
            geo.penetrated[(row["new_crack"], 0)] = j
            setup.initial.append(geo.cracks[-1].points.copy())
            added = True
        recorder.reinitiation(row)
    return added


def _timings(timer: Timer, s: Solved) -> None:
    timer.add_all(s.es.timings)
    timer.add_all(s.state.problem.timings)
    timer.add_all(s.state.timings)


def _stop(setup: Setup, s: Solved, step: int, on_step) -> str | None:
    """The reasons to stop that do not depend on the strategy."""
    if on_step is not None:
        reason = on_step(s)
        if reason:
            return reason
    geo = setup.geometry
    states = [c.state[e] for c in geo.cracks for e in (0, 1) if c.state[e] not in ("none", "natural", "junction")]
    if states and all(x in ("propped", "waiting") for x in states):
        return None  # a staged run between stages: its strategy ends it once the last has closed
    if not any(x == "active" for x in states):
        if not states:
            return "static solve" if setup.max_steps == 0 else "no crack tip"
        counts = {x: states.count(x) for x in sorted(set(states))}
        return "no active tip: " + ", ".join(f"{n} {x}" for x, n in counts.items()) + \
            (ARRESTED if "arrested" in counts else "") + \
            (NOT_REINITIATED if setup.reinitiate and "penetrated" in counts else "")
    if step >= setup.max_steps:
        return "static solve" if setup.max_steps == 0 else f"step limit ({setup.max_steps})"
    return None


def previous_rows(out_dir: Path, step: int) -> tuple[list[dict], ...]:
    """The tips.csv, pressure.csv, junctions.csv and reinitiations.csv rows of steps <
    ``step`` (a restart recomputes ``step``)."""
    out = []
    for name in ("tips.csv", "pressure.csv", "junctions.csv", "reinitiations.csv"):
        path = out_dir / name
        rows = []
        if path.exists():
            with open(path) as f:
                rows = [r for r in csv.DictReader(f) if int(r["step"]) < step]
        out.append(rows)
    return tuple(out)


def failure(exc: SolveError, recorder: Recorder, out_dir) -> str:
    """The stop reason of a failed step, with where and what is kept."""
    last = recorder.last
    # the step after the last solved one (of this run, or of the run restarted from)
    done = [last.step] if last is not None else [int(r["step"]) for r in recorder.tip_rows[-1:]]
    where = f"step {done[0] + 1}" if done else "step 0"
    when = recorder.strategy.position()
    return (f"failed: {where}{f' ({when})' if when else ''}: {exc}; residual norms {exc.history[-5:]}; results of "
            f"the completed steps are in {out_dir} (tips.csv, pressure.csv, summary.json, steps/state_XXXX.json)")
