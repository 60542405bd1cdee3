"""Shared by the co-simulation tests (tests/test_cosim_*.py): the optimiser settings their gaits come from, the FMUs
they need, and the gait-2 optimum and its ideal walk, computed once per test process (each test file's fixtures
return these)."""

from __future__ import annotations

from functools import cache

import numpy as np
import pandas as pd
import pytest

from cosim import CoSimSettings, ReferenceGait, run_cosim
from cosim.actuators import FMU_BUILD

#: The walks below are of the gaits of the plain two-start multi-start (no design, no hops), as measured before the
#: global search: their tolerances were set on those gaits.
PLAIN_TWO_STARTS = {"starts": 2, "hops": 0, "design": "perturbed"}  # OptimizerSettings

#: Issue #7: the ideal actuator tracks the optimal trajectory within this over 4 steps (rad).
TRACKING_TOLERANCE = 1e-3

IEHA = FMU_BUILD / "IEHA.fmu"
ELECTRIC = FMU_BUILD / "ElectricDrive.fmu"
needs_fmus = pytest.mark.skipif(not (IEHA.is_file() and ELECTRIC.is_file()), reason="FMUs not built (make -C fmus)")


def _optimum(gait: int, case: str, objective: str, speed: float = 0.5, joint: str | None = None):
    from studies.gait.cases import CaseOptions
    from studies.gait.optimize import OptimizerSettings, optimize_gait

    result = optimize_gait(
        gait, speed, CaseOptions(case, joint=joint), objective, OptimizerSettings(**PLAIN_TWO_STARTS)
    )
    assert result.ok, result.message
    return result


def _reference(result, storage: bool = False) -> ReferenceGait:
    gait, case = result.gait, result.case
    return ReferenceGait.from_trajectory(
        result.trajectory,
        result.step_length,
        knee_locked=result.knee_lock_angle is not None,
        storage=storage,
        springs=tuple(result.springs),
        label=f"gait {gait} {case}",
    )


def _tracking_error(frame: pd.DataFrame) -> float:
    theta = frame[[f"theta_{i}" for i in range(1, 7)]].to_numpy()
    ref = frame[[f"theta_ref_{i}" for i in range(1, 7)]].to_numpy()
    return float(np.max(np.abs(theta - ref)))


@cache
def gait2_optimum():
    """The gait-2 optimum at 0.5 m/s, case A, criterion C_Γ (a GaitResult)."""
    return _optimum(2, "A", "torque")


@cache
def gait2_reference() -> ReferenceGait:
    """:func:`gait2_optimum` as the reference gait."""
    return _reference(gait2_optimum())


@cache
def gait2_ideal_walk():
    """:func:`gait2_reference` walked 4 steps with the ideal actuator (default settings)."""
    return run_cosim(gait2_reference(), CoSimSettings(n_steps=4))
