"""UFL-form experimentation: swap the constitutive law without touching the assembler.

The rock's law enters dolfrac as a plain function ``sigma(eps)`` built by a factory
``law(E, nu, plane)``; ``forms.elasticity.linear_elastic`` is the default (Hooke's law).
Here the same Griffith problem (centre crack 2a = 2 m, plate 10 m × 30 m, σ = 1 MPa,
plane strain) is solved with Hooke's law and with a transversely isotropic law whose
stiffness across the crack plane is reduced (a layered rock: E_y = E/2), written in
five lines of UFL below. Nothing else changes: the enriched space, the cut quadrature,
the prolongation and the solver are the same.

For the isotropic law the opening volume is compared with 2πσa²/E' (infinite plate);
the softer-across law opens more. (The interaction integral assumes isotropy, so only
the displacement-based quantity is compared for the layered rock.)

Run:  python demos/constitutive_law.py [--out DIR]
"""

import argparse
from pathlib import Path

import dolfrac  # noqa: F401  (first: it imports dolfinx_solver before dolfinx when installed)
import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from dolfrac import analytic, meshing, xfem
from dolfrac.forms.elasticity import Loads, Material, cut_measures, linear_elastic, opening
from dolfrac.io import write_json
from dolfrac.models.elastic import Constraint, ElasticModel
from dolfrac.xfem import fields
from dolfrac.xfem.geometry import Crack


def layered(E, nu, plane):
    """Plane-strain law with E_x = E, E_y = E/2 (stiffness matrix in Voigt form,
    C = [[c11, c12, 0], [c12, c22, 0], [0, 0, c66]] with the isotropic c's scaled)."""
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))

    def sigma(eps):
        sxx = (lam + 2 * mu) * eps[0, 0] + lam * eps[1, 1]
        syy = lam * eps[0, 0] + 0.5 * (lam + 2 * mu) * eps[1, 1]
        sxy = 2 * mu * eps[0, 1]
        return ufl.as_matrix([[sxx, sxy], [sxy, syy]])

    return sigma


def opening_volume(state) -> float:
    es = state.es
    _, _, dS = cut_measures(es)
    n = ufl.FacetNormal(es.cmesh)
    V = fem.assemble_scalar(fem.form(opening(fields.jump(es, state.w), n("+")) * dS(es.hf_tags)))
    return es.comm.allreduce(V, op=MPI.SUM)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("results/constitutive_law"))
    args = ap.parse_args(argv)
    md = meshing.build("plate", width=10.0, height=30.0, h=0.25,
                       refine=[{"segment": [[-1.5, 0.0], [1.5, 0.0]], "h": 0.05, "width": 2.0}])
    mat = Material(30e9, 0.2)
    results = {}
    for name, law in (("hooke", linear_elastic), ("layered (E_y = E/2)", layered)):
        model = ElasticModel(md, mat, Loads(tractions={4: (0.0, 1e6)}),
                             [Constraint((1,), boundary=3), Constraint((0,), point=(0.0, -15.0))], constitutive=law)
        state = model.solve(xfem.Geometry([Crack([[-1.0, 0.0], [1.0, 0.0]])]))
        results[name] = {"opening_volume_m2": opening_volume(state)}
    ref = 2 * np.pi * 1e6 * 1.0**2 / analytic.plane_strain_modulus(mat.E, mat.nu)
    results["hooke"]["infinite_plate_reference_m2"] = ref
    results["ratio layered/hooke"] = (results["layered (E_y = E/2)"]["opening_volume_m2"]
                                      / results["hooke"]["opening_volume_m2"])
    write_json(args.out / "summary.json", results)
    if MPI.COMM_WORLD.rank == 0:
        for k, v in results.items():
            print(k, v)
    return results


if __name__ == "__main__":
    main()
