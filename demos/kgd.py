"""KGD: a plane-strain hydraulic fracture driven by fluid injected at its centre.

The Khristianovic–Geertsma–de Klerk (KGD) fracture is the plane-strain benchmark of
hydraulic fracturing: a straight crack of half-length l(t) in an infinite elastic
medium, opened by a Newtonian fluid pumped at its centre at a constant rate. Here the
crack is bi-wing: it starts as a 1 m crack (l = 0.5 m) along y = 0 at the centre of a
20 m × 20 m square, the fluid enters at x = 0, and both tips grow symmetrically.

**Q0 is the total injection rate, into both wings** (Q0/2 flows into each wing), the
convention of ``dolfrac.analytic`` and ``docs/verification.md``.

The problem is solved fully coupled, as in the paper's Section 2:

* elasticity (Eq. (5)) with XFEM enrichment (Heaviside + branch functions) and the
  fluid pressure p on the crack faces;
* Reynolds lubrication (Eq. (6)) along the crack, cubic law, zero leak-off, no fluid lag
  (the fluid front is at the tip);
* one monolithic Newton solve for [u, enriched dofs, p] per trial time step, and a time
  control that picks Δt so that the tips are exactly critical after each fixed length
  increment: K_e = K_IC (the paper's condition, ``--tip lefm``, the default of the
  toughness regime), or the aperture near the tip on the universal tip asymptote at the
  tip speed (``--tip universal``, the default of the viscosity regime, where the
  toughness boundary layer at the tip is far below the element size; see
  ``dolfrac.asymptote``).

The computed half-length l(t), aperture w(0, t) and net pressure p_net(0, t) at the
injection point are compared with the closed form of the chosen regime
(``dolfrac.analytic.kgd_toughness`` or ``kgd_viscosity``); the dimensionless
toughness K_m says which regime applies.

Outputs (``results/kgd`` or ``--out``): ``kgd.csv`` (one row per step, rewritten after
every step so that a crash keeps the data), ``summary.json``, ``length.png``,
``aperture.png``, ``pressure.png``.

Run:  python demos/kgd.py [--out DIR] [--regime toughness|viscosity] [--h H]
                          [--steps N] [--increment DA] [--tip lefm|universal]
Exit status 1 (with the steps computed so far written) if a Newton solve fails.
"""

# ## The physics
#
# Plane strain, E' = E/(1 − ν²). Along the crack (arc length x from the injection
# point, |x| < l) the aperture w(x, t) and the fluid pressure p(x, t) satisfy
#
#   elasticity:   w = w[p]  (the crack opened by p on its faces; no far field, so the
#                            net pressure p_net = p − σ_h is p itself),
#   lubrication:  ∂w/∂t = ∂/∂x ( w³/(12μ) ∂p/∂x )           (cubic law, no leak-off),
#   injection:    the flux into the crack at x = 0 is Q0 (Q0/2 into each wing),
#   tips:         w = 0 and K_I = K_IC at x = ±l (propagation in mobile equilibrium).
#
# Global volume balance: ∫ w dx = Q0 t at every t. The solver conserves it exactly by
# construction; the demo reports (injected − stored)/injected.
#
# Two dissipation mechanisms compete: fracturing the rock (K_IC) and pumping viscous
# fluid into the thin crack (μ). Their ratio is the time-independent dimensionless
# toughness (Detournay 2004), with K' = √(32/π) K_IC and μ' = 12μ,
#
#   K_m = K' (E'³ μ' Q0)^(−1/4).
#
# K_m ≳ 4: toughness-dominated (K-vertex). The pressure is almost uniform, the opening
# is Sneddon's ellipse and
#
#   l = 0.9324 (E'Q0t/K')^(2/3),  w(0) = 0.6828 (K'²Q0t/E'²)^(1/3),
#   p_net = 0.1831 (K'⁴/(E'Q0t))^(1/3).
#
# K_m ≲ 1: viscosity-dominated (M-vertex, exact for K_m = 0):
#
#   l = 0.616 (E'Q0³t⁴/μ')^(1/6),  w(0) = 1.134 (μ'Q0³t²/E')^(1/6),
#   p_net(0) = 0.545 (μ'E'²/t)^(1/3).
#
# The toughness-regime fracture starts from a closed 1 m crack at t = 0 instead of from a
# point, so it forgets its initial condition only after a while: errors are judged after
# the first 10 % of the run (docs/verification.md, rows kgd-k and kgd-m). The viscosity
# regime starts from the M-vertex opening at l = 0.5 m, both tips one increment further
# (``hydraulic.moving_start``): filling a closed crack of viscous fluid without a
# lag would first suck its tips shut.

import argparse
import sys
import time
from pathlib import Path

