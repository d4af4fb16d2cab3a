"""``dolfrac study``: a base case and overrides run in parallel processes (or rank groups
under mpiexec), collected into study.csv and overlay figures, with path metrics; an
interrupted study resumes."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

import dolfrac  # noqa: F401
from dolfrac import io
from dolfrac.case import CaseError
from dolfrac.study import load_study, merge, run_study

BASE = """
[case]
name = "small"
kind = "propagation"

[mesh]
generator = "plate"
[mesh.params]
width = 4.0
height = 4.0
h = 0.2
[[mesh.params.refine]]
segment = [[-0.3, 0.0], [1.3, 0.0]]
h = 0.05
width = 0.5

[material]
E_GPa = 30.0
nu = 0.2

[[traction]]
boundary = "top"
value = [0.0, 1e6]

[[bc]]
boundary = "bottom"
type = "roller_y"

[[bc]]
type = "point_roller_x"
point = [0.0, -2.0]

[[crack]]
points = [[-0.2, 0.0], [0.2, 0.0]]

[[cavity]]
center = [0.9, 0.25]
radius = 0.15

[propagation]
increment = 0.1
max_steps = 3

[output]
xdmf = false
figure = false
"""

STUDY = """
[study]
name = "tiny"
base = "base.toml"
workers = 2

[[run]]
name = "cavity"

[[run]]
name = "no_cavity"
label = "without the cavity"
overrides = {cavity = []}

[[figure]]
name = "paths"
runs = ["cavity", "no_cavity"]
"""


def _write(tmp_path, study=STUDY):
    (tmp_path / "base.toml").write_text(BASE)
    (tmp_path / "study.toml").write_text(study)
    return tmp_path / "study.toml"


def test_merge_replaces_keys_and_arrays():
    base = {"a": {"x": 1, "y": 2}, "b": [1, 2]}
    assert merge(base, {"a": {"y": 3}, "b": []}) == {"a": {"x": 1, "y": 3}, "b": []}
    assert base == {"a": {"x": 1, "y": 2}, "b": [1, 2]}


def test_bad_study_names_the_run_and_field(tmp_path):
    bad = STUDY.replace("overrides = {cavity = []}", 'overrides = {material = {nu = 0.7}}')
    with pytest.raises(CaseError, match=r"run\[1\]\.overrides\.material\.nu"):
        load_study(_write(tmp_path, bad))
    with pytest.raises(CaseError, match=r"figure\[0\]\.runs: no such run"):
        load_study(_write(tmp_path, STUDY.replace('runs = ["cavity", "no_cavity"]', 'runs = ["nope"]')))


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """The tiny study run in processes: (study, out, summaries, rows of study.csv)."""
    folder = tmp_path_factory.mktemp("serial")
    st, out = load_study(_write(folder)), folder / "out"
    summaries = run_study(st, out, progress=False)
    return st, out, summaries, io.read_table(out / "study.csv")


def test_study_runs_collects_and_resumes(serial):
    st, out, summaries, rows = serial
    assert [s["status"] for s in summaries] == ["completed", "completed"]
    assert [r["run"] for r in rows] == ["cavity", "no_cavity"]
    # the straight crack under mode I runs along its line without the cavity; the cavity
    # off its line deflects it
    assert abs(rows[1]["crack0_end_max_deflection_m"]) < 1e-3
    assert abs(rows[0]["crack0_end_max_deflection_m"]) > 3 * abs(rows[1]["crack0_end_max_deflection_m"])
    assert rows[0]["crack0_end_cavity0_side"] in ("penetrated", "below", "above", "short")
    assert (out / "paths_paths.png").stat().st_size > 0
    # an interrupted run (no finished summary) is restarted from its last state; a
    # finished one is kept as it is
    tips = (out / "cavity" / "tips.csv").read_text()
    (out / "cavity" / "summary.json").write_text(json.dumps({"status": "running"}))
    kept = (out / "no_cavity" / "summary.json").stat().st_mtime_ns
    again = run_study(st, out, progress=False)
    assert again[0]["status"] == "completed" and again[0]["restart_from"] == 3
    assert (out / "cavity" / "tips.csv").read_text() == tips
    assert (out / "no_cavity" / "summary.json").stat().st_mtime_ns == kept


def _mpi():
    sys.path.insert(0, str(Path(__file__).parent))
    import test_mpi

    return test_mpi


@pytest.mark.mpi
def test_study_under_mpiexec_runs_rank_groups_and_resumes(serial, tmp_path):
    """mpiexec -n 2: two groups of one rank, one run each; study.csv as in the process
    mode; an interrupted run resumes from its last state."""
    tm = _mpi()
    tm._require("mpiexec")
    out = tmp_path / "out"
    cmd = [str(tm.MPIEXEC), "-n", "2", sys.executable, "-m", "dolfrac.cli", "study", str(_write(tmp_path)),
           "--out", str(out)]
    proc = tm._run(cmd)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "cavity: started on rank 0" in proc.stderr and "no_cavity: started on rank 1" in proc.stderr
    rows = io.read_table(out / "study.csv")
    assert [r["run"] for r in rows] == ["cavity", "no_cavity"]
    assert [r["status"] for r in rows] == ["completed", "completed"]
    for row, ref in zip(rows, serial[3]):
        assert row.keys() == ref.keys()
        for k, v in ref.items():
            assert row[k] == (pytest.approx(v, rel=1e-10, abs=1e-10) if isinstance(v, float) else v), k
    tips = (out / "cavity" / "tips.csv").read_text()
    (out / "cavity" / "summary.json").write_text(json.dumps({"status": "running"}))
    proc = tm._run(cmd)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "cavity: restarted from state_0003.json on rank 0" in proc.stderr and "no_cavity:" not in proc.stderr
    assert json.loads((out / "cavity" / "summary.json").read_text())["restart_from"] == 3
    assert (out / "cavity" / "tips.csv").read_text() == tips


@pytest.mark.mpi
def test_study_ranks_per_run_must_divide_the_ranks(tmp_path):
    from typer.testing import CliRunner

    from dolfrac.cli import app

    result = CliRunner().invoke(app, ["study", str(_write(tmp_path)), "--ranks-per-run", "2"])
    assert result.exit_code == 2
    assert "--ranks-per-run: 2 ranks per run do not divide the 1 MPI rank(s)" in result.stderr
    tm = _mpi()
    tm._require("mpiexec")
    proc = tm._run([str(tm.MPIEXEC), "-n", "3", sys.executable, "-m", "dolfrac.cli", "study",
                    str(_write(tmp_path)), "--ranks-per-run", "2", "--out", str(tmp_path / "out")])
    assert proc.returncode == 2
    assert proc.stderr.count("--ranks-per-run: 2 ranks per run do not divide the 3 MPI rank(s)") == 1
    assert "Traceback" not in proc.stderr and not (tmp_path / "out").exists()
