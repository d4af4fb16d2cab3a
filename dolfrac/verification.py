"""Verification against closed forms (``docs/verification.md``).

``run(names)`` yields one dict per checked quantity::

    {"case", "quantity", "value", "reference", "rel_error", "tolerance", "pass", "time_s"}

Each problem is built in code (meshes from ``meshes.generators``), solved with the
same model and SIF machinery as the case runs, and compared with ``dolfrac.analytic``.
``study("griffith")`` repeats a case on three meshes to show the error decreasing.
Values are identical on every MPI rank (point values are reduced across ranks).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from dolfrac import analytic, meshing, xfem
from dolfrac import propagation as prop
from dolfrac.forms.elasticity import Loads, Material, cut_measures, opening
from dolfrac.models.elastic import Constraint, ElasticModel, stress_at
from dolfrac.propagation import advance as adv
from dolfrac.xfem import fields
from dolfrac.xfem.geometry import Cavity, Crack

E, NU = 30e9, 0.2
LEFT, RIGHT, BOTTOM, TOP = 1, 2, 3, 4


def _row(case, quantity, value, reference, tol, t0, absolute=False):
    err = abs(value - reference) if absolute else abs(value - reference) / abs(reference)
    return {"case": case, "quantity": quantity, "value": float(value), "reference": float(reference),
            "rel_error" if not absolute else "abs_error": float(err), "tolerance": tol,
            "pass": bool(err <= tol), "time_s": round(time.perf_counter() - t0, 3)}


def _reduce_points(comm, a: np.ndarray) -> np.ndarray:
    """Combine point values known on one rank (NaN elsewhere)."""
    known = ~np.isnan(a)
    s = comm.allreduce(np.where(known, a, 0.0), op=MPI.SUM)
    n = comm.allreduce(known.astype(float), op=MPI.SUM)
    return np.where(n > 0, s / np.maximum(n, 1), np.nan)


def _solve(md, cracks, cavities=(), loads=None, constraints=(), plane="strain"):
    model = ElasticModel(md, Material(E, NU, plane=plane), loads or Loads(), list(constraints))
    state = model.solve(xfem.Geometry(list(cracks), list(cavities)))
    return model, state


# -- problems -------------------------------------------------------------------------

def griffith(h: float = 0.05) -> Iterator[dict]:
    """Centre crack 2a = 2 m, plate 10 m × 30 m, σ = 1 MPa (bottom roller = mirror)."""
    t0 = time.perf_counter()
    md = meshing.build("plate", width=10.0, height=30.0, h=max(4 * h, 0.25),
                       refine=[{"segment": [[-1.5, 0.0], [1.5, 0.0]], "h": h, "width": 2.0}])
    model, st = _solve(md, [Crack([[-1.0, 0.0], [1.0, 0.0]])], loads=Loads(tractions={TOP: (0.0, 1e6)}),
                       constraints=[Constraint((1,), boundary=BOTTOM), Constraint((0,), point=(0.0, -15.0))])
    ref = analytic.griffith_tada(1e6, 1.0, 10.0)
    for s in model.sifs(st):
        side = "left" if s["end"] == 0 else "right"
        yield _row("griffith", f"K_I {side} tip", s["KI"], ref, 0.015, t0)
        yield {"case": "griffith", "quantity": f"K_I path independence {side} tip (3 radii)",
               "value": s["spread"], "radii": [r["R"] for r in s["radii"]], "tolerance": 0.01,
               "pass": s["spread"] <= 0.01}
        yield _row("griffith", f"J vs (K_I²+K_II²)/E' {side} tip", s["J"], s["J_from_K"], 0.02, t0)


def edge(h: float = 0.0035) -> Iterator[dict]:
    """Single edge crack a/W = 0.5 in a W = 1 m × H = 2 m strip, σ = 1 MPa at both ends
    (free to rotate). The strip bends: P1 triangles need h ≈ W/80 away from the crack
    for the bending stiffness (with W/20 the error is 1.5 %, not from the crack).
    Known: with nodes within ~1 % of h of the crack line the error varies between
    0.8 % and 1.8 % with h (1.05 % at h = 0.01, 1.78 % at 0.005, 0.84 % at 0.0035)."""
    t0 = time.perf_counter()
    md = meshing.build("plate", width=1.0, height=2.0, h=2.5 * h, center=(0.5, 0.0),
                       refine=[{"segment": [[0.0, 0.0], [0.7, 0.0]], "h": h, "width": 0.3}])
    loads = Loads(tractions={TOP: (0.0, 1e6), BOTTOM: (0.0, -1e6)})
    model, st = _solve(md, [Crack([[-0.1, 0.0], [0.5, 0.0]], tip_start=False)], loads=loads,
                       constraints=[Constraint((0, 1), point=(1.0, -1.0)), Constraint((0,), point=(1.0, 1.0))])
    s = model.sifs(st)[0]
    yield _row("edge", "K_I", s["KI"], analytic.edge_crack(1e6, 0.5, 1.0), 0.015, t0)


def inclined(h: float = 0.02) -> Iterator[dict]:
    """Centre crack 2a = 1 m at β = 30°, 45° in a 10 m square, uniaxial σ = 1 MPa along y."""
    for beta_deg in (30.0, 45.0):
        t0 = time.perf_counter()
        b = np.radians(beta_deg)
        d = 0.5 * np.array([np.cos(b), np.sin(b)])
        md = meshing.build("plate", width=10.0, height=10.0, h=0.2,
                           refine=[{"segment": [(-1.5 * d).tolist(), (1.5 * d).tolist()], "h": h, "width": 1.0}])
        loads = Loads(tractions={TOP: (0.0, 1e6), BOTTOM: (0.0, -1e6)})
        model, st = _solve(md, [Crack([-d, d])], loads=loads,
                           constraints=[Constraint((0, 1), point=(-5.0, -5.0)), Constraint((1,), point=(5.0, -5.0))])
        KI_ref, KII_ref = analytic.inclined_crack(1e6, 0.5, b)
        s = model.sifs(st)[1]  # the tip at +d
        q = f"β={beta_deg:g}°"
        yield _row("inclined", f"K_I {q}", s["KI"], KI_ref, 0.02, t0)
        yield _row("inclined", f"K_II {q}", s["KII"], KII_ref, 0.03, t0)
        ang = np.degrees(prop.kink_angle(s["KI"], s["KII"]))
        yield _row("inclined", f"kink angle {q} (deg)", ang, np.degrees(prop.kink_angle(KI_ref, KII_ref)), 1.0,
                   t0, absolute=True)


def sneddon(h: float = 0.04) -> Iterator[dict]:
    """Crack 2a = 2 m, p = 10 MPa on the faces, 30 m square, no far field."""
    t0 = time.perf_counter()
    p, a = 10e6, 1.0
    md = meshing.build("plate", width=30.0, height=30.0, h=0.3,
                       refine=[{"segment": [[-1.5, 0.0], [1.5, 0.0]], "h": h, "width": 2.0}])
    model, st = _solve(md, [Crack([[-a, 0.0], [a, 0.0]])], loads=Loads(pressures={0: p}),
                       constraints=[Constraint((0, 1), point=(-15.0, -15.0)), Constraint((1,), point=(15.0, -15.0))])
    es = st.es
    _, _, dS = cut_measures(es)
    n = ufl.FacetNormal(es.cmesh)
    x = ufl.SpatialCoordinate(es.cmesh)
    wq = opening(fields.jump(es, st.w), n("+"))
    delta = 2 * h
    win = ufl.conditional(ufl.lt(abs(x[0]), delta), 1.0, 0.0)
    comm = md.mesh.comm
    V = comm.allreduce(fem.assemble_scalar(fem.form(wq * dS(es.hf_tags))), op=MPI.SUM)
    w_win = comm.allreduce(fem.assemble_scalar(fem.form(wq * win * dS(es.hf_tags))), op=MPI.SUM)
    L_win = comm.allreduce(fem.assemble_scalar(fem.form(win * dS(es.hf_tags))), op=MPI.SUM)
    # average of the exact profile over the same window, for a like-for-like w(0)
    xs = np.linspace(-delta, delta, 201)
    w0_ref = np.trapezoid(analytic.sneddon_opening(xs, p, a, E, NU), xs) / (2 * delta)
    yield _row("sneddon", "w(0) (m)", w_win / L_win, w0_ref, 0.02, t0)
    yield _row("sneddon", "volume (m²)", V, analytic.sneddon_volume(p, a, E, NU), 0.015, t0)
    for s in model.sifs(st):
        side = "left" if s["end"] == 0 else "right"
        yield _row("sneddon", f"K_I {side} tip", s["KI"], analytic.sneddon_KI(p, a), 0.015, t0)


def t_stress(h: float = 0.05) -> Iterator[dict]:
    """The constant term of the near-tip field (``forms.sif``: T = σ⁰₁₁ − σ⁰₂₂, the
    remote stress of the crossing criterion): crack 2a = 2 m along x, in-situ σH = 3 MPa
    along it and σh = 1 MPa across it on every side of a 40 m square, face pressure p.
    T = σh − σH whatever p: exactly (the stress is uniform) at p = σh; at p = 5 MPa up to
    the plate's finite size (the net pressure's own T ~ (a/L)² p_net)."""
    t0 = time.perf_counter()
    sH, sh, L = 3e6, 1e6, 40.0
    md = meshing.build("plate", width=L, height=L, h=1.0,
                       refine=[{"box": [-2.0, -1.0, 2.0, 1.0], "h": h, "width": 2.0}])
    for p, tol in ((sh, 1e-3), (5e6, 0.01)):
        loads = Loads(insitu=-np.diag([sH, sh]), insitu_boundaries=(LEFT, RIGHT, BOTTOM, TOP), pressures={0: p})
        model, st = _solve(md, [Crack([[-1.0, 0.0], [1.0, 0.0]])], loads=loads,
                           constraints=[Constraint((0, 1), point=(-L / 2, -L / 2)), Constraint((1,), point=(L / 2, -L / 2))])
        for s in model.sifs(st):
            side = "left" if s["end"] == 0 else "right"
            yield _row("t-stress", f"T, p = {p / 1e6:g} MPa, {side} tip", s["T"], sh - sH, tol, t0)


def propped(h: float = 0.04, S: float = 5e6) -> Iterator[dict]:
    """The pack of a propped fracture (``forms.proppant``) on the Sneddon crack: the
    opening w_o under p0 = 10 MPa gives w_p = w_o·c/η; under a far-field compression S
    normal to the crack the faces close onto the pack. Discrete linearity makes the
    same crack pressurised at P = S + (c/η)p0 under S the run with the same imposed
    opening (its opening is (c/η)w_o exactly), and the pack stress uniform = P
    (Sneddon). Checked: the aperture against w_p (L2, and at every Gauss point of the
    crack facets), the mean pack stress over the central 80 % against P, and the rock stress
    against that static run at the cell samples beyond 2h of the crack (largest
    difference relative to (c/η)p0)."""
    from dolfrac.forms.contact import ContactParameters, FaceContact
    from dolfrac.forms.proppant import PackWidth, Proppant
    from dolfrac.models.elastic import cell_stresses
    from dolfrac.xfem import evaluate

    t0 = time.perf_counter()
    p0, a = 10e6, 1.0
    pp = Proppant()
    md = meshing.build("plate", width=30.0, height=30.0, h=0.3,
                       refine=[{"segment": [[-1.5, 0.0], [1.5, 0.0]], "h": h, "width": 2.0}])
    cons = [Constraint((0, 1), point=(-15.0, -15.0)), Constraint((1,), point=(15.0, -15.0))]
    crack = Crack([[-a, 0.0], [a, 0.0]])
    comm = md.mesh.comm
    _, st = _solve(md, [crack], loads=Loads(pressures={0: p0}), constraints=cons)
    x, wq, wts = (np.concatenate(comm.allgather(v)) for v in evaluate.crack_traces(st.es, st.w, 0))
    pack = PackWidth.from_traces(crack.arc_length(x), pp.width(wq), evaluate.trace_points())
    insitu = Loads(insitu=-np.diag([0.0, S]), insitu_boundaries=(LEFT, RIGHT, BOTTOM, TOP))
    model = ElasticModel(md, Material(E, NU), insitu, cons)
    kp = 100.0 * model.material.E_prime / model.bg.hmin
    closed = model.solve(xfem.Geometry([crack]), FaceContact({0: ContactParameters(kp, kp / 100, np.radians(30.0))},
                                                             offsets={0: pack}))
    P = S + pp.concentration / pp.packing * p0
    imposed = ElasticModel(md, Material(E, NU), Loads(insitu=insitu.insitu, insitu_boundaries=insitu.insitu_boundaries,
                                                      pressures={0: P}), cons)
    ref = imposed.solve(xfem.Geometry([crack]))
    xg, wg, wtg = (np.concatenate(comm.allgather(v)) for v in evaluate.crack_traces(closed.es, closed.w, 0))
    sg = crack.arc_length(xg)
    wp = pack.at(sg)
    yield _rel("propped", "aperture vs w_p, L2 over the crack",
               np.sqrt(((wg - wp) ** 2 * wtg).sum() / (wp**2 * wtg).sum()), 0.01, t0)
    yield _rel("propped", "aperture vs w_p, largest over the crack", np.abs(wg / wp - 1).max(), 0.01, t0)
    mid = np.abs(sg - a) < 0.8 * a
    sigma_n = kp * np.maximum(wp - wg, 0.0)
    yield _row("propped", "mean pack stress (central 80 %) (Pa)", (sigma_n * wtg)[mid].sum() / wtg[mid].sum(), P,
               0.01, t0)
    xs, sig, size = cell_stresses(model, closed)
    xr, sig_r, _ = cell_stresses(imposed, ref)
    away = np.abs(crack.signed_distance(xs)) > 2 * h
    d = comm.allreduce(float(np.abs(sig - sig_r)[away].max()) if away.any() else 0.0, op=MPI.MAX)
    yield _rel("propped", "rock stress vs the imposed-opening run, largest / ((c/η)p0)",
               d / (P - S), 0.01, t0)


def _rel(case, quantity, err, tol, t0):
    """A row whose value is itself a relative error (passes when value ≤ tolerance)."""
    return {"case": case, "quantity": quantity, "value": float(err), "tolerance": tol, "pass": bool(err <= tol),
            "time_s": round(time.perf_counter() - t0, 3)}


def kirsch(h: float = 0.01, L: float = 20.0, base: float = 0.4, lams=(0.2, 0.8, 0.9)) -> Iterator[dict]:
    """Level-set hole a = 0.5 m (mesh not conforming) in an L = 20 m square under σH (x),
    σh (y) compression; hoop stress at r = 1.05a against the r-dependent formula."""
    a, sH = 0.5, 50e6
    for lam in lams:
        t0 = time.perf_counter()
        sh = lam * sH
        md = meshing.build("plate", width=L, height=L, h=base,
                           refine=[{"ring": [[0.0, 0.0], a], "h": h, "width": 1.5}])
        s0 = -np.diag([sH, sh])
        loads = Loads(insitu=s0, insitu_boundaries=(RIGHT, TOP))
        model, st = _solve(md, [], [Cavity.circle((0.0, 0.0), a)], loads=loads,
                           constraints=[Constraint((0,), boundary=LEFT), Constraint((1,), boundary=BOTTOM)])
        th = np.radians([0.0, 45.0, 90.0])
        r = 1.05 * a
        pts = np.column_stack([r * np.cos(th), r * np.sin(th)])
        sig = stress_at(model, st, pts)
        c, s = np.cos(th), np.sin(th)
        hoop = sig[:, 0, 0] * s**2 + sig[:, 1, 1] * c**2 - 2 * sig[:, 0, 1] * s * c  # tension positive
        hoop = _reduce_points(md.mesh.comm, -hoop)  # compression positive, as the formula
        ref = analytic.kirsch_hoop(r, th, a, sH, sh)
        for k, tdeg in enumerate((0, 45, 90)):
            yield _row("kirsch", f"σθ(1.05a, {tdeg}°) λ={lam:g} (Pa)", hoop[k], ref[k], 0.04, t0)


def inglis(h: float = 0.005) -> Iterator[dict]:
    """Level-set ellipse 0.7071 × 0.3536 m under remote tension S normal to, then
    along, its long axis; peak hoop stress S(1 + 2A/B), S(1 + 2B/A)."""
    A, B, S = 0.7071, 0.3536, 1e6
    for along in (False, True):
        t0 = time.perf_counter()
        peaks = [[0.0, B], [0.0, -B]] if along else [[A, 0.0], [-A, 0.0]]
        md = meshing.build("plate", width=20.0, height=20.0, h=0.4,
                           refine=[{"ring": [[0.0, 0.0], 0.5 * (A + B)], "h": 2 * h, "width": 1.5}]
                           + [{"disk": [p, 0.05], "h": h, "width": 0.3} for p in peaks])
        if along:
            loads = Loads(tractions={RIGHT: (S, 0.0), LEFT: (-S, 0.0)})
            cons = [Constraint((0, 1), point=(-10.0, -10.0)), Constraint((0,), point=(-10.0, 10.0))]
            pt, comp, ref = np.array([[0.0, B]]), 0, analytic.inglis_peak(S, B, A)
        else:
            loads = Loads(tractions={TOP: (0.0, S), BOTTOM: (0.0, -S)})
            cons = [Constraint((0, 1), point=(-10.0, -10.0)), Constraint((1,), point=(10.0, -10.0))]
            pt, comp, ref = np.array([[A, 0.0]]), 1, analytic.inglis_peak(S, A, B)
        model, st = _solve(md, [], [Cavity((0.0, 0.0), A, B)], loads=loads, constraints=cons)
        peak = _reduce_points(md.mesh.comm, stress_at(model, st, pt)[:, comp, comp])[0]
        q = "tension along the long axis" if along else "tension normal to the long axis"
        yield _row("inglis", f"peak hoop stress, {q} (Pa)", peak, ref, 0.05, t0)


def kink() -> Iterator[dict]:
    """The hoop-stress criterion alone, Eqs. (17)–(18): pure mode II."""
    t0 = time.perf_counter()
    a = np.degrees(prop.kink_angle(0.0, 1.0))
    yield _row("kink", "kink angle, pure mode II (deg)", a, -2 * np.degrees(np.arctan(1 / np.sqrt(2))), 1e-10,
               t0, absolute=True)
    ke = prop.equivalent_sif(0.0, 1.0)
    yield _row("kink", "K_e/K_II, pure mode II", ke, 2 / np.sqrt(3), 1e-10, t0)
    for beta, ref in ((30.0, -43.22), (45.0, -53.13)):
        KI, KII = analytic.inclined_crack(1.0, 1.0, np.radians(beta))
        yield _row("kink", f"kink angle inclined β={beta:g}° (deg)", np.degrees(prop.kink_angle(KI, KII)), ref,
                   0.005, t0, absolute=True)


def kgd_setup(h, mu, Q, K_IC, C_L=0.0, band=2.0, tip="lefm"):
    """Bi-wing KGD: a 1 m crack along y = 0 fed at its centre at the total rate Q
    (m²/s, both wings), in a 20 m square meshed at 0.25 m and at ``h`` in a 1 m wide
    band |x| ≤ ``band``, no far field, rigid motion removed at the bottom corners;
    ``tip``: the propagation condition (``asymptote.TipCondition``). Returns (mesh
    data, HydraulicModel, geometry)."""
    from dolfrac.models.hydraulic import Fluid, HydraulicModel
    from dolfrac.models.injection import Injection, Schedule
    from dolfrac.propagation.asymptote import TipCondition

    md = meshing.build("plate", width=20.0, height=20.0, h=0.25,
                       refine=[{"segment": [[-band, 0.0], [band, 0.0]], "h": h, "width": 1.0}])
    model = ElasticModel(md, Material(E, NU, K_IC), Loads(),
                         [Constraint((0, 1), point=(-10.0, -10.0)), Constraint((1,), point=(10.0, -10.0))])
    geo = xfem.Geometry([Crack([[-0.5, 0.0], [0.5, 0.0]])])
    hm = HydraulicModel(model, Fluid(mu, C_L), [Injection("inj", (0.0, 0.0), 0, Schedule.constant(Q))], geo,
                        tip=TipCondition(tip))
    return md, hm, geo


def _kgd_run(h, steps, mu, Q, K_IC, C_L=0.0, increment=0.1, tip="lefm", moving=False):
    """The pressure.csv rows of a KGD run (``kgd_setup``). ``moving``: from the M-vertex
    at l = 0.5 m, both tips one increment further (``hydraulic.moving_start``), not from
    a closed crack at t = 0."""
    from dolfrac import driver
    from dolfrac.models.hydraulic import initial_state, moving_start

    md, hm, geo = kgd_setup(h, mu, Q, K_IC, C_L, tip=tip, band=max(2.0, 0.5 + (steps + 1) * increment + 0.4))
    obstacles = adv.Obstacles(md.bounds, [], [])
    fs = moving_start(hm, geo, obstacles, increment) if moving else initial_state(hm, geo)
    strategy = driver.FluidDriven(hm, increment, fs, dt0=0.1 * fs.t if moving else 1.0)
    _, rec = driver.run(driver.Setup(hm.el, geo, obstacles, increment, steps), strategy)
    return rec.step_rows


def _kgd_rows(case, rows, reference, tolerances, Km, t0) -> Iterator[dict]:
    """Worst relative error of l, w(0), p_net(0) over the steps after the first 10 % of
    the run against ``reference(t)`` (the closed form), and the volume balance."""
    late = [r for r in rows if r["t"] >= 0.1 * rows[-1]["t"]]
    worst = {}
    for r in late:
        ref = reference(r["t"])
        for name, val, rv in (("l", r["length"] / 2, ref["l"]), ("w(0)", r["w_inj"], ref["w0"]),
                              ("p_net(0)", r["p_inj"], ref["p0"])):
            err = abs(val / rv - 1)
            if err >= worst.get(name, (-1,))[0]:
                worst[name] = (err, val, rv)
    for name, (err, val, rv) in worst.items():
        yield {**_row(case, f"{name}, worst step (K_m = {Km:.2f})", val, rv, tolerances[name], t0),
               "steps": len(rows)}
    bal = max(abs(r["balance_error"]) for r in rows)
    yield {"case": case, "quantity": "volume balance injected = stored + leaked, worst step",
           "value": bal, "reference": 0.0, "tolerance": 1e-6, "pass": bal <= 1e-6}


def kgd_k(h: float = 0.025, steps: int = 11) -> Iterator[dict]:
    """Toughness-dominated KGD (K_m ≈ 8 ≥ 4, zero leak-off) against the K-vertex:
    half-length l, w(0) and p_net(0), worst step after the first 10 % of the run
    (Q0 is the rate into both wings), with the paper's condition K_e = K_IC."""
    t0 = time.perf_counter()
    mu, Q, K_IC = 1e-5, 1e-4, 2e6
    rows = _kgd_run(h, steps, mu, Q, K_IC)
    yield from _kgd_rows("kgd-k", rows, lambda t: analytic.kgd_toughness(t, E, NU, K_IC, Q),
                         {"l": 0.03, "w(0)": 0.03, "p_net(0)": 0.03}, analytic.kgd_Km(E, NU, K_IC, mu, Q), t0)