import dolfrac  # noqa: F401  (first: imports dolfinx_solver, the MPI/PETSc wheel, when present)
import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from dolfrac import analytic, driver, io, plot, verification
from dolfrac.forms.elasticity import cut_measures, opening
from dolfrac.models.hydraulic import initial_state, moving_start
from dolfrac.propagation import advance as adv
from dolfrac.solver import SolveError
from dolfrac.xfem import fields

# ## Parameters
#
# The rock is the same in both regimes (E = 30 GPa, ν = 0.2). The toughness regime is
# the verification case ``kgd-k`` (``dolfrac.verification.kgd_k``): K_m ≈ 8. The
# viscosity regime lowers the toughness ten times and raises μ (×1000) and Q0 (×10):
# K_m ≈ 0.08.
E, NU = verification.E, verification.NU  # 30 GPa, 0.2: the rock of the verification cases
REGIMES = {
    "toughness": {"K_IC": 2e6, "mu": 1e-5, "Q0": 1e-4,
                  "tolerance": {"l": 0.03, "w(0)": 0.03, "p_net(0)": 0.03}},
    "viscosity": {"K_IC": 0.2e6, "mu": 0.01, "Q0": 1e-3,
                  "tolerance": {"l": 0.03, "w(0)": 0.03, "p_net(0)": 0.06}},
}
L_DOMAIN, A0 = 20.0, 0.5  # square side (m), initial half-length (m)
QUANTITIES = (("l", "l"), ("w(0)", "w0"), ("p_net(0)", "p0"))  # (name, key of the closed form)


def closed_form(regime: str, t) -> dict:
    """Closed-form l (m), w0 (m), p0 (Pa) of ``regime`` at times ``t`` (s)."""
    c = REGIMES[regime]
    if regime == "toughness":
        return analytic.kgd_toughness(t, E, NU, c["K_IC"], c["Q0"])
    return analytic.kgd_viscosity(t, E, NU, c["mu"], c["Q0"])


# ## The model
#
# The set-up of the verification cases (``dolfrac.verification.kgd_setup``), run here
# step by step. A 20 m square meshed at h = 0.25 m, refined to ``h`` in a 1 m wide
# band along the crack line (|x| ≤ 2 m, or further if the crack will grow beyond it).
# The square is 20 times the initial crack and still > 6 times the final one at the
# defaults: the finite width raises K_I by a factor ≈ √sec(πl/W) (Tada's strip formula),
# 1.0 % at l = 1.25 m and 1.6 % at l = 1.6 m, the end of a default run. Rigid-body
# motion is removed by pinning the bottom-left corner and the vertical displacement of
# the bottom-right corner; there is no far-field stress.


def build(h: float, regime: str, final_half_length: float, tip: str):
    c = REGIMES[regime]
    # the hydraulic fracture is crack 0 of the geometry, fed at its centre (0, 0)
    return verification.kgd_setup(h, c["mu"], c["Q0"], c["K_IC"], band=max(2.0, final_half_length + 0.4), tip=tip)


# ## One row per step
#
# The run loop (``dolfrac.driver``) reports, per step (pressure.csv rows), the time t at
# which the current crack is critical, the
# total length (both wings), p and w at the injection point and the volumes. To each row
# the demo adds the half-length l = length/2 (the mean of the two wings), the closed
# form at the same t and the signed relative errors value/reference − 1.


def with_reference(row: dict, regime: str) -> dict:
    ref = closed_form(regime, row["t"])
    out = {**row, "l": row["length"] / 2, "l_ref": float(ref["l"]), "w0_ref": float(ref["w0"]),
           "p0_ref": float(ref["p0"])}
    for name, key in QUANTITIES:
        val = {"l": out["l"], "w0": row["w_inj"], "p0": row["p_inj"]}[key]
        out[f"err_{key}"] = val / out[f"{key}_ref"] - 1.0
    return out


def worst_errors(rows: list[dict]) -> dict:
    """Largest |relative error| per quantity over the steps with t ≥ 10 % of the last t."""
    if not rows:
        return {}
    late = [r for r in rows if r["t"] >= 0.1 * rows[-1]["t"]]
    return {name: max(abs(r[f"err_{key}"]) for r in late) for name, key in QUANTITIES}


# Each wing on its own: the tip positions and the propagation ratio (K_e/K_IC, or the
# aperture over the universal asymptote) of the left (end 0 of the polyline) and right
# (end 1) tips. With K_e = K_IC a tip advances only if K_e ≥ 0.99 K_IC, so on a mesh
# that is not symmetric one wing can lag a step behind the other; with the universal
# asymptote both advance, in proportion to their speeds.


