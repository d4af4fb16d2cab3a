"""Point forces, a pin on a hole's wall and probes on 2 MPI ranks equal the serial run
(the coarse pin-loaded plate, 2 steps: tips.csv and steps/probes_XXXX.csv to 1e-8;
measured 7e-11). Launches its own ``mpiexec -n 2 dolfrac run`` like test_mpi.py, with
its executables and rules (DOLFRAC_MPIEXEC, DOLFRAC_CLI, DOLFRAC_SKIP_MPI)."""

import csv
import math
from pathlib import Path

import pytest

from test_mpi import DOLFRAC, MPIEXEC, _require, _run

pytestmark = pytest.mark.mpi

DEMO = Path(__file__).parents[1] / "demos" / "pin_loaded_plate.toml"


def coarse_case(path: Path) -> Path:
    text = DEMO.read_text().replace('name = "pin_loaded_plate"', 'name = "pin_coarse"')
    text = text.replace("h = 0.002\n", "h = 0.004\n").replace("max_steps = 30", "max_steps = 2")
    text = text.replace("box = [0.006, 0.035, 0.050, 0.072]\nh = 0.0006", "box = [0.006, 0.035, 0.050, 0.072]\nh = 0.0015")
    path.write_text(text.replace("[output]\nxdmf = false", "[output]\nxdmf = false\nfigure = false"))
    return path


def rows(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def test_loads_and_probes_on_two_ranks_equal_serial(tmp_path):
    _require("mpiexec", "dolfrac")
    case = coarse_case(tmp_path / "pin.toml")
    for n, out in ((1, "serial"), (2, "mpi")):
        proc = _run([str(MPIEXEC), "-n", str(n), str(DOLFRAC), "run", str(case), "--out", str(tmp_path / out)])
        assert proc.returncode == 0, proc.stderr[-3000:]
    for name in ("tips.csv", "steps/probes_0000.csv", "steps/probes_0002.csv"):
        a, b = rows(tmp_path / "serial" / name), rows(tmp_path / "mpi" / name)
        assert len(a) == len(b) > 0, name
        for ra, rb in zip(a, b):
            for key, va in ra.items():
                try:
                    x, y = float(va), float(rb[key])
                except ValueError:
                    assert va == rb[key], (name, key)
                    continue
                assert (math.isnan(x) and math.isnan(y)) or y == pytest.approx(x, rel=1e-8, abs=1e-30), \
                    (name, ra.get("probe"), key)
