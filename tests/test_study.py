"""``dolfrac study``: a base case and overrides run in parallel processes, collected into
study.csv and overlay figures, with path metrics; an interrupted study resumes."""

from __future__ import annotations

import json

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


def test_study_runs_collects_and_resumes(tmp_path):
    st = load_study(_write(tmp_path))
    out = tmp_path / "out"
    summaries = run_study(st, out, progress=False)
    assert [s["status"] for s in summaries] == ["completed", "completed"]
    rows = io.read_table(out / "study.csv")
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
