"""How a co-simulated walk ended: its :class:`WalkStatus`, the contact condition that stopped it
(:class:`ViolatedCondition`), the context added to its reason, and :class:`CoSimResult`, everything recorded up to
the stop. Stops are statuses, never exceptions."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, StrEnum

import numpy as np
import pandas as pd

from multibody import Biped

from .reference import ReferenceGait
from .settings import CoSimSettings


class WalkStatus(StrEnum):
    """How a walk ended. A ``str``: ``status == "completed"`` holds and JSON files keep the plain names."""

    COMPLETED = "completed"  # n_steps touchdowns
    FALL = "fall"  # no flat touchdown, a swing point through the ground, the hip below min_hip_height
    LIFT_OFF = "lift_off"  # a foot in contact pulled on the ground (4.17)
    SLIP = "slip"  # a reaction outside the friction cone (4.19)
    ZMP = "zmp"  # the ZMP outside the support (4.18)
    IMPACT = "impact"  # an impact that breaks (4.21)–(4.23)
    SOLVER_FAILURE = "solver_failure"
    ACTUATOR_FAILURE = "actuator_failure"


#: Every walk status, as plain strings.
STATUSES: tuple[str, ...] = tuple(status.value for status in WalkStatus)


class ViolatedCondition(Enum):
    """A contact condition of the walk (thesis §4) that failed, by its equation; :attr:`status` is the walk's."""

    TAKE_OFF = "(4.17)"
    ZMP = "(4.18)"
    FRICTION_CONE = "(4.19)"
    IMPACT = "(4.21)–(4.23)"

    @property
    def status(self) -> WalkStatus:
        return _STATUS_OF[self]


_STATUS_OF = {
    ViolatedCondition.TAKE_OFF: WalkStatus.LIFT_OFF,
    ViolatedCondition.ZMP: WalkStatus.ZMP,
    ViolatedCondition.FRICTION_CONE: WalkStatus.SLIP,
    ViolatedCondition.IMPACT: WalkStatus.IMPACT,
}

#: The impact conditions a reason may name: impulses in the friction cone (4.21), the impulse's centre of pressure
#: under the foot (4.22), the leaving foot leaving upward (4.23).
_IMPACT_TAGS = ("(4.21)", "(4.22)", "(4.23)")


def condition_in_reason(reason: str) -> ViolatedCondition | None:
    """The contact condition a violation's reason names, or None.

    ``multibody.exudyn_simulation`` reports a violation as text only (its ``Violation`` has a time, a phase and a
    reason, no field for the condition), each reason ending with the condition's equation, so this is the one place
    that reads the condition back from the text. Take-off (4.17) and the friction cone (4.19) are looked for before
    the ZMP (4.18); an impact's reason names the impact and one of (4.21)–(4.23).
    """
    for condition in (ViolatedCondition.TAKE_OFF, ViolatedCondition.FRICTION_CONE, ViolatedCondition.ZMP):
        if condition.value in reason:
            return condition
    if "impact" in reason and any(tag in reason for tag in _IMPACT_TAGS):
        return ViolatedCondition.IMPACT
    return None


def walk_outcome(walk_status: str, reason: str) -> tuple[WalkStatus, ViolatedCondition | None]:
    """The status and the violated condition (if any) of ``simulate_walk``'s ``status`` and ``reason``."""
    if walk_status == "ok":
        return WalkStatus.COMPLETED, None
    if walk_status == "no_event":
        return WalkStatus.FALL, None
    if walk_status == "solver_failure":
        return WalkStatus.SOLVER_FAILURE, None
    condition = condition_in_reason(reason)
    return (WalkStatus.FALL if condition is None else condition.status), condition


