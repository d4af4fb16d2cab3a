"""Injection points and their rate schedules (SI: m²/s per unit thickness, s).

A schedule is piecewise constant: rate ``rates[i]`` from ``times[i]`` to ``times[i+1]``
(the last one until ``end``); a rate of 0 is a shut-in. The injected volume over a
step is integrated exactly, and a step never straddles a breakpoint (the time control
ends a step at the next one: ``next_break``), so within a step every rate is constant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Schedule:
    """Piecewise-constant rate history: ``times`` (s, increasing, the first one 0) and
    ``rates`` (m²/s, ≥ 0), one per interval; pumping ends at ``end`` (s)."""

    times: tuple[float, ...]
    rates: tuple[float, ...]
    end: float = math.inf

    def __post_init__(self):
        t, q = np.asarray(self.times, float), np.asarray(self.rates, float)
        if len(t) == 0 or len(t) != len(q):
            raise ValueError(f"schedule: as many times as rates, at least one (got {len(t)} and {len(q)})")
        if t[0] != 0.0 or np.any(np.diff(t) <= 0):
            raise ValueError(f"schedule: times must start at 0 and increase (got {t.tolist()})")
        if np.any(q < 0) or not np.all(np.isfinite(q)):
            raise ValueError(f"schedule: rates must be finite and >= 0 (got {q.tolist()})")
        if not self.end > t[-1]:
            raise ValueError(f"schedule: end ({self.end}) must come after the last time ({t[-1]})")

    @classmethod
    def constant(cls, rate: float) -> Schedule:
        return cls((0.0,), (float(rate),))

    def rate(self, t: float) -> float:
        """The rate (m²/s) at time t (s); 0 after ``end``."""
        if t >= self.end:
            return 0.0
        i = int(np.searchsorted(self.times, t, side="right")) - 1
        return float(self.rates[max(i, 0)])

    def volume(self, t0: float, t1: float) -> float:
        """Injected volume (m²) over [t0, t1], exact."""
        edges = np.array([*self.times, self.end])
        lo, hi = np.clip(t0, edges[:-1], edges[1:]), np.clip(t1, edges[:-1], edges[1:])
        return float(np.sum(np.asarray(self.rates) * (hi - lo)))

    def next_break(self, t: float) -> float:
        """The first breakpoint (rate change or end) after t (s); inf if none."""
        later = [b for b in (*self.times[1:], self.end) if b > t * (1 + 1e-12) + 1e-300]
        return min(later) if later else math.inf

    def pumping(self, t: float) -> bool:
        return self.rate(t) > 0.0


@dataclass(frozen=True)
class Injection:
    """Fluid injected at ``point`` (m) into the hydraulic fracture ``crack`` (its index in
    the geometry), at the rate history ``schedule``; ``name`` labels its outputs."""

    name: str
    point: tuple[float, float]
    crack: int
    schedule: Schedule

    @property
    def x(self) -> np.ndarray:
        return np.asarray(self.point, float)


def next_break(injections: list[Injection], t: float) -> float:
    """The first breakpoint of any schedule after t (s)."""
    return min((i.schedule.next_break(t) for i in injections), default=math.inf)


def pumping_ended(injections: list[Injection], t: float) -> bool:
    """Every schedule has ended (no rate > 0 at or after t)."""
    return all(t >= i.schedule.end or (i.schedule.next_break(t) == math.inf and not i.schedule.pumping(t))
               for i in injections)