def kgd_m(h: float = 0.05, steps: int = 8) -> Iterator[dict]:
    """Viscosity-dominated KGD (K_m ≈ 0.08 ≤ 0.1, zero leak-off) against the M-vertex,
    with the universal tip asymptote as the propagation condition
    (``asymptote.TipCondition("universal")``). The run starts from the M-vertex
    opening at l = 0.5 m (``analytic.kgd_viscosity_opening``): a closed 1 m crack
    would first fill against tip suctions of the order of the net pressure, a no-lag
    model's poor stand-in for the fluid lag of a real initiation."""
    t0 = time.perf_counter()
    mu, Q, K_IC = 0.01, 1e-3, 0.2e6
    rows = _kgd_run(h, steps, mu, Q, K_IC, tip="universal", moving=True)
    yield from _kgd_rows("kgd-m", rows, lambda t: analytic.kgd_viscosity(t, E, NU, mu, Q),
                         {"l": 0.03, "w(0)": 0.03, "p_net(0)": 0.06}, analytic.kgd_Km(E, NU, K_IC, mu, Q), t0)


def volume(h: float = 0.04, steps: int = 3) -> Iterator[dict]:
    """Volume balance injected = fracture + leaked volume at every step, with Carter
    leak-off (C_L = 1e-5 m/s^½)."""
    t0 = time.perf_counter()
    rows = _kgd_run(h, steps, 1e-5, 1e-4, 2e6, C_L=1e-5)
    err = max(abs(r["balance_error"]) for r in rows)
    yield {"case": "volume", "quantity": "injected = stored + leaked, worst step (C_L = 1e-5 m/s^½)",
           "value": err, "reference": 0.0, "tolerance": 1e-6, "pass": bool(err <= 1e-6),
           "leaked_fraction": rows[-1]["leaked"] / rows[-1]["injected"], "time_s": round(time.perf_counter() - t0, 3)}


