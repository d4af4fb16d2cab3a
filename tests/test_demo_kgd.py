"""Smoke test of ``demos/kgd.py``: a coarse, short toughness-dominated run in-process.

Checks that the demo writes its CSV, JSON and three figures, that the volume balance
holds (injected = stored, no leak-off) and that the tips advance by ``--increment``.
Accuracy against the closed form is the business of the verification case ``kgd-k``,
not of this test.
"""

import importlib.util
import json
from pathlib import Path

import pytest

import dolfrac  # noqa: F401
from dolfrac import io

DEMO = Path(__file__).parents[1] / "demos" / "kgd.py"
H, STEPS, INCREMENT = 0.05, 3, 0.1


def _load_demo():
    spec = importlib.util.spec_from_file_location("demo_kgd", DEMO)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def kgd_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("kgd")
    try:
        summary = _load_demo().main(["--out", str(out), "--h", str(H), "--steps", str(STEPS),
                                     "--increment", str(INCREMENT)])
    except SystemExit as exc:  # the demo exits 1 when the coupled solve fails
        js = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
        pytest.fail(f"demos/kgd.py exited with {exc.code} after {js.get('steps_done')} step(s): {js.get('error')}")
    return out, summary


def test_kgd_demo_writes_outputs(kgd_run):
    out, summary = kgd_run
    for name in ("kgd.csv", "summary.json", "length.png", "aperture.png", "pressure.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    js = json.loads((out / "summary.json").read_text())
    assert js["status"] == "completed"
    assert js["regime"] == "toughness"
    assert js["K_m"] == pytest.approx(8.21, abs=0.01)
    assert set(js["max_rel_error_after_10pct"]) == {"l", "w(0)", "p_net(0)"}
    assert js["steps_done"] == STEPS + 1 == summary["steps_done"]


def _rows(out):
    return io.read_table(out / "kgd.csv")


def test_kgd_demo_volume_balance(kgd_run):
    out, summary = kgd_run
    rows = _rows(out)
    assert len(rows) == STEPS + 1
    assert max(abs(r["balance_error"]) for r in rows) < 1e-6  # stored from aperture samples
    assert max(abs(r["balance_error_form"]) for r in rows) < 1e-6  # ∫ w dΓ assembled
    assert summary["max_balance_error"] < 1e-6
    t = [r["t"] for r in rows]
    assert all(b > a for a, b in zip(t, t[1:]))


def test_kgd_demo_tips_advance_by_the_increment(kgd_run):
    """Each wing is 0.5 m plus a whole number of increments; a tip advances after a
    step iff its K_e ≥ 0.99 K_IC there (the rule of ``propagate`` with the demo's
    K_e = K_IC condition in the toughness regime), and the critical tip
    always does. With two symmetric wings the final half-length would be
    0.5 + STEPS·increment; on this unstructured mesh the two K_e differ by 1–3 %, so
    one wing may skip a step, and l = length/2 is the mean of the wings."""
    out, _ = kgd_run
    rows = _rows(out)
    advances = 0
    for prev, r in zip(rows, rows[1:]):
        n = sum(prev[f"ratio_{side}"] >= 0.99 for side in ("left", "right"))
        assert n >= 1
        assert r["length"] - prev["length"] == pytest.approx(n * INCREMENT, rel=1e-9)
        advances += n
    last = rows[-1]
    for wing in (-last["x_left"], last["x_right"]):
        k = (wing - 0.5) / INCREMENT
        assert k == pytest.approx(round(k), abs=1e-5) and 0 <= round(k) <= STEPS
    assert last["l"] == pytest.approx(0.5 + advances * INCREMENT / 2, rel=1e-9)
    assert last["l"] == pytest.approx(last["length"] / 2, rel=1e-12)
    assert max(-last["x_left"], last["x_right"]) <= 0.5 + STEPS * INCREMENT + 1e-6
    for r in rows:  # the closed-form columns are there and consistent with the errors
        assert r["l"] / r["l_ref"] - 1 == pytest.approx(r["err_l"], abs=1e-12)
