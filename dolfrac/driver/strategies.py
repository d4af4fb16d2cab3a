"""The step strategies of the run loop: what a step solves, which tips then advance,
and what carries over to the next step. The loop itself (``loop``) is the same for
every kind of run.

- ``LoadControlled``: static solves and quasi-static growth under fixed loads. The
  problem is linear, so every K scales with the load: the load factor
  λ = K_IC / max K_e brings the critical tip to K_e = K_IC, and the tips with
  λK_e within 1 % of K_IC advance by the increment.
- ``FluidDriven``: the coupled elasticity–lubrication step of the hydraulic fractures
  at the Δt of the time control (``models.hydraulic``); tips advance by the control's
  rule; the fluid state (time, volumes, apertures, leak-off history) carries over.
  Stages: the fracture of a stage whose pumping has ended is propped before the next
  solve (``HydraulicModel.prop``); once every stage is propped, one last solve closes
  the faces on their packs (``HydraulicModel.closure``) and the run ends.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from petsc4py import PETSc

from dolfrac import propagation as prop
from dolfrac.forms.contact import STATES, FaceContact, face_states
from dolfrac.models.elastic import ElasticModel, State
from dolfrac.propagation import advance as adv

# consecutive held steps (every tip sub-critical at the longest admissible Δt) that end a
# run, the last one at least as long as the longest step before them (after a step cut
# short by a jump, Δt takes several held steps to grow back: those are no arrest)
HOLD_LIMIT = 6


@dataclass
class Solved:
    """A solved step: its state (fields, space, problem), the SIFs and propagation
    ratio of every tip (1: critical), which tips may grow (active ones), and the
    strategy's own record of it."""

    step: int
    state: State
    sifs: list[dict]
    ratios: np.ndarray
    can_grow: np.ndarray
    record: object = None

    @property
    def es(self):
        return self.state.es

    def destroy(self) -> None:
        self.state.problem.destroy()


INTERPENETRATION = 1e-6  # a crack is closed where its opening is below −1e-6 × its largest |opening|


def interpenetrated(state: State, cracks: list[int]) -> bool:
    """Whether the faces of any of ``cracks`` interpenetrate in ``state`` (an opening
    below −``INTERPENETRATION`` × the crack's largest |opening|, at the Gauss points of
    its facets, ``evaluate.crack_traces``). Collective."""
    from mpi4py import MPI

    from dolfrac.xfem import evaluate

    comm = state.es.comm
    for k in cracks:
        w = evaluate.crack_traces(state.es, state.w, k)[1]
        lo = comm.allreduce(float(w.min()) if len(w) else np.inf, op=MPI.MIN)
        top = comm.allreduce(float(np.abs(w).max()) if len(w) else 0.0, op=MPI.MAX)
        if lo < -INTERPENETRATION * top:
            return True
    return False


def contact_summary(state: State) -> dict:
    """Per crack with contact: the length (m) of its faces open, stuck and slipping
    (``forms.contact.face_states``). Collective."""
    from mpi4py import MPI

    fs = face_states(state.es, state.w, state.contact)
    comm = state.es.comm
    out = {}
    for k in state.contact.params:
        on = fs["crack"] == k
        out[f"crack {k}"] = {name: comm.allreduce(float(fs["length"][on & (fs["state"] == i)].sum()), op=MPI.SUM)
                             for i, name in enumerate(STATES)}
    return out


def _active(geo, tips) -> np.ndarray:
    return np.array([geo.cracks[t.crack].state[0 if t.end == 0 else 1] == "active" for t in tips], dtype=bool)


def _open(sifs) -> np.ndarray:
    return np.array([s["KI"] > 0 for s in sifs], dtype=bool)