FRICTION_PHI, STICK_PHI = np.pi / 10, np.radians(55.0)
FRICTIONAL = {"a": 5.0, "theta": np.radians(50.0), "E": 20e9, "nu": 0.2, "sigma_y": 5e6, "k": 1e13}
FRICTIONAL_DIRECTION = np.array([np.cos(FRICTIONAL["theta"]), np.sin(FRICTIONAL["theta"])])  # along the crack


def frictional_case(phi_deg: float, h: float = 0.2, L: float = 100.0, h_far: float = 2.0) -> dict:
    """The case file (as a dict) of the frictional crack of the paper's Section 3
    (Fig. 9; ``demos/frictional_crack.toml`` is this case with φ_f = 18°): a closed
    natural fracture 2a = 10 m at 50° through the centre of an L square under
    σy = 5 MPa compression on the top edge (bottom roller, bottom-left corner fixed in
    x), E = 20 GPa, ν = 0.2, plane strain, c_f = 0, k_N = k_T = 1e4 GPa/m, friction
    angle ``phi_deg``; cells of h along the crack growing to h_far over 30 m (a
    steeper grading makes it ~4 % too stiff)."""
    c, d = FRICTIONAL, FRICTIONAL_DIRECTION
    ends = [(-c["a"] * d).tolist(), (c["a"] * d).tolist()]
    return {"case": {"name": "frictional_crack", "kind": "static"},
            "mesh": {"generator": "plate", "params": {"width": L, "height": L, "h": h_far,
                                                      "refine": [{"segment": ends, "h": h, "width": 30.0}]}},
            "material": {"E": c["E"], "nu": c["nu"], "plane": "strain"},
            "traction": [{"boundary": "top", "value": [0.0, -c["sigma_y"]]}],
            "bc": [{"boundary": "bottom", "type": "roller_y"}, {"type": "point_roller_x", "point": [-L / 2, -L / 2]}],
            "crack": [{"kind": "NF", "points": ends, "phi_f_deg": phi_deg, "cf": 0.0, "kN": c["k"], "kT": c["k"]}],
            "output": {"figure": False}}


