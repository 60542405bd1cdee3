"""One case's optimum as a start of another case of the same gait: its parameters mapped by name.

The cases nest (:mod:`studies.study.nesting`): case A's optimum is a point of every spring case (K = 0), C1's of
D (K = 0), a fixed-β case's of the case that optimises β. Mapped onto the larger case, such an optimum is a
feasible point, so that case's search can end no dearer. The other way round (a spring case's motion for A, C1's
for C2) it is a start, feasible or not. Cases whose motions have different parameters (a free knee against a
locked one) do not map.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .cases import CaseOptions
from .layout import ParameterLayout
from .result import GaitResult

#: The knee lock angle β's name in the layouts (gaits 1/2: in the ``end`` block; gait 3: in ``ss_end``).
BETA_NAMES = ("end_beta", "beta")
#: Parameters a source optimum may lack, and their value in the target: a spring the source does not have
#: (K = 0 is the source's robot) and gait 3's R2x cubic (a C_Γ search finds it again from 0).
ABSENT_IN_SOURCE: dict[str, float] = {"K": 0.0, "R2x_0": 0.0, "R2x_1": 0.0, "R2x_2": 0.0, "R2x_3": 0.0}


class ProjectionTarget(Protocol):
    layout: ParameterLayout
    gait: int
    case: CaseOptions

    def with_motion_peaks(self, x: np.ndarray) -> np.ndarray: ...


def missing_parameters(available: set[str], layout: ParameterLayout, knee_angle_given: bool) -> list[str]:
    """The parameters of ``layout`` that neither ``available`` nor the defaults of :func:`project_parameters` give."""
    peaks = set(layout.names[layout.index("peak_power")]) if layout.has("peak_power") else set()
    return [
        n
        for n in layout.names
        if n not in available
        and n not in peaks
        and n not in ABSENT_IN_SOURCE
        and not (n in BETA_NAMES and knee_angle_given)
    ]


def project_parameters(
    parameters: dict[str, float], target: ProjectionTarget, knee_angle: float | None = None, source: str = "the source"
) -> np.ndarray:
    """``parameters`` (by name) as a vector of ``target``'s layout, inside its bounds.

    A missing K or R2x takes :data:`ABSENT_IN_SOURCE`; a missing β takes ``knee_angle`` (the source's lock
    angle); peak-power variables are set from the mapped motion (they are epigraph variables, not a motion).
    Parameters the target lacks are dropped (a β it fixes, a K it does not have). A ValueError names what
    neither gives.
    """
    layout = target.layout
    missing = missing_parameters(set(parameters), layout, knee_angle is not None)
    if missing:
        raise ValueError(
            f"{source} has no {', '.join(missing)}: only a case with the same motion parameters, less a spring's K "
            "or more a β, maps onto this one"
        )
    peaks = set(layout.names[layout.index("peak_power")]) if layout.has("peak_power") else set()
    values = []
    for name in layout.names:
        if name in peaks:
            values.append(0.0)
        elif name in parameters:
            values.append(float(parameters[name]))
        elif name in BETA_NAMES:
            values.append(float(knee_angle))  # type: ignore[arg-type]  # given: checked by missing_parameters
        else:
            values.append(ABSENT_IN_SOURCE[name])
    x = np.array(values, dtype=float)
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{source} has non-finite parameters")
    x = np.clip(x, layout.lower, layout.upper)
    return target.with_motion_peaks(x) if peaks else x


def project(source: GaitResult, target: ProjectionTarget) -> np.ndarray:
    """The optimum ``source`` as a start of ``target`` (same gait, both with the knee free or both locked), by
    :func:`project_parameters`."""
    if source.gait != target.gait:
        raise ValueError(f"a gait-{source.gait} optimum cannot start a gait-{target.gait} problem")
    locked = source.knee_lock_angle is not None
    if locked != target.case.knee_locked:
        what = ("knee-locked", "free-knee") if locked else ("free-knee", "knee-locked")
        raise ValueError(f"a {what[0]} optimum (case {source.case}) cannot start a {what[1]} case")
    return project_parameters(
        source.parameters, target, source.knee_lock_angle, f"the optimum of case {source.case} at {source.speed:g} m/s"
    )
