"""From a validated case to the objects of a run: mesh, elastic model (its loads:
tractions and pressures on any boundary, meshed holes' walls included, and point
forces; its constraints), geometry, obstacles, probes, and (fluid-driven) the
hydraulic model with its injection points."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI

from dolfrac import meshing, xfem
from dolfrac.forms.contact import HF_TANGENTIAL_FRACTION, ContactLaws, ContactParameters
from dolfrac.forms.elasticity import Loads, Material
from dolfrac.models.elastic import Constraint, ElasticModel
from dolfrac.probes import Probe
from dolfrac.propagation import advance as adv
from dolfrac.xfem.cut import CutOptions
from dolfrac.xfem.geometry import GEOM_TOL, Cavity, Crack, close_t_ends

BOUNDARY_NAMES = ("left", "right", "bottom", "top")
HF_PENALTY_FACTOR = 100.0  # default normal penalty of closed HF faces: k_N = 100 E'/h_min (Pa/m)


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
    """Everything a run needs, built from a case (or in code): the elastic model (with
    the contact laws of the crack faces, ``ElasticModel.contact``), the geometry it
    starts from, what stops a tip, the tip increment (m), the step limit and the probes
    written at every step (``dolfrac.probes.Probe``)."""

    model: ElasticModel
    geometry: xfem.Geometry
    obstacles: adv.Obstacles
    increment: float = 0.0
    max_steps: int = 0
    probes: tuple = ()
    initial: list = field(default_factory=list)  # the crack polylines the run started from (m)
    tensile_strength: float = 0.0  # T0 of the rock (Pa), for the HF–NF crossing criterion and re-initiation
    reinitiate: bool = False  # a crack that entered a cavity starts a new one on its wall (``loop._reinitiate``)
    mouths: set = field(default_factory=set)  # the (crack, end) in a cavity from the start (not entered)

    def __post_init__(self):
        if not self.initial:
            self.initial = [c.points.copy() for c in self.geometry.cracks]
        if not self.mouths:
            self.mouths = set(self.geometry.penetrated)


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


def crack_geometry(polylines, kinds, bounds, holes, cavities: list[Cavity]) -> xfem.Geometry:
    """The cracks (``polylines`` (m), their ``kinds`` "HF"/"NF") with the state of their
    ends (``classify_ends``) and the cavities: a crack end on or inside a cavity is a
    penetrated mouth (``Geometry.penetrated[(k, end)] = j``, end 0 or −1), never a tip;
    the tips of natural fractures are "natural" (SIFs, but no growth); an end on another
    crack's interior is a T-junction (state "junction", ``geometry.close_t_ends``)."""
    cracks, penetrated = [], {}
    for k, (pts, kind) in enumerate(zip(polylines, kinds)):
        pts = np.asarray(pts, float)
        ends = classify_ends(pts, bounds, holes, cavities)
        crack = Crack(pts, tip_start=ends[0][0] == "active", tip_end=ends[1][0] == "active", kind=kind)
        crack.state = ["natural" if (state == "active" and kind == "NF") else state for state, _ in ends]
        penetrated |= {(k, end): j for end, (state, j) in zip((0, -1), ends) if state == "penetrated"}
        cracks.append(crack)
    close_t_ends(cracks)  # an end on another crack is a T-junction, not a tip
    return xfem.Geometry(cracks, list(cavities), penetrated)


