"""Verification against closed forms (docs/verification.md): every quantity of every
problem in dolfrac.verification.NAMES must be within its tolerance.

Each problem runs once per session (conftest.verification_rows); the rows are printed,
so ``pytest -s`` (or the captured output of a failure) shows the numbers in CI logs."""

import json

import numpy as np
import pytest

from dolfrac import verification

def _fmt(r):
    err = r.get("rel_error", r.get("abs_error"))
    kind = "rel" if "rel_error" in r else "abs"
    err_s = f"{kind} err {err:.3e}" if err is not None else "".ljust(17)
    ref = r.get("reference")
    ref_s = f"ref {ref:.6g}" if ref is not None else ""
    return (f"[{r['case']}] {r['quantity']}: value {r['value']:.6g} {ref_s} {err_s} "
            f"tol {r['tolerance']:g} {'PASS' if r['pass'] else 'FAIL'}")


@pytest.mark.parametrize("name", verification.NAMES)
def test_verification_problem(name, verification_rows):
    rows = verification_rows(name)
    print()
    for r in rows:
        print(_fmt(r))
        print("  json:", json.dumps(r, default=str))
    assert rows, f"{name} produced no rows"
    for r in rows:
        assert r["case"] == name
        assert {"quantity", "value", "tolerance", "pass"} <= set(r)
        assert np.isfinite(r["value"]), r
        # the verdict is the documented comparison, not a free-standing flag
        if "rel_error" in r:
            assert r["rel_error"] == pytest.approx(abs(r["value"] - r["reference"]) / abs(r["reference"]),
                                                   rel=1e-12, abs=1e-300)
            assert r["pass"] == (r["rel_error"] <= r["tolerance"])
        elif "abs_error" in r:
            assert r["abs_error"] == pytest.approx(abs(r["value"] - r["reference"]), rel=1e-12, abs=1e-300)
            assert r["pass"] == (r["abs_error"] <= r["tolerance"])
        else:
            assert r["pass"] == (r["value"] <= r["tolerance"])
    failed = [_fmt(r) for r in rows if not r["pass"]]
    assert not failed, "outside tolerance:\n" + "\n".join(failed)


def test_quantities_cover_the_documented_table(verification_rows):
    """The rows check what docs/verification.md lists for each problem (names only;
    the values are checked above). Reuses the cached rows."""
    expected = {
        "griffith": ["K_I left tip", "K_I right tip"],
        "edge": ["K_I"],
        "inclined": ["K_I β=30°", "K_II β=30°", "kink angle β=30°", "K_I β=45°", "K_II β=45°", "kink angle β=45°"],
        "sneddon": ["w(0)", "volume", "K_I left tip", "K_I right tip"],
        "t-stress": ["T, p = 1 MPa, left tip", "T, p = 5 MPa, right tip"],
        "kirsch": [f"σθ(1.05a, {t}°) λ={lam}" for lam in ("0.2", "0.8", "0.9") for t in (0, 45, 90)],
        "inglis": ["tension normal to the long axis", "tension along the long axis"],
        "kink": ["pure mode II", "β=30°", "β=45°"],
        "kgd-k": ["l, worst step", "w(0), worst step", "p_net(0), worst step", "volume balance"],
        "kgd-m": ["l, worst step", "w(0), worst step", "p_net(0), worst step", "volume balance"],
        "propped": ["aperture vs w_p, L2", "aperture vs w_p, largest", "mean pack stress", "rock stress"],
        "closed": ["|K_I|/|K_II|, start tip", "|K_I|/|K_II|, end tip", "|K_II| (Pa·m^½), start tip",
                   "|K_II| (Pa·m^½), end tip"],
    }
    for name, needles in expected.items():
        if name not in verification.NAMES:
            continue
        qs = [r["quantity"] for r in verification_rows(name)]
        for needle in needles:
            assert any(needle in q for q in qs), f"{name}: no quantity matching {needle!r} in {qs}"
    # the references themselves are the documented numbers
    ref = {r["quantity"]: r.get("reference") for r in verification_rows("griffith")}
    assert ref["K_I left tip"] == pytest.approx(1.8159e6, rel=5e-5)
    ref = {r["quantity"]: r.get("reference") for r in verification_rows("sneddon")}
    assert ref["volume (m²)"] == pytest.approx(2.0106e-3, rel=5e-5)
    assert ref["K_I left tip"] == pytest.approx(17.72e6, rel=5e-4)
    ref = {r["quantity"]: r.get("reference") for r in verification_rows("kink")}
    assert ref["kink angle, pure mode II (deg)"] == pytest.approx(-70.53, abs=5e-3)
    assert ref["K_e/K_II, pure mode II"] == pytest.approx(1.1547, rel=5e-5)


def test_pressurised_crack_sif_ignores_a_tiny_kink():
    """A pressurised crack whose polyline bends by 10⁻⁵ rad 0.1 m behind the tip has
    the K_I of the straight one: the face side of the cut cells follows the crack,
    not the tip line (slivers along the earlier segment once flipped sides: −7 %)."""
    from dolfrac import xfem
    from dolfrac.forms.elasticity import Loads, Material
    from dolfrac.xfem.geometry import Crack
    from dolfrac.models.elastic import Constraint, ElasticModel

    md = verification.kgd_setup(0.1, 1e-5, 1e-4, 2e6)[0]
    model = ElasticModel(md, Material(verification.E, verification.NU, 2e6), Loads(pressures={0: 1e6}),
                         [Constraint((0, 1), point=(-10.0, -10.0)), Constraint((1,), point=(10.0, -10.0))])
    K = [model.sifs(model.solve(xfem.Geometry([Crack([[-0.6, 0.0], [0.5, 0.0], [0.6, y]])])))[1]["KI"]
         for y in (0.0, 1e-6)]
    assert K[1] == pytest.approx(K[0], rel=1e-3)
    assert K[0] == pytest.approx(1e6 * np.sqrt(np.pi * 0.6), rel=0.015)
