"""The Δt search of a fluid-driven step (``propagation.timestep``) driven by synthetic
ratio functions: smooth, a jump, noise, a shut tip, Newton failures, no root."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dolfrac.propagation.timestep import Bounds, SearchError, SearchSettings, Trial, search

S = SearchSettings()
AFTER_ONE = Bounds.after(1.0, S)  # a step after one of Δt = 1 s: [1e-3, 4] s


def counted(ratio, fail=lambda dt: False):
    """evaluate(dt) for a ratio function r(dt); records the calls."""
    calls = []

    def evaluate(dt):
        calls.append(dt)
        if fail(dt):
            return None
        return Trial(dt, float(ratio(dt)), tip="t0")

    evaluate.calls = calls
    return evaluate


def test_smooth_ratio_is_critical_within_tol():
    ev = counted(lambda dt: (dt / 2.0) ** (1 / 3))
    out = search(ev, 1.0, AFTER_ONE)
    assert out.kind == "critical"
    assert abs(out.trial.ratio - 1) <= S.tol
    assert out.trial.dt == ev.calls[-1]  # the accepted trial is the last solve
    assert len(ev.calls) <= 10


def test_predictor_is_the_second_trial():
    ev = counted(lambda dt: dt / 2.5)
    out = search(ev, 1.0, AFTER_ONE, predictor=lambda t: t.dt / t.ratio)
    assert ev.calls[:2] == [1.0, 2.5]
    assert out.kind == "critical" and len(ev.calls) == 2


def test_a_jump_is_located_and_the_upper_end_taken():
    ev = counted(lambda dt: 0.0 if dt < 1.7 else 1.5)  # shut, then open past critical
    out = search(ev, 1.0, AFTER_ONE)
    assert out.kind == "jump"
    assert 1.7 <= out.dt <= 1.7 * (1 + 2 * S.jump_tol)
    assert "jumps" in out.reason


def test_noise_is_accepted_once_the_bracket_is_narrow():
    ev = counted(lambda dt: math.sqrt(dt / 2.0) * (1 + 0.006 * math.sin(3e5 * dt)))
    out = search(ev, 1.0, AFTER_ONE)
    assert out.kind == "critical"
    assert abs(out.trial.ratio - 1) <= S.accept


def test_a_shut_tip_is_capped_not_unbounded():
    ev = counted(lambda dt: -2.75e13)  # the tip never opens
    out = search(ev, 1.0, AFTER_ONE)
    assert out.kind == "capped"
    assert out.dt == pytest.approx(4.0)
    assert max(ev.calls) <= 4.0 and "held" in out.reason


def test_no_step_exceeds_the_growth_bound():
    ev = counted(lambda dt: dt / 100.0)  # critical only at 100 s
    out = search(ev, 1.0, AFTER_ONE)
    assert out.kind == "capped" and out.dt == pytest.approx(S.growth)
    assert "4 × the previous Δt" in out.reason


def test_the_schedule_breakpoint_bounds_the_step():
    b = Bounds.after(1.0, S, t_left=2.5)
    out = search(counted(lambda dt: dt / 10.0), 1.0, b)
    assert out.kind == "capped" and out.dt == pytest.approx(2.5)
    assert "breakpoint" in out.reason


def test_supercritical_as_dt_goes_to_zero():
    ev = counted(lambda dt: 2.0)
    out = search(ev, 1.0, AFTER_ONE)
    assert out.kind == "supercritical" and out.dt == pytest.approx(1e-3)


def test_newton_failures_are_stepped_around():
    ev = counted(lambda dt: dt / 1.8, fail=lambda dt: 3.5 < dt <= 4.0)  # the ×4 trial fails
    out = search(ev, 1.0, AFTER_ONE)
    assert out.kind == "critical" and abs(out.trial.ratio - 1) <= S.tol
    assert out.failures
    assert out.trial.dt == ev.calls[-1]


def test_newton_failing_everywhere_beyond_is_an_error_naming_the_bracket():
    ev = counted(lambda dt: dt / 3.0, fail=lambda dt: dt > 1.5)
    with pytest.raises(SearchError, match=r"tip t0 ratio .* bracket \["):
        search(ev, 1.0, AFTER_ONE)


def test_failures_are_bounded():
    ev = counted(lambda dt: dt, fail=lambda dt: True)
    with pytest.raises(SearchError, match="no trial Δt converged"):
        search(ev, 1.0, Bounds.first(1.0, span=1e6))
    assert len(ev.calls) <= S.max_failures + 1


def test_first_step_bounds_are_finite():
    b = Bounds.first(0.1)
    assert 0 < b.dt_min < 0.1 < b.dt_max < np.inf
    out = search(counted(lambda dt: (dt / 3e4) ** 0.25), 0.1, b)
    assert out.kind == "critical" and out.dt == pytest.approx(3e4, rel=0.02)


def test_settings_are_checked():
    with pytest.raises(ValueError, match="tol"):
        SearchSettings(tol=0.1, accept=0.01)
    with pytest.raises(ValueError, match="growth"):
        SearchSettings(growth=1.0)
