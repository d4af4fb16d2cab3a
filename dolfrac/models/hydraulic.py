"""Fluid-driven fracture: the coupled elasticity–lubrication step and its time control.

One step, for the current crack geometry (the tips have just advanced): find the time
increment Δt for which the largest propagation ratio over the active tips is 1
(within ``dt_tol``): K_e/K_IC, or the aperture near the tip over the universal tip
asymptote (``asymptote.TipCondition``). Each trial Δt is one monolithic Newton solve
(SNES) of elasticity (Eq. (5)) + lubrication (Eq. (6)) for [u_std, enriched, p].
Mass is conserved exactly by construction: the old stored volume enters as a vector
on the new fluid nodes computed from samples of the old aperture (the old crack is a
prefix of the new one), so injected = stored + leaked to the solver tolerance.
Arc lengths σ are measured from the injection point (negative towards the first point
of the polyline), so that growth at either end leaves them unchanged.

The Δt search: a first trial at the last Δt, a second where the ratio would be 1 if it
grew with the fracture volume, a bracket (×4), then Illinois regula falsi. Each trial
starts from the nearest converged one (secant predictor); a Newton failure is
approached by continuation in Δt. A ratio that jumps over 1 (a closed tip under shear
that opens) or is above it already as Δt → 0 (a tip that lagged a step) gives a
supercritical step at that Δt (``supercritical`` in the record). The alternative
``control = "mass-balance"`` takes Δt from the global mass balance instead.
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
from dolfrac.forms.lubrication import cubic_law, fluid_terms
from dolfrac.models.elastic import ElasticModel, State
from dolfrac.propagation import advance as adv
from dolfrac.propagation.asymptote import TipCondition, tip_speed, universal_aperture
from dolfrac.propagation.criteria import fluid_driven_sif, kink_angle
from dolfrac.xfem import evaluate, fields
from dolfrac.xfem.geometry import Geometry
from dolfrac.xfem.space import EnrichedSpace


ACCEPT = 0.01  # |ratio − 1| accepted when the search cannot get within dt_tol (the bracket
# has shrunk below 10⁻³ Δt, or 40 iterations)
MAX_FAILURES = 30  # Newton failures allowed in one step's Δt search (continuation included)
SUPERCRITICAL = 1e-3  # after the first step, K_e > K_IC at Δt ≤ this × the guess (the last
# Δt): the step takes that Δt (a tip that lagged a step behind the other one on a mesh
# that is not symmetric grows at once)


def carter_leakoff(C_L: float, t0: np.ndarray, t_n: float, t_np1: float) -> np.ndarray:
    """Leaked volume per unit crack length over [t_n, t_{n+1}] (m) of Eq. (4),
    g_L = 2C_L/√(t − t0), integrated exactly: 4C_L(√(t_{n+1} − t0) − √(t_n − t0)),
    with t − t0 clipped at 0 before the fluid arrives."""
    a = np.sqrt(np.maximum(t_np1 - t0, 0.0))
    b = np.sqrt(np.maximum(t_n - t0, 0.0))
    return 4.0 * C_L * (a - b)


@dataclass(frozen=True)
class Fluid:
    """Newtonian fluid: viscosity μ (Pa·s), injection rate Q_inj (m²/s, into the
    whole fracture), Carter coefficient C_L (m/s^½)."""

    mu: float
    Q_inj: float
    C_L: float = 0.0

    def __post_init__(self):
        if self.mu <= 0:
            raise ValueError(f"fluid.mu: must be > 0 (got {self.mu})")
        if self.Q_inj <= 0:
            raise ValueError(f"fluid.Q_inj: must be > 0 (got {self.Q_inj})")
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


@dataclass
class FluidState:
    """What carries over between steps: time, volumes, the old aperture samples
    (σ_q, w_q·weight_q, weight_q) and the front history (t, σ_front) of each crack end."""

    t: float = 0.0
    injected: float = 0.0
    leaked: float = 0.0
    samples: tuple[np.ndarray, np.ndarray, np.ndarray] = (np.empty(0), np.empty(0), np.empty(0))
    fronts: dict = field(default_factory=dict)  # end (0/1) -> list[(t, σ)]

    @classmethod
    def holding(cls, hm: HydraulicModel, geo: Geometry, t: float, aperture) -> FluidState:
        """A fracture that already holds fluid at time t (s), with the aperture
        ``aperture(σ)`` (m) along the HF (σ from the injection point; none inside a
        meshed hole), all of it injected, none leaked: the initial state of a run
        that starts from a known solution (``moving_start``)."""
        fr = hm.fronts(geo)
        pts, wts = np.polynomial.legendre.leggauss(4)
        edges = np.linspace(fr[0], fr[1], 401)
        a, b = edges[:-1, None], edges[1:, None]
        sq = (0.5 * (a + b) + 0.5 * (b - a) * pts).ravel()
        wq = (0.5 * (b - a) * wts).ravel()
        crack = geo.cracks[hm.k]
        x = crack.point_at(sq + crack.arc_length(hm.injection[None])[0])
        inside = np.zeros(len(sq), bool)
        for c, r in hm.el.md.holes:
            inside |= np.hypot(*(x - np.asarray(c)).T) < r
        wwq = np.where(inside, 0.0, np.asarray(aperture(sq), float)) * wq
        return cls(t=t, injected=float(wwq.sum()), samples=(sq, wwq, wq),
                   fronts={e: [(t, f)] for e, f in fr.items()})

    def arrival(self, sigma: np.ndarray, t_new: float, front_new: dict) -> np.ndarray:
        """t0(σ): when the fluid front passed σ (0 inside the initial crack); the
        front moves at constant speed during the current step to ``front_new``."""
        t0 = np.zeros_like(sigma)
        for end, hist in self.fronts.items():
            ts = np.array([h[0] for h in hist] + [t_new])
            ss = np.abs(np.array([h[1] for h in hist] + [front_new[end]]))
            side = sigma < 0 if end == 0 else sigma >= 0
            t0[side] = np.interp(np.abs(sigma[side]), ss, ts, left=0.0, right=t_new)
        return t0


class HydraulicModel:
    """Elasticity + lubrication on one HF (crack ``crack``) fed at ``injection`` (m).

    ``penalty`` k_N (Pa/m) of the face contact (default 100 E'/h_min);
    ``residual_aperture`` w_r (m) of closed walls in the flow law
    (``lubrication.hydraulic_aperture``); ``stabilization`` β of the pressure
    stabilisation β h³/E' (``lubrication.fluid_terms``); ``tip``: the propagation
    condition (``asymptote.TipCondition``); ``dt_tol``: the |ratio − 1| aimed at (up to
    ``ACCEPT`` is accepted where the ratio is not resolved finer);
    ``control``: ``"toughness"`` (Δt for which the tips are critical) or
    ``"mass-balance"`` (every active tip advances each step, Δt from the global mass
    balance, ``_mass_balance_dt``; the first step, the breakdown of the initial
    crack, still by the tip condition).
    """

    def __init__(self, elastic: ElasticModel, fluid: Fluid, crack: int, injection, penalty: float | None = None,
                 law=cubic_law, dt_tol: float = 0.003, options: dict | None = None,
                 residual_aperture: float = 1e-7, stabilization: float = 10.0,
                 tip: TipCondition = TipCondition(), control: str = "toughness"):
        self.el, self.fluid, self.k, self.injection = elastic, fluid, crack, np.asarray(injection, float)
        self.law, self.dt_tol, self.tip = law, dt_tol, tip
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
        # plain Newton (the paper's); with the pressure scaled (``EnrichedSpace.pressure``)
        # the step test Eq. (14) is meaningful; globalised by continuation in Δt (``step``)
        self.options = {"snes_rtol": 1e-12, "snes_atol": 0.0, "snes_stol": 1e-8, "snes_max_it": 20,
                        "snes_divergence_tolerance": 1e6, "snes_linesearch_type": "basic",
                        **(options or {})}
        self.gauss = basix.make_quadrature(basix.CellType.interval, 4)

    # -- one geometry -------------------------------------------------------------
    def space(self, geo: Geometry) -> EnrichedSpace:
        m = self.el
        return EnrichedSpace(m.bg, geo, opts=m.cut_options, quadrature_degree=m.quadrature_degree,
                                 tip_radius_factor=m.tip_radius_factor, pressure=True,
                                 fluid_points=[(self.k, self.injection)], pressure_scale=m.material.E_prime,
                                 holes=m.md.holes)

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
        F_fluid = fluid_terms(es, w, ufl.TestFunction(es.W), dS, dt, fem.Constant(cm, self.fluid.mu),
                              fem.Constant(cm, self.penalty), self.law, w_res,
                              stab=fem.Constant(cm, self.stabilization * m.bg.hmin**3 / m.material.E_prime))
        held = m.constrained_dofs(es)
        if frozen_pressure:
            held = np.union1d(held, es.columns.owned("p"))
        F_cut, F_fluid = m.with_face_terms(F_bg, u_bg, F_cut, w, F_fluid)
        source = es.P.createVecRight()
        pb = slv.EnrichedProblem(es, F_bg, F_cut, u_bg, w, petsc_options_prefix=m.prefix + "hf_", F_faces=F_fluid,
                                 source=source, column_loads=self._wellbore_wall(es),
                                 constraints=slv.Constraints(held), petsc_options={**self.options, **m.petsc_options})
        return Coupled(pb, State(es, u_bg, w, pb, m.sigma_bg, sigma_cut), dt, w_res, source)

    def _wellbore_wall(self, es) -> tuple[slv.ColumnLoad, ...]:
        """A meshed wellbore the HF runs through: its wall carries the wellbore
        pressure p_w (the lumped fluid dof at the injection point, see
        ``fluid.FluidNetwork``): F += p_w ∫_wall n·δu ds (traction −p_w n)."""
        wall = self.el.md.boundary_ids.get("wellbore")
        holes = self.el.md.holes
        if wall is None or not any(np.hypot(*(self.injection - np.asarray(c))) < r for c, r in holes):
            return ()
        bg = es.bg
        j = es.comm.bcast(self._injection_column(es) if es.comm.rank == 0 else 0)
        ds_bg = ufl.Measure("ds", domain=bg.mesh, subdomain_data=es.imesh.std_facet_tags,
                            metadata={"quadrature_degree": 2})
        _, ds, _ = el.cut_measures(es)
        L_bg = ufl.dot(ufl.FacetNormal(bg.mesh), ufl.TestFunction(bg.V)) * ds_bg(wall)
        L_cut = ufl.dot(ufl.FacetNormal(es.cmesh), fields.facet_displacement(es, ufl.TestFunction(es.W), None,
                                                                             boundary=True)) * ds(wall)
        return (slv.ColumnLoad(j, L_bg, L_cut, es.pressure_scale),)

    def sigma(self, geo: Geometry, x: np.ndarray) -> np.ndarray:
        """Arc length σ (m) of points x on the HF from the injection point."""
        c = geo.cracks[self.k]
        return c.arc_length(x) - c.arc_length(self.injection[None])[0]

    def fronts(self, geo: Geometry) -> dict:
        """σ of the two ends of the HF polyline."""
        c = geo.cracks[self.k]
        return {0: float(self.sigma(geo, c.points[:1])[0]), 1: float(self.sigma(geo, c.points[-1:])[0])}

    def _injection_column(self, es: EnrichedSpace) -> int:
        """Global column of the fluid dof at the injection point (rank 0 owns it)."""
        fl = es.fluid
        inj = int(np.argmin(np.abs(self.sigma(es.geo, fl.node_x(self.k)))))
        return int(es.columns.indices("p")[fl.dof[self.k][inj]])

    def _sources(self, cp: Coupled, es, fs: FluidState, dt: float) -> float:
        """rhs_extra ← S·(−∫ q w_n + ∫ q ΔL − q(0) Q Δt) on the fluid dofs; returns the
        leaked volume of the trial step."""
        fl = es.fluid
        k = self.k
        sig_nodes = self.sigma(es.geo, fl.node_x(k))
        order = np.argsort(sig_nodes)
        assert np.all(order == np.arange(len(order))), "fluid nodes out of order"
        shift = sig_nodes[0] - fl.s[k][0]  # σ = s + shift
        old_s = fs.samples[0] - shift
        b_old = fl.hat_integrals(k, old_s, fs.samples[1])
        leak = np.zeros_like(b_old)
        leaked = 0.0
        if self.fluid.C_L > 0:
            pts, wts = self.gauss
            s = fl.s[k]
            a, b = s[:-1], s[1:]
            sq = (a[:, None] + (b - a)[:, None] * pts[None, :, 0]).ravel()
            wq = ((b - a)[:, None] * wts[None, :]).ravel()
            t0 = fs.arrival(sq + shift, fs.t + dt, self.fronts(es.geo))
            # no more than the old aperture can leak: nothing from closed or dry parts
            w_old = self.aperture_at(fs.samples, sq + shift) if len(fs.samples[0]) else np.zeros_like(sq)
            dl = np.minimum(carter_leakoff(self.fluid.C_L, t0, fs.t, fs.t + dt), np.maximum(w_old, 0.0)) * wq
            leak = fl.hat_integrals(k, sq, dl)
            leaked = float(dl.sum())
        vals = -b_old + leak
        inj = int(np.argmin(np.abs(sig_nodes)))
        vals[inj] -= self.fluid.Q_inj * dt
        vals *= es.pressure_scale  # the fluid rows are scaled with the pressure (es.pressure)
        v = cp.source
        v.zeroEntries()
        if es.comm.rank == 0:
            dofs, vals = fl.to_dofs(k, vals)
            v.setValues(es.columns.indices("p")[dofs].astype(PETSc.IntType), vals)
        v.assemble()
        return leaked

    def opening_samples(self, es: EnrichedSpace, w: fem.Function) -> tuple[np.ndarray, ...]:
        """(σ_q, w_q·weight_q, weight_q) at the Gauss points of every HF facet of crack
        k on this rank, gathered to all ranks; Σ w_q·weight_q = fracture volume (m²)."""
        cm = es.cmesh
        crack = es.geo.cracks[self.k]
        f = es.imesh.crack_facets[self.k]
        pts, wts = self.gauss
        if len(f):
            f2c = cm.topology.connectivity(1, 2)
            cells = np.stack([f2c.array[f2c.offsets[f]], f2c.array[f2c.offsets[f] + 1]], axis=1)
            X = cm.geometry.x[:, :2]
            from dolfinx import mesh as dmesh

            gv = dmesh.entities_to_geometry(cm, 1, f.astype(np.int32))
            a, b = X[gv[:, 0]], X[gv[:, 1]]
            xq = a[:, None] + (b - a)[:, None] * pts[None, :, 0, None]  # (nf, nq, 2)
            L = np.linalg.norm(b - a, axis=1)
            vx = X[cm.geometry.dofmaps[0]]
            us = []
            for j in range(2):
                c = np.repeat(cells[:, j], len(pts))
                cen = vx[c].mean(axis=1)
                x = xq.reshape(-1, 2)
                xin = x + 1e-9 * (cen - x)
                u, _ = evaluate.in_cells(es, w, c, xin)
                side = crack.signed_distance(cen) > 0
                us.append((u, side))
            (u0, s0), (u1, _) = us
            _, n = crack.signed_distance_gradient(xq.reshape(-1, 2))
            jump = np.where(s0[:, None], u0 - u1, u1 - u0)
            weights = (L[:, None] * wts[None, :]).ravel()
            wq = np.einsum("ij,ij->i", jump, n) * weights
            sq = self.sigma(es.geo, xq.reshape(-1, 2))
        else:
            wq, sq, weights = np.empty(0), np.empty(0), np.empty(0)
        comm = es.comm
        return tuple(np.concatenate(comm.allgather(a)) for a in (sq, wq, weights))

    @staticmethod
    def aperture_at(samples, sigma, outside: float | None = 0.0):
        """Aperture (m) at arc length(s) σ from the injection point, interpolated from
        ``opening_samples``; ``outside`` beyond them (None: the nearest sample's)."""
        s, wq, weights = samples
        order = np.argsort(s)
        return np.interp(sigma, s[order], (wq / weights)[order], left=outside, right=outside)

    def injection_pressure(self, es: EnrichedSpace, x: PETSc.Vec) -> float:
        val = es.pressure_scale * float(x.getValue(self._injection_column(es))) if es.comm.rank == 0 else 0.0
        return es.comm.bcast(val, root=0)

    def tip_ratios(self, es: EnrichedSpace, state: State, sifs: list[dict], dt: float,
                   advance: dict) -> tuple[np.ndarray, np.ndarray]:
        """The propagation ratio of every tip of ``es`` (1: critical, see
        ``asymptote.TipCondition``) and, for the universal condition, the tip speed
        (m/s) the aperture near each tip stands for (``asymptote.tip_speed``; NaN for
        LEFM); ``advance`` (m) per crack end (0/1) over the step."""
        mat = self.el.material
        Ke = fluid_driven_sif([s["KI"] for s in sifs], [s["KII"] for s in sifs])
        if self.tip.kind == "lefm":
            return Ke / mat.K_IC, np.full(len(Ke), np.nan)
        samples = self.opening_samples(es, state.w)
        fronts = self.fronts(es.geo)
        ratios, speeds = np.zeros(len(es.tips)), np.zeros(len(es.tips))
        args = (mat.E_prime, mat.K_IC, self.fluid.mu, self.fluid.C_L)
        for t, tip in enumerate(es.tips):
            e = 0 if tip.end == 0 else 1
            s_star = min(self.tip.distance * es.tip_h[t], 0.5 * abs(fronts[e]))
            w_h = float(self.aperture_at(samples, fronts[e] + (s_star if e == 0 else -s_star)))
            # critical in LEFM too (w_a ≥ the LEFM aperture): a tip shut by the confining
            # stress (K_I ≤ 0) does not grow however open the crack behind it is
            w_a = universal_aperture(s_star, advance.get(e, 0.0) / dt, *args)
            ratios[t] = min(w_h / w_a, Ke[t] / mat.K_IC)
            speeds[t] = tip_speed(w_h, s_star, *args) if Ke[t] > 0 else 0.0
        return ratios, speeds

    def advances(self, rec: dict, active: np.ndarray, increment: float) -> np.ndarray:
        """How far (m) each tip of a solved step advances next. Mass-balance control:
        ``increment`` for every active tip. LEFM: ``increment`` for the critical tip
        and every active tip within 1 % of critical. Universal: in proportion to the
        tip speeds, the fastest tip by ``increment`` (tips slower than 10 % of it
        stay), so that tips moving together keep moving together; until a tip has
        moved (no speed yet), as LEFM."""
        r, V = rec["tip_ratios"], rec["tip_speeds"]
        if self.control == "mass-balance":
            return np.where(active, increment, 0.0)
        # the critical tip (within dt_tol of 1 by the Δt search) and any within 1 % of 1
        grow = active & (r >= min(1 - 1e-2, np.max(np.where(active, r, -np.inf))))
        if self.tip.kind == "lefm" or not np.any(active & (V > 0)) or not rec["moved"]:
            return np.where(grow, increment, 0.0)
        frac = np.where(active, V, 0.0) / np.max(np.where(active, V, 0.0))
        return np.where(frac >= 0.1, increment * frac, 0.0)

    # -- the time control -----------------------------------------------------------
    def _carry(self, es, pb, previous) -> None:
        """pb.x ← the previous step's solution ``previous`` = (space, x, σ of its fluid
        nodes) carried over (``EnrichedSpace.transfer``, the pressure interpolated in σ,
        held at its end values beyond them)."""
        old, x_old, sigma_old = previous
        es.transfer(old, x_old, pb.x)
        if es.comm.rank == 0:
            fo, fn = old.fluid, es.fluid
            p_old = x_old.getValues(old.columns.indices("p")[fo.dof[self.k]].astype(PETSc.IntType))
            p = np.interp(self.sigma(es.geo, fn.node_x(self.k)), sigma_old, p_old)
            pb.x.setValues(es.columns.indices("p")[fn.dof[self.k]].astype(PETSc.IntType), p)
        pb.x.assemble()

    def _first_solve(self, es, cp: Coupled, previous) -> None:
        """The first Newton solve on a space (Δt set): from the previous step's
        solution carried over (``_carry``), else, or if that fails, from a closed crack
        by a homotopy in the residual aperture, from 10⁻³ h_min down to its value."""
        pb = cp.problem
        if previous is not None:
            self._carry(es, pb, previous)
            try:
                pb.solve()
                return
            except slv.SolveError:
                pass
        pb.x.zeroEntries()
        try:
            for w_r in np.geomspace(1e-3 * self.el.bg.hmin, self.residual_aperture, 4)[:-1]:
                cp.w_res.value = w_r
                pb.solve()
        finally:
            cp.w_res.value = self.residual_aperture
        _solve_globalised(pb)

    def _mass_balance_dt(self, es, cp: Coupled, fs: FluidState, previous) -> float:
        """Δt of the mass-balance control: the time to inject what the new geometry
        holds at the previous step's pressure, Δt = (V(p_n) − V_n + ΔL(Δt))/Q_inj
        (fixed point in the leak-off), V(p_n) from elasticity with the pressure frozen
        at p_n carried over (``_carry``)."""
        frozen = self.problem(es, frozen_pressure=True)
        fro, state = frozen.problem, frozen.state
        try:
            self._carry(es, fro, previous)
            r0 = fro.x.getOwnershipRange()[0]
            c = fro.constraints
            c.values = np.where(np.isin(c.dofs, es.columns.indices("p")), fro.x.array_r[c.dofs - r0], 0.0)
            fro.solve()
            V = float(self.opening_samples(es, state.w)[1].sum())
        finally:
            fro.destroy()
        V_old, Q = float(fs.samples[1].sum()), self.fluid.Q_inj
        if V <= V_old:
            raise slv.SolveError(f"mass-balance control: the advanced fracture holds {V:.4g} m² at the previous "
                                 f"pressure, not more than the {V_old:.4g} m² already stored", 0, [])
        dt = (V - V_old) / Q
        for _ in range(3):
            dt = (V - V_old + self._sources(cp, es, fs, dt)) / Q
        return dt

    def step(self, geo: Geometry, fs: FluidState, dt_guess: float, active: list[bool],
             previous: tuple | None = None) -> dict:
        """Solve the step at the critical Δt. Returns a record with the state, its SIFs,
        the tip ratios, Δt, the Newton counts and the volumes; ``fs`` is not modified.
        ``previous``: (space, solution, σ of its fluid nodes) of the previous step, the
        first initial guess."""
        es = self.space(geo)
        cp = self.problem(es)
        pb, dtc, state = cp.problem, cp.dt, cp.state
        trials = []
        # how far each crack end moved since the last solved step (the tip speed is advance/Δt)
        advance = {e: abs(f) - abs(fs.fronts[e][-1][1]) for e, f in self.fronts(geo).items()}

        failures = []

        def solve_at(dt: float, depth: int = 0) -> None:
            """Newton at Δt from the converged trial nearest in log Δt (secant predictor
            from the two nearest; the first solve: ``_first_solve``). If Newton fails,
            continue in Δt: solve at the geometric midpoint between that trial and Δt
            first (a genuine trial too), then retry, up to ``depth`` 4."""
            dtc.value = dt
            leaked = self._sources(cp, es, fs, dt)
            good = sorted(trials, key=lambda t: abs(np.log(t["dt"] / dt)))
            near = good[0] if good else None
            try:
                if near is None:
                    self._first_solve(es, cp, previous)
                else:
                    if len(good) > 1 and good[1]["dt"] != near["dt"]:  # secant predictor in Δt
                        a, b = near, good[1]
                        pb.x.waxpy((dt - a["dt"]) / (b["dt"] - a["dt"]), b["x"] - a["x"], a["x"])
                    else:
                        near["x"].copy(pb.x)
                    _solve_globalised(pb)
            except slv.SolveError as exc:
                failures.append({"dt": dt, "error": str(exc), "residuals": exc.history[-5:]})
                if len(failures) > MAX_FAILURES:
                    raise slv.SolveError(f"{len(failures)} Newton failures in the Δt search (last at Δt = "
                                         f"{dt:.4g} s: {exc})", exc.reason, exc.history) from exc
                if near is None or depth >= 4:
                    raise
                solve_at(float(np.sqrt(near["dt"] * dt)), depth + 1)
                solve_at(dt, depth + 1)
                return
            t0 = time.perf_counter()
            sifs = self.el.sifs(state)
            state.timings["SIF"] = state.timings.get("SIF", 0.0) + time.perf_counter() - t0
            tr, speeds = self.tip_ratios(es, state, sifs, dt, advance)
            r = float(np.max(np.where(active, tr, -np.inf))) if any(active) else 0.0
            trials.append({"dt": dt, "ratio": r, "newton": pb.snes.getIterationNumber(), "leaked": leaked,
                           "sifs": sifs, "tip_ratios": tr, "tip_speeds": speeds, "x": pb.x.copy()})

        def ratio(dt: float) -> float | None:
            """The largest tip ratio − 1 at Δt, None if Newton fails even with continuation."""
            try:
                solve_at(dt)
            except slv.SolveError:
                if len(failures) > MAX_FAILURES:
                    raise
                return None
            return trials[-1]["ratio"] - 1.0

        def no_step(why: str):
            last = failures[-1] if failures else {"dt": dt_guess, "error": "none", "residuals": []}
            return slv.SolveError(f"{why}; {len(failures)} Newton failures in the Δt search (last at Δt = "
                                  f"{last['dt']:.4g} s: {last['error']})", 0, last["residuals"])

        t0 = time.perf_counter()
        if self.control == "mass-balance" and previous is not None:
            # fixed increment, Δt from the global mass balance, K_IC unused
            solve_at(self._mass_balance_dt(es, cp, fs, previous))
            return self._record(es, pb, state, trials[-1], trials, failures, False, advance, t0)
        # 1. a first converged trial: the guess, cut by 4 until Newton converges
        dt, f = dt_guess, ratio(dt_guess)
        while f is None:
            dt /= 4.0
            if dt < 1e-12 * dt_guess:
                raise no_step("no trial Δt converged")
            f = ratio(dt)
        lo, hi = (dt, None) if f < 0 else (None, dt)
        f_lo = f_hi = f
        # 2. the bracket: first where the ratio would be 1 if it grew with the fracture
        #    volume (exact for a toughness-dominated tip, K ∝ p ∝ V at fixed length),
        #    then ×4 (÷4) from the converged end; a trial that fails even with
        #    continuation is retried nearer to it
        V_old, Q = float(fs.samples[1].sum()), self.fluid.Q_inj
        if abs(f) > self.dt_tol and f > -1:
            dt_v = ((V_old + Q * dt) / (f + 1.0) - V_old) / Q
            if dt / 16 < dt_v < 16 * dt:
                f_v = ratio(dt_v)
                if f_v is not None and f_v < 0 and (lo is None or dt_v > lo):
                    lo, f_lo = dt_v, f_v
                elif f_v is not None and f_v >= 0 and (hi is None or dt_v < hi):
                    hi, f_hi = dt_v, f_v
        def found() -> bool:
            return abs(min(trials, key=lambda r: abs(r["ratio"] - 1.0))["ratio"] - 1.0) <= self.dt_tol

        factor, n = 4.0, 0
        while (lo is None or hi is None) and not found():
            if lo is None and previous is not None and hi <= SUPERCRITICAL * dt_guess:
                break  # K_e > K_IC already as Δt → 0: the tip grows at once (accepted below)
            n += 1
            if n > 30:
                end = (f"tip ratio {f_lo + 1:.3g} at Δt = {lo:.3g} s" if hi is None
                       else f"tip ratio {f_hi + 1:.3g} at Δt = {hi:.3g} s")
                raise no_step(f"no Δt brackets a critical tip ({self.tip.kind} condition; {end})")
            dt = lo * factor if hi is None else hi / factor
            f = ratio(dt)
            if f is None:
                factor = np.sqrt(factor)
                if factor < 1.01:
                    raise no_step("the Δt bracket cannot be extended")
            elif f < 0:
                lo, f_lo = dt, f
            else:
                hi, f_hi = dt, f
        # 3. Illinois (regula falsi) on Δt
        it, limit = 0, max(ACCEPT, self.dt_tol)
        best = min(trials, key=lambda r: abs(r["ratio"] - 1.0))
        supercritical = lo is None and not found()
        if supercritical:
            best = min(trials, key=lambda r: r["dt"])
        while not supercritical and abs(best["ratio"] - 1.0) > self.dt_tol and it < 40:
            # a tip shut at lo (ratio 0) opens inside the bracket, where the ratio jumps: bisect
            shut = next(t["ratio"] for t in trials if t["dt"] == lo) <= 0.0
            dt = hi - f_hi * (hi - lo) / (f_hi - f_lo) if f_hi != f_lo and not shut else 0.5 * (lo + hi)
            if not (lo < dt < hi):
                dt = 0.5 * (lo + hi)
            f = ratio(dt)
            if f is None:
                f = ratio(0.5 * (lo + hi))
                if f is None:
                    raise no_step(f"Newton fails inside the bracket [{lo:.4g}, {hi:.4g}] s")
                dt = trials[-1]["dt"]
            if f > 0:
                hi, f_hi = dt, f
                f_lo *= 0.5
            else:
                lo, f_lo = dt, f
                f_hi *= 0.5
            best = min(trials, key=lambda r: abs(r["ratio"] - 1.0))
            it += 1
            err = abs(best["ratio"] - 1.0)
            if hi - lo <= 1e-3 * hi and err <= limit:
                break  # the ratio is as close to 1 as the solve resolves it
            if hi - lo <= (1e-4 if shut else 1e-6) * hi and err > self.dt_tol:
                # the ratio jumps over 1: a closed tip under shear (K_II ≠ 0) opens at Δt = hi
                supercritical = True
                best = next(t for t in trials if t["dt"] == hi)
        if not supercritical and abs(best["ratio"] - 1.0) > limit:
            raise slv.SolveError(f"Δt search did not reach a critical tip within {limit:.1%} "
                                 f"(best ratio {best['ratio']:.4f}, {self.tip.kind} condition)", 0, [])
        # re-solve at the best Δt if it is not the last trial (fields must match)
        if best is not trials[-1]:
            ratio(best["dt"])
            best = trials[-1]
        return self._record(es, pb, state, best, trials, failures, supercritical, advance, t0)

    def _record(self, es, pb, state, best, trials, failures, supercritical, advance, t0) -> dict:
        samples = self.opening_samples(es, state.w)
        volume = float(samples[1].sum())
        w_inj = float(self.aperture_at(samples, 0.0, outside=None))  # at a crack mouth: the first sample
        return {"state": state, "es": es, "dt": best["dt"], "sifs": best["sifs"], "ratio": best["ratio"],
                "tip_ratios": best["tip_ratios"], "tip_speeds": best["tip_speeds"],
                "moved": any(a > 0 for a in advance.values()),
                "supercritical": supercritical, "fluid_sigma": self.sigma(es.geo, es.fluid.node_x(self.k)),
                "trials": len(trials) + len(failures), "failures": failures,
                "newton": [t["newton"] for t in trials], "leaked": best["leaked"],
                "samples": samples, "volume": volume, "p_inj": self.injection_pressure(es, pb.x), "w_inj": w_inj,
                "search_time": time.perf_counter() - t0}


def _solve_globalised(pb: slv.EnrichedProblem) -> None:
    """Plain Newton (the paper's); if it fails, once more from the same guess with the
    l2 line search (a face that flips between open and closed under the contact
    penalty can make plain Newton cycle)."""
    x0 = pb.x.copy()
    try:
        pb.solve()
    except slv.SolveError:
        pb.solve(x0, linesearch="l2")
    finally:
        x0.destroy()


LOCAL_SYMMETRY = 0.1  # |K_II|/K_I after a kink above which a K_II of flipped sign is corrected


def _local_symmetry(hm: HydraulicModel, geo: Geometry, rec: dict, kinks: dict, obstacles) -> bool:
    """The principle of local symmetry over a finite increment: a tip whose K_II
    changed sign after its last kink α (and is still above ``LOCAL_SYMMETRY`` K_I)
    overshot the curving path. K_II varies about linearly with the kink angle, from
    K_II,prev at α = 0 (the straight continuation sees about the same field) to
    K_II at α, so K_II = 0 at α* = α K_II,prev/(K_II,prev − K_II): the last segment is
    turned to α* about its start (same length). ``kinks``: end → (α, K_II,prev,
    start, direction, length) of the last advance. Returns whether a tip moved."""
    crack, moved = geo.cracks[hm.k], False
    for t, tip in enumerate(rec["es"].tips):
        e = 0 if tip.end == 0 else 1
        s = rec["sifs"][t]
        if e not in kinks or s["KI"] <= 0:
            continue
        alpha, KII_prev, start, direction, length = kinks[e]
        if s["KII"] * KII_prev >= 0 or abs(s["KII"]) <= LOCAL_SYMMETRY * s["KI"]:
            continue
        a_star = alpha * KII_prev / (KII_prev - s["KII"])
        q, event, _ = adv.advance(start, direction, a_star, length, obstacles, 0.1 * rec["es"].tip_h[t])
        if event == "active":
            crack.points[0 if e == 0 else -1] = q
            moved = True
    return moved


def moving_start(hm: HydraulicModel, geo: Geometry, obstacles: adv.Obstacles, increment: float) -> FluidState:
    """Start a run from a fracture already propagating in the viscosity regime, not
    from a closed crack: each wing of the HF (an active tip; l the mean distance of the
    active tips from the injection point) holds the M-vertex KGD opening of half-length
    l at its time t0, for the rate Q_inj shared by the wings, i.e. a KGD of total rate
    2Q_inj/(number of wings) (``analytic.kgd_viscosity_opening``; none of it inside a
    meshed hole), and each active tip is moved ``increment`` straight on, so that the
    first step solves a moving tip (``geo`` is changed in place). Filling a closed
    crack with a viscous fluid without a lag would instead suck the tips shut while the
    fluid front crawls towards them. Returns the initial ``FluidState``."""
    mat, f = hm.el.material, hm.fluid
    crack = geo.cracks[hm.k]
    fronts = [abs(s) for e, s in hm.fronts(geo).items() if crack.state[e] == "active"]
    if not fronts:
        raise ValueError("propagation.start = 'moving': the hydraulic fracture has no active tip")
    l = float(np.mean(fronts))
    Q = 2.0 * f.Q_inj / len(fronts)
    m = analytic.kgd_viscosity(1.0, mat.E, mat.nu, f.mu, Q)  # l ∝ t^(2/3)
    t0 = float((l / m["l"]) ** 1.5)
    fs = FluidState.holding(hm, geo, t0, lambda s: analytic.kgd_viscosity_opening(s, t0, mat.E, mat.nu, f.mu, Q))
    for tip in geo.tips():
        e = 0 if tip.end == 0 else 1
        if tip.crack == hm.k and crack.state[e] == "active":
            q, event, j = adv.advance(tip.position, tip.direction, 0.0, increment, obstacles, 0.1 * hm.el.bg.hmin)
            adv.grow(geo, tip, q, event, j)
    return fs


def propagate(hm: HydraulicModel, geo: Geometry, obstacles: adv.Obstacles, increment: float, steps: int,
              dt0: float = 1.0, on_step=None, fs: FluidState | None = None) -> list[dict]:
    """The fluid-driven growth loop: at every step the critical Δt (``step``), then
    the tips advance in their kink directions (by ``increment``, or in proportion to
    their speeds: ``HydraulicModel.advances``; cut at a cavity, the boundary or a
    meshed hole); a kink that overshot is corrected once by re-solving the step
    (``_local_symmetry``). Returns one record per step (time, Δt, half-lengths,
    injection pressure and aperture, volumes, the volume-balance error, Newton
    counts, the kink corrections so far); ``on_step(step, rec, row)`` sees every
    step and stops the run by returning True.
    ``fs``: the initial fluid state (default: an empty crack at t = 0)."""
    if fs is None:
        fs = FluidState(fronts={e: [(0.0, s)] for e, s in hm.fronts(geo).items()})
    crack = geo.cracks[hm.k]
    dt, out, previous, kinks, corrected = dt0, [], None, {}, 0
    for step in range(steps + 1):
        ends = [e for e, flag in ((0, crack.tip_start), (1, crack.tip_end)) if flag]
        active = [crack.state[e] == "active" for e in ends]
        rec = hm.step(geo, fs, dt, active, previous)
        if kinks and _local_symmetry(hm, geo, rec, kinks, obstacles):
            rec["state"].problem.destroy()
            rec = hm.step(geo, fs, dt, active, previous)
            corrected += 1
        dt = rec["dt"]
        fs.t += dt
        fs.injected += hm.fluid.Q_inj * dt
        fs.leaked += rec["leaked"]
        fs.samples = rec["samples"]
        row = {"step": step, "t": fs.t, "dt": dt, "length": crack.length, "p_inj": rec["p_inj"],
               "w_inj": rec["w_inj"], "injected": fs.injected, "stored": rec["volume"], "leaked": fs.leaked,
               "balance_error": (fs.injected - rec["volume"] - fs.leaked) / fs.injected,
               "tip_ratio": rec["ratio"], "dt_trials": rec["trials"], "newton": sum(rec["newton"]),
               "search_time": rec["search_time"], "kink_corrections": corrected}
        out.append(row)
        stop = on_step is not None and bool(on_step(step, rec, row))
        if step == steps or stop:
            rec["state"].problem.destroy()
            break
        for e, s in hm.fronts(geo).items():  # the fronts of the solved geometry at the solved time
            fs.fronts[e].append((fs.t, s))
        tips = rec["es"].tips
        on = np.array([crack.state[0 if tip.end == 0 else 1] == "active" for tip in tips])
        kinks = {}
        for t, da in enumerate(hm.advances(rec, on, increment)):
            if da <= 0:
                continue
            s, tip = rec["sifs"][t], tips[t]
            alpha = float(kink_angle(s["KI"], s["KII"]))
            q, event, j = adv.advance(tip.position, tip.direction, alpha, da, obstacles,
                                       overshoot=0.1 * rec["es"].tip_h[t])
            adv.grow(geo, tip, q, event, j)
            if event == "active":
                kinks[0 if tip.end == 0 else 1] = (alpha, s["KII"], tip.position, tip.direction, da)
        previous = (rec["es"], rec["state"].problem.x.copy(), rec["fluid_sigma"])
        rec["state"].problem.destroy()
        if not any(crack.state[e] == "active" for e in (0, 1)):
            break
    return out
