"""Fluid-driven fractures: the coupled elasticity–lubrication step of any number of
hydraulic fractures, fed at any number of injection points.

One step, for the current crack geometry (the tips have just advanced), solves the
monolithic problem of elasticity (Eq. (5)) and lubrication (Eq. (6)) for
[u_std, enriched, p] over a time increment Δt (``Coupled``: one SNES problem). The
time control picks Δt:

- ``control = "toughness"``: Δt at which the largest propagation ratio of the active
  tips is 1 (K_e/K_IC, or the aperture near the tip over the universal tip asymptote:
  ``asymptote.TipCondition``), found by ``propagation.timestep.search`` from trial
  solves, in a bounded bracket;
- ``control = "mass-balance"``: every open tip has advanced by the increment, and Δt is
  the time to inject what the advanced fractures hold at the previous pressure,
  Δt = (V(p_n) − V_n + ΔL)/Q (``_mass_balance_dt``); a step in which no tip advanced
  (or the advanced geometry holds no more) takes the tip condition's Δt.

Mass is conserved by construction: the stored volume of every crack is the integral of
the opening over its facets exactly as the assembled forms see it
(``evaluate.crack_traces``), and it enters the next step as the storage of the old
aperture on the new fluid nodes (the old crack is a prefix of the new one, the P1
hats sum to 1), so injected = stored + leaked to the solver tolerance, per connected
fluid network. Arc lengths σ of crack k are measured from a material point of the
crack (its injection point, or the midpoint of its initial polyline), so growth at
either end leaves them unchanged.

Stages (``wait``, ``pump``, ``prop``): the fracture of a stage not yet pumped is a dry
crack (kind "PF" without a pack, its tips "waiting": closed faces in contact, no fluid);
its stage starts it as an HF with no fluid. When a stage's pumping ends, its fracture is
propped: the pack width
w_p = w_o·c/η of the opening w_o at the end of pumping is kept (``forms.proppant``), the
crack becomes a propped fracture (kind "PF", its tips "propped": it no longer grows or
carries fluid), its fluid drains (its stored volume is booked as drained), and from the
next solve on its faces close onto the pack (contact with the offset w_p). A solve
with no fluid-filled fracture left is the closure of the last stage (``closure``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import basix
import numpy as np
import ufl
from dolfinx import fem
from petsc4py import PETSc

from dolfrac import analytic
from dolfrac import solver as slv
from dolfrac.forms import elasticity as el
from dolfrac.forms.contact import HF_FRICTION_ANGLE, HF_TANGENTIAL_FRACTION, ContactParameters, FaceContact, coulomb
from dolfrac.forms.lubrication import cubic_law, fluid_terms
from dolfrac.forms.proppant import PackWidth, Proppant
from dolfrac.models.elastic import ElasticModel, State
from dolfrac.models.injection import Injection
from dolfrac.propagation import advance as adv
from dolfrac.propagation import timestep
from dolfrac.propagation.asymptote import TipCondition, tip_speed, universal_aperture
from dolfrac.propagation.criteria import fluid_driven_sif
from dolfrac.xfem import evaluate, fields
from dolfrac.xfem.geometry import Geometry
from dolfrac.xfem.space import EnrichedSpace


def carter_leakoff(C_L: float, t0: np.ndarray, t_n: float, t_np1: float) -> np.ndarray:
    """Leaked volume per unit crack length over [t_n, t_{n+1}] (m) of Eq. (4),
    g_L = 2C_L/√(t − t0), integrated exactly: 4C_L(√(t_{n+1} − t0) − √(t_n − t0)),
    with t − t0 clipped at 0 before the fluid arrives."""
    a = np.sqrt(np.maximum(t_np1 - t0, 0.0))
    b = np.sqrt(np.maximum(t_n - t0, 0.0))
    return 4.0 * C_L * (a - b)


@dataclass(frozen=True)
class Fluid:
    """Newtonian fluid: viscosity μ (Pa·s) and Carter leak-off coefficient C_L (m/s^½)."""

    mu: float
    C_L: float = 0.0

    def __post_init__(self):
        if self.mu <= 0:
            raise ValueError(f"fluid.mu: must be > 0 (got {self.mu})")
        if self.C_L < 0:
            raise ValueError(f"fluid.C_L: must be >= 0 (got {self.C_L})")


@dataclass
class Coupled:
    """The coupled problem on one space: the SNES problem and its solved ``State``, and
    what the time control changes between trials: Δt, the residual aperture w_r of the
    flow law (``_first_solve``) and the source vector (old storage, leak-off,
    injection: ``_sources``)."""

    problem: slv.EnrichedProblem
    state: State
    dt: fem.Constant
    w_res: fem.Constant
    source: PETSc.Vec
    smooth: fem.Constant  # width (m) of the rounded contact ramp, 0: exact (``contact.penalty``; ``_solve_globalised``)


Samples = tuple[np.ndarray, np.ndarray, np.ndarray]  # (σ_q, w_q·weight_q, weight_q)


@dataclass
class FluidState:
    """What carries over between steps: the time t (s), the volume injected at each
    injection point and leaked from each crack (m²), the aperture samples of each crack
    (σ_q, w_q·weight_q, weight_q; Σ w_q·weight_q is its stored volume), the front
    history (t, σ_front) of each crack end (k, e), of each propped fracture its
    pack width and the volume that drained from it when it was propped (m²), and of
    each natural fracture the fluid has entered (``HydraulicModel.fill``) the aperture
    volume it held then (m², no fluid) and the junction point (its origin σ = 0, m)."""

    t: float = 0.0
    injected: dict[str, float] = field(default_factory=dict)
    leaked: dict[int, float] = field(default_factory=dict)
    samples: dict[int, Samples] = field(default_factory=dict)
    fronts: dict[tuple[int, int], list[tuple[float, float]]] = field(default_factory=dict)
    propped: dict[int, PackWidth] = field(default_factory=dict)
    drained: dict[int, float] = field(default_factory=dict)
    joined: dict[int, tuple[float, float, float]] = field(default_factory=dict)  # k: (V₀, x, y)

    def stored(self, k: int) -> float:
        return float(self.samples[k][1].sum()) if k in self.samples else 0.0

    def arrival(self, k: int, sigma: np.ndarray, t_new: float, front_new: dict) -> np.ndarray:
        """t0(σ) on crack k: when the fluid front passed σ;
        the front moves at constant speed during the current step to ``front_new``.
        Inside the first entry of the history: 0 (the initial crack, there from the start
        of pumping, also in a moving start), or the time a natural fracture filled."""
        t0 = np.zeros_like(sigma)
        for e in (0, 1):
            hist = self.fronts[(k, e)]
            ts = np.array([h[0] for h in hist] + [t_new])
            ss = np.abs(np.array([h[1] for h in hist] + [front_new[(k, e)]]))
            side = sigma < 0 if e == 0 else sigma >= 0
            t0[side] = np.interp(np.abs(sigma[side]), ss, ts, left=ts[0] if k in self.joined else 0.0, right=t_new)
        return t0

    def to_json(self) -> dict:
        """The state as JSON-able data (restart files)."""
        return {"t": self.t, "injected": self.injected, "leaked": {str(k): v for k, v in self.leaked.items()},
                "samples": {str(k): [a.tolist() for a in s] for k, s in self.samples.items()},
                "fronts": [[k, e, [list(h) for h in hist]] for (k, e), hist in self.fronts.items()],
                "propped": {str(k): p.to_json() for k, p in self.propped.items()},
                "drained": {str(k): v for k, v in self.drained.items()},
                "joined": {str(k): list(v) for k, v in self.joined.items()}}

    @classmethod
    def from_json(cls, d: dict) -> FluidState:
        return cls(t=float(d["t"]), injected={k: float(v) for k, v in d["injected"].items()},
                   leaked={int(k): float(v) for k, v in d["leaked"].items()},
                   samples={int(k): tuple(np.asarray(a, float) for a in s) for k, s in d["samples"].items()},
                   fronts={(int(k), int(e)): [tuple(h) for h in hist] for k, e, hist in d["fronts"]},
                   propped={int(k): PackWidth(*p) for k, p in d.get("propped", {}).items()},
                   drained={int(k): float(v) for k, v in d.get("drained", {}).items()},
                   joined={int(k): tuple(float(a) for a in v) for k, v in d.get("joined", {}).items()})


@dataclass
class HydraulicStep:
    """A solved fluid-driven step: the state and its space, the SIFs and propagation
    ratios of its tips (and, universal condition, the tip speeds, m/s), the accepted Δt
    and how the time control found it, the new aperture samples per crack, the leaked
    volume per crack over the step, and the counts of the Δt search (every Newton
    solve and iteration, failures included)."""

    state: State
    sifs: list[dict]
    ratios: np.ndarray
    speeds: np.ndarray
    dt: float
    outcome: str
    reason: str
    samples: dict[int, Samples]
    leaked: dict[int, float]
    solves: int
    iterations: int
    failures: int
    search_time: float
    moved: bool

    @property
    def es(self) -> EnrichedSpace:
        return self.state.es


class HydraulicModel:
    """Elasticity + lubrication on every HF crack of the geometry, fed at ``injections``.

    ``penalty`` k_N (Pa/m) of the face contact (default 100 E'/h_min);
    ``hf_contact``: the Coulomb friction of closed HF faces (its k_T, φ_f, c_f; k_N is
    ``penalty``; default k_T = k_N/100, φ_f = 30°, c_f = 0); ``nf_contact``: crack index →
    the contact law of each natural fracture (it carries no fluid);
    ``residual_aperture`` w_r (m) of closed walls in the flow law
    (``lubrication.hydraulic_aperture``); ``stabilization`` β of the pressure
    stabilisation β h³/E' (``lubrication.fluid_terms``); ``tip``: the propagation
    condition (``asymptote.TipCondition``); ``search``: the settings of the Δt search
    (``timestep.SearchSettings``); ``control``: ``"toughness"`` or ``"mass-balance"``
    (module docstring); ``proppant``: the pack of the propped fractures (``prop``;
    k_p default ``penalty``). ``origins[k]``: the material point σ = 0 of HF crack k;
    ``hf``: the fluid-filled cracks, ``propped``: crack → pack width of the propped ones
    (``sync`` sets both from a geometry and a fluid state).
    """

    def __init__(self, elastic: ElasticModel, fluid: Fluid, injections: list[Injection], geo: Geometry,
                 penalty: float | None = None, law=cubic_law, options: dict | None = None,
                 residual_aperture: float = 1e-7, stabilization: float = 10.0, tip: TipCondition = TipCondition(),
                 control: str = "toughness", search: timestep.SearchSettings = timestep.SearchSettings(),
                 hf_contact: ContactParameters | None = None, nf_contact: dict[int, ContactParameters] | None = None,
                 proppant: Proppant | None = None, fill_natural_fractures: bool = False):
        self.el, self.fluid, self.injections = elastic, fluid, list(injections)
        self.law, self.tip, self.search = law, tip, search
        if control not in ("toughness", "mass-balance"):
            raise ValueError(f"propagation.control: must be 'toughness' or 'mass-balance' (got {control!r})")
        self.control = control
        if residual_aperture <= 0:
            raise ValueError(f"residual_aperture: must be > 0 (got {residual_aperture})")
        self.residual_aperture = float(residual_aperture)
        if stabilization < 0:
            raise ValueError(f"stabilization: must be >= 0 (got {stabilization})")
        self.stabilization = float(stabilization)
        mat = elastic.material
        self.penalty = penalty if penalty is not None else 100.0 * mat.E_prime / elastic.bg.hmin
        hf = hf_contact or ContactParameters(self.penalty, HF_TANGENTIAL_FRACTION * self.penalty, HF_FRICTION_ANGLE)
        self.hf_contact = ContactParameters(self.penalty, hf.kT, hf.phi_f, hf.c_f)
        self.nf_contact = dict(nf_contact or {})
        for k in self.nf_contact:
            if geo.cracks[k].kind != "NF":
                raise ValueError(f"nf_contact: crack {k} is not a natural fracture")
        self.proppant = proppant or Proppant()
        self.fill_natural_fractures = bool(fill_natural_fractures)
        self.hf = [k for k, c in enumerate(geo.cracks) if c.kind == "HF"]
        self.propped: dict[int, PackWidth] = {}
        self.waiting: list[int] = []
        for inj in self.injections:
            if inj.crack not in self.hf:
                raise ValueError(f"injection {inj.name!r}: crack {inj.crack} is not a hydraulic fracture")
        self.origins = {k: np.asarray(geo.cracks[k].point_at(np.array([0.5 * geo.cracks[k].length]))[0])
                        for k in self.hf}
        for inj in self.injections:
            self.origins[inj.crack] = inj.x
        # plain Newton (the paper's); with the pressure scaled (``fields.pressure``) the
        # step test Eq. (14) is meaningful; globalised by continuation in Δt (``step``)
        self.options = {"snes_rtol": 1e-12, "snes_atol": 0.0, "snes_stol": 1e-8, "snes_max_it": 20,
                        "snes_divergence_tolerance": 1e6, "snes_linesearch_type": "basic",
                        **(options or {})}
        self.gauss = basix.make_quadrature(basix.CellType.interval, 4)

    # -- one geometry -------------------------------------------------------------
    def space(self, geo: Geometry) -> EnrichedSpace:
        m = self.el
        return EnrichedSpace(m.bg, geo, opts=m.cut_options, quadrature_degree=m.quadrature_degree,
                             tip_radius_factor=m.tip_radius_factor, pressure=True,
                             fluid_points=[(i.crack, i.x) for i in self.injections if i.crack in self.hf],
                             pressure_scale=m.material.E_prime, holes=m.md.holes)

    def problem(self, es: EnrichedSpace, frozen_pressure: bool = False) -> Coupled:
        """The coupled problem on ``es`` (Δt a Constant). ``frozen_pressure``: the fluid
        dofs are held (at ``constraints.values``): elasticity under a given pressure,
        the lubrication rows dropped."""
        m = self.el
        cm = es.cmesh
        u_bg, w, sigma_cut, F_bg, F_cut = m.fields(es)
        dt = fem.Constant(cm, 1.0)
        w_res = fem.Constant(cm, self.residual_aperture)
        _, _, dS = el.cut_measures(es)
        z = ufl.TestFunction(es.W)
        hf = self.hf_contact
        kT, tan_phi, cf = (fem.Constant(cm, float(v)) for v in (hf.kT, np.tan(hf.phi_f), hf.c_f))
        smooth = fem.Constant(cm, 0.0)  # the exact contact ramp (rounded only by ``_solve_globalised``)
        F_fluid = fluid_terms(es, w, z, dS, dt, fem.Constant(cm, self.fluid.mu),
                              fem.Constant(cm, self.penalty), self.law, w_res,
                              stab=fem.Constant(cm, self.stabilization * m.bg.hmin**3 / m.material.E_prime),
                              friction=(kT, coulomb(tan_phi, cf)), smooth=smooth)
        dry = self.dry_contact()
        if dry is not None:
            F_fluid = F_fluid + dry(es, w, z, dS, smooth)
        # the contact tractions of the interaction integral and the contact outputs: the
        # same law on the HF faces (k_N the penalty), the NF and the propped faces
        contact = FaceContact({**{k: hf for k in self.hf}, **dry.params} if dry else {k: hf for k in self.hf},
                              dry.offsets if dry else None)
        held = m.constrained_dofs(es)
        if frozen_pressure:
            held = np.union1d(held, es.columns.owned("p"))
        F_cut, F_fluid = m.with_face_terms(F_bg, u_bg, F_cut, w, F_fluid)
        source = es.P.createVecRight()
        pb = slv.EnrichedProblem(es, F_bg, F_cut, u_bg, w, petsc_options_prefix=m.prefix + "hf_", F_faces=F_fluid,
                                 source=source, column_loads=self._wellbore_walls(es),
                                 constraints=slv.Constraints(held), petsc_options={**self.options, **m.petsc_options})
        return Coupled(pb, State(es, u_bg, w, pb, m.sigma_bg, sigma_cut, contact=contact), dt, w_res, source,
                       smooth)

    def dry_contact(self) -> FaceContact | None:
        """The contact law of the faces without fluid: the natural fractures', with the
        pack width as offset the propped fractures' (k_N the pack stiffness, the friction
        of closed HF faces) and the waiting ones' (the law of closed HF faces); None if
        there are none."""
        hf = self.hf_contact
        kp = self.proppant.stiffness or self.penalty
        pf = {k: ContactParameters(kp, hf.kT, hf.phi_f, hf.c_f) for k in self.propped}
        dry = {**self.nf_contact, **pf, **{k: hf for k in self.waiting}}
        return FaceContact(dry, self.propped) if dry else None

    # -- stages -------------------------------------------------------------------------
    def sync(self, geo: Geometry, fs: FluidState) -> None:
        """The fluid-filled, the propped and the waiting cracks of ``geo`` and ``fs``
        (after a change of stage, a natural fracture filled or a restart)."""
        self.hf = [k for k, c in enumerate(geo.cracks) if c.kind == "HF"]
        for k, (_, x, y) in fs.joined.items():  # filled natural fractures: fluid, HF contact
            self.origins[k] = np.array([x, y])
            self.nf_contact.pop(k, None)
        dry = [k for k, c in enumerate(geo.cracks) if c.kind == "PF"]
        self.propped = {k: fs.propped[k] for k in dry if k in fs.propped}
        self.waiting = [k for k in dry if k not in fs.propped]

    def wait(self, geo: Geometry, fs: FluidState, k: int) -> None:
        """HF crack k, whose stage is still to come, waits dry (module docstring): kind
        "PF" without a pack, its active tips "waiting"."""
        if geo.cracks[k].kind != "HF" or k in fs.propped or fs.stored(k) != 0.0:
            raise ValueError(f"wait: crack {k} is not a hydraulic fracture without fluid")
        self._turn(geo, fs, k, "PF", "active", "waiting")

    def pump(self, geo: Geometry, fs: FluidState, k: int) -> None:
        """Start the stage of waiting crack k: an HF with no fluid, its tips active."""
        if k not in self.waiting:
            raise ValueError(f"pump: crack {k} is not waiting for its stage")
        self._turn(geo, fs, k, "HF", "waiting", "active")

    def _turn(self, geo: Geometry, fs: FluidState, k: int, kind: str, state: str, new: str) -> None:
        crack = geo.cracks[k]
        crack.kind = kind
        crack.state = [new if st == state else st for st in crack.state]
        self.sync(geo, fs)

    def prop(self, geo: Geometry, fs: FluidState, k: int) -> PackWidth:
        """Prop HF crack k at the end of its pumping (module docstring): its pack width
        w_p = w_o·c/η from the last aperture samples (``Proppant.width``) is kept in
        ``fs`` with its stored volume as drained; the crack (in ``geo``) becomes a
        propped fracture whose active tips are "propped". Returns the pack width."""
        if k not in self.hf:
            raise ValueError(f"prop: crack {k} is not a fluid-filled hydraulic fracture")
        sq, wq, weights = fs.samples.pop(k, (np.empty(0),) * 3)
        s_abs = sq + geo.cracks[k].arc_length(self.origins[k][None])[0]
        width = PackWidth.from_traces(s_abs, self.proppant.width(wq / np.maximum(weights, 1e-300)),
                                      evaluate.trace_points())
        fs.propped[k] = width
        fs.drained[k] = float(wq.sum())
        self._turn(geo, fs, k, "PF", "active", "propped")
        return width

    def opening_pressure(self, state: State, k: int) -> float:
        """The normal stress (Pa, compression positive) the fluid must exceed to open
        natural fracture k in ``state``: the mean contact pressure σ_N over its faces
        (``contact.face_states``; 0 where it is open)."""
        from dolfrac.forms.contact import face_states

        if state.contact is None or k not in state.contact.params:
            return 0.0
        fst = face_states(state.es, state.w, state.contact)
        mine = fst["crack"] == k
        comm = state.es.comm
        force = comm.allreduce(float((fst["sigma_N"][mine] * fst["length"][mine]).sum()))
        length = comm.allreduce(float(fst["length"][mine].sum()))
        return force / length if length > 0 else 0.0

    def fill(self, geo: Geometry, fs: FluidState, k: int, x: np.ndarray, state: State) -> None:
        """The fluid of an HF arrested on natural fracture k at the junction point x
        enters it (``[fluid] fill_natural_fractures``): k becomes a fluid-filled crack
        (kind "HF": pressure dofs joined to the HF's at x, ``fluid.FluidNetwork``; the
        contact law of HF faces; its natural tips active), with σ measured from x. Its
        aperture in ``state`` is the old aperture of its first step, booked in
        ``fs.joined`` (it held no fluid), so the balance stays exact; its leak-off
        starts now (the fronts start at its ends at t)."""
        crack = geo.cracks[k]
        if crack.kind != "NF":
            raise ValueError(f"fill: crack {k} is not a natural fracture")
        crack.kind = "HF"
        crack.state = ["active" if st == "natural" else st for st in crack.state]
        self.origins[k] = np.asarray(x, float)
        fs.samples[k] = self._samples(state.es, state.w, k, geo)
        fs.joined[k] = (fs.stored(k), float(x[0]), float(x[1]))
        fs.leaked[k] = 0.0
        s_ends = self.sigma(geo, k, crack.points[[0, -1]])
        fs.fronts[(k, 0)], fs.fronts[(k, 1)] = [(fs.t, float(s_ends[0]))], [(fs.t, float(s_ends[1]))]
        self.sync(geo, fs)

    def closure(self, geo: Geometry) -> HydraulicStep:
        """The state once every stage is propped and drained: elasticity with the faces
        on their packs (``dry_contact``), no fluid; a step of Δt = 0."""
        t0 = time.perf_counter()
        state = self.el.solve(geo.copy(), face_terms=self.dry_contact())
        sifs = self.el.sifs(state)
        c, n = state.problem.counters, len(state.es.tips)
        return HydraulicStep(state, sifs, np.zeros(n), np.full(n, np.nan), 0.0, "closure",
                             "every stage propped: the faces closed on their packs", {}, {}, c.solves,
                             c.iterations, c.failures, time.perf_counter() - t0, False)

    def _wellbore_walls(self, es) -> tuple[slv.ColumnLoad, ...]:
        """A meshed wellbore an HF runs through carries the wellbore pressure p_w on its
        wall (the lumped fluid dof of the nodes inside it, ``fluid.FluidNetwork``):
        F += p_w ∫_wall n·δu ds (traction −p_w n)."""
        wall = self.el.md.boundary_ids.get("wellbore")
        holes = self.el.md.holes
        if wall is None or not holes:
            return ()
        dofs = set()
        for k in self.hf:
            x = es.fluid.node_x(k)
            for c, r in holes:
                inside = np.hypot(x[:, 0] - c[0], x[:, 1] - c[1]) <= r * (1 + 1e-6)
                dofs.update(int(d) for d in es.fluid.dof[k][inside])
        if not dofs:
            return ()
        bg = es.bg
        ds_bg = ufl.Measure("ds", domain=bg.mesh, subdomain_data=es.imesh.std_facet_tags,
                            metadata={"quadrature_degree": 2})
        _, ds, _ = el.cut_measures(es)
        L_bg = ufl.dot(ufl.FacetNormal(bg.mesh), ufl.TestFunction(bg.V)) * ds_bg(wall)
        L_cut = ufl.dot(ufl.FacetNormal(es.cmesh), fields.facet_displacement(es, ufl.TestFunction(es.W), None,
                                                                             boundary=True)) * ds(wall)
        return tuple(slv.ColumnLoad(int(j), L_bg, L_cut, es.pressure_scale) for j in _p_columns(es, sorted(dofs)))

    # -- arc lengths, fronts, injection dofs --------------------------------------
    def sigma(self, geo: Geometry, k: int, x: np.ndarray) -> np.ndarray:
        """Arc length σ (m) of points x on HF crack k from its origin."""
        c = geo.cracks[k]
        return c.arc_length(x) - c.arc_length(self.origins[k][None])[0]

    def fronts(self, geo: Geometry) -> dict[tuple[int, int], float]:
        """σ of the two ends (k, 0) and (k, 1) of every HF polyline."""
        out = {}
        for k in self.hf:
            c = geo.cracks[k]
            s = self.sigma(geo, k, c.points[[0, -1]])
            out[(k, 0)], out[(k, 1)] = float(s[0]), float(s[1])
        return out

    def _injection_node(self, es: EnrichedSpace, inj: Injection) -> int:
        """The node of crack ``inj.crack``'s fluid network at the injection point."""
        k = inj.crack
        return int(np.argmin(np.abs(self.sigma(es.geo, k, es.fluid.node_x(k)) - self.sigma(es.geo, k, inj.x[None])[0])))

    def injection_pressure(self, es: EnrichedSpace, x: PETSc.Vec, inj: Injection) -> float:
        """The fluid pressure (Pa) at an injection point."""
        dof = es.fluid.dof[inj.crack][self._injection_node(es, inj)]
        return es.pressure_scale * float(slv.global_values(es.comm, x, _p_columns(es, [dof]))[0])

    # -- storage, leak-off and injection -------------------------------------------
    def _sources(self, cp: Coupled, es, fs: FluidState, dt: float) -> dict[int, float]:
        """source ← S·(−∫ q w_n + ∫ q ΔL − Σ_i q(x_i) V_i(Δt)) on the fluid dofs of every
        HF (V_i the volume injected at point i over the step); returns the leaked
        volume of each crack over the trial step."""
        fl = es.fluid
        vals = np.zeros(fl.n)
        leaked = {}
        for k in self.hf:
            sig_nodes = self.sigma(es.geo, k, fl.node_x(k))
            assert np.all(np.diff(sig_nodes) > 0), "fluid nodes out of order"
            shift = sig_nodes[0] - fl.s[k][0]  # σ = s + shift
            old = fs.samples.get(k)
            node = fl.hat_integrals(k, old[0] - shift, old[1]) if old is not None else np.zeros(len(fl.s[k]))
            node = -node
            leaked[k] = 0.0
            if self.fluid.C_L > 0 and old is not None and len(old[0]):
                pts, wts = self.gauss
                s = fl.s[k]
                a, b = s[:-1], s[1:]
                sq = (a[:, None] + (b - a)[:, None] * pts[None, :, 0]).ravel()
                wq = ((b - a)[:, None] * wts[None, :]).ravel()
                t0 = fs.arrival(k, sq + shift, fs.t + dt, self.fronts(es.geo))
                # no more than the old aperture can leak: nothing from closed or dry parts
                w_old = aperture_at(old, sq + shift)
                dl = np.minimum(carter_leakoff(self.fluid.C_L, t0, fs.t, fs.t + dt), np.maximum(w_old, 0.0)) * wq
                node += fl.hat_integrals(k, sq, dl)
                leaked[k] = float(dl.sum())
            for inj in self.injections:
                if inj.crack == k:
                    node[self._injection_node(es, inj)] -= inj.schedule.volume(fs.t, fs.t + dt)
            dofs, v = fl.to_dofs(k, node)
            np.add.at(vals, dofs, v)
        vals *= es.pressure_scale  # the fluid rows are scaled with the pressure (fields.pressure)
        v = cp.source
        v.zeroEntries()
        mine = np.nonzero(fl.owner == es.comm.rank)[0]
        v.setValues(_p_columns(es, mine).astype(PETSc.IntType), vals[mine])
        v.assemble()
        return leaked

    def samples(self, es: EnrichedSpace, w: fem.Function) -> dict[int, Samples]:
        """(σ_q, w_q·weight_q, weight_q) of every HF at the Gauss points of its facets
        (``evaluate.crack_traces``: the opening as the assembled forms integrate it),
        gathered to all ranks; Σ w_q·weight_q is the crack's stored volume (m²)."""
        return {k: self._samples(es, w, k, es.geo) for k in self.hf}

    def _samples(self, es: EnrichedSpace, w: fem.Function, k: int, geo: Geometry) -> Samples:
        x, wq, weights = evaluate.crack_traces(es, w, k)
        sq = self.sigma(geo, k, x) if len(x) else np.empty(0)
        return tuple(np.concatenate(es.comm.allgather(a)) for a in (sq, wq * weights, weights))

    # -- propagation ratios -----------------------------------------------------------
    def tip_ratios(self, es: EnrichedSpace, state: State, sifs: list[dict], dt: float,
                   advance: dict) -> tuple[np.ndarray, np.ndarray]:
        """The propagation ratio of every tip of ``es`` (1: critical, see
        ``asymptote.TipCondition``) and, for the universal condition, the tip speed
        (m/s) the aperture near each tip stands for (``asymptote.tip_speed``; NaN for
        LEFM); ``advance`` (m) per crack end (k, e) over the step. Tips of cracks that
        carry no fluid have ratio 0."""
        mat = self.el.material
        Ke = fluid_driven_sif([s["KI"] for s in sifs], [s["KII"] for s in sifs])
        hf = np.array([tip.crack in self.hf for tip in es.tips], dtype=bool)
        if self.tip.kind == "lefm":
            return np.where(hf, Ke / mat.K_IC, 0.0), np.full(len(Ke), np.nan)
        samples = self.samples(es, state.w)
        fronts = self.fronts(es.geo)
        ratios, speeds = np.zeros(len(es.tips)), np.zeros(len(es.tips))
        args = (mat.E_prime, mat.K_IC, self.fluid.mu, self.fluid.C_L)
        for t, tip in enumerate(es.tips):
            if not hf[t]:
                continue
            key = (tip.crack, 0 if tip.end == 0 else 1)
            s_star = min(self.tip.distance * es.tip_h[t], 0.5 * abs(fronts[key]))
            w_h = float(aperture_at(samples[tip.crack], fronts[key] + (s_star if key[1] == 0 else -s_star)))
            # critical in LEFM too (w_a ≥ the LEFM aperture): a tip shut by the confining
            # stress (K_I ≤ 0) does not grow however open the crack behind it is
            w_a = universal_aperture(s_star, advance.get(key, 0.0) / dt, *args)
            ratios[t] = min(w_h / w_a, Ke[t] / mat.K_IC)
            speeds[t] = tip_speed(w_h, s_star, *args) if Ke[t] > 0 else 0.0
        return ratios, speeds

    def advances(self, rec: HydraulicStep, active: np.ndarray, increment: float) -> np.ndarray:
        """How far (m) each tip of a solved step advances next; never a tip with K_I ≤ 0
        (shut: it would run backwards) nor one of a crack without fluid, and none after a
        step that ended sub-critical (``capped``: the tips are held). Mass-balance
        control: ``increment`` for every open tip. LEFM: ``increment`` for the critical
        tip and every open tip within 1 % of critical (``adv.critical_tips``). Universal:
        in proportion to the tip speeds, the fastest tip by ``increment`` (tips slower
        than 10 % of it stay), so that tips moving together keep moving together; until
        a tip has moved (no speed yet), as LEFM."""
        r, V = rec.ratios, rec.speeds
        if rec.outcome == "capped":  # every tip stayed sub-critical: they are held
            return np.zeros(len(r))
        open_ = active & np.array([s["KI"] > 0 for s in rec.sifs], dtype=bool) \
            & np.array([t.crack in self.hf for t in rec.es.tips], dtype=bool)
        if self.control == "mass-balance":
            return np.where(open_, increment, 0.0)
        grow = adv.critical_tips(r, open_)
        if self.tip.kind == "lefm" or not np.any(open_ & (V > 0)) or not rec.moved:
            return np.where(grow, increment, 0.0)
        frac = np.where(open_, V, 0.0) / np.max(np.where(open_, V, 0.0))
        return np.where(frac >= 0.1, increment * frac, 0.0)

    # -- the first solve on a space -------------------------------------------------
    def _carry(self, es, pb, previous) -> None:
        """pb.x ← the previous step's solution ``previous`` = (space, x) carried over
        (``EnrichedSpace.transfer``, the pressure of each crack interpolated in σ, held
        at its end values beyond them)."""
        old, x_old = previous
        es.transfer(old, x_old, pb.x)
        fo, fn = old.fluid, es.fluid
        p_all = slv.global_values(es.comm, x_old, _p_columns(old, np.arange(fo.n)))
        p_new = np.full(fn.n, np.nan)
        for k in sorted(self.hf, key=lambda k: k not in fo.dof):  # a crack just filled: after those it joins
            if k in fo.dof:
                p = np.interp(self.sigma(es.geo, k, fn.node_x(k)), self.sigma(old.geo, k, fo.node_x(k)),
                              p_all[fo.dof[k]])
            else:  # the pressure of the dof it shares with the network it joined
                known = p_new[fn.dof[k]][~np.isnan(p_new[fn.dof[k]])]
                p = np.full(len(fn.dof[k]), known.max() if len(known) else 0.0)
            p_new[fn.dof[k]] = p
            mine = fn.owner[fn.dof[k]] == es.comm.rank
            pb.x.setValues(_p_columns(es, fn.dof[k][mine]).astype(PETSc.IntType), p[mine])
        pb.x.assemble()

    def _first_solve(self, es, cp: Coupled, previous) -> None:
        """The first Newton solve on a space (Δt set), each solve with the fallbacks of
        ``_solve_globalised``: from the previous step's solution carried over
        (``_carry``), else, or if that fails, from a closed crack by a homotopy in the
        residual aperture, from 10⁻³ h_min down to its value."""
        pb = cp.problem
        if previous is not None:
            self._carry(es, pb, previous)
            try:
                _solve_globalised(cp)
                return
            except slv.SolveError:
                pass
        pb.x.zeroEntries()
        try:
            for w_r in np.geomspace(1e-3 * self.el.bg.hmin, self.residual_aperture, 4)[:-1]:
                cp.w_res.value = w_r
                _solve_globalised(cp)
        finally:
            cp.w_res.value = self.residual_aperture
        _solve_globalised(cp)

    def _mass_balance_dt(self, es, cp: Coupled, fs: FluidState, previous) -> float | None:
        """Δt of the mass-balance control: the time to inject what the advanced
        fractures hold at the previous step's pressure, Δt = (V(p_n) − V_n + ΔL(Δt))/Q
        (fixed point in the leak-off), V(p_n) from elasticity with the pressure frozen
        at p_n carried over (``_carry``); None if they hold no more than V_n or nothing
        is pumped."""
        Q = sum(i.schedule.rate(fs.t) for i in self.injections)
        if Q <= 0:
            return None
        frozen = self.problem(es, frozen_pressure=True)
        fro, state = frozen.problem, frozen.state
        try:
            self._carry(es, fro, previous)
            r0 = fro.x.getOwnershipRange()[0]
            c = fro.constraints
            c.values = np.where(np.isin(c.dofs, es.columns.indices("p")), fro.x.array_r[c.dofs - r0], 0.0)
            fro.solve()
            V = sum(float(s[1].sum()) for s in self.samples(es, state.w).values())
        finally:
            c, f = cp.problem.counters, fro.counters  # every solve counts
            c.solves, c.iterations, c.failures = c.solves + f.solves, c.iterations + f.iterations, \
                c.failures + f.failures
            fro.destroy()
        V_old = sum(fs.stored(k) for k in self.hf)
        if V <= V_old:
            return None
        dt = (V - V_old) / Q
        for _ in range(3):
            dt = (V - V_old + sum(self._sources(cp, es, fs, dt).values())) / Q
        return dt

    # -- the step ---------------------------------------------------------------------
    def step(self, geo: Geometry, fs: FluidState, dt_guess: float, active: np.ndarray,
             bounds: timestep.Bounds, previous: tuple | None = None) -> HydraulicStep:
        """Solve the step on ``geo`` at the Δt of the time control (within ``bounds``).
        ``fs`` is not modified; ``previous``: (space, solution) of the previous step,
        the first initial guess; ``active``: per tip of ``geo``, whether it may grow."""
        es = self.space(geo.copy())  # the space keeps the geometry it was solved on
        cp = self.problem(es)
        pb, dtc, state = cp.problem, cp.dt, cp.state
        fronts = self.fronts(geo)
        # how far each crack end moved since the last solved step (the tip speed is advance/Δt)
        advance = {key: abs(f) - abs(fs.fronts[key][-1][1]) for key, f in fronts.items()}
        converged: list[tuple[float, PETSc.Vec]] = []
        leaked = [{}]  # the leak-off of the last solve, per crack
        t_start = time.perf_counter()

        def solve_at(dt: float, depth: int = 0) -> None:
            """Newton at Δt from the converged trial nearest in log Δt (secant predictor
            from the two nearest; the first solve: ``_first_solve``). If Newton fails,
            continue in Δt: solve at the geometric midpoint between that trial and Δt
            first, then retry, up to ``depth`` 4."""
            dtc.value = dt
            leaked[0] = self._sources(cp, es, fs, dt)
            near = sorted(converged, key=lambda c: abs(np.log(c[0] / dt)))
            try:
                if not near:
                    self._first_solve(es, cp, previous)
                else:
                    if len(near) > 1 and near[1][0] != near[0][0]:  # secant predictor in Δt
                        (da, xa), (db, xb) = near[0], near[1]
                        pb.x.waxpy((dt - da) / (db - da), xb - xa, xa)
                    else:
                        near[0][1].copy(pb.x)
                    _solve_globalised(cp)
            except slv.SolveError:
                if not near or depth >= 4:
                    raise
                solve_at(float(np.sqrt(near[0][0] * dt)), depth + 1)
                solve_at(dt, depth + 1)
                return
            converged.append((dt, pb.x.copy()))

        def evaluate_at(dt: float) -> timestep.Trial | None:
            try:
                solve_at(dt)
            except slv.SolveError:
                return None
            t0 = time.perf_counter()
            sifs = self.el.sifs(state)
            state.timings["SIF"] = state.timings.get("SIF", 0.0) + time.perf_counter() - t0
            ratios, speeds = self.tip_ratios(es, state, sifs, dt, advance)
            on = np.asarray(active, bool)
            if on.any():
                i = int(np.argmax(np.where(on, ratios, -np.inf)))
                r, label = float(ratios[i]), f"{i} (crack {es.tips[i].crack}, end {es.tips[i].end})"
            else:
                r, label = 0.0, "none"
            return timestep.Trial(dt, r, label, (sifs, ratios, speeds, leaked[0]))

        def predictor(t: timestep.Trial) -> float | None:
            """Where the ratio would be 1 if it grew with the fracture volume (exact for a
            toughness-dominated tip, K ∝ p ∝ V at fixed length)."""
            V_old = sum(fs.stored(k) for k in self.hf)
            Q = sum(i.schedule.rate(fs.t) for i in self.injections)
            if Q <= 0 or t.ratio <= 0:
                return None
            return ((V_old + Q * t.dt) / t.ratio - V_old) / Q

        try:
            out = None
            if self.control == "mass-balance" and previous is not None and any(a > 0 for a in advance.values()):
                dt_mb = self._mass_balance_dt(es, cp, fs, previous)
                if dt_mb is not None:
                    dt = min(max(dt_mb, bounds.dt_min), bounds.dt_max)
                    trial = evaluate_at(dt)
                    if trial is None and evaluate_at(bounds.dt_min) is not None:
                        trial = evaluate_at(dt)  # continued in Δt from the converged seed at Δt_min
                    if trial is None:
                        raise timestep.SearchError(f"Newton fails at the mass-balance Δt = {dt:.4g} s (and on the "
                                                   f"way from Δt_min = {bounds.dt_min:.4g} s)")
                    why = "mass balance" if dt == dt_mb else \
                        f"mass balance ({dt_mb:.4g} s) limited to [{bounds.dt_min:.4g}, {bounds.dt_max:.4g}] s"
                    if dt > self.search.growth * dt_guess:
                        why += f": Δt ×{dt / dt_guess:.3g}, the advanced fractures hold that much more fluid"
                    out = timestep.Outcome(trial, "mass-balance", why, [trial], [])
            if out is None:
                out = timestep.search(evaluate_at, dt_guess, bounds, self.search, predictor)
        except timestep.SearchError as exc:
            c = pb.counters
            raise slv.SolveError(f"time control: {exc}; {c.failures} Newton failures in {c.solves} solves", 0,
                                 list(pb.history)) from exc
        finally:
            for _, x in converged:
                x.destroy()
        sifs, ratios, speeds, leaked = out.trial.data
        c = pb.counters
        return HydraulicStep(state, sifs, ratios, speeds, out.dt, out.kind, out.reason, self.samples(es, state.w),
                             leaked, c.solves, c.iterations, c.failures, time.perf_counter() - t_start,
                             any(a > 0 for a in advance.values()))

    # -- outputs -------------------------------------------------------------------------
    def injection_rows(self, rec: HydraulicStep, fs: FluidState) -> dict:
        """Per injection point: pressure p_<name> (Pa), aperture w_<name> (m), rate
        Q_<name> (m²/s, at the end of the step) and injected volume V_<name> (m²)."""
        es = rec.es
        row = {}
        for inj in self.injections:
            k = inj.crack
            if k not in self.hf:  # waiting, or propped and drained
                row[f"Q_{inj.name}"], row[f"V_{inj.name}"] = 0.0, fs.injected.get(inj.name, 0.0)
                continue
            s_inj = float(self.sigma(es.geo, k, inj.x[None])[0])
            row[f"p_{inj.name}"] = self.injection_pressure(es, rec.state.problem.x, inj)
            row[f"w_{inj.name}"] = float(aperture_at(rec.samples[k], s_inj, outside=None))
            row[f"Q_{inj.name}"] = inj.schedule.rate(fs.t - 0.5 * rec.dt)
            row[f"V_{inj.name}"] = fs.injected.get(inj.name, 0.0)
        return row

    def balance(self, es: EnrichedSpace, fs: FluidState) -> list[dict]:
        """Per connected fluid network (cracks joined by a shared dof; each propped
        fracture on its own): injected, stored, leaked and drained volumes (m²) and the
        balance error (injected − stored − leaked − drained) relative to the volume
        injected into the network (or, into a network not yet pumped, into all of them).
        The stored volume of a filled natural fracture counts from the aperture it had
        when the fluid entered it (``fill``)."""
        out = []
        total = sum(fs.injected.values())
        comps = (list(es.fluid.components) if es.fluid is not None else []) + [[k] for k in self.propped]
        for comp in comps:
            inj = sum(fs.injected.get(i.name, 0.0) for i in self.injections if i.crack in comp)
            st = sum(fs.stored(k) - fs.joined.get(k, (0.0,))[0] for k in comp)
            lk = sum(fs.leaked.get(k, 0.0) for k in comp)
            dr = sum(fs.drained.get(k, 0.0) for k in comp)
            err = (inj - st - lk - dr) / max(inj if inj > 0 else total, 1e-300)
            out.append({"cracks": comp, "injected": inj, "stored": st, "leaked": lk, "drained": dr,
                        "balance_error": err})
        return out


