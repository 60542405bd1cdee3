"""Nested cases: where one case's optimum proves another's a local one, and the closure that repairs it.

A case *contains* another when every gait the smaller one can walk the larger one can walk too, under the
same gait and criterion, so the larger case's global optimum can be no dearer than the smaller one's:

* a spring case with K optimised in [0, k_max] (B1, B2, B3) contains case A: K = 0 is A's robot;
* D (knee locked, hip springs, β optimised) contains C1 with β optimised (K = 0);
* a case with the lock angle β optimised contains the same case with β fixed (C1 ⊃ C2, or D with β given),
  β being a free parameter of the larger one (within its bounds).

Where the larger case's optimum at a speed is dearer than the smaller case's (beyond
:data:`NESTING_TOLERANCE`), the smaller case's optimum is a feasible point of the larger case that the
larger one's starts missed: its optimum there is a local one. :func:`beaten_by_nested` names it, row by row,
so that a saving computed from it is read as a bound, not as the case's optimum.

The closure (``run_study``, ``[study] nesting_closure``) repairs this in both directions before anything is
reported: every case is re-seeded from every other case's best optimum whose parameters map onto it
(:func:`reseed_sources`, :func:`studies.gait.projection.project_parameters`: A's optimum onto a spring case at
K = 0, a spring case's motion onto A, C2's onto C1 with its β, ...), in rounds, until a round changes no best
optimum. A re-seed also records whether the projected optimum is itself feasible in the target and what it
costs there, so the report can show any case whose optimum still lies in another case's feasible set at a lower
cost (:func:`cheaper_elsewhere`).
"""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from .spec import CaseSpec, StudySpec

#: Relative margin of a nested comparison: above SLSQP's stopping tolerance (the same optimum reached from two
#: starts agrees to 1e-8 relative, tests/test_study_nesting.py, the case start).
NESTING_TOLERANCE = 1e-6

#: Row statuses without an optimum that a contained case's optimum shows wrong (a feasible point exists).
UNSOLVED = ("infeasible", "not_converged")
#: The closure stops after this many rounds even if a best optimum still changed (the report says so).
MAX_CLOSURE_ROUNDS = 8

#: A knee-locked case with β fixed, and the case code that optimises β with the same robot otherwise.
_FREE_BETA = {"C2": "C1", "C1": "C1", "D": "D"}


def _fixed_beta(case: CaseSpec) -> bool:
    return case.knee_angle is not None or case.knee_angle_from is not None


def contains(larger: CaseSpec, smaller: CaseSpec) -> bool:
    """Whether ``larger`` contains ``smaller`` (module docstring): same gait and objective, and one of the three
    relations there."""
    if larger.label == smaller.label or larger.gait != smaller.gait or larger.objective != smaller.objective:
        return False
    spring = larger.stiffness is None and larger.case in ("B1", "B2", "B3", "D")
    if spring and larger.case != "D" and smaller.case == "A":
        return True
    if spring and larger.case == "D" and smaller.case == "C1" and not _fixed_beta(larger) and not _fixed_beta(smaller):
        return True
    return (
        smaller.knee_locked
        and _fixed_beta(smaller)
        and not _fixed_beta(larger)
        and larger.case == _FREE_BETA.get(smaller.case)
        and (larger.case != "D" or larger.stiffness == smaller.stiffness)
    )


def beaten_by_nested(spec: StudySpec, table: pd.DataFrame) -> pd.Series:
    """For each row of the study table, the labels (", "-joined) of the cases it contains whose optimum at the
    same speed is cheaper than its own by more than :data:`NESTING_TOLERANCE`, or that have an optimum where this
    row has none (infeasible, not converged: the contained case's optimum is a feasible point of this one); ""
    where none is."""
    value = {
        (r.case, r.speed): float(r.objective_value)
        for r in table.itertuples(index=False)
        if r.status == "optimal" and math.isfinite(float(r.objective_value))
    }
    out = []
    for r in table.itertuples(index=False):
        own = value.get((r.case, r.speed), math.inf if r.status in UNSOLVED else None)
        beaten = []
        if own is not None:
            for label, other in spec.cases.items():
                cheaper = value.get((label, r.speed))
                if cheaper is None or not contains(spec.cases[r.case], other):
                    continue
                if own > cheaper * (1 + NESTING_TOLERANCE) + 1e-12:
                    beaten.append(label)
        out.append(", ".join(beaten))
    return pd.Series(out, index=table.index, dtype=object)


def _layout(case: CaseSpec) -> Any:
    """The parameter layout of ``case``'s problem (independent of the speed; a derived β stands in as 0.1 rad)."""
    from multibody import Biped
    from studies.gait.optimize import make_problem

    knee = 0.1 if case.knee_angle_from is not None and case.knee_angle is None else None
    return make_problem(case.gait, 1.0, case.options(knee_angle=knee), case.objective, Biped()).layout


def reseed_sources(spec: StudySpec) -> dict[str, list[str]]:
    """For each case, the other cases of the same gait whose optima map onto its parameters: both with the knee free
    or both with it locked, by name, a missing K at 0, a missing β from the source's lock angle
    (:func:`studies.gait.projection.missing_parameters`)."""
    from studies.gait.projection import missing_parameters

    layouts = {label: _layout(case) for label, case in spec.cases.items()}
    out: dict[str, list[str]] = {}
    for target, case in spec.cases.items():
        out[target] = [
            label
            for label, other in spec.cases.items()
            if label != target
            and other.gait == case.gait
            and other.knee_locked == case.knee_locked
            and not missing_parameters(set(layouts[label].names), layouts[target], other.knee_locked)
        ]
    return out


def cheaper_elsewhere(table: pd.DataFrame, points: dict[tuple[str, float], list[tuple[str, float]]]) -> pd.Series:
    """For each row, the source cases whose optimum, projected onto this row's case, is feasible here at a lower cost
    than this row's optimum (beyond :data:`NESTING_TOLERANCE`); ", "-joined, "" where none is.

    ``points``: per (case, speed), the re-seeds' (source case, cost of the projected optimum here) for the
    projected optima that were feasible (``inputs["start_point"]`` of the re-seed units)."""
    out = []
    for r in table.itertuples(index=False):
        own = float(r.objective_value) if r.status == "optimal" else math.inf
        cheaper = sorted(
            {
                source
                for source, value in points.get((r.case, r.speed), [])
                if value < own * (1 - NESTING_TOLERANCE) - 1e-12
            }
        )
        out.append(", ".join(cheaper))
    return pd.Series(out, index=table.index, dtype=object)
