"""The Section 4.2 two-stage wellbore (demos/wellbore_two_stage.py and its case files).

Default suite: the no-cavity case file on a coarse version of its mesh with short
stages: both stages are pumped, propped and closed, fluid is conserved, stage 2 idles
while stage 1 pumps, the σx range of the central zone is written, and ``mpiexec -n 2
dolfrac run`` of the case file gives the serial paths and pressures to 1e-8. The coarse
version: the mesh ``h = 5`` m outside and ``h_zone`` = 0.5 m in [-8, 8] x [-6, 6] m (the
demo: 0.4 m in [-12, 12] x [-18, 18] m), each stage pumping STAGE_TIME seconds (the demo:
20 s): each wing grows by two increments, too little for the stress shadow to show.

``slow``: the demo itself (both runs, about an hour on one core) and the paper's
qualitative findings on its paths: stage 1 symmetric about the wellbore without the
cavity, stage 2 curving away from the propped stage 1, and with the cavity the lower wing of stage 1
more curved than the upper one; its largest σx in the central zone against the paper's
36.1 and 43.2 MPa.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

import dolfrac  # noqa: F401
from dolfrac import driver, io
from dolfrac.case import load_case

DEMOS = Path(__file__).resolve().parents[1] / "demos"
sys.path.insert(0, str(DEMOS))
import wellbore_two_stage as demo  # noqa: E402

STAGE_TIME = 1.5  # s of pumping per stage
MESH = 'generator = "two_stage"\nparams = { h = 5.0, h_zone = 0.5, zone = [-8.0, -6.0, 8.0, 6.0], zone_band = 3.0 }'


def coarse_toml(name: str, tmp: Path) -> Path:
    """The demo's case file ``name`` with the coarse mesh and short stages."""
    text = (DEMOS / name).read_text()
    text, n_mesh = re.subn(r'generator = "two_stage".*\n(params = .*\n)?', MESH + "\n", text)
    text, n_stages = re.subn(r"duration = [0-9.]+", f"duration = {STAGE_TIME}", text)
    assert n_mesh == 1 and n_stages == 2, "the demo's case file changed shape"
    path = tmp / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    """The coarse no-cavity run, in-process on this communicator."""
    tmp = tmp_path_factory.mktemp("two_stage")
    path = coarse_toml(demo.RUNS["no_cavity"], tmp)
    case = load_case(path)
    summary = driver.run_case(case, tmp / "run", progress=False)
    return {"case": case, "file": path, "dir": tmp / "run", "summary": summary,
            "pressure": io.read_table(tmp / "run" / "pressure.csv")}


def test_both_stages_are_pumped_propped_and_closed(coarse):
    s = coarse["summary"]
    assert s["status"] == "completed" and s["stop_reason"].startswith("all 2 stages pumped and propped")
    st = s["stages"]
    assert [x["name"] for x in st] == ["stage1", "stage2"]
    for x in st:
        assert x["propped"] and x["pack_volume"] > 0 and x["length"] > 2.5 + 0.85  # each grew
        assert x["tips"] == ["propped", "propped"]
        assert x["injected"] == pytest.approx(1e-3 * STAGE_TIME, rel=1e-12)
        # all of a stage's fluid leaked off or drained when it was propped
        assert x["leaked"] + x["drained"] == pytest.approx(x["injected"], rel=1e-9)
        # the pack is max(w, 0)·c/η: c/η of the drained volume, plus that of the penalty
        # interpenetration (w < 0) of closed parts near the tips, which it clips (2e-5 measured)
        assert 0.3 / 0.74 * x["drained"] * (1 - 1e-12) <= x["pack_volume"] <= 0.3 / 0.74 * x["drained"] * (1 + 1e-3)
    assert s["max_volume_balance_error"] < 1e-10
    rows = coarse["pressure"]
    # stage 2 waits dry (no pressure of its own) while stage 1 pumps; then stage 1 is propped
    during1 = [x for x in rows if x["stage"] == "stage1"]
    assert during1 and all(x.get("p_stage2") in (None, "") for x in during1)
    during2 = [x for x in rows if x["stage"] == "stage2"]
    assert during2 and all(x.get("p_stage1") in (None, "") and x["p_stage2"] > 0 for x in during2)
    assert rows[-1]["dt_outcome"] == "closure"
    print(f"{s['steps']} steps, stage lengths {[round(x['length'], 2) for x in st]} m, "
          f"balance {s['max_volume_balance_error']:.1e}")