def frictional_crack(phi: float, h: float = 0.2, L: float = 100.0, h_far: float = 2.0):
    """``frictional_case`` solved as ``dolfrac run`` solves it (``driver.build`` and the
    load-controlled step's contact solve). Returns (model, state, τ_eff) with
    τ_eff = τ − tan φ_f σ_n of the resolved far-field stresses (Pa)."""
    from dolfrac import driver
    from dolfrac.case import parse_case

    setup = driver.build(parse_case(frictional_case(float(np.degrees(phi)), h, L, h_far)))
    st = driver.LoadControlled(setup.model, 0.0).solve_state(setup.geometry)
    c = FRICTIONAL
    sn, tau = analytic.resolved_stresses(c["sigma_y"], c["theta"])
    return setup.model, st, float(analytic.effective_shear(tau, sn, phi))


@functools.lru_cache(maxsize=4)  # ``stick`` compares with the sliding case ``friction`` solved
def _frictional_crack(phi: float, h: float, L: float) -> dict:
    """Integrals over the faces of ``frictional_crack``: of the slip |g_T| (whole, and in
    a window |s| < 2h at the centre), of (|g_T| − ref)² and ref² with
    ref = 4(1 − ν²)/E·τ_eff·√(a² − s²), of |g_N| and the window's length, and the
    reference slip averaged over the window."""
    from dolfrac.forms.contact import slip

    model, st, tau_eff = frictional_crack(phi, h, L)
    a, Ef, nuf = FRICTIONAL["a"], FRICTIONAL["E"], FRICTIONAL["nu"]
    md = model.md
    es = st.es
    _, _, dS = cut_measures(es)
    n, x = ufl.FacetNormal(es.cmesh)("+"), ufl.SpatialCoordinate(es.cmesh)
    jump = fields.jump(es, st.w)
    s = ufl.dot(x, ufl.as_vector(FRICTIONAL_DIRECTION.tolist()))
    ref = 4.0 * tau_eff / analytic.plane_strain_modulus(Ef, nuf) * ufl.sqrt(ufl.max_value(a**2 - s**2, 0.0))
    win = ufl.conditional(ufl.lt(abs(s), 2 * h), 1.0, 0.0)
    g_t, g_n = abs(slip(jump, n)), abs(opening(jump, n))
    comm = md.mesh.comm
    out = {k: comm.allreduce(fem.assemble_scalar(fem.form(f * dS(xfem.face_tag(0)))), op=MPI.SUM)
           for k, f in (("slip", g_t), ("slip_window", g_t * win), ("window", win), ("err2", (g_t - ref) ** 2),
                        ("ref2", ref**2), ("normal", g_n))}
    ss = np.linspace(-2 * h, 2 * h, 201)
    out["ref_window"] = np.trapezoid(analytic.frictional_slip(ss, a, Ef, nuf, tau_eff), ss) / (4 * h)
    return out


