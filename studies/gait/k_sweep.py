"""The preliminary study of §5.5: gait 3's basic optimum re-evaluated with springs, K swept, not re-optimised."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from multibody import HYDROID, Biped

from .cases import CaseOptions
from .compiled import CompiledProblem
from .double_support_gait import DoubleSupportGait
from .result import GaitResult

if TYPE_CHECKING:
    from .optimize import OptimizerSettings


def stiffness_sweep(
    basic: GaitResult,
    joint: str,
    stiffnesses: list[float] | np.ndarray,
    modes: tuple[int, ...] = (1, 2, 3, 4, 5, 6),
    settings: OptimizerSettings | None = None,
    biped: Biped | None = None,
) -> pd.DataFrame:
    """The preliminary study of §5.5: the basic gait-3 optimum re-evaluated with springs, not re-optimised.

    For every activation mode and stiffness K, the trajectory of ``basic`` (a case-A gait-3 result) is
    kept; only the spring torques change what the actuators provide (R2x is re-chosen by annex D for
    the torque objective, kept as optimised otherwise). Returns one row per (mode, K) with every
    criterion, the largest constraint violation on the fine grid and whether all constraints hold.
    """
    if basic.gait != 3 or basic.case != "A":
        raise ValueError(
            f"the K-sweep re-evaluates a basic (case A) gait-3 result; got gait {basic.gait}, case {basic.case}"
        )
    from .optimize import OptimizerSettings

    settings = settings or OptimizerSettings(**basic.provenance.get("settings", {}))
    biped = biped or Biped(HYDROID)
    rows = []
    for mode in modes:
        for k in stiffnesses:
            case = CaseOptions("B1", joint=joint, stiffness=float(k), mode=int(mode))
            problem = DoubleSupportGait(basic.speed, case, basic.objective, biped)
            x = np.array([basic.parameters[n] for n in problem.layout.names])
            compiled = CompiledProblem(problem, settings)
            worst, worst_name, violated = compiled.violations(x, compiled.fine_basis)
            crit = problem.criteria(problem.step(x, compiled.fine_basis, np)).as_dict()
            rows.append(
                {
                    "mode": int(mode),
                    "joint": joint,
                    "K": float(k),
                    **crit,
                    "max_violation": worst,
                    "worst_constraint": worst_name,
                    "feasible": not violated,
                }
            )
    return pd.DataFrame(rows)
