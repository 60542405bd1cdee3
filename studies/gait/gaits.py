"""The gait types, one registry (:data:`GAITS`), and what a gait problem offers the optimiser (:class:`GaitProblem`).

Adding a gait type is one class that satisfies :class:`GaitProblem` and one :data:`GAITS` entry: the optimiser, the
search, the study files, the command line and the reports read this table.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import pandas as pd

from multibody import Biped
from multibody._arrays import Array, ArrayModule

from .cases import CASES, CaseOptions
from .criteria import Criteria
from .design import DesignAxis
from .layout import ParameterLayout
from .tuning import Scales


class GaitProblem(Protocol):
    """One step of one gait at one speed, for one case and criterion: what the optimiser and the search use."""

    gait: int
    speed: float
    case: CaseOptions
    objective: str
    biped: Biped
    layout: ParameterLayout
    scales: Scales
    #: Restore feasibility before SLSQP (a start far from feasible makes its subproblem incompatible).
    RESTORE_BEFORE_SOLVE: bool
    #: SLSQP exit modes after which a solve is restarted from where it stopped.
    RESTART_ON: tuple[int, ...]

    def grids(self, n_grid: int, refinement: int = 1) -> Any: ...

    def step(self, x: Array, grids: Any, xp: ArrayModule) -> dict: ...

    def constraint_groups(self, x: Array, step: dict, xp: ArrayModule) -> tuple[list, list]: ...

    def objective_value(self, x: Array, step: dict, xp: ArrayModule) -> Array: ...

    def margin_profile(self, name: str, size: int, grids: Any) -> np.ndarray: ...

    def report_problem(self) -> GaitProblem: ...

    def prelude_problem(self) -> GaitProblem | None: ...

    def series(self, step: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def criteria(self, step: dict) -> Criteria: ...

    def trajectory(self, step: dict) -> pd.DataFrame: ...

    def result_fields(self, x: np.ndarray, step: dict, finite: bool) -> dict: ...

    def stiffness(self, x: Array, xp: ArrayModule, *args: Any) -> Array: ...

    def nominal_step_length(self) -> float: ...

    def default_guess(self, step_length: float | None = None, crouch: float | None = None) -> np.ndarray: ...

    def design_axes(self) -> tuple[DesignAxis, ...]: ...

    def design_point(self, values: dict[str, float]) -> np.ndarray: ...

    def with_motion_peaks(self, x: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class GaitType:
    """One gait of chapter 4.

    Attributes:
        number: the thesis' number (the key of :data:`GAITS`, ``--gait``, a study's ``gait``).
        name, description: for help texts and reports.
        cases: the study cases this gait has (:data:`studies.gait.cases.CASES`).
        spring_modes: whether its spring cases take an activation mode (§5.5).
        problem: ``problem(speed, case, objective, biped)``, the search problem of one step.
    """

    number: int
    name: str
    description: str
    cases: tuple[str, ...]
    spring_modes: bool
    problem: Callable[[float, CaseOptions, str, Biped], GaitProblem]


def _single_support(gait: int) -> Callable[[float, CaseOptions, str, Biped], GaitProblem]:
    def make(speed: float, case: CaseOptions, objective: str, biped: Biped) -> GaitProblem:
        from .single_support_gait import SingleSupportGait

        return SingleSupportGait(gait, speed, case, objective, biped)

    return make


def _double_support(speed: float, case: CaseOptions, objective: str, biped: Biped) -> GaitProblem:
    from .double_support_gait import DoubleSupportGait

    # The search problem: R2x as a cubic for every criterion (a result under C_Γ is re-checked with annex D's
    # closed form, DoubleSupportGait.report_problem).
    return DoubleSupportGait(speed, case, objective, biped, r2x_closed_form=False)


#: The gaits, by number.
GAITS: dict[int, GaitType] = {
    1: GaitType(
        1,
        "impactless",
        "single support, the swing foot lands with zero velocity (§4.4)",
        tuple(c for c in CASES if c != "B3"),
        False,
        _single_support(1),
    ),
    2: GaitType(
        2,
        "flat-foot impact",
        "single support closed by a flat-foot impact (§4.5)",
        tuple(c for c in CASES if c != "B3"),
        False,
        _single_support(2),
    ),
    3: GaitType(
        3,
        "double support",
        "double support with heel and toe rotation, then single support (§4.6)",
        tuple(c for c in CASES if c != "D"),
        True,
        _double_support,
    ),
}


def gait_type(gait: object) -> GaitType:
    """The registered gait ``gait``; a ValueError naming the known ones otherwise."""
    if isinstance(gait, bool) or gait not in GAITS:
        raise ValueError(f"gait must be one of {', '.join(map(str, GAITS))}, got {gait!r}")
    return GAITS[gait]  # type: ignore[index]


def make_problem(gait: int, speed: float, case: CaseOptions, objective: str, biped: Biped) -> GaitProblem:
    """The search problem of one step of ``gait`` (:data:`GAITS`)."""
    return gait_type(gait).problem(speed, case, objective, biped)