class LoadControlled:
    """Static solve (no step) and quasi-static growth under fixed loads.

    Crack faces in contact (``model.contact``): the natural fractures always carry
    their contact law, solved by Newton in the same solve as the elasticity. Every step
    is a new geometry under the same loads, and is solved in one load step from the
    unloaded state: the penalty-Coulomb law remembers nothing but its stick/slip
    history, which a single proportional load step does not have (no load stepping is
    needed; with c_f = 0 the law is positively homogeneous, so the load factor λ scales
    the contact solution exactly; with cohesion λ is that of the case loads). HF faces
    get their contact law only when the solve without it interpenetrates them
    (``interpenetrated``): an open crack is solved as before, in one linear solve
    (``solve_state``)."""

    kind = "propagation"

    def __init__(self, model: ElasticModel, increment: float):
        self.model, self.increment = model, increment
        self.timings: dict[str, float] = {}
        self.newton = 0  # Newton iterations of the contact solves, over the run

    def solve_state(self, geo) -> State:
        """The elastic state of ``geo`` with the contact laws its faces need."""
        laws = self.model.contact
        hf = [k for k, c in enumerate(geo.cracks) if c.kind == "HF"]
        state = self.model.solve(geo, face_terms=FaceContact(laws.nf) if laws.nf else None)
        if laws.hf is not None and hf and interpenetrated(state, hf):
            state.problem.destroy()
            state = self.model.solve(geo, face_terms=FaceContact({**laws.nf, **{k: laws.hf for k in hf}}))
        if state.contact is not None:
            self.newton += state.problem.counters.iterations
        return state

    def solve(self, geo, step: int) -> Solved:
        state = self.solve_state(geo)
        t0 = time.perf_counter()
        sifs = self.model.sifs(state)
        state.timings["SIF"] = time.perf_counter() - t0
        KI = np.array([s["KI"] for s in sifs])
        KII = np.array([s["KII"] for s in sifs])
        Ke = prop.equivalent_sif(KI, KII) if len(sifs) else np.empty(0)
        active = _active(geo, state.es.tips)
        lam = prop.critical_load_factor(Ke[active], self.model.material.K_IC) if active.any() else np.inf
        ratios = lam * Ke / self.model.material.K_IC if np.isfinite(lam) else np.zeros(len(Ke))
        return Solved(step, state, sifs, ratios, active, {"load_factor": lam})

    def advances(self, s: Solved) -> np.ndarray:
        """The increment for the critical tips (never one with K_I ≤ 0: its faces would
        interpenetrate, it has no physical growth direction here)."""
        return np.where(adv.critical_tips(s.ratios, s.can_grow & _open(s.sifs)), self.increment, 0.0)

    def accept(self, s: Solved) -> None:
        pass

    def carry(self, s: Solved, geo) -> None:
        pass

    def time(self, s: Solved) -> float:
        return float(s.step)

    def position(self) -> str:
        return ""

    def step_row(self, s: Solved) -> dict | None:
        return None

    def tip_columns(self, s: Solved, t: int) -> dict:
        return {"load_factor": s.record["load_factor"]}

    def stop_reason(self, s: Solved, lengths: np.ndarray) -> str | None:
        if s.can_grow.any() and not np.any(lengths > 0):
            return "arrested: no active tip can grow (every one has K_I ≤ 0)"
        return None

    def summary(self, s: Solved) -> dict:
        lam = s.record["load_factor"]
        out = {"load_factor": lam if np.isfinite(lam) else None}
        if s.state.contact is not None:
            out.update(newton_iterations=self.newton, contact=contact_summary(s.state))
        return out

    def snapshot(self) -> tuple[dict, dict]:
        return {}, {}

    def restore(self, data: dict, arrays: dict, setup) -> None:
        pass


@dataclass(frozen=True)
class Stage:
    """A stage of a staged run: its name, its fracture (crack index) and its pumping
    interval [t_start, t_end] (s); the fracture is propped at t_end."""

    name: str
    crack: int
    t_start: float
    t_end: float