def friction(h: float = 0.2, L: float = 100.0) -> Iterator[dict]:
    """φ_f = π/10: the crack slides; slip at the centre (3 %), profile L2 (5 %), normal
    jump ≈ 0 (``_frictional_crack``)."""
    t0 = time.perf_counter()
    r = _frictional_crack(FRICTION_PHI, h, L)
    yield _row("friction", "slip at the centre (m)", r["slip_window"] / r["window"], r["ref_window"], 0.03, t0)
    yield _row("friction", "slip profile, L2 relative", np.sqrt(r["err2"] / r["ref2"]), 0.0, 0.05, t0,
               absolute=True)
    yield _row("friction", "normal jump / slip (mean)", r["normal"] / r["slip"], 0.0, 1e-3, t0, absolute=True)


def closed(h: float = 0.2, L: float = 100.0) -> Iterator[dict]:
    """The sliding frictional crack (``friction``): closed, so K_I = 0 (|K_I| ≤ 1 % of
    |K_II|, the contact tractions in the interaction integral), and
    K_II = τ_eff √(πa) (3 %), at both tips."""
    t0 = time.perf_counter()
    model, st, tau_eff = frictional_crack(FRICTION_PHI, h, L)
    ref = tau_eff * np.sqrt(np.pi * FRICTIONAL["a"])
    for s in model.sifs(st):
        tip = "start" if s["end"] == 0 else "end"
        yield _row("closed", f"|K_I|/|K_II|, {tip} tip", abs(s["KI"]) / abs(s["KII"]), 0.0, 0.01, t0, absolute=True)
        yield _row("closed", f"|K_II| (Pa·m^½), {tip} tip", abs(s["KII"]), ref, 0.03, t0)


def stick(h: float = 0.2, L: float = 100.0) -> Iterator[dict]:
    """φ_f = 55° (tan φ_f σ_n > τ): the crack sticks; its slip is < 1e-3 of the sliding
    case's (``_frictional_crack``)."""
    t0 = time.perf_counter()
    ratio = _frictional_crack(STICK_PHI, h, L)["slip"] / _frictional_crack(FRICTION_PHI, h, L)["slip"]
    yield _row("stick", "slip / slip of the sliding case (φf = 55°)", ratio, 0.0, 1e-3, t0, absolute=True)


# -- junctions: XFEM against the conforming-mesh P2 solution of the same geometry ------------

JUNCTION_CRACKS = {"t-junction": [[(-1.0, 0.0), (1.0, 0.0)], [(0.0, 0.0), (0.0, 1.0)]],
                   "x-junction": [[(-1.0, 0.0), (1.0, 0.0)], [(0.3, -0.6), (0.3, 1.0)]]}
JUNCTION_HALF, JUNCTION_P = 10.0, 10e6  # half width of the square (m), pressure on every face (Pa)
JUNCTION_TIP_ZONE = 0.05  # opening samples nearer to a free tip (m) are not compared (w ~ √r)
JUNCTION_POINT_ZONE = 1e-3  # nor those at a junction point (m): at an X the opening jumps there
OPENING_OFFSET = 1e-6  # the opening is u(x + δn) − u(x − δn), δ in m


def junction_xfem(cracks, h: float, h_far: float = 0.1, width: float = 3.0):
    """XFEM model and state of the pressurised cracks (polylines, m; an end on another
    crack is a T-junction, ``geometry.close_t_ends``) in the square of half width
    ``JUNCTION_HALF``: mesh size h (m) along the cracks in a band ``width`` wide, ``h_far``
    elsewhere, two point supports."""
    from dolfrac.xfem.geometry import close_t_ends

    H = JUNCTION_HALF
    md = meshing.build("plate", width=2 * H, height=2 * H, h=h_far,
                       refine=[{"segment": [list(c[0]), list(c[-1])], "h": h, "width": width} for c in cracks])
    geo = xfem.Geometry([Crack(c) for c in cracks])
    close_t_ends(geo.cracks)
    return _solve(md, geo.cracks, loads=Loads(pressures={k: JUNCTION_P for k in range(len(cracks))}),
                  constraints=[Constraint((0, 1), point=(-H, -H)), Constraint((1,), point=(H, -H))])


