"""Quasi-static propagation: straight mode-I growth, first kink, symmetry, the panel
crack entering the cavity (paper Section 3) and exact restarts."""

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest

import dolfrac  # noqa: F401
from dolfrac import driver, io
from dolfrac.propagation import advance as adv
from dolfrac.case import load_case, parse_case

DEMOS = Path(__file__).parents[1] / "demos"


def _plate_case(name, crack, steps, increment, h=0.04, width=2.0, height=2.0):
    return parse_case({
        "case": {"name": name, "kind": "propagation"},
        "mesh": {"generator": "plate", "params": {"width": width, "height": height, "h": h}},
        "material": {"E_GPa": 30.0, "nu": 0.2},
        "traction": [{"boundary": "top", "value_MPa": [0.0, 1.0]},
                     {"boundary": "bottom", "value_MPa": [0.0, -1.0]}],
        "bc": [{"type": "point_fixed", "point": [width / 2, -height / 2]},
               {"type": "point_roller_x", "point": [width / 2, height / 2]}],
        "crack": [{"points": crack}],
        "propagation": {"increment": increment, "max_steps": steps},
    })


def _rows(out: Path) -> list[dict]:
    with open(out / "tips.csv") as f:
        return list(csv.DictReader(f))


def test_mode_I_crack_grows_straight(tmp_path):
    """Centre crack in tension (T-stress −σ < 0: the straight path is stable): the
    lateral drift of both tips stays < 1e-3 of the path length over 10 steps."""
    case = _plate_case("straight", [[-0.3, 0.013], [0.3, 0.013]], steps=10, increment=0.04,
                       h=0.05, width=3.0, height=3.0)
    s = driver.run_case(case, tmp_path, progress=False)
    assert s["status"] == "completed" and s["steps"] == 10
    path = 10 * 0.04
    rows = _rows(tmp_path)
    ys = np.array([float(r["y"]) for r in rows] + [t["position"][1] for t in s["tips"]])
    assert np.abs(ys - 0.013).max() < 1e-3 * path
    for t in s["tips"]:
        assert abs(t["position"][0]) == pytest.approx(0.3 + path, abs=1e-3 * path)


def test_inclined_crack_first_kink_matches_eq18(tmp_path):
    """Centre crack at 45° to the load: the first advance of both tips turns by the
    angle of Eq. (18) for the exact K_I, K_II (−53.13°, clockwise) within 1°."""
    b = np.radians(45.0)
    d = 0.25 * np.array([np.cos(b), np.sin(b)])
    case = _plate_case("kink", [(-d).tolist(), d.tolist()], steps=1, increment=0.02, h=0.03, height=4.0)
    s = driver.run_case(case, tmp_path, progress=False)
    for t in s["tips"]:
        old = -d if t["end"] == 0 else d
        t_old = old / np.linalg.norm(old)
        seg = np.array(t["position"]) - old
        angle = np.degrees(np.arctan2(t_old[0] * seg[1] - t_old[1] * seg[0], t_old @ seg))
        assert angle == pytest.approx(-53.13, abs=1.0)


def test_symmetric_two_tip_crack_grows_symmetrically(tmp_path):
    case = _plate_case("sym", [[-0.2, 0.0], [0.2, 0.0]], steps=4, increment=0.04)
    s = driver.run_case(case, tmp_path, progress=False)
    ends = {t["end"]: np.array(t["position"]) for t in s["tips"]}
    left, right = ends[0], ends[1]
    assert left[0] == pytest.approx(-0.2 - 4 * 0.04, abs=1e-3 * 0.16)
    assert right[0] == pytest.approx(0.2 + 4 * 0.04, abs=1e-3 * 0.16)
    assert abs(left[0] + right[0]) < 1e-3 * 0.16
    assert abs(left[1] - right[1]) < 1e-3 * 0.16


@pytest.fixture(scope="module")
def panel(tmp_path_factory):
    out = tmp_path_factory.mktemp("panel")
    case = load_case(DEMOS / "panel_crack_to_cavity.toml")
    return case, out, driver.run_case(case, out, progress=False)


def test_panel_crack_enters_cavity(panel):
    """Paper Section 3: the crack is drawn into the cavity in 8–20 steps; the run ends
    with the tip inside the cavity and the penetration enrichment active."""
    case, out, s = panel
    assert s["status"] == "completed"
    assert 8 <= s["steps"] <= 20, s["steps"]
    tip = s["tips"][0]
    assert tip["state"] == "penetrated"
    cav = case.cavity[0]
    assert np.hypot(tip["position"][0] - cav.center[0], tip["position"][1] - cav.center[1]) < cav.radius
    assert s["enriched_nodes"].get("penetration", 0) > 0
    assert "tip" not in s["enriched_nodes"]
    ys = [float(r["y"]) for r in _rows(out)]
    assert ys[-1] > ys[0] + 0.02  # drawn upwards, towards the cavity centre (h2 = 0.1 m above)
    assert (out / "summary.json").exists() and (out / "path.png").exists()