@dataclass
class CoSimResult:
    """Outcome of :func:`cosim.master.run_cosim`.

    Attributes:
        status: a :class:`WalkStatus`; reason: text; t_status: time (s); steps_completed: touchdowns.
        timeseries: one row per sample (see :func:`cosim.master.run_cosim`).
        actuator_log: one row per communication step (:func:`cosim.recording.actuator_log`), the input of the energy
            accounting (:mod:`cosim.energy`).
        events: impacts (multibody.exudyn_simulation's events table).
        actuator: description; output_names: the Real outputs recorded per joint.
        reference: the tracked gait; settings: the options; distance_m: hip travel in x (m).
        messages: FMU log messages by joint, ``(t, status, message)`` (t the step they came from; at most
            :data:`cosim.actuators.MAX_MESSAGES` each).
        wall_time_s: wall time of the walk.
        start_level_m: how far (m) the start state's leaving foot was raised onto the ground, within the optimiser's
            tolerance (``multibody.exudyn_simulation.START_LEVEL_TOLERANCE``); 0 where it was not below it.
        coupling: the coupling the walk used, ``"lookahead"`` or ``"delayed"`` (:attr:`CoSimSettings.coupling`, or
            ``"delayed"`` where an FMU cannot save its state); empty with the ideal actuator at every joint.
        condition: the contact condition whose violation stopped the walk, None for any other end.
        notes: what the walk did other than asked, each said as a warning too: a coupling downgraded because an FMU
            cannot get and set its state, a step mean missing (:func:`cosim.master.coupling_notes`).
        fmu_warnings: the FMUs' warnings (log messages and call statuses at fmi2Warning), all joints.
    """

    status: WalkStatus
    reason: str
    t_status: float
    steps_completed: int
    timeseries: pd.DataFrame
    actuator_log: pd.DataFrame
    events: pd.DataFrame
    actuator: str
    output_names: tuple[str, ...]
    reference: ReferenceGait
    settings: CoSimSettings
    distance_m: float
    messages: dict[str, list[tuple[float, str, str]]]
    wall_time_s: float
    start_level_m: float = 0.0
    coupling: str = ""
    condition: ViolatedCondition | None = None
    notes: tuple[str, ...] = ()
    fmu_warnings: int = 0

    @property
    def completed(self) -> bool:
        return self.status == WalkStatus.COMPLETED


def empty_result(reference: ReferenceGait, settings: CoSimSettings, status: WalkStatus, reason: str) -> CoSimResult:
    """A walk that never started (its actuators could not be made)."""
    empty = pd.DataFrame()
    return CoSimResult(
        status=status,
        reason=reason,
        t_status=0.0,
        steps_completed=0,
        timeseries=empty,
        actuator_log=empty,
        events=empty,
        actuator=settings.actuator.name,
        output_names=(),
        reference=reference,
        settings=settings,
        distance_m=0.0,
        messages={},
        wall_time_s=0.0,
    )


#: A touchdown before this share of the reference's single support is a scuff, not a landing.
SCUFF_FRACTION = 0.9


def touchdown_context(reference: ReferenceGait, tau: float) -> str:
    """Where in the reference's swing an unexpected touchdown happened, ``tau`` (s) into single support: a scuff
    mid-swing (with the optimum's own clearance at that instant, min(y_heel2, y_toe2) of (4.20)) or a landing
    early or late, so that a reader of the status can tell an untracked swing from an off-flat landing."""
    T_ss = reference.step_time - reference.double_time
    if tau < SCUFF_FRACTION * T_ss:
        q, _, _ = reference.state(np.array([tau + reference.double_time]))
        feet = Biped().positions(q, "single", ("heel2", "toe2"))
        clearance = float(min(feet["heel2"][0, 1], feet["toe2"][0, 1]))
        return (
            f"; mid-swing, {tau:.3f} s into the {T_ss:.3f} s single support ({100 * tau / T_ss:.0f} %), where the "
            f"optimum clears the ground by {1e3 * clearance:.2g} mm (4.20): a scuff"
        )
    return f"; {abs(T_ss - tau) * 1e3:.1f} ms {'before' if tau < T_ss else 'after'} the reference's touchdown"


def phase_context(reference: ReferenceGait, support: str, tau: float, steps_completed: int) -> str:
    """When in its step a contact condition ((4.17)–(4.19)) broke, ``tau`` (s) into the ``support`` phase of
    step ``steps_completed + 1``: so that a reader of the status can tell a stop at a leg exchange (the first
    milliseconds of single support) from one at the end of a step (a late landing) or mid-step."""
    duration = reference.double_time if support == "double" else reference.step_time - reference.double_time
    share = f" ({100 * tau / duration:.0f} %)" if duration > 0.0 else ""
    return f"; step {steps_completed + 1}, {tau:.3f} s into the {duration:.3f} s {support} support{share}"


__all__ = [
    "SCUFF_FRACTION",
    "STATUSES",
    "CoSimResult",
    "ViolatedCondition",
    "WalkStatus",
    "condition_in_reason",
    "empty_result",
    "phase_context",
    "touchdown_context",
    "walk_outcome",
]
