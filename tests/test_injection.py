"""Injection schedules (``models.injection``): piecewise-constant rates, exact injected
volumes across breakpoints, shut-in, and the ``[[injection]]`` case-file errors that name
the field."""

from __future__ import annotations

import math

import pytest

from dolfrac.models.injection import Injection, Schedule, next_break, pumping_ended
from tests.test_case import base_case, edited, error_of

S = Schedule((0.0, 2.0, 5.0), (1e-3, 0.0, 4e-4), end=8.0)


def test_rate_is_piecewise_constant_and_zero_after_the_end():
    assert [S.rate(t) for t in (0.0, 1.999, 2.0, 4.0, 5.0, 7.9, 8.0, 100.0)] == \
        [1e-3, 1e-3, 0.0, 0.0, 4e-4, 4e-4, 0.0, 0.0]
    assert S.pumping(1.0) and not S.pumping(3.0) and not S.pumping(9.0)


@pytest.mark.parametrize("t0,t1,exact", [(0.0, 1.0, 1e-3), (1.0, 6.0, 1e-3 + 4e-4), (0.0, 10.0, 2e-3 + 3 * 4e-4),
                                         (2.5, 4.5, 0.0), (7.0, 9.0, 4e-4), (9.0, 10.0, 0.0)])
def test_volume_is_exact_across_breakpoints(t0, t1, exact):
    assert S.volume(t0, t1) == pytest.approx(exact, rel=1e-14, abs=1e-18)


def test_next_break_is_the_next_rate_change_or_the_end():
    assert [S.next_break(t) for t in (0.0, 2.0, 3.0, 5.0, 8.0)] == [2.0, 5.0, 5.0, 8.0, math.inf]
    other = Injection("b", (0.0, 0.0), 0, Schedule((0.0, 3.0), (0.0, 1e-3)))
    a = Injection("a", (0.0, 0.0), 0, S)
    assert next_break([a, other], 2.5) == 3.0
    assert not pumping_ended([a, other], 9.0)  # b pumps on forever
    assert pumping_ended([a], 8.0) and not pumping_ended([a], 2.5)  # a shut-in is not the end


@pytest.mark.parametrize("times,rates,end,msg", [((1.0,), (1e-3,), math.inf, "start at 0"),
                                                 ((0.0, 0.0), (1e-3, 0.0), math.inf, "increase"),
                                                 ((0.0,), (-1.0,), math.inf, ">= 0"),
                                                 ((0.0, 2.0), (1e-3, 0.0), 1.0, "end"),
                                                 ((0.0,), (), math.inf, "as many")])
def test_bad_schedules_are_refused(times, rates, end, msg):
    with pytest.raises(ValueError, match=msg):
        Schedule(times, rates, end)


def _with_injection(**inj):
    return edited(base_case, lambda d: d.update(injection=[{"point": [0.0, 0.0], **inj}]))


@pytest.mark.parametrize("inj,field,msg", [
    ({"schedule": [[1.0, 1e-3]]}, "injection[0].schedule[0]", "first time must be 0"),
    ({"schedule": [[0.0, 1e-3], [0.0, 0.0]]}, "injection[0].schedule[1]", "times must increase"),
    ({"schedule": [[0.0, -1e-3]]}, "injection[0].schedule[0]", ">= 0"),
    ({"schedule": [[0.0, 1e-3], [2.0, 0.0]], "end": 1.0}, "injection[0].end", "after the last schedule time"),
    ({"rate": 1e-3, "schedule": [[0.0, 1e-3]]}, "injection[0]", "exactly one of `rate` and `schedule`"),
    ({}, "injection[0]", "exactly one of `rate` and `schedule`"),
    ({"rate": -1e-3}, "injection[0].rate", ""),
    ({"rate": 1e-3, "volume": 1.0}, "injection[0]", "unknown key 'volume'"),
])
def test_injection_errors_name_the_field(inj, field, msg):
    err = error_of(_with_injection(**inj))
    assert field in err and msg in err, err