def tip_columns(solved) -> dict:
    out = {}
    for s, r in zip(solved.sifs, solved.ratios):
        side = "left" if s["end"] == 0 else "right"
        out[f"x_{side}"] = s["position"][0]
        out[f"ratio_{side}"] = float(r)
    return out


# ## Volume balance, twice
#
# The lubrication equation conserves the volume of the discrete aperture w = [[u]]·n
# on the HF facets of the cut mesh: summed over all fluid nodes (the pressure hats sum
# to one along the crack), Eq. (6) says ∫_Γ w dΓ = Q0 t exactly. The run loop measures
# the stored volume from the opening at the Gauss points of the crack facets, exactly
# as the forms integrate it (``xfem.evaluate.crack_traces``; it also carries the old
# volume into the next step); the demo assembles ∫_Γ w dΓ as a form as well, so that
# the CSV shows both balances (``balance_error`` and ``balance_error_form``), equal to
# round-off.


def stored_volume_form(solved) -> float:
    es, w = solved.es, solved.state.w
    _, _, dS = cut_measures(es)
    aperture = opening(fields.jump(es, w), ufl.FacetNormal(es.cmesh)("+"))
    V = fem.assemble_scalar(fem.form(aperture * dS(es.hf_tags)))
    return es.comm.allreduce(V, op=MPI.SUM)


# ## Figures
#
# The computed histories (dots) against the closed form of the regime (dashed), drawn
# on a fine time grid from the first to the last computed time.


def figures(out: Path, rows: list[dict], regime: str) -> list[Path]:
    if not rows:
        return []
    t = np.array([r["t"] for r in rows])
    tr = np.linspace(t[0], t[-1], 200)
    ref = closed_form(regime, tr)
    Km = analytic.kgd_Km(E, NU, REGIMES[regime]["K_IC"], REGIMES[regime]["mu"], REGIMES[regime]["Q0"])
    tag = f"{regime}-dominated KGD, K_m = {Km:.2f}"
    label = f"closed form ({'K' if regime == 'toughness' else 'M'}-vertex)"
    col = lambda k: np.array([r[k] for r in rows])  # noqa: E731
    return [
        plot.plot_series(out / "length.png", t, {"XFEM": col("l")}, "t (s)", "half-length l (m)",
                         f"half-length, {tag}", reference={label: (tr, ref["l"])}),
        plot.plot_series(out / "aperture.png", t, {"XFEM": 1e3 * col("w_inj")}, "t (s)",
                         "w(0, t) (mm)", f"aperture at the injection point, {tag}",
                         reference={label: (tr, 1e3 * ref["w0"])}),
        plot.plot_series(out / "pressure.png", t, {"XFEM": 1e-6 * col("p_inj")}, "t (s)",
                         "p_net(0, t) (MPa)", f"net pressure at the injection point, {tag}",
                         reference={label: (tr, 1e-6 * ref["p0"])}),
    ]


