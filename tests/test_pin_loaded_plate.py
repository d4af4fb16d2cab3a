"""demos/pin_loaded_plate.toml runs from the case file alone (on a coarser mesh here):
point force on one hole's rim, the other hole's wall a rigid pin, the large hole a
level-set void, probes; path.png draws the meshed holes."""

import csv
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("dolfinx")

from dolfrac import driver  # noqa: E402
from dolfrac.case import load_case  # noqa: E402

DEMO = Path(__file__).parents[1] / "demos" / "pin_loaded_plate.toml"


def test_demo_case_is_valid():
    case = load_case(DEMO)
    assert [name for name, _, _ in case.holes()] == ["pin_bottom", "pin_top"]
    assert case.bc[0].boundary == "pin_bottom" and case.load[0].force == (0.0, 1000.0)


def test_pin_loaded_plate_two_steps(tmp_path):
    case = load_case(DEMO)
    params = {**case.mesh.params, "h": 0.004, "refine": [{**case.mesh.params["refine"][0], "h": 0.0015}]}
    case = case.model_copy(update={"mesh": case.mesh.model_copy(update={"params": params}),
                                   "propagation": case.propagation.model_copy(update={"max_steps": 2})})
    s = driver.run_case(case, tmp_path, progress=False)
    assert s["status"] == "completed" and s["stop_reason"] == "step limit (2)"
    assert s["load_factor"] > 0
    tip = np.array(s["tips"][0]["position"])
    assert tip[0] > 0.0115 and abs(tip[1] - 0.065) < 0.002  # grew ~2 increments from (0.010, 0.065)
    assert {"constraints", "assembly", "PtAP"} <= set(s["wall_time_s"])
    for f in ("path.png", "field.png", "tips.csv", "steps/probes_0000.csv", "steps/probes_0002.csv"):
        assert (tmp_path / f).stat().st_size > 0
    with open(tmp_path / "steps" / "probes_0002.csv") as f:
        rows = list(csv.DictReader(f))
    notch = [r for r in rows if r["probe"] == "across_notch" and r["kind"] == "crossing"]
    assert len(notch) == 1 and float(notch[0]["opening"]) > 0  # the notch opens under the pull
