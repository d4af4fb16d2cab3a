"""The Section 4.1.6 study (``demos/natural_fractures.py``, ``-m slow``, about 20 min on
two cores): the HF meets each NF and crosses it, every NF stays stuck (the README:
the Kirsch shear on a line along the cavity's normal is well below the Coulomb
strength), and the fluid is conserved. Case (b)'s run fails next to its X-junction
(README)."""

from __future__ import annotations

import pytest

import dolfrac  # noqa: F401
from tests.test_demos import _load



@pytest.fixture(scope="module")
def cases(tmp_path_factory):
    demo = _load("natural_fractures")
    out = tmp_path_factory.mktemp("natural_fractures")
    with pytest.raises(SystemExit):
        demo.main(["--out", str(out)])
    import json

    return out, json.loads((out / "natural_fractures.json").read_text())


@pytest.mark.slow
def test_every_nf_is_met_crossed_and_stays_stuck(cases):
    out, c = cases
    assert {k for k, e in c.items() if e["status"] != "completed"} == {"b"}
    for name in "abcd":
        e = c[name]
        assert [d["decision"] for d in e["decisions"]] == ["cross"], name
        assert e["nf"]["length_m"]["slip"] == 0.0 and e["nf"]["length_m"]["open"] == 0.0, name
        assert e["nf"]["max_slip_m"] < 1e-5, name
        assert e["max_balance"] < 1e-8, name
    assert (out / "nf_contact.png").stat().st_size > 0
