"""The co-simulation master: :func:`run_cosim` walks a reference gait with the Exudyn biped through its impacts, one
actuator per physical joint (an FMU through fmpy, or the ideal built-in), at a fixed communication step h equal to
Exudyn's step. Each actuator belongs to one physical joint for the whole walk, so a knee that stored energy in stance
keeps its accumulator when it swings. The parts:

* :mod:`cosim.settings` — :class:`CoSimSettings`, :class:`Gains`;
* :mod:`cosim.controller` — :class:`Controller`, feed-forward, mass-matrix-shaped PD and computed torque;
* :mod:`cosim.coupling` — the torque law Exudyn calls at every step, with :mod:`cosim.roles` (legs, roles, modes),
  :mod:`cosim.fmu_stepping` (stepping the FMUs), :mod:`cosim.interface_damping`, :mod:`cosim.decoupling`,
  :mod:`cosim.guard_hook` and :mod:`cosim.recording`;
* :mod:`cosim.plant` — the walk's settings; :mod:`cosim.timeseries` — the recorded time series;
* :mod:`cosim.outcome` — :class:`WalkStatus`, :class:`ViolatedCondition`, :class:`CoSimResult`.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import replace
from typing import NamedTuple

import numpy as np
import pandas as pd

from multibody import HYDROID
from multibody.exudyn_simulation import simulate_walk
from multibody.kinematics import GENERAL_COORDINATES

from .actuators import ActuatorError, IdealActuator, make_actuators
from .controller import Controller
from .coupling import AbortError, TorqueLaw
from .fmu_stepping import WARMUP_RAMP
from .interface_damping import SENSITIVITY_DELTA
from .outcome import (
    SCUFF_FRACTION,
    STATUSES,
    CoSimResult,
    ViolatedCondition,
    WalkStatus,
    empty_result,
    phase_context,
    touchdown_context,
    walk_outcome,
)
from .plant import AT_REST_SPEED, lands_at_rest, walk_settings
from .recording import actuator_log, records_only
from .reference import ReferenceGait
from .settings import MAX_DAMPING_STEP, UNLOCK_LEAD, CoSimSettings, Gains
from .sizing_from_gait import sized_spec
from .timeseries import build_timeseries, theta_general

# The names these had when they lived here (tests and older code import them from cosim.master).
_lands_at_rest = lands_at_rest
_touchdown_context = touchdown_context
_phase_context = phase_context

#: A walk's reason that starts so is an unexpected touchdown (multibody.exudyn_simulation's wording), which
#: :func:`cosim.outcome.touchdown_context` places in the reference's swing.
_TOUCHDOWN_REASONS = (
    "swing foot lands at",
    "gait 3 expects a heel strike",
    "landing_toe impact",
    "landing_heel impact",
)


class _Ended(NamedTuple):
    """What a walk recorded, and how it ended."""

    timeseries: pd.DataFrame
    actuator_log: pd.DataFrame
    events: pd.DataFrame
    status: WalkStatus
    reason: str
    t_status: float
    steps: int
    condition: ViolatedCondition | None = None


def run_cosim(reference: ReferenceGait, settings: CoSimSettings | None = None) -> CoSimResult:
    """Walk ``settings.n_steps`` steps of ``reference`` in co-simulation (module docstring).

    Returns:
        A :class:`CoSimResult`. ``timeseries`` has one row per Exudyn sample (every step start and
        every touchdown, pre- and post-impact): ``t, phase, step, support, stance_leg, x_origin``, the
        general coordinates and rates (``q_*``, ``dq_*`` as :data:`multibody.GENERAL_COORDINATES`),
        role quantities ``theta_i``, ``Gamma_ref_i`` (controller), ``Gamma_i`` (applied, held from the
        sample on), ``theta_ref_i``, reactions ``R1x, R1y, M1``, ``zmp``, ``knee_lock_torque``, and per
        physical joint ``<joint>.<output>`` for every Real FMU output (cumulative energies at the sample),
        ``<joint>.theta`` (physical angle), ``<joint>.torque_ref``, ``<joint>.mode`` (FMU input) and
        ``<joint>.working_mode``; ``E_robot`` the mechanical energy (kinetic + gravity + springs, J), ``E_springs``
        its springs' part; ``dtheta_i`` the role rates, and per role the interface damper held from the sample on,
        ``c_iface_i`` (N·m·s/rad, 0 where none) and ``omega_iface_i`` (its velocity offset ω_k, rad/s)
        (:mod:`cosim.interface_damping`); ``zmp_guard`` the ZMP guard's change of the stance ankle's demand (N·m);
        ``t_rel`` the time in the step.

    Raises:
        ValueError: bad arguments (a wrong type); everything that happens during the walk is a status.
    """
    if not isinstance(reference, ReferenceGait):
        raise ValueError(f"reference must be a cosim.ReferenceGait, got {type(reference).__name__}")
    settings = CoSimSettings() if settings is None else settings
    if not isinstance(settings, CoSimSettings):
        raise ValueError(f"settings must be a CoSimSettings, got {type(settings).__name__}")
    if settings.sizing == "gait":
        settings = replace(settings, actuator=sized_spec(settings.actuator, reference))
    start = time.perf_counter()
    try:
        actuators, mode_inputs, description = make_actuators(settings.actuator, start_time=-settings.warmup)
    except ActuatorError as exc:
        return empty_result(reference, settings, WalkStatus.ACTUATOR_FAILURE, str(exc))
    law = TorqueLaw(reference, settings, actuators, mode_inputs)
    notes = coupling_notes(law, settings)
    for note in notes:
        warnings.warn(note, CouplingWarning, stacklevel=2)
    plant = walk_settings(reference, settings)
    q0, dq0 = reference.initial_state()
    walk, aborted = None, ""
    try:
        walk = simulate_walk(q0, dq0, law, plant, HYDROID, reference.spring_model())
    except AbortError as exc:
        aborted = str(exc)
    try:
        ended = _aborted(law, aborted) if walk is None else _ended(walk, law, reference, settings)
    finally:
        messages = {a.joint: list(getattr(a, "messages", [])) for a in actuators}
        fmu_warnings = sum(int(getattr(a, "warnings", 0)) for a in actuators)
        for a in actuators:
            a.close()
    frame = ended.timeseries
    distance = 0.0
    if len(frame) and "q_x_h" in frame:
        xw = frame["x_origin"] + frame["q_x_h"]
        distance = float(xw.iloc[-1] - xw.iloc[0])
    return CoSimResult(
        status=ended.status,
        reason=ended.reason,
        t_status=ended.t_status,
        steps_completed=ended.steps,
        timeseries=frame,
        actuator_log=ended.actuator_log,
        events=ended.events,
        actuator=description,
        output_names=tuple(dict.fromkeys(n for a in actuators for n in a.output_names)),
        reference=reference,
        settings=settings,
        distance_m=distance,
        messages=messages,
        wall_time_s=time.perf_counter() - start,
        start_level_m=float(getattr(walk, "start_level", 0.0)) if walk is not None else 0.0,
        coupling="" if law.ideal else ("lookahead" if law.lookahead else "delayed"),
        condition=ended.condition,
        notes=notes,
        fmu_warnings=fmu_warnings,
    )


class CouplingWarning(UserWarning):
    """A walk couples an FMU otherwise than its settings ask (:func:`coupling_notes`)."""


def coupling_notes(law: TorqueLaw, settings: CoSimSettings) -> tuple[str, ...]:
    """What the walk's coupling gives up against ``settings``, in words: the look-ahead coupling downgraded to the
    delayed one because an FMU cannot get and set its state (its torque then acts one step late, without the
    interface damper and the step-mean torque), or an FMU without the step-mean output."""
    if law.ideal:
        return ()
    fmus = [a for a in law.acts if not isinstance(a, IdealActuator)]
    notes = []
    if settings.coupling == "lookahead" and not law.lookahead:
        names = sorted({f"{a.path.name} ({a.joint.split('_')[1]})" for a in fmus if not a.can_rollback})
        notes.append(
            f"coupling downgraded to delayed: {', '.join(names)} cannot get and set its FMU state "
            "(canGetAndSetFMUstate false), so every FMU's torque acts one step late, without the interface damper "
            "and the step-mean torque"
        )
    elif law.lookahead and settings.step_mean_torque:
        names = sorted({f"{a.path.name} ({a.joint.split('_')[1]})" for a in fmus if not a.has_step_mean})
        if names:
            notes.append(
                f"no step-mean torque from {', '.join(names)} (no output torque_mean): its torque at the step's end "
                "acts over the step, first order in h"
            )
    return tuple(notes)


def _aborted(law: TorqueLaw, reason: str) -> _Ended:
    """A walk that an actuator failure ended inside the torque law: its calls' timeline and the actuators' log."""
    frame = records_only(law.records)
    log = actuator_log(law) if law.snapshots else pd.DataFrame()
    t_status = float(frame["t"].iloc[-1]) if len(frame) else 0.0
    return _Ended(frame, log, pd.DataFrame(), WalkStatus.ACTUATOR_FAILURE, reason, t_status, law.steps)


def _ended(walk: object, law: TorqueLaw, reference: ReferenceGait, settings: CoSimSettings) -> _Ended:
    """Join the walk's samples with the law's records and the actuators' outputs, and settle its status."""
    samples: pd.DataFrame = walk.samples.copy()  # type: ignore[attr-defined]
    status, condition = walk_outcome(walk.status, walk.reason)  # type: ignore[attr-defined]
    reason, t_status = walk.reason, float(walk.t_status)  # type: ignore[attr-defined]
    if status == WalkStatus.COMPLETED and walk.steps < settings.n_steps:  # type: ignore[attr-defined]
        status = WalkStatus.FALL
    qg = samples[list(GENERAL_COORDINATES)].to_numpy()
    theta = theta_general(qg)
    if len(samples):  # the actuators' last step, to the last sample
        last = samples.iloc[-1]
        try:
            law.final_sync(float(last["t"]), last["phase"], theta[-1])
        except ActuatorError as exc:
            status, reason, t_status, condition = WalkStatus.ACTUATOR_FAILURE, str(exc), float(last["t"]), None
    frame, log, tau = build_timeseries(samples, qg, theta, law, reference)
    low = np.flatnonzero(frame["q_y_h"].to_numpy() < settings.min_hip_height)
    if low.size:  # a fall without a contact violation: the hip too low
        frame = frame.iloc[: int(low[0]) + 1].reset_index(drop=True)
        status, condition = WalkStatus.FALL, None
        t_status = float(frame["t"].iloc[-1])
        reason = f"hip below {settings.min_hip_height} m at t = {t_status:.4f} s"
    frame["t_rel"] = tau[: len(frame)]
    if reason.startswith(_TOUCHDOWN_REASONS) and len(frame):
        reason += touchdown_context(reference, float(frame["t_rel"].iloc[-1]))
    elif status in (WalkStatus.LIFT_OFF, WalkStatus.SLIP, WalkStatus.ZMP) and len(frame):
        last = frame.iloc[-1]
        reason += phase_context(reference, str(last["support"]), float(last["t_rel"]), int(walk.steps))  # type: ignore[attr-defined]
    t_last = float(frame["t"].iloc[-1]) if len(frame) else 0.0
    log = log[log["t"] <= t_last + 1e-12].reset_index(drop=True)
    steps = int(walk.steps)  # type: ignore[attr-defined]
    return _Ended(frame, log, walk.events, status, reason, t_status, steps, condition)  # type: ignore[attr-defined]


__all__ = [
    "AT_REST_SPEED",
    "MAX_DAMPING_STEP",
    "SCUFF_FRACTION",
    "SENSITIVITY_DELTA",
    "STATUSES",
    "UNLOCK_LEAD",
    "WARMUP_RAMP",
    "CoSimResult",
    "CoSimSettings",
    "Controller",
    "CouplingWarning",
    "Gains",
    "ViolatedCondition",
    "WalkStatus",
    "actuator_log",
    "coupling_notes",
    "run_cosim",
]
