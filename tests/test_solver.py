"""The PETSc side of ``dolfrac.solver.EnrichedProblem``: the options a case gives reach
every object they configure, including those PETSc creates inside the solve."""

import numpy as np

from dolfrac import meshing, solver as slv, xfem
from dolfrac.forms.elasticity import Loads, Material
from dolfrac.models.elastic import Constraint, ElasticModel
from dolfrac.verification import BOTTOM, TOP
from dolfrac.xfem.geometry import Crack


def test_mumps_options_reach_the_factorisation():
    """MUMPS reads its ICNTLs when PCSetUp creates the factor, inside the first solve:
    a case's ``mat_mumps_icntl_14`` (workspace, %) is used, and a linear problem
    factorises with AMD (``solver.ONE_FACTORISATION``) unless the case says otherwise."""
    md = meshing.build("plate", width=4.0, height=4.0, h=0.25)
    loads = Loads(tractions={TOP: (0.0, 1e6), BOTTOM: (0.0, -1e6)})
    constraints = [Constraint((0, 1), point=(-2.0, -2.0)), Constraint((1,), point=(2.0, -2.0))]
    geo = xfem.Geometry([Crack([[-0.5, 0.1], [0.5, 0.1]])])
    amd = slv.ONE_FACTORISATION["mat_mumps_icntl_7"]
    for options, icntl_7, icntl_14 in (({"mat_mumps_icntl_14": 60}, amd, 60), ({"mat_mumps_icntl_7": 5}, 5, None)):
        model = ElasticModel(md, Material(30e9, 0.2), loads, constraints, petsc_options=options)
        state = model.solve(geo)
        F = state.problem.snes.getKSP().getPC().getFactorMatrix()
        assert F.getMumpsIcntl(7) == icntl_7
        if icntl_14 is not None:
            assert F.getMumpsIcntl(14) == icntl_14
        assert np.isfinite(model.sifs(state)[0]["KI"])
