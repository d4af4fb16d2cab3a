"""The time control of a fluid-driven step: the Δt at which the critical tip is critical.

A step solves the coupled problem on a fixed (just advanced) geometry for trial time
increments Δt. The propagation ratio r(Δt) of the active tips (K_e/K_IC, or the
aperture near the tip over the universal asymptote: ``asymptote.TipCondition``) grows
as the injected fluid fills the fracture; the step is the Δt where max r = 1 within
``tol``. ``search`` finds it from trial evaluations only, so it is tested with
synthetic ratio functions (tests/test_timestep.py). Its rules:

- **Bounded bracket.** Δt stays in [dt_min, dt_max] (``Bounds``, each with the reason
  it has that value). After the first step dt_max is ``growth`` × the previous Δt (no
  step is longer than that without a stated reason) or the time left to the next
  injection-schedule breakpoint, dt_min is ``SUPERCRITICAL`` × the previous Δt.
- **First trials.** The guess (the previous Δt), then the ``predictor``'s Δt (where
  r would be 1 if it grew with the fracture volume), then ×``expand`` (÷) steps from
  the converged end until r − 1 changes sign.
- **Inside the bracket.** Illinois regula falsi; bisection while the lower end is a
  shut tip (r ≤ 0: the ratio jumps where it opens). Converged when |r − 1| ≤ tol, or
  ≤ ``accept`` once the bracket is narrower than ``narrow`` × Δt (a noisy ratio).
- **A jump.** A ratio that jumps over 1 (a tip shut by the confining stress opens
  under shear already past critical) is located to ``jump_tol`` × Δt; the step
  takes the upper end (outcome "jump").
- **No root.** r < 1 up to dt_max: outcome "capped" (the step ends at dt_max with its
  tips sub-critical, so they are held and the next step continues on the same
  geometry). r > 1 down to dt_min: outcome "supercritical" (a tip that lagged grows at
  once).
- **Failures.** ``evaluate`` returns None when Newton fails (after its own
  continuation): the bracket end is retried nearer to the converged trials, at most
  ``max_failures`` times in a step; ``SearchError`` then says which tip, which ratio
  and which bracket.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

SUPERCRITICAL = 1e-3  # dt_min / previous Δt after the first step (a tip that lagged grows at once)


@dataclass(frozen=True)
class SearchSettings:
    """``tol``: |r − 1| aimed at; ``accept``: accepted once the bracket is narrower
    than ``narrow``·Δt; ``growth``: dt_max / previous Δt; ``expand``: bracket extension
    factor; ``jump_tol``: relative width to which a jump of the ratio is located;
    ``max_iterations``: regula-falsi iterations; ``max_failures``: Newton failures
    allowed in one step."""

    tol: float = 3e-3
    accept: float = 1e-2
    narrow: float = 1e-3
    growth: float = 4.0
    expand: float = 4.0
    jump_tol: float = 1e-4
    max_iterations: int = 40
    max_failures: int = 30

    def __post_init__(self):
        if not 0 < self.tol <= self.accept < 1:
            raise ValueError(f"time-step search: need 0 < tol <= accept < 1 (got tol={self.tol}, "
                             f"accept={self.accept})")
        if self.growth <= 1 or self.expand <= 1:
            raise ValueError(f"time-step search: growth and expand must be > 1 (got {self.growth}, {self.expand})")


@dataclass(frozen=True)
class Bounds:
    """The admissible Δt (s) of one step and why each end has its value."""

    dt_min: float
    dt_max: float
    why_min: str = "no lower bound"
    why_max: str = "no upper bound"

    def __post_init__(self):
        if not 0 < self.dt_min <= self.dt_max:
            raise ValueError(f"Δt bounds: need 0 < dt_min <= dt_max (got {self.dt_min}, {self.dt_max})")

    @classmethod
    def after(cls, dt_prev: float, settings: SearchSettings, t_left: float = math.inf) -> Bounds:
        """The bounds of a step that follows one of Δt = ``dt_prev``; ``t_left``: time to
        the next injection-schedule breakpoint (s)."""
        grow = settings.growth * dt_prev
        dt_max, why = (grow, f"{settings.growth:g} × the previous Δt") if grow <= t_left else \
            (t_left, "the next injection-schedule breakpoint")
        lo = min(SUPERCRITICAL * dt_prev, dt_max)
        return cls(lo, dt_max, f"{SUPERCRITICAL:g} × the previous Δt", why)

    @classmethod
    def first(cls, guess: float, t_left: float = math.inf, span: float = 1e12) -> Bounds:
        """The bounds of the first step of a run (or of an injection period): ``span``
        either side of the guess (a bounded search, no previous Δt to follow)."""
        hi = min(span * guess, t_left)
        return cls(min(guess / span, hi), hi, f"guess / {span:g}",
                   "the next injection-schedule breakpoint" if hi == t_left else f"guess × {span:g}")


@dataclass
class Trial:
    """One evaluation: Δt (s), the largest ratio over the active tips, which tip it is
    (a label for messages) and whatever the caller keeps with it (``data``)."""

    dt: float
    ratio: float
    tip: str = ""
    data: object = None


@dataclass
class Outcome:
    """The accepted trial and how it was found: ``kind`` is "critical", "jump",
    "capped" or "supercritical"; ``reason`` says why in words; ``trials`` all
    converged evaluations in order; ``failures`` the Δt where Newton failed."""

    trial: Trial
    kind: str
    reason: str
    trials: list[Trial] = field(default_factory=list)
    failures: list[float] = field(default_factory=list)

    @property
    def dt(self) -> float:
        return self.trial.dt


class SearchError(RuntimeError):
    """No admissible Δt; the message names the tip, the ratio and the bracket."""


def search(evaluate: Callable[[float], Trial | None], guess: float, bounds: Bounds,
           settings: SearchSettings = SearchSettings(),
           predictor: Callable[[Trial], float | None] | None = None) -> Outcome:
    """The Δt of one step (see the module docstring). ``evaluate(dt)`` solves at Δt and
    returns a ``Trial`` (None if Newton fails); ``predictor(trial)`` proposes the
    second trial. The accepted trial is always the last evaluation (failed ones
    included), so the caller's fields are those of the accepted Δt."""
    return _Search(evaluate, bounds, settings, predictor).run(guess)


