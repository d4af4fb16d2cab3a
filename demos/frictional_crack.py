"""A closed frictional crack slides under compression: the paper's Section 3 check (Figs. 9-11).

A crack 2a = 10 m at 50 deg to x runs through the centre of a square plate under
sigma_y = 5 MPa compression on the top edge (bottom fixed in y, bottom-left corner in
x), E = 20 GPa, nu = 0.2. Its faces carry penalty contact and Coulomb friction
(``dolfrac.forms.contact``: k_N = k_T = 1e4 GPa/m, phi_f = pi/10, c_f = 0): the resolved
shear tau = 2.462 MPa exceeds tan(phi_f) sigma_n = 0.671 MPa, so the crack slides under
tau_eff = 1.791 MPa, with the slip 4(1 - nu^2)/E tau_eff sqrt(a^2 - s^2) of an infinite
plate (Fig. 11's comparison). Two plates: the paper's 20 m square (its own finite-size
slip) and a 100 m one (10x the crack: the closed form, ``dolfrac verify friction``).
With phi_f = 55 deg the crack sticks.

Outputs (``results/frictional_crack`` or ``--out``): ``slip.png`` and ``slip.csv`` (slip
along the crack, both plates and the closed form, Fig. 11), ``s1.png`` (maximum
principal stress of the 20 m plate, Fig. 10), ``summary.json`` (max slip, normal jump,
stick slip).

Run:  python demos/frictional_crack.py [--out DIR] [--h H]   (serial)
"""

import argparse
from pathlib import Path

import dolfrac  # noqa: F401  (first: it imports dolfinx_solver before dolfinx when installed)
import numpy as np

from dolfrac import analytic, io, plot
from dolfrac.xfem import evaluate
from dolfrac.verification import FRICTION_PHI, FRICTIONAL, FRICTIONAL_DIRECTION, STICK_PHI, frictional_crack


def slip_profile(state, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slip and normal jump (m) at arc positions s (m) along the crack (through the
    origin along FRICTIONAL_DIRECTION), from the fields 1e-9 m either side of it."""
    d = FRICTIONAL_DIRECTION
    n = np.array([-d[1], d[0]])
    x = s[:, None] * d
    up, _ = evaluate.at_points(state.es, state.w, state.u_bg, x + 1e-9 * n)
    dn, _ = evaluate.at_points(state.es, state.w, state.u_bg, x - 1e-9 * n)
    jump = up - dn
    return np.abs(jump @ d), jump @ n


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/frictional_crack"))
    ap.add_argument("--h", type=float, default=0.2, help="cell size along the crack (m)")
    args = ap.parse_args(argv)
    c = FRICTIONAL
    a = c["a"]
    s = np.linspace(-0.99, 0.99, 199) * a
    runs, summary = {}, {}
    for name, L, h_far in (("20 m plate (paper)", 20.0, 1.0), ("100 m plate", 100.0, 2.0)):
        model, st, tau_eff = frictional_crack(FRICTION_PHI, args.h, L, h_far)
        slip, gap = slip_profile(st, s)
        runs[name] = slip
        summary[name] = {"max_slip_m": float(np.nanmax(slip)), "max_abs_normal_jump_m": float(np.nanmax(np.abs(gap))),
                         "cells": int(model.md.mesh.topology.index_map(2).size_global)}
        if L == 20.0:
            plot.plot_state(model, st, args.out / "s1.png", field="s1",
                            title="maximum principal stress, 20 m plate (Fig. 10)")
    ref = analytic.frictional_slip(s, a, c["E"], c["nu"], tau_eff)
    summary["closed_form_max_slip_m"] = float(ref.max())
    summary["tau_eff_Pa"] = tau_eff
    _, st_stick, _ = frictional_crack(STICK_PHI, args.h, 100.0)
    summary["stick_max_slip_m"] = float(np.nanmax(slip_profile(st_stick, s)[0]))
    plot.plot_series(args.out / "slip.png", None, {k: (s, 1e3 * v) for k, v in runs.items()},
                     "position along the crack s (m)", "slip (mm)", "slip of the frictional crack (Fig. 11)",
                     reference={"closed form (infinite plate)": (s, 1e3 * ref)})
    io.write_table(args.out / "slip.csv", [{"s": si, "closed_form": r, **{k: v[i] for k, v in runs.items()}}
                                           for i, (si, r) in enumerate(zip(s, ref))])
    io.write_json(args.out / "summary.json", summary)
    for k, v in summary.items():
        print(f"{k}: {v}")
    return summary


if __name__ == "__main__":
    main()