def aperture_at(samples: Samples, sigma, outside: float | None = 0.0):
    """Aperture (m) at arc length(s) σ, interpolated from a crack's samples; ``outside``
    beyond them (None: the nearest sample's)."""
    s, wq, weights = samples
    if not len(s):
        return np.zeros_like(np.asarray(sigma, float))
    order = np.argsort(s)
    return np.interp(sigma, s[order], (wq / weights)[order], left=outside, right=outside)


def _p_columns(es: EnrichedSpace, dofs) -> np.ndarray:
    """Global indices in the unknowns of ``es`` of the fluid dofs ``dofs`` (any rank's)."""
    return es.columns.to_global("p", es.fluid.column[np.asarray(dofs, dtype=np.int64)])


def _solve_globalised(cp: Coupled) -> None:
    """Plain Newton (the paper's); if it fails, from the same guess: with the l2 line
    search; with the backtracking (bt) line search and damped Newton (step length ½), each
    with 3× the Newton iterations set (60 by default: faces that flip between open and
    closed under the contact penalty make full Newton steps cycle between two iterates,
    shorter steps break the cycle); then a homotopy in the contact ramp: Newton with the ramp rounded
    over ε = 10 w_r … 10⁻³ w_r (``contact.penalty``), each from the last, and at last the
    model's exact ramp. What is solved in the end is always the model's problem."""
    pb = cp.problem
    x0 = pb.x.copy()
    try:
        n = 3 * pb.snes.getTolerances()[3]  # the slower fallbacks get 3× the Newton iterations set
        for kwargs in ({}, {"linesearch": "l2"}, {"linesearch": "bt", "max_it": n}, {"damping": 0.5, "max_it": n}):
            try:
                pb.solve(x0, **kwargs)
                return
            except slv.SolveError as exc:
                error = exc
        x0.copy(pb.x)
        try:
            for eps in np.geomspace(10.0, 1e-3, 5) * cp.w_res.value:
                cp.smooth.value = eps
                pb.solve()
        except slv.SolveError:
            raise error from None
        finally:
            cp.smooth.value = 0.0
        pb.solve()
    finally:
        x0.destroy()


