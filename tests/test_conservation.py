"""Conservation by construction on kinked paths: the stored volume the time control uses
is the opening integrated over the crack facets exactly as the assembled forms integrate
it (``xfem.evaluate.crack_traces``), whatever thin wedge sub-cells a kink of 0.01° to 10°
leaves; and a fluid-driven run on such a path keeps injected = stored + leaked."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

import dolfrac  # noqa: F401
from dolfrac import driver, io, meshing, xfem
from dolfrac.case import load_case
from dolfrac.forms.elasticity import Loads, Material, cut_measures, opening
from dolfrac.models.elastic import Constraint, ElasticModel
from dolfrac.xfem import evaluate, fields
from dolfrac.xfem.geometry import Crack

KINKS_DEG = (0.01, 0.1, 1.0, 10.0)


def _kinked(deg: float, x_kink: float = 0.137) -> Crack:
    """A crack along y = 0.011 from x = −0.5 to ``x_kink``, then turned by ``deg``."""
    a = np.radians(deg)
    p0, p1 = np.array([-0.5, 0.011]), np.array([x_kink, 0.011])
    return Crack([p0, p1, p1 + 0.45 * np.array([np.cos(a), np.sin(a)])])


@pytest.fixture(scope="module")
def model():
    md = meshing.build("plate", comm=MPI.COMM_WORLD, width=4.0, height=4.0, h=0.25,
                       refine=[{"segment": [[-0.6, 0.0], [0.7, 0.0]], "h": 0.03, "width": 0.5}])
    return ElasticModel(md, Material(30e9, 0.2), Loads(pressures={0: 1e6}),
                        [Constraint((0, 1), point=(-2.0, -2.0)), Constraint((1,), point=(2.0, -2.0))])


@pytest.mark.parametrize("deg", KINKS_DEG)
def test_traces_integrate_like_the_forms(model, deg):
    st = model.solve(xfem.Geometry([_kinked(deg)]))
    es, comm = st.es, st.es.comm
    _, wq, weights = evaluate.crack_traces(es, st.w, 0)
    traces = comm.allreduce(float(np.sum(wq * weights)), op=MPI.SUM)
    _, _, dS = cut_measures(es)
    w = opening(fields.jump(es, st.w), ufl.FacetNormal(es.cmesh)("+"))
    assembled = comm.allreduce(fem.assemble_scalar(fem.form(w * dS(es.hf_tags))), op=MPI.SUM)
    assert traces == pytest.approx(assembled, rel=1e-12)
    assert np.all(wq > 0)  # a pressurised crack is open everywhere: no facet read from the wrong side
    st.problem.destroy()


def test_the_kinked_kgd_case_keeps_its_fluid(tmp_path):
    """The one-wing KGD whose path kinks by 0.01–0.1° (a case that lost 3.7 % of its fluid
    in 4 steps when the apertures were point samples): balance ≤ 1e-8 at every step."""
    case = load_case(Path(__file__).parent / "data" / "kgd_kinked_aperture_loss.toml")
    s = driver.run_case(case, tmp_path, progress=False)
    assert s["status"] == "completed"
    rows = io.read_table(tmp_path / "pressure.csv")
    assert len(rows) == 5 and max(abs(r["balance_error"]) for r in rows) <= 1e-8
