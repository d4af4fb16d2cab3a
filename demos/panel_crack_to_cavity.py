"""Crack drawn into a cavity: the validation panel of the paper's Section 3 (Figs. 6-8).

An edge crack (length 1.2 m, from the left edge at mid-height) in a 3 m x 3 m plane
stress panel pulled by sigma = 5 kPa on its top edge grows towards a circular cavity
(radius 0.2 m, centred 0.7 m ahead of the tip and 0.1 m above the crack line). The
cavity is a level set: the mesh does not see it. Each step:

* the enriched elasticity problem is solved (Heaviside + branch functions of Eq. (8),
  cavity as a void, penetration enrichment of Eq. (9) once the crack has entered);
* K_I, K_II come from the interaction integral, the kink angle from Eq. (18);
* the load is scaled so that K_e = K_IC (Eq. (17)) - the problem is linear - and the
  tip advances by 0.045 m.

The stress concentration of the traction-free cavity attracts the tip: the path bends
up into the cavity, which it enters after ~12 steps (the paper: 15 steps with 3,400
quadrilaterals; Nguyen et al.'s meshfree path is the same shape).

Outputs (``results/panel_crack_to_cavity`` or ``--out``): ``tips.csv`` (tip path,
SIFs and load factor per step), ``summary.json``, ``path.png`` (like Fig. 8),
``displacement.png`` (vertical displacement and enriched nodes by kind at the last
step, deformation x200, like Fig. 7), ParaView files ``fields.xdmf`` (background mesh,
time series) and ``cut_XXXX`` (the cut mesh with the discontinuous displacement).

Run:  python demos/panel_crack_to_cavity.py [--out DIR] [--max-steps N]
"""

import argparse
import sys
from pathlib import Path

import dolfrac  # noqa: F401  (imports dolfinx_solver first when present)
from dolfrac import driver, plot
from dolfrac.driver import loop
from dolfrac.case import load_case

HERE = Path(__file__).parent


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/panel_crack_to_cavity"))
    ap.add_argument("--max-steps", type=int, default=None, help="stop earlier (smoke test)")
    args = ap.parse_args(argv)

    case = load_case(HERE / "panel_crack_to_cavity.toml")
    if args.max_steps is not None:
        case = case.model_copy(update={"propagation": case.propagation.model_copy(
            update={"max_steps": args.max_steps})})
    summary = driver.run_case(case, args.out)

    # Fig. 7: rebuild the last step from its saved geometry and draw u_y, deformed x200
    setup = driver.build(case)
    last = sorted((args.out / "steps").glob("state_*.json"))[-1]
    loop.load_geometry(last, setup.geometry)
    state = setup.model.solve(setup.geometry)
    plot.plot_state(setup.model, state, args.out / "displacement.png", field="uy", scale=200.0,
                    title=f"vertical displacement, step {summary['steps']} (deformation x200)")
    tip = summary["tips"][0]
    print(f"{summary['status']}: {summary['steps']} steps, tip {tip['state']} at "
          f"({tip['position'][0]:.4f}, {tip['position'][1]:.4f}) m; wall {summary['wall_time_s']['total']} s")
    return summary


if __name__ == "__main__":
    main(sys.argv[1:])
