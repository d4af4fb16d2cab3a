"""A propped fracture (Section 4.2, ``forms.proppant``): one stage pumped, propped at the
end of its pumping (w_p = w_o·c/η), drained, and closed onto its pack.

After closure the aperture is w_p to 1 % (every facet), the pack holds c/η of what the
fracture stored, the volume balance books the drained fluid, and the stress the pack
leaves in the rock is that of a static run with the same imposed opening (the pack
with a 100× stiffer penalty); a restart from the closure step reproduces it."""

from __future__ import annotations

import numpy as np
import pytest

import dolfrac  # noqa: F401
from dolfrac import driver, io
from dolfrac.case import parse_case

RATE, DURATION = 1e-4, 2.0


def _case():
    return parse_case({
        "case": {"name": "one_stage", "kind": "hydraulic"},
        "mesh": {"generator": "plate", "params": {"width": 20.0, "height": 20.0, "h": 0.5, "refine": [
            {"box": [-1.4, -0.3, 1.4, 0.3], "h": 0.05, "width": 1.0}]}},
        "material": {"E_GPa": 30.0, "nu": 0.2, "K_IC_MPa_sqrtm": 2.0},
        "insitu": {"sigma_H_MPa": 2.0, "sigma_h_MPa": 1.0, "sigma_H_direction": "x"},
        "bc": [{"type": "point_fixed", "point": [-10.0, -10.0]}, {"type": "point_roller_y", "point": [10.0, -10.0]}],
        "crack": [{"points": [[-0.5, 0.0], [0.5, 0.0]]}],
        "fluid": {"mu": 1e-5},
        "stage": [{"crack": 0, "rate": RATE, "duration": DURATION}],
        "propagation": {"increment": 0.1, "max_steps": 12},
        "output": {"xdmf": False, "figure": False},
    })


@pytest.fixture(scope="module")
def propped(tmp_path_factory):
    out = tmp_path_factory.mktemp("propped")
    case = _case()
    s = driver.run_case(case, out, progress=False)
    return case, out, s, io.read_table(out / "pressure.csv"), io.read_table(out / "tips.csv")


def test_the_stage_is_pumped_propped_and_closed(propped):
    _, _, s, rows, tips = propped
    assert s["status"] == "completed"
    assert s["stop_reason"].startswith("all 1 stages pumped and propped")
    assert rows[-1]["dt_outcome"] == "closure" and rows[-1]["dt"] == 0.0
    pumping = [r for r in rows if r["dt_outcome"] != "closure"]
    assert all(r["stage"] == "stage1" for r in pumping)
    assert pumping[-1]["t"] == pytest.approx(DURATION, rel=1e-12)  # the last pumping step ends at the stage end
    st = s["stages"][0]
    assert st["propped"] and st["tips"] == ["propped", "propped"]
    assert st["injected"] == pytest.approx(RATE * DURATION, rel=1e-12)
    assert st["drained"] == pytest.approx(st["injected"], rel=1e-10)  # no leak-off: all of it drained
    # the pack holds c/η of what the fracture stored (its openings are ≥ 0 at shut-in)
    assert st["pack_volume"] == pytest.approx(0.3 / 0.74 * st["drained"], rel=1e-6)
    # the tips do not move once the stage has ended
    last = max(r["step"] for r in pumping)
    assert all(r["advance"] == 0 for r in tips if r["step"] >= last)
    for r in rows:
        assert r["injected"] == pytest.approx(r["stored"] + r["leaked"] + r["drained"], rel=1e-12)


def test_the_aperture_after_closure_is_the_propped_width(propped):
    _, out, s, _, _ = propped
    c = io.read_table(out / "steps" / f"contact_{s['steps']:04d}.csv")
    g, w0, L = (np.array([r[k] for r in c]) for k in ("g_N", "w_0", "length"))
    assert w0.max() > 0
    l2 = np.sqrt(((g - w0) ** 2 * L).sum() / (w0**2 * L).sum())
    worst = np.abs(g / w0 - 1).max()
    print(f"aperture vs w_p after closure: L2 {l2:.2e}, largest {worst:.2e} over {len(c)} facets")
    assert l2 < 0.01 and worst < 0.01
    # every face rests on the pack; a facet next to a tip may lift off it by less than 1 %
    lifted = [r for r in c if r["state"] == "open"]
    assert all(abs(r["g_N"] / r["w_0"] - 1) < 0.01 for r in lifted)
    assert len(lifted) <= 0.1 * len(c)


def test_restart_from_the_closure_step_reproduces_it(propped, tmp_path):
    case, out, s, rows, _ = propped
    import shutil

    shutil.copytree(out, tmp_path / "run", dirs_exist_ok=True)
    step = s["steps"]
    s2 = driver.run_case(case, tmp_path / "run", restart=tmp_path / "run" / "steps" / f"state_{step:04d}.json",
                         progress=False)
    assert s2["stop_reason"] == s["stop_reason"]
    again = io.read_table(tmp_path / "run" / "steps" / f"contact_{step:04d}.csv")
    first = io.read_table(out / "steps" / f"contact_{step:04d}.csv")
    assert np.allclose([r["g_N"] for r in again], [r["g_N"] for r in first], rtol=1e-9, atol=1e-15)


def test_the_rock_stress_is_that_of_the_imposed_opening(propped):
    """The closure state against a static run of the same cracks whose faces are held at
    w_p by a 100× stiffer pack: the stresses at the cell samples beyond 2h of the crack
    agree to 1 % of the largest stress change the crack makes there."""
    from dolfrac.forms.contact import ContactParameters, FaceContact
    from dolfrac.forms.proppant import PackWidth
    from dolfrac.models.elastic import cell_stresses

    case, out, s, _, _ = propped
    step = s["steps"]
    setup = driver.build(case)
    strategy, _ = driver.strategy_for(case, setup)
    driver.loop.load_state(out / "steps" / f"state_{step:04d}.json", setup, strategy)
    closure = strategy.solve(setup.geometry, step)  # props the stage and closes it, as the run did
    pack = strategy.fs.propped[0]
    assert isinstance(pack, PackWidth)
    m = setup.model
    kp = strategy.hm.dry_contact().params[0]
    stiff = ContactParameters(100 * kp.kN, kp.kT, kp.phi_f, kp.c_f)
    static = m.solve(setup.geometry.copy(), FaceContact({0: stiff}, offsets={0: pack}))
    x, sig, _ = cell_stresses(m, closure.state)
    _, sig_s, _ = cell_stresses(m, static)
    crack = setup.geometry.cracks[0]
    away = np.abs(crack.signed_distance(x)) > 2 * 0.05
    insitu = -np.diag([2e6, 1e6])
    change = np.abs(sig_s - insitu)[away].max()
    diff = np.abs(sig - sig_s)[away].max()
    print(f"rock stress, closure vs imposed opening: {diff / change:.2e} of the largest change ({change:.3g} Pa)")
    assert diff < 0.01 * change
