"""Why a walk stopped, seen from its actuators: :func:`torque_shortfall` and :func:`ideal_counterpart`.

A walk that stops (a slip, a lift-off, a fall …, :data:`cosim.master.STATUSES`) names the contact condition that
broke, not what broke it. Two measurements tell the actuators' part from the gait's:

- :func:`torque_shortfall`: the largest torque error of an FMU joint in the walk's last :data:`STOP_WINDOW`
  before the stop, |delivered − demanded| over a communication step, in normal mode (a held or storing joint is
  carried by the knee lock and asked for nothing). Delivered is the torque that acted on the plant over that step
  (the step mean with :attr:`cosim.CoSimSettings.step_mean_torque`, else the end-of-step torque). It also gives the
  motoring work the joint was asked for but could not deliver in that window (``E_unmet``, the FMU's power limit).
- :func:`ideal_counterpart`: the same reference and settings walked with the ideal actuator (torque = demand) at
  every joint. Where that walk completes, the stop is the actuators' own; where it stops too, the gait or the
  co-simulation is the cause.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .actuators import JOINT_KIND, PHYSICAL_JOINTS, STEP_MEAN_TORQUE, ActuatorSpec
from .master import CoSimResult, run_cosim

#: The span before a stop (s) over which :func:`torque_shortfall` looks: 20 communication steps at the default h,
#: about the electric drive's and the IEHA's torque-loop settling times (fmus/README.md) and short against a phase.
STOP_WINDOW = 0.02
#: Unmet motoring work (J) below which :meth:`TorqueShortfall.describe` does not name the power limit: the FMUs'
#: cumulative E_unmet carries rounding of order 1e-18 J where the limit never acted.
UNMET_NOTED = 1e-6


def fmu_joints(spec: ActuatorSpec) -> dict[str, str]:
    """Physical joint → actuator name, for the joints that are not the ideal actuator."""
    chosen = {joint: spec.name_for(JOINT_KIND[joint]) for joint in PHYSICAL_JOINTS}
    return {joint: name for joint, name in chosen.items() if name != "ideal"}


@dataclass(frozen=True)
class TorqueShortfall:
    """The largest torque error of an FMU joint just before a walk's stop (:func:`torque_shortfall`).

    Attributes:
        joint: physical joint (:data:`cosim.actuators.PHYSICAL_JOINTS`); actuator: its actuator's name or path.
        t: end of the communication step (s); demand, delivered: its torque demand and the torque that acted (N·m).
        unmet_J: the motoring work this joint was asked for but did not deliver over the window (``E_unmet``, J).
        window_s: the window before the stop.
    """

    joint: str
    actuator: str
    t: float
    demand: float
    delivered: float
    unmet_J: float
    window_s: float

    @property
    def error(self) -> float:
        """delivered − demand (N·m)."""
        return self.delivered - self.demand

    def describe(self) -> str:
        """One line for a report, e.g. ``largest actuator torque error in the 20 ms before the stop: left knee
        (ieha) 45.7 N·m delivered against 275.7 N·m asked at t = 0.088 s; power limit: 0.12 J asked and not
        delivered``."""
        joint = self.joint.replace("_", " ")
        text = (
            f"largest actuator torque error in the {1e3 * self.window_s:g} ms before the stop: {joint} "
            f"({self.actuator}) {self.delivered:.1f} N·m delivered against {self.demand:.1f} N·m asked at "
            f"t = {self.t:.3f} s"
        )
        if self.unmet_J > UNMET_NOTED:
            text += f"; power limit: {self.unmet_J:.3g} J asked and not delivered"
        return text

    def as_dict(self) -> dict:
        return {**dataclasses.asdict(self), "error": self.error}


def torque_shortfall(result: CoSimResult, window: float = STOP_WINDOW) -> TorqueShortfall | None:
    """The largest |delivered − demanded| torque of an FMU joint in normal mode over the communication steps that end
    within ``window`` of the stop (module docstring). None for a completed walk, a walk with the ideal actuator at
    every joint, or one stopped before its first step."""
    if not (math.isfinite(window) and window > 0):
        raise ValueError(f"torque_shortfall: window must be a positive span (s), got {window!r}")
    joints = fmu_joints(result.settings.actuator)
    log = result.actuator_log
    if result.completed or not joints or len(log) < 2:
        return None
    t = log["t"].to_numpy()
    ends = np.flatnonzero(t[1:] >= result.t_status - window - 1e-12) + 1  # rows that end a step in the window
    lookahead = result.coupling == "lookahead"  # the master's own choice (an FMU without FMU states: delayed)
    best: TorqueShortfall | None = None
    for joint, name in joints.items():
        mean = f"{joint}.{STEP_MEAN_TORQUE}"
        if lookahead and result.settings.step_mean_torque and mean in log:
            acted = log[mean].to_numpy()
        elif lookahead:
            acted = log[f"{joint}.torque"].to_numpy()
        else:  # delayed coupling: the torque at a step's start acts over it
            acted = np.concatenate([[np.nan], log[f"{joint}.torque"].to_numpy()[:-1]])
        demand = log[f"{joint}.torque_ref"].to_numpy(dtype=float)
        normal = log[f"{joint}.working_mode"].to_numpy() == "normal"
        rows = ends[normal[ends] & np.isfinite(acted[ends]) & np.isfinite(demand[ends])]
        if not len(rows):
            continue
        worst = rows[np.argmax(np.abs(acted[rows] - demand[rows]))]
        unmet = f"{joint}.E_unmet"
        unmet_J = float(log[unmet].iloc[-1] - log[unmet].iloc[ends[0] - 1]) if unmet in log else 0.0
        found = TorqueShortfall(
            joint, name, float(t[worst]), float(demand[worst]), float(acted[worst]), max(unmet_J, 0.0), window
        )
        if best is None or abs(found.error) > abs(best.error):
            best = found
    return best


def ideal_counterpart(result: CoSimResult) -> CoSimResult:
    """The walk of ``result``'s reference with its settings but the ideal actuator at every joint (module docstring)."""
    settings = dataclasses.replace(result.settings, actuator=ActuatorSpec("ideal"), progress=None, sizing="table")
    return run_cosim(result.reference, settings)


#: The key of :func:`ideal_walk_summary` in a walk's ``summary.json``.
IDEAL_WALK = "ideal_actuator_walk"


def ideal_walk_summary(result: CoSimResult) -> dict | None:
    """``{status, reason, t_status_s, steps_completed}`` of :func:`ideal_counterpart` when ``result`` stopped with an
    FMU at some joint; None otherwise (a completed walk, or the ideal actuator already at every joint)."""
    if result.completed or not fmu_joints(result.settings.actuator):
        return None
    ideal = ideal_counterpart(result)
    return {
        "status": ideal.status,
        "reason": ideal.reason,
        "t_status_s": ideal.t_status,
        "steps_completed": ideal.steps_completed,
    }


__all__ = [
    "IDEAL_WALK",
    "STOP_WINDOW",
    "UNMET_NOTED",
    "TorqueShortfall",
    "fmu_joints",
    "ideal_counterpart",
    "ideal_walk_summary",
    "torque_shortfall",
]