class _Search:
    def __init__(self, evaluate, bounds: Bounds, settings: SearchSettings, predictor):
        self.evaluate, self.b, self.s, self.predictor = evaluate, bounds, settings, predictor
        self.trials: list[Trial] = []
        self.failures: list[float] = []
        self.lo: Trial | None = None  # largest Δt with r < 1
        self.hi: Trial | None = None  # smallest Δt with r ≥ 1
        self.latest: Trial | None = None  # the last evaluation (None: it failed)

    # -- evaluations --------------------------------------------------------------
    def _eval(self, dt: float) -> Trial | None:
        dt = min(max(dt, self.b.dt_min), self.b.dt_max)
        t = self.latest = self.evaluate(dt)
        if t is None:
            self.failures.append(dt)
            if len(self.failures) > self.s.max_failures:
                raise SearchError(self._where(f"{len(self.failures)} Newton failures in one step's Δt search "
                                              f"(last at Δt = {dt:.4g} s)"))
            return None
        self.trials.append(t)
        if t.ratio < 1.0 and (self.lo is None or t.dt > self.lo.dt):
            self.lo = t
        if t.ratio >= 1.0 and (self.hi is None or t.dt < self.hi.dt):
            self.hi = t
        return t

    def _best(self) -> Trial:
        return min(self.trials, key=lambda t: abs(t.ratio - 1.0))

    def _done(self, t: Trial, kind: str, reason: str) -> Outcome:
        if t is not self.latest:  # re-solve so the caller's fields are those of t
            again = self.evaluate(t.dt)
            if again is None:
                raise SearchError(self._where(f"Newton fails when re-solving the accepted Δt = {t.dt:.4g} s"))
            self.trials.append(again)
            t = again
        return Outcome(t, kind, reason, self.trials, self.failures)

    def _where(self, why: str) -> str:
        parts = [why]
        if self.trials:
            b = self._best()
            parts.append(f"closest: tip {b.tip or '?'} ratio {b.ratio:.4g} at Δt = {b.dt:.4g} s")
        lo = f"{self.lo.dt:.4g} s (ratio {self.lo.ratio:.4g})" if self.lo else "none"
        hi = f"{self.hi.dt:.4g} s (ratio {self.hi.ratio:.4g})" if self.hi else "none"
        parts.append(f"bracket [{lo}, {hi}] within [{self.b.dt_min:.4g}, {self.b.dt_max:.4g}] s")
        return "; ".join(parts)

    # -- the search -----------------------------------------------------------------
    def run(self, guess: float) -> Outcome:
        s = self.s
        self._first(guess)
        if abs(self.trials[-1].ratio - 1.0) <= s.tol:
            return self._done(self.trials[-1], "critical", "the first trial is critical")
        self._predict()
        out = self._bracket()
        if out is not None:
            return out
        return self._refine()

    def _first(self, guess: float) -> None:
        dt = min(max(guess, self.b.dt_min), self.b.dt_max)
        while self._eval(dt) is None:
            if dt <= self.b.dt_min:
                raise SearchError(self._where("no trial Δt converged down to dt_min "
                                              f"({self.b.why_min})"))
            dt = max(dt / self.s.expand, self.b.dt_min)

    def _predict(self) -> None:
        if self.predictor is None:
            return
        t = self.trials[-1]
        dt = self.predictor(t)
        if dt is None or not math.isfinite(dt) or not (t.dt / 16 < dt < 16 * t.dt):
            return
        if self.b.dt_min <= dt <= self.b.dt_max:
            self._eval(dt)

    def _found(self) -> bool:
        return abs(self._best().ratio - 1.0) <= self.s.tol

    def _bracket(self) -> Outcome | None:
        """Extend from the converged end until r − 1 changes sign; an outcome if the
        bounds are reached first (capped / supercritical) or a trial is critical."""
        factor = self.s.expand
        while self.lo is None or self.hi is None:
            if self._found():
                return self._done(self._best(), "critical", "critical while bracketing")
            if self.hi is None:  # sub-critical so far: longer
                if self.lo.dt >= self.b.dt_max:
                    return self._done(self.lo, "capped", f"every tip is sub-critical (ratio {self.lo.ratio:.4g}) "
                                      f"up to Δt_max = {self.b.dt_max:.4g} s ({self.b.why_max}): the tips are "
                                      "held")
                dt = min(self.lo.dt * factor, self.b.dt_max)
            else:  # supercritical so far: shorter
                if self.hi.dt <= self.b.dt_min:
                    return self._done(self.hi, "supercritical", f"a tip is past critical (ratio "
                                      f"{self.hi.ratio:.4g}) already at Δt_min = {self.b.dt_min:.4g} s "
                                      f"({self.b.why_min}): it grows at once")
                dt = max(self.hi.dt / factor, self.b.dt_min)
            if self._eval(dt) is None:
                factor = math.sqrt(factor)
                if factor < 1.01:
                    raise SearchError(self._where("the Δt bracket cannot be extended: Newton fails beyond it"))
        return None

    def _refine(self) -> Outcome:
        s = self.s
        f_lo, f_hi = self.lo.ratio - 1.0, self.hi.ratio - 1.0
        for _ in range(s.max_iterations):
            lo, hi = self.lo, self.hi
            best = self._best()
            err = abs(best.ratio - 1.0)
            if err <= s.tol:
                return self._done(best, "critical", "critical")
            width = hi.dt - lo.dt
            if width <= s.narrow * hi.dt and err <= s.accept:
                return self._done(best, "critical", f"critical within {s.accept:.0%} (the ratio is not resolved "
                                  f"finer than a {s.narrow:g} Δt bracket)")
            shut = lo.ratio <= 0.0
            if width <= (s.jump_tol if shut else s.jump_tol * 1e-2) * hi.dt:
                return self._done(hi, "jump", f"the ratio jumps from {lo.ratio:.4g} to {hi.ratio:.4g} within "
                                  f"{width:.3g} s at Δt = {hi.dt:.4g} s (a closed tip opens past critical)")
            if shut or f_hi == f_lo:
                dt = 0.5 * (lo.dt + hi.dt)
            else:
                dt = hi.dt - f_hi * (hi.dt - lo.dt) / (f_hi - f_lo)
                if not lo.dt < dt < hi.dt:
                    dt = 0.5 * (lo.dt + hi.dt)
            t = self._eval(dt)
            if t is None:
                t = self._eval(0.5 * (lo.dt + hi.dt))
                if t is None:
                    raise SearchError(self._where(f"Newton fails inside the bracket [{lo.dt:.4g}, {hi.dt:.4g}] s"))
            if t.ratio >= 1.0:
                f_hi, f_lo = t.ratio - 1.0, f_lo * 0.5
            else:
                f_lo, f_hi = t.ratio - 1.0, f_hi * 0.5
        best = self._best()
        if abs(best.ratio - 1.0) <= s.accept:
            return self._done(best, "critical", f"critical within {s.accept:.0%} after {s.max_iterations} "
                              "iterations")
        raise SearchError(self._where(f"no critical Δt within {s.accept:.0%} after {s.max_iterations} iterations"))