# ## The run


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/kgd"), help="output directory")
    ap.add_argument("--regime", choices=sorted(REGIMES), default="toughness",
                    help="parameter set and closed form to compare with")
    ap.add_argument("--h", type=float, default=0.025, help="mesh size along the crack (m)")
    ap.add_argument("--steps", type=int, default=11, help="number of tip advances")
    ap.add_argument("--increment", type=float, default=0.1, help="tip advance per step (m)")
    ap.add_argument("--tip", choices=("lefm", "universal"), default=None,
                    help="propagation condition (default: lefm for toughness, universal for viscosity)")
    args = ap.parse_args(argv)
    args.tip = args.tip or ("lefm" if args.regime == "toughness" else "universal")
    moving = args.regime == "viscosity"
    final_l = A0 + (args.steps + moving) * args.increment
    if args.h <= 0 or args.steps < 0 or args.increment <= 0:
        ap.error("--h and --increment must be > 0, --steps >= 0")
    if final_l > 0.25 * L_DOMAIN:
        ap.error(f"final half-length {final_l:g} m is too close to the {L_DOMAIN:g} m boundary")

    comm = MPI.COMM_WORLD
    say = print if comm.rank == 0 else (lambda *a, **k: None)
    c = REGIMES[args.regime]
    Km = float(analytic.kgd_Km(E, NU, c["K_IC"], c["mu"], c["Q0"]))
    say(f"KGD, {args.regime} regime: E = {E / 1e9:g} GPa, ν = {NU:g}, K_IC = {c['K_IC'] / 1e6:g} MPa·m^½, "
        f"μ = {c['mu']:g} Pa·s, Q0 = {c['Q0']:g} m²/s (total, both wings) → K_m = {Km:.3g}")

    t_start = time.perf_counter()
    md, hm, geo = build(args.h, args.regime, final_l, args.tip)
    obstacles = adv.Obstacles(md.bounds, [], [])
    fs = moving_start(hm, geo, obstacles, args.increment) if moving else initial_state(hm, geo)
    csv_path = args.out / "kgd.csv"
    rows: list[dict] = []
    clock = [time.perf_counter()]

    # After every step: add the closed form, the errors and the wall time of the step
    # (mesh cut, enriched space, all trial Newton solves, SIFs), and rewrite the CSV.
    def on_step(solved, recorder) -> None:
        now = time.perf_counter()
        row = recorder.step_rows[-1]
        stored = stored_volume_form(solved)
        rows.append({**with_reference(row, args.regime), **tip_columns(solved), "stored_form": stored,
                     "balance_error_form": (row["injected"] - stored - row["leaked"]) / row["injected"],
                     "wall_s": now - clock[0]})
        clock[0] = now
        io.write_table(csv_path, rows, comm)
        r = rows[-1]
        say(f"step {solved.step:3d}  t = {r['t']:.4g} s  l = {r['l']:.3f} m ({r['err_l']:+.2%})  "
            f"w(0) = {1e3 * r['w_inj']:.4g} mm ({r['err_w0']:+.2%})  "
            f"p(0) = {r['p_inj'] / 1e6:.4g} MPa ({r['err_p0']:+.2%})  "
            f"{r['dt_trials']} trials, {r['newton']} Newton its, {r['wall_s']:.1f} s")

    status, error = "completed", None
    try:
        strategy = driver.FluidDriven(hm, args.increment, fs, dt0=0.1 * fs.t if moving else 1.0)
        driver.run(driver.Setup(hm.el, geo, obstacles, args.increment, args.steps), strategy, on_step=on_step)
    except SolveError as exc:
        status, error = "failed", str(exc)

    # ## Summary
    wall = time.perf_counter() - t_start
    worst = worst_errors(rows)
    summary = {
        "regime": args.regime, "K_m": Km, "status": status, "error": error,
        "failed_at_step": None if status == "completed" else len(rows),
        "parameters": {"E": E, "nu": NU, "K_IC": c["K_IC"], "mu": c["mu"], "Q0": c["Q0"],
                       "Q0_is": "total injection rate into both wings (m²/s)", "h": args.h,
                       "steps": args.steps, "increment": args.increment, "initial_half_length": A0,
                       "tip_condition": args.tip, "start": "M-vertex, moving" if moving else "closed crack",
                       "domain": [L_DOMAIN, L_DOMAIN]},
        "steps_done": len(rows),
        "t_end": rows[-1]["t"] if rows else None,
        "final_half_length": rows[-1]["l"] if rows else None,
        "max_rel_error_after_10pct": worst,
        "final_rel_error": ({name: abs(rows[-1][f"err_{key}"]) for name, key in QUANTITIES} if rows else {}),
        "tolerance": c["tolerance"],
        "within_tolerance": {k: bool(v <= c["tolerance"][k]) for k, v in worst.items()},
        "max_balance_error": max((abs(r["balance_error"]) for r in rows), default=None),
        "max_balance_error_form": max((abs(r["balance_error_form"]) for r in rows), default=None),
        "wall_time_s": {"total": wall, "per_step_mean": float(np.mean([r["wall_s"] for r in rows])) if rows else None},
    }
    figs = figures(args.out, rows, args.regime)
    summary["files"] = [*([csv_path] if rows else []), args.out / "summary.json", *figs]
    io.write_json(args.out / "summary.json", summary, comm)

    if status != "completed":
        known = f"Both regimes (here K_m = {Km:.2g}) are expected to converge: please report this."
        say(f"\nFAILED after {len(rows)} step(s) of {args.steps + 1}: the coupled solve failed ({error}).\n"
            f"{known} " + (f"The steps computed so far are in {csv_path}; see also " if rows else "See ")
            + f"{args.out / 'summary.json'}.",
            file=sys.stderr)
        raise SystemExit(1)

    say(f"\n{'quantity':<10} {'max |error|, t ≥ 0.1 t_end':>27} {'final step':>11} {'tolerance':>10}")
    for name, _ in QUANTITIES:
        say(f"{name:<10} {worst[name]:>27.2%} {summary['final_rel_error'][name]:>11.2%} "
            f"{c['tolerance'][name]:>10.0%}")
    say(f"volume balance, max |injected − stored|/injected: {summary['max_balance_error']:.2e} "
        f"(stored from the facet traces), {summary['max_balance_error_form']:.2e} (∫ w dΓ assembled)")
    say(f"wall time {wall:.1f} s ({summary['wall_time_s']['per_step_mean']:.1f} s per step); "
        f"output in {args.out}")
    return summary


if __name__ == "__main__":
    main(sys.argv[1:])
