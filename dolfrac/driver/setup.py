"""From a validated case to the objects of a run: mesh, elastic model, geometry,
obstacles, and (fluid-driven) the hydraulic model with its injection points."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI

from dolfrac import meshing, xfem
from dolfrac.forms.elasticity import Loads, Material
from dolfrac.models.elastic import Constraint, ElasticModel
from dolfrac.propagation import advance as adv
from dolfrac.xfem.geometry import GEOM_TOL, Cavity, Crack

BOUNDARY_NAMES = ("left", "right", "bottom", "top")


class RunError(RuntimeError):
    """A run that could not finish; the message says where, why, and what is on disk."""


@dataclass
class Timer:
    """Accumulated wall time per phase (s)."""

    phases: dict[str, float] = field(default_factory=dict)

    def add(self, name: str, dt: float) -> None:
        self.phases[name] = self.phases.get(name, 0.0) + dt

    def add_all(self, timings: dict[str, float]) -> None:
        for k, v in timings.items():
            self.add(k, v)


@dataclass
class Setup:
    """Everything a run needs, built from a case (or in code): the elastic model, the
    geometry it starts from, what stops a tip, the tip increment (m) and the step limit."""

    model: ElasticModel
    geometry: xfem.Geometry
    obstacles: adv.Obstacles
    increment: float = 0.0
    max_steps: int = 0


def _inside(p, bounds, holes, tol=1e-12) -> bool:
    x0, y0, x1, y1 = bounds
    if not (x0 + tol < p[0] < x1 - tol and y0 + tol < p[1] < y1 - tol):
        return False
    return all(np.hypot(p[0] - c[0], p[1] - c[1]) > r + tol for c, r in holes)


def classify_ends(points: np.ndarray, bounds, holes, cavities: list[Cavity]) -> list[tuple[str, int | None]]:
    """What each end (first, last) of a crack polyline ``points`` (m) is: ("active",
    None), a tip in the rock; ("none", None), a mouth on or outside the outer boundary
    or on or inside a meshed hole; ("penetrated", j), a mouth on the wall of, or inside,
    the level-set cavity j: the crack runs into the cavity (penetration enrichment,
    Eq. (9)), no tip there. "On the wall": |χ_j| within 1e-9 of the cavity's smaller
    semi-axis (``Cavity.levelset``)."""
    out = []
    for p in (points[0], points[-1]):
        if not _inside(p, bounds, holes):
            out.append(("none", None))
            continue
        j = next((j for j, c in enumerate(cavities) if c.levelset(p[None])[0] <= GEOM_TOL * min(c.A, c.B)), None)
        out.append(("active", None) if j is None else ("penetrated", j))
    return out


def crack_geometry(case, bounds, holes, cavities: list[Cavity]) -> xfem.Geometry:
    """The cracks of a case with the state of their ends (``classify_ends``) and the
    cavities: a crack end on or inside a cavity is a penetrated mouth
    (``Geometry.penetrated[(k, end)] = j``, end 0 or −1), never a tip."""
    cracks, penetrated = [], {}
    for k, c in enumerate(case.crack):
        pts = np.asarray(c.points, float)
        ends = classify_ends(pts, bounds, holes, cavities)
        crack = Crack(pts, tip_start=ends[0][0] == "active", tip_end=ends[1][0] == "active", kind=c.kind)
        crack.state = [state for state, _ in ends]
        for end, (state, j) in zip((0, -1), ends):
            if state == "penetrated":
                penetrated[(k, end)] = j
        cracks.append(crack)
    return xfem.Geometry(cracks, list(cavities), penetrated)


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
    loads = Loads(insitu=-np.diag([sxx, syy]) if (sxx or syy) else None,
                  insitu_boundaries=tuple(ids[b] for b in BOUNDARY_NAMES if b in ids),
                  tractions={ids[t.boundary]: tuple(t.value) for t in case.traction},
                  pressures={k: c.pressure for k, c in enumerate(case.crack) if c.kind == "HF" and c.pressure})
    comps = {"fixed": (0, 1), "roller_x": (0,), "roller_y": (1,), "point_fixed": (0, 1),
             "point_roller_x": (0,), "point_roller_y": (1,)}
    cons = [Constraint(comps[b.type], boundary=ids[b.boundary] if b.boundary else None,
                       point=tuple(b.point) if b.point else None) for b in case.bc]
    model = ElasticModel(md, mat, loads, cons, petsc_options=dict(case.solver.petsc_options),
                         prefix=case.solver.prefix, sif_radius=case.numerics.sif_radius,
                         tip_radius_factor=case.numerics.tip_radius_factor)
    cavities = [Cavity(np.asarray(c.center, float), *c.axes, np.radians(c.angle_deg)) for c in case.cavity]
    obstacles = adv.Obstacles(md.bounds, list(md.holes), cavities)
    p = case.propagation
    return Setup(model, crack_geometry(case, md.bounds, md.holes, cavities), obstacles,
                 p.increment if p else 0.0, p.max_steps if (p and case.kind != "static") else 0)


def hydraulic_model(case, setup: Setup):
    """The hydraulic model of a fluid-driven case: every HF crack, fed at the injection
    point (errors name the case field)."""
    from dolfrac.models.hydraulic import Fluid, HydraulicModel, Km
    from dolfrac.models.injection import Injection, Schedule
    from dolfrac.propagation.asymptote import TipCondition
    from dolfrac.propagation.timestep import SearchSettings

    p, f = case.propagation, case.fluid
    inj = np.asarray(case.injection_point(), float)
    geo = setup.geometry
    on = [k for k, c in enumerate(geo.cracks) if c.kind == "HF" and abs(c.signed_distance(inj[None])[0]) < 1e-9]
    if not on:
        raise RunError(f"fluid.injection_point: {inj.tolist()} is not on an HF crack (give a point of a "
                       "[[crack]] polyline)")
    injections = [Injection("inj", tuple(inj), on[0], Schedule.constant(f.Q_inj))]

    def make(kind):
        return HydraulicModel(setup.model, Fluid(f.mu, f.C_L), injections, geo, tip=TipCondition(kind, p.tip_distance),
                              control=p.control, search=SearchSettings(tol=p.dt_tol, accept=max(0.01, p.dt_tol)))

    hm = make("lefm")
    if p.tip_asymptote == "auto":
        return make("lefm" if Km(hm, geo) >= 4 else "universal")
    return make(p.tip_asymptote) if p.tip_asymptote != "lefm" else hm
