"""A run killed (SIGKILL) at any instant leaves every CSV/JSON/PNG of its output folder
complete, and a restart from its last saved step reproduces the uninterrupted run's
``tips.csv`` exactly.

A small quasi-static propagation (centre crack under tension, 8 steps on a ~950-cell
plate) is run once to the end, then 10 times killed at random instants (seed
``DOLFRAC_KILL_SEED``), each followed by a restart. About 3 minutes on 2 cores: slow.
"""

import csv
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

CASE = """
[case]
name = "kill"
kind = "propagation"

[mesh]
generator = "plate"
params = { width = 4.0, height = 4.0, h = 0.2 }

[material]
E_GPa = 30.0
nu = 0.2
K_IC_MPa_sqrtm = 1.0

[[traction]]
boundary = "top"
value_MPa = [0.0, 1.0]

[[bc]]
boundary = "bottom"
type = "roller_y"

[[bc]]
type = "point_fixed"
point = [0.0, -2.0]

[[crack]]
points = [[-0.5, 0.0], [0.5, 0.0]]

[propagation]
increment = 0.1   # half a cell
max_steps = 8

[output]
xdmf = false      # the CSV, JSON and PNG files are what this test checks
"""
KILLS = 10
SEED = int(os.environ.get("DOLFRAC_KILL_SEED", "20261216"))


def start(case: Path, out: Path, *args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "dolfrac.cli", "run", str(case), "--out", str(out), *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)


def finish(proc: subprocess.Popen) -> None:
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err.decode()


def tips(out: Path) -> list[dict]:
    with open(out / "tips.csv", newline="") as f:
        return list(csv.DictReader(f))


def assert_complete(out: Path, where: str) -> None:
    """Every CSV parses to rows of the header's width and ends with a newline, every
    JSON parses, every PNG verifies (temporary files of an interrupted write, named
    .<name>.<random>.tmp, do not count)."""
    from PIL import Image

    for path in sorted(out.rglob("*")):
        if path.name.startswith(".") or not path.is_file():
            continue
        what = f"{path.relative_to(out)} ({where})"
        if path.suffix == ".csv":
            text = path.read_text()
            rows = list(csv.reader(text.splitlines()))
            assert text.endswith("\n") and rows and rows[0], what
            assert all(len(r) == len(rows[0]) for r in rows), what
        elif path.suffix == ".json":
            json.loads(path.read_text())
        elif path.suffix == ".png":
            with Image.open(path) as img:
                img.verify()


def test_kill_at_random_instants_then_restart(tmp_path):
    case = tmp_path / "kill.toml"
    case.write_text(CASE)
    ref = tmp_path / "ref"
    t0 = time.perf_counter()
    proc = start(case, ref)
    while not (ref / "case.json").exists() and proc.poll() is None:
        time.sleep(0.02)
    t_start = time.perf_counter() - t0  # imports, validation, meshing: nothing written before
    finish(proc)
    t_end = time.perf_counter() - t0
    reference = tips(ref)
    assert {r["step"] for r in reference} == {str(s) for s in range(9)}
    rng = random.Random(SEED)
    restarts = 0
    for k in range(KILLS):
        out = tmp_path / f"killed_{k}"
        delay = rng.uniform(t_start, 0.95 * t_end)
        where = f"kill {k} after {delay:.2f} s of {t_end:.2f} s, seed {SEED}"
        proc = start(case, out)
        time.sleep(delay)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
        if not out.exists():
            continue
        assert_complete(out, where)
        states = sorted((out / "steps").glob("state_*.json"))
        if not states:
            continue
        finish(start(case, out, "--restart", str(states[-1])))
        restarts += 1
        assert_complete(out, where + ", restarted")
        assert tips(out) == reference, where
        assert json.loads((out / "summary.json").read_text())["status"] == "completed", where
    assert restarts >= KILLS // 2, f"only {restarts} kills left a state to restart from (seed {SEED})"