def junction_reference(cracks, f: float = 1.0):
    """The conforming-mesh P2 problem (``dolfrac.conforming``) of ``junction_xfem``'s
    geometry, solved; mesh sizes (tips a/500, faces a/20) scaled by f."""
    from dolfrac import conforming as cf

    H = JUNCTION_HALF
    geo = cf.Geometry((-H, -H, H, H), cracks=[cf.Crack(c) for c in cracks])
    cm = cf.build_mesh(geo, cf.MeshSizes(h=2.5, h_tip=0.002, h_line=0.05, grading=0.25).scaled(f))
    prob = cf.ElasticProblem(cm, Material(E, NU), cf.Supports(points=(((-H, -H), (0, 1)), ((H, -H), (1,)))))
    prob.solve(cf.Loads(crack_pressure=(JUNCTION_P,) * len(cracks)))
    return prob, geo


def crack_opening(state, crack: Crack, s: np.ndarray) -> np.ndarray:
    """Opening (m) of ``crack`` at arc lengths s (m): (u(x + δn) − u(x − δn))·n, n = e_z × t
    of the segment at x (the sign of ``conforming.Opening.normal``), on every rank."""
    from dolfrac import probes

    x = crack.point_at(s)
    ends = np.cumsum(np.linalg.norm(np.diff(crack.points, axis=0), axis=1))
    seg = np.minimum(np.searchsorted(ends, s), len(crack.points) - 2)
    t = crack.points[seg + 1] - crack.points[seg]
    t /= np.linalg.norm(t, axis=1)[:, None]
    n = np.stack([-t[:, 1], t[:, 0]], axis=1)
    jump = probes.displacement(state, x + OPENING_OFFSET * n) - probes.displacement(state, x - OPENING_OFFSET * n)
    return np.einsum("ij,ij->i", jump, n)


def _junction(case: str, h: float) -> Iterator[dict]:
    """Rows of a junction problem: per crack the opening error max |w − w_ref| / max w_ref
    over the reference face nodes (P2) away from the free tips and the junction point;
    per free tip K_I (relative) and |K_II − K_II,ref| / |K_ref|."""
    from dolfrac import conforming as cf

    t0 = time.perf_counter()
    cracks = JUNCTION_CRACKS[case]
    model, st = junction_xfem(cracks, h)
    prob, cgeo = junction_reference(cracks)
    tips = cf.tips(cgeo)
    ii = cf.InteractionIntegral(prob)
    ref = {(t.crack, t.end): ii.evaluate(t, [0.3])[0] for t in tips}
    for k, c in enumerate(st.es.geo.cracks):
        op = cf.opening(prob, k)
        x = c.point_at(op.s)
        far = np.min([np.linalg.norm(x - t.position, axis=1) for t in tips], axis=0) > JUNCTION_TIP_ZONE
        for j in st.es.geo.junctions():
            far &= np.linalg.norm(x - j.point, axis=1) > JUNCTION_POINT_ZONE
        err = np.abs(crack_opening(st, c, op.s[far]) - op.normal[far]).max() / np.abs(op.normal).max()
        yield _row(case, f"opening crack {k}, max error / max w_ref", err, 0.0, 0.02, t0, absolute=True)
    for s in model.sifs(st):
        r = ref[(s["crack"], 1 if s["end"] == -1 else 0)]
        tip = f"crack {s['crack']} {'start' if s['end'] == 0 else 'end'} tip"
        yield _row(case, f"K_I {tip}", s["KI"], r.KI, 0.01, t0)
        yield _row(case, f"K_II error / |K_ref|, {tip}", abs(s["KII"] - r.KII) / np.hypot(r.KI, r.KII), 0.0, 0.01,
                   t0, absolute=True)


def t_junction(h: float = 0.02) -> Iterator[dict]:
    """Pressurised T: through crack (−1, 0)–(1, 0), stem (0, 0)–(0, 1) ending on it
    (junction enrichment J of Eq. (7)), against the conforming-mesh P2 solution."""
    yield from _junction("t-junction", h)


def x_junction(h: float = 0.02) -> Iterator[dict]:
    """Pressurised X: the through crack and (0.3, −0.6)–(0.3, 1) crossing it (both
    Heavisides and J = H₁H₂), against the conforming-mesh P2 solution."""
    yield from _junction("x-junction", h)


def renshaw_pollard() -> Iterator[dict]:
    """The crossing criterion alone: for an orthogonal NF the critical friction of the
    extended criterion (``crossing.critical_friction``, bisection) is R&P's exact
    1/(3R − 1), R = σH/(T0 + σh), and 0.99 μ_c arrests, 1.01 μ_c crosses."""
    from dolfrac.propagation.crossing import critical_friction

    t0 = time.perf_counter()
    for sH, sh, T0 in ((3e6, 1e6, 0.0), (6e6, 2e6, 0.5e6), (20e6, 5e6, 1e6)):
        mu_c = critical_friction(sH, sh, np.pi / 2, 0.0, T0)
        q = f"R = {sH / (T0 + sh):.3g}"
        yield _row("renshaw-pollard", f"μ_c, {q}", mu_c, analytic.renshaw_pollard_critical_friction(sH, sh, T0),
                   1e-5, t0)
        wrong = sum(prop.renshaw_pollard(sH, sh, np.pi / 2, f * mu_c, 0.0, T0).cross != (f > 1) for f in (0.99, 1.01))
        yield _row("renshaw-pollard", f"wrong decisions at 0.99 and 1.01 μ_c, {q}", wrong, 0.0, 0.0, t0,
                   absolute=True)


PROBLEMS: dict[str, Callable[..., Iterator[dict]]] = {
    "griffith": griffith, "edge": edge, "inclined": inclined, "sneddon": sneddon, "t-stress": t_stress,
    "kirsch": kirsch, "inglis": inglis, "kink": kink, "kgd-k": kgd_k, "kgd-m": kgd_m, "volume": volume,
    "friction": friction, "stick": stick, "closed": closed, "propped": propped,
    "t-junction": t_junction, "x-junction": x_junction, "renshaw-pollard": renshaw_pollard,
}
NAMES = list(PROBLEMS)


def run(names=None) -> Iterator[dict]:
    """Rows of every quantity of the named problems (all by default)."""
    for name in names or NAMES:
        if name not in PROBLEMS:
            raise ValueError(f"unknown verification problem {name!r}; choose from {NAMES}")
        yield from PROBLEMS[name]()