def test_sigma_x_in_the_central_zone(coarse):
    """summary.json's field_range: σx (compression positive) over the central 50 m x
    50 m, about σh = 20 MPa away from the fractures."""
    fr = coarse["summary"]["field_range"]
    assert fr["field"] == "sxx" and fr["sense"] == "compression positive" and fr["view"] == [-25.0, -25.0, 25.0, 25.0]
    print(f"sigma_x in the central zone: {fr['min']:.2f} to {fr['max']:.2f} MPa")
    assert fr["min"] < 20.0 < fr["max"]


@pytest.mark.mpi
def test_two_ranks_give_the_serial_run(coarse, tmp_path):
    """``mpiexec -n 2 dolfrac run`` of the coarse case file: the pressures, volumes and
    times of stage 1 as in the serial run to 1e-8, of the whole run and the paths to
    1e-7. (Measured: stage 1 to 1e-12; from stage 2's first step 4.1e-8 in the stored
    volume, 9e-9 of the domain in the tip positions: the difference is born when stage 1
    is propped, its pack equal to 1.6e-12 but the K_I of its closed, propped tips 4e-7
    and 1.4e-3 apart at stage 2's first step. It scales with the contact penalty: 2.8e-9
    with k_N / 100. See the README.)"""
    sys.path.insert(0, str(Path(__file__).parent))
    import test_mpi

    test_mpi._require("mpiexec", "dolfrac")
    out = tmp_path / "n2"
    proc = test_mpi._run([str(test_mpi.MPIEXEC), "-n", "2", str(test_mpi.DOLFRAC), "run", str(coarse["file"]),
                          "--out", str(out)])
    assert proc.returncode == 0, proc.stderr[-4000:]
    serial, two = coarse["pressure"], io.read_table(out / "pressure.csv")
    assert len(two) == len(serial) and [r["dt_outcome"] for r in two] == [r["dt_outcome"] for r in serial]
    worst = {"stage1": 0.0, "stage2": 0.0}
    for a, b in zip(serial, two):
        for k in ("t", "p_stage1", "p_stage2", "stored", "injected"):
            if a.get(k) not in (None, "") and a["stage"] in worst:
                worst[a["stage"]] = max(worst[a["stage"]], abs(b[k] - a[k]) / max(abs(a[k]), 1e-300))
    s2 = json.loads((out / "summary.json").read_text())
    path = 0.0
    for a, b in zip(coarse["summary"]["stages"], s2["stages"]):
        pa, pb = np.array(a["points"]), np.array(b["points"])
        assert pa.shape == pb.shape
        path = max(path, float(np.abs(pa - pb).max() / 100.0))  # of the 100 m domain
    print(f"2 ranks vs serial: stage 1 {worst['stage1']:.2e}, stage 2 {worst['stage2']:.2e}, paths {path:.2e}")
    assert worst["stage1"] < 1e-8 and worst["stage2"] < 1e-7 and path < 1e-7


@pytest.fixture(scope="module")
def demo_runs(tmp_path_factory):
    """The demo itself (both runs, about an hour on one core)."""
    s = demo.main(["--out", str(tmp_path_factory.mktemp("demo"))])
    for name in demo.RUNS:
        assert s[name]["status"] == "completed", s[name]["stop_reason"]
    return s


@pytest.mark.slow
def test_the_demo_without_the_cavity_shows_the_papers_findings(demo_runs):
    """Stage 1 symmetric about the wellbore, stage 2 curving away from it (measured:
    symmetry within 1.0 cm over 11.3 m; stage 2's wings 0.05 and 0.17 m to the right on
    average), σx of the central zone near the paper's 36.1 MPa (measured 37.8 MPa)."""
    g = demo_runs["no_cavity"]["findings"]
    print(g, demo_runs["no_cavity"]["max_sigma_x"])
    assert g["stage1"]["symmetry_error"] < 0.01 * min(g["stage1"]["upper"]["reach"], g["stage1"]["lower"]["reach"])
    assert g["stage2_curves_away"]
    assert abs(demo_runs["no_cavity"]["max_sigma_x"]["relative_difference"]) < 0.1


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="dolfrac's fractures bend towards the cavity (both stages, stage 1's upper wing "
                                       "most: +1.0 m), where the paper's stage 1 turns away from it with its lower "
                                       "wing most curved and its stage 2 curves away from stage 1 (README, "
                                       "'Two-stage wellbore')")
def test_the_demo_with_the_cavity_shows_the_papers_findings(demo_runs):
    f = demo_runs["cavity"]["findings"]
    print(f, demo_runs["cavity"]["max_sigma_x"])
    assert f["lower_more_curved"] and f["stage2_curves_away"]
    assert f["stage1"]["lower"]["mean_deviation"] < 0 and f["stage1"]["upper"]["mean_deviation"] < 0  # leftward
