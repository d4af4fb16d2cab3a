"""Two hydraulic fractures pumped one after the other from [[injection]] schedules:
stage 1 grows while stage 2 is idle, then stage 1 is shut in and stage 2 grows; the
volume of each is conserved, and stage 2 is turned away from stage 1 by its stress
shadow, as a static superposition of the two pressurised cracks predicts."""

from __future__ import annotations

import numpy as np
import pytest

import dolfrac  # noqa: F401
from dolfrac import driver, io
from dolfrac.case import parse_case

D = 1.0  # spacing of the two parallel HFs (m): stage 1 at y = −D/2, stage 2 at y = +D/2
T_SWITCH = 1.6  # s: stage 1 shut in, stage 2 pumped


def _case(pressures=None):
    """The two-stage case; with ``pressures`` (p1, p2), the static case of the same two
    cracks with those face pressures (Pa)."""
    d = {
        "case": {"name": "two_stages", "kind": "hydraulic" if pressures is None else "static"},
        "mesh": {"generator": "plate", "params": {"width": 20.0, "height": 20.0, "h": 0.5, "refine": [
            {"box": [-1.4, -D / 2 - 0.3, 1.4, D / 2 + 0.3], "h": 0.05, "width": 1.0}]}},
        "material": {"E_GPa": 30.0, "nu": 0.2, "K_IC_MPa_sqrtm": 2.0},
        "bc": [{"type": "point_fixed", "point": [-10.0, -10.0]}, {"type": "point_roller_y", "point": [10.0, -10.0]}],
        "crack": [{"points": [[-0.5, -D / 2], [0.5, -D / 2]]}, {"points": [[-0.5, D / 2], [0.5, D / 2]]}],
        "output": {"xdmf": False, "figure": False},
    }
    if pressures is None:
        d["fluid"] = {"mu": 1e-5}
        d["injection"] = [{"name": "stage1", "point": [0.0, -D / 2], "schedule": [[0.0, 1e-4], [T_SWITCH, 0.0]]},
                          {"name": "stage2", "point": [0.0, D / 2], "schedule": [[0.0, 0.0], [T_SWITCH, 1e-4]]}]
        d["propagation"] = {"increment": 0.1, "max_steps": 8}
    else:
        for c, p in zip(d["crack"], pressures):
            c["pressure"] = p
    return parse_case(d)


@pytest.fixture(scope="module")
def stages(tmp_path_factory):
    out = tmp_path_factory.mktemp("stages")
    case = _case()
    s = driver.run_case(case, out, progress=False)
    return case, out, s, io.read_table(out / "pressure.csv"), io.read_table(out / "tips.csv")


def test_stage_1_grows_then_stage_2(stages):
    _, _, s, rows, tips = stages
    assert s["status"] == "completed", s["stop_reason"]
    t_of = {r["step"]: r["t"] for r in rows}
    before = [r for r in tips if t_of[r["step"]] <= T_SWITCH * (1 + 1e-12)]
    after = [r for r in tips if t_of[r["step"]] > T_SWITCH * (1 + 1e-12)]
    assert any(r["advance"] > 0 for r in before if r["crack"] == 0)
    assert all(r["advance"] == 0 for r in before if r["crack"] == 1)  # idle: closed by stage 1
    assert any(r["advance"] > 0 for r in after if r["crack"] == 1)
    # shut in, stage 1 keeps its fluid (test_each_stage_keeps_its_volume); it is left just
    # below K_IC, and the stress shadow of stage 2 (tensile σ_yy beside stage 2's tips) may
    # bring it back to K_IC: it then grows only at a critical tip, never below it
    assert all(r["ratio"] >= 0.99 for r in after if r["crack"] == 0 and r["advance"] > 0)
    # the step that reaches the switch ends on it (a step never crosses a breakpoint)
    assert any(r["t"] == pytest.approx(T_SWITCH, rel=1e-12) for r in rows)


def test_each_stage_keeps_its_volume(stages):
    _, _, s, rows, _ = stages
    assert s["max_volume_balance_error"] < 1e-8
    for r in rows:
        assert r["stored_0"] == pytest.approx(r["V_stage1"], rel=1e-8, abs=1e-14)
        assert r["stored_1"] == pytest.approx(r["V_stage2"], rel=1e-8, abs=1e-14)
    assert rows[-1]["V_stage1"] == pytest.approx(1e-4 * T_SWITCH, rel=1e-12)  # shut in at the switch


def test_stage_2_turns_away_from_stage_1_as_superposition_predicts(stages):
    """The first kink of stage 2 has the sign (away from stage 1) and about the size of
    the static estimate: both cracks of that step pressurised uniformly, stage 1 at its
    pressure then, stage 2 at its injection pressure."""
    _, out, _, rows, tips = stages
    first = min(r["step"] for r in tips if r["crack"] == 1 and r["advance"] > 0)
    dyn = {r["end"]: r for r in tips if r["step"] == first and r["crack"] == 1}
    row = next(r for r in rows if r["step"] == first)
    setup = driver.build(_case((row["p_stage1"], row["p_stage2"])))
    driver.loop.load_geometry(out / "steps" / f"state_{int(first):04d}.json", setup.geometry)
    sifs = setup.model.sifs(setup.model.solve(setup.geometry))
    for s in sifs:
        if s["crack"] != 1:
            continue
        d = dyn[float(s["end"])]
        # away from stage 1 (below): the tip at x < 0 (end 0) turns clockwise (K_II > 0),
        # the one at x > 0 counter-clockwise: both upwards
        assert np.sign(d["KII"]) == np.sign(s["KII"]) == (1 if s["end"] == 0 else -1)
        ratio = (d["KII"] / d["KI"]) / (s["KII"] / s["KI"])
        assert 0.5 < ratio < 2.0, ratio
    ys = [r["y"] for r in tips if r["crack"] == 1 and r["step"] == max(r["step"] for r in tips)]
    assert min(ys) > D / 2  # the stage-2 tips end above their initial line
