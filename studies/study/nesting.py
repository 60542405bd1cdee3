"""Nested cases: where one case's optimum proves another's a local one.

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
"""

from __future__ import annotations

import math

import pandas as pd

from .spec import CaseSpec, StudySpec

#: Relative margin of a nested comparison: above SLSQP's stopping tolerance (the same optimum reached from two
#: starts agrees to 1e-8 relative, tests/test_study.py, case start).
NESTING_TOLERANCE = 1e-6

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
    same speed is cheaper than its own by more than :data:`NESTING_TOLERANCE`; "" where none is (or the row is
    not optimal)."""
    value = {
        (r.case, r.speed): float(r.objective_value)
        for r in table.itertuples(index=False)
        if r.status == "optimal" and math.isfinite(float(r.objective_value))
    }
    out = []
    for r in table.itertuples(index=False):
        own = value.get((r.case, r.speed))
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