def initial_state(hm: HydraulicModel, geo: Geometry) -> FluidState:
    """A run from closed initial fractures at t = 0: nothing stored, injected or leaked."""
    return FluidState(injected={i.name: 0.0 for i in hm.injections}, leaked={k: 0.0 for k in hm.hf},
                      fronts={key: [(0.0, s)] for key, s in hm.fronts(geo).items()})


def moving_start(hm: HydraulicModel, geo: Geometry, obstacles: adv.Obstacles, increment: float) -> FluidState:
    """Start a run from a fracture already propagating in the viscosity regime, not
    from a closed crack: the HF pumped at t = 0 (one only) holds, on each wing (an
    active tip; l the mean distance of the active tips from the injection point), the
    M-vertex KGD opening of half-length l at its time t0, for the rate Q shared by the
    wings, i.e. a KGD of total rate 2Q/(number of wings) (``analytic.kgd_viscosity_opening``;
    none of it inside a meshed hole), and each active tip is moved ``increment``
    straight on, so that the first step solves a moving tip (``geo`` is changed in
    place). Filling a closed crack with a viscous fluid without a lag would instead
    suck the tips shut while the fluid front crawls towards them. Returns the initial
    ``FluidState``."""
    pumped = [i for i in hm.injections if i.schedule.rate(0.0) > 0]
    if len(pumped) != 1:
        raise ValueError("propagation.start = 'moving': needs exactly one injection pumping at t = 0 "
                         f"(got {len(pumped)})")
    inj = pumped[0]
    k = inj.crack
    mat, f = hm.el.material, hm.fluid
    crack = geo.cracks[k]
    fr = hm.fronts(geo)
    ends = [e for e in (0, 1) if crack.state[e] == "active"]
    if not ends:
        raise ValueError("propagation.start = 'moving': the hydraulic fracture has no active tip")
    l = float(np.mean([abs(fr[(k, e)]) for e in ends]))
    Q = 2.0 * inj.schedule.rate(0.0) / len(ends)
    m = analytic.kgd_viscosity(1.0, mat.E, mat.nu, f.mu, Q)  # l ∝ t^(2/3)
    t0 = float((l / m["l"]) ** 1.5)
    fs = initial_state(hm, geo)
    fs.t = t0
    pts, wts = np.polynomial.legendre.leggauss(4)
    edges = np.linspace(fr[(k, 0)], fr[(k, 1)], 401)
    a, b = edges[:-1, None], edges[1:, None]
    sq = (0.5 * (a + b) + 0.5 * (b - a) * pts).ravel()
    wq = (0.5 * (b - a) * wts).ravel()
    x = crack.point_at(sq + crack.arc_length(hm.origins[k][None])[0])
    inside = np.zeros(len(sq), bool)
    for c, r in hm.el.md.holes:
        inside |= np.hypot(*(x - np.asarray(c)).T) < r
    w = np.where(inside, 0.0, analytic.kgd_viscosity_opening(sq, t0, mat.E, mat.nu, f.mu, Q))
    fs.samples[k] = (sq, w * wq, wq)
    fs.injected[inj.name] = float((w * wq).sum())
    fs.fronts = {key: [(t0, s)] for key, s in fr.items()}
    for tip in geo.tips():
        if tip.crack == k and crack.state[0 if tip.end == 0 else 1] == "active":
            q, event, j = adv.advance(tip.position, tip.direction, 0.0, increment, obstacles, 0.1 * hm.el.bg.hmin)
            adv.grow(geo, tip, q, event, j)
    return fs


def Km(hm: HydraulicModel, geo: Geometry) -> float | None:
    """The dimensionless toughness K_m = K'(E'³μ'Q)^(−¼) of the first injection, for the
    KGD convention Q = the total rate of a two-wing fracture: an injection feeding w
    wings (its crack's active tips) is the two-wing rate 2Q_inj/w (``analytic.kgd_Km``)."""
    pumped = [i for i in hm.injections if max(i.schedule.rates) > 0]
    if not pumped:
        return None
    inj = pumped[0]
    crack = geo.cracks[inj.crack]
    wings = max(sum(crack.state[e] == "active" for e in (0, 1)), 1)
    mat = hm.el.material
    return float(analytic.kgd_Km(mat.E, mat.nu, mat.K_IC, hm.fluid.mu, 2.0 * max(inj.schedule.rates) / wings))