# -- SIF refinement studies: XFEM against a conforming-mesh reference of the same geometry --

SIDE_NAMES = {LEFT: "left", RIGHT: "right", BOTTOM: "bottom", TOP: "top"}


@dataclass(frozen=True)
class SIFProblem:
    """A static crack problem solved by the XFEM and by ``dolfrac.conforming`` (the
    reference: P2 on a slit mesh graded to a/500 at the tips; ``sif_reference``). ``bounds`` (m); ``cracks``: polylines (m); ``tractions``: boundary id →
    (tx, ty) (Pa); ``pressures``: crack index → face pressure (Pa); ``rollers``:
    (boundary id, component); ``points``: ((x, y), components) held at 0; ``voids``:
    ((cx, cy), radius) level-set cavities (a hole of the conforming mesh); ``a``: the
    crack scale (m, K is quoted against it); ``closed_form``: (K_I, K_II) of a formula,
    for information (None: there is none)."""

    bounds: tuple[float, float, float, float]
    cracks: tuple
    a: float
    tractions: tuple = ()
    pressures: tuple = ()
    rollers: tuple = ()
    points: tuple = ()
    voids: tuple = ()
    closed_form: tuple | None = None

    def geometry(self) -> xfem.Geometry:
        """The XFEM geometry: crack ends on or inside a void are penetrated mouths."""
        from dolfrac.driver.setup import crack_geometry

        return crack_geometry(self.cracks, ["HF"] * len(self.cracks), self.bounds, [],
                              [Cavity.circle(c, r) for c, r in self.voids])


def _inclined_points(a: float, beta_deg: float) -> tuple:
    d = a * np.array([np.cos(np.radians(beta_deg)), np.sin(np.radians(beta_deg))])
    return (tuple((-d).tolist()), tuple(d.tolist()))


SIF_PROBLEMS: dict[str, SIFProblem] = {
    # the verification problems above (their geometry, loads and supports)
    "griffith": SIFProblem((-5.0, -15.0, 5.0, 15.0), (((-1.0, 0.0), (1.0, 0.0)),), 1.0,
                           tractions=((TOP, (0.0, 1e6)),), rollers=((BOTTOM, 1),), points=(((0.0, -15.0), (0,)),),
                           closed_form=(analytic.griffith_tada(1e6, 1.0, 10.0), 0.0)),
    "edge": SIFProblem((0.0, -1.0, 1.0, 1.0), (((0.0, 0.0), (0.5, 0.0)),), 0.5,
                       tractions=((TOP, (0.0, 1e6)), (BOTTOM, (0.0, -1e6))),
                       points=(((1.0, -1.0), (0, 1)), ((1.0, 1.0), (0,))),
                       closed_form=(analytic.edge_crack(1e6, 0.5, 1.0), 0.0)),
    "inclined": SIFProblem((-5.0, -5.0, 5.0, 5.0), (_inclined_points(0.5, 30.0),), 0.5,
                           tractions=((TOP, (0.0, 1e6)), (BOTTOM, (0.0, -1e6))),
                           points=(((-5.0, -5.0), (0, 1)), ((5.0, -5.0), (1,))),
                           closed_form=tuple(analytic.inclined_crack(1e6, 0.5, np.radians(30.0)))),
    "sneddon": SIFProblem((-15.0, -15.0, 15.0, 15.0), (((-1.0, 0.0), (1.0, 0.0)),), 1.0, pressures=((0, 10e6),),
                          points=(((-15.0, -15.0), (0, 1)), ((15.0, -15.0), (1,))),
                          closed_form=(analytic.sneddon_KI(10e6, 1.0), 0.0)),
    # no closed form
    "void-crack": SIFProblem((-10.0, -10.0, 10.0, 10.0), (((1.0, 0.0), (2.0, 0.0)),), 1.0,
                             tractions=((TOP, (0.0, 1e6)), (BOTTOM, (0.0, -1e6))),
                             points=(((-10.0, -10.0), (0, 1)), ((10.0, -10.0), (1,))), voids=(((0.0, 0.0), 1.0),)),
    "stacked": SIFProblem((-20.0, -20.0, 20.0, 20.0), (((-1.0, 0.5), (1.0, 0.5)), ((-1.0, -0.5), (1.0, -0.5))), 1.0,
                          pressures=((0, 10e6), (1, 10e6)), points=(((-20.0, -20.0), (0, 1)), ((20.0, -20.0), (1,)))),
    "finite-plate": SIFProblem((-0.0105, -0.0155, 0.0105, 0.0155), (_inclined_points(0.005, 30.0),), 0.005,
                               tractions=((TOP, (0.0, 10e6)), (BOTTOM, (0.0, -10e6))),
                               points=(((-0.0105, -0.0155), (0, 1)), ((0.0105, -0.0155), (1,)))),
}


@functools.lru_cache(maxsize=8)
def sif_reference(name: str) -> dict:
    """Conforming-mesh SIFs of ``SIF_PROBLEMS[name]``: {(crack, end): (K_I, K_II)} (end 0
    or −1) on the mesh graded to a/500 at the tips, refined once (each triangle in four),
    with ``change``, the largest |ΔK|/K_I between the two meshes (its accuracy: 2e-5 to
    1.5e-4, 4.7e-4 for ``edge``)."""
    from dolfrac import conforming as cf

    pb = SIF_PROBLEMS[name]
    a = pb.a
    geo = cf.Geometry(pb.bounds, cracks=[cf.Crack(c) for c in pb.cracks],
                      holes=[cf.Hole(c, r) for c, r in pb.voids])
    x0, y0, x1, y1 = pb.bounds
    sizes = cf.MeshSizes(min(x1 - x0, y1 - y0) / 8, 0.002 * a, 0.05 * a, 0.25)
    sup = cf.Supports(rollers=tuple((SIDE_NAMES[b], c) for b, c in pb.rollers), points=tuple(pb.points))
    loads = cf.Loads(tractions={SIDE_NAMES[b]: t for b, t in pb.tractions},
                     crack_pressure=tuple(dict(pb.pressures).get(k, 0.0) for k in range(len(pb.cracks))))
    K = []
    for refine in (0, 1):
        prob = cf.ElasticProblem(cf.build_mesh(geo, sizes, refine=refine), Material(E, NU), sup)
        prob.solve(loads)
        ii = cf.InteractionIntegral(prob)
        K.append({(t.crack, -1 if t.end else 0): np.mean([(r.KI, r.KII) for r in ii.evaluate(t, cf.default_radii(t))],
                                                          axis=0) for t in cf.tips(geo)})
    scale = max(abs(v[0]) for v in K[1].values())
    change = max(np.abs(K[1][k] - K[0][k]).max() / scale for k in K[1])
    return {"K": K[1], "change": float(change)}


