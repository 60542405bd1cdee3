"""The global search of one gait problem: local solves from many starts, then monotonic basin hopping.

:func:`run_search` knows nothing of gaits: it is given the starts and two callables, ``solve(x, origin)`` (one
local solve, SLSQP in :func:`studies.gait.optimize.optimize_gait`) and ``hop(x, rng)`` (a perturbation,
:func:`studies.gait.design.hop`). It

1. solves from every start (the default guess, the space-filling design, seeds from other cases or speeds);
2. then hops: from the best outcome so far, a perturbed point is solved again, and it replaces the best when it
   is better (monotonic basin hopping); it stops after ``hops`` hops in a row without improvement;
3. stops early, keeping what it has, at the time limit or on Ctrl-C (``cut_short``).

Local optima of these problems are few and far apart (``benchmarks/global_search.md``), so the outcomes cluster
into a handful of distinct optima: :func:`distinct_optima` lists them, and how many solves reached the best
one, which is how sure the best is.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: The default budget (``OptimizerSettings.starts``, ``.hops``), chosen from measurements
#: (``benchmarks/global_search.md``): it reached the best optimum known at every benchmarked point with every seed.
DEFAULT_STARTS = 32
DEFAULT_HOPS = 16
#: Two outcomes within this relative objective difference and :data:`SAME_STEP_LENGTH` are one optimum.
SAME_VALUE_RTOL = 1e-3
#: ... and step lengths within this (m).
SAME_STEP_LENGTH = 1e-3
#: A hop improves on the best when it is lower by more than this, relative (SLSQP's stopping precision).
IMPROVEMENT_RTOL = 1e-6
#: At most this many distinct optima are listed in a result.
LISTED_OPTIMA = 12


@dataclass
class LocalOutcome:
    """One local solve: where it started (``origin``), where it ended, and whether that is a gait."""

    origin: str
    x: np.ndarray
    feasible: bool
    value: float
    violation: float
    step_length: float
    step_time: float
    detail: Any = field(default=None, repr=False)  # the caller's own record of the solve

    def better_than(self, other: LocalOutcome | None) -> bool:
        """Feasible beats infeasible; then the lower objective (by :data:`IMPROVEMENT_RTOL`); infeasible ones by
        their violation."""
        if other is None:
            return True
        if self.feasible != other.feasible:
            return self.feasible
        if self.feasible:
            return self.value < other.value - IMPROVEMENT_RTOL * abs(other.value)
        return self.violation < other.violation


@dataclass
class SearchLog:
    """Every local solve of a search, and whether the search ran to its end."""

    outcomes: list[LocalOutcome]
    starts: int
    hops: int
    cut_short: bool
    stop_reason: str
    wall_time_s: float

    @property
    def best(self) -> LocalOutcome | None:
        """The best outcome (:meth:`LocalOutcome.better_than`), None before any solve."""
        best = None
        for o in self.outcomes:
            if o.better_than(best):
                best = o
        return best

    def summary(self) -> dict:
        """What ``result.json`` records of the search: counts, the distinct optima, how many reached the best."""
        feasible = [o for o in self.outcomes if o.feasible]
        optima = distinct_optima(self.outcomes)
        best = min((o.value for o in feasible), default=math.inf)
        reached = sum(1 for o in feasible if o.value <= best * (1 + SAME_VALUE_RTOL)) if feasible else 0
        best_outcome = self.best
        return {
            "starts": self.starts,
            "hops": self.hops,
            "local_solves": len(self.outcomes),
            "feasible_solves": len(feasible),
            "distinct_optima": len(optima),
            "best_reached": reached,
            "best_found_by": best_outcome.origin if best_outcome is not None and best_outcome.feasible else None,
            "optima": optima[:LISTED_OPTIMA],
            "cut_short": self.cut_short,
            "stop_reason": self.stop_reason,
            "wall_time_s": self.wall_time_s,
        }


def distinct_optima(outcomes: list[LocalOutcome]) -> list[dict]:
    """The feasible outcomes grouped into optima, cheapest first: one optimum per objective value (within
    :data:`SAME_VALUE_RTOL`) and step length (within :data:`SAME_STEP_LENGTH`), with how many solves reached
    it and the first that did."""
    groups: list[dict] = []
    for o in sorted((o for o in outcomes if o.feasible), key=lambda o: o.value):
        for g in groups:
            if abs(o.value - g["value"]) <= SAME_VALUE_RTOL * abs(g["value"]) and (
                abs(o.step_length - g["step_length"]) <= SAME_STEP_LENGTH
            ):
                g["count"] += 1
                break
        else:
            groups.append(
                {
                    "value": o.value,
                    "step_length": o.step_length,
                    "step_time": o.step_time,
                    "count": 1,
                    "found_by": o.origin,
                }
            )
    return groups


def run_search(
    starts: list[tuple[str, np.ndarray]],
    solve: Callable[[np.ndarray, str], LocalOutcome],
    hop: Callable[[np.ndarray, np.random.Generator], np.ndarray],
    hops: int,
    seed: int,
    time_limit: float | None = None,
    progress: Callable[[LocalOutcome, int, int], None] | None = None,
    max_hops_factor: int = 8,
) -> SearchLog:
    """Solve from every start, then hop from the best until ``hops`` hops in a row bring no improvement (at most
    ``max_hops_factor × hops`` hops); stop early at ``time_limit`` seconds or on Ctrl-C, with what was found.

    ``progress(outcome, done, planned)`` is called after every solve (``planned``: the starts plus the hops
    still allowed by the patience).
    """
    t0 = time.perf_counter()
    rng = np.random.default_rng([seed, 7])  # its own stream: the design's Sobol scramble uses ``seed`` itself
    outcomes: list[LocalOutcome] = []
    cut_short, reason = False, "every start solved and the hops stopped improving"

    def out_of_time() -> bool:
        return time_limit is not None and time.perf_counter() - t0 >= time_limit

    def record(o: LocalOutcome, planned: int) -> None:
        outcomes.append(o)
        if progress is not None:
            progress(o, len(outcomes), planned)

    hops_run = 0
    try:
        for origin, x in starts:
            if out_of_time():
                cut_short, reason = True, f"the time limit ({time_limit:g} s) stopped the search"
                break
            record(solve(x, origin), len(starts) + hops)
        if not cut_short and hops > 0 and outcomes:
            current = SearchLog(outcomes, 0, 0, False, "", 0.0).best
            assert current is not None
            stale = 0
            while stale < hops and hops_run < max_hops_factor * hops:
                if out_of_time():
                    cut_short, reason = True, f"the time limit ({time_limit:g} s) stopped the search"
                    break
                hops_run += 1
                o = solve(hop(current.x, rng), f"hop {hops_run} from {current.origin}")
                record(o, len(outcomes) + 1 + (hops - stale - 1))
                if o.better_than(current):
                    current, stale = o, 0
                else:
                    stale += 1
            else:
                if hops_run >= max_hops_factor * hops:
                    reason = f"the hops reached their cap ({max_hops_factor * hops}) while still improving"
    except KeyboardInterrupt:
        cut_short, reason = True, "interrupted (Ctrl-C)"
    return SearchLog(outcomes, len(starts), hops_run, cut_short, reason, time.perf_counter() - t0)