def build(case, comm=MPI.COMM_WORLD, timer: Timer | None = None, md=None) -> Setup:
    """Mesh, material, loads, constraints, cracks and cavities of a validated case;
    ``md``: a mesh built in code (``meshing.MeshData``) instead of the case's generator."""
    t0 = time.perf_counter()
    if md is None:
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
                  tractions={ids[t.boundary]: tuple(t.value) for t in case.traction if t.value is not None},
                  pressures={k: c.pressure for k, c in enumerate(case.crack) if c.kind == "HF" and c.pressure},
                  boundary_pressures={ids[t.boundary]: t.pressure for t in case.traction if t.pressure is not None},
                  point_forces=tuple((tuple(f.point), tuple(f.force)) for f in case.load))
    comps = {"fixed": (0, 1), "roller_x": (0,), "roller_y": (1,), "point_fixed": (0, 1),
             "point_roller_x": (0,), "point_roller_y": (1,)}
    cons = [Constraint(comps[b.type], boundary=ids[b.boundary] if b.boundary else None,
                       point=tuple(b.point) if b.point else None) for b in case.bc]
    nm = case.numerics
    model = ElasticModel(md, mat, loads, cons, petsc_options=dict(case.solver.petsc_options),
                         prefix=case.solver.prefix, quadrature_degree=nm.quadrature_degree, sif_radius=nm.sif_radius,
                         cut_options=CutOptions(nm.tip_levels, nm.tip_grading, nm.cavity_levels),
                         **({} if nm.tip_radius_factor is None else {"tip_radius_factor": nm.tip_radius_factor}))
    cavities = [Cavity(np.asarray(c.center, float), *c.axes, np.radians(c.angle_deg)) for c in case.cavity]
    geo = crack_geometry([c.points for c in case.crack], [c.kind for c in case.crack], md.bounds, md.holes,
                         cavities)
    nf = nf_contact(case)
    obstacles = adv.Obstacles(md.bounds, list(md.holes), cavities,
                              natural={k: geo.cracks[k].points.copy() for k in nf})
    p = case.propagation
    model.contact = ContactLaws(nf, hf_contact(case, model))
    return Setup(model, geo, obstacles,
                 p.increment if p else 0.0, p.max_steps if (p and case.kind != "static") else 0,
                 Probe.from_case(case), tensile_strength=case.material.T0, reinitiate=bool(p and p.reinitiate))


def nf_contact(case) -> dict[int, ContactParameters]:
    """The contact law of each natural fracture k of the case (``[[crack]]`` kN, kT,
    phi_f_deg, cf)."""
    return {k: ContactParameters(c.kN, c.kT, np.radians(c.phi_f_deg), c.cf)
            for k, c in enumerate(case.crack) if c.kind == "NF"}


def hf_contact(case, model: ElasticModel) -> ContactParameters:
    """The contact law of closed HF faces (``[hf_contact]``): k_N default 100 E'/h_min
    (Pa/m, the normal penalty of the fluid-driven model), k_T default k_N/100
    (``contact.HF_TANGENTIAL_FRACTION``)."""
    c = case.hf_contact
    kN = c.kN if c.kN is not None else HF_PENALTY_FACTOR * model.material.E_prime / model.bg.hmin
    kT = c.kT if c.kT is not None else HF_TANGENTIAL_FRACTION * kN
    return ContactParameters(kN, kT, np.radians(c.phi_f_deg), c.cf)


def hydraulic_model(case, setup: Setup):
    """The hydraulic model of a fluid-driven case: every HF crack, fed at the injection
    point (errors name the case field)."""
    from dolfrac.forms.proppant import Proppant
    from dolfrac.models.hydraulic import Fluid, HydraulicModel, Km
    from dolfrac.models.injection import Injection, Schedule
    from dolfrac.propagation.asymptote import TipCondition
    from dolfrac.propagation.timestep import SearchSettings

    p, f = case.propagation, case.fluid
    geo = setup.geometry
    injections = []
    for i, (path, name, point, times, rates, end) in enumerate(case.injections()):
        x = np.asarray(point, float)
        on = [k for k, c in enumerate(geo.cracks) if c.kind == "HF" and abs(c.signed_distance(x[None])[0]) < 1e-9]
        if case.stage:  # a stage pumps its own crack
            on = [k for k in on if k == case.stage[i].crack]
        where = "fluid.injection_point" if path == "fluid" else f"{path}.point"
        if not on:
            raise RunError(f"{where}: {x.tolist()} is not on an HF crack (give a point of a [[crack]] polyline)")
        injections.append(Injection(name, tuple(x), on[0], Schedule(tuple(times), tuple(rates), end)))

    pp = case.proppant
    proppant = Proppant(pp.concentration, pp.packing, pp.stiffness)

    def make(kind):
        c = setup.model.contact
        return HydraulicModel(setup.model, Fluid(f.mu, f.C_L), injections, geo, tip=TipCondition(kind, p.tip_distance),
                              control=p.control, search=SearchSettings(tol=p.dt_tol, accept=max(0.01, p.dt_tol),
                                                                   growth=p.dt_growth),
                              penalty=c.hf.kN, hf_contact=c.hf, nf_contact=c.nf, proppant=proppant,
                              residual_aperture=case.numerics.residual_aperture,
                              stabilization=case.numerics.stabilization,
                              fill_natural_fractures=f.fill_natural_fractures)

    hm = make("lefm")
    if p.tip_asymptote == "auto":
        km = Km(hm, geo)
        return make("lefm" if km is None or km >= 4 else "universal")
    return make(p.tip_asymptote) if p.tip_asymptote != "lefm" else hm