def test_restart_reproduces_steps_exactly(panel, tmp_path):
    case, out, s = panel
    k = 4
    restart_out = tmp_path / "restart"
    restart_out.mkdir()
    (restart_out / "steps").mkdir()
    for p in (out / "steps").glob("state_*.json"):
        (restart_out / "steps" / p.name).write_text(p.read_text())
    (restart_out / "tips.csv").write_text((out / "tips.csv").read_text())
    s2 = driver.run_case(case, restart_out, restart=restart_out / "steps" / f"state_{k:04d}.json", progress=False)
    assert s2["steps"] == s["steps"] and s2["tips"] == s["tips"]
    a, b = _rows(out), _rows(restart_out)
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        if int(ra["step"]) >= k:
            assert ra == rb


def test_advance_cuts_at_cavity_and_boundary():
    from dolfrac.xfem.geometry import Cavity

    obs = adv.Obstacles((0.0, 0.0, 3.0, 3.0), [], [Cavity.circle((2.0, 1.5), 0.2)])
    q, ev, j = adv.advance(np.array([1.7, 1.5]), np.array([1.0, 0.0]), 0.0, 0.2, obs, overshoot=0.01)
    assert ev == "penetrated" and j == 0 and q[0] == pytest.approx(1.81)
    q, ev, _ = adv.advance(np.array([2.9, 0.5]), np.array([1.0, 0.0]), 0.0, 0.2, obs, overshoot=0.01)
    assert ev == "left-domain" and q[0] == pytest.approx(3.01)
    q, ev, _ = adv.advance(np.array([1.0, 0.5]), np.array([1.0, 0.0]), np.radians(90), 0.1, obs, 0.01)
    assert ev == "active" and q == pytest.approx([1.0, 0.6])


def test_past_cavities():
    from dolfrac.xfem.geometry import Cavity, Tip

    cav = [Cavity.circle((1.25, -0.25), 0.5)]
    right = Tip(np.array([0.4, 0.0]), np.array([1.0, 0.0]), 0, -1)
    left = Tip(np.array([-0.4, 0.0]), np.array([-1.0, 0.0]), 0, 0)
    assert not adv.past_cavities(right, cav) and adv.past_cavities(left, cav)
    beyond = Tip(np.array([1.8, 0.6]), np.array([1.0, 0.0]), 0, -1)
    assert adv.past_cavities(beyond, cav)


def test_reinitiation_from_the_cavity_wall(panel, tmp_path):
    """``[propagation] reinitiate``: the panel's crack, restarted before the step in which
    it runs into the cavity, starts a new crack on the far side of the cavity wall (where
    the tension panel's hoop stress concentrates, not at the mouth it entered by), along
    the wall's normal, which then grows on; the attempt is in reinitiations.csv."""
    case, out, s = panel
    n = s["steps"]
    again = tmp_path / "again"
    shutil.copytree(out, again)
    case = case.model_copy(update={"propagation": case.propagation.model_copy(update={"reinitiate": True,
                                                                                      "max_steps": n + 3})})
    s2 = driver.run_case(case, again, restart=again / "steps" / f"state_{n - 1:04d}.json", progress=False)
    (r,) = s2["reinitiations"]
    print(f"\nre-initiated at ({r['x']:.3f}, {r['y']:.3f}) m, normal {r['normal_deg']:.1f}°, σ̄_tt = {r['sigma_tt']:.4g} "
          f"Pa, K_trial = {r['K_trial']:.4g}; {s2['stop_reason']}")
    assert (r["step"], r["crack"], r["cavity"], r["new_crack"]) == (n, 0, 0, 1) and r["sigma_tt"] > 0
    assert abs(r["normal_deg"]) < 30.0  # the far side: the panel pulls along y, the crack came from the left
    tips = {(t["crack"], t["end"]): t for t in s2["tips"]}
    assert tips[(0, 1)]["state"] == "penetrated" and tips[(1, 0)]["state"] == "penetrated"
    cav = case.cavity[0]
    new_tip = np.array(tips[(1, 1)]["position"])
    assert tips[(1, 1)]["state"] == "active"
    assert np.hypot(*(new_tip - cav.center)) > cav.radius + 2.5 * case.propagation.increment  # it grew
    assert io.read_table(again / "reinitiations.csv")[0]["new_crack"] == 1
    # a restart after the re-initiation reads the new crack back and writes the same rows
    third = tmp_path / "third"
    shutil.copytree(again, third)
    s3 = driver.run_case(case, third, restart=third / "steps" / f"state_{n + 1:04d}.json", progress=False)
    assert s3["tips"] == s2["tips"]
    for name in ("tips.csv", "reinitiations.csv"):
        assert (third / name).read_text() == (again / name).read_text(), name