class FluidDriven:
    """Fluid-driven growth: ``models.hydraulic.HydraulicModel.step`` at each step;
    ``stages``: the ``Stage``s of a staged run (none: nothing is propped)."""

    kind = "hydraulic"

    def __init__(self, hm, increment: float, fs, dt0: float, stop_past_cavities: bool = False,
                 stages: tuple[Stage, ...] = ()):
        self.hm, self.increment, self.fs, self.dt_guess = hm, increment, fs, dt0
        self.dt_prev: float | None = None  # None: first step of the run or of an injection period
        self.previous = None  # (space, solution) of the last step: the next first guess
        self.stop_past_cavities = stop_past_cavities
        self.stages = tuple(stages)
        self.pending: list[int] = []  # stage fractures whose pumping has ended: propped before the next solve
        self.held = 0
        self.dt_peak = 0.0  # the longest Δt of the run so far (s)
        self.dt_last = 0.0
        self.totals = {"solves": 0, "iterations": 0, "failures": 0}
        self.timings: dict[str, float] = {}
        self.filled: list[dict] = []  # the natural fractures the fluid entered (``_fill``)

    def _bounds(self):
        from dolfrac.models.injection import next_break
        from dolfrac.propagation import timestep

        t_left = next_break(self.hm.injections, self.fs.t) - self.fs.t
        if self.dt_prev is None:
            return timestep.Bounds.first(self.dt_guess, t_left)
        return timestep.Bounds.after(self.dt_prev, self.hm.search, t_left)

    def solve(self, geo, step: int) -> Solved:
        for k in self.pending:
            self.hm.prop(geo, self.fs, k)
        self.pending = []
        self.hm.sync(geo, self.fs)
        self._start_stages(geo)
        active = _active(geo, geo.tips())
        if not self.hm.hf and self.hm.propped:
            rec = self.hm.closure(geo)
        else:
            rec = self.hm.step(geo, self.fs, self.dt_guess, active, self._bounds(), self.previous)
        self.timings["dt search"] = self.timings.get("dt search", 0.0) + rec.search_time
        return Solved(step, rec.state, rec.sifs, rec.ratios, active, rec)

    def _start_stages(self, geo) -> None:
        """The fracture of a stage still to come waits dry; it is pumped from its start."""
        for st in self.stages:
            if self.fs.t < st.t_start * (1 - 1e-12):
                if st.crack in self.hm.hf:
                    self.hm.wait(geo, self.fs, st.crack)
            elif st.crack in self.hm.waiting:
                self.hm.pump(geo, self.fs, st.crack)
                self._drop_previous()  # a new fluid network: its first solve starts closed

    def _drop_previous(self) -> None:
        if self.previous is not None:
            self.previous[1].destroy()
        self.previous = None

    def accept(self, s: Solved) -> None:
        """The fluid state after the step: time, injected and leaked volumes, the new
        apertures and the fronts of the solved geometry at the solved time."""
        from dolfrac.models.injection import next_break

        rec, fs = s.record, self.fs
        t0, t1 = fs.t, fs.t + rec.dt
        for inj in self.hm.injections:
            fs.injected[inj.name] = fs.injected.get(inj.name, 0.0) + inj.schedule.volume(t0, t1)
        for k, v in rec.leaked.items():
            fs.leaked[k] = fs.leaked.get(k, 0.0) + v
        fs.t = t1
        fs.samples = rec.samples
        for key, sig in self.hm.fronts(s.es.geo).items():
            fs.fronts.setdefault(key, []).append((t1, sig))
        # the step ended at a schedule breakpoint: the rates change, the next Δt starts afresh
        brk = next_break(self.hm.injections, t0)
        self.dt_prev = None if math.isfinite(brk) and t1 >= brk * (1 - 1e-12) else rec.dt
        self.dt_guess = rec.dt
        self.held = self.held + 1 if rec.outcome == "capped" else 0
        self.dt_last, self.dt_peak = rec.dt, max(self.dt_peak, rec.dt)
        for k in self.totals:
            self.totals[k] += getattr(rec, k)
        self.pending = [st.crack for st in self.stages if st.crack in self.hm.hf and t1 >= st.t_end * (1 - 1e-12)]

    def advances(self, s: Solved) -> np.ndarray:
        """The tips' advances of the time control; none for a fracture about to be propped
        (its pumping has ended)."""
        out = self.hm.advances(s.record, s.can_grow, self.increment)
        return np.where([t.crack in self.pending for t in s.es.tips], 0.0, out)

    def carry(self, s: Solved, geo) -> None:
        """What the next step starts from: ``s``'s solution, and natural fractures that
        the fluid of ``s`` enters (in ``geo``, the run's geometry after the advance)."""
        self._fill(s, geo)
        self._drop_previous()
        self.previous = (s.es, s.state.problem.x.copy())

    def _fill(self, s: Solved, geo) -> None:
        """With ``fill_natural_fractures``: the fluid of an HF that ends on a natural
        fracture of ``geo`` (a T-junction: arrested there) enters it once the pressure at
        the junction exceeds the NF's normal stress (``HydraulicModel.opening_pressure``),
        both from the solved step ``s`` (``HydraulicModel.fill``); recorded."""
        from dolfrac.xfem import evaluate

        hm = self.hm
        if not hm.fill_natural_fractures:
            return
        for j in geo.junctions():
            if j.kind != "T" or j.branch not in hm.hf or geo.cracks[j.main].kind != "NF":
                continue
            x = np.array(j.point)
            p = evaluate.face_pressure(s.es, s.state.w, j.branch, x)
            sigma_n = hm.opening_pressure(s.state, j.main)
            if p > sigma_n:
                hm.fill(geo, self.fs, j.main, x, s.state)
                self.filled.append({"step": s.step, "t": self.fs.t, "nf": j.main, "hf": j.branch,
                                    "point": list(j.point), "p": p, "sigma_N": sigma_n})

    def time(self, s: Solved) -> float:
        return self.fs.t

    def position(self) -> str:
        return f"t = {self.fs.t:.6g} s"

    def _stage_at(self, t: float) -> str:
        """The stage pumping at time t (s) ("" if none)."""
        return next((st.name for st in self.stages if st.t_start <= t < st.t_end), "")

    def step_row(self, s: Solved) -> dict:
        rec, fs, hm = s.record, self.fs, self.hm
        nets = hm.balance(s.es, fs)
        fluid = sorted([*hm.hf, *hm.propped])  # the cracks that are or were fluid-filled
        row = {"step": s.step, "t": fs.t, "dt": rec.dt, "dt_outcome": rec.outcome}
        if self.stages:
            row["stage"] = self._stage_at(fs.t - 0.5 * rec.dt) if rec.dt > 0 else rec.outcome
        row.update(**hm.injection_rows(rec, fs),
                   length=float(sum(s.es.geo.cracks[k].length for k in fluid)),
                   injected=sum(n["injected"] for n in nets), stored=sum(n["stored"] for n in nets),
                   leaked=sum(n["leaked"] for n in nets))
        if self.stages:
            row["drained"] = sum(n["drained"] for n in nets)
        row.update(balance_error=max((abs(n["balance_error"]) for n in nets), default=0.0),
                   tip_ratio=float(np.max(np.where(s.can_grow, s.ratios, -np.inf))) if s.can_grow.any() else 0.0,
                   dt_trials=rec.solves, newton=rec.iterations, newton_failures=rec.failures)
        if len(fluid) > 1:
            for k in fluid:
                row[f"stored_{k}"], row[f"leaked_{k}"] = fs.stored(k), fs.leaked.get(k, 0.0)
        row["dt_reason"] = rec.reason
        return row

    def tip_columns(self, s: Solved, t: int) -> dict:
        return {"t": self.fs.t, "ratio": float(s.ratios[t])}

    def stop_reason(self, s: Solved, lengths: np.ndarray) -> str | None:
        if s.record.outcome == "closure":
            return f"all {len(self.stages)} stages pumped and propped (the faces closed on their packs)"
        if self.stages and self.fs.t < self.stages[-1].t_end * (1 - 1e-12):
            return None  # held tips wait for the next stage
        if self.stop_past_cavities:
            geo = s.es.geo
            on = [t for t, a in zip(s.es.tips, s.can_grow) if a]
            if geo.cavities and on and all(adv.past_cavities(t, geo.cavities) for t in on):
                return "past the cavities: every active tip is beyond every cavity"
        if self.held >= HOLD_LIMIT and self.dt_last >= self.dt_peak * (1 - 1e-12):
            shut = not np.any(s.can_grow & _open(s.sifs))
            return (f"arrested: every active tip stayed {'shut (K_I ≤ 0)' if shut else 'sub-critical'} over "
                    f"{HOLD_LIMIT} steps at the longest admissible Δt (t = {self.fs.t:.4g} s)")
        return None

    def summary(self, s: Solved) -> dict:
        out = {"time_s": self.fs.t, "newton_iterations": self.totals["iterations"],
               "dt_search_solves": self.totals["solves"], "newton_failures": self.totals["failures"],
               "contact": contact_summary(s.state)}
        if s.es.fluid is not None:  # the owned fluid unknowns of each rank (``fluid.FluidNetwork``)
            out["fluid_dofs_per_rank"] = s.es.comm.allgather(s.es.fluid.imap.size_local)
        if self.stages:
            out["stages"] = [self.stage_summary(st, s.es.geo) for st in self.stages]
        if self.hm.fill_natural_fractures:
            out["natural_fractures_filled"] = self.filled
        return out

    def stage_summary(self, st: Stage, geo) -> dict:
        """A stage's outcome: its interval, injected, leaked and drained volumes (m²), its
        fracture (length, m; polyline; tip states) and, once propped, its pack's volume
        and largest width (m², m)."""
        fs, c = self.fs, geo.cracks[st.crack]
        inj = sum(fs.injected.get(i.name, 0.0) for i in self.hm.injections if i.crack == st.crack)
        pack = fs.propped.get(st.crack)
        return {"name": st.name, "crack": st.crack, "t_start": st.t_start, "t_end": st.t_end,
                "injected": inj, "leaked": fs.leaked.get(st.crack, 0.0), "drained": fs.drained.get(st.crack),
                "propped": pack is not None, "pack_volume": pack.volume() if pack else None,
                "max_pack_width": float(pack.w.max()) if pack is not None and len(pack.w) else None,
                "length": c.length, "tips": list(c.state), "points": c.points.tolist()}

    # -- restart --------------------------------------------------------------------
    def snapshot(self) -> tuple[dict, dict]:
        """(JSON data, arrays) of what the next step starts from."""
        data = {"fluid": self.fs.to_json(), "dt_prev": self.dt_prev, "dt_guess": self.dt_guess, "held": self.held,
                "dt_peak": self.dt_peak, "dt_last": self.dt_last, "totals": self.totals, "pending": self.pending,
                "filled": self.filled}
        arrays = {}
        if self.previous is not None:
            es, x = self.previous
            data["previous_geometry"] = _geometry_json(es.geo)
            arrays["previous_x"] = _gather(x)
        return data, arrays

    def restore(self, data: dict, arrays: dict, setup) -> None:
        from dolfrac.models.hydraulic import FluidState

        self.fs = FluidState.from_json(data["fluid"])
        self.dt_prev, self.dt_guess, self.held = data["dt_prev"], data["dt_guess"], int(data["held"])
        self.dt_peak, self.dt_last = float(data.get("dt_peak", 0.0)), float(data.get("dt_last", 0.0))
        self.totals = {k: int(v) for k, v in data["totals"].items()}
        self.pending = [int(k) for k in data.get("pending", [])]
        self.filled = list(data.get("filled", []))
        self.hm.sync(setup.geometry, self.fs)
        if "previous_geometry" in data:
            geo = _geometry_from_json(data["previous_geometry"], setup.geometry.cavities)
            es = self.hm.space(geo)
            x = es.P.createVecRight()
            lo, hi = x.getOwnershipRange()
            x.array[:] = arrays["previous_x"][lo:hi]
            self.previous = (es, x)


def _gather(x: PETSc.Vec) -> np.ndarray:
    """The global values of a distributed vector, on every rank."""
    comm = x.getComm().tompi4py()
    return np.concatenate(comm.allgather(x.array_r.copy()))


def _geometry_json(geo) -> dict:
    return {"cracks": [{"points": c.points.tolist(), "tip_start": c.tip_start, "tip_end": c.tip_end,
                        "kind": c.kind, "state": list(c.state)} for c in geo.cracks],
            "penetrated": [[k, e, j] for (k, e), j in sorted(geo.penetrated.items())]}


def _geometry_from_json(d: dict, cavities):
    from dolfrac.xfem.geometry import Crack, Geometry

    return Geometry([Crack(np.array(c["points"]), c["tip_start"], c["tip_end"], c["kind"], list(c["state"]))
                     for c in d["cracks"]], list(cavities), {(k, e): j for k, e, j in d["penetrated"]})