GRADED_DISK, GRADED_LINE = 1.0, 2.0  # graded meshes: h in a disk of radius a at the tips, 2h along the cracks


def sif_mesh(pb: SIFProblem, h: float, graded: bool, comm=MPI.COMM_WORLD):
    """The XFEM mesh of a refinement study, element size h (m) at the tips.
    ``graded``: h in a disk of radius a around each tip (the interaction-integral
    domain: with h in a disk of a/4 only, K_I of Sneddon's crack was 0.5 % low at
    a/15), 2h along the cracks, h along the voids' walls (at 2h, K_I of the crack at a
    void was 0.33 % low at a/15, at h 0.28 %), growing over a; else (uniform) h in the
    box of the cracks and voids widened by a. Both grow over a to the far-field size
    min(4h, a/4): with 8h, at most a/2, the far field alone made K_I of the Griffith
    plate 1.6 % low at h = a/15."""
    a = pb.a
    x0, y0, x1, y1 = pb.bounds
    segs = [(p, q) for c in pb.cracks for p, q in zip(c[:-1], c[1:])]
    if graded:
        tips = [t.position.tolist() for t in pb.geometry().tips()]
        refine = [{"disk": [p, GRADED_DISK * a], "h": h, "width": a} for p in tips]
        refine += [{"segment": [list(p), list(q)], "h": GRADED_LINE * h, "width": a} for p, q in segs]
        refine += [{"ring": [list(c), r], "h": h, "width": a} for c, r in pb.voids]
    else:
        pts = np.array([p for c in pb.cracks for p in c] + [np.add(c, d) for c, r in pb.voids
                                                              for d in ((-r, -r), (r, r))])
        lo, hi = np.maximum(pts.min(axis=0) - a, (x0, y0)), np.minimum(pts.max(axis=0) + a, (x1, y1))
        refine = [{"box": [*lo.tolist(), *hi.tolist()], "h": h, "width": a}]
    return meshing.build("plate", comm=comm, width=x1 - x0, height=y1 - y0, h=min(4 * h, 0.25 * a),
                         center=((x0 + x1) / 2, (y0 + y1) / 2), refine=refine)


def sif_solve(pb: SIFProblem, n: int, graded: bool = False) -> tuple[list[dict], object, object]:
    """The XFEM solve of ``pb`` on ``sif_mesh`` at tip element h = a/n: (the SIFs of
    ``ElasticModel.sifs``, the state, the mesh)."""
    md = sif_mesh(pb, pb.a / n, graded)
    model = ElasticModel(md, Material(E, NU), Loads(tractions=dict(pb.tractions), pressures=dict(pb.pressures)),
                         [Constraint(tuple(c), point=tuple(p)) for p, c in pb.points]
                         + [Constraint((c,), boundary=b) for b, c in pb.rollers])
    st = model.solve(pb.geometry())
    return model.sifs(st), st, md


def sif_study_rows(name: str, n: int, graded: bool = False) -> Iterator[dict]:
    """Rows of one XFEM solve of ``SIF_PROBLEMS[name]`` at tip element h = a/n against
    the conforming reference: per tip, K_I and K_II errors relative to the reference
    K_I (and to the closed form where there is one), checked against ``sif_tolerance``,
    the path-independence spread over the three domain radii, the largest radius and
    the tip element."""
    t0 = time.perf_counter()
    ref = sif_reference(name)
    pb = SIF_PROBLEMS[name]
    sifs, st, md = sif_solve(pb, n, graded)
    mesh = "graded" if graded else "uniform"
    for s in sifs:
        K_ref = ref["K"][(s["crack"], s["end"])]
        common = {"case": name, "mesh": mesh, "n": n, "tip": [s["crack"], s["end"]], "h_tip": st.es.tip_h[s["tip"]],
                  "R": s["radii"][-1]["R"], "spread": s["spread"], "reference_change": ref["change"],
                  "cells": md.mesh.topology.index_map(2).size_global,
                  "time_s": round(time.perf_counter() - t0, 3)}
        for i, mode in enumerate(("K_I", "K_II")):
            err = (s[mode.replace("_", "")] - K_ref[i]) / abs(K_ref[0])  # relative to K_I
            tol = sif_tolerance(n)
            row = {**common, "quantity": f"{mode} crack {s['crack']} end {s['end']}, {mesh} h = a/{n}",
                   "value": s[mode.replace("_", "")], "reference": float(K_ref[i]), "error": err,
                   "rel_error": abs(err), "tolerance": tol, "pass": bool(abs(err) <= tol)}
            if pb.closed_form is not None:
                row["closed_form"] = float(pb.closed_form[i])
            yield row


SIF_STUDY_N = (15, 30, 60)  # tip elements per crack scale a


def sif_tolerance(n: int) -> float:
    """The target |K error|/K_I of issue 12 at tip element h = a/n: 0.3 % at moderate
    meshes (a/15 to a/59), 0.1 % at fine ones (a/60 and finer)."""
    return 1e-3 if n >= 60 else 3e-3


def sif_study(name: str, ns=SIF_STUDY_N) -> Iterator[dict]:
    """``sif_study_rows`` on uniform, then graded meshes, h = a/n for n in ``ns``."""
    for graded in (False, True):
        for n in ns:
            yield from sif_study_rows(name, n, graded)


def mesh_study(fn: Callable[..., Iterator[dict]], hs: tuple[float, ...]) -> Iterator[dict]:
    """The problem ``fn`` on the meshes h in ``hs`` (m, coarse to fine; rows carry ``h``)."""
    for h in hs:
        for row in fn(h):
            yield {**row, "h": h}


STUDIES: dict[str, Callable[[], Iterator[dict]]] = {
    **{name: functools.partial(sif_study, name) for name in SIF_PROBLEMS},
    "closed": functools.partial(mesh_study, closed, (0.4, 0.2, 0.1, 0.05)),
    "t-junction": functools.partial(mesh_study, t_junction, (0.04, 0.02, 0.01)),
    "x-junction": functools.partial(mesh_study, x_junction, (0.04, 0.02, 0.01)),
}


def study(name: str) -> Iterator[dict]:
    """A refinement study (``dolfrac verify --study NAME``): for the problems of
    ``SIF_PROBLEMS``, the SIFs on uniform and graded meshes, h = a/15, a/30, a/60,
    against their conforming reference (``sif_study``; rows carry ``n``, ``mesh``,
    ``h_tip``, ``R``, the signed ``error`` relative to the reference K_I and the
    ``spread``); ``closed``: the problem on four meshes (``mesh_study``); or
    ``robustness`` (``dolfrac.robustness.study``: KGD runs over meshes and paths)."""
    if name == "robustness":
        from dolfrac import robustness

        yield from robustness.study()
        return
    if name not in STUDIES:
        raise ValueError(f"no refinement study for {name!r}; choose from {sorted(STUDIES) + ['robustness']}")
    yield from STUDIES[name]()
