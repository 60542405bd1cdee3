"""The physics re-check of every optimum that enters a report (issue #9).

A stored :class:`GaitResult` is rebuilt from scratch: its problem from the stored case, speed and
objective, its point from the stored parameters, its optimiser settings from the provenance. Then

* every physical constraint group is re-evaluated on the fine re-check grid and must hold to the
  optimiser's feasibility tolerance (the same test the optimiser's own status rests on, now from the
  stored numbers rather than from memory);
* every stored criterion must equal its re-evaluation to :data:`CRITERIA_RTOL`.

A point that fails is marked ``recheck_failed`` in the report and its numbers are left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studies.gait.result import GaitResult

#: Stored and re-evaluated criteria agree to this (relative): the same formulas on the same numbers,
#: so only the JSON round trip of the parameters (17 significant digits) separates them.
CRITERIA_RTOL = 1e-8


@dataclass(frozen=True)
class Recheck:
    """Outcome of :func:`recheck_result`."""

    ok: bool
    max_violation: float
    worst_constraint: str
    reason: str


def recheck_result(result: GaitResult) -> Recheck:
    """Re-check one optimal result from its stored numbers (module docstring)."""
    from multibody import Biped
    from studies.gait.cases import CaseOptions
    from studies.gait.optimize import CompiledProblem, OptimizerSettings, make_problem

    biped = Biped()
    case = CaseOptions(**result.case_options)
    # The problem the result was reported with (gait 3 under C_Γ: annex D's closed-form R2x).
    problem = make_problem(result.gait, result.speed, case, result.objective, biped).report_problem()
    missing = [n for n in problem.layout.names if n not in result.parameters]
    if missing:
        return Recheck(False, math.inf, "parameters", f"stored parameters lack {', '.join(missing)}")
    x = np.array([result.parameters[n] for n in problem.layout.names], dtype=float)
    settings = OptimizerSettings(**result.provenance.get("settings", {}))
    compiled = CompiledProblem(problem, settings)
    worst, worst_name, violated = compiled.violations(x, compiled.fine_basis)
    if violated:
        return Recheck(False, worst, worst_name, "re-check on the fine grid: " + "; ".join(violated))
    criteria = problem.criteria(problem.step(x, compiled.fine_basis, np)).as_dict()
    for name, stored in result.criteria.items():
        again = criteria.get(name)
        if again is None or not math.isclose(stored, again, rel_tol=CRITERIA_RTOL, abs_tol=1e-12):
            return Recheck(False, worst, worst_name, f"criterion {name}: stored {stored!r}, re-evaluated {again!r}")
    return Recheck(True, worst, worst_name, "")
